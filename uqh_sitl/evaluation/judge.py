"""Judge a multi-waypoint flight from its trajectory and its scenario alone.

Nothing here reads autopilot state: the inputs are the scenario (waypoints, obstacles,
speed) and the true horizontal trajectory (ENU metres) with its times. The geometry is
shapely's (exact point-polygon distances, buffers, robust predicates) and a visibility
graph with Dijkstra of this module's own, so the reference does not share code, or
bugs, with the autopilot's `autopilot/visgraph.py` or `autopilot/geometry.py`.

Definitions (all lengths in metres, times in seconds):

- clearance: distance from the vehicle's centre to an obstacle's true shape (a circle
  exactly, a polygon by shapely), 0 inside; a *collision* is clearance < the body
  radius (0.2 m, as `uqh_sitl.world.obstacles.World`).
- safety zone: the obstacle grown by `margin` (Minkowski sum with a disk, shapely
  `buffer` with 8 segments per quarter circle: its vertices are on the exact zone's
  boundary, its chords inside it by at most R * (1 - cos(pi / 32)) for an arc of radius
  R: 2.4 cm at a polygon's corner (R = margin), 7 cm around a circle of radius 10 m).
  Zones that overlap are one region (their union).
- target of a waypoint: the waypoint itself, or, if it lies inside the union of the
  zones, its *nearest safe point* as docs/paper.md defines it: the nearest point of the
  boundary of the union grown by SAFE_OFFSET_M (0.2 m), among the points that can be
  reached from the start (not in a pocket the zones enclose; a slit between two zones,
  however narrow, connects, as a route may touch the zones). In a narrow notch between
  two zones the point 0.2 m outside both lies deeper in the notch than the notch's tip
  (0.2 / sin(a / 2) for a notch of angle a), so the grown union matters there.
  A waypoint is *passed* when the trajectory comes within `wp_radius` of the waypoint or
  of its target. `path[0]` is where the first leg is joined (the autopilot does not fly
  back to it; missions start on it), so the waypoints checked in order are path[1:-1],
  then the goal path[-1].
- reference route: start -> target(path[1]) -> ... -> target(goal), each leg the
  shortest path outside the zones (visibility graph over the zones' convex vertices).
- arrival: the first sample within `wp_radius` of the goal or its target after the last
  in-order waypoint pass (if never that close, the first within `goal_tol_m`). The goal
  is *reached* when there is an arrival and the last sample is within `goal_tol_m` (3 m).
- move start: the first sample with horizontal speed > 0.5 m/s (over 0.1 s), after the
  first sample above 90 % of the scenario's altitude (the take-off's) when `zs` is given.
- flown length: horizontal path length from the move start to the arrival, plus the
  straight distance still left from the arrival point to the goal's target (so that it
  compares with a route that ends at the target).
- flown time: arrival time - move start time (take-off and landing excluded).
- pure reference time: reference length / commanded speed.
- kinematic reference time: a point mass along the reference route, from rest at the
  start to the point `wp_radius` before its end (the arrival, as for the flight), at
  most the commanded speed, accelerating and braking at `accel`; at each route vertex of
  turn (deflection) angle D it is at most sqrt(a_lat * R), a_lat = g * tan(bank_deg),
  for the largest circular arc tangent to both segments that (i) at a waypoint cuts the
  corner by at most `wp_radius` (R <= wp_radius / (1 / cos(D/2) - 1)) and (ii) anywhere
  has tangent points within half of each adjacent segment (R <= l_min / 2 / tan(D/2);
  along the polygonal arc of a zone's rounded corner this recovers the zone radius).
  A 180 deg reversal therefore needs a stop. The route length itself is not shortened
  by the arcs. It estimates what a vehicle with those limits needs along the shortest
  safe route (not a strict bound: a flight may cut corners by up to wp_radius and its
  arrival is Euclidean), not what this autopilot does. With per-waypoint speeds each
  route segment is capped at its mission leg's speed (`leg_segment_speeds`: the leg
  that ends at the next waypoint; lower where the leg's altitude step at `climb_mps` /
  `descent_mps` needs longer than its length at that speed) and the point mass brakes
  for a slower leg before its start.
- closed passages (`gap_m`, the autopilot's AVD_GAP): two separate zone regions closer
  than gap_m are joined by the convex hull of their parts within gap_m of each other,
  for the reference route and the safe points alike.

Issue 13's checks (a judge that can call a crash a success is a defect), from the
trajectory and a state (`FlightState`: t, z, vx, vy, vz, roll, pitch, e.g. the run's
rows) alone, whatever the run's own outcome says:

- ground: after take-off (the first sample above 0.5 m), any sample below 0.05 m is a
  contact; it fails unless it is the final landing (lasting to the end, within
  goal_tol_m of the goal) and gentle (<= 2 m/s down, <= 1 m/s horizontal, <= 30 deg
  tilt, the worse of the last sample in the air and the first on the ground). An
  outcome "crash" or "collision" fails too (and never makes a flight pass), and so do
  "no_path" and "timeout" when the reference route exists;
- the end: with heights, the last sample must be on the ground (<= 0.2 m): every
  mission ends with its landing, and a vehicle left hovering has not flown it;
- waypoint altitude: with heights, a pass is a sample within wp_radius horizontally
  AND within alt_tol_m (1 m) of the waypoint's altitude; the goal too;
- speed: the horizontal speed at every sample <= the speed of the leg whose waypoint is
  next in the passage order + speed_tol_mps (1 m/s): after a waypoint's pass its next
  leg's speed holds, so a slower next leg is braked for before the pass;
- tilt: acos(cos(roll) cos(pitch)) <= angle_max_deg (ANGLE_MAX) at every sample.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import shapely
from shapely.geometry import LineString, Point
from shapely.geometry import Polygon as ShPolygon
from shapely.geometry.polygon import orient
from shapely.ops import nearest_points, unary_union

# The one import of the autopilot's obstacle types in the mission tools (the module is
# moving to autopilot/common/geometry.py): uqh_sitl.missions.generate takes them from here.
from autopilot.common.geometry import Circle, Polygon  # noqa: F401  (re-exported)

QUAD_SEGS = 8          # buffer segments per quarter circle
SAFE_OFFSET_M = 0.2    # a safe point is this far outside the zones (docs/paper.md)
LANDED_Z_M = 0.2       # the last sample at most this high: the flight ended on the ground
CORE_EPS_M = 1e-3      # segments are tested against the zones shrunk by this much
BODY_RADIUS_M = 0.2
G_MPS2 = 9.81
_INF = math.inf


# ----------------------------------------------------------------------------- geometry

def obstacle_geometry(o, grow_m: float = 0.0):
    """shapely geometry of an obstacle grown by grow_m (0: the obstacle itself)."""
    if isinstance(o, Circle):
        return Point(o.center).buffer(o.radius + grow_m, quad_segs=QUAD_SEGS)
    g = ShPolygon(o.vertices)
    return g.buffer(grow_m, quad_segs=QUAD_SEGS) if grow_m else g


def static_obstacles(scn) -> list:
    """The obstacles that do not move: the zones and the reference route are theirs (a
    moving obstacle, docs/contract.md §6, is judged by the clearance alone)."""
    motion = getattr(scn, "motion", {})
    return [o for i, o in enumerate(scn.obstacles) if i not in motion]


def _at_rest(motion, xs, ys, t):
    """The positions as seen from a moving obstacle drawn where the scenario draws it:
    each minus the obstacle's offset at its time (the same distances)."""
    if motion is None:
        return xs, ys
    dx, dy = motion.offset(t)
    return xs - dx, ys - dy


