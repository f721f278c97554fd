"""Issue 16's benchmark: seeded fields of obstacles nobody uploaded (`known: false`),
sensed by the simulated rangefinder and avoided through the obstacle database, against
the same field flown with every obstacle known (uploaded as fences).

    python bench/sensed.py [--fields N] [--first SEED] [--speeds 3,5,10,15]
                           [--families forest,urban] [--workers W] [--out FILE.jsonl]
    python bench/sensed.py ... --mixed SHARE     # a share of each field known (uploaded), the rest not
    python bench/sensed.py ... --moving N        # N of each field's obstacles moving across the leg
    python bench/sensed.py --cost [REPEATS]

Families (a 200 m leg east, obstacles in x 30..170, y -40..40, start and goal clear):
- forest: 20-35 trees (circles, radius 0.5-2.5 m), at least 14 m apart edge to edge;
- urban: 4-8 of boxes (5-20 m), L shapes and thin walls (1 m x 20-45 m, any angle), at
  least 15 m apart.
A field whose goal the known-obstacle planner cannot reach is drawn again.
--mixed SHARE: that share of each field's obstacles (seeded) is known, uploaded as fences,
in the flight with the others unknown. --moving N: N of its obstacles (seeded; in urban
fields the smallest ones, turned into 4 m boxes) go back and forth across the leg,
from where they are to their mirror image across it, at 2-3 m/s, unknown (a fence
cannot move); the flight they are compared with has the static ones known and the
moving ones left out. The clearance is to where each obstacle is at each time.

Per family and speed: success (goal reached and landed), collisions, the minimum
clearance to the true outlines (min, 5th percentile), and the time to the goal (first
within 5 m of it) against the same field all known (median, max). `--cost`: CPU time
per simulated second of `uqh-sitl run` on paper-2 without the sensor, with the sensor
running while every obstacle is known (sensor, message, database), and with paper-2's
obstacles unknown (all of it: sensor, database, re-planning), measured alternately in
one run (best of REPEATS).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import random
import sys
import time
from multiprocessing import Pool

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from autopilot.avoidance.zones import SafetyZones  # noqa: E402
from autopilot.common.geometry import Circle, Polygon  # noqa: E402
from uqh_sitl.runner.run import run_scenario  # noqa: E402
from uqh_sitl.scenarios.scenario import load_scenario, parse_scenario  # noqa: E402
from uqh_sitl.world.obstacles import World  # noqa: E402

LEG_M = 200.0


def _rect(cx, cy, w, h, ang=0.0):
    c, s = math.cos(ang), math.sin(ang)
    pts = [(-w / 2, -h / 2), (w / 2, -h / 2), (w / 2, h / 2), (-w / 2, h / 2)]
    return Polygon(tuple((cx + c * x - s * y, cy + s * x + c * y) for x, y in pts))


def _ell(cx, cy, a, b, t, ang):
    """An L: arms a and b long, t thick, corner at (cx, cy), turned by ang."""
    c, s = math.cos(ang), math.sin(ang)
    pts = [(0, 0), (a, 0), (a, t), (t, t), (t, b), (0, b)]
    return Polygon(tuple((cx + c * x - s * y, cy + s * x + c * y) for x, y in pts))


def _gap(o1, o2) -> float:
    """A cheap lower bound of the distance between two obstacles (bounding circles)."""
    def circ(o):
        if isinstance(o, Circle):
            return o.center, o.radius
        v = np.asarray(o.vertices)
        c = v.mean(axis=0)
        return tuple(c), float(np.hypot(*(v - c).T).max())
    (c1, r1), (c2, r2) = circ(o1), circ(o2)
    return math.dist(c1, c2) - r1 - r2


def field(family: str, seed: int):
    """The obstacles of one seeded field (a list of Polygon / Circle)."""
    rng = random.Random(f"{family}-{seed}")
    for _ in range(100):
        obs = []
        n = rng.randint(20, 35) if family == "forest" else rng.randint(4, 8)
        sep = 14.0 if family == "forest" else 15.0
        tries = 0
        while len(obs) < n and tries < 2000:
            tries += 1
            cx, cy = rng.uniform(30, 170), rng.uniform(-40, 40)
            if family == "forest":
                o = Circle((cx, cy), rng.uniform(0.5, 2.5))
            else:
                k = rng.random()
                ang = rng.uniform(0, math.pi)
                if k < 0.4:
                    o = _rect(cx, cy, rng.uniform(5, 20), rng.uniform(5, 20), ang)
                elif k < 0.7:
                    o = _ell(cx, cy, rng.uniform(10, 25), rng.uniform(10, 25), rng.uniform(2, 5), ang)
                else:
                    o = _rect(cx, cy, 1.0, rng.uniform(20, 45), ang)
            if any(_gap(o, p) < sep for p in obs):
                continue
            if any(o.distance(*q) < 15.0 for q in ((0.0, 0.0), (LEG_M, 0.0))):
                continue
            obs.append(o)
        zs = SafetyZones(obs, 5.0, 4.0)
        if zs.graph.shortest_path((0.0, 0.0), (LEG_M, 0.0)) is not None:
            return obs
    raise RuntimeError(f"no reachable {family} field for seed {seed}")


def variant_of(obs, family: str, seed: int, mixed: float = 0.0, moving: int = 0):
    """(the obstacles, the indices known in the sensed flight, {index: (path, speed)} of
    the moving ones) of a field's --mixed / --moving variant (seeded by the field)."""
    rng = random.Random(f"{family}-{seed}-variant")
    idx = list(range(len(obs)))
    movers = {}
    if moving:
        far = [i for i in idx if abs(_centre(obs[i])[1]) >= 10.0]
        far.sort(key=lambda i: (_size(obs[i]), i))
        pick = rng.sample(far, min(moving, len(far))) if family == "forest" else far[:moving]
        obs = list(obs)
        for i in pick:
            cx, cy = _centre(obs[i])
            if family != "forest":
                obs[i] = _rect(cx, cy, 4.0, 4.0)
            movers[i] = ([[cx, cy], [cx, -cy]], round(rng.uniform(2.0, 3.0), 2))
    rest = [i for i in idx if i not in movers]
    known = set(rng.sample(rest, int(round(mixed * len(rest))))) if mixed else set()
    return obs, known, movers


