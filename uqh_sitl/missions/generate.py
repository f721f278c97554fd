"""Seeded random multi-leg missions with obstacles on the legs, at the corners and
between the legs (issue 8), for the judge in `uqh_sitl.evaluation.judge`.

`random_mission(seed, noisy=False)` is a Scenario:

- 3-6 waypoints; the vehicle starts on the first one (or within 1 m of it);
- legs of 10-150 m (one in five 10-25 m); turns of 0-180 deg at each waypoint, of which
  one in eight an exact reversal back along the same line and one in twelve straight on;
  two waypoints are never closer than 5 m;
- 2-8 obstacles: axis-aligned and rotated rectangles, circles, triangles, concave L and U
  shapes, each placed ON a leg (across it), AT a corner (within 8 m of a waypoint, never
  containing it: the waypoint may be inside the 5 m safety zone, never within 0.5 m of
  the obstacle) or BETWEEN two legs; the first is on a leg and the second at a corner;
- the start is at least margin + 1 m from every obstacle (outside every zone);
- two obstacles are either at most 2 * margin - 1 m apart (their zones overlap: a closed
  corridor) or at least 2 * margin + 10 m apart (a corridor of >= 10 m between the true
  zones, wider than AVD_GAP plus the autopilot's mitred/polygonal zone approximations),
  so the reference and the autopilot see the same passages;
- solvable: every waypoint's target (the waypoint or its nearest safe point) and the goal
  are reachable from the start around the zones (the judge's reference route exists);
- speed 10 m/s, altitude 10 m, duration 3 x (reference length / speed) + 60 s.

The same seed gives the same geometry with and without noise; `noisy` adds a mean wind
of 0-4 m/s from any direction with gusts (std 0-1.5 m/s, tau 2 s) and the sensor noise
of `paper-2-noisy.yaml`. A drawn obstacle or mission that breaks a rule is redrawn; every
redraw is counted by reason in `MissionInfo.rejected` (and logged at DEBUG), nothing is
dropped silently.

`random_mission(seed, noisy, family="hard")` is the harder family of issue 13 (per-waypoint
altitudes and speeds, walls, passages, waypoints 7 m from obstacles, wind in both
variants): see `generate_hard`. The multi family above is drawn exactly as before for
the same seeds. `judge_bounds(family)` gives the judge's bounds for each.
"""
from __future__ import annotations

import logging
import math
import random
from collections import Counter
from dataclasses import dataclass, field

from shapely.geometry import Point

from autopilot.common.geometry import is_simple_polygon

from ..evaluation.judge import (Circle, Polygon, Zones, leg_segment_speeds, obstacle_distance_m, obstacle_geometry,
                    reference_route)
from ..scenarios.scenario import Scenario, parse_scenario

log = logging.getLogger(__name__)

MARGIN_M = 5.0            # AVD_MARGIN the missions are made for
WP_CLEAR_M = 0.5          # a waypoint is at least this far from every obstacle
MERGED_MAX_M = 2 * MARGIN_M - 1.0
CORRIDOR_MIN_M = 2 * MARGIN_M + 10.0
SPEED_MPS = 10.0
ALTITUDE_M = 10.0
NOISE = {"position": 0.2, "velocity": 0.2, "heading_deg": 2.0, "attitude_deg": 0.5, "rate_dps": 2.0}
SHAPES = ["rect", "rect_rot", "circle", "triangle", "L", "U"]
SHAPE_WEIGHTS = [0.18, 0.17, 0.2, 0.2, 0.12, 0.13]


@dataclass
class MissionInfo:
    seed: int
    noisy: bool
    placements: list = field(default_factory=list)   # (where, shape) per obstacle
    rejected: Counter = field(default_factory=Counter)  # redraws by reason
    mission_draws: int = 0
    turns_deg: list = field(default_factory=list)     # at path[1], ..., path[-2]
    ref_length_m: float = 0.0
    waypoints_in_zone: int = 0
    passage_gaps_m: list = field(default_factory=list)   # hard family: zone gaps of its passages


