"""The results file: one Parquet file per campaign, one row per run.

While a campaign flies, each batch of rows that comes back is written at once as a part
file next to the results (RESULTS.parquet.parts/part-*.parquet, written under a temporary
name and renamed, so a part is whole or absent): a kill loses at most the batches in
flight, nothing flown and returned. At the end the file and the parts are compacted into
RESULTS.parquet (again via a temporary file and a rename) with the spec, the project
version and the seeds in its metadata, and the parts removed. Reading merges the file
and any parts and drops repeated keys (a compaction killed between its rename and the
removal of the parts leaves both), so a re-run knows exactly which runs are done. Of a
key's rows the first without an error is kept (else the first): a run flown again with
`--retry-errors` replaces its error row.
"""
from __future__ import annotations

import json
import os
import time
import uuid
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from .runner import schema

META_SPEC = b"uqh.campaign.spec"
META_VERSION = b"uqh.version"
META_SEEDS = b"uqh.campaign.seeds"
META_INFO = b"uqh.campaign.info"
COMPACT_EVERY = 500          # merge the part files when there are this many


def project_version() -> str:
    try:
        from importlib.metadata import version
        return version("uqh")
    except Exception:
        return "unknown"


def seeds_meta(seeds) -> str:
    """The seeds, as a range when they are one."""
    if len(seeds) > 2 and seeds == list(range(seeds[0], seeds[0] + len(seeds))):
        return json.dumps({"from": seeds[0], "count": len(seeds)})
    return json.dumps(seeds)


def _part_name() -> str:
    """Sorts in writing order (the first row written for a key is the one kept)."""
    return f"part-{time.time_ns():020d}-{uuid.uuid4().hex[:8]}.parquet"


class Store:
    def __init__(self, out: str | Path, param_names=()):
        self.out = Path(out)
        self.parts = self.out.with_name(self.out.name + ".parts")
        self.schema = schema(param_names)
        self.n_parts = 0

    # ---------------------------------------------------------------- reading
    def _tables(self):
        if self.out.exists():
            yield pq.read_table(self.out)
        if self.parts.is_dir():
            for p in sorted(self.parts.glob("part-*.parquet")):
                yield pq.read_table(p)

    def read(self) -> pa.Table | None:
        """Every row stored (the file and the parts), each key once, or None."""
        tables = list(self._tables())
        if not tables:
            return None
        t = pa.concat_tables([x.replace_schema_metadata(None) for x in tables], promote_options="default")
        keys = t.column("key").to_pylist()
        errs = t.column("error").to_pylist()
        chosen = {}
        for i, k in enumerate(keys):
            j = chosen.get(k)
            if j is None or (errs[j] is not None and errs[i] is None):
                chosen[k] = i
        keep = sorted(chosen.values())
        return t.take(keep) if len(keep) < len(keys) else t

    def done_keys(self, without_errors: bool = False) -> set:
        """The keys stored (two columns only: cheap at 10^6 rows); without_errors: only
        those with a row that is not an error."""
        keys = set()
        files = ([self.out] if self.out.exists() else []) + \
            (sorted(self.parts.glob("part-*.parquet")) if self.parts.is_dir() else [])
        for f in files:
            t = pq.read_table(f, columns=["key", "error"])
            if without_errors:
                keys.update(k for k, e in zip(t.column("key").to_pylist(), t.column("error").to_pylist())
                            if e is None)
            else:
                keys.update(t.column("key").to_pylist())
        return keys

    # ---------------------------------------------------------------- writing
    def _table(self, rows) -> pa.Table:
        return pa.Table.from_pylist([{n: r.get(n) for n in self.schema.names} for r in rows], schema=self.schema)

    def append(self, rows) -> None:
        """Write rows now, as one part file (atomic: whole or absent)."""
        if not rows:
            return
        self.parts.mkdir(exist_ok=True)
        name = _part_name()
        tmp = self.parts / f".{name}.tmp"
        pq.write_table(self._table(rows), tmp)
        os.replace(tmp, self.parts / name)
        self.n_parts += 1
        if self.n_parts >= COMPACT_EVERY:
            self._merge_parts()

    def _merge_parts(self) -> None:
        """Many small parts -> one (a long campaign would otherwise leave 10^5 files)."""
        files = sorted(self.parts.glob("part-*.parquet"))
        if len(files) < 2:
            return
        t = pa.concat_tables([pq.read_table(p) for p in files], promote_options="default")
        name = _part_name()
        tmp = self.parts / f".{name}.tmp"
        pq.write_table(t, tmp)
        os.replace(tmp, self.parts / name)
        for p in files:
            p.unlink()
        self.n_parts = 1

    def compact(self, metadata: dict, order=None) -> int:
        """The file and the parts -> one RESULTS.parquet with the metadata; returns the rows.
        order: the keys in the spec's order (rows not in it keep theirs, after)."""
        t = self.read()
        if t is None:            # nothing flown (an engine that did not start): write nothing
            return 0
        if order is not None:
            pos = {k: i for i, k in enumerate(order)}
            keys = t.column("key").to_pylist()
            idx = sorted(range(len(keys)), key=lambda i: (pos.get(keys[i], len(pos)), i))
            t = t.take(idx)
        t = t.replace_schema_metadata({k.encode() if isinstance(k, str) else k: v.encode() if isinstance(v, str) else v
                                       for k, v in metadata.items()})
        tmp = self.out.with_name(f".{self.out.name}.tmp")
        pq.write_table(t, tmp)
        os.replace(tmp, self.out)
        if self.parts.is_dir():
            for p in self.parts.iterdir():
                p.unlink()
            self.parts.rmdir()
        return t.num_rows


def read_results(path: str | Path) -> tuple[pa.Table, dict]:
    """(rows, metadata) of a results file, with any parts not yet compacted."""
    path = Path(path)
    meta = {}
    if path.exists():
        md = pq.read_schema(path).metadata or {}
        meta = {k.decode(): v.decode() for k, v in md.items() if k.startswith(b"uqh.")}
    t = Store(path).read()
    return t, meta
