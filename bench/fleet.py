"""`uqh-gcs fly --count N` at --speed max (issue 17: "the speed per vehicle no worse than
1/N of one"): flies --count 1, 2 and 4 in turn, in the same run, and prints for each
vehicle its simulated seconds per wall second beside 1/N of one vehicle's figure.

Two figures per vehicle:
- in flight: sim time over wall time from the first advance of the sim clock to the
  last sample, both read from the vehicle's flight.tlog (ATTITUDE time_boot_ms and the
  tlog's receive times), as bench/sitl_rtf.py measures it;
- the job: summary.json's sim_time_s over wall_time_s (start-up, upload, flight and
  the report with its pictures);

and, for the fleet, the CPU seconds all its processes used (the fleet process, each
vehicle's ground station, simulator and autopilot) per simulated second per vehicle:
the figure a shared machine does not bend (a fleet's 3 N processes take a larger share
of a loaded machine than one vehicle's 3, which flatters its wall-clock figures).

    python bench/fleet.py [--scenario paper-1] [--counts 1,2,4] [--repeats 1] [--instance K]

The machine is shared: the load average is printed beside the figures, which are
measurements, not limits.
"""
import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))
from sitl_rtf import tlog_window  # noqa: E402


def fly_fleet(scenario: str, count: int, first: int, out: Path) -> list[dict]:
    """One `uqh-gcs fly --count N` -> [{rtf_flight, rtf_job, outcome}] per vehicle."""
    cmd = [sys.executable, "-m", "groundstation.cli", "fly", scenario, "--speed", "max", "--count", str(count),
           "--instance", str(first), "--out", str(out)]
    t0, cpu0 = time.perf_counter(), _children_cpu()
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=ROOT)
    wall, cpu = time.perf_counter() - t0, _children_cpu() - cpu0   # every waited-for descendant
    if r.returncode != 0:
        sys.exit(f"bench/fleet.py: --count {count} ended with {r.returncode}: {r.stderr.strip()[-500:]}")
    folders = [out] if count == 1 else [out / f"vehicle-{i}" for i in range(1, count + 1)]
    rows = []
    for f in folders:
        s = json.loads((f / "summary.json").read_text())
        w0, w1, s0, s1 = tlog_window(f / "flight.tlog")
        rows.append({"rtf_flight": (s1 - s0) / (w1 - w0), "rtf_job": s["sim_time_s"] / s["wall_time_s"],
                     "outcome": s["outcome"], "wall": wall, "sim": s["sim_time_s"]})
    for row in rows:
        row["cpu_per_sim"] = cpu / sum(r["sim"] for r in rows)
    return rows


def _children_cpu() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="paper-1")
    ap.add_argument("--counts", default="1,2,4")
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--instance", type=int, default=60, help="first instance (its ports must be free)")
    args = ap.parse_args()
    counts = [int(c) for c in args.counts.split(",")]
    print(f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f} at the start; {args.scenario}, "
          f"--speed max, instances from {args.instance}")
    print(f"{'rep':>3} {'N':>2} {'load':>5} {'wall s':>6}  {'sim s / wall s per vehicle, in flight':40s} "
          f"{'1/N of one':>10} {'worst/(1/N)':>11} {'CPU s/sim s':>11}  job figure per vehicle")
    os.environ.setdefault("PYTHONPATH", str(ROOT))      # the children run this tree's code
    with tempfile.TemporaryDirectory(prefix="uqh-fleet-bench-") as tmp:
        for rep in range(1, args.repeats + 1):
            one = None
            for n in counts:
                load = os.getloadavg()[0]
                rows = fly_fleet(args.scenario, n, args.instance, Path(tmp) / f"r{rep}-n{n}")
                flight = [r["rtf_flight"] for r in rows]
                job = ", ".join(f"{r['rtf_job']:5.2f}" for r in rows)
                if n == 1:
                    one = flight[0]
                share = one / n if one is not None else float("nan")
                print(f"{rep:>3} {n:>2} {load:5.2f} {rows[0]['wall']:6.1f}  "
                      f"{', '.join(f'{x:5.2f}' for x in flight):40s} {share:10.2f} {min(flight) / share:11.2f} "
                      f"{rows[0]['cpu_per_sim']:11.3f}  "
                      f"{job}"
                      + ("" if all(r["outcome"] == "goal_reached" for r in rows) else "  (not all reached the goal)"),
                      flush=True)


if __name__ == "__main__":
    main()
