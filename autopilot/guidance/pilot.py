"""A pilot on the sticks (issue 17): what ArduCopter's pilot modes make of the sticks,
as setpoints for control. The sticks arrive normalised (common.messages.PilotInput);
parameters as a PilotConfig pushed by autopilot/flight.py.

- STABILIZE (PilotAngle, manual throttle): lean angles from roll and pitch up to
  ANGLE_MAX (Copter::get_pilot_desired_lean_angles), the throttle stick straight to
  the collective (mid stick = hover, control/controller.py), the nose at the yaw
  stick's rate (PILOT_Y_RATE).
- ALT_HOLD (PilotAngle): the same angles; the throttle a climb rate around THR_DZ
  (Copter::get_pilot_desired_climb_rate, PILOT_SPEED_UP/_DN), reached at
  PILOT_ACCEL_Z; centred, the height is held.
- LOITER (PilotVelocity): AC_Loiter's desired velocity: the stick's lean angle (up to
  LOIT_ANG_MAX) is an acceleration, a drag a_max v / LOIT_SPEED caps the speed at
  LOIT_SPEED; sticks centred, after LOIT_BRK_DELAY a braking deceleration (a square-root
  controller on the speed, at most LOIT_BRK_ACCEL, changing at LOIT_BRK_JERK at most).
  The velocity is integrated into a position target, so that once stopped the
  position is held; control flies the velocity plus POS_KP on the position error.
- POSHOLD (PilotVelocity poshold): simpler than ArduCopter's ModePosHold (which mixes
  pilot lean angles with a brake in angle space): the stick is a velocity demand up to
  LOIT_SPEED reached at the loiter acceleration; centred, it brakes at once (no delay,
  no drag) at g tan(PHLD_BRAKE_ANGLE), the lean angle reached at PHLD_BRAKE_RATE.

Plain floats: it runs at 250 Hz while a pilot mode flies."""
from __future__ import annotations

import math
from dataclasses import dataclass

from ..common.frames import GRAVITY_MPS2, wrap_pi
from ..common.messages import ATTITUDE, HEIGHT, THRUST, VELOCITY

MID_STICK = 0.5
HOLD_LEASH_M = 2.0          # the position target is kept this close to the vehicle (an obstacle
                            # or the safety layer holding it back does not wind the target up)
Z_LEASH_M = 1.0             # and the height target (on the ground, a descent does not dig in)
STICK_CENTRED = 0.01        # |stick| below this is centred (braking starts)


@dataclass(frozen=True, slots=True)
class PilotConfig:
    angle_max_rad: float = math.radians(35.0)        # ANGLE_MAX
    yaw_rate_radps: float = math.radians(202.5)      # PILOT_Y_RATE
    thr_dz: float = 0.1                              # THR_DZ / 1000
    speed_up_mps: float = 2.5                        # PILOT_SPEED_UP
    speed_dn_mps: float = 2.5                        # PILOT_SPEED_DN (0: PILOT_SPEED_UP)
    accel_z_mps2: float = 2.5                        # PILOT_ACCEL_Z
    loit_speed_mps: float = 12.5                     # LOIT_SPEED
    loit_angle_rad: float = math.radians(35.0 * 2.0 / 3.0)   # LOIT_ANG_MAX (0: 2/3 of ANGLE_MAX)
    brk_accel_mps2: float = 2.5                      # LOIT_BRK_ACCEL
    brk_jerk_mps3: float = 5.0                       # LOIT_BRK_JERK
    brk_delay_s: float = 1.0                         # LOIT_BRK_DELAY
    brake_gain: float = 0.5                          # AC_Loiter: half the velocity P (VEL_KP)
    pos_kp: float = 0.6                              # POS_KP: the position target's pull
    phld_rate_radps: float = math.radians(8.0)       # PHLD_BRAKE_RATE
    phld_angle_rad: float = math.radians(30.0)       # PHLD_BRAKE_ANGLE


# -- the sticks' meanings (one function each) ------------------------------------------
def lean_angles(roll: float, pitch: float, angle_max_rad: float):
    """Sticks -> (theta_d, phi_d) as Eq. 1 (theta > 0 nose down: forward), each stick
    to angle_max, the two together limited to it as a circle."""
    th, ph = pitch * angle_max_rad, roll * angle_max_rad
    tot = math.hypot(th, ph)
    if tot > angle_max_rad:
        k = angle_max_rad / tot
        th, ph = th * k, ph * k
    return th, ph


def climb_rate_mps(throttle: float, cfg: PilotConfig) -> float:
    """Copter::get_pilot_desired_climb_rate: 0 within THR_DZ of mid stick, linear to
    PILOT_SPEED_UP at full and PILOT_SPEED_DN at zero throttle."""
    top, bottom = MID_STICK + cfg.thr_dz, MID_STICK - cfg.thr_dz
    if throttle > top:
        return cfg.speed_up_mps * (throttle - top) / (1.0 - top)
    if throttle < bottom:
        dn = cfg.speed_dn_mps if cfg.speed_dn_mps > 0 else cfg.speed_up_mps
        return dn * (throttle - bottom) / bottom
    return 0.0