def _rot(pts, ang, cx, cy):
    c, s = math.cos(ang), math.sin(ang)
    return [(cx + c * x - s * y, cy + s * x + c * y) for x, y in pts]


def _centred(pts):
    """Shift a vertex list so that its bounding-box centre is the origin."""
    xs, ys = [p[0] for p in pts], [p[1] for p in pts]
    mx, my = (min(xs) + max(xs)) / 2, (min(ys) + max(ys)) / 2
    return [(x - mx, y - my) for x, y in pts]


def _shape(rng: random.Random, kind: str, cx: float, cy: float):
    """An obstacle of the given kind centred near (cx, cy) (m)."""
    ang = rng.uniform(0, math.pi)
    if kind == "circle":
        return Circle((cx, cy), rng.uniform(2.0, 10.0))
    if kind in ("rect", "rect_rot"):
        w, h = rng.uniform(3.0, 25.0), rng.uniform(3.0, 25.0)
        pts = [(-w / 2, -h / 2), (w / 2, -h / 2), (w / 2, h / 2), (-w / 2, h / 2)]
        return Polygon(tuple(_rot(pts, ang if kind == "rect_rot" else 0.0, cx, cy)))
    if kind == "triangle":
        a0 = rng.uniform(0, 2 * math.pi)
        pts = []
        for k in range(3):
            a = a0 + 2 * math.pi * k / 3 + rng.uniform(-0.5, 0.5)
            r = rng.uniform(4.0, 14.0)
            pts.append((cx + r * math.cos(a), cy + r * math.sin(a)))
        return Polygon(tuple(pts))
    if kind == "L":
        a, b, t = rng.uniform(10.0, 28.0), rng.uniform(10.0, 28.0), rng.uniform(3.0, 7.0)
        pts = _centred([(0, 0), (a, 0), (a, t), (t, t), (t, b), (0, b)])
        return Polygon(tuple(_rot(pts, ang * 2, cx, cy)))
    if kind == "U":
        W, D, t = rng.uniform(12.0, 34.0), rng.uniform(8.0, 24.0), rng.uniform(3.0, 6.0)
        pts = _centred([(0, 0), (W, 0), (W, D), (W - t, D), (W - t, t), (t, t), (t, D), (0, D)])
        return Polygon(tuple(_rot(pts, ang * 2, cx, cy)))
    raise ValueError(kind)


def _waypoints(rng: random.Random):
    n = rng.randint(3, 6)
    x, y = rng.uniform(-20, 20), rng.uniform(-20, 20)
    head = rng.uniform(0, 2 * math.pi)
    pts = [(x, y)]
    turns = []
    while len(pts) < n:
        if len(pts) > 1:
            u = rng.random()
            if u < 1 / 8:
                turn = math.pi
            elif u < 1 / 8 + 1 / 12:
                turn = 0.0
            else:
                turn = rng.uniform(0, math.pi)
            turn *= rng.choice((-1, 1))
        else:
            turn = 0.0
        L = rng.uniform(10.0, 25.0) if rng.random() < 0.2 else rng.uniform(10.0, 150.0)
        h = head + turn
        q = (pts[-1][0] + L * math.cos(h), pts[-1][1] + L * math.sin(h))
        if any(math.dist(q, p) < 5.0 for p in pts[:-1]):
            continue              # redrawn: too close to an earlier waypoint
        pts.append(q)
        if len(pts) > 2:
            turns.append(math.degrees(abs(turn)))
        head = h
    return pts, turns


