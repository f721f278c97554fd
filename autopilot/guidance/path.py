"""The path guidance flies along a route: straight pieces joined by circular arcs at
the corners, with the speed each allows (docs/paper.md §6 "Corners").

A route (a polyline from autopilot/avoidance/planner.py: the leg, its detours, the
waypoint, then the next leg's route) becomes elements, each a `Leg` or an `Arc`
(autopilot/common/geometry.py), that the guidance law follows one after the other:

- At a waypoint the arc passes within `wp_cut_m` of it (a fraction of its acceptance
  radius), so the waypoint is passed within its radius; a sharp corner (its arc under
  R_MIN_ARC_M: above ~130 deg, a reversal, or a corner whose arc would enter a zone
  whatever its radius) has no arc: the vehicle stops there.
- At a route vertex on a zone, consecutive short sides of the zone's rounded corner
  are taken as one corner at their mitre point, and its arc may cut `zone_cut_m` into
  the zones (the safety radius is the margin that pays for it).
- Every arc is at most the turn radius at cruise speed, its tangent points stay
  within the pieces next to it (shared in proportion to need), and it is checked
  against the zones: an arc that would cut deeper is made smaller (and slower).
- Each arc is flown at sqrt(a_turn * R), a_turn = 0.8 g tan(ANGLE_MAX); the speed
  brakes at WPNAV_ACCEL to each slower arc and to each stop ahead.
"""
from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

from ..common.geometry import Arc, Leg, fillet

# kinds of route points (the planner's, plus the waypoint)
START, JOIN, ZONE, END, WAYPOINT = 0, 1, 2, 3, 4
STOP_FLOOR_MPS = 0.5      # braking commands never go below this speed (the stop is reached)
STOP_SPEED_MPS = 1.0      # a stop is approached at this speed ...
STOP_LEAD_M = 0.5         # ... from this far before it
R_MIN_ARC_M = 1.0         # a corner whose arc would be smaller is flown as a stop
_MAX_MERGE_RAD = math.pi / 2


@dataclass(frozen=True, slots=True)
class CornerConfig:
    a_turn_mps2: float = 5.5     # lateral acceleration of a corner arc
    r_max_m: float = 18.0        # the turn radius at cruise speed
    zone_cut_m: float = 0.5      # AVD_CUT
    wp_cut_m: float = 1.2        # the arc at a waypoint passes this close to it
    accel_mps2: float = 3.0      # WPNAV_ACCEL