def yaw_rate_radps(yaw: float, cfg: PilotConfig) -> float:
    """The yaw stick (clockwise > 0) -> the ENU heading rate (counter-clockwise > 0)."""
    return -yaw * cfg.yaw_rate_radps


def stick_accel_enu(roll: float, pitch: float, psi: float, angle_rad: float):
    """AC_Loiter::set_pilot_desired_acceleration: the sticks' lean angles (up to
    angle_rad) as the acceleration they give, g tan(angle), in ENU."""
    th, ph = lean_angles(roll, pitch, angle_rad)
    a_fwd, a_right = GRAVITY_MPS2 * math.tan(th), GRAVITY_MPS2 * math.tan(ph)
    c, s = math.cos(psi), math.sin(psi)
    return a_fwd * c + a_right * s, a_fwd * s - a_right * c


def sqrt_controller(error: float, p: float, accel: float) -> float:
    """ArduPilot's sqrt_controller: p * error near zero, sqrt(2 a error) beyond
    (the two meet at error = a / p^2, where they have the same slope)."""
    if p <= 0.0:
        return math.sqrt(2.0 * accel * abs(error)) * (1.0 if error >= 0 else -1.0)
    lin = accel / (p * p)
    if abs(error) <= lin:
        return p * error
    out = math.sqrt(2.0 * accel * (abs(error) - 0.5 * lin))
    return out if error > 0 else -out


def loiter_speed_step(speed: float, brake: float, centred_s: float, dt: float, cfg: PilotConfig):
    """One step of AC_Loiter::calc_desired_velocity along the velocity's direction, the
    sticks centred for centred_s: the drag and the brake -> (speed, brake accel)."""
    a_max = GRAVITY_MPS2 * math.tan(cfg.loit_angle_rad)
    drag = a_max * speed / cfg.loit_speed_mps
    want = 0.0
    if centred_s > cfg.brk_delay_s:
        want = min(max(sqrt_controller(speed, cfg.brake_gain, cfg.brk_accel_mps2), 0.0), cfg.brk_accel_mps2)
    j = cfg.brk_jerk_mps3 * dt
    brake += min(max(want - brake, -j), j)
    return max(speed - (drag + brake) * dt, 0.0), brake


def loiter_stopping_distance_m(speed: float, cfg: PilotConfig, dt: float = 0.004) -> float:
    """How far LOITER's velocity target goes from `speed` once the sticks are centred
    (its drag, LOIT_BRK_DELAY, then the jerk-limited brake): ArduCopter's braking
    distance, the figure the tests hold the vehicle to."""
    d, brake, t = 0.0, 0.0, 0.0
    while speed > 0.0 and t < 120.0:
        t += dt
        speed, brake = loiter_speed_step(speed, brake, t, dt, cfg)
        d += speed * dt
    return d


def poshold_stopping_distance_m(speed: float, cfg: PilotConfig, dt: float = 0.004) -> float:
    """How far POSHOLD's velocity target goes from `speed` once the sticks are centred:
    braking at once, the deceleration rising as the lean angle at PHLD_BRAKE_RATE to
    g tan(PHLD_BRAKE_ANGLE)."""
    g = GRAVITY_MPS2
    a_top, j = g * math.tan(cfg.phld_angle_rad), g * cfg.phld_rate_radps
    d, a = 0.0, 0.0
    while speed > 0.0:
        a = min(a + j * dt, a_top)
        speed = max(speed - a * dt, 0.0)
        d += speed * dt
    return d


