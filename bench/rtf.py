"""(a) Real-time factor of `uqh-sitl run` on paper-2: 1 kHz RK4 physics, 250 Hz control.

Prints the simulation loop's sim time / wall time (interpreter start-up and plotting
excluded), the whole command's figure beside it, and the same loop with the plant
kernel interpreted (UQH_NO_NUMBA=1), which is why numba is a dependency.

    python bench/rtf.py [REPEATS]
"""
import json
import os
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))

LOOP = r"""
import json, sys
from uqh_sitl.run import run_scenario
from uqh_sitl.scenario import load_scenario
scn = load_scenario("paper-2")
run_scenario(scn)          # warm-up: JIT cache load, imports
best = None
for _ in range(int(sys.argv[1])):
    r = run_scenario(scn)
    f = r.sim_time_s / r.wall_time_s
    best = f if best is None or f > best else best
print(json.dumps({"rtf": best, "sim_s": r.sim_time_s}))
"""


def loop_rtf(repeats, env=None):
    out = subprocess.run([sys.executable, "-c", LOOP, str(repeats)], capture_output=True,
                         text=True, env=env, check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main():
    repeats = int(sys.argv[1]) if len(sys.argv) > 1 else 5
    loop = loop_rtf(repeats)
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
    print(f"paper-2, {sim:.1f} s simulated, physics 1 kHz RK4, control 250 Hz (best of {repeats})")
    print(f"  {'what':44s} {'real-time factor':>16s}")
    print(f"  {'simulation loop (uqh-sitl run)':44s} {loop['rtf']:15.0f}x   target >= 100x")
    print(f"  {'whole command incl. start-up, report, plots':44s} {sim / whole:15.0f}x   ({whole:.2f} s)")
    print(f"  {'whole command, --no-plots':44s} {sim / whole_np:15.0f}x   ({whole_np:.2f} s)")
    print(f"  {'loop with the plant kernel interpreted':44s} {interp['rtf']:15.1f}x")
    print("  references quoted in the issue (not measured here): ArduCopter SITL ~80-100x, "
          "RotorPy at 1 kHz ~0.5x")


if __name__ == "__main__":
    main()