def obstacle_distance_m(o, xs, ys) -> np.ndarray:
    """Distance from each point to the obstacle's true shape (0 inside), vectorised."""
    xs = np.asarray(xs, dtype=float)
    ys = np.asarray(ys, dtype=float)
    if isinstance(o, Circle):
        return np.maximum(np.hypot(xs - o.center[0], ys - o.center[1]) - o.radius, 0.0)
    g = ShPolygon(o.vertices)
    shapely.prepare(g)
    return shapely.distance(g, shapely.points(xs, ys))


def _polygons(g):
    if g.is_empty:
        return []
    return list(g.geoms) if hasattr(g, "geoms") else [g]


class Zones:
    """The union of the safety zones of a scenario's obstacles, with the shortest paths
    around it."""

    def __init__(self, obstacles, margin_m: float = 5.0, gap_m: float = 0.0):
        self.obstacles = list(obstacles)
        self.margin_m = margin_m
        self.gap_m = gap_m
        self.union = unary_union([obstacle_geometry(o, margin_m) for o in self.obstacles]) \
            if self.obstacles else ShPolygon()
        core_r = max(margin_m - CORE_EPS_M, 0.0)
        self.core = unary_union([obstacle_geometry(o, core_r) if core_r > 0 else
                                 obstacle_geometry(o, 0.0).buffer(-CORE_EPS_M)
                                 for o in self.obstacles]) if self.obstacles else ShPolygon()
        self.bridges = _gap_bridges(self.union, gap_m)
        if self.bridges:
            self.union = unary_union([self.union, *self.bridges])
            self.core = unary_union([self.core, *[b.buffer(-CORE_EPS_M) for b in self.bridges]])
        shapely.prepare(self.core)
        shapely.prepare(self.union)
        self.nodes = self._convex_vertices()
        self._vis = None          # visibility among nodes, computed on first use

    def _convex_vertices(self) -> np.ndarray:
        """Vertices of the zone union where its boundary turns towards the zone (the
        only ones a shortest path can bend at)."""
        out = []
        for p in _polygons(self.union):
            p = orient(p, 1.0)      # exterior CCW, holes CW: the zone is on the left
            for ring in [p.exterior, *p.interiors]:
                c = np.asarray(ring.coords)[:-1]
                if len(c) < 3:
                    continue
                a, b = np.roll(c, 1, axis=0), np.roll(c, -1, axis=0)
                cross = (c[:, 0] - a[:, 0]) * (b[:, 1] - c[:, 1]) - (c[:, 1] - a[:, 1]) * (b[:, 0] - c[:, 0])
                out.append(c[cross > 1e-12])
        return np.vstack(out) if out else np.zeros((0, 2))

    def inside(self, x: float, y: float) -> bool:
        return bool(self.union.contains(Point(x, y)))

    def safe_point(self, x: float, y: float, reach_from=None) -> tuple:
        """(x, y) itself outside the zones, else its nearest safe point (module
        docstring): the nearest point SAFE_OFFSET_M outside the zones on the boundary of
        the free region that contains reach_from (the start), so never in a pocket the
        zones enclose; without reach_from, of the free region around everything."""
        pt = Point(x, y)
        if not self.union.contains(pt):
            return (float(x), float(y))
        q = nearest_points(self._free_face(reach_from).boundary, pt)[0]
        return (q.x, q.y)

    def _free_face(self, reach_from=None):
        """Where a safe point may lie: the part of the plane outside the zones that is
        connected to reach_from (default: the outer part; a route may touch the zones, so
        a slit between two zones connects), minus the zones grown by SAFE_OFFSET_M.
        Bounded by a box 1 km beyond the zones (never a nearest point)."""
        if not hasattr(self, "_faces"):
            self._grown = self.union.buffer(SAFE_OFFSET_M, quad_segs=QUAD_SEGS)
            x0, y0, x1, y1 = self._grown.bounds
            box = ShPolygon([(x0 - 1e3, y0 - 1e3), (x1 + 1e3, y0 - 1e3), (x1 + 1e3, y1 + 1e3), (x0 - 1e3, y1 + 1e3)])
            self._faces = _polygons(box.difference(self.union))
            self._face_cache = {}
        if reach_from is None:
            k = max(range(len(self._faces)), key=lambda i: self._faces[i].area)
        else:
            p = Point(*reach_from[:2])
            k = min(range(len(self._faces)), key=lambda i: self._faces[i].distance(p))
        if k not in self._face_cache:
            self._face_cache[k] = self._faces[k].difference(self._grown)
        return self._face_cache[k]

    def _visible(self, A: np.ndarray, B: np.ndarray) -> np.ndarray:
        """(K,) bool: segment A[k]-B[k] stays out of the zones (touching allowed)."""
        if len(A) == 0:
            return np.zeros(0, dtype=bool)
        if self.core.is_empty:
            return np.ones(len(A), dtype=bool)
        lines = shapely.linestrings(np.stack([A, B], axis=1))
        return ~shapely.intersects(self.core, lines)

    def _node_visibility(self) -> np.ndarray:
        if self._vis is None:
            n = len(self.nodes)
            W = np.full((n, n), _INF)
            if n:
                i, j = np.triu_indices(n, 1)
                ok = self._visible(self.nodes[i], self.nodes[j])
                d = np.hypot(*(self.nodes[i] - self.nodes[j]).T)
                W[i[ok], j[ok]] = d[ok]
                W[j[ok], i[ok]] = d[ok]
            self._vis = W
        return self._vis

    def shortest_path(self, a, b):
        """Shortest polyline a -> b outside the zones, [(x, y), ...], or None. Both ends
        must be outside the zones or on their boundary."""
        a = np.asarray(a, dtype=float)
        b = np.asarray(b, dtype=float)
        if self._visible(a[None], b[None])[0]:
            return [tuple(a), tuple(b)]
        n = len(self.nodes)
        if n == 0:
            return None
        W = np.full((n + 2, n + 2), _INF)
        W[:n, :n] = self._node_visibility()
        for k, p in ((n, a), (n + 1, b)):
            P = np.repeat(p[None], n, axis=0)
            ok = self._visible(P, self.nodes)
            d = np.hypot(*(self.nodes - p).T)
            W[k, :n] = np.where(ok, d, _INF)
            W[:n, k] = W[k, :n]
        prev = _dijkstra(W, n, n + 1)
        if prev is None:
            return None
        pts = np.vstack([self.nodes, a, b])
        seq, k = [], n + 1
        while k != -1:
            seq.append(k)
            k = prev[k]
        return [tuple(pts[k]) for k in reversed(seq)]


