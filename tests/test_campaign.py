"""Campaigns (issue 15): spec validation, expansion, the results store, the report's
statistics (fast); rows equal to `uqh-sitl run`'s summary, the local pool against
in-process runs, an error row, a campaign killed and resumed (flight / process); Ray and
Dask on local clusters when installed (skipped otherwise)."""
import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import pyarrow.parquet as pq
import pytest

from uqh_sitl import cli
from uqh_sitl.campaign import generators
from uqh_sitl.campaign.cli import run_campaign
from uqh_sitl.campaign.report import wilson_interval, write_campaign_report
from uqh_sitl.campaign.runner import SUMMARY_COLUMNS, TIMING_COLUMNS, comparable, run_task
from uqh_sitl.campaign.spec import SpecError, load_spec, parse_spec
from uqh_sitl.campaign.store import META_SEEDS, META_SPEC, META_VERSION, Store


def spec_file(tmp_path, text, name="spec.yaml"):
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


# ------------------------------------------------------------------- spec (fast)

def test_spec_expands_to_the_product_with_unique_keys(tmp_path):
    (tmp_path / "scn").mkdir()
    for n in ("a", "b"):
        (tmp_path / "scn" / f"{n}.yaml").write_text("start: [0, 0]\npath: [[0, 0], [100, 0]]\n")
    s = load_spec(spec_file(tmp_path, """
        scenarios: [paper-1, "scn/*.yaml", {generator: missions, noisy: true}]
        seeds: {from: 5, count: 3}
        laws: [paper, l1]
        params: {AVD_MARGIN: [4, 5], GD_TS: {from: 0.4, to: 0.6, count: 3}}
        speeds: [8, 10]
        variants: [{name: calm}, {name: windy, wind: {mean: [3, 0], gust_std: 1}, noise: paper}]
    """))
    assert [src for src, _, _ in s.scenarios] == ["paper-1", "scn/a.yaml", "scn/b.yaml", "missions?noisy=true"]
    assert s.seeds == [5, 6, 7]
    assert s.params == {"AVD_MARGIN": [4.0, 5.0], "GD_TS": [0.4, 0.5, 0.6]}
    assert s.swept == ["AVD_MARGIN", "GD_TS", "speed_mps"]
    assert len(s.tasks) == 4 * 3 * 2 * 2 * 3 * 2 * 2 == 576
    assert len({t["key"] for t in s.tasks}) == 576
    assert [t["seed"] for t in s.tasks[:4]] == [5, 6, 7, 5]          # seeds innermost
    judged = {t["source"]: t["judge"] for t in s.tasks}
    assert judged == {"paper-1": False, "scn/a.yaml": False, "scn/b.yaml": False, "missions?noisy=true": True}
    windy = [t for t in s.tasks if t["variant"]["name"] == "windy"][0]["variant"]
    assert windy["wind"] == {"mean": [3.0, 0.0], "gust_std": 1.0, "gust_tau": 2.0}
    assert windy["noise"]["position"] == 0.2


