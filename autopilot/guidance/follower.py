"""Leg following with obstacle avoidance: a leg and the measurement in, the reference
heading and the speed allowed out (docs/contract.md §5, docs/paper.md §2-3, §6).

When a leg starts, the detour planner (autopilot/avoidance) gives the route that
serves it: the leg itself where it is free, detours around the zones that block it,
rejoining the same leg, and its end (the waypoint or its nearest safe point); then
the next leg's route from that end, so the corner there is known. The route becomes
a path of straight pieces and corner arcs (path.py) that the guidance law (the
paper's Eq. 4-8 on the EKF's prediction by default) follows piece after piece: on an
arc against its tangent at the closest point, with the arc's turn rate fed forward.
The speed is braked to every slower arc and every stop ahead.

The leg is done when its waypoint is passed: within the acceptance radius and
across the corner's bisector (the middle of its arc, which passes within the radius),
or on past its corner (a stop corner is left only within STOP_REACH_M of it); a leg
that ends in a stop when within the radius. Only as a fallback: across the end line
of the last piece into the waypoint. The next leg carries on with the arc being flown and the route planned for it.
A planned route is flown to its end; it is re-planned only when the zones change or
the vehicle has been pushed off it with the way back blocked (at most once a second).
Runs at the guidance rate (GD_RATE_HZ); the speed limit at the control rate.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from ..avoidance.planner import END, START, DetourPlanner, LegRoute, NoRoute
from ..common.events import AvoidanceCleared, AvoidanceEngaged, NoPath, SafePointUsed
from ..common.frames import GRAVITY_MPS2, wrap_pi
from ..common.geometry import Arc, Leg
from ..common.messages import AVOID, DONE, NO_PATH, PATH
from ..estimation.ekf import CrossTrackEKF
from .laws import GuidanceLaw, predict_xtrack
from .path import R_MIN_ARC_M, STOP_FLOOR_MPS, STOP_SPEED_MPS, CornerConfig, Path, build_path

U_3D_MIN_MPS = 0.3         # the slowest a 3-D leg slows to for its height (a stop short never arrives)

EXIT_TAG0 = 10000      # path pieces of the next leg's route: EXIT_TAG0 + its detour (- 1: none)
STOP_TURN_MPS = 1.5    # at a stop corner the turn waits for this speed
STOP_REACH_M = 1.0     # and for the vehicle to be this close to the corner
BRAKE_LEAD_MPS = 0.3   # braking commands this much below the profile (the speed loop lags it)
YAW_GATE_MPS = 2.0     # below this speed the vehicle waits for its nose ...
YAW_GATE_RAD = 0.5     # ... to be this close to psi_d before it accelerates
TURN_STOP_LAG_S = 0.3  # with the feed-forward, a stop braked for through a fast arc: its lag (s)


@dataclass(frozen=True, slots=True)
class FollowerConfig:
    ts_s: float = 0.5              # GD_TS: the prediction horizon of Eq. 5
    radius_m: float = 2.0          # WPNAV_RADIUS: default acceptance radius
    accel_mps2: float = 3.0        # WPNAV_ACCEL: braking
    vel_kp: float = 1.0            # VEL_KP: the speed loop's lag is U / VEL_KP
    avoid: bool = True             # AVD_ENABLE
    check_hz: float = 10.0         # AVD_RATE_HZ: checks of the vehicle against its route
    hyst_m: float = 1.0            # AVD_HYST: how far off its route (into a zone) before a re-plan
    horizon_m: float = 60.0        # AVD_HORIZON: the law's intercept is capped there
    lat_kp: float = 3.0            # VEL_LAT_KP: the course loop's gain (arcs' feed-forward)
    angle_max_deg: float = 35.0    # ANGLE_MAX: corner arcs turn at 0.8 g tan(ANGLE_MAX)
    cruise_mps: float = 10.0       # WPNAV_SPEED: the largest corner arc is the turn at cruise
    wp_cut: float = 0.6            # GD_WP_CUT: a waypoint's arc passes within this fraction of its radius
    zone_cut_m: float = 0.5        # AVD_CUT: corner arcs may cut this far into a zone
    accel_ff: float = 1.0          # VEL_ACC_FF: fraction of the braking ramp's slope fed forward
    ff_lag_s: float = 0.15         # VEL_FF_LAG: what is left of the speed loop's lag with it (s)


def _curvature_changes(e, nxt) -> bool:
    """The course must change its turn rate from e to the next piece: a line into or out
    of an arc, or arcs of other radii or senses. Arcs that continue one curve (a zone's
    rounded outline) need no lead: the arc's own lead already turns at the curve's rate,
    and leading each joint as well turned inside the curve (1.5 m into a circle's zone
    at 4.5 m/s)."""
    a, b = type(e) is Arc, type(nxt) is Arc
    if not (a or b):
        return False
    if a and b and e.sgn == nxt.sgn and abs(e.R - nxt.R) <= 0.05 * max(e.R, nxt.R):
        return False
    return True


class LegPlanning:
    """A leg's set-up and its route planned as a path (the detour planner's route, the
    next leg's start, the corner arcs): what LegFollower flies."""

    def __init__(self, cfg: FollowerConfig, law: GuidanceLaw, planner: DetourPlanner | None = None):
        self.cfg = cfg
        self.law = law
        self.planner = planner
        self.leg: Leg | None = None        # the mission leg
        self.radius = cfg.radius_m
        self.stop_at_end = True
        self.next_end = None               # where the next leg ends (its safe point), or None
        self.next_speed = math.inf         # the next leg's speed when lower (m/s)
        self.corner_climb_s = math.nan     # a steep next leg's height change needs this long (s)
        self.mode = DONE
        self.route: LegRoute | None = None
        self.path: Path | None = None
        self.k = 0                         # the path piece being flown
        self.exit = None                   # ((waypoint, next end), the next leg's route, its latches)
        self._need_plan = False
        self._cont = None                  # the route carried over from the last leg
        self._carry = None                 # (the last leg's path, its piece being flown)
        self._latched: dict = {}
        self._detour_on = -1
        self.events: list = []
        self._next_check = -math.inf

    # -- set-up --------------------------------------------------------------------------
    def configure(self, cfg: FollowerConfig, law: GuidanceLaw) -> None:
        self.cfg = cfg
        self.law = law

    def set_planner(self, planner: DetourPlanner | None, sides=None) -> None:
        """The zones changed (a new fence, or a live AVD_MARGIN): the route is planned
        again from where the vehicle is. sides: a function of (the old planner's zones,
        the new one's, the sides latched against the old) -> the sides against the new
        (the zones renumbered; None: the latched sides kept as they are)."""
        if sides is not None and planner is not None:
            self._latched = sides(self.planner.zones if self.planner is not None else None, planner.zones,
                                  self._latched)
        self.planner = planner
        self.exit = None
        self._cont = None
        self._carry = None
        if self.active:
            self._clear_detour("the zones changed")
            self._need_plan = True
        self._next_check = -math.inf

    def safe_point(self, x: float, y: float, reach_from=None):
        """(x, y), or its nearest safe point when inside a safety zone (one with a route
        from reach_from, when given)."""
        pl = self.planner
        if pl is None or not self.cfg.avoid:
            return (x, y)
        return pl.safe_point(x, y, reach_from) or (x, y)

    def start(self, x0: float, y0: float, x1: float, y1: float, radius_m: float, stop_at_end: bool,
              next_xy=None, next_speed_mps: float = math.nan, corner_climb_s: float = math.nan,
              from_xy=None) -> None:
        """Follow the leg (x0, y0) -> (x1, y1); an end inside a safety zone is moved to
        its nearest safe point. next_xy: where the next leg goes (turn anticipation),
        when the leg does not stop at its end; next_speed_mps: that leg's speed, braked
        to before the waypoint's corner when lower (NaN: unchanged); corner_climb_s: the
        time a steep next leg's height change needs (NaN: none): its corner is flown no
        faster than the next leg's planned route (detours included) over that time, on
        the corner's arc only. from_xy:
        where the vehicle is (default the leg's start): the safe point of an end inside
        a zone is one it has a route from."""
        end = self.safe_point(x1, y1, reach_from=from_xy if from_xy is not None else (x0, y0))
        if end != (x1, y1):
            self.events.append(SafePointUsed(x1, y1, end[0], end[1]))
        cont = None
        carry = None
        if self.path is not None and self.mode == DONE and self.exit is not None:
            (W, N), route, latched = self.exit
            p = self.path
            last = p.elems[-1]
            if math.dist(W, (x0, y0)) < 1e-6 and math.dist(N, end) < 1e-6:
                # the route planned for this leg is kept (its sides too); the path
                # through it is flown on as it is (the corner being flown, this leg's
                # pieces) up to its last straight piece, where the new corner at this
                # leg's end is planned
                cont = (route, latched)
                if type(last) is Leg and self.k < len(p.elems) - 1:
                    carry = (p, self.k)
        self._clear_detour("the leg changed")
        self.leg = Leg((x0, y0), end)
        self.radius = self.cfg.radius_m if (math.isnan(radius_m) or radius_m <= 0.0) else radius_m
        self.stop_at_end = stop_at_end
        self.next_end = None
        self.next_speed = next_speed_mps if next_speed_mps > 0.0 else math.inf   # (NaN > 0 is False)
        self.corner_climb_s = corner_climb_s if corner_climb_s > 0.0 else math.nan
        if not stop_at_end and next_xy is not None:
            self.next_end = self.safe_point(*next_xy, reach_from=end)
        self.mode = PATH
        self._cont = cont
        self._carry = carry
        self._latched = cont[1] if cont else {}
        self.exit = None
        self._need_plan = True
        self._next_check = -math.inf

    @property
    def end_point(self):
        return (self.leg.x1, self.leg.y1)

    @property
    def active(self) -> bool:
        return self.mode == PATH or self.mode == AVOID

    def _corner_cfg(self) -> CornerConfig:
        cfg = self.cfg
        a_turn = 0.8 * GRAVITY_MPS2 * math.tan(math.radians(cfg.angle_max_deg))
        return CornerConfig(a_turn_mps2=a_turn, r_max_m=max(cfg.cruise_mps ** 2 / a_turn, 1.0),
                            zone_cut_m=cfg.zone_cut_m, wp_cut_m=cfg.wp_cut * self.radius,
                            accel_mps2=cfg.accel_mps2)

    # -- planning ------------------------------------------------------------------------
    def _planner(self):
        pl = self.planner
        return pl if pl is not None and self.cfg.avoid and len(pl.zones) else None

    def _plan(self, m) -> None:
        """The route of the leg and the next leg's start, as a path."""
        self._need_plan = False
        leg = self.leg
        pl = self._planner()
        U = math.hypot(m.vx, m.vy)
        course = math.atan2(m.vy, m.vx) if U > 1.0 else m.psi
        W = (leg.x1, leg.y1)
        route = self._leg_route(m, pl, course)
        self._cont = None
        if isinstance(route, NoRoute):
            self._no_path(route.reason)
            return
        self.route = route
        head, pts, kinds, tags = _route_pieces(route, self._carry, W)
        self._carry = None
        wp_index = len(pts) - 1
        self.exit = None
        N = self.next_end
        if N is not None and math.dist(N, W) > 1e-6:
            # the next leg's route from the waypoint, so that the corner there is known
            nleg = Leg(W, N)
            c_in = _course_into(pts, leg, course)
            latched = {}
            ex = pl.plan_leg(W[0], W[1], c_in, nleg, 0.0, [], latched) if pl is not None else _straight(nleg, *W)
            if not isinstance(ex, NoRoute):
                self.exit = ((W, N), ex, latched)
                pts += list(ex.points[1:])
                kinds += list(ex.kinds[1:])
                tags += _detour_tags(ex, EXIT_TAG0)
        zs = pl.zones if pl is not None else None
        ccfg = self._corner_cfg()
        corner, wp_r = _steep_corner(self.exit, self.corner_climb_s, ccfg)
        self.path = build_path(pts, kinds, tags, wp_index, ccfg, zs, head=head, wp_r_max_m=wp_r)
        if self.exit is not None and (self.next_speed != math.inf or self.corner_climb_s > 0.0):
            _cap_from_waypoint(self.path, self.next_speed, corner, ccfg)
        self.k = 0

    def _leg_route(self, m, pl, course):
        """The leg's route: the one carried on from the last leg, the planner's around the
        zones, or the leg itself (-> a LegRoute, or NoRoute)."""
        if self._cont is not None:
            return self._cont[0]
        leg = self.leg
        if pl is None:
            return _straight(leg, m.x, m.y)
        d_int = self.law.intercept_m(leg.xtrack(m.x, m.y), self.cfg.horizon_m)
        moved = []
        route = pl.plan_leg(m.x, m.y, course, leg, d_int, moved, self._latched)
        for mv in moved:
            self.events.append(SafePointUsed(mv.x_m, mv.y_m, mv.safe_x_m, mv.safe_y_m))
        return route

    def _no_path(self, reason: str) -> None:
        self._clear_detour("no path")
        self.mode = NO_PATH
        self.events.append(NoPath(reason))

    def _clear_detour(self, why: str) -> None:
        if self._detour_on >= 0:
            self.events.append(AvoidanceCleared(why))
        self._detour_on = -1