def _place(rng: random.Random, where: str, pts):
    """Centre of an obstacle placed ON a leg, AT a corner or BETWEEN legs."""
    legs = list(zip(pts[:-1], pts[1:]))
    if where == "leg":
        a, b = rng.choices(legs, weights=[math.dist(a, b) for a, b in legs])[0]
        s, off = rng.uniform(0.25, 0.75), rng.uniform(-4.0, 4.0)
        L = math.dist(a, b)
        ux, uy = (b[0] - a[0]) / L, (b[1] - a[1]) / L
        return a[0] + s * (b[0] - a[0]) - off * uy, a[1] + s * (b[1] - a[1]) + off * ux
    if where == "corner":
        w = rng.choice(pts[1:])
        d, ang = rng.uniform(2.0, 20.0), rng.uniform(0, 2 * math.pi)
        return w[0] + d * math.cos(ang), w[1] + d * math.sin(ang)
    j, k = sorted(rng.sample(range(len(legs)), 2))
    (a, b), (c, d) = legs[j], legs[k]
    s1, s2, lam = rng.uniform(0.2, 0.8), rng.uniform(0.2, 0.8), rng.uniform(0.35, 0.65)
    p = (a[0] + s1 * (b[0] - a[0]), a[1] + s1 * (b[1] - a[1]))
    q = (c[0] + s2 * (d[0] - c[0]), c[1] + s2 * (d[1] - c[1]))
    return p[0] + lam * (q[0] - p[0]), p[1] + lam * (q[1] - p[1])


def _obstacle_dist(o1, o2) -> float:
    return obstacle_geometry(o1).distance(obstacle_geometry(o2))


def _why_not(o, where, pts, start, obstacles):
    """Reason an obstacle is refused, or None."""
    for i, p in enumerate(pts):
        d = float(obstacle_distance_m(o, [p[0]], [p[1]])[0])
        if d < WP_CLEAR_M:
            return "contains a waypoint"
    if float(obstacle_distance_m(o, [start[0]], [start[1]])[0]) < MARGIN_M + 1.0:
        return "start in its zone"
    if where == "corner":
        if min(float(obstacle_distance_m(o, [p[0]], [p[1]])[0]) for p in pts[1:]) > 8.0:
            return "corner obstacle not within 8 m of a waypoint"
    for q in obstacles:
        d = _obstacle_dist(o, q)
        if MERGED_MAX_M < d < CORRIDOR_MIN_M:
            return "ambiguous corridor to another obstacle"
    return None


def generate_mission(seed: int, noisy: bool = False, family: str = "multi") -> tuple[Scenario, MissionInfo]:
    """The mission of `random_mission` and how it was drawn. family: "multi" (the module
    docstring) or "hard" (`generate_hard`)."""
    if family == "hard":
        return generate_hard(seed, noisy)
    if family != "multi":
        raise ValueError(f"family: expected 'multi' or 'hard', got {family!r}")
    rng = random.Random(seed)
    info = MissionInfo(seed, noisy)
    while True:
        info.mission_draws += 1
        pts, turns = _waypoints(rng)
        start = pts[0]
        if rng.random() < 0.3:
            a, r = rng.uniform(0, 2 * math.pi), rng.uniform(0.0, 1.0)
            start = (pts[0][0] + r * math.cos(a), pts[0][1] + r * math.sin(a))
        n_obs = rng.randint(2, 8)
        obstacles, placements = [], []
        tries = 0
        while len(obstacles) < n_obs and tries < 400:
            tries += 1
            where = ["leg", "corner"][len(obstacles)] if len(obstacles) < 2 else \
                rng.choices(["leg", "corner", "between"], weights=[0.4, 0.35, 0.25])[0]
            if where == "between" and len(pts) < 3:
                where = "leg"
            kind = rng.choices(SHAPES, weights=SHAPE_WEIGHTS)[0]
            o = _shape(rng, kind, *_place(rng, where, pts))
            why = _why_not(o, where, pts, start, obstacles)
            if why:
                info.rejected[f"obstacle: {why}"] += 1
                log.debug("seed %d: obstacle %s/%s redrawn: %s", seed, where, kind, why)
                continue
            obstacles.append(o)
            placements.append((where, kind))
        if len(obstacles) < n_obs:
            info.rejected["mission: could not place the obstacles"] += 1
            log.debug("seed %d: mission redrawn: %d of %d obstacles placed", seed, len(obstacles), n_obs)
            continue
        data = _scenario_dict(seed, noisy, start, pts, obstacles, duration_s=60.0)
        scn = parse_scenario(data, name=data["name"])
        zones = Zones(scn.obstacles, MARGIN_M)
        ref = reference_route(scn, MARGIN_M, zones)
        if ref.route is None:
            info.rejected["mission: a waypoint or the goal is unreachable"] += 1
            log.debug("seed %d: mission redrawn: unreachable", seed)
            continue
        break
    info.placements = placements
    info.turns_deg = turns
    info.ref_length_m = ref.length_m
    info.waypoints_in_zone = sum(ref.in_zone)
    scn.duration = 3.0 * ref.length_m / scn.speed + 60.0
    if noisy:
        nrng = random.Random(seed * 7919 + 17)
        w, a = nrng.uniform(0.0, 4.0), nrng.uniform(0, 2 * math.pi)
        scn.wind_mean = (w * math.cos(a), w * math.sin(a))
        scn.gust_std = nrng.uniform(0.0, 1.5)
        scn.gust_tau = 2.0
        scn.noise = dict(NOISE)
    return scn, info