def _gap_bridges(union, gap_m: float) -> list:
    """Passages narrower than gap_m between separate zone regions, closed as the
    autopilot closes them (AVD_GAP, autopilot/avoidance/zones.py `gap_bridges`, not
    shared): for each pair of regions closer than gap_m, the convex hull of the parts
    of each within gap_m of the other. A notch of one region stays open."""
    if gap_m <= 0.0:
        return []
    regions = _polygons(union)
    out = []
    for i in range(len(regions)):
        for j in range(i + 1, len(regions)):
            A, B = regions[i], regions[j]
            if A.distance(B) >= gap_m:
                continue
            near = unary_union([A.intersection(B.buffer(gap_m, quad_segs=QUAD_SEGS)),
                                B.intersection(A.buffer(gap_m, quad_segs=QUAD_SEGS))])
            hull = near.convex_hull
            if hull.area > 1e-6:
                out.append(hull)
    return out


def _dijkstra(W: np.ndarray, s: int, t: int):
    """Predecessors on a shortest s -> t path in the dense weight matrix W (inf: no
    edge), or None if t is unreachable."""
    n = len(W)
    dist = np.full(n, _INF)
    dist[s] = 0.0
    done = np.zeros(n, dtype=bool)
    prev = np.full(n, -1)
    for _ in range(n):
        u = int(np.argmin(np.where(done, _INF, dist)))
        if dist[u] == _INF:
            return None
        if u == t:
            return prev
        done[u] = True
        nd = dist[u] + W[u]
        better = (nd < dist) & ~done
        dist[better] = nd[better]
        prev[better] = u
    return None


# ---------------------------------------------------------------------- reference route

@dataclass
class Reference:
    targets: list            # start, then the target of path[1], ..., of the goal
    in_zone: list            # per path index 1.. : the waypoint lies inside a zone
    route: list | None       # polyline [(x, y), ...] or None if some leg has no path
    waypoint_vertex: list    # per route vertex: it is a waypoint target
    length_m: float | None


def reference_route(scn, margin_m: float = 5.0, zones: Zones | None = None) -> Reference:
    """The shortest route start -> path[1] -> ... -> goal around the zones, waypoints in
    a zone replaced by their nearest safe point (see the module docstring)."""
    zones = zones or Zones(static_obstacles(scn), margin_m)
    targets, in_zone = [tuple(map(float, scn.start))], []
    for p in scn.path[1:]:
        inz = zones.inside(*p)
        in_zone.append(inz)
        targets.append(zones.safe_point(*p, reach_from=scn.start) if inz else tuple(map(float, p)))
    route, is_wp = [targets[0]], [True]
    if zones.inside(*targets[0]):          # a start inside a zone leaves it straight out
        sp = zones.safe_point(*targets[0])
        route.append(sp)
        is_wp.append(False)
        legs_from = sp
    else:
        legs_from = targets[0]
    for tgt in targets[1:]:
        leg = zones.shortest_path(legs_from, tgt) if math.dist(legs_from, tgt) > 1e-9 else [legs_from, tgt]
        if leg is None:
            return Reference(targets, in_zone, None, [], None)
        route.extend(leg[1:])
        is_wp.extend([False] * (len(leg) - 2) + [True])
        legs_from = tgt
    r = np.asarray(route)
    return Reference(targets, in_zone, route, is_wp, float(np.hypot(*np.diff(r, axis=0).T).sum()))


