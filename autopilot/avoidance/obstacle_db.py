"""The obstacle database (issue 16; ArduPilot's AP_OADatabase, kept as shapes): what the
proximity sensor saw, in the earth frame, as obstacles the planner and the safety layer
use like the fences. Sans-IO: scans and the vehicle's pose in, shapes out.

- A scan's returns become points (ENU) with the time they were seen and the ray that
  saw them. A return within `merge_m` of a stored point refreshes that point (a static
  obstacle seen again does not fill the store); a return within `known_m` of a known
  fence's outline is the fence's and is not stored. A sector that reads clear removes
  the stored points inside its wedge: what moved or was a wrong reading goes.
- At most `size` points (OA_DB_SIZE); a point lives `expire_s` (OA_DB_EXPIRE) since it
  was last seen. When full, a new point replaces the stored point farthest from the
  vehicle, if that one is farther than the new one.
- `shapes()`: the points within `cluster_m` of each other are one obstacle; a cluster
  that strays more than `flat_m` from its principal line is split at its median along
  it (an L or a U seen from inside is two or three walls, and the hull of its points
  never covers the space the vehicle sees into); each piece becomes the convex hull of
  its points and of the same points `depth_m` farther along their rays (an obstacle is
  assumed that deep behind the surface seen), a lone point a circle. The planner's
  zones inflate them by AVD_MARGIN as they do the fences.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..common.frames import sector_bearing_enu
from ..common.geometry import Circle, Polygon, convex_hull
from ..common.messages import OaDbItems
from .tracking import TRACK_RADIUS_M, Tracker, blobs
from .zones import SafetyZones

LONE_RADIUS_M = 0.5      # a lone return: a circle this big, depth_m / 2 behind the return
HISTORY_MAX = 20000      # points kept for the report's picture


def _increment(scan) -> float:
    """A scan's sector width (deg)."""
    a = scan.angles_deg
    return abs(a[1] - a[0]) if len(a) > 1 else 5.0


@dataclass(frozen=True, slots=True)
class ObstacleDbConfig:
    size: int = 100            # OA_DB_SIZE
    expire_s: float = 10.0     # OA_DB_EXPIRE
    merge_m: float = 1.0       # a return this close to a stored point refreshes it
    cluster_m: float = 3.0     # points this close are one obstacle
    flat_m: float = 0.75       # a cluster straying more than this from a line is split
    depth_m: float = 3.0       # obstacles are taken this deep behind the surface seen
    known_m: float = 1.0       # returns this close to a known fence are the fence's
    predict_s: float = 4.0     # a moving cluster's shape is swept over this long of its motion
    fresh_s: float = 0.3       # ... from the points seen this recently (not the trail it left)


