"""Two-process SITL at --speed max (docs/contract.md §3): real-time factor of paper-2 over
UDP, uqh-sitl and uqh-autopilot in lockstep, in the ways users run it:

- `uqh-gcs fly` (pins the lockstep pair to one core by default) and the same unpinned;
- started by hand as the README shows, no --cpu, with a MAVSDK client attached (the
  issue's 10-12x case) and without, and the same pinned with --cpu;

plus the CPU the two processes use per simulated second (the busy-wait's price), their
CPU at --speed 1 (which must stay low), and the time to upload and verify a 500-item
mission with MAVSDK.

The factor is measured during the flight from the tlog: sim time (ATTITUDE
time_boot_ms) over wall time (the tlog's receive timestamps).

    python bench/sitl_rtf.py [--repeats N] [--skip-upload]

Run it against another tree (e.g. the previous commit, extracted to DIR) with
PYTHONPATH=DIR: every child process then runs that tree's code.
"""
import argparse
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import groundstation.fly as flymod  # noqa: E402
from groundstation.formats import read_plan  # noqa: E402
from uqh_sitl.scenarios.scenario import bundled_scenario_path  # noqa: E402

SCN = str(bundled_scenario_path("paper-2"))
TICK = os.sysconf("SC_CLK_TCK")


def tlog_window(path):
    """(wall0, wall1, sim0, sim1) of the flight in a tlog: the first advance of sim time
    (ATTITUDE time_boot_ms) to the last sample."""
    from pymavlink import mavutil
    log = mavutil.mavlink_connection(str(path))
    pts = []
    while True:
        m = log.recv_match(type="ATTITUDE")
        if m is None:
            break
        pts.append((m._timestamp, m.time_boot_ms / 1000.0))
    moving = [(w, s) for w, s in pts if s > 0.05]
    (w0, s0), (w1, s1) = moving[0], moving[-1]
    return w0, w1, s0, s1


class CpuSampler(threading.Thread):
    """CPU seconds of some processes against the wall clock (time.time, as the tlog),
    sampled every 10 ms, to take the CPU of a window afterwards."""

    def __init__(self, pids):
        super().__init__(daemon=True)
        self.pids, self.samples, self.stop = pids, [], threading.Event()

    def run(self):
        while not self.stop.is_set():
            try:
                self.samples.append((time.time(), [cpu_s(p) for p in self.pids]))
            except OSError:
                return
            time.sleep(0.01)

    def between(self, w0, w1):
        """[CPU seconds of each process between wall times w0 and w1]."""
        def at(w):
            before = [s for s in self.samples if s[0] <= w] or self.samples[:1]
            return before[-1][1]
        a, b = at(w0), at(w1)
        return [y - x for x, y in zip(a, b)]


def tlog_rtf(path):
    from pymavlink import mavutil
    log = mavutil.mavlink_connection(str(path))
    pts = []
    while True:
        m = log.recv_match(type="ATTITUDE")
        if m is None:
            break
        pts.append((m._timestamp, m.time_boot_ms / 1000.0))
    # the flight: from the first advance of sim time to the last sample
    moving = [(w, s) for w, s in pts if s > 0.05]
    (w0, s0), (w1, s1) = moving[0], moving[-1]
    return (s1 - s0) / (w1 - w0), s1 - s0