class LegFollower(LegPlanning):
    """The leg flown along its planned path (LegPlanning): the piece being flown, the
    law's course on it (Eq. 4-8 on the EKF's prediction), the detours engaged, the
    re-plans when pushed off, and the speed allowed along it."""

    def __init__(self, cfg: FollowerConfig, law: GuidanceLaw, ekf: CrossTrackEKF,
                 planner: DetourPlanner | None = None):
        super().__init__(cfg, law, planner)
        self.ekf = ekf
        self._s_memo = (None, None, None, None, 0.0)   # (x, y, path, k, s) of the last _path_s
        self._lags_memo = (None,)          # (cfg, ff, p_lag, tau, tau_turn) of _lags
        self.track: Leg | None = None      # what the law follows: a piece, or an arc's tangent
        self._tan = Leg((0.0, 0.0), (1.0, 0.0))
        self._psi_track = None
        self.eps = 0.0
        self.eps_hat = 0.0
        self.eps_hat_raw = 0.0
        self.psi_d = 0.0
        # Eq. 5 against the mission leg (what Fig. 7/9 plot), EKF and raw kinematic
        self.eps_hat_path = 0.0
        self.eps_hat_raw_path = 0.0
        self.n_updates = 0
        self.replans = 0
        self._replan_after = -math.inf
        self._yaw_gate = False
        self.accel_ff = 0.0                # the slope of the speed limit (m/s^2), for control
        self.nose_follows_course = True    # False: a YawTarget points the nose elsewhere (ROI, fixed yaw)

    # -- the step ----------------------------------------------------------------------------
    def update(self, m, t: float) -> float:
        """One guidance step at time t (s) -> psi_d (rad, ENU)."""
        if not self.active:
            return self.psi_d
        if self._need_plan and not self._plan_path(m):
            return self.psi_d
        x, y = m.x, m.y
        U = math.hypot(m.vx, m.vy)
        self._advance(x, y, U)
        if self._passed(x, y):
            self.mode = DONE
            self._clear_detour("reached the waypoint")
            return self.psi_d
        self._detour_events()
        if t >= self._next_check and self._planner() is not None:
            self._next_check = t + 1.0 / self.cfg.check_hz
            if t >= self._replan_after and self._pushed_off(m):
                self._replan_after = t + 1.0
                self.replans += 1
                self._clear_detour("re-planned")
                self.exit = None
                if not self._plan_path(m):
                    return self.psi_d
        track, ff = self._set_track_piece(m)
        eps = track.xtrack(x, y)
        self._predict(track, m, eps, U)
        self.psi_d = wrap_pi(self.law.heading(track, m, eps, self.eps_hat) + ff)  # Eq. 8
        # from a stop, the nose turns to psi_d first: accelerating while it still turns
        # pushes sideways (the attitude lags the turning frame) and cuts the next corner
        self._yaw_gate = (self.nose_follows_course and U < YAW_GATE_MPS
                          and abs(wrap_pi(self.psi_d - m.psi)) > YAW_GATE_RAD)
        return self.psi_d

    def _plan_path(self, m) -> bool:
        """The path planned (LegPlanning._plan) and its first piece tracked; False: none."""
        self._plan(m)
        if not self.active:
            return False
        self._set_track_piece(m)
        return True

    def _advance(self, x: float, y: float, U: float) -> None:
        """On to the next piece; a curvature change is anticipated by the course loop's lag."""
        path = self.path
        ant = U / self.cfg.lat_kp if self.cfg.lat_kp > 0 else 0.0
        els = path.elems
        while self.k < len(els) - 1:
            e = els[self.k]
            lead = ant if _curvature_changes(e, els[self.k + 1]) else 0.0
            a = e.along(x, y)
            if path.stop_after[self.k]:
                # brake along the line first (turning at speed would loop), then turn
                # once slow and about there
                if U > STOP_TURN_MPS or a < e.length - STOP_REACH_M:
                    break
            elif a < e.length - lead:
                break
            self.k += 1

    def _detour_events(self) -> None:
        """The detour of the piece flown now: engaged and cleared as the pieces change."""
        tag = self.path.tag[self.k]
        if tag >= EXIT_TAG0 - 1:
            tag = -1          # the next leg's pieces
        if tag != self._detour_on:
            self._clear_detour("rejoined the path")
            if tag >= 0:
                d = self.route.detours[tag]
                self.events.append(AvoidanceEngaged(d.obstacle, d.narrow_gap, d.side, d.vertices, d.fence))
            self._detour_on = tag
        self.mode = AVOID if tag >= 0 else PATH

    def _predict(self, track: Leg, m, eps: float, U: float) -> None:
        """The EKF's step along the track, and Eq. 5's predictions of the cross-track
        error: against the track (EKF and raw) and against the mission leg."""
        x, y = m.x, m.y
        leg = self.leg
        v_along = m.vx * track.ux + m.vy * track.uy
        v_cross = m.vx * track.uy - m.vy * track.ux
        self.ekf.update(v_along, v_cross)
        Ts = self.cfg.ts_s
        self.eps = eps
        self.eps_hat = predict_xtrack(eps, self.ekf.Uf, self.ekf.dpsi, Ts)          # Eq. 5 (EKF)
        self.eps_hat_raw = predict_xtrack(eps, U, wrap_pi(track.psi_p - m.psi), Ts)  # Eq. 5 (raw)
        eps_path = leg.xtrack(x, y)
        # against the mission leg, on an arc the course turns at U / R over the horizon:
        # Eq. 5 with the course at mid-horizon (the chord of the arc flown in Ts)
        e = self.path.elems[self.k]
        turn = e.sgn * U * Ts / (2.0 * e.R) if type(e) is Arc and e.R > 0 else 0.0
        self.eps_hat_path = predict_xtrack(eps_path, self.ekf.Uf,
                                           wrap_pi(self.ekf.dpsi + leg.psi_p - track.psi_p - turn), Ts)
        self.eps_hat_raw_path = predict_xtrack(eps_path, U, wrap_pi(leg.psi_p - m.psi - turn), Ts)
        self.n_updates += 1

    def _set_track_piece(self, m):
        """The line the law follows now (a straight piece, or the tangent of an arc at
        the vehicle's closest point) and the arc's turn rate as a course lead."""
        e = self.path.elems[self.k]
        ff = 0.0
        if type(e) is Arc:
            (px, py), ang = e.tangent_at(m.x, m.y)
            self._tan.set((px, py), (px + math.cos(ang), py + math.sin(ang)))
            track = self._tan
            if self.cfg.lat_kp > 0 and e.R > 0:
                # the course loop turns the velocity at lat_kp * error: a steady turn at
                # U / R needs the course command that far ahead of the tangent
                ff = e.sgn * min(math.hypot(m.vx, m.vy) / (e.R * self.cfg.lat_kp), 1.0)
        else:
            track = e
        if self._psi_track is not None and self.ekf.initialised:
            self.ekf.rebase(wrap_pi(track.psi_p - self._psi_track))
        self._psi_track = track.psi_p
        self.track = track
        return track, ff

    def _passed(self, x: float, y: float) -> bool:
        """The leg's waypoint has been passed (see the module docstring)."""
        path = self.path
        Wx, Wy = path.wp
        d = math.hypot(x - Wx, y - Wy)
        if self.leg.length <= self.radius and d <= self.radius:
            return True
        nx, ny = path.wp_normal
        across = (x - Wx) * nx + (y - Wy) * ny >= 0.0       # the corner's bisector
        if self.k >= path.after_wp and (d <= self.radius or across):
            return True     # on past its corner (a stop within STOP_REACH_M, or its arc)
        if self.k < path.wp_elem:
            # on the last few metres before it (a piece or two short of it)
            e = path.elems[self.k]
            s = path.S[self.k] + min(max(e.along(x, y), 0.0), e.length)
            if not (d <= self.radius and s >= path.wp_S - 2.0 * self.radius - 1.0):
                return False
        ux, uy = path.wp_u
        # the fallback: across the end line of the last piece into it
        crossed = (x - Wx) * ux + (y - Wy) * uy >= 0.0
        if self.exit is None:
            return d <= self.radius or crossed
        # the normal case: within the radius and across the corner's bisector (the
        # middle of its arc, the closest approach)
        if d <= self.radius and across:
            return True
        return d <= 0.3 * self.radius or crossed

    def _pushed_off(self, m) -> bool:
        """The vehicle is off its route and its way back cuts into a zone (or it is deep
        in one): the route no longer serves."""
        zs = self.planner.zones
        cfg = self.cfg
        x, y = m.x, m.y
        if zs.inside((x, y), cfg.zone_cut_m + 2.0 * cfg.hyst_m):
            return True
        eps = self.track.xtrack(x, y)
        if abs(eps) <= 2.0 * max(cfg.hyst_m, 0.5):
            return False
        # the way back: to the closest point of the piece being flown
        e = self.path.elems[self.k]
        q = e.point_at(min(max(e.along(x, y), 0.0), e.length))
        return not zs.path_clear([(x, y), q], cfg.zone_cut_m + cfg.hyst_m, tuple(zs.inside((x, y))))

    def remaining_m(self, x: float, y: float) -> float:
        """Distance along the path being flown (detours included) from the vehicle's
        closest point to the waypoint's passing point (m); inf while no path is planned.
        The 3-D leg's height profile is flown against it (stage.py)."""
        path = self.path
        if path is None or self._need_plan or not path.elems:
            return math.inf
        k = self.k
        mm = self._s_memo
        s = mm[4] if mm[2] is path and mm[3] == k and mm[0] == x and mm[1] == y else self._path_s(path, k, x, y)
        d = path.wp_S - s
        return d if d > 0.0 else 0.0

    def _path_s(self, path, k: int, x: float, y: float) -> float:
        """The vehicle's closest point on piece k, as distance along the path (m); kept
        for remaining_m, which the same step asks right after speed_limit."""
        e = path.elems[k]
        a = e.along(x, y)
        a = 0.0 if 0.0 > a else a           # min(max(a, 0.0), e.length), NaN included
        s = path.S[k] + (e.length if e.length < a else a)
        self._s_memo = (x, y, path, k, s)
        return s

    def _lags(self, cfg):
        """(ff, p_lag, tau, tau_turn) of speed_limit, from the configuration: worked out
        once per configuration (they change only with the parameters)."""
        ff = min(max(cfg.accel_ff, 0.0), 1.0)
        p_lag = 1.0 / cfg.vel_kp if cfg.vel_kp > 0 else 0.0
        tau = (1.0 - ff) * p_lag + ff * cfg.ff_lag_s
        tau_turn = (1.0 - ff) * p_lag + ff * TURN_STOP_LAG_S
        self._lags_memo = (cfg, ff, p_lag, tau, tau_turn)
        return self._lags_memo

    def speed_limit(self, x: float, y: float, U: float = 0.0) -> float:
        """Speed allowed now (braking at WPNAV_ACCEL to each slower corner arc and stop
        ahead, the end included), and in self.accel_ff the ramp's slope dU/dt (m/s^2,
        <= 0) when the ramp is what limits, for the speed loop's feed-forward. The
        distances are shortened by the speed loop's lag: U / VEL_KP without the
        feed-forward, U * VEL_FF_LAG with it (the attitude's response)."""
        self.accel_ff = 0.0
        path = self.path
        if self.leg is None or path is None or self.mode == NO_PATH or self._need_plan:
            return math.inf
        cfg = self.cfg
        # the stops are braked for late, on the feed-forward; a corner arc still a
        # P loop's lag early: entering an arc above its speed saturates the tilt with
        # the turn, which leaves none for braking (and a zone may be close outside it)
        lm = self._lags_memo
        _, ff, p_lag, tau, tau_turn = lm if lm[0] is cfg else self._lags(cfg)
        k = self.k
        # (_path_s written out: one call less at 250 Hz)
        e = path.elems[k]
        a = e.along(x, y)
        a = 0.0 if 0.0 > a else a
        s = path.S[k] + (e.length if e.length < a else a)
        self._s_memo = (x, y, path, k, s)
        v = path.speed_limit(k, s, U * p_lag, cfg.accel_mps2, U * tau, U * tau_turn)
        tau_b = path.binding_lag(tau, tau_turn, p_lag)
        # an arc's entry is braked for as without the feed-forward (P loop, lead)
        arc_ramp = path.binding_stop == 0
        ramp = v
        if v < U and (ff < 1.0 or arc_ramp):
            # braking: the P loop lags the profile at its turn from accelerating to
            # braking; command a little lower (never below the speed a stop is approached
            # at, so the stop is reached without creeping)
            v = max(v - (1.0 if arc_ramp else 1.0 - ff) * BRAKE_LEAD_MPS, min(v, STOP_SPEED_MPS))
        cap = path.cap[k]
        v = cap if cap < v else v            # min(v, cap), as a conditional expression
        if self._yaw_gate:
            v = min(v, STOP_FLOOR_MPS)
        # and accelerating at WPNAV_ACCEL (the speed loop's P term), as ArduCopter:
        # a harder start, sideways while the nose still turns, overshoots the next corner
        if cfg.vel_kp > 0:
            up = U + cfg.accel_mps2 / cfg.vel_kp
            v = up if up < v else v
        g = path.slope
        if ff > 0.0 and not arc_ramp and v >= ramp - 1e-9 and g > 0.0:
            # on the ramp v(d - tau U) the speed falls at dU/dt = -g (U + tau dU/dt)
            # (the distance to go shrinks at U, the lag allowance with the speed):
            # dU/dt = -g U / (1 + g tau), -a U / (v + a tau)
            self.accel_ff = -ff * g * min(U, v + 1.0) / (1.0 + g * tau_b)
        return v

