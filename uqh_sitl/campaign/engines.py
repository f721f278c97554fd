"""Engines: batches of tasks -> lists of rows, yielded as they finish (any order).

- local: a process pool on this machine (multiprocessing, all cores by default). On
  Linux the workers are forked from a parent that has already imported and warmed the
  flight code (numba kernels loaded), so a worker's first run costs what the others do.
- ray: Ray tasks on a running cluster (address) or a local one; at most 2 batches per
  CPU in flight (back-pressure: the driver never holds the whole campaign's futures).
- dask: futures on a Dask scheduler (address) or a LocalCluster of one-thread worker
  processes, submitted with the same bound and collected with as_completed.

A batch holds runs of a few seconds together: Ray and Dask both document a per-task
overhead of the order of a millisecond or more, which a 0.5 s run would not notice, but
sub-10 ms bookkeeping per future adds up on the scheduler at 10^6 tasks.
"""
from __future__ import annotations

import math
import multiprocessing as mp
import os
import signal
import sys

from .runner import run_batch

ENGINES = ("local", "ray", "dask")
TARGET_TASK_S = 3.0      # engine task length the automatic batch aims at
EST_RUN_S = 0.6          # a typical run's wall time here (docs/campaigns.md)


class EngineError(RuntimeError):
    pass


def default_workers() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def batch_size(engine: str, n_tasks: int, workers: int, requested: int | None = None) -> int:
    """Runs per engine task: as asked, else 1 on the local pool (its per-task cost is a
    pipe write), else ~TARGET_TASK_S of runs, but never so many that fewer than 4 tasks
    per worker remain (the tail would idle the others)."""
    if requested:
        return requested
    if engine == "local":
        return 1
    b = max(1, round(TARGET_TASK_S / EST_RUN_S))
    return max(1, min(b, math.ceil(n_tasks / (4 * max(workers, 1)))))


def batches(tasks, size: int) -> list:
    return [tasks[i:i + size] for i in range(0, len(tasks), size)]


def warm_up() -> None:
    """Import the flight code and fly 0.1 s once, so the numba kernels are loaded."""
    from ..runner.run import run_scenario
    from ..scenarios.scenario import load_scenario
    scn = load_scenario("paper-1")
    scn.duration = 0.1
    run_scenario(scn)


ONE_THREAD_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def one_thread_per_worker() -> None:
    """A worker is one flight at a time on one core: numpy's BLAS must not start a thread
    per core in every worker. With two workers on two cores, OpenBLAS's own two threads per
    process made each flight 40 % slower and the pool 1.41 x one worker instead of 1.84 x
    (bench/campaign_engines.py, docs/campaigns.md). Ray and Dask already set these
    variables for their workers; a forked pool inherits a BLAS that is already loaded, so
    the limit is set at run time (threadpoolctl)."""
    os.environ.update(ONE_THREAD_ENV)
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:      # an older install without it: the environment still helps spawn
        return
    threadpool_limits(1)


def _worker_init() -> None:
    """Ctrl-C and a hang-up reach the whole process group: the parent stops the pool and
    keeps the rows; the workers must not die mid-write with a traceback each. SIGTERM
    ends a worker at once (the pool's terminate sends it), whatever handler the forked
    parent had."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGHUP, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    one_thread_per_worker()


def run_local(batch_list, workers: int):
    method = "fork" if sys.platform.startswith("linux") else "spawn"
    if method == "fork":
        warm_up()
    ctx = mp.get_context(method)
    pool = ctx.Pool(workers, initializer=_worker_init)
    try:
        for rows in pool.imap_unordered(run_batch, batch_list, chunksize=1):
            yield rows
        pool.close()
    finally:
        pool.terminate()
        pool.join()


def run_ray(batch_list, workers: int, address: str | None):
    try:
        import ray
    except ImportError:
        raise EngineError("--engine ray needs Ray: pip install 'uqh[ray]'") from None
    env = {"env_vars": {"PYTHONPATH": os.environ["PYTHONPATH"]}} if os.environ.get("PYTHONPATH") else None
    if address:
        ray.init(address=address, runtime_env=env, log_to_driver=False)
    else:
        ray.init(num_cpus=workers, include_dashboard=False, runtime_env=env, log_to_driver=False)
    try:
        cpus = int(ray.cluster_resources().get("CPU", workers))
        remote = ray.remote(num_cpus=1, max_retries=1)(run_batch)
        pending, todo = [], iter(batch_list)
        limit = 2 * max(cpus, 1)
        while True:
            while len(pending) < limit:
                b = next(todo, None)
                if b is None:
                    break
                pending.append(remote.remote(b))
            if not pending:
                break
            done, pending = ray.wait(pending, num_returns=1)
            yield ray.get(done[0])
    finally:
        ray.shutdown()


# A LocalCluster worker's own background work, made rare: the statistical profiler samples
# every thread every 10 ms (it made each pure-Python flight ~30 % slower here), the event
# loop's tick runs every 20 ms, the memory monitor every 100 ms and the system monitor every
# 500 ms, each taking the GIL from the flight (docs/campaigns.md).
DASK_QUIET_WORKER = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.worker.memory.monitor-interval": "1s",
    "distributed.admin.system-monitor.interval": "2s",
}


def local_dask_cluster(workers: int):
    """A LocalCluster of `workers` one-thread worker processes, quiet (DASK_QUIET_WORKER:
    the nanny hands the configuration to its worker)."""
    import dask
    from dask.distributed import LocalCluster
    with dask.config.set(DASK_QUIET_WORKER):
        return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                            dashboard_address=None)


def run_dask(batch_list, workers: int, address: str | None):
    try:
        from dask.distributed import Client, as_completed
    except ImportError:
        raise EngineError("--engine dask needs Dask: pip install 'uqh[dask]'") from None
    cluster = None
    if address:
        client = Client(address)
    else:
        cluster = local_dask_cluster(workers)
        client = Client(cluster)
    try:
        n = sum(client.ncores().values()) or workers
        todo = iter(batch_list)
        first = [b for b in (next(todo, None) for _ in range(2 * n)) if b is not None]
        ac = as_completed(client.map(run_batch, first, pure=False))
        for fut in ac:
            rows = fut.result()
            fut.release()
            b = next(todo, None)
            if b is not None:
                ac.add(client.submit(run_batch, b, pure=False))
            yield rows
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def run_engine(engine: str, batch_list, workers: int, address: str | None = None):
    if engine == "local":
        return run_local(batch_list, workers)
    if engine == "ray":
        return run_ray(batch_list, workers, address)
    if engine == "dask":
        return run_dask(batch_list, workers, address)
    raise EngineError(f"unknown engine {engine!r} ({', '.join(ENGINES)})")