def kinematic_profile(route, speed_mps: float, accel_mps2: float = 3.0, bank_deg: float = 35.0,
                      wp_radius_m: float = 2.0, waypoint_vertex=None, ds_m: float = 0.05,
                      seg_speeds_mps=None):
    """Arc length s (m) and speed v (m/s) samples of the kinematic reference along a
    route (see the module docstring). seg_speeds_mps: a speed limit per route segment
    (per-leg speeds, `leg_segment_speeds`) instead of the one speed_mps: the point mass
    is at most each segment's limit on it, and changes speed at `accel_mps2` before and
    after (braking to a slower leg before its start, accelerating after it)."""
    r = np.asarray(route, dtype=float)
    seg = np.hypot(*np.diff(r, axis=0).T)
    keep = np.concatenate([[True], seg > 1e-9])       # drop repeated points
    if seg_speeds_mps is not None:
        seg_speeds_mps = np.asarray(seg_speeds_mps, dtype=float)[keep[1:]]
        speed_mps = float(seg_speeds_mps.max()) if len(seg_speeds_mps) else float(speed_mps)
    r = r[keep]
    wpv = np.asarray(waypoint_vertex if waypoint_vertex is not None else [False] * len(keep))[keep]
    seg = np.hypot(*np.diff(r, axis=0).T)
    s_v = np.concatenate([[0.0], np.cumsum(seg)])
    L = s_v[-1]
    a_lat = G_MPS2 * math.tan(math.radians(bank_deg))
    caps = [(0.0, 0.0), (L, 0.0)]
    for i in range(1, len(r) - 1):
        u, w = r[i] - r[i - 1], r[i + 1] - r[i]
        c = float(np.clip(np.dot(u, w) / (seg[i - 1] * seg[i]), -1.0, 1.0))
        D = math.acos(c)
        if D < 1e-6:
            continue
        if D > math.pi - 1e-6:
            caps.append((s_v[i], 0.0))
            continue
        R = min(seg[i - 1], seg[i]) / 2.0 / math.tan(D / 2.0)
        if wpv[i]:
            R = min(R, wp_radius_m / (1.0 / math.cos(D / 2.0) - 1.0))
        caps.append((s_v[i], min(speed_mps, math.sqrt(a_lat * R))))
    n = max(int(math.ceil(L / ds_m)), 1)
    s = np.linspace(0.0, L, n + 1)
    v = np.full(s.shape, float(speed_mps))
    for sk, vk in caps:
        v = np.minimum(v, np.sqrt(vk * vk + 2.0 * accel_mps2 * np.abs(s - sk)))
    if seg_speeds_mps is not None:
        # the envelope of a piecewise limit: min over segments of sqrt(c^2 + 2 a d(s, segment))
        for a0, a1, c in zip(s_v[:-1], s_v[1:], seg_speeds_mps):
            d = np.maximum(np.maximum(a0 - s, s - a1), 0.0)
            v = np.minimum(v, np.sqrt(c * c + 2.0 * accel_mps2 * d))
    return s, v


def leg_segment_speeds(ref, scn, climb_mps: float | None = None, descent_mps: float | None = None) -> list:
    """The speed limit of each segment of the reference route: its mission leg's speed
    (the leg that ends at the next waypoint, scn.waypoint_speed), reduced where the
    leg's altitude step cannot be flown in the leg's horizontal length at climb_mps up
    or descent_mps down (as ArduCopter reduces the horizontal speed so that both arrive
    together, WPNAV_SPEED_UP / WPNAV_SPEED_DN; None: no vertical limit)."""
    route, wpv = ref.route, ref.waypoint_vertex
    seg = [math.dist(a, b) for a, b in zip(route[:-1], route[1:])]
    leg_of, k = [], 1
    for j in range(len(seg)):
        leg_of.append(k)
        if wpv[j + 1]:
            k += 1
    n_legs = max(leg_of) if leg_of else 0
    leg_len = [0.0] * (n_legs + 1)
    for j, L in zip(leg_of, seg):
        leg_len[j] += L
    caps = [0.0] * (n_legs + 1)
    for j in range(1, n_legs + 1):
        v = scn.waypoint_speed(j)
        dz = scn.waypoint_alt(j) - scn.waypoint_alt(j - 1)
        lim = climb_mps if dz > 0 else descent_mps
        if lim and abs(dz) > 1e-9 and leg_len[j] > 0:
            v = min(v, lim * leg_len[j] / abs(dz))
        caps[j] = v
    return [caps[j] for j in leg_of]


def profile_time_s(s, v, s_end: float | None = None) -> float:
    """Time to go from s[0] to s_end (default the end) on the profile (exact for
    constant acceleration between samples)."""
    if s_end is not None:
        m = s <= s_end + 1e-12
        s, v = s[m], v[m]
    ds = np.diff(s)
    vm = v[:-1] + v[1:]
    return float(np.sum(np.where(vm > 0, 2.0 * ds / np.maximum(vm, 1e-12), _INF)))


# ------------------------------------------------------------------------------- verdict

