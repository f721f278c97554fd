"""The simulator and autopilot processes over a real sim link (docs/contract.md §3): flags
refused in one line, exchange rates that are not whole milliseconds, a lossy link that
still flies the lossless flight, a stranger on the simulator port ignored."""
import socket
import subprocess
import sys
import time

import pytest

from autopilot.common.messages import ImuSample, Measurement
from autopilot.mavlink.simlink import FastCodec
from groundstation.fly import fly
from groundstation.formats import read_plan
from tools.lossproxy import LossProxy
from sitl import connect, free_port, recv
from uqh_sitl.scenarios.scenario import bundled_scenario_path

pytestmark = pytest.mark.process
PY = sys.executable


def sim_cmd(*args):
    return subprocess.run([PY, "-m", "uqh_sitl.runner.process", *args], capture_output=True, text=True, timeout=60)


@pytest.mark.parametrize("args, needle", [
    (["--exchange-hz", "300"], "not a whole number of microseconds"),
    (["--exchange-hz", "0"], "--exchange-hz"),
    (["--exchange-hz", "abc"], "--exchange-hz"),
    (["--physics-hz", "-1"], "--physics-hz"),
    (["--battery-pct", "0"], "--battery-pct"),
    (["--battery-pct", "120"], "--battery-pct"),
    (["--battery-drain", "nan"], "--battery-drain"),
    (["--position-lost-at", "-2"], "--position-lost-at"),
    (["--position-lost-for", "3"], "needs --position-lost-at"),
    (["--speed", "0"], "--speed"),
])
def test_bad_simulator_flags_are_one_line_exit_2(args, needle):
    p = sim_cmd(*args)
    assert p.returncode == 2, (p.returncode, p.stderr)
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("uqh-sitl: error:") and needle in lines[0], p.stderr