def _centre(o):
    if isinstance(o, Circle):
        return tuple(o.center)
    v = np.asarray(o.vertices)
    return tuple(v.mean(axis=0).tolist())


def _size(o) -> float:
    c = _centre(o)
    return o.radius if isinstance(o, Circle) else float(np.hypot(*(np.asarray(o.vertices) - c).T).max())


def scenario(obs, speed: float, known: bool, noisy: bool = False, known_idx=(), movers=None):
    """known: every static obstacle uploaded (the moving ones left out); else those of
    known_idx uploaded, the others unknown, the movers moving."""
    movers = movers or {}
    d = {"name": "sensed", "start": [0, 0], "path": [[0, 0], [LEG_M, 0]], "speed": speed,
         "duration": 60.0 + 3.0 * LEG_M / speed, "obstacles": []}
    for i, o in enumerate(obs):
        if known and i in movers:
            continue
        e = {"circle": {"center": list(o.center), "radius": o.radius}} if isinstance(o, Circle) \
            else {"polygon": [list(v) for v in o.vertices]}
        if not known and i not in known_idx:
            e["known"] = False
        if not known and i in movers:
            e["path"], e["speed_mps"] = movers[i]
        d["obstacles"].append(e)
    if noisy:
        d["noise"] = {"position": 0.1, "velocity": 0.05, "heading_deg": 0.5}
    return parse_scenario(d)


def fly(job):
    family, seed, speed, known, noisy, mixed, moving = (job + (0.0, 0))[:7]
    obs, known_idx, movers = variant_of(field(family, seed), family, seed, mixed, moving)
    scn = scenario(obs, speed, known, noisy, known_idx, movers)
    c0 = time.process_time()
    res = run_scenario(scn, seed=seed)
    ts = (np.arange(len(res.xs)) + 1) * 0.004
    clear = float(World(scn.obstacles, motion=scn.motion).clearance(res.xs, res.ys, ts).min()) \
        if res.xs and scn.obstacles else math.nan
    return {"family": family, "seed": seed, "speed": speed, "known": known, "noisy": noisy, "mixed": mixed,
            "moving": moving, "outcome": res.outcome.value, "collided": res.collided, "clearance_m": clear,
            "goal_t_s": res.goal_t, "sim_s": res.sim_time_s, "cpu_s": time.process_time() - c0,
            "replans": res.sensed_replans, "n_obstacles": len(obs)}


