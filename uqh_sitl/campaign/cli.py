"""`uqh-sitl campaign run SPEC.yaml --out RESULTS.parquet` and `uqh-sitl campaign report
RESULTS.parquet` (docs/campaigns.md)."""
from __future__ import annotations

import json
import signal
import sys
import time
from pathlib import Path

from autopilot.common.cli import EXIT_BAD_INPUT, EXIT_OK

EXIT_INTERRUPTED = 130
FLUSH_EVERY_S = 1.0     # rows returned are written within this long (a part file costs 5-20 ms)
ENGINES = ("local", "ray", "dask")   # engines.ENGINES (not imported here: `uqh-sitl run` loads no pyarrow)


class _Signalled(KeyboardInterrupt):
    """SIGTERM (`kill`, `timeout`) or SIGHUP (a closed terminal) to the CLI: stopped as
    Ctrl-C stops it (the pool ended, the rows kept), exit 128 + the signal's number."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


def _raise_signalled(signum, frame):
    raise _Signalled(signum)


def _fail(msg: str) -> int:
    print(f"uqh-sitl campaign: error: {msg}", file=sys.stderr)
    return EXIT_BAD_INPUT


class Progress:
    """tqdm on a terminal; elsewhere one line every `every_s` (rate and ETA)."""

    def __init__(self, total: int, initial: int, every_s: float = 30.0, enabled: bool = True):
        self.total, self.n, self.every_s = total, initial, every_s
        self.t0 = self.last = time.monotonic()
        self.n0 = initial
        self.bar = None
        self.enabled = enabled
        if enabled and sys.stderr.isatty():
            from tqdm import tqdm
            self.bar = tqdm(total=total, initial=initial, unit="run", file=sys.stderr, smoothing=0.05)

    def update(self, k: int) -> None:
        self.n += k
        if self.bar is not None:
            self.bar.update(k)
            return
        now = time.monotonic()
        if self.enabled and now - self.last >= self.every_s:
            self.last = now
            rate = (self.n - self.n0) / max(now - self.t0, 1e-9)
            eta = (self.total - self.n) / rate if rate > 0 else float("inf")
            print(f"campaign: {self.n}/{self.total} runs, {rate * 3600:.0f} runs/h, ETA {eta / 60:.1f} min",
                  file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def run_campaign(spec, out, engine: str = "local", workers: int | None = None, address: str | None = None,
                 batch: int | None = None, progress: bool = True, max_runs: int | None = None,
                 retry_errors: bool = False) -> dict:
    """Fly the spec's runs missing from `out`, writing rows as they come, then compact.
    max_runs: fly at most this many of the missing runs (then compact; a later call goes
    on). retry_errors: runs whose row is an error (the run raised) count as missing; their
    new rows replace the error rows. Returns the figures of this call (runs flown,
    errors, wall time, rows)."""
    from .engines import batch_size, batches, default_workers, run_engine
    from .store import META_INFO, META_SEEDS, META_SPEC, META_VERSION, Store, project_version, seeds_meta
    workers = workers or default_workers()
    store = Store(out, spec.param_names)
    done = store.done_keys(without_errors=retry_errors)
    todo = [t for t in spec.tasks if t["key"] not in done]
    if max_runs is not None:
        todo = todo[:max_runs]
    size = batch_size(engine, len(todo), workers, batch or spec.batch)
    bar = Progress(len(spec.tasks), len(spec.tasks) - len([t for t in spec.tasks if t["key"] not in done]),
                   enabled=progress)
    t0 = time.perf_counter()
    flown = errors = 0
    sum_wall = 0.0
    t_first = first_n = t_last = None      # the first and last batch back (the engine's start and stop aside)
    buf, last_flush = [], time.monotonic()
    try:
        if todo:
            for rows in run_engine(engine, batches(todo, size), workers, address):
                buf.extend(rows)
                if time.monotonic() - last_flush >= FLUSH_EVERY_S:
                    store.append(buf)
                    buf, last_flush = [], time.monotonic()
                if t_first is None:
                    t_first, first_n = time.perf_counter() - t0, len(rows)
                t_last = time.perf_counter() - t0
                flown += len(rows)
                errors += sum(r.get("error") is not None for r in rows)
                sum_wall += sum(r["task_wall_s"] for r in rows)
                bar.update(len(rows))
    finally:
        store.append(buf)         # also on Ctrl-C or an engine's failure: nothing returned is lost
        bar.close()
        wall = time.perf_counter() - t0
        info = {"name": spec.name, "runs": len(spec.tasks), "engine": engine, "workers": workers,
                "base": str(spec.base),
                "batch": size, "swept": spec.swept}
        n_rows = store.compact({META_SPEC: spec.text, META_VERSION: project_version(),
                                META_SEEDS: seeds_meta(spec.seeds), META_INFO: json.dumps(info)},
                               order=[t["key"] for t in spec.tasks])
    return {"flown": flown, "errors": errors, "wall_s": wall, "sum_task_wall_s": sum_wall, "rows": n_rows,
            "already": len(done), "runs": len(spec.tasks), "batch": size, "workers": workers,
            "first_rows_s": t_first, "steady_runs_per_h": (flown - first_n) / (t_last - t_first) * 3600
            if t_first is not None and t_last > t_first and flown > first_n else None}


def cmd_campaign_run(args) -> int:
    from .engines import EngineError
    from .spec import SpecError, load_spec
    from .store import Store
    try:
        spec = load_spec(args.spec)
    except SpecError as e:
        return _fail(str(e))
    out = Path(args.out)
    if out.suffix != ".parquet":
        return _fail(f"--out {args.out}: expected a .parquet file")
    if not out.parent.is_dir():
        return _fail(f"--out {args.out}: no such folder {str(out.parent)!r}")
    if args.workers is not None and args.workers < 1:
        return _fail(f"--workers {args.workers}: expected at least 1")
    if args.address and args.engine == "local":
        return _fail("--address needs --engine ray or dask")
    if out.exists():
        try:
            Store(out).read()
        except Exception as e:
            return _fail(f"--out {args.out}: not a campaign results file ({type(e).__name__})")
    if args.engine != "local":
        import importlib.util
        if importlib.util.find_spec({"ray": "ray", "dask": "distributed"}[args.engine]) is None:
            return _fail(f"--engine {args.engine} needs {args.engine}: pip install 'uqh[{args.engine}]'")
    old = {s: signal.signal(s, _raise_signalled) for s in (signal.SIGTERM, signal.SIGHUP)}
    try:
        r = run_campaign(spec, out, args.engine, args.workers, args.address, args.batch,
                         progress=not args.quiet, retry_errors=args.retry_errors)
    except KeyboardInterrupt as e:
        how = f"stopped by {signal.Signals(e.signum).name}" if isinstance(e, _Signalled) else "interrupted"
        print(f"uqh-sitl campaign: {how}; the runs flown are in {out} (re-run to go on)", file=sys.stderr)
        return 128 + e.signum if isinstance(e, _Signalled) else EXIT_INTERRUPTED
    except EngineError as e:
        return _fail(str(e))
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    rate = r["flown"] / r["wall_s"] * 3600 if r["wall_s"] > 0 else 0.0
    print(f"{spec.name}: {r['rows']} rows in {out} ({r['flown']} flown now, {r['already']} already there, "
          f"{r['errors']} errors) | {args.engine}, {r['workers']} workers, batch {r['batch']} | "
          f"{r['wall_s']:.1f} s wall, {rate:.0f} runs/h")
    return EXIT_OK


def cmd_campaign_report(args) -> int:
    from .report import ReportError, write_campaign_report
    try:
        text = write_campaign_report(args.results, args.out, replay=not args.no_replay, worst=args.worst)
    except ReportError as e:
        return _fail(str(e))
    print(text)
    return EXIT_OK


def add_parser(sub) -> None:
    """The `campaign` sub-command of uqh-sitl (uqh_sitl/cli.py)."""
    c = sub.add_parser("campaign", help="fly a campaign spec (seeds x scenarios x laws x params) and report on it")
    csub = c.add_subparsers(dest="campaign_command", required=True, metavar="{run,report}",
                            parser_class=type(c))
    r = csub.add_parser("run", help="fly the runs of SPEC missing from RESULTS (resumable)")
    r.add_argument("spec", help="campaign spec YAML (docs/campaigns.md)")
    r.add_argument("--out", required=True, help="results Parquet file")
    r.add_argument("--engine", choices=ENGINES, default="local", help="local process pool (default), ray or dask")
    r.add_argument("--address", help="Ray or Dask scheduler address (default: a local cluster)")
    r.add_argument("--workers", type=int, help="worker processes (default: all cores)")
    r.add_argument("--batch", type=int, help="runs per engine task (default: 1 local, ~3 s on ray/dask)")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.add_argument("--retry-errors", action="store_true",
                   help="fly again the runs whose row is an error (a run that raised); the new rows replace them")
    r.set_defaults(func=cmd_campaign_run)
    p = csub.add_parser("report", help="summary table and plots of a results file")
    p.add_argument("results", help="results Parquet file")
    p.add_argument("--out", default="campaign-report", help="folder for summary.md and the plots")
    p.add_argument("--worst", type=int, default=4, help="worst runs to re-fly and draw (default 4)")
    p.add_argument("--no-replay", action="store_true", help="do not re-fly the worst runs for their paths")
    p.set_defaults(func=cmd_campaign_report)
