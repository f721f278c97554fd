"""Random obstacle fields, more than CI runs: outcomes, collisions, clearance.

    python bench/random_fields.py [N] [FIRST_SEED]
"""
import sys
import time

import numpy as np

from autopilot.avoidance.zones import SafetyZones
from uqh_sitl.missions.fields import random_field
from uqh_sitl.evaluation.report import summarize
from uqh_sitl.runner.run import run_scenario


def main():
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 200
    first = int(sys.argv[2]) if len(sys.argv) > 2 else 0
    outcomes, clear, bad = {}, [], []
    t0 = time.perf_counter()
    sim = 0.0
    for seed in range(first, first + n):
        scn = random_field(seed)
        res = run_scenario(scn, seed=seed)
        s = summarize(res)
        sim += res.sim_time_s
        outcomes[s["outcome"]] = outcomes.get(s["outcome"], 0) + 1
        reachable = SafetyZones(scn.obstacles, 5.0, 4.0).graph.shortest_path((0, 0), (200, 0)) is not None
        expected = "goal_reached" if reachable else "no_path"
        if s["collided"] or s["outcome"] != expected:
            bad.append((seed, s["outcome"], expected))
        if s["outcome"] == "goal_reached":
            clear.append(s["min_clearance_m"])
    wall = time.perf_counter() - t0
    c = np.array(clear)
    print(f"random fields {first}..{first + n - 1}: {outcomes}")
    print(f"  unexpected outcome or collision: {len(bad)} {bad[:20]}")
    if len(c):
        print(f"  min clearance (m): min {c.min():.2f}, 5th pct {np.percentile(c, 5):.2f}, "
              f"median {np.median(c):.2f}; flights under 4 m: {(c < 4).sum()}")
    print(f"  {sim:.0f} s simulated in {wall:.0f} s wall ({sim / wall:.0f}x real time incl. reports)")


if __name__ == "__main__":
    main()