class Path:
    """elems[k] (Leg or Arc) with cap[k] (m/s, inf: none), tag[k] (the detour it is on,
    -1 none), S[k] its start (m along the path). stops: [(S, v, floor)] the speed
    constraints (arc entries, stops, the end) in order. wp_elem: the first element
    of the approach to the waypoint (the line into its corner); wp, wp_normal: the
    waypoint and the normal of its passing line (the corner's bisector, or the end
    line); wp_S: the waypoint's position along the path (at its corner)."""

    __slots__ = ("elems", "cap", "tag", "S", "length", "stops", "first_stop", "wp_elem", "wp",
                 "wp_normal", "wp_u", "wp_S", "after_wp", "wp_arc", "_stop_S", "stop_after", "slope", "binding_stop", "_clear_S")

    def __init__(self):
        self.elems, self.cap, self.tag, self.S = [], [], [], []
        self.length = 0.0
        self.stops = []
        self.first_stop = []
        self.wp_elem = 0
        self.wp = None
        self.wp_normal = (1.0, 0.0)
        self.wp_u = (1.0, 0.0)     # the direction of the last piece into the waypoint
        self.wp_S = 0.0
        self.after_wp = 0          # index of the first element past the waypoint's corner
        self.wp_arc = None         # the waypoint's arc (an element), if any
        self._stop_S = []          # corners flown through at a stop (m along)
        self.stop_after = []       # per element: a stop at its end (the next one waits for it)
        self.slope = 0.0           # d(speed_limit)/d(distance to go) at the last speed_limit (1/s)
        self.binding_stop = 0      # ... and its kind: 1 a stop braked for with stop_lag, 2 turn_stop_lag, 0 lag
        self._clear_S = []         # per constraint: the end of the last arc before it (m along)

    def add(self, e, cap: float, tag: int, stop: bool = False) -> None:
        if e.length < 1e-6:
            if stop and self.stop_after:
                self.stop_after[-1] = True
            return
        self.elems.append(e)
        self.cap.append(cap)
        self.tag.append(tag)
        self.S.append(self.length)
        self.stop_after.append(stop)
        self.length += e.length

    def finish(self, accel: float = 3.0, a_lim: float = math.inf) -> None:
        """Speed constraints (S, v, lead): the entry of every capped arc, stops, the end.
        accel: the braking (WPNAV_ACCEL); a_lim: the tilt's acceleration."""
        out = []
        for k, e in enumerate(self.elems):
            if self.cap[k] != math.inf:
                out.append((self.S[k], self.cap[k], 0.0))
        # a stop is braked to STOP_SPEED_MPS at STOP_LEAD_M before it: the vehicle turns
        # (or ends) within STOP_REACH of it, a slow approach to the point itself would
        # only creep (the speed loop decays exponentially)
        out += [(self.S[k] + e.length, STOP_SPEED_MPS, STOP_LEAD_M) for k, e in enumerate(self.elems)
                if self.stop_after[k] and k < len(self.elems) - 1]
        out.append((self.length, STOP_SPEED_MPS, STOP_LEAD_M))
        out.sort()
        self.stops = out
        # a stop is braked for late (stop_lag) only past the last arc before it on which
        # its ramp would brake harder than the tilt the turn leaves: U^2 / R + accel > a_lim
        room = max(a_lim - accel, 0.0)
        arcs = [(self.S[k], self.S[k] + e.length, e.R) for k, e in enumerate(self.elems) if type(e) is Arc]
        clear = []
        for S, vk, fl in out:
            c = -math.inf
            for s0, s1, R in arcs:
                if s1 <= S + 1e-6 and vk * vk + 2.0 * accel * max(S - s0 - fl, 0.0) > room * R:
                    c = max(c, s1)
            clear.append(c)
        self._clear_S = clear
        # for each element the first constraint after its start (an arc's own entry is
        # its cap; a stop at its start has been waited for)
        self.first_stop = [bisect.bisect_left(out, (S + 1e-6,)) for S in self.S]

    def binding_lag(self, stop_lag, turn_stop_lag, lag):
        """Which of the lags the binding ramp of the last speed_limit used."""
        b = self.binding_stop
        return stop_lag if b == 1 else (turn_stop_lag if b == 2 else lag)

    def speed_limit(self, k: int, s: float, lag: float, accel: float, stop_lag: float | None = None,
                    turn_stop_lag: float | None = None) -> float:
        """Speed allowed at s (m along the path) on element k, braking at accel to the
        constraints ahead (their distance shortened by the speed loop's lag; by
        stop_lag, when given, for the stops with no arc between s and them: braking
        in a turn has only the tilt the turn leaves); the cap of element k itself is
        not included. Sets self.slope: the binding ramp's dv/d(distance to go), accel / v
        (0 where it is flat)."""
        if stop_lag is None:
            stop_lag = lag
        if turn_stop_lag is None:
            turn_stop_lag = lag
        v = math.inf if k < len(self.cap) else 0.0
        slope = 0.0
        stop = 0
        a2 = 2.0 * accel
        stops = self.stops
        clear = self._clear_S
        for j in range(self.first_stop[k] if k < len(self.first_stop) else len(stops), len(stops)):
            S, vk, fl = stops[j]
            d = S - s
            if d < -1e-6:
                continue
            if d > 80.0:
                break
            # fl > 0: a stop (arc entries have none)
            late = fl > 0.0 and s >= clear[j]
            dd = d - (stop_lag if late else (turn_stop_lag if fl > 0.0 else lag)) - fl
            lim = math.sqrt(vk * vk + a2 * max(dd, 0.0))
            if lim < v:
                v = lim
                slope = accel / lim if dd > 0.0 else 0.0
                stop = 1 if late else (2 if fl > 0.0 else 0)
        self.slope = slope
        self.binding_stop = stop
        return v