class ObstacleDatabase:
    def __init__(self, cfg: ObstacleDbConfig | None = None):
        self.cfg = cfg or ObstacleDbConfig()
        self._alloc(self.cfg.size)
        self._known_edges = np.zeros((0, 4))
        self._known_circ = np.zeros((0, 3))
        self.version = 0               # counts changes of the stored points
        self.history: list = []        # every point stored (ENU), up to HISTORY_MAX (reports)
        self._shapes_key = None
        self._shapes: list = []
        self.now_shapes: list = []     # the shapes unswept (where moving obstacles are now): the safety layer's
        self._items_key = None
        self._items = None
        self.tracker = Tracker()       # the compact blobs of each scan, tracked (tracking.py)

    def _alloc(self, n: int) -> None:
        self.p = np.zeros((n, 2))       # the points, ENU (m)
        self.u = np.zeros((n, 2))       # the unit ray that saw each
        self.t = np.full(n, -math.inf)  # when each was last seen (s); -inf: a free slot
        self.w = np.zeros(n)            # the half-width of the beam that saw it there (m)

    def configure(self, cfg: ObstacleDbConfig) -> None:
        if cfg.size != self.cfg.size:
            keep = np.argsort(-self.t)[:cfg.size]
            p, u, t, w = self.p[keep], self.u[keep], self.t[keep], self.w[keep]
            self._alloc(cfg.size)
            self.p[:len(keep)], self.u[:len(keep)], self.t[:len(keep)], self.w[:len(keep)] = p, u, t, w
            self.version += 1
        self.cfg = cfg

    def set_known(self, shapes) -> None:
        """The fences (Polygon / Circle, ENU): returns on their outlines are not stored."""
        edges, circ = [], []
        for s in shapes:
            if isinstance(s, Circle):
                circ.append((s.center[0], s.center[1], s.radius))
            else:
                v = np.asarray(s.vertices, dtype=float)
                edges.append(np.hstack([v, np.roll(v, -1, axis=0)]))
        self._known_edges = np.vstack(edges) if edges else np.zeros((0, 4))
        self._known_circ = np.asarray(circ, dtype=float).reshape(-1, 3)

    # -- the store ---------------------------------------------------------------------------
    def alive(self, t: float) -> np.ndarray:
        """Which slots hold a point seen within expire_s of t."""
        return self.t > t - self.cfg.expire_s

    def points(self, t: float) -> np.ndarray:
        return self.p[self.alive(t)]

    def items(self, t: float) -> OaDbItems:
        """The live points as telemetry sends them (ADSB_VEHICLE "OA_DB"), built again
        only when a point was stored, refreshed, moved or expired."""
        alive = self.alive(t)
        key = (self.version, self.t.tobytes(), alive.tobytes())
        if key != self._items_key:
            idx = np.nonzero(alive)[0]
            self._items_key = key
            self._items = OaDbItems(t, tuple(idx.tolist()), tuple(self.p[idx, 0].tolist()),
                                    tuple(self.p[idx, 1].tolist()), tuple(self.w[idx].tolist()),
                                    tuple(self.t[idx].tolist()))
        return self._items

    def __len__(self) -> int:
        return int(np.isfinite(self.t).sum())

    def _near_known(self, P: np.ndarray, W: np.ndarray) -> np.ndarray:
        """Points within known_m (and their beam's half-width W) of a fence's outline."""
        out = np.zeros(len(P), dtype=bool)
        k = (self.cfg.known_m + W)[:, None]
        E = self._known_edges
        x, y = P[:, 0:1], P[:, 1:2]
        if len(E):
            ax, ay, bx, by = E[:, 0][None], E[:, 1][None], E[:, 2][None], E[:, 3][None]
            dx, dy = bx - ax, by - ay
            L2 = np.where(dx * dx + dy * dy == 0.0, 1.0, dx * dx + dy * dy)
            tt = np.clip(((x - ax) * dx + (y - ay) * dy) / L2, 0.0, 1.0)
            out |= (np.hypot(x - ax - tt * dx, y - ay - tt * dy) < k).any(axis=1)
        C = self._known_circ
        if len(C):
            out |= (np.hypot(x - C[:, 0][None], y - C[:, 1][None]) - C[:, 2][None] < k).any(axis=1)
        return out

    def add_scan(self, t: float, x: float, y: float, psi: float, scan) -> int:
        """A ProximityScan taken at (x, y) with heading psi (ENU) -> the number of
        points stored or refreshed."""
        cfg = self.cfg
        if cfg.size <= 0:
            return 0
        th = sector_bearing_enu(np.asarray(scan.angles_deg, dtype=float), psi, scan.body_frd)
        r = np.asarray(scan.ranges_m, dtype=float)
        U = np.column_stack([np.cos(th), np.sin(th)])
        alive = self.alive(t)
        self.t[~alive] = -math.inf
        changed = self._clear_passed(x, y, U, r, scan.max_m, math.radians(_increment(scan)) / 2.0)
        hit = np.isfinite(r) & (r <= scan.max_m)
        if not hit.any():
            self.tracker.update(t, [])
            if changed:
                self.version += 1
            return 0
        P = np.column_stack([x + r[hit] * U[hit, 0], y + r[hit] * U[hit, 1]])
        Uh = U[hit]
        # a return is somewhere across its beam: half a sector's width either side
        W = r[hit] * math.tan(math.radians(_increment(scan)) / 2.0)
        keep = ~self._near_known(P, W)
        P, Uh, W = P[keep], Uh[keep], W[keep]
        self.tracker.update(t, blobs(P, np.nonzero(hit)[0][keep], r, scan.max_m, cfg.cluster_m, x, y))
        n = 0
        if len(P):
            occ = np.isfinite(self.t)
            idx = np.nonzero(occ)[0]
            if len(idx):
                d2 = ((P[:, None, :] - self.p[idx][None]) ** 2).sum(axis=2)
                j = d2.argmin(axis=1)
                seen = d2[np.arange(len(P)), j] < cfg.merge_m ** 2
                # seen again: refreshed where it is (a point does not move, so the shapes
                # stay), unless this beam is much narrower (nearer): then the better one
                js = idx[j[seen]]
                self.t[js] = t
                better = W[seen] < 0.7 * self.w[js]
                if better.any():
                    jb = js[better]
                    self.p[jb], self.u[jb], self.w[jb] = P[seen][better], Uh[seen][better], W[seen][better]
                    changed = True
                P, Uh, W = P[~seen], Uh[~seen], W[~seen]
            if len(P):
                n = self._insert(t, x, y, P, Uh, W)
                self.version += 1
        if changed:
            self.version += 1
        return n

    def _insert(self, t, x, y, P, U, W) -> int:
        """New points into free slots, then in place of the stored points farthest from
        the vehicle while those are farther than the new ones (the nearest first)."""
        free = np.nonzero(~np.isfinite(self.t))[0]
        order = np.argsort(((P - (x, y)) ** 2).sum(axis=1), kind="stable")
        P, U, W = P[order], U[order], W[order]
        k = min(len(free), len(P))
        slots = list(free[:k])
        if k < len(P):
            occ = np.nonzero(np.isfinite(self.t))[0]
            occ = occ[~np.isin(occ, slots)]
            far = ((self.p[occ] - (x, y)) ** 2).sum(axis=1)
            by_far = np.argsort(-far, kind="stable")
            near = ((P[k:] - (x, y)) ** 2).sum(axis=1)
            for i, f in zip(range(len(near)), by_far.tolist()):
                if far[f] <= near[i]:
                    break
                slots.append(occ[f])
        m = len(slots)
        self.p[slots] = P[:m]
        self.u[slots] = U[:m]
        self.w[slots] = W[:m]
        self.t[slots] = t
        self.history += P[:m].tolist()[:max(0, HISTORY_MAX - len(self.history))]
        return m

    def _clear_passed(self, x, y, U, r, max_m, half_rad) -> bool:
        """Stored points inside the wedge of a sector that reads clear (nothing within
        its range, anywhere across it): removed. (A sector with a return says little of
        a point short of it: at a grazing wall, or a point placed at the centre of its
        beam, it would clear what is there.)"""
        occ = np.nonzero(np.isfinite(self.t))[0]
        if not len(occ):
            return False
        ok = np.isinf(r)
        if not ok.any():
            return False
        Uo = U[ok]
        q = self.p[occ] - (x, y)                       # points from the vehicle
        along = q @ Uo.T                               # (points, clear sectors)
        across = np.abs(q[:, 0:1] * Uo[:, 1][None] - q[:, 1:2] * Uo[:, 0][None])
        passed = ((along > 0.0) & (across <= along * math.tan(half_rad)) &
                  (along < max_m - self.cfg.merge_m)).any(axis=1)
        if passed.any():
            self.t[occ[passed]] = -math.inf
            return True
        return False

    # -- shapes ------------------------------------------------------------------------------
    def shapes(self, t: float) -> list:
        """The obstacles the live points make (Polygon / Circle, ENU), cached until the
        store, the set of live points or a moving track changes. A cluster a moving
        track is in (tracking.py) is made of the points seen last and swept over
        predict_s of its motion (the planner's; `now_shapes` has them unswept); a cluster
        of stale points along a moving track's past is its trail and is left out."""
        alive = self.alive(t)
        moving = self.tracker.moving(t)
        key = (self.version, alive.tobytes(), tuple((tr.id, tr.last, tr.vx_mps, tr.vy_mps) for tr in moving))
        if key == self._shapes_key:
            return self._shapes
        self._shapes_key = key
        P, U, W, T = self.p[alive], self.u[alive], self.w[alive], self.t[alive]
        cfg = self.cfg
        out, now = [], []
        for comp in _clusters(P, cfg.cluster_m):
            tr = _track_of(P[comp], moving, cfg.cluster_m)
            if tr is not None:      # moving: what was seen last, swept along its motion
                fresh = comp[T[comp] >= tr.last[0] - cfg.fresh_s]
                comp = fresh if len(fresh) else comp
            elif moving and _trail(P[comp], T[comp], moving, cfg):
                continue            # where a moving obstacle was: not an obstacle now
            for piece in _split(P[comp], U[comp], W[comp], cfg.flat_m):
                sh = _shape(*piece, cfg.depth_m)
                now.append(sh)
                out.append(sh if tr is None else _swept(sh, tr.vx_mps * cfg.predict_s, tr.vy_mps * cfg.predict_s))
        self._shapes = out
        self.now_shapes = now if moving else out
        return out


