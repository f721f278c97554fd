"""Campaign throughput (issue 15): the local pool on 1 and 2 workers, Ray and Dask on
local clusters, on the same spec; runs/hour, the overhead against the sum of the single
runs' wall times, and whether every engine gives the same rows.

    python bench/campaign_engines.py [SPEC] [--engines local1,local2,ray,dask] [--out DIR]

overhead = campaign wall time x workers / sum of the runs' own wall times (task_wall_s:
scenario, flight, summary and judge) - 1: what the pool, the store and the engine cost,
plus any imbalance at the tail. The machine is shared: the load (uptime) is printed with
the figures, and the figures are only comparable within one invocation.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import pyarrow.parquet as pq  # noqa: E402

from uqh_sitl.campaign.cli import run_campaign  # noqa: E402
from uqh_sitl.campaign.runner import comparable  # noqa: E402
from uqh_sitl.campaign.spec import load_spec  # noqa: E402


def load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("spec", nargs="?", default=str(Path(__file__).parent / "specs" / "throughput.yaml"))
    ap.add_argument("--engines", default="local1,local2,ray,dask")
    ap.add_argument("--out", help="keep the results files here (default: a temporary folder)")
    args = ap.parse_args(argv)
    spec = load_spec(args.spec)
    out = Path(args.out or tempfile.mkdtemp(prefix="campaign-bench-"))
    out.mkdir(parents=True, exist_ok=True)
    print(f"spec {args.spec}: {len(spec.tasks)} runs; cores {os.cpu_count()}; load {load()}")
    ref_rows, res = None, {}
    for e in args.engines.split(","):
        engine, workers = ("local", int(e[5:])) if e.startswith("local") else (e, 2)
        f = out / f"{e}.parquet"
        for p in (f, f.with_name(f.name + ".parts")):
            if p.is_file():
                p.unlink()
        l0 = load()
        t0 = time.perf_counter()
        try:
            r = run_campaign(spec, f, engine=engine, workers=workers, progress=False)
        except Exception as ex:
            print(f"{e:7s}: not run ({type(ex).__name__}: {ex})")
            continue
        wall = time.perf_counter() - t0     # including the cluster's start and stop
        rows = pq.read_table(f).to_pylist()
        sum_task = sum(x["task_wall_s"] for x in rows)
        sum_flight = sum(x["wall_time_s"] for x in rows)
        same = None
        if ref_rows is None:
            ref_rows = [comparable(x) for x in rows]
        else:
            same = [comparable(x) for x in rows] == ref_rows
        res[e] = n_h = len(rows) / wall * 3600
        print(f"{e:7s}: {len(rows)} rows, {workers} workers, batch {r['batch']}: {wall:6.1f} s wall "
              f"({r['wall_s']:.1f} s in the engine loop), {n_h:6.0f} runs/h; sum of runs {sum_task:.1f} s "
              f"(flights alone {sum_flight:.1f} s); overhead {wall * workers / sum_task - 1:+.1%}; "
              f"rows identical to the first engine: {'-' if same is None else same}; load {l0} -> {load()}")
        print(f"{'':9s}first rows after {r['first_rows_s']:.1f} s (the engine's start and a first batch); "
              f"from there {r['steady_runs_per_h'] or 0:.0f} runs/h")
    if "local1" in res and "local2" in res:
        print(f"local pool 2 workers / 1 worker: {res['local2'] / res['local1']:.2f}x the runs per hour")
    for e in ("ray", "dask"):
        if e in res and "local2" in res:
            print(f"{e} / local pool (2 workers): {res[e] / res['local2']:.2f}x the runs per hour")
    print(f"results in {out}")


if __name__ == "__main__":
    main()