class _Corner:
    __slots__ = ("X", "u", "w", "D", "sgn", "kind", "i0", "i1", "R", "t", "arc", "merged")

    def __init__(self, X, u, w, kind, i0, i1, merged=False):
        self.X, self.u, self.w = X, u, w
        c = max(-1.0, min(1.0, u[0] * w[0] + u[1] * w[1]))
        self.D = math.acos(c)
        self.sgn = 1.0 if u[0] * w[1] - u[1] * w[0] > 0 else -1.0
        self.kind, self.i0, self.i1 = kind, i0, i1
        self.R = 0.0
        self.t = 0.0
        self.arc = None
        self.merged = merged


def _unit(a, b):
    dx, dy = b[0] - a[0], b[1] - a[1]
    L = math.hypot(dx, dy)
    return (dx / L, dy / L) if L > 0 else (1.0, 0.0)


def _intersect(p, u, q, w):
    """Intersection of the lines p + a u and q + b w -> (point, a, b) or None."""
    den = u[0] * w[1] - u[1] * w[0]
    if abs(den) < 1e-9:
        return None
    dx, dy = q[0] - p[0], q[1] - p[1]
    a = (dx * w[1] - dy * w[0]) / den
    b = (dx * u[1] - dy * u[0]) / den
    return (p[0] + a * u[0], p[1] + a * u[1]), a, b


def build_path(pts, kinds, tags, wp_index: int, cfg: CornerConfig, zones=None, ignore=(), head=(),
               wp_r_max_m: float = math.inf) -> Path:
    """Elements for the polyline pts (kinds per point, tags per segment: the detour it
    belongs to, -1 none); pts[wp_index] is the waypoint whose pass is judged, the path
    beyond it (the next leg's route) ends in a stop. zones: SafetyZones the arcs are
    checked against (zones in `ignore` are not). head: (element, cap, tag, stop) flown
    before the polyline (the arc or the stop carried over from the last leg, ending at
    pts[0]). wp_r_max_m: the largest radius of the waypoint's arc (a corner flown slowly
    needs no wide one)."""
    P, K, T, wpi = _drop_repeats(pts, kinds, tags, wp_index)
    path = Path()
    path.wp = P[wpi]
    for e, cap, tag, stop in head:
        path.add(e, cap, tag, stop)
    n = len(P)
    if n < 2:
        e = Leg(P[0], (P[0][0] + 1e-3, P[0][1]))
        path.add(e, math.inf, -1)
        path.wp_elem = 0
        path.after_wp = 1
        path.wp_normal = (1.0, 0.0)
        path.wp_S = 0.0
        path.finish(cfg.accel_mps2, cfg.a_turn_mps2 / 0.8)
        return path

    # corners, zone corners merged at their mitre point
    corners = [_Corner(P[i], _unit(P[i - 1], P[i]), _unit(P[i], P[i + 1]), K[i], i, i) for i in range(1, n - 1)]
    corners = _merge(corners, P, cfg, zones, ignore)
    _corner_radii(corners, P, cfg, zones, ignore, wp_r_max_m)
    _add_pieces(path, corners, P, T, cfg)
    if not path.elems:
        path.add(Leg(P[0], (P[0][0] + 1e-3, P[0][1])), math.inf, -1)
    path.finish(cfg.accel_mps2, cfg.a_turn_mps2 / 0.8)
    return path


def _drop_repeats(pts, kinds, tags, wp_index: int):
    """The polyline without repeated points -> (points, kinds, tags per segment, the
    waypoint's index)."""
    P, K, T = [tuple(map(float, pts[0]))], [kinds[0]], []
    wpi = 0 if wp_index == 0 else None
    for i in range(1, len(pts)):
        p = tuple(map(float, pts[i]))
        if math.dist(p, P[-1]) < 1e-3:
            if i == wp_index:
                K[-1] = WAYPOINT
                wpi = len(P) - 1
            continue
        P.append(p)
        K.append(WAYPOINT if i == wp_index else kinds[i])
        T.append(tags[i - 1] if i - 1 < len(tags) else -1)
        if i == wp_index:
            wpi = len(P) - 1
    if wpi is None:
        wpi = len(P) - 1
    return P, K, T, wpi