def _track_of(P: np.ndarray, moving: list, c: float):
    """The moving track whose last centroid lies within c of a point of this cluster (a
    blob's centroid lies among its points), or None."""
    for tr in moving:
        if float(np.hypot(P[:, 0] - tr.last[1], P[:, 1] - tr.last[2]).min()) < c:
            return tr
    return None


def _trail(P: np.ndarray, T: np.ndarray, moving: list, cfg) -> bool:
    """A cluster none of whose points was seen within fresh_s, all of them within
    TRACK_RADIUS_M of the centroids a moving track had: the trail it left."""
    for tr in moving:
        if T.max() >= tr.last[0] - cfg.fresh_s:
            continue
        H = np.asarray(tr.hist, dtype=float)
        d = np.hypot(P[:, 0:1] - H[:, 1][None], P[:, 1:2] - H[:, 2][None]).min(axis=1)
        if float(d.max()) <= TRACK_RADIUS_M:
            return True
    return False


def _swept(shape, dx: float, dy: float) -> Polygon:
    """The convex hull of a shape and the same shape moved by (dx, dy): the room a moving
    obstacle takes over the prediction horizon."""
    v = [tuple(p) for p in shape.vertices]         # a circle's: its circumscribed octagon
    return Polygon(tuple(convex_hull(v + [(x + dx, y + dy) for x, y in v])))


