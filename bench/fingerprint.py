"""Fingerprints of flights, to show a change leaves behaviour alone (issue 14: "same
trajectories bit for bit"): the paper scenarios and generated missions flown with
`run_scenario`, each reduced to a sha256 of everything a run returns (rows, positions at
every step, events, outcome, predictions, true cross-track, sim time, crash, touch-down,
law, landing and goal times).

    python bench/fingerprint.py OUT.json [--multi N] [--hard N]
    python bench/fingerprint.py OUT.json --compare OTHER.json

Run it in two trees (PYTHONPATH=tree; the trees before uqh_sitl's folders are read too)
and compare: any flight whose fingerprint differs is named, exit 1.
"""
import argparse
import hashlib
import json
import sys
import time

try:
    from uqh_sitl.missions.generate import generate_hard, generate_mission
    from uqh_sitl.runner.run import run_scenario
    from uqh_sitl.scenarios.scenario import load_scenario
except ImportError:                 # a tree from before uqh_sitl's folders (issue 14)
    from uqh_sitl.missions import generate_hard, generate_mission
    from uqh_sitl.run import run_scenario
    from uqh_sitl.scenario import load_scenario


def fingerprint(res) -> str:
    d = dict(rows=res.rows, xs=res.xs, ys=res.ys, events=res.events, outcome=str(res.outcome), pred=res.pred,
             truth=res.truth_eps, t=res.sim_time_s, crash=repr(res.crash), td=repr(res.touchdown), law=res.law,
             landed=res.landed_t, goal=res.goal_t)
    return hashlib.sha256(repr(d).encode()).hexdigest()[:16]


def jobs(n_multi: int, n_hard: int):
    for name, seed in (("paper-1", 0), ("paper-1-noisy", 3), ("paper-2", 0), ("paper-2-noisy", 5)):
        yield name, (lambda name=name: load_scenario(name)), seed
    for s in range(1, n_multi + 1):           # even seeds noisy
        yield f"multi-{s}", (lambda s=s: generate_mission(s, noisy=s % 2 == 0)[0]), s
    for s in range(1, n_hard + 1):
        yield f"hard-{s}", (lambda s=s: generate_hard(s, noisy=s % 2 == 0)[0]), s


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out")
    ap.add_argument("--multi", type=int, default=20)
    ap.add_argument("--hard", type=int, default=8)
    ap.add_argument("--compare", metavar="OTHER.json")
    a = ap.parse_args()
    if a.compare:
        mine, other = json.load(open(a.out)), json.load(open(a.compare))
        diff = sorted(k for k in mine.keys() | other.keys() if mine.get(k) != other.get(k))
        print(f"{len(mine)} / {len(other)} flights; " + (f"differ: {' '.join(diff)}" if diff else "all identical"))
        return 1 if diff else 0
    out = {}
    for name, make, seed in jobs(a.multi, a.hard):
        t0 = time.perf_counter()
        res = run_scenario(make(), seed=seed)
        out[name] = [fingerprint(res), len(res.rows), str(res.outcome)]
        print(name, *out[name], f"{time.perf_counter() - t0:.1f} s", flush=True)
    with open(a.out, "w") as f:
        json.dump(out, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