GROUND_Z_M = 0.05          # a sample this low after take-off is on the ground
AIRBORNE_Z_M = 0.5         # take-off: the first sample above this
LANDING_MAX_DOWN_MPS = 2.0  # a touch-down faster than this (or the two below) is an impact
LANDING_MAX_HORIZ_MPS = 1.0
LANDING_MAX_TILT_DEG = 30.0


@dataclass
class FlightState:
    """True state samples at their own times (e.g. a run's 50 Hz rows, report.COLUMNS):
    t (s), x, y, z (m, ENU), vx, vy, vz (m/s), roll, pitch (rad) as arrays; z, vz, roll
    and pitch may be None (not checked)."""
    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    vx: np.ndarray
    vy: np.ndarray
    z: np.ndarray | None = None
    vz: np.ndarray | None = None
    roll: np.ndarray | None = None
    pitch: np.ndarray | None = None

    @classmethod
    def from_rows(cls, rows) -> "FlightState":
        """From `uqh_sitl.runner.run.RunResult.rows` (t, x, y, z, vx, vy, vz, roll, pitch, ...)."""
        a = np.array([r[:9] for r in rows], dtype=float).reshape(-1, 9)
        return cls(t=a[:, 0], x=a[:, 1], y=a[:, 2], z=a[:, 3], vx=a[:, 4], vy=a[:, 5], vz=a[:, 6],
                   roll=a[:, 7], pitch=a[:, 8])

    @classmethod
    def from_positions(cls, t, xs, ys, zs=None) -> "FlightState":
        """Velocities by backward differences of the positions (the first sample: 0);
        no attitude."""
        t, xs, ys = (np.asarray(a, dtype=float) for a in (t, xs, ys))

        def rate(p):
            r = np.zeros_like(p)
            if len(p) > 1:
                r[1:] = np.diff(p) / np.maximum(np.diff(t), 1e-12)
            return r
        z = np.asarray(zs, dtype=float) if zs is not None else None
        return cls(t=t, x=xs, y=ys, vx=rate(xs), vy=rate(ys), z=z, vz=rate(z) if z is not None else None)

    def tilt_deg(self) -> np.ndarray | None:
        if self.roll is None or self.pitch is None:
            return None
        return np.degrees(np.arccos(np.clip(np.cos(self.roll) * np.cos(self.pitch), -1.0, 1.0)))


@dataclass
class GroundContact:
    t_s: float
    xy: tuple
    down_mps: float          # vertical speed into the ground (positive down)
    horiz_mps: float
    tilt_deg: float | None
    final_landing: bool      # the contact that lasts to the end, at the goal
    hard: bool               # faster or more tilted than a landing


def ground_contacts(st: FlightState, goal_points, goal_tol_m: float = 3.0) -> list:
    """Every touch-down after take-off (a sample below GROUND_Z_M after the first one above
    AIRBORNE_Z_M), with the speeds and tilt at the touch-down (the worse of the last sample
    in the air and the first on the ground: the simulator's ground stops the vehicle)."""
    if st.z is None or len(st.z) == 0:
        return []
    z = st.z
    up = np.nonzero(z > AIRBORNE_Z_M)[0]
    if not len(up):
        return []
    k_to = int(up[0])
    low = z < GROUND_Z_M
    low[:k_to] = False
    starts = np.nonzero(low & ~np.concatenate([[False], low[:-1]]))[0]
    vh = np.hypot(st.vx, st.vy)
    vz = st.vz if st.vz is not None else np.zeros_like(z)
    tilt = st.tilt_deg()
    out = []
    for i in starts:
        i = int(i)
        k = [max(i - 1, 0), i]
        down = float(max(-vz[k[0]], -vz[k[1]], 0.0))
        hz = float(max(vh[k[0]], vh[k[1]]))
        tl = float(max(tilt[k[0]], tilt[k[1]])) if tilt is not None else None
        xy = (float(st.x[i]), float(st.y[i]))
        lasts = bool(low[i:].all())
        at_goal = min(math.dist(xy, g) for g in goal_points) <= goal_tol_m
        hard = down > LANDING_MAX_DOWN_MPS or hz > LANDING_MAX_HORIZ_MPS or \
            (tl is not None and tl > LANDING_MAX_TILT_DEG)
        out.append(GroundContact(float(st.t[i]), xy, down, hz, tl, lasts and at_goal, hard))
    return out


@dataclass
class WaypointPass:
    index: int               # index in scn.path
    waypoint: tuple
    target: tuple            # the waypoint, or its nearest safe point
    in_zone: bool
    passed_t_s: float | None  # first in-order pass
    closest_m: float         # closest approach to the waypoint or target, whole flight
    alt_m: float | None = None       # the waypoint's altitude (heights given)
    alt_error_m: float | None = None  # height - altitude at the pass, or the smallest |error|
    #                                   within wp_radius after the previous pass (signed)


