"""Path following with obstacle avoidance: measurement in, reference heading out.

The mission polyline is followed leg by leg (DESIGN.md section 5): the vehicle joins the
leg ahead of it, switches legs when it passes the next waypoint's along-track position
or enters its acceptance radius. When the intended track is blocked, the follower
tracks a detour route from the Avoider with the same guidance law, and returns to the
path once the way is clear. Runs at the guidance rate (GD_RATE_HZ).
"""
from __future__ import annotations

import math

from .avoidance import Avoider, clip_segment
from .ekf import CrossTrackEKF
from .frames import wrap_pi
from .geometry import closest_on_segment
from .guidance import (Leg, l1_heading, paper_heading, predict_xtrack, proportional_heading,
                       saturation)
from .params import LAW_L1, LAW_PROP
from .visgraph import path_length

PATH, AVOID, NO_PATH, DONE = "path", "avoid", "no_path", "done"


class PathFollower:
    def __init__(self, params, avoider: Avoider | None = None):
        self.p = params
        self.avoider = avoider
        self.ekf = CrossTrackEKF(params["EKF_Q_U"], params["EKF_Q_DPSI"], params["EKF_R_VEL"])
        self._ekf_version = params.version
        self.legs: list[Leg] = []
        self.radii: list[float] = []
        self.k = 0
        self.mode = DONE
        self.route: list = []
        self.route_legs: list[Leg] = []
        self.route_lead: list[float] = []
        self.route_speed: list[float] = []
        self.rejoin_is_end = False
        self._after: list[float] = []
        self._route_after: list[float] = []
        self.rk = 0
        self.rejoin_k = 0
        self.track: Leg | None = None
        self.eps = 0.0
        self.eps_hat = 0.0
        self.eps_hat_raw = 0.0
        self.psi_d = 0.0
        # Eq. 5 against the mission leg (what Fig. 7/9 plot), EKF and raw kinematic
        self.eps_hat_path = 0.0
        self.eps_hat_raw_path = 0.0
        self.n_updates = 0
        self.events: list[tuple[str, object]] = []
        self._next_check = -math.inf
        self.latched: dict[int, int] = {}

    # -- set-up ----------------------------------------------------------------
    def start(self, points, x: float, y: float, radii=None) -> None:
        """Follow the polyline `points` (ENU m); join the leg ahead of (x, y)."""
        pts = [tuple(map(float, p)) for p in points]
        if len(pts) == 1:
            pts = [(x, y)] + pts
        radii = list(radii) if radii is not None else [math.nan] * len(pts)
        if len(radii) < len(pts):
            radii = [math.nan] * (len(pts) - len(radii)) + radii
        for i in range(1, len(pts)):
            safe = self.safe_point(*pts[i])
            if safe != pts[i]:
                self.events.append(("warn", f"waypoint {i} inside an obstacle zone: "
                                            "passing its nearest safe point"))
                pts[i] = safe
        self.legs = [Leg(pts[i], pts[i + 1]) for i in range(len(pts) - 1)]
        # remaining path length after each leg, for braking to a stop at the end
        self._after = [0.0] * len(self.legs)
        for i in range(len(self.legs) - 2, -1, -1):
            self._after[i] = self._after[i + 1] + self.legs[i + 1].length
        self.radii = radii[1:]
        # join the leg ahead: the nearest leg, the later one on ties
        best, best_d = 0, math.inf
        for i, leg in enumerate(self.legs):
            s = min(max(leg.along(x, y), 0.0), leg.length)
            px, py = leg.point_at(s)
            d = math.hypot(px - x, py - y)
            if d <= best_d + 1e-6:
                best, best_d = i, d
        self.k = best
        self.mode = PATH
        self.latched.clear()
        self._next_check = -math.inf
        self._set_track(self.legs[self.k])

    def set_avoider(self, avoider: Avoider | None) -> None:
        self.avoider = avoider
        self.latched.clear()
        if self.mode == AVOID:
            self.mode = PATH
            self._set_track(self.legs[self.k])
        self._next_check = -math.inf

    def safe_point(self, x: float, y: float):
        """(x, y), or its nearest point outside every safety zone when inside one."""
        av = self.avoider
        if av is None or not len(av) or not self.p["AVD_ENABLE"] or not av.inside((x, y)):
            return (x, y)
        return self._nearest_safe(x, y) or (x, y)

    @property
    def end_point(self):
        """The last point of the path (a waypoint moved out of a zone if it was in one)."""
        return (self.legs[-1].x1, self.legs[-1].y1)

    @property
    def active(self) -> bool:
        return self.mode in (PATH, AVOID)

    def _set_track(self, leg: Leg) -> None:
        if self.track is not None and self.ekf.initialised:
            self.ekf.rebase(leg.psi_p - self.track.psi_p)
        self.track = leg

    def _radius(self, i: int) -> float:
        r = self.radii[i] if i < len(self.radii) else math.nan
        return self.p["WPNAV_RADIUS"] if (math.isnan(r) or r <= 0.0) else r

    # -- the step ----------------------------------------------------------------
    def update(self, m, t: float) -> float:
        """One guidance step at time t (s) -> psi_d (rad, ENU)."""
        p = self.p
        if self._ekf_version != p.version:
            self.ekf.tune(p["EKF_Q_U"], p["EKF_Q_DPSI"], p["EKF_R_VEL"])
            self._ekf_version = p.version
        if not self.active:
            return self.psi_d
        self._advance_legs(m.x, m.y)
        if not self.active:
            return self.psi_d
        if self.mode == AVOID:
            self._advance_route(m.x, m.y)
        if self.avoider is not None and len(self.avoider) and p["AVD_ENABLE"] and t >= self._next_check:
            self._next_check = t + 1.0 / p["AVD_RATE_HZ"]
            self._check_avoidance(m)
        if not self.active:
            return self.psi_d
        leg = self.track
        eps = leg.xtrack(m.x, m.y)
        v_along = m.vx * leg.ux + m.vy * leg.uy
        v_cross = m.vx * leg.uy - m.vy * leg.ux
        self.ekf.update(v_along, v_cross)
        Ts = p["GD_TS"]
        self.eps = eps
        self.eps_hat = predict_xtrack(eps, self.ekf.Uf, self.ekf.dpsi, Ts)            # Eq. 5 (EKF)
        self.eps_hat_raw = predict_xtrack(eps, math.hypot(m.vx, m.vy),
                                          wrap_pi(leg.psi_p - m.psi), Ts)             # Eq. 5 (raw)
        mleg = self.legs[self.k]
        eps_path = eps if mleg is leg else mleg.xtrack(m.x, m.y)
        self.eps_hat_path = predict_xtrack(eps_path, self.ekf.Uf,
                                           wrap_pi(self.ekf.dpsi + mleg.psi_p - leg.psi_p), Ts)
        self.eps_hat_raw_path = predict_xtrack(eps_path, math.hypot(m.vx, m.vy),
                                               wrap_pi(mleg.psi_p - m.psi), Ts)
        self.n_updates += 1
        law = p["GD_LAW"]
        if law == LAW_PROP:
            self.psi_d = proportional_heading(leg.psi_p, eps, p["GD_PROP_KC"])
        elif law == LAW_L1:
            self.psi_d = l1_heading(leg, m.x, m.y, m.vx, m.vy, m.psi, p["GD_L1_DIST"], p["GD_L1_TAU"])
        else:
            self.psi_d = paper_heading(leg.psi_p, self.eps_hat, p["GD_KC"], p["GD_T1"],
                                       p["GD_T2"], p["GD_T3"])                          # Eq. 8
        return self.psi_d

    def _advance_legs(self, x: float, y: float) -> None:
        while self.k < len(self.legs):
            leg = self.legs[self.k]
            if leg.along(x, y) < leg.length and \
                    math.hypot(leg.x1 - x, leg.y1 - y) > self._radius(self.k):
                break
            self.events.append(("reached", self.k + 1))
            self.k += 1
            if self.mode == PATH and self.k < len(self.legs):
                self._set_track(self.legs[self.k])
        if self.k >= len(self.legs):
            self.mode = DONE
            self.k = len(self.legs) - 1

    def _advance_route(self, x: float, y: float) -> None:
        while self.rk < len(self.route_legs):
            rl = self.route_legs[self.rk]
            if rl.along(x, y) < rl.length - self.route_lead[self.rk]:
                break
            self.rk += 1
            if self.rk < len(self.route_legs):
                self._set_track(self.route_legs[self.rk])
        if self.rk >= len(self.route_legs):
            self._end_avoidance("rejoined the path")
            while self.k < self.rejoin_k:
                self.events.append(("reached", self.k + 1))
                self.k += 1
            self._set_track(self.legs[self.k])

    def _end_avoidance(self, why: str) -> None:
        self.mode = PATH
        self.route_legs = []
        self.events.append(("avoid_clear", f"avoidance cleared: {why}"))
        self._set_track(self.legs[self.k])

    # -- avoidance ---------------------------------------------------------------
    def _walk(self, k: int, s: float, d: float):
        """Point d metres along the path from (leg k, along s) -> (x, y, leg index, past_end)."""
        while k < len(self.legs):
            leg = self.legs[k]
            rem = leg.length - s
            if d <= rem:
                x, y = leg.point_at(s + d)
                return x, y, k, False
            d -= rem
            k += 1
            s = 0.0
        last = self.legs[-1]
        return last.x1, last.y1, len(self.legs) - 1, True

    def _intercept(self, eps: float) -> float:
        """Along-track distance to where the path-following line meets the path."""
        p = self.p
        a = p["GD_KC"] * saturation(abs(eps), p["GD_T1"], p["GD_T2"], p["GD_T3"])
        if a < 1e-3:
            return 0.0
        return min(abs(eps) / math.tan(min(a, 1.4)), p["AVD_HORIZON"])

    def _intended_blocked(self, m, clearance: float) -> bool:
        av = self.avoider
        leg = self.legs[self.k]
        s = min(max(leg.along(m.x, m.y), 0.0), leg.length)
        eps = leg.xtrack(m.x, m.y)
        d_int = self._intercept(eps)
        qx, qy, _, _ = self._walk(self.k, s, d_int)
        q2x, q2y, _, _ = self._walk(self.k, s, d_int + max(20.0, abs(eps)))
        P = (m.x, m.y)
        if av.segments_blocked([P, P], [(qx, qy), (q2x, q2y)], clearance, ignore_at=P):
            return True
        return bool(av.blocked_intervals(self.legs, self.k, s, self.p["AVD_HORIZON"], clearance))

    def _check_avoidance(self, m) -> None:
        self._expire_latches(m)
        if self.mode == PATH:
            if self._intended_blocked(m, 0.0):
                self._plan(m)
        elif self.mode == AVOID:
            if not self._intended_blocked(m, self.p["AVD_HYST"]):
                self._end_avoidance("the way to the path is clear")

    def _expire_latches(self, m) -> None:
        """A latched side is released once the obstacle is behind the vehicle."""
        if not self.latched:
            return
        leg = self.legs[self.k]
        s_v = leg.along(m.x, m.y)
        for z in list(self.latched):
            poly = self.avoider.cs.polygons[z]
            if max(leg.along(px, py) for px, py in poly) < s_v:
                del self.latched[z]

    def _plan(self, m) -> None:
        av = self.avoider
        p = self.p
        leg = self.legs[self.k]
        s = min(max(leg.along(m.x, m.y), 0.0), leg.length)
        eps = leg.xtrack(m.x, m.y)
        rejoin = p["AVD_REJOIN"]
        d_T = max(self._intercept(eps), rejoin)
        # past every blocked stretch that starts within the horizon, chaining stretches
        # closer together than the rejoin distance
        # (stretches that start within the look-ahead of the rejoin point too: leaving
        # the path again right after rejoining it leaves no room to turn)
        horizon = p["AVD_HORIZON"]
        reach = max(horizon, d_T)
        for a, b, _ in av.blocked_intervals(self.legs, self.k, s, math.inf):
            if a < reach:
                d_T = max(d_T, b + rejoin)
                reach = max(reach, d_T + horizon)
        tx, ty, tk, past_end = self._walk(self.k, s, d_T)
        if av.inside((tx, ty)):
            safe = self._nearest_safe(tx, ty)
            if safe is None:
                return self._no_path("no path: the goal is inside an obstacle zone")
            self.events.append(("warn", "waypoint inside an obstacle zone: passing its nearest safe point"))
            tx, ty = safe
        P = (m.x, m.y)
        z = self._first_zone(P, (tx, ty))
        route = None
        side = 0
        if z is None:
            route = [P, (tx, ty)]
        else:
            psi = math.atan2(m.vy, m.vx) if math.hypot(m.vx, m.vy) > 1.0 else m.psi
            side = self.latched.get(z)
            if side:
                route = av.route(P, (tx, ty), z, side)
            if not side or route is None:
                # Eq. 13 picks the side; the graph gives each side's route, and a side
                # whose route is much longer (another obstacle behind it) or missing
                # gives way to the other
                side = av.eq13_side(z, m.x, m.y, psi)
                route = av.route(P, (tx, ty), z, side)
                other = av.route(P, (tx, ty), z, -side)
                if other is not None and (route is None or
                                          path_length(route) > 1.25 * path_length(other)):
                    side, route = -side, other
            if route is None:
                route = av.route(P, (tx, ty))
                side = av.side_of(route, z) if route else 0
        if route is None:
            return self._no_path("no path around the obstacles to the goal")
        if z is not None and side:
            self.latched[z] = side
        self.route = route
        self.route_legs = [Leg(route[i], route[i + 1]) for i in range(len(route) - 1)
                           if math.dist(route[i], route[i + 1]) > 1e-6]
        if not self.route_legs:
            return
        self.route_lead = self._turn_leads(self.route_legs, self.legs[tk])
        self._route_after = [sum(r.length for r in self.route_legs[i + 1:]) for i in range(len(self.route_legs))]
        self.rk = 0
        self.rejoin_k = tk
        self.rejoin_is_end = past_end or (tk == len(self.legs) - 1 and
                                          math.dist((tx, ty), (self.legs[-1].x1, self.legs[-1].y1)) < 1e-6)
        self.mode = AVOID
        self._set_track(self.route_legs[0])
        name = f"obstacle {z + 1}" if z is not None and z < len(av.obstacles) else "a narrow gap"
        where = "" if z is None else f" {name} on the {'left' if side > 0 else 'right'}"
        self.events.append(("avoid", f"avoidance engaged:{where} ({len(route) - 2} vertices)"))

    def _turn_leads(self, legs, after: Leg):
        """Turn anticipation at route vertices: switch to the next leg d = R' tan(D/2)
        before the vertex, the start of an arc of radius R' tangent to both legs. R' is
        the turn radius at cruise speed, reduced so that the arc cuts at most AVD_CUT
        into the corner (the obstacle is on the inside of every bend of a shortest
        route, and a zone vertex is at least AVD_MARGIN from its obstacle)."""
        p = self.p
        a_turn = 0.8 * 9.81 * math.tan(math.radians(p["ANGLE_MAX"]))
        R = p["WPNAV_SPEED"] ** 2 / a_turn
        cut = p["AVD_CUT"]
        leads, speeds = [], []
        for i, leg in enumerate(legs):
            nxt = legs[i + 1] if i + 1 < len(legs) else after
            D = abs(wrap_pi(nxt.psi_p - leg.psi_p))
            if D < 1e-3:
                leads.append(0.0)
                speeds.append(math.inf)
                continue
            sec = 1.0 / math.cos(min(D, 3.0) / 2.0)
            Rp = min(R, cut / (sec - 1.0)) if sec > 1.0 else R
            leads.append(min(Rp * math.tan(min(D, 3.0) / 2.0), 0.5 * leg.length,
                             0.5 * nxt.length if i + 1 < len(legs) else math.inf))
            # the arc of radius R' is flown at the speed that turns on it
            speeds.append(math.sqrt(a_turn * Rp) if Rp < R else math.inf)
        self.route_speed = speeds
        return leads

    def speed_limit(self, x: float, y: float, U: float = 0.0) -> float:
        """Speed allowed now (braking at WPNAV_ACCEL): to a stop at the end of the path,
        and on a detour to the corner speed of its next vertex, so sharp corners stay
        flyable. The path is followed at full speed otherwise. The distances are
        shortened by U / VEL_KP, the lag of the speed loop."""
        a2 = 2.0 * self.p["WPNAV_ACCEL"]
        lag = U / self.p["VEL_KP"] if self.p["VEL_KP"] > 0 else 0.0
        if not self.legs or not self.active:
            return math.inf
        leg = self.legs[self.k]
        # to a stop: along the path, or through the detour when it ends at the path's end
        if self.mode == AVOID and self.rk < len(self.route_legs):
            rl = self.route_legs[self.rk]
            to_end = max(rl.length - rl.along(x, y), 0.0) + self._route_after[self.rk]
            if not self.rejoin_is_end:
                to_end = math.inf
        else:
            to_end = max(leg.length - leg.along(x, y), 0.0) + self._after[self.k]
        v = math.sqrt(a2 * max(to_end - lag, 0.0)) + 0.5 if to_end != math.inf else math.inf
        if self.mode == AVOID and self.rk < len(self.route_legs):
            vc = self.route_speed[self.rk]
            if vc != math.inf:
                rl = self.route_legs[self.rk]
                d = max(rl.length - self.route_lead[self.rk] - rl.along(x, y) - lag, 0.0)
                v = min(v, math.sqrt(vc * vc + a2 * d))
        return v

    def _first_zone(self, P, T):
        av = self.avoider
        ignore = set(av.inside(P))
        best, best_t = None, math.inf
        for z in range(len(av)):
            if z in ignore:
                continue
            iv = clip_segment(P[0], P[1], T[0], T[1], av.cs.N[z], av.cs.d[z], av.cs.valid[z])
            if iv is not None and iv[0] < best_t:
                best, best_t = z, iv[0]
        return best

    def _nearest_safe(self, x: float, y: float):
        """Closest point outside all zones near (x, y): zone vertices and edge feet."""
        av = self.avoider
        cands = []
        for poly in av.cs.polygons:
            n = len(poly)
            for i in range(n):
                ax, ay = poly[i]
                bx, by = poly[(i + 1) % n]
                ex, ey = closest_on_segment(x, y, ax, ay, bx, by)
                # step 0.5 m outward from the edge (CCW polygon: the outward normal)
                L = math.hypot(bx - ax, by - ay) or 1.0
                cands.append((ex + 0.5 * (by - ay) / L, ey - 0.5 * (bx - ax) / L))
        cands.sort(key=lambda c: math.hypot(c[0] - x, c[1] - y))
        for c in cands:
            if not av.inside(c):
                return c
        return None

    def _no_path(self, text: str) -> None:
        self.mode = NO_PATH
        self.route_legs = []
        self.events.append(("no_path", text))