@pytest.mark.parametrize("spec,needle", [
    ("scenarios: [paper-1]\nseeds: [0]\nlaws: [pid]\n", "unknown law 'pid'"),
    ("scenarios: [paper-1]\nseeds: [0]\nparams: {AVD_MARGIN: [5, 500]}\n", "AVD_MARGIN: 500"),
    ("scenarios: [paper-1]\nseeds: [0]\nparams: {NO_SUCH: [1]}\n", "'NO_SUCH'"),
    ("scenarios: [paper-1]\nseeds: [0]\nparams: {WPNAV_SPEED: [800]}\n", "speeds:"),
    ("scenarios: [missing.yaml]\nseeds: [0]\n", "missing.yaml: no such file"),
    ("scenarios: ['nothing/*.yaml']\nseeds: [0]\n", "matches no file"),
    ("scenarios: [{generator: missions, windy: true}]\nseeds: [0]\n", "unknown option 'windy'"),
    ("scenarios: [{generator: nope}]\nseeds: [0]\n", "unknown generator 'nope'"),
    ("scenarios: [paper-1]\nseeds: [0, -1]\n", "seeds: -1"),
    ("scenarios: [paper-1]\nseeds: {from: 0}\n", "count"),
    ("scenarios: [paper-1]\n", "seeds: missing"),
    ("scenarios: [paper-1]\nseeds: [0]\nlwas: [l1]\n", "unknown key 'lwas'"),
    ("scenarios: [paper-1]\nseeds: [0]\nspeeds: [30]\n", "speeds: 30"),
    ("scenarios: [bad.yaml]\nseeds: [0]\n", "bad.yaml"),
    ("scenarios: [paper-1\n", "not valid YAML"),
])
def test_a_bad_spec_exits_2_with_one_line_and_writes_nothing(tmp_path, capsys, spec, needle):
    (tmp_path / "bad.yaml").write_text("start: [0, 0]\n")      # no path
    p = spec_file(tmp_path, spec)
    out = tmp_path / "r.parquet"
    assert cli.main(["campaign", "run", str(p), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err, err
    assert sorted(x.name for x in tmp_path.iterdir()) == ["bad.yaml", "spec.yaml"]


def test_bad_flags_exit_2(tmp_path, capsys):
    p = spec_file(tmp_path, "scenarios: [paper-1]\nseeds: [0]\n")
    assert cli.main(["campaign", "run", str(p), "--out", str(tmp_path / "r.csv")]) == 2
    assert cli.main(["campaign", "run", str(p), "--out", str(tmp_path / "no" / "r.parquet")]) == 2
    assert cli.main(["campaign", "run", str(p), "--out", str(tmp_path / "r.parquet"), "--workers", "0"]) == 2
    assert cli.main(["campaign", "report", str(tmp_path / "none.parquet")]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 4 and "r.csv" in err[0] and "no such folder" in err[1] and "--workers 0" in err[2]
    assert not list(tmp_path.glob("r.*"))


def test_a_generator_is_registered_with_one_line(monkeypatch):
    from uqh_sitl.missions.fields import random_field
    monkeypatch.setitem(generators.GENERATORS, "straight",
                        generators.Generator(lambda seed, n=3: random_field(seed), options={"n": int}))
    s = parse_spec("scenarios: [{generator: straight, n: 4}]\nseeds: [1, 2]\n")
    assert [t["source"] for t in s.tasks] == ["straight?n=4"] * 2
    with pytest.raises(SpecError, match="n must be a number"):
        parse_spec("scenarios: [{generator: straight, n: x}]\nseeds: [1]\n")


@pytest.mark.flight
def test_the_hard_family_is_judged_with_its_own_bounds():
    from uqh_sitl.campaign.runner import run_task
    from uqh_sitl.missions.generate import fly_mission
    s = parse_spec("scenarios: [{generator: hard}]\nseeds: [3]\n")
    row = run_task(s.tasks[0])
    _scn, _info, _res, v = fly_mission(3, False, family="hard")     # as bench/missions.py judges it
    assert row["scenario"] == "hard-3" and row["passed"] == v.passed
    assert row["time_ratio_kin"] == v.time_ratio_kin and row["ref_time_kin_s"] == v.ref_time_kin_s


# ------------------------------------------------------------------ store, statistics (fast)

def _row(key, **kw):
    return {"key": key, "source": "s", "scenario": "s", "variant": "", "seed": 0, "law": "paper",
            "outcome": "goal_reached", "min_clearance_m": 4.0, **kw}


def test_store_writes_parts_as_rows_come_and_compacts_once_each(tmp_path):
    st = Store(tmp_path / "r.parquet", ["AVD_MARGIN"])
    st.append([_row("a", AVD_MARGIN=4.0), _row("b")])
    st.append([_row("c")])
    assert len(list(st.parts.glob("part-*.parquet"))) == 2 and not st.out.exists()
    assert st.done_keys() == {"a", "b", "c"}
    st.append([_row("a", min_clearance_m=1.0)])        # a repeated key: the first is kept
    assert st.compact({META_SPEC: "x: 1", META_VERSION: "9"}, order=["c", "b", "a"]) == 3
    assert not st.parts.exists()
    t = pq.read_table(st.out)
    assert t.column("key").to_pylist() == ["c", "b", "a"]
    assert t.column("min_clearance_m").to_pylist() == [4.0, 4.0, 4.0]
    assert t.column("AVD_MARGIN").to_pylist() == [None, None, 4.0]
    assert t.schema.metadata[b"uqh.campaign.spec"] == b"x: 1"
    empty = Store(tmp_path / "e.parquet")        # nothing flown (an engine that never started)
    assert empty.compact({}) == 0 and not empty.out.exists() and not empty.parts.exists()


def test_wilson_interval_known_values():
    lo, hi = wilson_interval(0, 10)
    assert lo == 0.0 and hi == pytest.approx(0.2775, abs=1e-4)
    lo, hi = wilson_interval(5, 10)
    assert (lo, hi) == (pytest.approx(0.2366, abs=1e-4), pytest.approx(0.7634, abs=1e-4))
    lo, hi = wilson_interval(95, 100)
    assert (lo, hi) == (pytest.approx(0.8882, abs=1e-4), pytest.approx(0.9785, abs=1e-4))


# ------------------------------------------------------------------ flights

@pytest.mark.flight
def test_a_row_equals_what_uqh_sitl_run_reports(tmp_path):
    rep = tmp_path / "rep"
    rc = cli.main(["run", "paper-2-noisy", "--seed", "3", "--law", "l1", "--param", "AVD_MARGIN=4.5",
                   "--out", str(rep), "--no-plots"])
    assert rc in (0, 3)
    summary = json.loads((rep / "summary.json").read_text())
    s = parse_spec("scenarios: [paper-2-noisy]\nseeds: [3]\nlaws: [l1]\nparams: {AVD_MARGIN: [4.5]}\n")
    row = run_task(s.tasks[0])
    assert row["error"] is None
    for k, _ in SUMMARY_COLUMNS:
        if k not in TIMING_COLUMNS:
            assert row[k] == summary[k], k
    assert row["scenario"] == summary["scenario"] == "paper-2-noisy"
    assert row["AVD_MARGIN"] == 4.5 and row["events"] == "\n".join(summary["events"])


@pytest.mark.flight
def test_local_pool_rows_equal_in_process_rows_and_an_error_is_a_row(tmp_path, monkeypatch):
    def boom(seed):
        raise RuntimeError(f"generator broke on seed {seed}")
    monkeypatch.setitem(generators.GENERATORS, "boom", generators.Generator(boom))   # forked workers see it
    spec = parse_spec("name: t\nscenarios: [{generator: fields, duration: 40}, {generator: boom}]\n"
                      "seeds: [0, 1]\nlaws: [paper, l1]\n")
    r = run_campaign(spec, tmp_path / "r.parquet", workers=2, progress=False)
    assert (r["flown"], r["errors"], r["rows"]) == (8, 4, 8)
    t = pq.read_table(tmp_path / "r.parquet")
    rows = t.to_pylist()
    assert [x["key"] for x in rows] == [x["key"] for x in spec.tasks]           # the spec's order
    errs = [x for x in rows if x["source"] == "boom"]
    assert all(x["outcome"] == "error" and "generator broke on seed" in x["error"] for x in errs)
    fields = [x for x in rows if x["source"] == "fields?duration=40.0"]
    assert all(x["error"] is None and x["outcome"] in ("goal_reached", "timeout", "no_path") for x in fields)
    assert all(x["passed"] is not None and x["length_ratio"] is not None or x["outcome"] != "goal_reached"
               for x in fields)
    for x, task in zip(fields[1:3], spec.tasks[1:3]):           # two of them, flown here again
        assert comparable(x) == comparable(run_task(task))
    md = t.schema.metadata
    assert json.loads(md[META_SEEDS]) == [0, 1] and b"boom" in md[META_SPEC]
    text = write_campaign_report(tmp_path / "r.parquet", tmp_path / "rep", worst=2)
    assert "| fields?duration=40.0 paper | 2 |" in text and "| boom l1 | 2 | 0.0 % (0.0-65.8) | 2 |" in text
    assert "4 runs raised" in text
    for png in ("clearance_cdf.png", "time_ratio_cdf.png", "worst_runs.png"):
        assert (tmp_path / "rep" / png).read_bytes()[:4] == b"\x89PNG"


def _stop_when_parts(p, parts, n_parts, sig):
    try:
        deadline = time.monotonic() + 240
        while len(list(parts.glob("part-*.parquet"))) < n_parts and time.monotonic() < deadline \
                and p.poll() is None:
            time.sleep(0.05)
    finally:
        os.killpg(p.pid, sig)
        p.wait(timeout=60)


@pytest.mark.process
def _blas_threads(_):
    from threadpoolctl import threadpool_info
    return [p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"]


def test_local_pool_workers_run_numpy_on_one_thread():
    """A worker flies one run at a time on one core: numpy's BLAS must not start its own
    thread per core in each worker (on 2 cores that made every flight 40 % slower and the
    pool 1.41x one worker's runs/h, docs/campaigns.md). The pool's workers are forked
    from a parent whose BLAS is already loaded with more threads."""
    import multiprocessing as mp
    from threadpoolctl import threadpool_limits
    from uqh_sitl.campaign.engines import _worker_init
    import numpy  # noqa: F401  (the BLAS loaded in the parent first)
    if not _blas_threads(0):
        pytest.skip("numpy without a BLAS that threadpoolctl sees")
    with threadpool_limits(4):               # the parent's BLAS with several threads
        ctx = mp.get_context("fork")
        with ctx.Pool(2, initializer=_worker_init) as pool:
            seen = pool.map(_blas_threads, range(4))
        with ctx.Pool(1) as pool:             # the same pool without the limit
            plain = pool.map(_blas_threads, range(1))
    # (numpy's and, once filterpy has loaded it, scipy's BLAS: every one on one thread)
    assert all(t and set(t) == {1} for t in seen), seen
    assert max(plain[0]) > 1, "the check would pass without the initializer"


@pytest.mark.process      # the CLI and its pool, interrupted and killed: not the fast tier
def test_a_campaign_interrupted_then_killed_resumes_with_each_run_once(tmp_path):
    n = 9
    spec = spec_file(tmp_path, f"name: kill\nscenarios: [{{generator: fields, duration: 40}}]\n"
                               f"seeds: {{from: 0, count: {n}}}\n")
    out = tmp_path / "r.parquet"
    parts = tmp_path / "r.parquet.parts"
    env = {**os.environ, "PYTHONPATH": os.getcwd()}
    cmd = [sys.executable, "-m", "uqh_sitl.cli", "campaign", "run", str(spec), "--out", str(out),
           "--workers", "2", "--quiet"]
    # Ctrl-C (SIGINT to the process group, as a terminal sends it): exit 130, rows compacted
    p = subprocess.Popen(cmd, env=env, start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True)
    _stop_when_parts(p, parts, 1, signal.SIGINT)
    err = p.stderr.read()
    assert p.returncode == 130 and "interrupted" in err and "Traceback" not in err, err
    first = pq.read_table(out).column("key").to_pylist()
    assert 1 <= len(first) < n and not parts.exists()
    # SIGKILL of the CLI and its pool: the file plus the parts written so far
    p = subprocess.Popen(cmd, env=env, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _stop_when_parts(p, parts, 2, signal.SIGKILL)
    before = Store(out).done_keys()
    assert set(first) < before and len(before) < n
    q = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert q.returncode == 0, q.stderr
    assert f"{n} rows" in q.stdout and f"({n - len(before)} flown now, {len(before)} already there" in q.stdout
    keys = pq.read_table(out).column("key").to_pylist()
    assert len(keys) == len(set(keys)) == n and not parts.exists()
    q = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)   # nothing left to fly
    assert q.returncode == 0 and "(0 flown now" in q.stdout


@pytest.mark.process      # the CLI and its pool, stopped by a signal to the CLI alone
@pytest.mark.parametrize("sig, rc, how", [(signal.SIGTERM, 143, "stopped by SIGTERM"),
                                          (signal.SIGHUP, 129, "stopped by SIGHUP")])
def test_sigterm_or_sighup_to_the_cli_stops_it_as_ctrl_c_does(tmp_path, sig, rc, how):
    """`kill PID` or `timeout` signal the CLI only, not its workers: it must still end the
    pool, keep and compact the rows, and no worker may print a traceback (before, the CLI
    died at once and each worker printed a BrokenPipeError)."""
    spec = spec_file(tmp_path, "name: term\nscenarios: [{generator: fields, duration: 40}]\n"
                               "seeds: {from: 0, count: 9}\n")
    out = tmp_path / "r.parquet"
    parts = tmp_path / "r.parquet.parts"
    env = {**os.environ, "PYTHONPATH": os.getcwd()}
    p = subprocess.Popen([sys.executable, "-m", "uqh_sitl.cli", "campaign", "run", str(spec), "--out", str(out),
                          "--workers", "2", "--quiet"], env=env, start_new_session=True,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 240
        while not list(parts.glob("part-*.parquet")) and time.monotonic() < deadline and p.poll() is None:
            time.sleep(0.05)
        p.send_signal(sig)                     # the CLI alone
        assert p.wait(timeout=60) == rc
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(timeout=30)
    err = p.stderr.read()
    assert how in err and "Traceback" not in err and "Error" not in err, err
    keys = pq.read_table(out).column("key").to_pylist()
    assert 1 <= len(keys) < 9 and not parts.exists()


ENGINE_SPEC = "scenarios: [{generator: fields, duration: 40}]\nseeds: [0, 1, 2]\nlaws: [l1]\nbatch: 2\n"


@pytest.fixture(scope="module")
def local_rows(tmp_path_factory):
    out = tmp_path_factory.mktemp("local") / "r.parquet"
    run_campaign(parse_spec(ENGINE_SPEC), out, workers=2, progress=False)
    return [comparable(x) for x in pq.read_table(out).to_pylist()]


@pytest.mark.process
@pytest.mark.parametrize("engine", ["ray", "dask"])
def test_ray_and_dask_give_the_local_pool_rows(tmp_path, engine, local_rows):
    pytest.importorskip(engine)
    r = run_campaign(parse_spec(ENGINE_SPEC), tmp_path / "e.parquet", engine=engine, workers=2, progress=False)
    assert (r["rows"], r["errors"], r["batch"]) == (3, 0, 2)     # batches of 2 runs: 2 engine tasks
    assert [comparable(x) for x in pq.read_table(tmp_path / "e.parquet").to_pylist()] == local_rows


@pytest.mark.process
def test_the_local_dask_workers_run_without_the_profiler_and_with_rare_monitors():
    """Dask's defaults (a 10 ms profiler, a 20 ms tick, a 100 ms memory monitor) took
    6.5 % more CPU per flight in a worker than in the local pool (bench/campaign_engines.py,
    docs/campaigns.md): the cluster uqh starts must hand its workers the quiet settings."""
    pytest.importorskip("dask")
    import dask
    from dask.distributed import Client

    from uqh_sitl.campaign.engines import DASK_QUIET_WORKER, local_dask_cluster
    keys = list(DASK_QUIET_WORKER)
    with local_dask_cluster(1) as cluster, Client(cluster) as client:
        got = list(client.run(lambda: [dask.config.get(k) for k in keys]).values())
    assert got == [[DASK_QUIET_WORKER[k] for k in keys]]
    assert [dask.config.get(k) for k in keys] != got[0]     # the driver's own config untouched


def test_an_error_row_is_replaced_by_a_later_row_of_its_key_and_counts_as_missing_on_request(tmp_path):
    st = Store(tmp_path / "r.parquet")
    st.append([_row("a", outcome="error", error="FileNotFoundError: vehicle.yaml"), _row("b")])
    assert st.done_keys() == {"a", "b"} and st.done_keys(without_errors=True) == {"b"}
    st.append([_row("a", min_clearance_m=3.5), _row("b", min_clearance_m=1.0)])
    t = st.read()
    got = dict(zip(t.column("key").to_pylist(), t.column("min_clearance_m").to_pylist()))
    assert got == {"a": 3.5, "b": 4.0}        # a's error row gives way; b's first good row stays
    assert st.done_keys(without_errors=True) == {"a", "b"}


@pytest.mark.flight
def test_retry_errors_flies_only_the_error_rows_again(tmp_path, monkeypatch):
    fixed = tmp_path / "fixed"           # a file: the pool's forked workers see it

    def flaky(seed):
        if not fixed.exists():
            raise RuntimeError("the source tree moved under the campaign")
        return generators.GENERATORS["fields"].make(seed, duration=40)
    monkeypatch.setitem(generators.GENERATORS, "flaky", generators.Generator(flaky))
    spec = parse_spec("name: t\nscenarios: [{generator: flaky}]\nseeds: [0, 1]\nlaws: [paper]\n")
    out = tmp_path / "r.parquet"
    r = run_campaign(spec, out, workers=1, progress=False)
    assert (r["flown"], r["errors"]) == (2, 2)
    r = run_campaign(spec, out, workers=1, progress=False)            # errors count as done
    assert r["flown"] == 0
    fixed.write_text("")
    r = run_campaign(spec, out, workers=1, progress=False, retry_errors=True)
    assert (r["flown"], r["errors"], r["rows"]) == (2, 0, 2)
    rows = pq.read_table(out).to_pylist()
    assert all(x["error"] is None and x["outcome"] != "error" for x in rows)
