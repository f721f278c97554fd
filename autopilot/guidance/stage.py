"""Guidance, the composition of this layer: the navigator's NavTarget and the
measurement in, the Setpoint for control out (plus a GuidanceStatus for the navigator's
next step and for telemetry).

- FlyLeg: the leg follower (the paper's law, EKF, detours) at GD_RATE_HZ gives the
  course; the speed is the cruise speed within the follower's braking/corner limits;
  the leg's altitude is approached at the climb rate.
- TakeOff, HoldAt, LandAt: a position hold (a square-root controller to a velocity)
  with the vertical profile of each: climb at TKOFF_SPEED, hold (a new height approached
  at the climb rate), descend at LAND_SPEED once settled over the point.
- FlyVelocity: the velocity itself (GUIDED velocity targets), the height integrated
  from the climb rate asked (0 holds it).
- The nose: by default the course (the paper's heading); a YawTarget from the
  navigator (ROI, a fixed heading, a turn rate) points it elsewhere while the course
  loops keep flying the track (docs/architecture.md, messages between stages).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from ..common.frames import wrap_pi
from ..common.messages import (AVOID, COURSE, DONE, HEIGHT, MOTORS_IDLE, MOTORS_OFF, MOTORS_RUN, NO_PATH, PATH,
                               VELOCITY, YAW_FIXED, YAW_RATE, YAW_ROI, FlyLeg, FlyVelocity, GuidanceStatus,
                               GuidanceTarget, HoldAt, LandAt, MotorsIdle, MotorsOff, PilotAngle, PilotInput,
                               PilotVelocity, Setpoint, TakeOff)
from .follower import U_3D_MIN_MPS, LegFollower  # (the slowest a 3-D leg slows to for its height)
from .pilot import PilotConfig, PilotGuidance

LEG_ALT_DONE_M = 0.5       # a leg that stops at its end is done once this close to its altitude
LEG_ALT_PASS_M = 0.8       # a leg that goes on farther off its altitude stops and waits for it
Z_DECEL_MPS2 = 0.5          # a held height's setpoint slows down to its target at this rate (the height loop's integrator overshoots a faster stop)


@dataclass(frozen=True, slots=True)
class GuidanceConfig:
    rate_hz: float = 50.0       # GD_RATE_HZ: the follower and the EKF
    climb_mps: float = 2.5      # TKOFF_SPEED: climbs (take-off, holds)
    up_mps: float = 2.5         # WPNAV_SPEED_UP: a 3-D leg's climb rate limit
    dn_mps: float = 1.5         # WPNAV_SPEED_DN: ... and its descent rate limit
    accel_z_mps2: float = 1.0   # WPNAV_ACCEL_Z: a 3-D leg's vertical acceleration
    land_mps: float = 1.0       # LAND_SPEED
    pos_kp: float = 0.6         # POS_KP: position hold, velocity per m of error
    accel_mps2: float = 3.0     # WPNAV_ACCEL: the hold's braking
    yaw_slew_radps: float = math.radians(60.0)   # a fixed heading's default turn rate (ArduCopter's auto-yaw slew)
    speed_max_mps: float = 20.0  # the fastest velocity target flown
    pilot: PilotConfig = PilotConfig()   # the pilot modes (guidance/pilot.py)


# -- the time a 3-D leg's height change takes (docs/paper.md §9) ----------------------------
def steep_entry_climb_s(cfg: GuidanceConfig, target) -> float:
    """The time a steep next leg's climb or descent needs from rest at WPNAV_ACCEL_Z
    (s; NaN: level enough to need no limit). The follower enters that leg no faster
    than the leg's planned route (its detours included) over this time: the height
    then arrives with the vehicle, as Guidance._leg_height flies it."""
    z1, z2, nxy = target.z_m, target.next_z_m, target.next_xy
    if nxy is None or math.isnan(z1) or math.isnan(z2):
        return math.nan
    adz = abs(z2 - z1)
    if adz < 0.5:
        return math.nan
    return climb_time_s(cfg, adz, z2 > z1, 0.0)


def climb_time_s(cfg: GuidanceConfig, adz: float, up: bool, vz_along: float) -> float:
    """Time the height setpoint takes over adz metres (s): at the rate limit, with the
    acceleration to it from vz_along and the stop at WPNAV_ACCEL_Z."""
    az = cfg.accel_z_mps2
    v = cfg.up_mps if up else cfg.dn_mps
    v_peak = math.sqrt(az * adz + 0.5 * vz_along * vz_along)     # a triangle profile's peak
    if v_peak < v:
        v = v_peak
    vz0 = vz_along if vz_along < v else v
    return adz / v + (v - vz0) * (v - vz0) / (2.0 * az * v) + v / (2.0 * az)


def nose_target(yaw, yaw_d, m, dt: float, slew_radps: float):
    """The nose target for a YawTarget (rad, ENU), on from yaw_d (None: from where the
    nose points now); None for a mode that sets none (the course's heading stays)."""
    if yaw_d is None:
        yaw_d = m.psi               # from where the nose points now
    mode = yaw.mode
    if mode == YAW_ROI:
        dx, dy = yaw.x_m - m.x, yaw.y_m - m.y
        if math.hypot(dx, dy) > 1.0:       # right over the ROI the bearing is undefined
            yaw_d = math.atan2(dy, dx)
    elif mode == YAW_FIXED:
        rate = yaw.rate_radps if yaw.rate_radps > 0 else slew_radps
        err = wrap_pi(yaw.psi_rad - yaw_d)
        if yaw.direction and err * yaw.direction < 0 and abs(err) > 1e-3:
            err += 2.0 * math.pi * yaw.direction      # the long way round, as asked
        step = rate * dt
        yaw_d = wrap_pi(yaw_d + (err if abs(err) <= step else math.copysign(step, err)))
    elif mode == YAW_RATE:
        rate = yaw.rate_radps if math.isfinite(yaw.rate_radps) else 0.0
        yaw_d = wrap_pi(yaw_d + rate * dt)
    else:
        return None
    return yaw_d


class Guidance:
    def __init__(self, cfg: GuidanceConfig, follower: LegFollower):
        self.cfg = cfg
        self.follower = follower
        self.sp = Setpoint()
        self.status = GuidanceStatus()
        self.target = None
        self.psi_d = 0.0
        self.z_d = 0.0
        self.vz_d = 0.0                 # a 3-D leg's vertical rate setpoint (m/s)
        self._alt_wait = False          # the leg's end reached off its altitude: holding for it
        self.hold = (0.0, 0.0, 0.0)
        self.leg_z = math.nan
        self.leg_seq = 0                # counts mission legs (reports compare per leg)
        self._next_guid = -math.inf
        self._running = False
        self.yaw_d = None               # the nose target when a YawTarget steers it (rad, ENU)
        self.pilot = PilotGuidance(cfg.pilot)
        self.sticks = PilotInput()      # the pilot's, for the pilot targets (set_pilot)

    def configure(self, cfg: GuidanceConfig) -> None:
        self.cfg = cfg
        self.pilot.configure(cfg.pilot)

    def set_pilot(self, sticks: PilotInput) -> None:
        """The pilot's sticks, as they change (the pilot targets fly them)."""
        self.sticks = sticks

    # -- the step --------------------------------------------------------------------------
    def step(self, gt: GuidanceTarget, m, dt: float) -> Setpoint:
        """One step towards gt.what (a NavTarget) at gt.speed_mps; gt.yaw (a YawTarget, or
        None for the course) steers the nose. A new `what` starts afresh (_begin)."""
        target = gt.what
        if target is not self.target:
            self._begin(target, m)
        sp = self.sp
        st = self.status
        sp.yaw_rad = self.psi_d
        if isinstance(target, (MotorsOff, MotorsIdle)):
            sp.motors = MOTORS_OFF if isinstance(target, MotorsOff) else MOTORS_IDLE
            self._running = False
            self.yaw_d = None
            return sp
        # the follower waits for the nose only where the nose follows the course
        yaw = gt.yaw
        self.follower.nose_follows_course = yaw is None
        self._step_inner(target, m, dt, gt.speed_mps)
        if yaw is not None:
            self.yaw_d = yaw_d = nose_target(yaw, self.yaw_d, m, dt, self.cfg.yaw_slew_radps)
            if yaw_d is not None:
                sp.yaw_rad = yaw_d
        else:
            self.yaw_d = None
        return sp

    def _step_inner(self, target, m, dt: float, speed_mps: float) -> None:
        """The motors run: a leg's cruise here (the step of most of a mission); a stop at
        its end and the other targets in _hold_step, a velocity or the pilot's apart."""
        sp = self.sp
        st = self.status
        sp.motors = MOTORS_RUN
        sp.accel_fwd_mps2 = 0.0
        self._running = True
        if isinstance(target, FlyLeg):
            f = self.follower
            fm = f.mode                 # (f.active without the property call: 250 Hz)
            if (fm == PATH or fm == AVOID) and m.t >= self._next_guid:
                self._next_guid = m.t + 1.0 / self.cfg.rate_hz - 1e-9
                self._follow(target, m)
                fm = f.mode             # (update may have changed it)
            if fm == PATH or fm == AVOID or (fm == DONE and not target.stop_at_end and not self._alt_wait):
                # cruise (on past a leg's end that does not stop, until the next leg)
                sp.horizontal = COURSE
                sp.course_rad = self.psi_d
                U = math.hypot(m.vx, m.vy)
                v_lim = f.speed_limit(m.x, m.y, U)
                sp.speed_mps = min(speed_mps, v_lim)
                # the ramp's slope while it is what limits (docs/paper.md §8)
                sp.accel_fwd_mps2 = f.accel_ff if v_lim <= speed_mps else 0.0
                z = self.leg_z
                vz_d = 0.0
                if z == self.z_d and self.vz_d == 0.0:
                    pass                        # a level leg at its height: nothing to fly (250 Hz)
                elif not math.isnan(z):
                    # a leg that stops is done within its acceptance radius: the height
                    # arrives there
                    d_rem = f.remaining_m(m.x, m.y) - (f.radius if target.stop_at_end else 0.0)
                    vz_d, u_lim = self._leg_height(z, d_rem if d_rem > 0.0 else 0.0, U, sp.speed_mps, dt)
                    if u_lim < sp.speed_mps:
                        sp.speed_mps = u_lim
                        sp.accel_fwd_mps2 = 0.0
                else:
                    self.vz_d = 0.0
                sp.z_m = self.z_d
                sp.vz_mps = vz_d
                st.z_target_m = self.z_d
                st.speed_target_mps = sp.speed_mps
                return
        elif isinstance(target, FlyVelocity):
            self._velocity(target, m, dt)
            return
        elif isinstance(target, (PilotAngle, PilotVelocity)):
            self._pilot(target, m, dt)
            return
        self._hold_step(target, m, dt, speed_mps)

    def _hold_step(self, target, m, dt: float, speed_mps: float) -> None:
        """A position held (a square-root controller to the hold point, a velocity) with
        the target's vertical profile: a leg stopped at its end, a take-off, a hold, a
        landing."""
        cfg = self.cfg
        sp = self.sp
        st = self.status
        vz_d = 0.0
        if isinstance(target, FlyLeg):
            # stopped at the leg's end: its altitude, approached as a hold approaches one;
            # the leg is done once it is there (ArduCopter's 3-D destination)
            vz_d = self._ramp_z(self.hold[2], dt)
            f = self.follower
            if st.done is None and f.mode == DONE and self._at_leg_altitude(m, LEG_ALT_DONE_M):
                st.done = target
                st.end_xy = f.end_point
        elif isinstance(target, TakeOff):
            rate = cfg.climb_mps
            top = target.z_m
            self.z_d = min(top, self.z_d + rate * dt)
            vz_d = rate if self.z_d < top else 0.0
        elif isinstance(target, HoldAt):
            # a new height is approached at the climb rate (a step would saturate the
            # height loop), the last one kept exactly
            vz_d = self._ramp_z(self.hold[2], dt)
        elif isinstance(target, LandAt):
            hx, hy, _ = self.hold
            if math.hypot(m.vx, m.vy) < 1.0 and math.hypot(m.x - hx, m.y - hy) < 1.5 or self.z_d < m.z - 0.5:
                self.z_d = max(target.floor_m, self.z_d - cfg.land_mps * dt)
                vz_d = -cfg.land_mps
        # square-root controller towards the hold point -> a velocity setpoint
        hx, hy = self.hold[0], self.hold[1]
        dx, dy = hx - m.x, hy - m.y
        d = math.hypot(dx, dy)
        if d > 1e-6:
            v = min(cfg.pos_kp * d, math.sqrt(2.0 * cfg.accel_mps2 * d), speed_mps)
            vx_d, vy_d = v * dx / d, v * dy / d
        else:
            vx_d = vy_d = 0.0
        sp.horizontal = VELOCITY
        sp.vx_mps = vx_d
        sp.vy_mps = vy_d
        sp.z_m = self.z_d
        sp.vz_mps = vz_d
        st.z_target_m = self.z_d
        st.speed_target_mps = 0.0

    def _follow(self, target, m) -> None:
        """The follower's step (GD_RATE_HZ): the course, its estimates in the status, and
        the leg's end: done at its altitude, or a hold there waiting for it."""
        sp = self.sp
        st = self.status
        f = self.follower
        self.psi_d = f.update(m, m.t)
        sp.yaw_rad = self.psi_d
        st.n_updates = f.n_updates
        st.eps_hat_m = f.eps_hat_path
        st.eps_hat_raw_m = f.eps_hat_raw_path
        st.follow = f.mode
        if f.mode == DONE:
            self.hold = (f.end_point[0], f.end_point[1], self.leg_z if not math.isnan(self.leg_z) else self.z_d)
            # the leg is done at its waypoint's altitude (ArduCopter's 3-D
            # destination); a leg that would go on more than LEG_ALT_PASS_M off
            # it stops at the end instead and waits for the height
            if self._at_leg_altitude(m, LEG_ALT_DONE_M if target.stop_at_end else LEG_ALT_PASS_M):
                st.done = target
                st.end_xy = f.end_point
            else:
                self._alt_wait = True
        elif f.mode == NO_PATH:
            st.no_path = True
            self.hold = (m.x, m.y, self.z_d if self.z_d > 0.5 else m.z)

    def _leg_height(self, z1: float, d_rem: float, U: float, u_cmd: float, dt: float):
        """The 3-D leg (docs/paper.md §9): the height setpoint flies to the waypoint's
        altitude z1 so that it arrives with the vehicle, d_rem metres further along the
        path. The rate is limited by WPNAV_SPEED_UP / _DN and by a stop at z1 at
        WPNAV_ACCEL_Z (v = sqrt(2 a dz)) and changes at WPNAV_ACCEL_Z at most, so that
        the height loop never asks for a thrust step. On a shallow leg the height follows
        the straight line from where it is, at the rate the horizontal speed U gives on
        it; on a steep one (the horizontal speed u_cmd would arrive first) the height
        climbs or descends at its limit and the horizontal is slowed to the time the
        height still needs. -> (vz_d, the horizontal speed allowed; inf where it is sure
        to be above u_cmd)."""
        cfg = self.cfg
        dz = z1 - self.z_d
        adz = abs(dz)
        az = cfg.accel_z_mps2
        up = dz > 0.0
        v_cap = v_rate = cfg.up_mps if up else cfg.dn_mps
        v_stop = math.sqrt(2.0 * az * adz)
        if v_stop < v_cap:
            v_cap = v_stop
        u_lim = math.inf
        # the climb time is at most adz / v_lo + v_rate / az (v_lo <= the profile's rate,
        # the acceleration from vz_along at most a full one): a d_rem beyond u_cmd times
        # that (with a margin for rounding) allows more than u_cmd, and then u_lim, which
        # only counts below u_cmd, is not worked out (inf: the same decisions)
        v_lo = 0.7 * v_stop if 0.7 * v_stop < v_rate else v_rate
        far = v_lo > 0.0 and d_rem > 1.001 * u_cmd * (adz / v_lo + v_rate / az)
        if adz >= 0.05 and d_rem != math.inf and not far:
            vz_along = self.vz_d if up else -self.vz_d
            u_lim = d_rem / climb_time_s(cfg, adz, up, vz_along if vz_along > 0.0 else 0.0)
            if u_lim < U_3D_MIN_MPS:
                u_lim = U_3D_MIN_MPS          # walking pace: a stop short would never arrive
        if u_lim < u_cmd or not d_rem > 0.5:
            v_want = v_cap                     # steep (or at the waypoint): the height leads
        else:
            v_line = adz * U / d_rem
            v_want = v_line if v_line < v_cap else v_cap
        v_want = v_want if up else -v_want
        dv = v_want - self.vz_d
        step = az * dt
        self.vz_d += dv if abs(dv) <= step else (step if dv > 0.0 else -step)
        z = self.z_d + self.vz_d * dt
        if (z - z1) * dz >= 0.0:        # reached (never overshot by the setpoint)
            z = z1
            self.vz_d = 0.0
        self.z_d = z
        return self.vz_d, u_lim

    def _at_leg_altitude(self, m, tol_m: float) -> bool:
        z = self.leg_z
        return math.isnan(z) or abs(m.z - z) < tol_m

    def _ramp_z(self, z: float, dt: float) -> float:
        """Move the height setpoint to z at the climb rate, slowing down over the last
        metres (a sudden stop of the setpoint overshoots by ~0.5 m); -> the rate asked."""
        dz = z - self.z_d
        rate = min(self.cfg.climb_mps, math.sqrt(2.0 * Z_DECEL_MPS2 * abs(dz)))
        step = rate * dt
        if abs(dz) > step:
            self.z_d += step if dz > 0 else -step
            return rate if dz > 0 else -rate
        self.z_d = z
        return 0.0

    def _velocity(self, target, m, dt: float) -> None:
        """GUIDED velocity: the velocity asked (capped), the height from its climb rate;
        the nose along the velocity while it is fast enough to have one."""
        sp = self.sp
        st = self.status
        vx, vy = target.vx_mps, target.vy_mps
        v = math.hypot(vx, vy)
        vmax = self.cfg.speed_max_mps
        if v > vmax:
            vx, vy = vx * vmax / v, vy * vmax / v
            v = vmax
        if v > 1.0:
            self.psi_d = math.atan2(vy, vx)
        sp.horizontal = VELOCITY
        sp.vx_mps, sp.vy_mps = vx, vy
        sp.yaw_rad = self.psi_d
        vz = target.vz_mps
        rate = self.cfg.climb_mps
        vz = min(max(vz, -rate), rate)
        z = self.z_d + vz * dt
        if z < target.z_min_m and vz < 0:
            z, vz = max(self.z_d, target.z_min_m), 0.0
        self.z_d = z
        self.hold = (m.x, m.y, self.z_d)
        sp.z_m = self.z_d
        sp.vz_mps = vz
        st.z_target_m = self.z_d
        st.speed_target_mps = v

    def _pilot(self, target, m, dt: float) -> None:
        """The pilot modes (guidance/pilot.py): the sticks to a setpoint."""
        pg = self.pilot
        if isinstance(target, PilotAngle):
            self.z_d, self.psi_d = pg.angle(self.sp, self.sticks, target.manual_throttle, self.z_d, self.psi_d, m, dt)
        else:
            self.z_d, self.psi_d = pg.velocity(self.sp, self.sticks, target.poshold, self.z_d, self.psi_d, m, dt)
        self.hold = (m.x, m.y, self.z_d)
        st = self.status
        st.z_target_m = self.z_d
        st.speed_target_mps = math.hypot(pg.vx, pg.vy)

    def _begin(self, target, m) -> None:
        st = self.status
        self.sp.vertical = HEIGHT        # (only a pilot's STABILIZE flies the thrust itself)
        if not self._running:
            self.psi_d = m.psi
        if not isinstance(self.target, FlyLeg):
            self.vz_d = 0.0             # a 3-D leg's rate carries on only from the leg before
        self.target = target
        st.done = None
        st.no_path = False
        if isinstance(target, FlyLeg):
            f = self.follower
            self._alt_wait = False
            f.start(target.x0_m, target.y0_m, target.x1_m, target.y1_m, target.radius_m, target.stop_at_end,
                    next_xy=target.next_xy, next_speed_mps=target.next_speed_mps,
                    corner_climb_s=steep_entry_climb_s(self.cfg, target), from_xy=(m.x, m.y))
            self.leg_z = target.z_m
            self._next_guid = -math.inf
            self.leg_seq += 1
            st.leg = f.leg
            st.follow = f.mode
            self.hold = (f.end_point[0], f.end_point[1], self.z_d)
        elif isinstance(target, TakeOff):
            self.hold = (target.x_m, target.y_m, target.z_m)
            self.z_d = m.z
        elif isinstance(target, HoldAt):
            z = target.z_m if not math.isnan(target.z_m) else (self.z_d if self.z_d > 0.5 else m.z)
            self.hold = (target.x_m, target.y_m, z)
            if not self._running:
                self.z_d = m.z
        elif isinstance(target, FlyVelocity):
            if not self._running or self.z_d < 0.5:
                self.z_d = m.z
            self.hold = (m.x, m.y, self.z_d)
        elif isinstance(target, LandAt):
            self.hold = (target.x_m, target.y_m, 0.0)
            self.z_d = m.z
        elif isinstance(target, (PilotAngle, PilotVelocity)):
            self.pilot.begin(m)
            if not self._running or self.z_d < 0.5:
                self.z_d = m.z
        if not isinstance(target, FlyLeg):
            st.follow = DONE
