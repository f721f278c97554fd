"""The typed messages between the stages (docs/architecture.md):

    Measurement --> navigation --NavTarget--> guidance (+avoidance) --Setpoint--> control --> PWM
                        ^                          |
                        +------ GuidanceStatus ----+   (read on the next step)

All positions ENU metres from the local origin (x East, y North, z Up), angles as in the
paper's Eq. 1 (psi counter-clockwise from East), time in sim seconds. Hot-loop objects
(Measurement, Setpoint, the statuses) are `__slots__` classes updated in place at
250 Hz; nav targets are small frozen dataclasses created when the navigator changes
its mind, and guidance recognises a new target by identity.
"""
from __future__ import annotations

import math
from dataclasses import dataclass


class Measurement:
    """What the flight stack receives every exchange step: position (m), velocity
    (m/s), Euler angles phi/theta/psi of Eq. 1 (rad) and their rates (rad/s), all
    ENU; t is sim time (s)."""

    __slots__ = ("t", "x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi",
                 "phi_rate", "theta_rate", "psi_rate", "pos_valid")

    def __init__(self, t=0.0, x=0.0, y=0.0, z=0.0, vx=0.0, vy=0.0, vz=0.0, phi=0.0,
                 theta=0.0, psi=0.0, phi_rate=0.0, theta_rate=0.0, psi_rate=0.0, pos_valid=True):
        self.t = t
        self.x, self.y, self.z = x, y, z
        self.vx, self.vy, self.vz = vx, vy, vz
        self.phi, self.theta, self.psi = phi, theta, psi
        self.phi_rate, self.theta_rate, self.psi_rate = phi_rate, theta_rate, psi_rate
        # False when no position/velocity came with this step (the fields are then a
        # prediction); attitude and rates are always measured
        self.pos_valid = pos_valid


class BatteryState:
    """The battery as the simulator measures it (sent over the sim link)."""

    __slots__ = ("t", "voltage_v", "current_a", "consumed_mah", "remaining_pct")

    def __init__(self, t=0.0, voltage_v=0.0, current_a=0.0, consumed_mah=0.0, remaining_pct=-1):
        self.t = t
        self.voltage_v = voltage_v
        self.current_a = current_a
        self.consumed_mah = consumed_mah
        self.remaining_pct = remaining_pct     # -1: unknown


class ImuSample:
    """Raw inertial and air data of one step, body frame as MAVLink (x forward, y
    right, z down): specific force (m/s^2), angular rates (rad/s), static pressure
    (Pa), temperature (deg C)."""

    __slots__ = ("t", "ax_mps2", "ay_mps2", "az_mps2", "gx_radps", "gy_radps", "gz_radps",
                 "pressure_pa", "temperature_c")

    def __init__(self, t=0.0, ax_mps2=0.0, ay_mps2=0.0, az_mps2=0.0, gx_radps=0.0, gy_radps=0.0,
                 gz_radps=0.0, pressure_pa=101325.0, temperature_c=15.0):
        self.t = t
        self.ax_mps2, self.ay_mps2, self.az_mps2 = ax_mps2, ay_mps2, az_mps2
        self.gx_radps, self.gy_radps, self.gz_radps = gx_radps, gy_radps, gz_radps
        self.pressure_pa = pressure_pa
        self.temperature_c = temperature_c


@dataclass(frozen=True, slots=True)
class ProximityScan:
    """One horizontal proximity scan (OBSTACLE_DISTANCE, from the simulator's rangefinder
    or a companion computer): per sector its angle (degrees, positive clockwise, from the
    nose when body_frd, else from north) and range (m; inf: clear to max_m, NaN: no
    reading). t: sim time (s) it was received."""
    t: float
    angles_deg: tuple
    ranges_m: tuple
    min_m: float
    max_m: float
    body_frd: bool = True


@dataclass(frozen=True, slots=True)
class OaDbItems:
    """The obstacle database's live points (avoidance/obstacle_db.py) at sim time t, for
    telemetry (ADSB_VEHICLE "OA_DB", endpoint/proximity_messages.py): per point its slot
    (its id while it lives), ENU position (m), radius (m: the half-width of the beam that
    saw it there) and when it was last seen (s)."""
    t: float
    slot: tuple
    x_m: tuple
    y_m: tuple
    radius_m: tuple
    seen_s: tuple


# -- navigation -> guidance: what to fly now ------------------------------------------
class NavTarget:
    """Base of the navigator's targets; guidance tells a new target by identity."""
    __slots__ = ()


@dataclass(frozen=True, slots=True, eq=False)
class MotorsOff(NavTarget):
    """Disarmed: no thrust."""


@dataclass(frozen=True, slots=True, eq=False)
class MotorsIdle(NavTarget):
    """Armed on the ground: rotors at idle."""


@dataclass(frozen=True, slots=True, eq=False)
class TakeOff(NavTarget):
    """Climb at the take-off rate to z_m, holding (x_m, y_m)."""
    x_m: float
    y_m: float
    z_m: float