@dataclass
class Verdict:
    passed: bool
    reasons: list
    collided: bool
    collision_t_s: float | None
    min_clearance_m: float           # inf without obstacles
    clearance_m: list                # per obstacle
    waypoints: list                  # WaypointPass for path[1:-1]
    n_passed_in_order: int
    all_waypoints_in_order: bool
    goal_target: tuple
    goal_reached: bool
    final_goal_distance_m: float
    move_t_s: float | None
    arrival_t_s: float | None
    flown_length_m: float
    ref_length_m: float | None
    length_ratio: float | None
    flown_time_s: float | None
    ref_time_pure_s: float | None
    ref_time_kin_s: float | None
    time_ratio_pure: float | None
    time_ratio_kin: float | None
    ref_route: list | None = field(default=None, repr=False)
    ground_contacts: list = field(default_factory=list)   # GroundContact after take-off
    ground_impact: bool = False      # a contact that is not the final landing, or a hard one
    max_speed_excess_mps: float | None = None   # max over samples of speed - the leg's speed
    speed_excess_t_s: float | None = None
    max_tilt_deg: float | None = None
    max_alt_error_m: float | None = None        # max |height - altitude| at the passes
    goal_alt_error_m: float | None = None
    missed_alt_error_m: float | None = None     # the first waypoint missed on altitude: its error
    outcome: str | None = None

    def summary(self) -> dict:
        d = {k: getattr(self, k) for k in (
            "passed", "collided", "min_clearance_m", "n_passed_in_order", "all_waypoints_in_order",
            "goal_reached", "flown_length_m", "ref_length_m", "length_ratio", "flown_time_s",
            "ref_time_pure_s", "ref_time_kin_s", "time_ratio_pure", "time_ratio_kin",
            "ground_impact", "max_speed_excess_mps", "max_tilt_deg", "max_alt_error_m", "goal_alt_error_m",
            "missed_alt_error_m")}
        d["n_ground_contacts"] = len(self.ground_contacts)
        hard = [c for c in self.ground_contacts if c.hard or not c.final_landing]
        d["impact_down_mps"] = max((c.down_mps for c in hard), default=None)
        d["reasons"] = list(self.reasons)
        return d