def _scenario_dict(seed, noisy, start, pts, obstacles, duration_s):
    obs = []
    for o in obstacles:
        if isinstance(o, Circle):
            obs.append({"circle": {"center": list(o.center), "radius": o.radius}})
        else:
            obs.append({"polygon": [list(v) for v in o.vertices]})
    return {"name": f"mission-{seed}" + ("-noisy" if noisy else ""), "start": list(start),
            "path": [list(p) for p in pts], "altitude": ALTITUDE_M, "speed": SPEED_MPS,
            "obstacles": obs, "duration": duration_s}


def random_mission(seed: int, noisy: bool = False, family: str = "multi") -> Scenario:
    """A seeded random multi-leg mission (see the module docstring)."""
    return generate_mission(seed, noisy, family)[0]


def mission_to_dict(scn: Scenario) -> dict:
    """The scenario as `parse_scenario` input (e.g. to save it as YAML and fly it with
    `uqh-sitl run`)."""
    d = _scenario_dict(0, False, scn.start, scn.path, scn.obstacles, scn.duration)
    d["name"] = scn.name
    if scn.path_alt or scn.path_speed:
        d["path"] = [{"xy": list(p), "alt": scn.waypoint_alt(i), "speed": scn.waypoint_speed(i)}
                     for i, p in enumerate(scn.path)]
        d["altitude"], d["speed"] = scn.altitude, scn.speed
    if scn.wind_mean != (0.0, 0.0) or scn.gust_std:
        d["wind"] = {"mean": list(scn.wind_mean), "gust_std": scn.gust_std, "gust_tau": scn.gust_tau}
    if scn.noise:
        d["noise"] = dict(scn.noise)
    return d


def judge_bounds(family: str = "multi") -> dict:
    """The judge's keyword arguments for a family: "multi" the bounds of issue 8 (length
    <= 1.4, time <= 1.3 x the kinematic reference at the one speed); "hard" those of
    issue 13 (length <= 1.35, time <= 1.5 x the route flown at each leg's speed, climbs
    and descents at ArduCopter's default WPNAV_SPEED_UP / WPNAV_SPEED_DN)."""
    if family == "hard":
        return {"max_length_ratio": HARD_MAX_LENGTH_RATIO, "max_time_ratio": HARD_MAX_TIME_RATIO,
                "climb_mps": HARD_CLIMB_MPS, "descent_mps": HARD_DESCENT_MPS}
    return {}