# -- the planning stages of LegFollower._plan ------------------------------------------------
def _detour_tags(route: LegRoute, base: int) -> list:
    """Each piece's tag of a route's points: base + its detour, base - 1 where none."""
    tags = [base - 1] * (len(route.points) - 1)
    for i, d in enumerate(route.detours):
        for j in range(d.first, d.last):
            tags[j] = base + i
    return tags


def _route_pieces(route: LegRoute, carry, W):
    """-> (head, points, kinds, tags) of the leg's path: its route's, or with carry (the
    last leg's path, its piece being flown) on from that path: its pieces of this leg,
    re-tagged with this leg's detours, then this leg's last straight piece again (into
    the waypoint W) with its corner."""
    if carry is None:
        return [], list(route.points), list(route.kinds), _detour_tags(route, 0)
    old, k0 = carry
    head = []
    for k in range(k0, len(old.elems) - 1):
        tg = old.tag[k]
        head.append((old.elems[k], old.cap[k], tg - EXIT_TAG0 if tg >= EXIT_TAG0 else -1, old.stop_after[k]))
    last = old.elems[-1]
    tg = old.tag[-1]
    return head, [(last.x0, last.y0), W], [START, END], [tg - EXIT_TAG0 if tg >= EXIT_TAG0 else -1]


