"""The detour planner, a service (paper section IV, docs/paper.md §3): a leg and where
the vehicle starts on it in, the route that serves the leg out (or "no path").

- The leg is followed as it is where it is free. Each stretch of it that a safety
  zone blocks gets a detour: it leaves the leg AVD_HORIZON before the stretch (or where
  the vehicle is, when that is closer), goes around the zones and rejoins the *same*
  leg AVD_REJOIN past the stretch (stretches closer together than that, or starting
  within the look-ahead of the rejoin point, are chained into one detour), or ends at
  the leg's end itself. A waypoint is therefore never skipped: the route of a leg
  always ends at its end (the waypoint, or its nearest safe point).
- The side of the first blocking zone is the paper's Eq. 13 (leftmost vertex if
  delta_l <= delta_r, else rightmost), latched for that zone for the rest of the leg;
  the route on that side is the shortest path in the visibility graph over all zones,
  so several obstacles never trap it. A side whose route is much longer (another
  obstacle behind it) or missing gives way to the other; if neither has one, no path.
- The whole leg is planned at once, when it starts (and again only when the world
  changes or the vehicle has been pushed off its route): a route that has been planned
  is flown to its end, so detours cannot limit-cycle.

Corner arcs and speeds along the route are guidance's (autopilot/guidance/path.py).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from ..common.geometry import Leg
from .visgraph import path_length
from .zones import BRIDGE, FENCE, SafetyZones, clip_segment

# kinds of route points
START, JOIN, ZONE, END = 0, 1, 2, 3
SIDE_RATIO = 1.1   # Eq. 13's side gives way when its route is this much longer than the other's


@dataclass(frozen=True, slots=True)
class PlannerConfig:
    horizon_m: float = 60.0      # AVD_HORIZON
    rejoin_m: float = 20.0       # AVD_REJOIN
    cut_m: float = 0.5           # AVD_CUT: corner arcs may cut this far into a zone
    cruise_mps: float = 10.0     # WPNAV_SPEED: sets the turn radius at route corners
    angle_max_deg: float = 35.0  # ANGLE_MAX: the tilt that turns


@dataclass(frozen=True, slots=True)
class DetourInfo:
    """One detour of a route: route points first..last (first on the leg or the
    vehicle, last the rejoin point), around `zone` (the first blocking zone) on `side`
    (+1 left, -1 right)."""
    first: int
    last: int
    zone: int | None
    obstacle: int | None       # its obstacle (0-based), None for a bridge or a fence
    narrow_gap: bool
    fence: bool
    side: int
    vertices: int
    rejoin_is_end: bool


@dataclass(frozen=True, slots=True)
class LegRoute:
    """The polyline that serves a leg: points (x, y) from the start to the leg's end,
    kinds per point (START, JOIN, ZONE, END), and its detours."""
    points: tuple
    kinds: tuple
    detours: tuple = ()


@dataclass(frozen=True, slots=True)
class NoRoute:
    reason: str


@dataclass(frozen=True, slots=True)
class Moved:
    """The rejoin point lay inside a zone: moved to its nearest safe point."""
    x_m: float
    y_m: float
    safe_x_m: float
    safe_y_m: float


class DetourPlanner:
    def __init__(self, zones: SafetyZones, cfg: PlannerConfig):
        self.zones = zones
        self.cfg = cfg

    def configure(self, cfg: PlannerConfig) -> None:
        self.cfg = cfg

    @property
    def n_obstacles(self) -> int:
        return len(self.zones.obstacles)

    # -- queries -------------------------------------------------------------------------
    def safe_point(self, x: float, y: float, reach_from=None):
        """(x, y), or its nearest point outside every safety zone when inside one (None
        when there is none nearby); reach_from: where the vehicle comes from (an exit into
        a pocket enclosed by zones is not taken, `SafetyZones.nearest_safe`)."""
        if not self.zones.inside((x, y)):
            return (x, y)
        return self.zones.nearest_safe(x, y, reach_from=reach_from)

    def nearest_safe(self, x: float, y: float):
        return self.zones.nearest_safe(x, y)

    # -- planning ------------------------------------------------------------------------
    def plan_leg(self, x: float, y: float, course: float, leg: Leg, d_int: float, out_events: list,
                 latched: dict | None = None, anchored: bool = False):
        """The route from (x, y) along `leg` to its end -> LegRoute or NoRoute. course:
        the direction of motion (Eq. 13); d_int: where the guidance law's line into the
        leg meets it (m along, from the vehicle's projection), for a start off the leg.
        A rejoin point moved out of a zone is reported by appending a Moved to
        out_events. latched: zone -> side, kept by the caller for the leg. anchored: the
        route starts at (x, y) itself (not at its projection on the leg)."""
        zs = self.zones
        P = (float(x), float(y))
        inz = zs.inside(P)
        if inz:
            # drifted into a zone: straight out to its nearest exit, then on from there
            S = zs.nearest_safe(*P)
            if S is None:
                return NoRoute("no path: inside an obstacle zone")
            sub = self.plan_leg(S[0], S[1], course, leg, d_int, out_events, latched, anchored=True)
            if isinstance(sub, NoRoute):
                return sub
            dets = [DetourInfo(d.first + 1, d.last + 1, d.zone, d.obstacle, d.narrow_gap, d.fence, d.side,
                               d.vertices, d.rejoin_is_end) for d in sub.detours]
            if dets and dets[0].first == 1:
                d = dets[0]
                dets[0] = DetourInfo(0, d.last, d.zone, d.obstacle, d.narrow_gap, d.fence, d.side,
                                     d.vertices + 1, d.rejoin_is_end)
            else:
                z = inz[0]
                dets.insert(0, DetourInfo(0, 1, z, zs.obstacle_of(z), zs.owner[z] == BRIDGE, zs.owner[z] == FENCE,
                                          0, 0, len(sub.points) == 1))
            return LegRoute((P,) + sub.points, (START, JOIN) + sub.kinds[1:], tuple(dets))
        return self._plan_leg(P, course, leg, d_int, out_events, latched, anchored)

    def _plan_leg(self, P, course, leg, d_int, out_events, latched, anchored):
        """The leg's route from P: along the leg, with a detour around each blocked
        stretch the look-ahead reaches, rejoining it (or ending at its end)."""
        zs = self.zones
        cfg = self.cfg
        latched = {} if latched is None else latched
        L = leg.length
        end = (leg.x1, leg.y1)
        if L < 1e-6:
            return self._to_point(P, end, course, out_events, latched)
        pts, kinds, cur_s, off, join_blocked = self._leg_start(P, leg, d_int, anchored)
        detours = []
        first = True
        crs = course
        for _ in range(100):
            ivs = [iv for iv in zs.blocked_intervals(leg, cur_s, math.inf) if iv[1] > 1e-3]
            if not ivs and not (first and join_blocked):
                break
            a0 = ivs[0][0] if ivs else 0.0
            here = (first and join_blocked) or a0 <= cfg.horizon_m
            if here and first:
                pts[0] = P          # the detour starts where the vehicle is
            if not here:
                # follow the leg until the look-ahead reaches the stretch
                cur_s += a0 - cfg.horizon_m
                pts.append(leg.point_at(cur_s))
                kinds.append(JOIN)
                crs = leg.psi_p
                ivs = [iv for iv in zs.blocked_intervals(leg, cur_s, math.inf) if iv[1] > 1e-3]
            tx, ty, past_end = self._rejoin_point(leg, cur_s, ivs, d_int if (first and off) else 0.0)
            A = pts[-1]
            res = self._detour(A, (tx, ty), crs, out_events, latched, moved_ok=not past_end)
            if isinstance(res, NoRoute) and not past_end:
                # the rejoin point is out of reach: go for the leg's end itself
                tx, ty, past_end = end[0], end[1], True
                res = self._detour(A, end, crs, out_events, latched, moved_ok=False)
            if isinstance(res, NoRoute):
                return res
            route, zi, side = res
            i0 = len(pts) - 1
            pts += [tuple(p) for p in route[1:]]
            kinds += [ZONE] * (len(route) - 2) + [END if past_end else JOIN]
            detours.append(DetourInfo(i0, len(pts) - 1, zi, zs.obstacle_of(zi),
                                      zi is not None and zs.owner[zi] == BRIDGE,
                                      zi is not None and zs.owner[zi] == FENCE,
                                      side, len(route) - 2, past_end))
            if past_end:
                return LegRoute(tuple(pts), tuple(kinds), tuple(detours))
            cur_s = min(max(leg.along(*pts[-1]), cur_s + 1e-3), L)
            first = False
            crs = leg.psi_p
        if math.dist(pts[-1], end) > 1e-6 or len(pts) < 2:
            pts.append(end)
            kinds.append(END)
        else:
            kinds[-1] = END
        return LegRoute(tuple(pts), tuple(kinds), tuple(detours))

    def _leg_start(self, P, leg, d_int, anchored):
        """Where the leg's route starts -> (points, kinds, the distance along the leg it
        goes on from, the vehicle off the leg, its way onto the leg blocked)."""
        x, y = P
        L = leg.length
        s0 = min(max(leg.along(x, y), 0.0), L)
        eps = leg.xtrack(x, y)
        off = abs(eps) > 0.5 or leg.along(x, y) < -0.5
        join_blocked = False
        if off:
            # the intended track: the law's line into the leg, then 20 m of the leg
            qx, qy, _ = _walk(leg, s0, d_int)
            q2x, q2y, _ = _walk(leg, s0, d_int + max(20.0, abs(eps)))
            join_blocked = self.zones.segments_blocked([P, P], [(qx, qy), (q2x, q2y)], 0.0, ignore_at=P)
        # a start on the leg is its projection (the law follows the leg itself); an
        # anchored one (out of a zone) goes from there to where the law meets the leg
        pts = [P if (join_blocked or anchored) else leg.point_at(s0)]
        kinds = [START]
        if anchored and off and not join_blocked:
            s0 = min(s0 + d_int, L)
            pts.append(leg.point_at(s0))
            kinds.append(JOIN)
        return pts, kinds, s0, off, join_blocked

    def _rejoin_point(self, leg, cur_s, ivs, d_join):
        """Where a detour from cur_s rejoins the leg: AVD_REJOIN past every blocked
        stretch within reach (and at least d_join on), moved on out of any zone ->
        (x, y, past the leg's end)."""
        cfg = self.cfg
        rejoin = max(cfg.rejoin_m, 1.0)
        d_T = max(d_join, rejoin)
        reach = max(cfg.horizon_m, d_T)
        for a, b, _ in ivs:
            if a < reach:
                d_T = max(d_T, b + rejoin)
                reach = max(reach, d_T + cfg.horizon_m)
        for _ in range(5):
            # a rejoin point inside a zone (another obstacle on the leg) moves on
            tx, ty, past_end = _walk(leg, cur_s, d_T)
            if past_end or not self.zones.inside((tx, ty)):
                break
            d_T += rejoin
        return tx, ty, past_end

    def _to_point(self, P, end, course, out_events, latched):
        """A leg of no length: straight to its end, around the zones if need be."""
        if math.dist(P, end) < 1e-6:
            return LegRoute((P, end), (START, END))
        res = self._detour(P, end, course, out_events, latched, moved_ok=False)
        if isinstance(res, NoRoute):
            return res
        route, zi, side = res
        kinds = (START,) + (ZONE,) * (len(route) - 2) + (END,)
        det = ()
        if zi is not None:
            zs = self.zones
            det = (DetourInfo(0, len(route) - 1, zi, zs.obstacle_of(zi), zs.owner[zi] == BRIDGE,
                              zs.owner[zi] == FENCE, side, len(route) - 2, True),)
        return LegRoute(tuple(tuple(p) for p in route), kinds, det)

    def _detour(self, P, T, course, out_events, latched, moved_ok=True):
        """Route P -> T around the zones -> (route, first zone, side) or NoRoute."""
        zs = self.zones
        if zs.inside(T):
            safe = zs.nearest_safe(*T, reach_from=P)
            if safe is None:
                return NoRoute("no path: the goal is inside an obstacle zone")
            if moved_ok:
                out_events.append(Moved(T[0], T[1], safe[0], safe[1]))
            T = safe
        zi = self._first_zone(P, T)
        if zi is None:
            route = zs.route(P, T)
            if route is None:
                return NoRoute("no path around the obstacles to the goal")
            return route, None, 0
        side = latched.get(zi)
        route = zs.route(P, T, zi, side) if side else None
        if not side or route is None:
            # Eq. 13 picks the side; the graph gives each side's route, and a side
            # whose route is much longer (another obstacle behind it) or missing
            # gives way to the other
            side = zs.eq13_side(zi, P[0], P[1], course)
            route = zs.route(P, T, zi, side)
            other = zs.route(P, T, zi, -side)
            if other is not None and (route is None or path_length(route) > SIDE_RATIO * path_length(other)):
                side, route = -side, other
        if route is None:
            route = zs.route(P, T)
            side = zs.side_of(route, zi) if route else 0
        if route is None:
            return NoRoute("no path around the obstacles to the goal")
        if side:
            latched[zi] = side
        return route, zi, side

    def _first_zone(self, P, T):
        zs = self.zones
        ignore = set(zs.inside(P))
        best, best_t = None, math.inf
        for zi in range(len(zs)):
            if zi in ignore:
                continue
            iv = clip_segment(P[0], P[1], T[0], T[1], zs.cs.N[zi], zs.cs.d[zi], zs.cs.valid[zi])
            if iv is not None and iv[0] < best_t:
                best, best_t = zi, iv[0]
        return best


def _walk(leg: Leg, s: float, d: float):
    """The point d metres along the leg from along s -> (x, y, past_end)."""
    if d <= leg.length - s:
        x, y = leg.point_at(s + d)
        return x, y, False
    return leg.x1, leg.y1, True