class PilotGuidance:
    """The pilot modes' state between steps: the velocity and position targets, the
    height target and its rate, the brake."""

    def __init__(self, cfg: PilotConfig | None = None):
        self.cfg = cfg or PilotConfig()
        self.vx = self.vy = 0.0          # the velocity target (ENU, m/s)
        self.px = self.py = 0.0          # the position target
        self.brake = 0.0                 # the braking deceleration now (m/s^2)
        self.centred_since = None        # sticks centred since (sim time)
        self.vz = 0.0                    # the climb rate target (m/s)

    def configure(self, cfg: PilotConfig) -> None:
        self.cfg = cfg

    def begin(self, m) -> None:
        """A pilot target starts: from where the vehicle is and how it moves."""
        self.vx, self.vy = m.vx, m.vy
        self.px, self.py = m.x, m.y
        self.brake = 0.0
        self.centred_since = None
        self.vz = 0.0

    # -- vertical ---------------------------------------------------------------------------
    def climb(self, throttle: float, z_d: float, m, dt: float) -> float:
        """The height target after a step of the throttle's climb rate (reached at
        PILOT_ACCEL_Z), kept within Z_LEASH_M of the vehicle."""
        want = climb_rate_mps(throttle, self.cfg)
        dv = want - self.vz
        a = self.cfg.accel_z_mps2 * dt
        self.vz += dv if abs(dv) <= a else (a if dv > 0 else -a)
        z = z_d + self.vz * dt
        if z < m.z - Z_LEASH_M:
            z, self.vz = m.z - Z_LEASH_M, max(self.vz, 0.0)
        elif z > m.z + Z_LEASH_M:
            z, self.vz = m.z + Z_LEASH_M, min(self.vz, 0.0)
        return z

    # -- STABILIZE, ALT_HOLD ----------------------------------------------------------------
    def angle(self, sp, p, manual: bool, z_d: float, psi_d: float, m, dt: float):
        """Fill sp for the sticks p -> (z_d, psi_d) after the step."""
        cfg = self.cfg
        sp.horizontal = ATTITUDE
        sp.theta_d_rad, sp.phi_d_rad = lean_angles(p.roll, p.pitch, cfg.angle_max_rad)
        if manual:
            sp.vertical = THRUST
            sp.throttle = p.throttle
            z_d, vz = m.z, 0.0
        else:
            sp.vertical = HEIGHT
            z_d = self.climb(p.throttle, z_d, m, dt)
            vz = self.vz
        sp.z_m, sp.vz_mps = z_d, vz
        psi_d = wrap_pi(psi_d + yaw_rate_radps(p.yaw, cfg) * dt)
        sp.yaw_rad = psi_d
        return z_d, psi_d

    # -- LOITER, POSHOLD -------------------------------------------------------------------
    def velocity(self, sp, p, poshold: bool, z_d: float, psi_d: float, m, dt: float):
        """Fill sp for the sticks p -> (z_d, psi_d) after the step."""
        cfg = self.cfg
        centred = abs(p.roll) < STICK_CENTRED and abs(p.pitch) < STICK_CENTRED
        if centred:
            if self.centred_since is None:
                self.centred_since = m.t
        else:
            self.centred_since = None
        if poshold:
            self._poshold(p, centred, m.psi, dt)
        else:
            self._loiter(p, centred, m, dt)
        self.px += self.vx * dt
        self.py += self.vy * dt
        ex, ey = self.px - m.x, self.py - m.y
        e = math.hypot(ex, ey)
        if e > HOLD_LEASH_M:
            k = HOLD_LEASH_M / e
            ex, ey = ex * k, ey * k
            self.px, self.py = m.x + ex, m.y + ey
        sp.horizontal = VELOCITY
        sp.vx_mps = self.vx + cfg.pos_kp * ex
        sp.vy_mps = self.vy + cfg.pos_kp * ey
        sp.vertical = HEIGHT
        z_d = self.climb(p.throttle, z_d, m, dt)
        sp.z_m, sp.vz_mps = z_d, self.vz
        psi_d = wrap_pi(psi_d + yaw_rate_radps(p.yaw, cfg) * dt)
        sp.yaw_rad = psi_d
        return z_d, psi_d

    def _loiter(self, p, centred: bool, m, dt: float) -> None:
        cfg = self.cfg
        if not centred:
            ax, ay = stick_accel_enu(p.roll, p.pitch, m.psi, cfg.loit_angle_rad)
            self.vx += ax * dt
            self.vy += ay * dt
        v = math.hypot(self.vx, self.vy)
        if v <= 0.0:
            self.brake = 0.0
            return
        held = m.t - self.centred_since if centred else 0.0
        v2, self.brake = loiter_speed_step(v, self.brake, held, dt, cfg)
        v2 = min(v2, cfg.loit_speed_mps)
        self.vx, self.vy = self.vx * v2 / v, self.vy * v2 / v

    def _poshold(self, p, centred: bool, psi: float, dt: float) -> None:
        cfg = self.cfg
        g = GRAVITY_MPS2
        if centred:
            want = g * math.tan(cfg.phld_angle_rad)
            j = g * cfg.phld_rate_radps * dt          # the lean angle's rate, as an acceleration's
            self.brake = min(self.brake + j, want)
            tx = ty = 0.0
            a = self.brake
        else:
            self.brake = 0.0
            f, r = lean_angles(p.roll, p.pitch, 1.0)   # the stick vector, at most 1 long
            c, s = math.cos(psi), math.sin(psi)
            tx = cfg.loit_speed_mps * (f * c + r * s)
            ty = cfg.loit_speed_mps * (f * s - r * c)
            a = g * math.tan(cfg.loit_angle_rad)
        dx, dy = tx - self.vx, ty - self.vy
        d = math.hypot(dx, dy)
        step = a * dt
        if d <= step:
            self.vx, self.vy = tx, ty
        else:
            self.vx += dx * step / d
            self.vy += dy * step / d
