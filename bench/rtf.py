"""(a) Real-time factor of `uqh-sitl run` on paper-2: 1 kHz RK4 physics, 250 Hz control.

Prints the simulation loop's sim time / wall time and sim time / process CPU time (the
machine is shared: CPU time is disturbed less by other loads; interpreter start-up and
plotting excluded), the loop with the IMU handed to the flight stack at every step, the
whole command's figure, and the loop with the plant kernel interpreted
(UQH_NO_NUMBA=1), which is why numba is a dependency.

    python bench/rtf.py [REPEATS] [--against DIR]

--against DIR runs the same loop from another source tree (e.g. the previous commit
extracted with `git archive`), alternating with this one, so both see the same load.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)

LOOP = r"""
import inspect, json, sys, time
try:
    from uqh_sitl.runner.run import run_scenario
    from uqh_sitl.scenarios.scenario import load_scenario
except ImportError:              # --against a tree from before uqh_sitl's folders (issue 14)
    from uqh_sitl.run import run_scenario
    from uqh_sitl.scenario import load_scenario
scn = load_scenario("paper-2")
kw = {"imu_every_step": True} if sys.argv[2] == "imu" else {}
if kw and "imu_every_step" not in inspect.signature(run_scenario).parameters:
    print(json.dumps(None)); sys.exit()
run_scenario(scn, **kw)          # warm-up: JIT cache load, imports
best = best_cpu = None
for _ in range(int(sys.argv[1])):
    c0 = time.process_time()
    r = run_scenario(scn, **kw)
    cpu = time.process_time() - c0
    f, fc = r.sim_time_s / r.wall_time_s, r.sim_time_s / cpu
    best = f if best is None or f > best else best
    best_cpu = fc if best_cpu is None or fc > best_cpu else best_cpu
print(json.dumps({"rtf": best, "cpu_rtf": best_cpu, "sim_s": r.sim_time_s}))
"""


def loop_rtf(repeats, tree=ROOT, mode="", env=None):
    env = dict(env or os.environ, PYTHONPATH=tree)
    out = subprocess.run([sys.executable, "-c", LOOP, str(repeats), mode], capture_output=True,
                         text=True, env=env, check=True, cwd=tree).stdout
    return json.loads(out.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("repeats", nargs="?", type=int, default=5)
    ap.add_argument("--against", metavar="DIR", help="another source tree to measure alternately")
    a = ap.parse_args()
    with open("/proc/loadavg") as f:
        load = f.read().split()[0]
    if a.against:
        rounds = {"this tree": [], a.against: []}
        for _ in range(a.repeats):
            for tree, key in ((ROOT, "this tree"), (a.against, a.against)):
                rounds[key].append(loop_rtf(2, tree))
        print(f"paper-2, `uqh-sitl run` loop, best of {2 * a.repeats} runs each, alternating (load average {load})")
        for key, rs in rounds.items():
            print(f"  {key:40s} {max(r['rtf'] for r in rs):6.0f}x wall   {max(r['cpu_rtf'] for r in rs):6.0f}x CPU")
        return
    loop = loop_rtf(a.repeats)
    imu = loop_rtf(a.repeats, mode="imu")
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        subprocess.run(["uqh-sitl", "run", "paper-2", "--out", d], check=True, capture_output=True)
        whole = time.perf_counter() - t0
        t0 = time.perf_counter()
        subprocess.run(["uqh-sitl", "run", "paper-2", "--out", d, "--no-plots"], check=True,
                       capture_output=True)
        whole_np = time.perf_counter() - t0
    interp = loop_rtf(1, env=dict(os.environ, UQH_NO_NUMBA="1"))
    sim = loop["sim_s"]
    print(f"paper-2, {sim:.1f} s simulated, physics 1 kHz RK4, control 250 Hz (best of {a.repeats}, "
          f"load average {load})")
    print(f"  {'what':52s} {'wall':>8s} {'CPU time':>9s}")
    print(f"  {'simulation loop (uqh-sitl run)':52s} {loop['rtf']:7.0f}x {loop['cpu_rtf']:8.0f}x   target >= 150x")
    if imu:
        print(f"  {'the same with the IMU at every step':52s} {imu['rtf']:7.0f}x {imu['cpu_rtf']:8.0f}x")
    print(f"  {'whole command incl. start-up, report, plots':52s} {sim / whole:7.0f}x {'':9s} ({whole:.2f} s)")
    print(f"  {'whole command, --no-plots':52s} {sim / whole_np:7.0f}x {'':9s} ({whole_np:.2f} s)")
    print(f"  {'loop with the plant kernel interpreted':52s} {interp['rtf']:7.1f}x {interp['cpu_rtf']:8.1f}x")
    print("  references quoted in the issue (not measured here): ArduCopter SITL ~80-100x, "
          "RotorPy at 1 kHz ~0.5x")


if __name__ == "__main__":
    main()
