"""Bit-for-bit check of a refactor (issue 14): fly a fixed set of flights and compare
their trajectories (RunResult.rows, xs, ys) and event texts with a recording made
before the change.

    python bench/bitcheck.py record FILE     # before the change
    python bench/bitcheck.py compare FILE    # after it: exit 1 on any difference
    [--only NAME ...]

The set: paper-1, paper-2, paper-2-noisy; generated missions multi 0-2 and hard 0-2
(noise-free) and multi 0, hard 0 noisy; and the RTL paths no bundled scenario flies:
paper-1 with a low-battery RTL (BATT_LOW_MAH, RTL_ALT_FINAL above the ground, then a
second one landing) and with a circle fence RTL.
"""
from __future__ import annotations

import argparse
import hashlib
import pickle
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

try:
    from uqh_sitl.missions.generate import fly_mission  # noqa: E402
    from uqh_sitl.runner.run import make_params, run_scenario  # noqa: E402
    from uqh_sitl.scenarios.scenario import bundled_scenario_path, load_scenario  # noqa: E402
except ImportError:                 # a tree from before uqh_sitl's folders (issue 14)
    from uqh_sitl.missions import fly_mission  # noqa: E402
    from uqh_sitl.run import make_params, run_scenario  # noqa: E402
    from uqh_sitl.scenario import bundled_scenario_path, load_scenario  # noqa: E402


def _paper(name, overrides=None):
    def fly():
        scn = load_scenario(bundled_scenario_path(name))
        return run_scenario(scn, seed=0, params=make_params(overrides=overrides) if overrides else None)
    return fly


def _mission(seed, noisy, family):
    return lambda: fly_mission(seed, noisy, family=family)[2]


CASES = {
    "paper-1": _paper("paper-1"),
    "paper-2": _paper("paper-2"),
    "paper-2-noisy": _paper("paper-2-noisy"),
    **{f"multi-{s}": _mission(s, False, "multi") for s in (0, 1, 2)},
    **{f"hard-{s}": _mission(s, False, "hard") for s in (0, 1, 2)},
    "multi-0-noisy": _mission(0, True, "multi"),
    "hard-0-noisy": _mission(0, True, "hard"),
    # RTL by the battery failsafe (climb, return, loiter, land), and one ending above
    # the ground (RTL_ALT_FINAL), and by a breach of a circle fence
    "rtl-battery": _paper("paper-1", {"BATT_LOW_MAH": 4900.0, "BATT_FS_LOW_ACT": 2, "RTL_ALT": 1500}),
    "rtl-final": _paper("paper-1", {"BATT_LOW_MAH": 4920.0, "BATT_FS_LOW_ACT": 2, "RTL_ALT_FINAL": 300,
                                    "RTL_LOIT_TIME": 2000}),
    "rtl-fence": _paper("paper-2", {"FENCE_ENABLE": 1, "FENCE_RADIUS": 40.0}),
}


def fingerprint(res) -> dict:
    def h(obj):
        return hashlib.sha256(repr(obj).encode()).hexdigest()
    return {"rows": h(res.rows), "xs": h(res.xs), "ys": h(res.ys), "events": h(res.events),
            "n_rows": len(res.rows), "outcome": str(res.outcome), "sim_s": res.sim_time_s,
            "event_texts": [e for e in res.events][-6:]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("action", choices=("record", "compare"))
    ap.add_argument("file")
    ap.add_argument("--only", nargs="*")
    a = ap.parse_args(argv)
    names = a.only or list(CASES)
    ref = {}
    if a.action == "compare":
        ref = pickle.loads(Path(a.file).read_bytes())
    out = {}
    bad = 0
    for name in names:
        t0 = time.perf_counter()
        fp = fingerprint(CASES[name]())
        out[name] = fp
        dt = time.perf_counter() - t0
        if a.action == "record":
            print(f"{name:16s} {fp['outcome']:12s} rows {fp['n_rows']:6d} sim {fp['sim_s']:7.2f} s  "
                  f"({dt:.0f} s) last events {fp['event_texts'][-2:]}", flush=True)
            continue
        r = ref.get(name)
        diff = [k for k in ("rows", "xs", "ys", "events") if r is None or r[k] != fp[k]]
        bad += bool(diff)
        print(f"{name:16s} {'IDENTICAL' if not diff else 'DIFFERENT: ' + ', '.join(diff)}  ({dt:.0f} s)",
              flush=True)
    if a.action == "record":
        Path(a.file).write_bytes(pickle.dumps(out))
        return 0
    print(f"{len(names) - bad}/{len(names)} identical")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
