"""The safety layer alone (autopilot/avoidance/safety.py): the planner replaced by a
GUIDED velocity straight at an obstacle (tests/approach.py: plant + flight stack in
memory, AVD_ENABLE 0), over seeded random approaches, and how deep the vehicle got
into AVOID_MARGIN.

    python bench/avoid.py [N] [--procs 2] [--seed0 S]    (N approaches, seeds S.., default 10000 from 0)

Each approach: a 20 x 20 m building or a circle of radius 5-15 m at the origin; the
vehicle takes off 40-60 m beyond its stopping distance on a random bearing and is
sent at 1-20 m/s towards a random point of the obstacle (straight at a wall, at a
corner, glancing), in a mean wind of 0-8 m/s from a random direction with gusts of
0-1 m/s (std); AVOID_BEHAVE slide or stop, half each. Target (issue 13): 0 entries
deeper than 0.5 m into AVOID_MARGIN.
"""
import math
import os
import random
import sys
import time
from multiprocessing import Pool

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests"))

from approach import fly_at  # noqa: E402

from autopilot.avoidance.safety import stopping_distance  # noqa: E402
from autopilot.common.geometry import Circle, Polygon  # noqa: E402
from autopilot.params import Params  # noqa: E402

TARGET_M = 0.5


def case(seed: int):
    rng = random.Random(seed)
    if rng.random() < 0.7:
        obs = Polygon(((-10.0, -10.0), (10.0, -10.0), (10.0, 10.0), (-10.0, 10.0)))
        aim = (rng.uniform(-10, 10), rng.uniform(-10, 10))
        r_obs = 10.0 * math.sqrt(2.0)
    else:
        r = rng.uniform(5.0, 15.0)
        obs = Circle((0.0, 0.0), r)
        a, q = rng.uniform(0, 2 * math.pi), r * math.sqrt(rng.random())
        aim = (q * math.cos(a), q * math.sin(a))
        r_obs = r
    speed = rng.uniform(1.0, 20.0)
    p = Params()
    d_stop = stopping_distance(speed, p["AVOID_ACCEL_MAX"], 0.5)
    bearing = rng.uniform(0, 2 * math.pi)
    r0 = r_obs + d_stop + rng.uniform(40.0, 60.0)
    start = (r0 * math.cos(bearing), r0 * math.sin(bearing))
    dx, dy = aim[0] - start[0], aim[1] - start[1]
    L = math.hypot(dx, dy)
    v = (speed * dx / L, speed * dy / L)
    ws, wd = rng.uniform(0.0, 8.0), rng.uniform(0, 2 * math.pi)
    gust = rng.uniform(0.0, 1.0)
    behave = rng.randrange(2)
    return obs, start, v, (ws * math.cos(wd), ws * math.sin(wd)), gust, behave, L / speed


def run(seed: int):
    obs, start, v, wind, gust, behave, t_reach = case(seed)
    r = fly_at(obs, start, v, params={"AVOID_BEHAVE": behave}, wind=wind, gust_std=gust, seed=seed,
               max_s=t_reach + 10.0)
    return (seed, r.entry_m, r.collided, r.acted, math.hypot(*v), math.hypot(*wind), behave, isinstance(obs, Circle))


def main(argv):
    n = int(argv[0]) if argv and not argv[0].startswith("-") else 10000
    procs = int(argv[argv.index("--procs") + 1]) if "--procs" in argv else 2
    seed0 = int(argv[argv.index("--seed0") + 1]) if "--seed0" in argv else 0
    t0 = time.perf_counter()
    with Pool(procs) as pool:
        res = pool.map(run, range(seed0, seed0 + n), chunksize=20)
    wall = time.perf_counter() - t0
    margin = Params()["AVOID_MARGIN"]
    deepest = max(res, key=lambda r: r[1])
    over = [r for r in res if r[1] > TARGET_M]
    coll = [r for r in res if r[2]]
    print(f"safety layer alone: {n} random approaches (seeds {seed0}..{seed0 + n - 1}, speed 1-20 m/s, wind 0-8 m/s + gusts 0-1 m/s, "
          f"slide/stop), AVOID_MARGIN {margin} m, {procs} processes, {wall:.0f} s")
    print(f"  deepest entry into AVOID_MARGIN: {deepest[1]:.3f} m (seed {deepest[0]}, {deepest[4]:.1f} m/s, "
          f"wind {deepest[5]:.1f} m/s, {'stop' if deepest[6] else 'slide'}, "
          f"{'circle' if deepest[7] else 'building'})   target: < {TARGET_M} m")
    print(f"  entries deeper than {TARGET_M} m: {len(over)}   target: 0")
    print(f"  collisions: {len(coll)}   target: 0")
    print(f"  entered the margin at all (> 0 m): {sum(1 for r in res if r[1] > 0.0)};"
          f" > 0.2 m: {sum(1 for r in res if r[1] > 0.2)}; the layer acted on {sum(1 for r in res if r[3])}")
    for b in (0, 1):
        sub = [r[1] for r in res if r[6] == b]
        if sub:
            print(f"  {'slide' if b == 0 else 'stop '}: {len(sub)} approaches, deepest {max(sub):.3f} m")
    for lo, hi in ((0, 5), (5, 10), (10, 15), (15, 20.01)):
        sub = [r[1] for r in res if lo <= r[4] < hi]
        if sub:
            print(f"  {lo:>2}-{hi:<2.0f} m/s: {len(sub)} approaches, deepest {max(sub):.3f} m")
    if over:
        print("  seeds over the target:", [r[0] for r in over[:20]])
    return 0 if not over and not coll else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