def _clusters(P: np.ndarray, c: float) -> list:
    """Index arrays of the groups of points linked by distances below c."""
    n = len(P)
    if n == 0:
        return []
    d = np.hypot(P[:, 0:1] - P[:, 0][None], P[:, 1:2] - P[:, 1][None]) < c
    label = -np.ones(n, dtype=int)
    out = []
    for i in range(n):
        if label[i] >= 0:
            continue
        stack = [i]
        label[i] = len(out)
        members = []
        while stack:
            j = stack.pop()
            members.append(j)
            for k in np.nonzero(d[j] & (label < 0))[0].tolist():
                label[k] = len(out)
                stack.append(k)
        out.append(np.array(sorted(members)))
    return out


def _split(P: np.ndarray, U: np.ndarray, W: np.ndarray, flat: float, depth: int = 0) -> list:
    """A cluster -> [(points, rays, beam half-widths)] pieces, each within `flat` of its
    principal line."""
    if len(P) < 3 or depth > 6:
        return [(P, U, W)]
    c = P.mean(axis=0)
    Q = P - c
    _, _, vt = np.linalg.svd(Q, full_matrices=False)
    along = Q @ vt[0]
    off = np.abs(Q @ vt[1])
    if off.max() <= flat:
        return [(P, U, W)]
    cut = np.median(along)
    a, b = along <= cut, along > cut
    if not a.any() or not b.any():
        return [(P, U, W)]
    return _split(P[a], U[a], W[a], flat, depth + 1) + _split(P[b], U[b], W[b], flat, depth + 1)


def _shape(P: np.ndarray, U: np.ndarray, W: np.ndarray, depth_m: float):
    """A piece of a cluster -> a convex Polygon (each point's beam across, at the return
    and depth_m behind it along the ray) or, for a degenerate hull, a Circle."""
    N = np.column_stack([-U[:, 1], U[:, 0]]) * W[:, None]
    if len(P) >= 2 or W.max() > 0.05:
        B = P + depth_m * U
        pts = np.vstack([P + N, P - N, B + N, B - N])
        hull = convex_hull(pts.tolist())
        if len(hull) >= 3:
            n = len(hull)
            area2 = sum(hull[i][0] * hull[(i + 1) % n][1] - hull[(i + 1) % n][0] * hull[i][1] for i in range(n))
            if area2 > 1e-3:
                return Polygon(tuple(hull))
    c = (P + 0.5 * depth_m * U).mean(axis=0)
    r = float(np.hypot(*(P - c).T).max()) if len(P) > 1 else 0.0
    return Circle((float(c[0]), float(c[1])), max(r, float(W.max()), LONE_RADIUS_M))