def _corner_radii(corners, P, cfg: CornerConfig, zones, ignore, wp_r_max_m: float) -> None:
    """Each corner's radius (c.R), tangent length (c.t) and arc (c.arc, None: a stop)."""
    # radii: the limits of each corner, then the pieces between shared in proportion
    for k, c in enumerate(corners):
        if c.D < 1e-3:
            c.R, c.t = 0.0, 0.0
            continue
        if c.D > math.pi - 0.05:
            c.R, c.t = 0.0, 0.0      # a reversal: stop there
            continue
        R = cfg.r_max_m
        if c.kind == ZONE:
            R = max(R, _outline_radius(corners, k))
        if c.kind == WAYPOINT:
            sec = 1.0 / math.cos(c.D / 2.0)
            R = min(R, cfg.wp_cut_m / (sec - 1.0), wp_r_max_m)
        c.R = R
        c.t = R * math.tan(c.D / 2.0)
    pts_c = [P[0]] + [c.X for c in corners] + [P[-1]]
    for k in range(len(pts_c) - 1):
        L = math.dist(pts_c[k], pts_c[k + 1])
        if k == len(pts_c) - 2 and k >= 1:
            # the end is approached straight (its own corner comes with the next leg)
            L *= 0.5
        ta = corners[k - 1].t if k >= 1 else 0.0
        tb = corners[k].t if k < len(corners) else 0.0
        if ta + tb > L and ta + tb > 0:
            f = L / (ta + tb)
            if k >= 1:
                corners[k - 1].t = min(corners[k - 1].t, ta * f)
            if k < len(corners):
                corners[k].t = min(corners[k].t, tb * f)
    for c in corners:
        if c.t > 0 and c.D >= 1e-3 and c.D <= math.pi - 0.05:
            c.R = c.t / math.tan(c.D / 2.0)
            c.R, c.arc = _fit(c, cfg, zones, ignore, P)
            c.t = c.R * math.tan(c.D / 2.0) if c.arc is not None else 0.0
        else:
            c.R, c.t, c.arc = 0.0, 0.0, None


def _add_pieces(path: Path, corners, P, T, cfg: CornerConfig) -> None:
    """The path's pieces: the straight pieces between the corners and their arcs (a
    corner without one a stop), and where the waypoint is passed."""
    cur = P[0]
    wp_done = False
    for k, c in enumerate(corners):
        tag_in = T[c.i0 - 1] if c.i0 - 1 < len(T) else -1
        tag_out = T[c.i1] if c.i1 < len(T) else -1
        is_wp = c.kind == WAYPOINT
        if c.arc is not None:
            tin = (c.arc.x0, c.arc.y0)
            path.add(Leg(cur, tin), math.inf, tag_in)
            if is_wp:
                path.wp_elem = len(path.elems) - 1 if math.dist(cur, tin) >= 1e-6 else len(path.elems)
            cap = math.sqrt(cfg.a_turn_mps2 * c.R)
            if is_wp:
                path.wp_S = path.length + c.arc.length / 2.0
                path.wp_arc = c.arc
            path.add(c.arc, cap if cap < cfg.r_max_m * 10 else math.inf, tag_out if tag_out >= 0 else tag_in)
            cur = (c.arc.x1, c.arc.y1)
        else:
            # a corner without an arc is flown through at a stop
            path.add(Leg(cur, c.X), math.inf, tag_in, stop=c.D > 0.35)
            if is_wp:
                path.wp_elem = len(path.elems) - 1
                path.wp_S = path.length
            cur = c.X
        if is_wp:
            s = (c.u[0] + c.w[0], c.u[1] + c.w[1])
            L = math.hypot(*s)
            path.wp_normal = (s[0] / L, s[1] / L) if L > 0.1 else c.u
            path.wp_u = c.u
            path.after_wp = len(path.elems)
            wp_done = True
    last_tag = T[-1] if T else -1
    path.add(Leg(cur, P[-1]), math.inf, last_tag)
    if not wp_done:
        # the waypoint is the end of the path
        path.wp_elem = max(len(path.elems) - 1, 0)
        path.wp_normal = path.wp_u = _unit(P[-2], P[-1])
        path.wp_S = path.length
        path.after_wp = len(path.elems)


