"""`uqh-gcs plot` of a large tlog (issue 18: 100 MB in under 30 s): builds a tlog of the
asked size from a real flight's records (time stamps shifted on), then times the fast
reader (groundstation.plot.read_tlog) and, on a slice, pymavlink's full decode (the old
way), and prints both per MB side by side, measured in the same run.

    python bench/plot_tlog.py [--mb 100] [--source flight.tlog] [--ref-mb 5]

Without --source it flies paper-2 once (uqh-gcs fly) for the records.
"""
from __future__ import annotations

import argparse
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from groundstation.plot import read_tlog  # noqa: E402


def build(source: Path, out: Path, mb: float) -> int:
    recs = []
    data = source.read_bytes()
    i = 0
    while i + 10 < len(data):
        j = i + 8
        flen = (12 + data[j + 1] + (13 if data[j + 2] & 1 else 0)) if data[j] == 0xFD else 8 + data[j + 1]
        recs.append(data[i:j + flen])
        i = j + flen
    block = b"".join(recs)
    span = struct.unpack(">Q", recs[-1][:8])[0] - struct.unpack(">Q", recs[0][:8])[0] + 1
    n = 0
    with open(out, "wb") as f:
        k = 0
        while f.tell() < mb * 1e6:
            for r in recs:
                f.write(struct.pack(">Q", struct.unpack(">Q", r[:8])[0] + k * span) + r[8:])
            k += 1
            n += len(recs)
    return n


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--mb", type=float, default=100.0)
    ap.add_argument("--ref-mb", type=float, default=5.0, help="size pymavlink's decode is timed on")
    ap.add_argument("--source")
    a = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="uqh-bench-tlog-"))
    src = Path(a.source) if a.source else None
    if src is None:
        subprocess.run([sys.executable, "-m", "groundstation.cli", "fly", "paper-2", "--out", str(tmp / "fly")],
                       check=True, capture_output=True)
        src = tmp / "fly" / "flight.tlog"
    big, ref = tmp / "big.tlog", tmp / "ref.tlog"
    n = build(src, big, a.mb)
    build(src, ref, a.ref_mb)
    size = big.stat().st_size / 1e6
    t0 = time.perf_counter()
    track = read_tlog(big, progress=False)[0]
    t_fast = time.perf_counter() - t0
    from pymavlink import mavutil
    t0 = time.perf_counter()
    log = mavutil.mavlink_connection(str(ref), dialect="ardupilotmega")
    while log.recv_match() is not None:
        pass
    t_ref = time.perf_counter() - t0
    ref_mb = ref.stat().st_size / 1e6
    print(f"tlog {size:.1f} MB, {n} records, {len(track)} positions")
    print(f"fast reader:     {t_fast:7.2f} s  ({t_fast / size:.3f} s/MB)   target: 100 MB in < 30 s")
    print(f"pymavlink decode: {t_ref / ref_mb * size:7.1f} s estimated for {size:.0f} MB "
          f"({t_ref / ref_mb:.3f} s/MB, timed on {ref_mb:.1f} MB)   ratio {t_ref / ref_mb / (t_fast / size):.0f}x")


if __name__ == "__main__":
    main()