def carry_sides(old: SafetyZones | None, new: SafetyZones, latched: dict) -> dict:
    """The sides latched against the zones of `old` (zone index -> +1 / -1), carried to
    the zones of `new` by the obstacle they belong to, not by their index: re-clustered
    sensed shapes renumber the zones, and a side kept by index would force a detour
    round another obstacle the wrong way (a route doubling back). A latched zone is the
    new zone of the same kind (an obstacle's, a fence's, a bridge) holding its centre,
    the nearest centre if several do; one that has none, or two sides for one new zone,
    is dropped (Eq. 13 picks again)."""
    if old is None or not latched or not len(new):
        return {}
    out, clash = {}, set()
    kind_new = np.minimum(np.asarray(new.owner), 0)     # 0: an obstacle's, else FENCE / BRIDGE
    for zi, side in latched.items():
        if not (0 <= zi < len(old)):
            continue
        c = old.cs.center[zi]
        inside = new.cs.inside([c], 0.0)[0] & (kind_new == min(old.owner[zi], 0))
        cand = np.nonzero(inside)[0]
        if not len(cand):
            continue
        zj = int(cand[np.argmin(np.hypot(*(new.cs.center[cand] - c).T))])
        if zj in out and out[zj] != side:
            clash.add(zj)
        out[zj] = side
    for zj in clash:
        del out[zj]
    return out


# -- the sensed obstacles in the flight: what the stack asks of them ----------------------------
@dataclass(frozen=True, slots=True)
class SensedConfig:
    plan: bool = True             # OA_TYPE 1 or 3: the planner avoids the sensed obstacles
    safety: bool = True           # AVOID_ENABLE bit 1 (proximity): the safety layer does
    rate_hz: float = 10.0         # AVD_RATE_HZ: the shapes and the route checked this often
    margin_m: float = 5.0         # AVD_MARGIN: the zones a route must keep out of
    block_tol_m: float = 1.5      # AVD_CUT + AVD_HYST: how far a route may cut into a sensed zone
    stop_margin_m: float = 2.0    # AVOID_MARGIN: the speed limit stops this far short of what is not seen clear
    accel_mps2: float = 5.0       # AVOID_ACCEL_MAX
    reaction_s: float = 0.63      # the safety layer's reaction time
    cone_deg: float = 7.5         # the sectors this close to the course say how far it is clear
    hold_s: float = 1.0           # a scan older than this limits nothing
    evade_s: float = 3.0          # a moving obstacle this close in time is evaded (SensedObstacles.evade)
    evade_mps: float = 5.0        # ... at this speed, away from its line of travel