@dataclass(frozen=True, slots=True, eq=False)
class HoldAt(NavTarget):
    """Hold a position; z_m NaN keeps the current altitude target."""
    x_m: float
    y_m: float
    z_m: float


@dataclass(frozen=True, slots=True, eq=False)
class FlyLeg(NavTarget):
    """Follow the leg (x0, y0) -> (x1, y1) with the paper's law at altitude z_m (NaN:
    keep). Done when the end is passed within radius_m (NaN: WPNAV_RADIUS) or the
    leg's end line is crossed; with stop_at_end the vehicle brakes to a stop there,
    otherwise next_xy (the end of the following leg) is where it turns, braking to
    next_speed_mps (NaN: no change) before the waypoint when the next leg is slower."""
    x0_m: float
    y0_m: float
    x1_m: float
    y1_m: float
    z_m: float = math.nan
    radius_m: float = math.nan
    stop_at_end: bool = True
    next_xy: tuple | None = None
    next_speed_mps: float = math.nan   # the next leg's speed when lower: reached at the waypoint
    next_z_m: float = math.nan         # the next leg's end altitude (a steep next leg is entered slowly)


@dataclass(frozen=True, slots=True, eq=False)
class LandAt(NavTarget):
    """Hold (x_m, y_m) and descend at the landing rate once settled over it. The height
    setpoint stops at floor_m (below the ground: touch-down is detected, not assumed;
    lower when landing on a dead-reckoned height, whose error is not known)."""
    x_m: float
    y_m: float
    floor_m: float = -0.5


@dataclass(frozen=True, slots=True, eq=False)
class FlyVelocity(NavTarget):
    """GUIDED velocity target: fly (vx_mps, vy_mps) ENU horizontally and climb at vz_mps
    (0: keep the altitude), the height never below z_min_m."""
    vx_mps: float
    vy_mps: float
    vz_mps: float = 0.0
    z_min_m: float = 0.5


@dataclass(frozen=True, slots=True, eq=False)
class PilotAngle(NavTarget):
    """STABILIZE and ALT_HOLD (ArduCopter's): the lean angles from the roll and pitch
    sticks up to ANGLE_MAX, the nose turned at the yaw stick's rate; with
    manual_throttle the throttle stick is the collective thrust (mid stick = hover),
    otherwise it is a climb rate around a dead band (the height held when centred). The
    sticks come with the PilotInput (Guidance.set_pilot)."""
    manual_throttle: bool = True


@dataclass(frozen=True, slots=True, eq=False)
class PilotVelocity(NavTarget):
    """LOITER and POSHOLD: a horizontal velocity from the sticks (up to LOIT_SPEED),
    braking to a held position when they are centred (LOITER: ArduCopter's AC_Loiter
    drag, LOIT_BRK_DELAY, LOIT_BRK_ACCEL and LOIT_BRK_JERK; poshold: at once, at
    PHLD_BRAKE_ANGLE reached at PHLD_BRAKE_RATE); the climb rate from the throttle as
    ALT_HOLD, the nose at the yaw stick's rate."""
    poshold: bool = False


# -- the pilot's sticks (the radio and MANUAL_CONTROL, normalised outside the core) ------
@dataclass(frozen=True, slots=True)
class PilotInput:
    """The sticks as ArduCopter's control_in, normalised: roll (right > 0), pitch
    (forward > 0: nose down), yaw (clockwise > 0) in -1..1 after the trims and dead
    zones, throttle 0..1 (0 at RCn_MIN); live: a ground station's overrides or
    MANUAL_CONTROL drive them now (their loss in a pilot mode is the radio failsafe)."""
    roll: float = 0.0
    pitch: float = 0.0
    throttle: float = 0.0
    yaw: float = 0.0
    live: bool = False


# -- navigation -> guidance: where the nose points (separate from the course) ----------
YAW_COURSE, YAW_FIXED, YAW_ROI, YAW_RATE = 0, 1, 2, 3


@dataclass(frozen=True, slots=True, eq=False)
class YawTarget:
    """The nose, apart from the course flown (ArduCopter's auto_yaw): YAW_COURSE the
    course (the paper's heading, the default), YAW_FIXED turn to psi_rad at rate_radps
    (NaN: the default slew) the way `direction` says (+1 CCW, -1 CW, 0 the shorter),
    YAW_ROI point at (x_m, y_m), YAW_RATE turn at rate_radps (CCW > 0). ENU angles."""
    mode: int = YAW_COURSE
    psi_rad: float = math.nan
    x_m: float = math.nan
    y_m: float = math.nan
    rate_radps: float = math.nan
    direction: int = 0


@dataclass(frozen=True, slots=True, eq=False)
class GuidanceTarget:
    """What guidance flies on a step, as one typed target: the navigator's `what` (a
    NavTarget: a leg with its 3-D end point, a hold, a landing...), the speed it is flown at
    (`speed_mps`: DO_CHANGE_SPEED, WPNAV_SPEED, RTL_SPEED, a command's own limit) and the
    nose (`yaw`, None: the course). Guidance starts afresh when `what` is a new object; a
    new speed or nose on the same `what` is flown from where it is (a DO_CHANGE_SPEED in
    the middle of a leg does not restart the leg). NavContext.guidance_target publishes it
    (docs/architecture.md, messages between stages)."""
    what: NavTarget
    speed_mps: float
    yaw: YawTarget | None = None