def fly_mission(seed: int, noisy: bool = False, obstacles: bool = True, params: dict | None = None,
                family: str = "multi"):
    """Generate, fly (`uqh_sitl.runner.run.run_scenario` with the same seed) and judge one
    mission: (Scenario, MissionInfo, RunResult, Verdict). obstacles=False flies the same
    waypoints in an empty sky (the corners alone); params: autopilot parameters
    {NAME: value} other than the defaults; family: "multi" or "hard"."""
    from ..evaluation.judge import judge_run
    from ..runner.run import make_params, run_scenario
    scn, info = generate_mission(seed, noisy, family)
    if not obstacles:
        scn.obstacles = []
        scn.name += "-empty"
    res = run_scenario(scn, seed=seed, params=make_params(overrides=params) if params else None)
    return scn, info, res, judge_run(res, **judge_bounds(family))


def fly_mission_summary(job) -> dict:
    """(seed, noisy) or (seed, noisy, family) -> the verdict's summary with the seed,
    variant and run outcome; a picklable worker for multiprocessing pools."""
    seed, noisy, family = (*job, "multi") if len(job) == 2 else job
    scn, info, res, v = fly_mission(seed, noisy, family=family)
    return {"seed": seed, "noisy": noisy, "name": scn.name, "outcome": res.outcome,
            "sim_s": res.sim_time_s, "placements": " ".join(f"{w}:{k}" for w, k in info.placements),
            **v.summary()}


# ------------------------------------------------------------------ the harder family
# Issue 13: missions as QGC / Mission Planner users plan them (see `generate_hard`).

HARD_N_WP = (6, 12)
HARD_ALT_M = (5.0, 30.0)
HARD_ALT_STEP_M = 25.0
HARD_SPEED_MPS = (3.0, 15.0)
HARD_NEAR_M = 7.0            # a "near" obstacle is exactly this far from its waypoint
HARD_WALL_LEN_M = (40.0, 120.0)
HARD_WALL_THICK_M = (0.5, 3.0)
AVD_GAP_M = 4.0              # the autopilot's default AVD_GAP (autopilot/params.py)
# passages between two parallel rectangles: zone gaps closed in both the reference and
# the autopilot (< AVD_GAP) or open in both; the band between is not drawn (the two
# close a passage by different constructions, and the autopilot's zones are polygons)
HARD_PASSAGE_CLOSED_M = (2.0, 3.25)
HARD_PASSAGE_OPEN_M = (5.0, 10.0)
HARD_BRIDGE_CLEAR_M = 3.0    # a waypoint at least this far from a closed passage
HARD_CLIMB_MPS = 2.5         # ArduCopter's default WPNAV_SPEED_UP (250 cm/s)
HARD_DESCENT_MPS = 1.5       # ArduCopter's default WPNAV_SPEED_DN (150 cm/s)
HARD_MAX_LENGTH_RATIO = 1.35
HARD_MAX_TIME_RATIO = 1.5
HARD_SHAPES = ["rect", "rect_rot", "circle", "triangle", "L", "U", "wall"]
HARD_SHAPE_WEIGHTS = [0.1, 0.12, 0.12, 0.1, 0.18, 0.18, 0.2]
HARD_WHERE = ["leg", "corner", "between", "near", "passage"]
HARD_WHERE_WEIGHTS = [0.27, 0.18, 0.15, 0.25, 0.15]


def _hard_shape(rng: random.Random, kind: str, cx: float, cy: float, ang: float | None = None):
    """The hard family's shapes: larger L and U buildings, long thin walls, else as
    `_shape`."""
    ang = rng.uniform(0, math.pi) if ang is None else ang
    if kind == "wall":
        L, w = rng.uniform(*HARD_WALL_LEN_M), rng.uniform(*HARD_WALL_THICK_M)
        pts = [(-L / 2, -w / 2), (L / 2, -w / 2), (L / 2, w / 2), (-L / 2, w / 2)]
        return Polygon(tuple(_rot(pts, ang, cx, cy)))
    if kind == "L":
        a, b, t = rng.uniform(15.0, 45.0), rng.uniform(15.0, 45.0), rng.uniform(3.0, 10.0)
        pts = _centred([(0, 0), (a, 0), (a, t), (t, t), (t, b), (0, b)])
        return Polygon(tuple(_rot(pts, 2 * ang, cx, cy)))
    if kind == "U":
        W, D, t = rng.uniform(20.0, 50.0), rng.uniform(12.0, 35.0), rng.uniform(3.0, 8.0)
        pts = _centred([(0, 0), (W, 0), (W, D), (W - t, D), (W - t, t), (t, t), (t, D), (0, D)])
        return Polygon(tuple(_rot(pts, 2 * ang, cx, cy)))
    return _shape(rng, kind, cx, cy)