class SensedObstacles:
    """The database in the flight (autopilot/flight.py wires it): scans in, at the
    planning rate its shapes and whether they block the route ahead; the speed from
    which the vehicle can stop within the range the sensor sees clear."""

    def __init__(self, db_cfg: ObstacleDbConfig | None = None, cfg: SensedConfig | None = None):
        self.db = ObstacleDatabase(db_cfg)
        self.cfg = cfg or SensedConfig()
        self.scan = None                # the last scan (telemetry, the speed limit)
        self._pending = None
        self._next_t = -math.inf
        self.shapes: list = []
        self.now_shapes: list = []      # the shapes with moving obstacles where they are now (the safety layer's)
        self._checked = None            # (shapes, path) last checked for blocking
        self.replans = 0
        self._scan_enu = None           # (scan, ENU bearings, ranges with no-reading NaN) of the last scan
        self._cap = (None, 0.0, math.inf)   # (scan, course, speed cap) last worked out

    def configure(self, db_cfg: ObstacleDbConfig, cfg: SensedConfig) -> None:
        self.db.configure(db_cfg)
        self.cfg = cfg
        self._checked = None

    def add_scan(self, scan) -> None:
        """A scan, taken in at the next step with that step's pose."""
        self._pending = scan

    def update(self, t: float, x: float, y: float, psi: float) -> bool:
        """One step: a pending scan into the database; True on the steps of the planning
        rate (then `shapes` is fresh)."""
        sc = self._pending
        if sc is not None:
            self._pending = None
            self.scan = sc
            self.db.add_scan(t, x, y, psi, sc)
            r = np.asarray(sc.ranges_m, dtype=float)
            self._scan_enu = (sc, sector_bearing_enu(np.asarray(sc.angles_deg, dtype=float), psi, sc.body_frd),
                              np.where(np.isinf(r), sc.max_m, r))
        if t < self._next_t:
            return False
        self._next_t = t + 1.0 / self.cfg.rate_hz
        self.shapes = self.db.shapes(t)
        self.now_shapes = self.db.now_shapes
        return True

    def evade(self, t: float, x: float, y: float, vx: float, vy: float):
        """A moving obstacle and the vehicle (at (x, y), flying (vx, vy)) about to meet:
        the velocity (vx, vy) away from the obstacle's line of travel, on the vehicle's
        side of it, at evade_mps; else None. They meet when, both flying on as they do,
        they come closest within evade_s and nearer than the obstacle's half-width +
        AVOID_MARGIN + 1 m."""
        best = None
        for tr in self.db.tracker.moving(t):
            px, py = tr.predicted(t)
            ox, oy = tr.vx_mps, tr.vy_mps
            rx, ry, wx, wy = x - px, y - py, vx - ox, vy - oy
            w2 = wx * wx + wy * wy
            tc = -(rx * wx + ry * wy) / w2 if w2 > 1e-9 else 0.0
            miss = math.hypot(rx + wx * tc, ry + wy * tc)
            if not (0.0 < tc < self.cfg.evade_s and miss < tr.half_m + self.cfg.stop_margin_m + 1.0):
                continue
            o2 = ox * ox + oy * oy
            s = (rx * ox + ry * oy) / o2
            nx, ny = rx - ox * s, ry - oy * s                 # from its line to the vehicle
            nn = math.hypot(nx, ny)
            if nn < 1e-6:
                nx, ny, nn = -oy, ox, math.sqrt(o2)           # on its line: to its left
            if best is None or tc < best[0]:
                best = (tc, self.cfg.evade_mps * nx / nn, self.cfg.evade_mps * ny / nn)
        return None if best is None else best[1:]

    def blocked_at(self, pts, path_key) -> float | None:
        """When the polyline pts (from the vehicle on) cuts more than block_tol_m into a
        sensed obstacle's zone: the distance from the vehicle to the nearest sensed
        obstacle (m); else None. Each (shapes, path) is checked once."""
        key = (id(self.shapes), path_key)
        if key == self._checked or not self.shapes or len(pts) < 2:
            return None
        self._checked = key
        zs = SafetyZones(self.shapes, self.cfg.margin_m)
        A = np.asarray(pts[:-1], dtype=float)
        B = np.asarray(pts[1:], dtype=float)
        ignore = None
        inz = zs.inside(pts[0])
        if inz:                            # already in one (it grew): leaving it is allowed
            ignore = np.zeros((len(A), len(zs)), dtype=bool)
            ignore[:, inz] = True
        hit = zs.cs.segments_blocked(A, B, tol=self.cfg.block_tol_m, ignore=ignore)
        if not hit.any():
            return None
        x, y = pts[0]
        return min(sh.distance(x, y) for sh in self.shapes)

    def clear_m(self, t: float, course: float, psi: float) -> float:
        """How far the sensor sees clear along the course (m): the nearest return of the
        sectors within cone_deg of it (its range where none); inf without a recent scan."""
        sc = self.scan
        if sc is None or t - sc.t > self.cfg.hold_s:
            return math.inf
        _, th, r = self._scan_enu
        off = np.abs((th - course + math.pi) % (2.0 * math.pi) - math.pi)
        near = r[(off <= math.radians(self.cfg.cone_deg)) & ~np.isnan(r)]
        return float(near.min()) if len(near) else sc.max_m

    def speed_cap(self, t: float, course: float, psi: float) -> float:
        """Eq. S1 over the range seen clear less AVOID_MARGIN: the speed from which the
        vehicle stops before what it cannot see (inf without a recent scan). Worked out
        again for a new scan or a course 2 degrees off the last one (a control-rate call)."""
        sc, c0, cap = self._cap
        if sc is self.scan and sc is not None and t - sc.t <= self.cfg.hold_s and \
                abs((course - c0 + math.pi) % (2.0 * math.pi) - math.pi) < 0.035:
            return cap
        cap = self._speed_cap(t, course, psi)
        self._cap = (self.scan, course, cap)
        return cap

    def _speed_cap(self, t: float, course: float, psi: float) -> float:
        d = self.clear_m(t, course, psi)
        if d == math.inf:
            return math.inf
        s = d - self.cfg.stop_margin_m
        if s <= 0.0:
            return 0.0
        a, tr = self.cfg.accel_mps2, self.cfg.reaction_s
        return a * (math.sqrt(tr * tr + 2.0 * s / a) - tr)
