"""The lockstep through a lossy sim link (docs/contract.md §3): uqh-sitl and
uqh-autopilot with a UDP proxy between them that drops (and optionally duplicates and
delays) datagrams in both directions; the real-time factor the lockstep keeps at
--speed 1 and --speed max, measured by a ground station from ATTITUDE time_boot_ms
over its wall clock (the vehicle on the ground, disarmed).

    python bench/sim_loss.py [--seconds S] [--losses 0,0.05,0.1,0.3]

The proxy is tests/tools/lossproxy.py (the robustness tools' proxy). Run it against
another tree with PYTHONPATH=DIR (the processes then run that tree's code).
"""
import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from tools.lossproxy import LossProxy  # noqa: E402
from sitl import connect, free_port, recv  # noqa: E402


def measure(loss: float, speed: str, seconds: float, dup: float = 0.0, reorder: float = 0.0):
    ap_port, gcs_port = free_port(), free_port()
    py = sys.executable
    with tempfile.TemporaryDirectory() as d:
        proxy = LossProxy(ap_port, drop=loss, dup=dup, reorder=reorder, seed=1).start()
        ap = subprocess.Popen([py, "-m", "autopilot", "--sim", f"udpin:127.0.0.1:{ap_port}", "--storage", d,
                               "--gcs", f"udpout:127.0.0.1:{gcs_port}"], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)
        sim = subprocess.Popen([py, "-m", "uqh_sitl.runner.process", "--autopilot", f"udpout:127.0.0.1:{proxy.vehicle_port}",
                                "--scenario", "paper-2", "--speed", speed], stdout=subprocess.PIPE,
                               stderr=subprocess.DEVNULL, text=True)
        try:
            c = connect(gcs_port, timeout=30)
            recv(c, "ATTITUDE", 20, lambda m: m.time_boot_ms > 1000)       # past the start
            a = recv(c, "ATTITUDE", 5)
            w0 = time.monotonic()
            time.sleep(seconds)
            c.recv_match(blocking=False)
            while c.recv_match(blocking=False) is not None:               # the latest sample
                pass
            b = recv(c, "ATTITUDE", 5)
            w1 = time.monotonic()
            c.close()
        finally:
            stats = proxy.stats
            proxy.stop()
            for p in (ap, sim):
                p.terminate()
            out = sim.communicate(timeout=10)[0]
            ap.wait(5)
    resends = out.split("resends ")[1].split(",")[0] if "resends " in out else "?"
    return (b.time_boot_ms - a.time_boot_ms) / 1000.0 / (w1 - w0), stats, resends


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=8.0)
    ap.add_argument("--losses", default="0,0.05,0.1,0.3")
    a = ap.parse_args()
    with open("/proc/loadavg") as f:
        load = f.read().split()[0]
    print(f"sim link through a lossy proxy (both directions), {a.seconds:g} s each, load average {load}")
    print(f"  {'loss':>5s} {'speed':>5s} {'real-time factor':>17s} {'dropped down/up':>16s} {'resends':>8s}")
    for loss in (float(x) for x in a.losses.split(",")):
        for speed in ("1", "max"):
            rtf, st, resends = measure(loss, speed, a.seconds)
            print(f"  {loss:5.0%} {speed:>5s} {rtf:16.2f}x {st['down']['dropped']:>7d}/{st['up']['dropped']:<8d} "
                  f"{resends:>8s}", flush=True)
    rtf, st, resends = measure(0.05, "max", a.seconds, dup=0.05, reorder=0.1)
    print(f"    5% + 5 % duplicated + 10 % delayed 5-80 ms, max: {rtf:.2f}x, resends {resends}")


if __name__ == "__main__":
    main()