def cpu_s(pid) -> float:
    """User + system CPU seconds of a process so far."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICK


def fly_rtf(pin):
    flymod.PIN_LOCKSTEP = pin
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        s = flymod.fly(read_plan(SCN), Path(d), speed="max", scenario_path=SCN)
        whole = time.perf_counter() - t0
        rtf, sim = tlog_rtf(Path(d) / "flight.tlog")
    return dict(rtf=rtf, sim=sim, whole=whole, outcome=s["outcome"])


class MavsdkClient:
    """A MAVSDK ground station on udpin:PORT subscribed to the usual telemetry."""

    def __init__(self, port):
        from mavsdk import ComponentType, Configuration, Mavsdk, log_subscribe
        from mavsdk.plugins.telemetry import Telemetry
        log_subscribe(lambda *a: True)
        self.m = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        self.m.add_any_connection(f"udpin://127.0.0.1:{port}")
        self.n = 0
        self.system = None
        self._t = threading.Thread(target=self._attach, args=(Telemetry,), daemon=True)
        self._t.start()

    def _attach(self, Telemetry):
        self.system = self.m.first_autopilot(30.0)
        if self.system is None:
            return
        tel = Telemetry(self.system)

        def count(*_):
            self.n += 1
        for sub in (tel.subscribe_position, tel.subscribe_attitude_euler, tel.subscribe_velocity_ned,
                    tel.subscribe_battery, tel.subscribe_flight_mode, tel.subscribe_armed):
            sub(count)

    def close(self):
        self.m.destroy()


def by_hand_rtf(pin, mavsdk, cores):
    """uqh-autopilot and uqh-sitl --wait-armed started as the README shows (optionally
    both with --cpu on the last core), a MAVSDK client on a second GCS port, and
    `uqh-gcs fly --connect` flying the mission."""
    from sitl import free_port
    p_sim, p_fly, p_sdk = free_port(), free_port(), free_port()
    cpu = ["--cpu", str(cores[-1])] if pin else []
    py = sys.executable
    with tempfile.TemporaryDirectory() as d:
        gcs = ["--gcs", f"udpout:127.0.0.1:{p_fly}"] + (["--gcs", f"udpout:127.0.0.1:{p_sdk}"] if mavsdk else [])
        ap_out, sim_out = open(Path(d) / "ap.out", "w+"), open(Path(d) / "sim.out", "w+")
        ap = subprocess.Popen([py, "-m", "autopilot", "--sim", f"udpin:127.0.0.1:{p_sim}", "--storage", d, *gcs, *cpu],
                              stdout=ap_out, stderr=subprocess.DEVNULL)
        sim = subprocess.Popen([py, "-m", "uqh_sitl.runner.process", "--autopilot", f"udpout:127.0.0.1:{p_sim}",
                                "--scenario", SCN, "--speed", "max", "--wait-armed", *cpu],
                               stdout=sim_out, stderr=subprocess.DEVNULL)
        client = MavsdkClient(p_sdk) if mavsdk else None
        mine = os.sched_getaffinity(0)
        try:
            if pin and len(mine) > 1:
                os.sched_setaffinity(0, mine - {cores[-1]})     # as `uqh-gcs fly` keeps off that core
            sampler = CpuSampler([ap.pid, sim.pid])
            sampler.start()
            s = flymod.fly(read_plan(SCN), Path(d) / "out", speed="max", connect=f"udpin:127.0.0.1:{p_fly}",
                           connect_timeout=30)
            sampler.stop.set()
            sampler.join()
            w0, w1, t0, t1 = tlog_window(Path(d) / "out" / "flight.tlog")
            rtf, simt = (t1 - t0) / (w1 - w0), t1 - t0
            cpu_ap, cpu_sim = sampler.between(w0, w1)
        finally:
            os.sched_setaffinity(0, mine)
            for p in (ap, sim):
                p.terminate()
            for p in (ap, sim):
                try:
                    p.wait(5)
                except subprocess.TimeoutExpired:
                    p.kill()
            n = client.n if client else 0
            if client:
                client.close()
            ap_out.seek(0)
            pinned = "fast lockstep: on core" in ap_out.read()
            sim_out.seek(0)
            sim_lines = sim_out.read().strip().splitlines()
            ap_out.close()
            sim_out.close()
    # CPU while flying (the tlog's window) per simulated second
    return dict(rtf=rtf, sim=simt, outcome=s["outcome"], cpu_per_sim_s=(cpu_ap + cpu_sim) / simt,
                cpu_ap=cpu_ap / simt, cpu_sim=cpu_sim / simt,
                mavsdk_msgs=n, autopinned=pinned, sim_summary=sim_lines[-1] if sim_lines else "")


def realtime_cpu(seconds=6.0):
    """CPU share of uqh-sitl and uqh-autopilot in lockstep at --speed 1 (the vehicle on
    the ground): busy-waiting must not start there."""
    from sitl import free_port
    p_sim, p_gcs = free_port(), free_port()
    py = sys.executable
    with tempfile.TemporaryDirectory() as d:
        ap = subprocess.Popen([py, "-m", "autopilot", "--sim", f"udpin:127.0.0.1:{p_sim}", "--storage", d,
                               "--gcs", f"udpout:127.0.0.1:{p_gcs}"], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)
        sim = subprocess.Popen([py, "-m", "uqh_sitl.runner.process", "--autopilot", f"udpout:127.0.0.1:{p_sim}",
                                "--scenario", SCN, "--speed", "1"], stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL)
        try:
            time.sleep(3.0)                       # start-up (imports, JIT cache) out of the figure
            a0, s0, w0 = cpu_s(ap.pid), cpu_s(sim.pid), time.monotonic()
            time.sleep(seconds)
            a1, s1, w1 = cpu_s(ap.pid), cpu_s(sim.pid), time.monotonic()
        finally:
            for p in (ap, sim):
                p.terminate()
                p.wait(5)
    return 100 * (s1 - s0) / (w1 - w0), 100 * (a1 - a0) / (w1 - w0)


def mavsdk_upload(n=500):
    from mavsdk import ComponentType, Configuration, Mavsdk, log_subscribe
    from mavsdk.plugins.mission_raw import MissionItem, MissionRaw
    from autopilot.common.frames import GeoOrigin
    from sitl import Sitl, free_port
    log_subscribe(lambda *a: True)
    o = GeoOrigin(48.6656, 6.1557, 200)
    items = [MissionItem(0, 6, 16, 1, 1, 0, 0, 0, 0, int(o.lat_deg * 1e7), int(o.lon_deg * 1e7), 0, 0)]
    for i in range(1, n):
        lat, lon = o.to_latlon(10 * i, 5 * (i % 7))
        items.append(MissionItem(i, 6, 16, 0, 1, 0, 0, 0, 0, int(round(lat * 1e7)), int(round(lon * 1e7)), 10, 0))
    port = free_port()
    with tempfile.TemporaryDirectory() as d, Sitl(d, sim=False, gcs_ports=[port]):
        m = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        try:
            m.add_any_connection(f"udpin://127.0.0.1:{port}")
            sysm = m.first_autopilot(15.0)
            mr = MissionRaw(sysm)
            t0 = time.perf_counter()
            mr.upload_mission(items)
            t1 = time.perf_counter()
            down = mr.download_mission()
            t2 = time.perf_counter()
        finally:
            m.destroy()
    same = [(i.x, i.y, i.z) for i in down[1:]] == [(i.x, i.y, i.z) for i in items[1:]]
    return t1 - t0, t2 - t1, same


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=1, help="runs of each configuration (the best is shown)")
    ap.add_argument("--skip-upload", action="store_true")
    a = ap.parse_args()
    cores = sorted(os.sched_getaffinity(0))
    with open("/proc/loadavg") as f:
        load = f.read().split()[0]
    print(f"paper-2 over UDP, --speed max, {len(cores)} cores, load average {load} at start")
    print(f"  {'configuration':62s} {'real time':>10s}  {'CPU s per sim s':>15s}")
    runs = [("uqh-gcs fly (sim+autopilot pinned to one core, its default)", lambda: fly_rtf(True)),
            ("uqh-gcs fly, unpinned", lambda: fly_rtf(False)),
            ("by hand, no --cpu, MAVSDK client attached", lambda: by_hand_rtf(False, True, cores)),
            ("by hand, both --cpu on one core, MAVSDK client attached", lambda: by_hand_rtf(True, True, cores)),
            ("by hand, no --cpu, no MAVSDK", lambda: by_hand_rtf(False, False, cores))]
    for what, fn in runs:
        best = None
        for _ in range(a.repeats):
            r = fn()
            if best is None or r["rtf"] > best["rtf"]:
                best = r
        cpu = f"{best['cpu_per_sim_s']:.3f}" if "cpu_per_sim_s" in best else "-"
        extra = f"  (MAVSDK got {best['mavsdk_msgs']} messages)" if best.get("mavsdk_msgs") else ""
        extra += "  [autopilot chose its core]" if best.get("autopinned") else ""
        print(f"  {what:62s} {best['rtf']:9.1f}x  {cpu:>15s}  {best['outcome']}{extra}   target >= 25x",
              flush=True)
    sim_pct, ap_pct = realtime_cpu()
    print(f"--speed 1 (lockstep at 250 Hz, on the ground): uqh-sitl {sim_pct:.0f} % CPU, "
          f"uqh-autopilot {ap_pct:.0f} % CPU")
    if not a.skip_upload:
        up, down, same = mavsdk_upload()
        print(f"MAVSDK MissionRaw, 500 items: upload {up:.2f} s, download {down:.2f} s, "
              f"{'identical' if same else 'DIFFERENT'}")


if __name__ == "__main__":
    main()