def _course_into(pts, leg: Leg, course: float) -> float:
    """The course into the waypoint: along the route's last piece of some length (the
    leg's, or the vehicle's course, when there is none)."""
    c_in = leg.psi_p if leg.length > 1e-6 else course
    for i in range(len(pts) - 1, 0, -1):
        a, b = pts[i - 1], pts[i]
        if math.dist(a, b) > 1e-6:
            c_in = math.atan2(b[1] - a[1], b[0] - a[0])
            break
    return c_in


def _steep_corner(exit, corner_climb_s: float, ccfg: CornerConfig):
    """-> (the corner's speed, its arc's largest radius) for a steep next leg (inf, inf:
    no limit): the next leg's planned route, not the straight line, over the time its
    height change needs (a detour gives it the room of the whole way round)."""
    if exit is None or not corner_climb_s > 0.0:
        return math.inf, math.inf
    L = sum(math.dist(a, b) for a, b in zip(exit[1].points, exit[1].points[1:]))
    corner = max(L / corner_climb_s, U_3D_MIN_MPS)
    # an arc sized for that speed: the approach is flown at the leg's speed up to
    # it, not crawled along a wide arc made for cruise (hard-436: 10 s at 0.35 m/s)
    return corner, max(corner * corner / ccfg.a_turn_mps2, R_MIN_ARC_M)   # (smaller: a stop)


def _cap_from_waypoint(path: Path, v_next: float, v_corner: float, ccfg: CornerConfig) -> None:
    """The next leg's speed v_next on the path from the waypoint's corner on (its arc and
    the next leg's pieces, which the next leg carries on with), and v_corner on the
    corner's arc alone, so that the braking profile reaches them before the corner."""
    k0 = path.after_wp
    if path.wp_arc is not None:
        k0 = next((k for k, e in enumerate(path.elems) if e is path.wp_arc), k0)
    for k in range(k0, len(path.elems)):
        v = v_next if k >= path.after_wp else min(v_next, v_corner)
        if path.cap[k] > v:
            path.cap[k] = v
    path.finish(ccfg.accel_mps2, ccfg.a_turn_mps2 / 0.8)


def _straight(leg: Leg, x: float, y: float) -> LegRoute:
    """The route of a leg without zones: the leg, joined where the law meets it."""
    if leg.length < 1e-6:
        return LegRoute(((x, y), (leg.x1, leg.y1)), (START, END))
    s0 = min(max(leg.along(x, y), 0.0), leg.length)
    return LegRoute((leg.point_at(s0), (leg.x1, leg.y1)), (START, END))
