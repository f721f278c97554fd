"""A campaign killed half-way (SIGKILL to its process group: the CLI and its pool) and
restarted ends with exactly N rows, none flown twice (issue 15).

    python bench/campaign_resume.py [N] [--workers 2] [--out DIR]

It flies N random fields (40 s each at most) with `uqh-sitl campaign run`, kills it once
the part files hold N/2 rows, counts the rows kept, restarts the same command, and
checks: N rows, N distinct keys, the restart flew exactly N - kept runs, and the rows
flown before the kill equal a fresh in-process flight of the same runs (a sample).
"""
from __future__ import annotations

import argparse
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import pyarrow.parquet as pq  # noqa: E402

from uqh_sitl.campaign.runner import comparable, run_task  # noqa: E402
from uqh_sitl.campaign.spec import load_spec  # noqa: E402
from uqh_sitl.campaign.store import Store  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("n", type=int, nargs="?", default=1000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out")
    args = ap.parse_args(argv)
    d = Path(args.out or tempfile.mkdtemp(prefix="campaign-resume-"))
    d.mkdir(parents=True, exist_ok=True)
    spec_path = d / "spec.yaml"
    spec_path.write_text(f"name: resume\nscenarios: [{{generator: fields, duration: 40}}]\n"
                         f"seeds: {{from: 0, count: {args.n}}}\n")
    out = d / "r.parquet"
    for p in [out, *(out.with_name(out.name + ".parts").glob("*"))]:
        p.unlink(missing_ok=True)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-m", "uqh_sitl.cli", "campaign", "run", str(spec_path), "--out", str(out),
           "--workers", str(args.workers), "--quiet"]
    store = Store(out)
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd, env=env, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    parts = out.with_name(out.name + ".parts")
    counted = {}                 # part file -> rows (a part is whole once renamed into place)
    while p.poll() is None:
        time.sleep(2.0)
        for f in parts.glob("part-*.parquet"):
            if f not in counted:
                try:
                    counted[f] = pq.read_metadata(f).num_rows
                except OSError:          # merged away meanwhile
                    pass
        if sum(counted.values()) >= args.n // 2:
            os.killpg(p.pid, signal.SIGKILL)
            break
    p.wait()
    t_kill = time.perf_counter() - t0
    kept = store.done_keys()
    print(f"killed after {t_kill:.0f} s with {len(kept)} rows stored (load {os.getloadavg()[0]:.2f})")
    t1 = time.perf_counter()
    q = subprocess.run(cmd, env=env, capture_output=True, text=True)
    print(q.stdout.strip() or q.stderr.strip())
    m = re.search(r"\((\d+) flown now, (\d+) already there", q.stdout)
    flown_now = int(m.group(1)) if m else -1
    keys = pq.read_table(out).column("key").to_pylist()
    ok = len(keys) == args.n and len(set(keys)) == args.n and flown_now == args.n - len(kept)
    print(f"restart: {time.perf_counter() - t1:.0f} s; rows {len(keys)}, distinct keys {len(set(keys))}, "
          f"flown on restart {flown_now} = {args.n} - {len(kept)}: {ok}")
    spec = load_spec(spec_path)
    rows = {r["key"]: r for r in pq.read_table(out).to_pylist()}
    sample = [t for t in spec.tasks if t["key"] in kept][:3]
    same = all(comparable(rows[t["key"]]) == comparable(run_task(t)) for t in sample)
    print(f"rows flown before the kill equal fresh flights ({len(sample)} checked): {same}")
    sys.exit(0 if ok and same else 1)


if __name__ == "__main__":
    main()