def _moved(o, dx, dy):
    if isinstance(o, Circle):
        return Circle((o.center[0] + dx, o.center[1] + dy), o.radius)
    return Polygon(tuple((x + dx, y + dy) for x, y in o.vertices))


def _at_distance(o, p, ux, uy, dist_m):
    """The obstacle moved along (ux, uy) so that it is dist_m from the point p, or None."""
    d = 0.0
    for _ in range(60):
        q = _moved(o, ux * d, uy * d)
        f = float(obstacle_distance_m(q, [p[0]], [p[1]])[0])
        if abs(f - dist_m) < 1e-3:
            return q
        d += dist_m - f         # the distance is 1-Lipschitz along the move
    return None


def _hard_waypoints(rng: random.Random):
    n = rng.randint(*HARD_N_WP)
    x, y = rng.uniform(-20, 20), rng.uniform(-20, 20)
    head = rng.uniform(0, 2 * math.pi)
    pts, turns = [(x, y)], []
    while len(pts) < n:
        turn = 0.0
        if len(pts) > 1:
            u = rng.random()
            turn = math.pi if u < 1 / 8 else 0.0 if u < 1 / 8 + 1 / 12 else rng.uniform(0, math.pi)
            turn *= rng.choice((-1, 1))
        u = rng.random()
        L = rng.uniform(6.0, 15.0) if u < 0.25 else rng.uniform(15.0, 40.0) if u < 0.5 else rng.uniform(40.0, 130.0)
        h = head + turn
        q = (pts[-1][0] + L * math.cos(h), pts[-1][1] + L * math.sin(h))
        if any(math.dist(q, p) < 5.0 for p in pts[:-1]):
            continue
        pts.append(q)
        if len(pts) > 2:
            turns.append(math.degrees(abs(turn)))
        head = h
    alts = [round(rng.uniform(*HARD_ALT_M), 1)]
    speeds = [None]
    for _ in range(1, n):
        a = alts[-1]
        if rng.random() < 0.2:
            alts.append(a)
        else:
            alts.append(round(rng.uniform(max(HARD_ALT_M[0], a - HARD_ALT_STEP_M),
                                          min(HARD_ALT_M[1], a + HARD_ALT_STEP_M)), 1))
        v = speeds[-1]
        speeds.append(v if v is not None and rng.random() < 0.25 else round(rng.uniform(*HARD_SPEED_MPS) * 2) / 2)
    speeds[0] = speeds[1]
    return pts, turns, alts, speeds


def _passage(rng: random.Random, pts):
    """Two parallel rectangles along a leg, one each side, their zones gap_m apart (a
    closed or an open passage), and the gap."""
    legs = [(a, b) for a, b in zip(pts[:-1], pts[1:]) if math.dist(a, b) >= 15.0]
    if not legs:
        return None, None
    a, b = rng.choice(legs)
    L = math.dist(a, b)
    ux, uy = (b[0] - a[0]) / L, (b[1] - a[1]) / L
    gap = rng.uniform(*(HARD_PASSAGE_CLOSED_M if rng.random() < 0.5 else HARD_PASSAGE_OPEN_M))
    sc = rng.uniform(0.3, 0.7) * L
    off = rng.uniform(-gap / 4, gap / 4)
    cx, cy = a[0] + sc * ux - off * uy, a[1] + sc * uy + off * ux
    ang = math.atan2(uy, ux)
    out = []
    for side in (-1, 1):
        ln, th = rng.uniform(15.0, 60.0), rng.uniform(1.0, 6.0)
        shift = rng.uniform(-0.2, 0.2) * ln
        lat = side * (MARGIN_M + gap / 2 + th / 2)
        ox, oy = cx + shift * ux - lat * uy, cy + shift * uy + lat * ux
        pts_r = [(-ln / 2, -th / 2), (ln / 2, -th / 2), (ln / 2, th / 2), (-ln / 2, th / 2)]
        out.append(Polygon(tuple(_rot(pts_r, ang, ox, oy))))
    return out, gap


