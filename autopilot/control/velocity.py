"""Horizontal velocity loops (not in the paper, docs/paper.md §4): a course and speed,
or a velocity, in; the horizontal acceleration in the heading frame, then the pitch and
roll targets, out. Plain floats: 250 Hz."""
from __future__ import annotations

import math

from ..common.frames import GRAVITY_MPS2, wrap_pi


class VelocityLoops:
    def __init__(self, vel_kp: float, vel_ki: float, lat_kp: float, tilt_max_rad: float):
        self.configure(vel_kp, vel_ki, lat_kp, tilt_max_rad)
        self.u_int = 0.0
        self.turn_sign = 0.0

    def configure(self, vel_kp, vel_ki, lat_kp, tilt_max_rad):
        self.vel_kp, self.vel_ki, self.vel_lat_kp = vel_kp, vel_ki, lat_kp
        self.tilt_max = tilt_max_rad
        self.a_lim = GRAVITY_MPS2 * math.tan(tilt_max_rad)    # the lean angle's acceleration

    def reset(self):
        self.u_int = 0.0

    def attitude_targets(self, ax_fwd: float, ay_right: float):
        """Horizontal acceleration in the heading frame -> (theta_d, phi_d).
        theta > 0 accelerates along the heading, phi > 0 to its right (Eq. 1).

        The lean angle (the thrust's angle from the vertical, acos(cos theta cos phi)) is
        limited to ANGLE_MAX as ArduCopter limits it, not each angle on its own (both at
        35 deg lean the vehicle 47 deg): the acceleration is scaled to g tan(ANGLE_MAX)
        at most, then Eq. 1 inverted exactly with the hover thrust m g / (cos theta cos phi):
        forward g tan(theta), right g tan(phi) / cos(theta)."""
        g = GRAVITY_MPS2
        a2 = ax_fwd * ax_fwd + ay_right * ay_right
        a_lim = self.a_lim
        if a2 > a_lim * a_lim:
            k = a_lim / math.sqrt(a2)
            ax_fwd *= k
            ay_right *= k
        th = math.atan2(ax_fwd, g)
        return th, math.atan2(ay_right * math.cos(th), g)

    def cruise_accel(self, dt: float, U_ref: float, psi_d: float, vx: float, vy: float, psi: float,
                     a_ff: float = 0.0):
        """Speed and course loops (a speed loop, and a course loop against sideslip).

        The velocity vector is turned towards psi_d at constant speed: a lateral
        acceleration U * VEL_LAT_KP * (psi_d - course), limited by the tilt, and a
        speed loop (P + I against drag, plus a_ff: the slope of the speed profile, so
        that a braking ramp is tracked without the P loop's lag U_ref' / VEL_KP) along
        the velocity. The yaw loop (Eq. 15)
        turns the nose to psi_d in parallel; closing the course through the yaw
        instead (yaw, then sideslip) lags ~0.8 s and makes Eq. 5-8 limit-cycle.
        Returns the acceleration in the body heading frame (forward, right)."""
        U = math.hypot(vx, vy)
        # below 2 m/s the course is undefined: accelerate along psi_d, on the speed
        # along it (signed: a vehicle drifting backwards is not "braked" further
        # backwards), and damp the speed across it
        low = U <= 2.0
        chi = psi_d if low else math.atan2(vy, vx)
        c, s = math.cos(chi), math.sin(chi)
        e_u = U_ref - (vx * c + vy * s if low else U)
        # the integral is for the drag at a held speed: it integrates only near it, so
        # an acceleration does not wind it up against the braking that follows
        # (min/max written as conditional expressions, which are theirs exactly, NaN
        # included: `b if b < a else a` is min(a, b); a_lim as configure() computes it)
        if abs(e_u) < 0.5:
            u = self.u_int + self.vel_ki * e_u * dt
            u = -1.0 if -1.0 > u else u
            self.u_int = 1.0 if 1.0 < u else u
        a_along = self.vel_kp * e_u + self.u_int + a_ff
        a_lim = self.a_lim
        err = wrap_pi(psi_d - chi)
        # near a reversal the sign of the error flips from step to step: keep turning
        # the way the turn started
        if abs(err) > 2.6 and self.turn_sign and err * self.turn_sign < 0:
            err = self.turn_sign * (2.0 * math.pi - abs(err))
        self.turn_sign = (1.0 if err > 0 else -1.0) if abs(err) > 1.0 else 0.0
        a_left = (2.0 if 2.0 > U else U) * self.vel_lat_kp * err
        if low:
            a_left -= self.vel_lat_kp * (vy * c - vx * s)
        a_left = -a_lim if -a_lim > a_left else a_left
        a_left = a_lim if a_lim < a_left else a_left
        # the turn has priority over speed changes within the tilt limit
        r2 = a_lim * a_lim - a_left * a_left
        room = math.sqrt(0.0 if 0.0 > r2 else r2)
        a_along = -room if -room > a_along else a_along
        a_along = room if room < a_along else a_along
        ax = a_along * c - a_left * s
        ay = a_along * s + a_left * c
        ch, sh = math.cos(psi), math.sin(psi)
        return ax * ch + ay * sh, ax * sh - ay * ch

    def hold_accel(self, vx_d: float, vy_d: float, vx: float, vy: float, psi: float):
        """Velocity target (ENU) -> acceleration in the heading frame."""
        ax = self.vel_lat_kp * (vx_d - vx)
        ay = self.vel_lat_kp * (vy_d - vy)
        c, s = math.cos(psi), math.sin(psi)
        return ax * c + ay * s, ax * s - ay * c