def report(rows):
    by = {}
    for r in rows:
        by.setdefault((r["family"], r["speed"], r["noisy"]), {}).setdefault(r["seed"], {})[r["known"]] = r
    print(f"{'family':7s} {'m/s':>4s} {'noisy':>5s} {'n':>4s} {'success':>8s} {'coll':>4s} {'clear min':>9s} "
          f"{'clear p5':>8s} {'t ratio med':>11s} {'t ratio max':>11s} {'replans':>7s} {'known ok':>8s}")
    for (fam, v, noisy), seeds in sorted(by.items()):
        unk = [s[False] for s in seeds.values() if False in s]
        kn = [s[True] for s in seeds.values() if True in s]
        ok = [r for r in unk if r["outcome"] == "goal_reached"]
        coll = sum(r["collided"] for r in unk)
        cl = np.array([r["clearance_m"] for r in unk])
        ratios = [s[False]["goal_t_s"] / s[True]["goal_t_s"] for s in seeds.values()
                  if True in s and False in s and s[False]["goal_t_s"] and s[True]["goal_t_s"]]
        rp = np.mean([r["replans"] for r in unk]) if unk else math.nan
        kok = sum(r["outcome"] == "goal_reached" for r in kn)
        print(f"{fam:7s} {v:4g} {str(noisy):>5s} {len(unk):4d} {100.0 * len(ok) / max(len(unk), 1):7.1f}% {coll:4d} "
              f"{cl.min() if len(cl) else math.nan:9.2f} {np.percentile(cl, 5) if len(cl) else math.nan:8.2f} "
              f"{np.median(ratios) if ratios else math.nan:11.3f} {max(ratios) if ratios else math.nan:11.3f} "
              f"{rp:7.1f} {kok:4d}/{len(kn)}")
    bad = [r for r in rows if not r["known"] and r["outcome"] != "goal_reached"]
    if bad:
        print("not reached (unknown):", ", ".join(f"{r['family']}-{r['seed']}@{r['speed']:g}:{r['outcome']}"
                                                   for r in bad[:40]))


def cost(repeats: int) -> None:
    scn = load_scenario("paper-2")
    unk = dataclasses.replace(scn, unknown=frozenset(range(len(scn.obstacles))))
    cases = (("no sensor (all known)", scn, False), ("sensor on (all known)", scn, True),
             ("all unknown (sensed)", unk, None))
    run_scenario(scn)
    best = {}
    for _ in range(repeats):
        for name, s, prx in cases:
            c0 = time.process_time()
            r = run_scenario(s, proximity=prx)
            c = (time.process_time() - c0) / r.sim_time_s
            best[name] = min(best.get(name, math.inf), c)
    base = best[cases[0][0]]
    print(f"uqh-sitl run on paper-2, CPU per simulated second (best of {repeats}, alternating):")
    for name, _, _ in cases:
        print(f"  {name:24s} {1000 * best[name]:6.1f} ms/s  x{best[name] / base:5.2f}  "
              f"(real-time factor {1 / best[name]:5.1f})")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fields", type=int, default=20)
    ap.add_argument("--first", type=int, default=0)
    ap.add_argument("--speeds", default="3,5,10,15")
    ap.add_argument("--families", default="forest,urban")
    ap.add_argument("--noisy", action="store_true", help="noisy position, velocity and heading too")
    ap.add_argument("--mixed", type=float, default=0.0, metavar="SHARE",
                    help="this share of each field's obstacles known (uploaded), the rest unknown")
    ap.add_argument("--moving", type=int, default=0, metavar="N", help="N obstacles of each field moving")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--out", help="append one JSON line per flight")
    ap.add_argument("--cost", nargs="?", const=5, type=int, metavar="REPEATS")
    a = ap.parse_args()
    if a.cost:
        cost(a.cost)
        return
    speeds = [float(v) for v in a.speeds.split(",")]
    if not 0.0 <= a.mixed <= 1.0 or a.moving < 0:
        ap.exit(2, f"sensed.py: --mixed {a.mixed:g} must be within 0..1 and --moving {a.moving} >= 0\n")
    jobs = [(fam, seed, v, known, a.noisy, a.mixed, a.moving) for fam in a.families.split(",") for v in speeds
            for seed in range(a.first, a.first + a.fields) for known in (False, True)]
    rows = []
    t0 = time.perf_counter()
    out = open(a.out, "a") if a.out else None
    with Pool(a.workers) if a.workers > 1 else _Serial() as pool:
        for r in pool.imap_unordered(fly, jobs):
            rows.append(r)
            if out:
                out.write(json.dumps(r) + "\n")
                out.flush()
    print(f"{len(rows)} flights in {time.perf_counter() - t0:.0f} s wall")
    report(rows)


class _Serial:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def imap_unordered(self, f, jobs):
        return map(f, jobs)


if __name__ == "__main__":
    main()
