"""Seeded random obstacle fields for tests and benchmarks: a 200 m leg East with up to
a dozen rectangles and circles in the corridor, and every fifth seed a wall of touching
squares across the path."""
from __future__ import annotations

import random

from autopilot.common.geometry import Circle, Polygon

from ..scenarios.scenario import parse_scenario

def random_field_scenario(seed):
    rng = random.Random(seed)
    obstacles = []
    while len(obstacles) < rng.randint(3, 12):
        cx, cy = rng.uniform(30, 165), rng.uniform(-40, 40)
        if rng.random() < 0.25:
            o = Circle((cx, cy), rng.uniform(3, 10))
        else:
            w, h = rng.uniform(4, 25), rng.uniform(4, 25)
            o = Polygon(((cx - w / 2, cy - h / 2), (cx + w / 2, cy - h / 2),
                         (cx + w / 2, cy + h / 2), (cx - w / 2, cy + h / 2)))
        if not o.contains(0, 0):
            obstacles.append(o)
    if seed % 5 == 0:   # a wall of touching squares across the path
        x = rng.uniform(60, 140)
        for y in range(-30, 30, 10):
            obstacles.append(Polygon(((x, y), (x + 10, y), (x + 10, y + 10), (x, y + 10))))
    return obstacles


def random_field(seed: int, duration_s: float = 90.0):
    """A Scenario: start (0, 0), path (0, 0) -> (200, 0), random obstacles."""
    scn = parse_scenario({"name": f"field-{seed}", "start": [0, 0], "path": [[0, 0], [200, 0]],
                          "duration": duration_s})
    scn.obstacles = random_field_scenario(seed)
    return scn
