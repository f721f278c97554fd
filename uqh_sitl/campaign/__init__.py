"""Campaigns (issue 15, docs/campaigns.md): a spec of scenarios x seeds x laws x parameter
values x variants, flown as one command on a local process pool, Ray or Dask, into one
resumable Parquet file, and a report over it.

    spec.py        parse and validate a spec, expand it into tasks (one task = one run)
    generators.py  the mission generators a spec can name (one registry dict)
    runner.py      one task -> one row (uqh_sitl.runner.run + metrics.summarize + the judge)
    engines.py     local pool, Ray, Dask: batches of tasks -> rows, as they come
    store.py       the Parquet file: part files as rows come, compaction, resume
    report.py      the summary table and plots
"""