class Procs:
    """uqh-autopilot and uqh-sitl started by hand; always stopped."""

    def __init__(self):
        self.procs = []

    def start(self, args):
        if args[0] == "autopilot" and "--storage" not in args:
            args = [*args, "--no-storage"]     # persist nothing in the working folder (hermetic)
        p = subprocess.Popen([PY, "-m", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.procs.append(p)
        return p

    def stop(self):
        for p in self.procs:
            if p.poll() is None:
                p.terminate()
        out = []
        for p in self.procs:
            try:
                o, e = p.communicate(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                o, e = p.communicate(timeout=5)
            out.append((p.returncode, o, e))
        return out


def test_an_exchange_rate_of_400_hz_runs_the_lockstep():
    """2500 us steps: time crosses the link in microseconds (HIL_SENSOR), so the
    lockstep no longer stalls at step 0 for rates that are not whole milliseconds."""
    sim_port, gcs_port = free_port(), free_port()
    procs = Procs()
    try:
        procs.start(["autopilot", "--sim", f"udpin:127.0.0.1:{sim_port}", "--gcs", f"udpout:127.0.0.1:{gcs_port}"])
        procs.start(["uqh_sitl.runner.process", "--autopilot", f"udpout:127.0.0.1:{sim_port}", "--scenario", "paper-1",
                     "--speed", "4", "--exchange-hz", "400"])
        c = connect(gcs_port)
        first = recv(c, "ATTITUDE", 10)
        later = recv(c, "ATTITUDE", 20, lambda m: m.time_boot_ms >= first.time_boot_ms + 2000)
        assert first is not None and later is not None, "sim time does not advance at 400 Hz"
        c.close()
    finally:
        results = procs.stop()
    assert all(rc == 0 for rc, _, _ in results), results
    sim_out = results[1][1]
    assert "stopped at t=" in sim_out and "resends" in sim_out


def fly_by_hand(tmp, loss=None):
    """paper-1 at --speed max with uqh-sitl and uqh-autopilot started by hand (optionally
    with a LossProxy between them) and `uqh-gcs fly --connect`: -> (truth log lines,
    summary, proxy stats, autopilot stdout, simulator stdout)."""
    tmp.mkdir()
    plan = read_plan(str(bundled_scenario_path("paper-1")))
    ap_port, gcs_port = free_port(), free_port()
    procs = Procs()
    proxy = LossProxy(ap_port, **loss, seed=5).start() if loss else None
    stats = None
    try:
        procs.start(["autopilot", "--sim", f"udpin:127.0.0.1:{ap_port}", "--gcs", f"udpout:127.0.0.1:{gcs_port}",
                     "--storage", str(tmp / "st")])
        to = proxy.vehicle_port if proxy else ap_port
        procs.start(["uqh_sitl.runner.process", "--autopilot", f"udpout:127.0.0.1:{to}", "--scenario", "paper-1",
                     "--speed", "max", "--wait-armed", "--log", str(tmp / "truth.csv")])
        summary = fly(plan, tmp / "out", speed="max", connect=f"udpin:127.0.0.1:{gcs_port}", connect_timeout=30)
        if proxy:
            stats = proxy.stats
    finally:
        if proxy:
            proxy.stop()
        results = procs.stop()
    assert all(rc == 0 for rc, _, _ in results), results
    return (tmp / "truth.csv").read_text().splitlines(), summary, stats, results[0][1], results[1][1]


def count(out, name):
    return int(out.split(f"{name} ")[1].split(",")[0])


def test_a_lossy_sim_link_flies_the_lossless_flight(tmp_path):
    """Through a proxy that drops 10 %, duplicates 5 % and delays 10 % of the datagrams in
    both directions, paper-1 at --speed max is the same flight as without loss: the
    simulator's truth logs are identical, line for line (the lockstep re-sends; late
    copies are recognised and dropped)."""
    ref, s0, _, _, _ = fly_by_hand(tmp_path / "a")
    got, s1, stats, ap_out, sim_out = fly_by_hand(tmp_path / "b", dict(drop=0.1, dup=0.05, reorder=0.1))
    assert s0["outcome"] == s1["outcome"] == "goal_reached"
    assert stats["down"]["dropped"] > 100 and stats["up"]["dropped"] > 100 and stats["down"]["delayed"] > 100
    # both logs run on after the landing until the processes are stopped: compare the
    # common part, which holds the whole flight (50 rows per second)
    n = min(len(ref), len(got))
    assert n > 50 * (s0["sim_time_s"] - 0.5), (n, s0["sim_time_s"])
    assert ref[:n] == got[:n]
    assert count(sim_out, "resends") > 100, sim_out
    assert count(ap_out, "stale") > 0 and count(ap_out, "restarts") == 0, ap_out


def test_a_stranger_on_the_simulator_port_changes_nothing(tmp_path):
    """While the real simulator flies, another sender floods the autopilot's sim port
    with valid sensor steps (100 m away) and a far GPS_GLOBAL_ORIGIN: the vehicle keeps
    the simulator's origin and position, and counts the stranger."""
    from pymavlink.dialects.v20 import ardupilotmega as mav
    sim_port, gcs_port = free_port(), free_port()
    procs = Procs()
    stranger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        procs.start(["autopilot", "--sim", f"udpin:127.0.0.1:{sim_port}", "--gcs", f"udpout:127.0.0.1:{gcs_port}"])
        procs.start(["uqh_sitl.runner.process", "--autopilot", f"udpout:127.0.0.1:{sim_port}", "--scenario", "paper-1",
                     "--speed", "2"])
        c = connect(gcs_port)
        home = recv(c, "HOME_POSITION", 10)
        assert home is not None
        codec, out = FastCodec(200, 1), mav.MAVLink(None, 200, 1)
        far = mav.MAVLink_gps_global_origin_message(0, 0, 0, 0).pack(out)
        for k in range(2000):
            data = codec.sensors(4000 * k, Measurement(0, 100.0, 100.0, 50.0), ImuSample())
            stranger.sendto((far if k % 10 == 0 else b"") + data, ("127.0.0.1", sim_port))
        time.sleep(0.2)      # let the autopilot read them (the flood has no reply to wait for)
        pos = recv(c, "LOCAL_POSITION_NED", 5)
        hp = recv(c, "HOME_POSITION", 5)
        c.mav.command_long_send(1, 1, mav.MAV_CMD_REQUEST_MESSAGE, 0, mav.MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0)
        hp = recv(c, "HOME_POSITION", 5) or hp
        assert abs(pos.x - 20.0) < 1.0 and abs(pos.y - 5.0) < 1.0 and abs(pos.z) < 0.5    # paper-1's start (5, 20)
        assert (hp.latitude, hp.longitude) == (home.latitude, home.longitude)
        c.close()
    finally:
        stranger.close()
        results = procs.stop()
    ap_out = results[0][1]
    assert int(ap_out.split("strangers ")[1].split(",")[0]) >= 1000, ap_out