def _outline_radius(corners, k: int) -> float:
    """A zone corner next to zone corners turning the same way is a vertex of a zone's
    rounded outline (CORNER_STEP_RAD steps, a circle's polygon): the arc that meets its
    neighbours' arcs half-way along the shorter piece between them, i.e. the outline's own
    radius, so that the route is one curve the course loop follows with one lead. Slow
    legs' smaller turn radius left straight pieces between short sharp arcs there, and the
    course, led at every joint, drifted 1.5-1.9 m into the zone (docs/paper.md §9).
    0 for a corner without such neighbours."""
    c = corners[k]
    L = math.inf
    for j in (k - 1, k + 1):
        if 0 <= j < len(corners):
            n = corners[j]
            if n.kind == ZONE and n.sgn == c.sgn and n.D >= 1e-3:
                L = min(L, math.dist(c.X, n.X))
    if L == math.inf or c.D < 1e-3:
        return 0.0
    return 0.5 * L / math.tan(c.D / 2.0)


def _merge(corners, P, cfg, zones, ignore):
    """Consecutive zone corners turning the same way with pieces between them too
    short for their arcs become one corner at the mitre point of the outer pieces
    (at most 90 deg each), when the mitre point's lines are free of the zones."""
    out = []
    for c in corners:
        if out:
            p = out[-1]
            if (p.kind == ZONE and c.kind == ZONE and p.sgn == c.sgn and p.D > 1e-3 and c.D > 1e-3
                    and p.D + c.D <= _MAX_MERGE_RAD):
                L = math.dist(p.X, c.X)
                need = cfg.r_max_m * (math.tan(p.D / 2.0) + math.tan(c.D / 2.0))
                if L < need:
                    q = _intersect(P[p.i0 - 1], p.u, P[c.i1 + 1], c.w)
                    if q is not None and q[1] > 0 and q[2] < 0:
                        X = q[0]
                        # the lines out to the mitre point stay out of the zones
                        ok = zones is None or zones.path_clear([P[p.i0], X, P[c.i1]], cfg.zone_cut_m, ignore)
                        if ok:
                            m = _Corner(X, p.u, c.w, ZONE, p.i0, c.i1, merged=True)
                            out[-1] = m
                            continue
        out.append(c)
    return out


def _fit(c, cfg, zones, ignore, P):
    """The largest radius <= c.R whose arc (and, for a merged corner, the lines from
    the route's vertices out to it) cuts at most zone_cut_m into the zones -> (R, arc)."""
    def arc_of(R):
        f = fillet(c.X, c.u, c.w, R)
        return f[0] if f else None

    def clear(arc):
        if zones is None or not len(zones):
            return True
        pts = arc.points()
        if c.merged:
            a, b = P[c.i0], P[c.i1]
            # the incoming line beyond the route's first vertex, the outgoing before its last
            if (arc.x0 - a[0]) * c.u[0] + (arc.y0 - a[1]) * c.u[1] > 0:
                pts = [a] + pts
            if (b[0] - arc.x1) * c.w[0] + (b[1] - arc.y1) * c.w[1] > 0:
                pts = pts + [b]
        return zones.path_clear(pts, cfg.zone_cut_m, ignore)

    R = c.R
    arc = arc_of(R) if R >= R_MIN_ARC_M else None
    if arc is None:
        return 0.0, None
    if clear(arc):
        return R, arc
    lo, hi = 0.0, R
    best = None
    for _ in range(7):
        mid = 0.5 * (lo + hi)
        a = arc_of(mid)
        if a is not None and clear(a):
            lo, best = mid, a
        else:
            hi = mid
    if best is None or lo < R_MIN_ARC_M:
        return 0.0, None
    return lo, best