def judge(scn, xs, ys, zs=None, t=None, wp_radius=2.0, margin=5.0, speed=None, accel=3.0, *,
          dt_s: float = 0.004, bank_deg: float = 35.0, goal_tol_m: float = 3.0,
          min_clearance_all_m: float = 3.0, max_length_ratio: float = 1.4,
          max_time_ratio: float = 1.3, body_radius_m: float = BODY_RADIUS_M,
          zones: Zones | None = None, ref: Reference | None = None,
          state: FlightState | None = None, outcome: str | None = None,
          alt_tol_m: float = 1.0, speed_tol_mps: float = 1.0, angle_max_deg: float | None = None,
          climb_mps: float | None = None, descent_mps: float | None = None,
          gap_m: float = 0.0) -> Verdict:
    """Judge one flight. xs, ys (m, ENU): true horizontal positions; zs (m, up): optional
    heights at the same samples; t (s): sample times, default (k + 1) * dt_s (the
    positions `run_scenario` records after each 4 ms exchange step). speed (m/s):
    commanded speed, default scn.speed (a scenario with per-waypoint speeds is judged at
    each leg's speed, scn.waypoint_speed); accel (m/s^2): WPNAV_ACCEL.
    state: the true state at its own times (FlightState, e.g. the run's rows), default
    from the positions by differences. outcome: the run's own outcome, only ever a reason
    more to fail ("crash", "collision"), never a reason to pass.

    `passed` is true when there is no collision, no ground contact after take-off other
    than a gentle final landing at the goal (<= 2 m/s down, <= 1 m/s horizontal, <= 30 deg
    tilt), every waypoint is passed in order (within wp_radius horizontally and, with
    heights, within alt_tol_m of its altitude), the goal is reached (final position within
    goal_tol_m of the goal or its target; with heights, passed within alt_tol_m of its
    altitude), the horizontal speed is at most the current leg's speed + speed_tol_mps at
    every sample (the leg whose waypoint is next in the passage order), the tilt at most
    angle_max_deg at every sample (when given and the state has attitude), the minimum
    clearance is >= min_clearance_all_m, and the length ratio and the kinematic time ratio
    are at most max_length_ratio and max_time_ratio; `reasons` says which failed. The
    kinematic reference flies each leg at its speed, slower where climb_mps / descent_mps
    cannot make the leg's altitude step in its length. gap_m: the autopilot's AVD_GAP
    (passages narrower than it are closed in the reference too). The 95 % figures
    (clearance >= 4 m, length ratio <= 1.25) are fleet targets checked by the caller."""
    xs = np.asarray(xs, dtype=float)
    ys = np.asarray(ys, dtype=float)
    n = len(xs)
    t = np.asarray(t, dtype=float) if t is not None else (np.arange(n) + 1) * dt_s
    speed = float(speed if speed is not None else scn.speed)
    zones = zones or Zones(static_obstacles(scn), margin, gap_m)
    ref = ref or reference_route(scn, margin, zones)
    zs = np.asarray(zs, dtype=float) if zs is not None else None
    st = state if state is not None else FlightState.from_positions(t, xs, ys, zs)
    reasons = []
    if outcome in ("crash", "collision"):
        reasons.append(f"outcome {outcome}")

    # clearance and collision
    clear = [obstacle_distance_m(o, *_at_rest(getattr(scn, "motion", {}).get(i), xs, ys, t))
             for i, o in enumerate(scn.obstacles)]
    clearance_m = [float(c.min()) if n else _INF for c in clear]
    cmin = np.min(np.vstack(clear), axis=0) if clear and n else np.full(n, _INF)
    min_clear = float(cmin.min()) if n else _INF
    hit = np.nonzero(cmin < body_radius_m)[0]
    collided = len(hit) > 0
    collision_t = float(t[hit[0]]) if collided else None
    if collided:
        reasons.append(f"collision at t={collision_t:.1f} s")
    elif min_clear < min_clearance_all_m:
        reasons.append(f"clearance {min_clear:.2f} m < {min_clearance_all_m:g} m")

    # the ground, from the trajectory alone
    goal, gtgt = tuple(scn.path[-1]), ref.targets[-1]
    contacts = ground_contacts(st, [goal, gtgt], goal_tol_m)
    impact = False
    for c in contacts:
        how = (f"{c.down_mps:.1f} m/s down, {c.horiz_mps:.1f} m/s horizontal"
               + (f", tilt {c.tilt_deg:.0f} deg" if c.tilt_deg is not None else ""))
        if not c.final_landing:
            impact = True
            reasons.append(f"ground contact at t={c.t_s:.1f} s ({c.xy[0]:.0f}, {c.xy[1]:.0f}), "
                           f"not the final landing at the goal: {how}")
        elif c.hard:
            impact = True
            reasons.append(f"hard landing at t={c.t_s:.1f} s: {how}")

    # waypoints in order (the earliest pass of each after the previous one: an in-order
    # sequence of passes exists iff this greedy one finds it); with heights a pass is
    # also within alt_tol_m of the waypoint's altitude
    passes, k0, n_in_order = [], 0, 0
    for i, (wp, tgt, inz) in enumerate(zip(scn.path[1:-1], ref.targets[1:-1], ref.in_zone[:-1]), start=1):
        d = np.minimum(np.hypot(xs - wp[0], ys - wp[1]), np.hypot(xs - tgt[0], ys - tgt[1]))
        closest = float(d.min()) if n else _INF
        alt = scn.waypoint_alt(i) if zs is not None else None
        near = d <= wp_radius
        ok = near & (np.abs(zs - alt) <= alt_tol_m) if zs is not None else near
        hits = np.nonzero(ok[k0:])[0] if n_in_order == i - 1 else []
        err = None
        if len(hits):
            k0 += int(hits[0])
            n_in_order += 1
            if zs is not None:
                err = float(zs[k0] - alt)
            passes.append(WaypointPass(i, tuple(wp), tgt, inz, float(t[k0]), closest, alt, err))
        else:
            if zs is not None and n_in_order == i - 1:
                cand = np.nonzero(near[k0:])[0]
                if len(cand):
                    e = zs[k0:][cand] - alt
                    err = float(e[np.argmin(np.abs(e))])
            passes.append(WaypointPass(i, tuple(wp), tgt, inz, None, closest, alt, err))
    all_in_order = n_in_order == len(passes)
    if not all_in_order:
        missed = [p.index for p in passes if p.passed_t_s is None]
        w = passes[missed[0] - 1]
        if w.alt_error_m is not None:
            reasons.append(f"waypoint {w.index} passed {abs(w.alt_error_m):.1f} m "
                           f"{'below' if w.alt_error_m < 0 else 'above'} its altitude {w.alt_m:g} m "
                           f"(tolerance {alt_tol_m:g} m)")
        else:
            reasons.append(f"waypoint {w.index} not passed in order (closest {w.closest_m:.1f} m)")
    errs = [abs(p.alt_error_m) for p in passes if p.passed_t_s is not None and p.alt_error_m is not None]
    max_alt_err = max(errs) if errs else None
    miss = [p.alt_error_m for p in passes if p.passed_t_s is None and p.alt_error_m is not None]

    # the goal
    dgoal = np.minimum(np.hypot(xs - goal[0], ys - goal[1]), np.hypot(xs - gtgt[0], ys - gtgt[1]))
    arr = np.nonzero(dgoal[k0:] <= wp_radius)[0]
    goal_alt_err = None
    if zs is not None and len(arr):
        e = zs[k0:][arr] - scn.waypoint_alt(len(scn.path) - 1)
        goal_alt_err = float(e[np.argmin(np.abs(e))])
        if abs(goal_alt_err) > alt_tol_m:
            reasons.append(f"goal passed {abs(goal_alt_err):.1f} m {'below' if goal_alt_err < 0 else 'above'} "
                           f"its altitude {scn.waypoint_alt(len(scn.path) - 1):g} m (tolerance {alt_tol_m:g} m)")
    if not len(arr):             # landed near, not within wp_radius: the first within goal_tol_m
        arr = np.nonzero(dgoal[k0:] <= goal_tol_m)[0]
    i_arr = k0 + int(arr[0]) if len(arr) else None
    final_d = float(dgoal[-1]) if n else _INF
    goal_reached = i_arr is not None and final_d <= goal_tol_m
    if not goal_reached:
        reasons.append(f"goal not reached (final distance {final_d:.1f} m)")

    # horizontal speed against the current leg's (the leg of the next waypoint to pass)
    excess = excess_t = None
    if len(st.t):
        pass_t = np.array([p.passed_t_s for p in passes if p.passed_t_s is not None])
        nxt = np.minimum(1 + np.searchsorted(pass_t, st.t, side="right"), len(scn.path) - 1)
        lim = np.array([scn.waypoint_speed(i) for i in range(len(scn.path))])[nxt] \
            if len(scn.path) > 1 else np.full(len(st.t), speed)
        if not (scn.path_speed and any(v is not None for v in scn.path_speed)):
            lim = np.full(len(st.t), speed)           # one speed for the mission (or as given)
        over = np.hypot(st.vx, st.vy) - lim
        k = int(np.argmax(over))
        excess, excess_t = float(over[k]), float(st.t[k])
        if excess > speed_tol_mps:
            reasons.append(f"horizontal speed {over[k] + lim[k]:.1f} m/s > leg {int(nxt[k])}'s "
                           f"{lim[k]:g} + {speed_tol_mps:g} m/s at t={excess_t:.1f} s")

    # tilt
    tilt = st.tilt_deg()
    max_tilt = float(tilt.max()) if tilt is not None and len(tilt) else None
    if max_tilt is not None and angle_max_deg is not None and max_tilt > angle_max_deg:
        kt = int(np.argmax(tilt))
        reasons.append(f"tilt {max_tilt:.1f} deg > ANGLE_MAX {angle_max_deg:g} deg at t={float(st.t[kt]):.1f} s")

    # move start: horizontal speed over 0.1 s
    lag = max(1, int(round(0.1 / max(float(np.median(np.diff(t))) if n > 1 else dt_s, 1e-9))))
    i_move = None
    if n > lag:
        v = np.hypot(xs[lag:] - xs[:-lag], ys[lag:] - ys[:-lag]) / np.maximum(t[lag:] - t[:-lag], 1e-9)
        moving = v > 0.5
        if zs is not None:        # after the climb: from the first sample above 90 % of the take-off altitude
            up = np.nonzero(zs[:-lag] > 0.9 * scn.altitude)[0]
            moving[:int(up[0]) if len(up) else len(moving)] = False
        mv = np.nonzero(moving)[0]
        i_move = int(mv[0]) if len(mv) else None
    move_t = float(t[i_move]) if i_move is not None else None

    # flown length and time
    i0 = i_move if i_move is not None else 0
    i1 = i_arr if i_arr is not None else n - 1
    if n > 1 and i1 > i0:
        flown = float(np.hypot(np.diff(xs[i0:i1 + 1]), np.diff(ys[i0:i1 + 1])).sum())
    else:
        flown = 0.0
    if i_arr is not None:
        flown += math.hypot(xs[i_arr] - gtgt[0], ys[i_arr] - gtgt[1])
    arrival_t = float(t[i_arr]) if i_arr is not None else None
    flown_time = arrival_t - move_t if arrival_t is not None and move_t is not None else None

    L = ref.length_m
    if L is not None and outcome in ("no_path", "timeout"):
        # a route exists: the mission was not flown to its end, whatever else it did
        reasons.append(f"outcome {outcome} although a route exists")
    if zs is not None and n and zs[-1] > LANDED_Z_M:
        reasons.append(f"not landed at the end (height {zs[-1]:.1f} m): the mission ends with a landing")
    if L is None:
        reasons.append("no reference route (a waypoint is unreachable around the zones)")
        length_ratio = t_pure = t_kin = tr_pure = tr_kin = None
    else:
        length_ratio = flown / L if L > 0 else None
        per_leg = bool(scn.path_speed and any(v is not None for v in scn.path_speed)) or \
            bool(scn.path_alt and (climb_mps or descent_mps))
        segv = leg_segment_speeds(ref, scn, climb_mps, descent_mps) if per_leg else None
        if segv is not None:
            t_pure = float(sum(math.dist(a, b) / v for a, b, v in zip(ref.route[:-1], ref.route[1:], segv)))
        else:
            t_pure = L / speed
        s, v = kinematic_profile(ref.route, speed, accel, bank_deg, wp_radius, ref.waypoint_vertex,
                                 seg_speeds_mps=segv)
        t_kin = profile_time_s(s, v, max(L - wp_radius, 0.0))
        tr_pure = flown_time / t_pure if flown_time is not None and t_pure > 0 else None
        tr_kin = flown_time / t_kin if flown_time is not None and t_kin > 0 else None
        if length_ratio is not None and length_ratio > max_length_ratio:
            reasons.append(f"length ratio {length_ratio:.2f} > {max_length_ratio:g}")
        if tr_kin is not None and tr_kin > max_time_ratio:
            reasons.append(f"time ratio {tr_kin:.2f} > {max_time_ratio:g} (kinematic reference {t_kin:.1f} s)")

    return Verdict(passed=not reasons, reasons=reasons, collided=collided, collision_t_s=collision_t,
                   min_clearance_m=min_clear, clearance_m=clearance_m, waypoints=passes,
                   n_passed_in_order=n_in_order, all_waypoints_in_order=all_in_order,
                   goal_target=gtgt, goal_reached=goal_reached, final_goal_distance_m=final_d,
                   move_t_s=move_t, arrival_t_s=arrival_t, flown_length_m=flown, ref_length_m=L,
                   length_ratio=length_ratio, flown_time_s=flown_time, ref_time_pure_s=t_pure,
                   ref_time_kin_s=t_kin, time_ratio_pure=tr_pure, time_ratio_kin=tr_kin,
                   ref_route=ref.route, ground_contacts=contacts, ground_impact=impact,
                   max_speed_excess_mps=excess, speed_excess_t_s=excess_t, max_tilt_deg=max_tilt,
                   max_alt_error_m=max_alt_err, goal_alt_error_m=goal_alt_err,
                   missed_alt_error_m=miss[0] if miss else None, outcome=outcome)


def judge_run(res, **kw) -> Verdict:
    """judge() on a `uqh_sitl.runner.run.RunResult`: its true positions at every exchange step,
    heights interpolated from its 50 Hz rows, and the rows themselves (t, z, vx, vy, vz,
    roll, pitch) as the state for the ground, speed and tilt checks; the run's outcome
    only as a reason more to fail. The run's configured WPNAV_RADIUS, AVD_MARGIN,
    WPNAV_ACCEL, ANGLE_MAX and AVD_GAP unless given."""
    kw.setdefault("wp_radius", res.wp_radius_m)
    kw.setdefault("margin", res.margin_m)
    kw.setdefault("accel", res.accel_mps2)
    kw.setdefault("angle_max_deg", getattr(res, "angle_max_deg", None))
    kw.setdefault("gap_m", getattr(res, "gap_m", 0.0))
    kw.setdefault("outcome", res.outcome)
    n = len(res.xs)
    t = (np.arange(n) + 1) * 0.004
    zs = None
    if res.rows:
        st = FlightState.from_rows(res.rows)
        kw.setdefault("state", st)
        zs = np.interp(t, st.t, st.z)
    return judge(res.scenario, res.xs, res.ys, zs=zs, t=t, **kw)