# -- guidance -> control --------------------------------------------------------------
MOTORS_OFF, MOTORS_IDLE, MOTORS_RUN = 0, 1, 2
COURSE, VELOCITY, ATTITUDE = 0, 1, 2      # Setpoint.horizontal
HEIGHT, THRUST = 0, 1                     # Setpoint.vertical


class Setpoint:
    """What control flies: horizontally either a course and speed (COURSE: course_rad,
    speed_mps) or a velocity (VELOCITY: vx_mps, vy_mps, ENU); a height z_m with its
    rate vz_mps; the nose heading yaw_rad; and the motor state. accel_fwd_mps2 (COURSE):
    the slope of the speed profile being flown (dU/dt, m/s^2), fed forward by the
    speed loop so that it tracks a braking ramp without its lag (docs/paper.md §8).
    A pilot flies ATTITUDE (theta_d_rad, phi_d_rad as Eq. 1) and, in STABILIZE,
    vertical THRUST: throttle 0..1 (0.5 = hover) instead of the height z_m."""

    __slots__ = ("motors", "horizontal", "course_rad", "speed_mps", "vx_mps", "vy_mps",
                 "z_m", "vz_mps", "yaw_rad", "accel_fwd_mps2", "theta_d_rad", "phi_d_rad", "vertical", "throttle")

    def __init__(self):
        self.motors = MOTORS_OFF
        self.horizontal = VELOCITY
        self.course_rad = 0.0
        self.speed_mps = 0.0
        self.vx_mps = 0.0
        self.vy_mps = 0.0
        self.z_m = 0.0
        self.vz_mps = 0.0
        self.yaw_rad = 0.0
        self.accel_fwd_mps2 = 0.0
        self.theta_d_rad = 0.0
        self.phi_d_rad = 0.0
        self.vertical = HEIGHT
        self.throttle = 0.0


# -- statuses (read by the next stage up, by telemetry and by reports) ----------------
PATH, AVOID, NO_PATH, DONE = "path", "avoid", "no_path", "done"


class GuidanceStatus:
    """Guidance's state after a step. `done` is the NavTarget it has completed (the
    navigator compares by identity); `end_xy` where a leg really ends (its end moved
    to the nearest safe point when inside a safety zone). Cross-track figures are
    against the current mission leg: eps_m (Eq. 4), eps_hat_m (Eq. 5 with the EKF),
    eps_hat_raw_m (Eq. 5 on raw measurements)."""

    __slots__ = ("done", "end_xy", "follow", "leg", "eps_m", "eps_hat_m", "eps_hat_raw_m",
                 "n_updates", "z_target_m", "speed_target_mps", "no_path")

    def __init__(self):
        self.done = None
        self.end_xy = None
        self.follow = DONE          # PATH, AVOID, NO_PATH or DONE
        self.leg = None             # the mission leg being followed (common.geometry.Leg)
        self.eps_m = 0.0
        self.eps_hat_m = 0.0
        self.eps_hat_raw_m = 0.0
        self.n_updates = 0
        self.z_target_m = 0.0
        self.speed_target_mps = 0.0
        self.no_path = False


class ControlStatus:
    """Control's targets and output of the last step: attitude targets (rad, Eq. 1),
    collective thrust uz (N), and the four PWM commands as 0..1 of uc_max."""

    __slots__ = ("theta_d", "phi_d", "psi_d", "uz_N", "pwm")

    def __init__(self):
        self.theta_d = self.phi_d = self.psi_d = self.uz_N = 0.0
        self.pwm = (0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True, slots=True)
class NavStatus:
    """The navigator's state, as telemetry reads it (a snapshot made on request)."""
    mode: object               # common.modes.Mode
    armed: bool
    landed: bool
    landed_state: object       # common.modes.LandedState
    home: tuple                # (x, y, z) ENU m where armed
    current_index: int         # the current mission item (0-based)
    n_items: int
    mission_active: bool
    speed_mps: float           # commanded cruise speed
    no_path: bool
    target: NavTarget
    # fences (SYS_STATUS MAV_SYS_STATUS_GEOFENCE: present / enabled / healthy = not breached)
    fence_present: bool = False
    fence_enabled: bool = False
    fence_breached: bool = False
    fence_breaches: int = 0            # bitmask as FENCE_TYPE: 1 max altitude, 2 circle, 4 polygon
    # failsafes in force
    failsafe_gcs: bool = False
    failsafe_battery: int = 0          # 0 none, 1 low, 2 critical
    failsafe_ekf: bool = False
    pos_valid: bool = True             # position estimate usable (EKF_STATUS_REPORT, pre-arm)
    prearm_ok: bool = True             # the pre-arm checks pass now (SYS_STATUS PREARM_CHECK)
    yaw: YawTarget | None = None       # the nose target when not the course
