"""The endpoint's price in the lockstep, and its messages bit for bit (issue 14): the
in-memory vehicle (tests/vehicle.py: FlightStack, VehicleServer, SimPort, the plant)
takes off in GUIDED, every stream group asked at 10 Hz, and flies 20 s of sim time to a
position target with the ground station's heartbeat. Prints the CPU seconds per
simulated second of that flight and a digest of every byte the vehicle sent to the
ground station; with --against DIR, the same from another source tree (e.g. the branch
point, extracted with `git archive`), alternating, so both see the same load.

    python bench/endpoint_cost.py [REPEATS] [--against DIR]
"""
import argparse
import json
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

CHILD = r"""
import hashlib, json, sys, time
sys.path[:0] = [sys.argv[1], sys.argv[1] + "/tests"]
from vehicle import Vehicle
from autopilot.mavlink.dialect import mav
v = Vehicle("paper-2")
v.send(mav.MAVLink_request_data_stream_message(1, 1, mav.MAV_DATA_STREAM_ALL, 10, 1))
v.guided_takeoff(10.0)
v.send(mav.MAVLink_set_position_target_local_ned_message(0, 1, 1, mav.MAV_FRAME_LOCAL_OFFSET_NED, 0xFF8,
                                                         30.0, 20.0, 0.0, 0, 0, 0, 0, 0, 0, 0, 0))
c0 = time.process_time()
v.step_with_heartbeats(20.0)
cpu = time.process_time() - c0
print(json.dumps({"cpu_per_sim_s": cpu / 20.0, "sent": len(v.sent_bytes),
                  "digest": hashlib.sha256(b"".join(v.sent_bytes)).hexdigest()[:16]}))
"""


def run(tree):
    env = dict(os.environ, PYTHONPATH=tree)
    r = subprocess.run([sys.executable, "-c", CHILD, tree], env=env, capture_output=True, text=True, timeout=900)
    if r.returncode != 0:
        raise SystemExit(f"endpoint_cost: {tree}: {r.stderr.strip().splitlines()[-1] if r.stderr else r.returncode}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("repeats", nargs="?", type=int, default=3)
    ap.add_argument("--against", metavar="DIR", help="another source tree, run alternately")
    a = ap.parse_args()
    if a.repeats < 1:
        ap.error("REPEATS must be at least 1")
    trees = [("this tree", ROOT)] + ([("against", os.path.abspath(a.against))] if a.against else [])
    res = {name: [] for name, _ in trees}
    for _ in range(a.repeats):
        for name, tree in trees:
            res[name].append(run(tree))
    for name, rs in res.items():
        best = min(r["cpu_per_sim_s"] for r in rs)
        print(f"{name:10s} {best * 1000:7.1f} ms CPU per sim s (best of {len(rs)})  "
              f"{rs[0]['sent']} messages, digest {rs[0]['digest']}")
    if a.against:
        same = {r["digest"] for rs in res.values() for r in rs}
        print("messages identical" if len(same) == 1 else "messages DIFFER")
        return 0 if len(same) == 1 else 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
