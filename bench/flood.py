"""A flood of random datagrams on one ground-station link, and what the others still get:
uqh-autopilot and uqh-sitl (paper-2, --speed 1) on loopback, a TCP client (tcpin) that
counts the vehicle's HEARTBEATs and its sim time (ATTITUDE time_boot_ms) for S seconds
quiet, then S seconds while random bytes (30 % with a MAVLink 2 start and header) go at
full rate to a udpin port, plus any STATUSTEXT. The vehicle is on the ground, disarmed.

    python bench/flood.py [--seconds 8] [--flooders 1]

Run it against another tree with PYTHONPATH=DIR (the processes then run that tree's code).
"""
import argparse
import os
import random
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from pymavlink import mavutil  # noqa: E402
from sitl import free_port  # noqa: E402


FLOOD = """
import random, socket, sys, time
port, seconds = int(sys.argv[1]), float(sys.argv[2])
rnd = random.Random(3)
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
blobs = []
for _ in range(3000):
    b = rnd.randbytes(rnd.randint(1, 600))
    if rnd.random() < 0.3:
        b = bytes([0xFD, rnd.randint(0, 255), 0, 0, 0, 255, 190]) + rnd.randbytes(3) + b
    blobs.append(b)
n, end = 0, time.monotonic() + seconds
while time.monotonic() < end:
    for b in blobs:
        s.sendto(b, ("127.0.0.1", port))
    n += len(blobs)
print(n)
"""


def window(c, seconds):
    hb, t_first, t_last, texts = 0, None, None, []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        m = c.recv_match(type=["HEARTBEAT", "ATTITUDE", "STATUSTEXT"], blocking=True, timeout=0.2)
        if m is None or m.get_srcSystem() != 1:
            continue
        if m.get_type() == "HEARTBEAT":
            hb += 1
        elif m.get_type() == "ATTITUDE":
            t_first = m.time_boot_ms if t_first is None else t_first
            t_last = m.time_boot_ms
        else:
            texts.append(m.text)
        if int(time.monotonic() * 2) % 2 == 0:
            c.mav.heartbeat_send(6, 8, 0, 0, 0)
    sim_s = (t_last - t_first) / 1000 if t_first is not None else 0.0
    return hb / seconds, sim_s / seconds, texts


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=8.0)
    ap.add_argument("--flooders", type=int, default=1, help="flooding processes")
    a = ap.parse_args()
    sim_port, tcp_port, udp_port = free_port(), free_port(), free_port()
    py = sys.executable
    with tempfile.TemporaryDirectory() as d:
        apr = subprocess.Popen([py, "-m", "autopilot", "--sim", f"udpin:127.0.0.1:{sim_port}", "--storage", d,
                                "--gcs", f"tcpin:127.0.0.1:{tcp_port}", "--gcs", f"udpin:127.0.0.1:{udp_port}"],
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        sim = subprocess.Popen([py, "-m", "uqh_sitl.process", "--autopilot", f"udpout:127.0.0.1:{sim_port}",
                                "--scenario", "paper-2", "--speed", "1"],
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            for _ in range(100):        # the autopilot's start-up takes a few seconds here
                try:
                    c = mavutil.mavlink_connection(f"tcp:127.0.0.1:{tcp_port}", source_system=255,
                                                   autoreconnect=False)
                    break
                except OSError:
                    time.sleep(0.2)
            c.wait_heartbeat(timeout=20)
            quiet = window(c, a.seconds)
            fls = [subprocess.Popen([py, "-c", FLOOD, str(udp_port), str(a.seconds)], stdout=subprocess.PIPE,
                                    text=True) for _ in range(a.flooders)]
            loud = window(c, a.seconds)
            n = sum(int(fl.communicate(timeout=30)[0]) for fl in fls)
            after = window(c, 3.0)
            print(f"quiet: {quiet[0]:.2f} HEARTBEAT/s, sim time {quiet[1]:.2f} s per s")
            print(f"flood ({n / a.seconds:.0f} datagrams/s): {loud[0]:.2f} HEARTBEAT/s, "
                  f"sim time {loud[1]:.2f} s per s, STATUSTEXT {loud[2]}")
            print(f"after: {after[0]:.2f} HEARTBEAT/s, sim time {after[1]:.2f} s per s, STATUSTEXT {after[2]}; "
                  f"autopilot {'alive' if apr.poll() is None else 'exited ' + str(apr.returncode)}")
        finally:
            for p in (sim, apr):
                p.terminate()
                try:
                    p.wait(5)
                except subprocess.TimeoutExpired:
                    p.kill()


if __name__ == "__main__":
    main()