def _hard_why_not(o, where, pts, start, obstacles, partner=None):
    """Reason an obstacle of the hard family is refused, or None. partner: the other
    rectangle of its passage (their gap is drawn, not checked against the corridor rule)."""
    if isinstance(o, Polygon) and not is_simple_polygon(o.vertices):
        return "degenerate polygon"      # e.g. a triangle drawn nearly flat
    for p in pts:
        if float(obstacle_distance_m(o, [p[0]], [p[1]])[0]) < WP_CLEAR_M:
            return "contains a waypoint"
    if float(obstacle_distance_m(o, [start[0]], [start[1]])[0]) < MARGIN_M + 1.0:
        return "start in its zone"
    if where == "corner":
        if min(float(obstacle_distance_m(o, [p[0]], [p[1]])[0]) for p in pts[1:]) > 8.0:
            return "corner obstacle not within 8 m of a waypoint"
    for q in obstacles:
        if q is partner:
            continue
        d = _obstacle_dist(o, q)
        if MERGED_MAX_M < d < CORRIDOR_MIN_M:
            return "ambiguous corridor to another obstacle"
    return None


def generate_hard(seed: int, noisy: bool = False) -> tuple[Scenario, MissionInfo]:
    """A mission of the harder family (issue 13), as a user plans one in QGC:

    - 6-12 waypoints, each with its own altitude (5-30 m, steps of up to +-25 m between
      consecutive waypoints, one in five the same as the previous) and leg speed (3-15
      m/s in 0.5 m/s steps, one in four the previous leg's); the take-off is to the first
      waypoint's altitude, the scenario's `speed` is the first leg's;
    - legs of 6-15 m (a quarter), 15-40 m (a quarter) and 40-130 m; turns of 0-180 deg
      (one in eight a reversal, one in twelve straight on);
    - 3-10 obstacles: rectangles, circles, triangles, L and U buildings (arms up to 45 m),
      long thin walls (40-120 m x 0.5-3 m), each ON a leg, AT a corner, BETWEEN legs,
      NEAR a waypoint (exactly 7 m from it: 2 m outside its safety zone) or as a PASSAGE
      (two rectangles parallel to a leg on either side of it, their safety zones 2-3.25 m
      apart, closed for the autopilot's AVD_GAP of 4 m and for the reference alike, or
      5-10 m apart, open for both); the first is a wall on a leg, the second near a
      waypoint;
    - obstacles other than a passage's pair keep the multi family's corridor rule (zones
      overlapping by >= 1 m or >= 10 m apart): the autopilot's polygonal, mitred zones
      differ from the exact ones near corners by more than a narrow passage's width;
    - no waypoint within 3 m of a closed passage; solvable around the zones with the
      passages closed as AVD_GAP closes them (the judge's `Zones(..., gap_m)`);
    - wind in both variants: a steady mean of 0-3 m/s (noise-free) or 0-5 m/s with gusts
      (std 0-1.5 m/s) and the sensor noise of the multi family (noisy);
    - duration 3 x the reference route flown at each leg's speed + 90 s.

    The same seed gives the same geometry, altitudes and speeds in both variants."""
    rng = random.Random(10_000_019 * (seed + 1))
    info = MissionInfo(seed, noisy)
    while True:
        info.mission_draws += 1
        pts, turns, alts, speeds = _hard_waypoints(rng)
        start = pts[0]
        if rng.random() < 0.3:
            a, r = rng.uniform(0, 2 * math.pi), rng.uniform(0.0, 1.0)
            start = (pts[0][0] + r * math.cos(a), pts[0][1] + r * math.sin(a))
        n_obs = rng.randint(3, 10)
        obstacles, placements, gaps = [], [], []
        tries = 0
        while len(obstacles) < n_obs and tries < 600:
            tries += 1
            where = ["leg", "near"][len(obstacles)] if len(obstacles) < 2 else \
                rng.choices(HARD_WHERE, weights=HARD_WHERE_WEIGHTS)[0]
            if where == "passage":
                pair, gap = _passage(rng, pts)
                if pair is None:
                    continue
                why = _hard_why_not(pair[0], where, pts, start, obstacles) or \
                    _hard_why_not(pair[1], where, pts, start, obstacles)
                if why:
                    info.rejected[f"obstacle: {why}"] += 1
                    continue
                obstacles.extend(pair)
                placements.extend([("passage", f"rect:{gap:.1f}")] * 2)
                gaps.append(gap)
                continue
            kind = "wall" if not obstacles else rng.choices(HARD_SHAPES, weights=HARD_SHAPE_WEIGHTS)[0]
            if where == "near":
                w = rng.choice(pts[1:])
                ang = rng.uniform(0, 2 * math.pi)
                o = _at_distance(_hard_shape(rng, kind, w[0], w[1]), w, math.cos(ang), math.sin(ang), HARD_NEAR_M)
                if o is None:
                    info.rejected["obstacle: not placed 7 m from its waypoint"] += 1
                    continue
            else:
                o = _hard_shape(rng, kind, *_place(rng, where, pts))
            why = _hard_why_not(o, where, pts, start, obstacles)
            if why:
                info.rejected[f"obstacle: {why}"] += 1
                log.debug("seed %d: obstacle %s/%s redrawn: %s", seed, where, kind, why)
                continue
            obstacles.append(o)
            placements.append((where, kind))
        if len(obstacles) < n_obs:
            info.rejected["mission: could not place the obstacles"] += 1
            continue
        data = _scenario_dict(seed, noisy, start, pts, obstacles, duration_s=60.0)
        data["name"] = f"hard-{seed}" + ("-noisy" if noisy else "")
        data["altitude"], data["speed"] = alts[0], speeds[0]
        data["path"] = [{"xy": list(p), "alt": a, "speed": v} for p, a, v in zip(pts, alts, speeds)]
        scn = parse_scenario(data, name=data["name"])
        zones = Zones(scn.obstacles, MARGIN_M, AVD_GAP_M)
        if zones.bridges:
            br = unary_union_bridges(zones.bridges)
            if any(br.distance(Point(p)) < HARD_BRIDGE_CLEAR_M for p in pts):
                info.rejected["mission: a waypoint near a closed passage"] += 1
                continue
        ref = reference_route(scn, MARGIN_M, zones)
        if ref.route is None:
            info.rejected["mission: a waypoint or the goal is unreachable"] += 1
            continue
        break
    info.placements = placements
    info.turns_deg = turns
    info.ref_length_m = ref.length_m
    info.waypoints_in_zone = sum(ref.in_zone)
    info.passage_gaps_m = gaps
    segv = leg_segment_speeds(ref, scn, HARD_CLIMB_MPS, HARD_DESCENT_MPS)
    t_ref = sum(math.dist(a, b) / v for a, b, v in zip(ref.route[:-1], ref.route[1:], segv))
    scn.duration = 3.0 * t_ref + 90.0
    wrng = random.Random(seed * 7919 + 23)
    w, a = wrng.uniform(0.0, 5.0 if noisy else 3.0), wrng.uniform(0, 2 * math.pi)
    scn.wind_mean = (w * math.cos(a), w * math.sin(a))
    if noisy:
        scn.gust_std = wrng.uniform(0.0, 1.5)
        scn.gust_tau = 2.0
        scn.noise = dict(NOISE)
    return scn, info


def unary_union_bridges(bridges):
    from shapely.ops import unary_union
    return unary_union(bridges)
