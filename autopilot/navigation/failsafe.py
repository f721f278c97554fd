"""Failsafes, as ArduCopter's (events.cpp, ekf_check.cpp, fence.cpp, AP_BattMonitor):
the checks that read what they need and return what to do; the navigator carries the
actions out (a mode change or a disarm) and tells them in ArduCopter's words as
FailsafeTriggered / FailsafeCleared events (docs/contract.md, failsafes).

- GCS: no HEARTBEAT from the ground station (SYSID_MYGCS) for FS_GCS_TIMEOUT, only once
  one was seen; FS_GCS_ENABLE picks the action; FS_OPTIONS may let AUTO, a landing or a
  pilot mode continue; disarm when landed.
- Battery: voltage below BATT_LOW_VOLT / BATT_CRT_VOLT for BATT_LOW_TIMER, or remaining
  capacity below BATT_LOW_MAH / BATT_CRT_MAH (BATT_CAPACITY - consumed); each level
  once, critical after low; actions BATT_FS_LOW_ACT / BATT_FS_CRT_ACT; checked armed.
- EKF (position lost): Measurement.pos_valid False for 1 s (ArduCopter's 10 checks at
  10 Hz); FS_EKF_ACTION; LAND then lands on the dead-reckoned estimate.
- Crash (CrashCheck, crash_check.cpp): armed, not landed, FS_CRASH_CHECK 1, in a mode
  that allows it: leaning over 15 deg, more than 30 deg off the attitude control's
  target, slower than 10 m/s and accelerating less than 3 m/s^2 (1 Hz filtered), all for
  2 s: "Crash: Disarming", disarm.
- Fences (FenceMonitor): FENCE_TYPE max altitude, circle around home, polygons
  (inclusion polygons/circles and exclusion zones from the fence list); FENCE_ACTION.
  Beyond ArduCopter, a breach is declared at the stopping point when the vehicle is
  being sent outside (its target lies outside), so that it turns back before it
  crosses the boundary instead of overshooting it by its braking distance.

A check returns a list of FailsafeAction; actions are numbers as Copter::FailsafeAction
(the values of BATT_FS_*_ACT): 0 none, 1 land, 2 RTL, 3 SmartRTL or RTL, 4 SmartRTL or
land, 5 terminate (disarm), 6 AUTO at DO_LAND_START or RTL, 7 brake or land.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from ..common.events import FailsafeCleared, FailsafeTriggered, Severity, StatusText
from ..common.geometry import Circle, polygon_boundary_distance
from ..common.messages import FlyLeg, FlyVelocity, HoldAt, TakeOff
from ..common.modes import Mode
from .modes import MODES

ACT_NONE, ACT_LAND, ACT_RTL, ACT_SMARTRTL, ACT_SMARTRTL_LAND, ACT_TERMINATE, ACT_AUTO_LAND_START, \
    ACT_BRAKE_LAND = range(8)

# FS_GCS_ENABLE -> action (2 "continue in AUTO" became FS_OPTIONS in 4.0: now RTL)
GCS_ACTIONS = {0: ACT_NONE, 1: ACT_RTL, 2: ACT_RTL, 3: ACT_SMARTRTL, 4: ACT_SMARTRTL_LAND, 5: ACT_LAND,
               6: ACT_AUTO_LAND_START, 7: ACT_BRAKE_LAND}
# FS_THR_ENABLE -> action (2 "continue the mission in AUTO" is RTL in a pilot mode)
THR_ACTIONS = {0: ACT_NONE, 1: ACT_RTL, 2: ACT_RTL, 3: ACT_LAND, 4: ACT_SMARTRTL, 5: ACT_SMARTRTL_LAND,
               6: ACT_AUTO_LAND_START, 7: ACT_BRAKE_LAND}
# FENCE_ACTION -> action (0 report only)
FENCE_ACTIONS = {0: ACT_NONE, 1: ACT_RTL, 2: ACT_LAND, 3: ACT_SMARTRTL, 4: ACT_BRAKE_LAND, 5: ACT_SMARTRTL_LAND}

# FS_OPTIONS bits (Copter::FailsafeOption)
OPT_RC_CONTINUE_IF_AUTO = 1
OPT_GCS_CONTINUE_IF_AUTO = 2
OPT_RC_CONTINUE_IF_GUIDED = 4
OPT_CONTINUE_IF_LANDING = 8
OPT_GCS_CONTINUE_IF_PILOT = 16

# FENCE_TYPE bits
FENCE_ALT_MAX, FENCE_CIRCLE, FENCE_POLYGON = 1, 2, 4
FENCE_NAMES = ((FENCE_ALT_MAX, "Max Alt"), (FENCE_CIRCLE, "Circle"), (FENCE_POLYGON, "Polygon"))
FENCE_GIVE_UP_M = 100.0          # AC_FENCE_GIVE_UP_DISTANCE: further out, just land

# FS_EKF_ACTION
EKF_REPORT, EKF_LAND, EKF_ALTHOLD, EKF_LAND_EVEN_STABILIZE = 0, 1, 2, 3

# the crash check (ArduCopter's crash_check.cpp, CRASH_CHECK_*)
CRASH_CHECK_TRIGGER_S = 2.0            # all conditions held this long: a crash
CRASH_CHECK_ANGLE_DEVIATION_DEG = 30.0  # attitude error (thrust axis from its target) above this
CRASH_CHECK_ANGLE_MIN_DEG = 15.0       # and leaning more than this
CRASH_CHECK_SPEED_MAX_MPS = 10.0       # and slower than this (faster: still flying)
CRASH_CHECK_ACCEL_MAX_MPS2 = 3.0       # and accelerating less than this ...
CRASH_CHECK_ACCEL_TAU_S = 1.0          # ... low-passed at 1 Hz (land_accel_ef_filter)
_COS_DEV = math.cos(math.radians(CRASH_CHECK_ANGLE_DEVIATION_DEG))
_COS_LEAN = math.cos(math.radians(CRASH_CHECK_ANGLE_MIN_DEG))
_DEV_RAD = math.radians(CRASH_CHECK_ANGLE_DEVIATION_DEG)


@dataclass(frozen=True)
class FailsafeConfig:
    gcs_enable: int = 0              # FS_GCS_ENABLE
    gcs_timeout_s: float = 5.0       # FS_GCS_TIMEOUT
    options: int = OPT_GCS_CONTINUE_IF_PILOT   # FS_OPTIONS (ArduCopter's default 16)
    batt_capacity_mah: float = 5000.0    # BATT_CAPACITY
    batt_low_volt: float = 10.5      # BATT_LOW_VOLT (0: off)
    batt_low_mah: float = 0.0        # BATT_LOW_MAH: remaining capacity (0: off)
    batt_crt_volt: float = 0.0       # BATT_CRT_VOLT
    batt_crt_mah: float = 0.0        # BATT_CRT_MAH
    batt_low_timer_s: float = 10.0   # BATT_LOW_TIMER (0: no voltage failsafe)
    batt_low_act: int = ACT_NONE     # BATT_FS_LOW_ACT
    batt_crt_act: int = ACT_NONE     # BATT_FS_CRT_ACT
    ekf_action: int = EKF_LAND       # FS_EKF_ACTION
    ekf_thresh: float = 0.8          # FS_EKF_THRESH (0: the check is off)
    ekf_timeout_s: float = 1.0       # ArduCopter: EKF_CHECK_ITERATIONS_MAX (10) at 10 Hz
    crash_check: bool = True         # FS_CRASH_CHECK (ArduCopter's default 1)
    thr_enable: int = 1              # FS_THR_ENABLE: the radio failsafe's action (0 off)


@dataclass(frozen=True)
class FenceConfig:
    enable: bool = False             # FENCE_ENABLE
    types: int = FENCE_ALT_MAX | FENCE_CIRCLE | FENCE_POLYGON   # FENCE_TYPE
    action: int = 1                  # FENCE_ACTION
    alt_max_m: float = 100.0         # FENCE_ALT_MAX (above home)
    radius_m: float = 300.0          # FENCE_RADIUS (around home)
    margin_m: float = 2.0            # FENCE_MARGIN
    brake_accel_mps2: float = 3.0    # WPNAV_ACCEL: the stopping distance
    response_s: float = 0.5          # the stopping distance's allowance for the loops' lag
    climb_decel_mps2: float = 2.5    # the vertical stopping distance


class FailsafeKind(enum.Enum):
    GCS = "gcs"
    RADIO = "radio"
    BATTERY = "battery"
    EKF = "ekf"
    FENCE = "fence"
    CRASH = "crash"


@dataclass(frozen=True)
class FailsafeAction:
    kind: FailsafeKind
    action: int          # ACT_*
    disarm: bool = False
    events: tuple = ()   # FailsafeTriggered / FailsafeCleared to emit before the action


def should_disarm(armed: bool, landed: bool) -> bool:
    """Copter::should_disarm_on_failsafe: on the ground (uqh's AUTO starts its mission on
    arming, so 'the mission has not started' is the same as landed)."""
    return armed and landed


class Failsafes:
    def __init__(self, cfg: FailsafeConfig | None = None, fence_cfg: FenceConfig | None = None):
        self.cfg = cfg or FailsafeConfig()
        self.fence = FenceMonitor(fence_cfg or FenceConfig())
        self.gcs_last_t = None       # sim time of the last GCS heartbeat (None: never seen)
        self.gcs_active = False
        self.radio_active = False    # the radio failsafe (the pilot's input stopped)
        self.batt_level = 0          # 0 none, 1 low, 2 critical (the highest reached)
        self._low_since = None
        self._crt_since = None
        self.ekf_active = False
        self._pos_lost_t = None
        self._pos_ever_ok = False
        self.crash = CrashCheck()
        # (BatteryState, FailsafeConfig, batt_level) for which the battery check has
        # nothing to do until one of them changes: no level to raise and no voltage
        # timer running (then its answer does not depend on the time; BatteryState
        # comes at 10 Hz, the check runs at 250 Hz)
        self._batt_quiet = (None, None, None)

    def configure(self, cfg: FailsafeConfig, fence_cfg: FenceConfig) -> None:
        self.cfg = cfg
        self.fence.configure(fence_cfg)

    def gcs_heartbeat(self, t_s: float) -> None:
        self.gcs_last_t = t_s

    def check(self, t_s: float, m, armed: bool, landed: bool, mode: Mode, target, home, battery=None,
              ctrl=None):
        """-> the FailsafeActions due now (every step: the quiet case costs little), from
        what the navigator passes: the measurement m, its arming and landed state, the
        mode, the current target, home (ENU), the BatteryState (None: not measured) and
        the control's status of the previous step (None: no crash check)."""
        out = ()
        if not m.pos_valid or self.ekf_active or not self._pos_ever_ok or self._pos_lost_t is not None:
            out = self._add(out, self._ekf(m, t_s, armed, mode))
        if battery is not None and armed:
            qb, qc, ql = self._batt_quiet
            if not (battery is qb and self.cfg is qc and self.batt_level == ql):
                out = self._add(out, self._battery(battery, t_s, armed, landed, mode))
        if self.cfg.gcs_enable and self.gcs_last_t is not None:
            out = self._add(out, self._gcs(t_s, armed, landed, mode))
        f = self.fence
        if f.enabled or f.breaches:
            out = self._add(out, f.check(m, armed, landed, target, home))
        if armed:
            act = self.crash.check(m, t_s, self.cfg.crash_check, ctrl, landed, mode)
            if act is not None:
                out += (act,)
        elif self.crash.filtering:
            self.crash.reset()
        return out

    @staticmethod
    def _add(out, act):
        return out if act is None else out + (act,)

    # -- GCS --------------------------------------------------------------------------
    def _gcs(self, t, armed, landed, mode):
        c = self.cfg
        if c.gcs_enable == 0 or self.gcs_last_t is None:
            return None
        age = t - self.gcs_last_t
        if age < c.gcs_timeout_s:
            if self.gcs_active:
                self.gcs_active = False
                return FailsafeAction(FailsafeKind.GCS, ACT_NONE, events=(FailsafeCleared("gcs", "GCS Failsafe Cleared"),))
            return None
        if self.gcs_active:
            return None
        self.gcs_active = True
        action = GCS_ACTIONS.get(c.gcs_enable, ACT_RTL)
        rule = MODES[mode]
        disarm = False
        if not armed:
            action, msg = ACT_NONE, "GCS Failsafe"
        elif should_disarm(armed, landed):
            action, disarm, msg = ACT_NONE, True, "GCS Failsafe - Disarming"
        elif rule.is_landing and self.batt_level and self._battery_action() in (ACT_LAND, ACT_TERMINATE):
            action, msg = ACT_LAND, "GCS + Battery Failsafe - Continuing Landing"
        elif rule.is_landing and c.options & OPT_CONTINUE_IF_LANDING:
            action, msg = ACT_LAND, "GCS Failsafe - Continuing Landing"
        elif mode is Mode.AUTO and c.options & OPT_GCS_CONTINUE_IF_AUTO:
            action, msg = ACT_NONE, "GCS Failsafe - Continuing Auto Mode"
        elif c.options & OPT_GCS_CONTINUE_IF_PILOT and not rule.is_autopilot:
            action, msg = ACT_NONE, "GCS Failsafe - Continuing Pilot Control"
        else:
            msg = "GCS Failsafe"
        return FailsafeAction(FailsafeKind.GCS, action, disarm, (FailsafeTriggered("gcs", msg),))

    # -- radio ----------------------------------------------------------------------------
    def radio(self, live: bool, armed: bool, landed: bool, mode: Mode):
        """Copter::failsafe_radio_on_event / _off_event, when a live pilot's input stops
        (live False) or comes back: in a pilot mode only (uqh's radio is simulated:
        what stops is a ground station's overrides or MANUAL_CONTROL); on the ground
        it disarms. FS_THR_ENABLE picks the action (its values as FS_GCS_ENABLE's, 3
        land). -> a FailsafeAction or None."""
        if live:
            if not self.radio_active:
                return None
            self.radio_active = False
            return FailsafeAction(FailsafeKind.RADIO, ACT_NONE,
                                  events=(FailsafeCleared("radio", "Radio Failsafe Cleared"),))
        c = self.cfg
        if c.thr_enable == 0 or not armed or MODES[mode].is_autopilot:
            return None
        self.radio_active = True
        if should_disarm(armed, landed):
            return FailsafeAction(FailsafeKind.RADIO, ACT_NONE, True,
                                  (FailsafeTriggered("radio", "Radio Failsafe - Disarming"),))
        action = THR_ACTIONS.get(c.thr_enable, ACT_LAND)
        return FailsafeAction(FailsafeKind.RADIO, action, False, (FailsafeTriggered("radio", "Radio Failsafe"),))

    # -- battery ------------------------------------------------------------------------
    def _battery_action(self) -> int:
        return self.cfg.batt_crt_act if self.batt_level >= 2 else self.cfg.batt_low_act

    def battery_level(self, b, t: float, timers: bool = True) -> int:
        """AP_BattMonitor_Backend::update_failsafes: 2 critical, 1 low, 0 none. With
        timers False a voltage below a threshold counts at once (the pre-arm check)."""
        c = self.cfg
        v = b.voltage_v
        remaining = c.batt_capacity_mah - b.consumed_mah
        crt_below = v > 0 and c.batt_crt_volt > 0 and v < c.batt_crt_volt
        low_below = v > 0 and c.batt_low_volt > 0 and v < c.batt_low_volt
        if timers:
            self._crt_since = (t if self._crt_since is None else self._crt_since) if crt_below else None
            self._low_since = (t if self._low_since is None else self._low_since) if low_below else None
            crt_v = crt_below and c.batt_low_timer_s > 0 and t - self._crt_since > c.batt_low_timer_s
            low_v = low_below and c.batt_low_timer_s > 0 and t - self._low_since > c.batt_low_timer_s
        else:
            crt_v, low_v = crt_below, low_below
        if crt_v or (c.batt_crt_mah > 0 and remaining < c.batt_crt_mah):
            return 2
        if low_v or (c.batt_low_mah > 0 and remaining < c.batt_low_mah):
            return 1
        return 0

    def _battery(self, b, t, armed, landed, mode):
        if b is None or not armed:
            return None
        c = self.cfg
        level = self.battery_level(b, t)
        if level <= self.batt_level:
            timer = c.batt_low_timer_s
            if timer <= 0 or ((self._crt_since is None or t - self._crt_since > timer) and
                              (self._low_since is None or t - self._low_since > timer)):
                self._batt_quiet = (b, c, self.batt_level)
            return None
        self.batt_level = level
        kind = "critical" if level == 2 else "low"
        action = self._battery_action()
        events = [FailsafeTriggered("battery", f"Battery 1 is {kind} {b.voltage_v:.2f}V used "
                                               f"{b.consumed_mah:.0f} mAh")]
        disarm = False
        if should_disarm(armed, landed):
            action, disarm = ACT_NONE, True
            events.append(FailsafeTriggered("battery", "Battery Failsafe - Disarming"))
        elif MODES[mode].is_landing and self.cfg.options & OPT_CONTINUE_IF_LANDING and action != ACT_NONE:
            action = ACT_LAND
            events.append(FailsafeTriggered("battery", "Battery Failsafe - Continuing Landing"))
        else:
            events.append(FailsafeTriggered("battery", "Battery Failsafe"))
        return FailsafeAction(FailsafeKind.BATTERY, action, disarm, tuple(events))

    # -- EKF / position ------------------------------------------------------------------
    def _ekf(self, m, t, armed, mode):
        c = self.cfg
        if c.ekf_thresh <= 0:
            self._pos_lost_t = None
            if self.ekf_active:
                self.ekf_active = False
                return FailsafeAction(FailsafeKind.EKF, ACT_NONE, events=(
                    FailsafeCleared("ekf", "EKF Failsafe Cleared", Severity.CRITICAL),))
            return None
        if m.pos_valid:
            self._pos_ever_ok = True
            self._pos_lost_t = None
            if self.ekf_active:
                self.ekf_active = False
                return FailsafeAction(FailsafeKind.EKF, ACT_NONE, events=(
                    FailsafeCleared("ekf", "EKF Failsafe Cleared", Severity.CRITICAL),))
            return None
        if not self._pos_ever_ok:
            return None
        if self._pos_lost_t is None:
            self._pos_lost_t = t
        if self.ekf_active or t - self._pos_lost_t < c.ekf_timeout_s:
            return None
        self.ekf_active = True
        events = (FailsafeTriggered("ekf", "EKF variance", Severity.CRITICAL),)
        if not armed or mode is Mode.LAND:
            return FailsafeAction(FailsafeKind.EKF, ACT_NONE, events=events)
        if not MODES[mode].requires_position and c.ekf_action != EKF_LAND_EVEN_STABILIZE:
            return FailsafeAction(FailsafeKind.EKF, ACT_NONE, events=events)
        if c.ekf_action == EKF_REPORT:
            return FailsafeAction(FailsafeKind.EKF, ACT_NONE, events=events)
        # AltHold (2) does not exist here: it needs no position, but uqh has no pilot to
        # fly it, so 2 lands as well (ArduCopter falls back to LAND when AltHold fails)
        return FailsafeAction(FailsafeKind.EKF, ACT_LAND, events=events)

    @property
    def position_ok(self) -> bool:
        return not self.ekf_active


def thrust_axis_error_cos(phi_d: float, theta_d: float, phi: float, theta: float) -> float:
    """cos of the angle between the thrust axis of the target attitude (phi_d, theta_d)
    and the measured one (AC_AttitudeControl's thrust error angle): the body z axis of
    Eq. 1 is (sin th cos ph, -sin ph, cos th cos ph) turned by psi, the same for both."""
    return math.cos(phi_d) * math.cos(phi) * math.cos(theta_d - theta) + math.sin(phi_d) * math.sin(phi)


class CrashCheck:
    """Copter::crash_check: the vehicle has crashed (it lies tilted, out of the attitude
    control's reach, and does not move) when, armed and not landed in a mode that
    allows the check, it leans over 15 deg, is over 30 deg off its attitude target,
    moves slower than 10 m/s and accelerates less than 3 m/s^2 (1 Hz low-pass), all of it
    for 2 s: then it disarms ("Crash: Disarming"). The attitude target is the control's
    status (common.messages.ControlStatus) of the previous step."""

    def __init__(self):
        self.since = None          # sim time the conditions began to hold
        self.filtering = False      # the velocity is being low-passed at 1 Hz (_fx, _fy, _fz)
        self._fx = self._fy = self._fz = 0.0
        self._t = 0.0
        self._dt = self._k = 0.0   # the last step and its filter gain

    def reset(self) -> None:
        self.since = None
        self.filtering = False

    def accel_mps2(self, m) -> float:
        """|a| low-passed at 1 Hz, after this step's filter update: for v_f the first-order
        low-pass of v, (v - v_f) / tau is the same low-pass of dv/dt."""
        if not self.filtering:
            return 0.0
        return math.sqrt((m.vx - self._fx) ** 2 + (m.vy - self._fy) ** 2 + (m.vz - self._fz) ** 2) / \
            CRASH_CHECK_ACCEL_TAU_S

    def check(self, m, t: float, enabled: bool, c, landed: bool, mode: Mode) -> FailsafeAction | None:
        """m: the measurement; c: the control's status of the previous step (None: no check)."""
        # the velocity's 1 Hz low-pass, every step (plain floats: this runs at 250 Hz)
        if not self.filtering or t <= self._t:
            if not self.filtering:
                self._fx, self._fy, self._fz = m.vx, m.vy, m.vz
                self.filtering = True
            self._t = t
        else:
            dt = t - self._t
            if dt != self._dt:
                self._dt, self._k = dt, dt / (CRASH_CHECK_ACCEL_TAU_S + dt)
            k = self._k
            self._fx += k * (m.vx - self._fx)
            self._fy += k * (m.vy - self._fy)
            self._fz += k * (m.vz - self._fz)
            self._t = t
        # the error is at most |d phi| + |d theta| (rotations compose): most steps stop here
        # (|x| as a conditional expression: only compared, so the sign of a zero does not count)
        if c is None:
            self.since = None
            return None
        dph, dth = c.phi_d - m.phi, c.theta_d - m.theta
        if (dph if dph >= 0.0 else -dph) + (dth if dth >= 0.0 else -dth) <= _DEV_RAD or not enabled or \
                landed or not MODES[mode].crash_check_enabled or \
                math.cos(m.phi) * math.cos(m.theta) >= _COS_LEAN or \
                m.vx * m.vx + m.vy * m.vy + m.vz * m.vz >= CRASH_CHECK_SPEED_MAX_MPS ** 2:
            self.since = None
            return None
        a = self.accel_mps2(m)
        cos_err = thrust_axis_error_cos(c.phi_d, c.theta_d, m.phi, m.theta)
        if a >= CRASH_CHECK_ACCEL_MAX_MPS2 or cos_err >= _COS_DEV:
            self.since = None
            return None
        if self.since is None:
            self.since = t
        if t - self.since < CRASH_CHECK_TRIGGER_S:
            return None
        self.since = None
        err = math.degrees(math.acos(max(-1.0, cos_err)))
        text = (f"Crash: Disarming: AngErr={err:.0f}>{CRASH_CHECK_ANGLE_DEVIATION_DEG:.0f}, "
                f"Accel={a:.1f}<{CRASH_CHECK_ACCEL_MAX_MPS2:.1f}")
        return FailsafeAction(FailsafeKind.CRASH, ACT_NONE, True, (FailsafeTriggered("crash", text, Severity.EMERGENCY),))


class FenceMonitor:
    """AC_Fence: the enabled fences, the breaches, and the action on a new breach."""

    def __init__(self, cfg: FenceConfig):
        self.cfg = cfg
        self.enabled = cfg.enable          # FENCE_ENABLE, or DO_FENCE_ENABLE (not persisted)
        self._last_param = cfg.enable
        self.inclusion: list = []          # Polygon / Circle, ENU
        self.exclusion: list = []
        self.breaches = 0
        self.breach_m = 0.0                # how far outside (m), of the worst breach

    def configure(self, cfg: FenceConfig) -> None:
        if cfg.enable != self._last_param:       # a FENCE_ENABLE change re-enables / disables all
            self.enabled = cfg.enable
            self._last_param = cfg.enable
        self.cfg = cfg

    def set_geometry(self, exclusion, inclusion) -> None:
        self.exclusion = list(exclusion)
        self.inclusion = list(inclusion)

    def present(self) -> int:
        mask = FENCE_ALT_MAX | FENCE_CIRCLE
        if self.inclusion or self.exclusion:
            mask |= FENCE_POLYGON
        return self.cfg.types & mask

    def enabled_fences(self) -> int:
        return self.present() if self.enabled else 0

    def enable_command(self, value: int, emit) -> bool:
        """DO_FENCE_ENABLE: 1 enable, 0 disable, 2 disable the floor (uqh has none);
        what it did or why not as a StatusText to emit."""
        if value == 1:
            if not self.present():
                emit(StatusText("Fence: none selected to enable", Severity.WARNING))
                return False
            self.enabled = True
            emit(StatusText("Fence enabled", Severity.INFO))
        elif value == 0:
            self.enabled = False
            self.breaches = 0
            emit(StatusText("Fence disabled", Severity.INFO))
        elif value != 2:
            emit(StatusText(f"Fence: enable value {value} unknown", Severity.WARNING))
            return False
        return True

    def alt_max_enabled(self) -> bool:
        return bool(self.enabled_fences() & FENCE_ALT_MAX)

    @staticmethod
    def names(mask: int) -> str:
        n = [name for bit, name in FENCE_NAMES if mask & bit]
        if not n:
            return ""
        s = n[0] if len(n) == 1 else ", ".join(n[:-1]) + " and " + n[-1]
        return s + (" fences" if len(n) > 1 else " fence")

    # -- geometry -------------------------------------------------------------------------
    def outside_polygons(self, x: float, y: float) -> float:
        """> 0: how far outside the allowed area (outside an inclusion shape, or inside an
        exclusion zone); 0 inside it."""
        d = 0.0
        for s in self.inclusion:
            if not s.contains(x, y):
                d = max(d, s.distance(x, y))
        for s in self.exclusion:
            if s.contains(x, y):
                d = max(d, _depth(s, x, y))
        return d

    def outside_inclusion(self, x: float, y: float) -> bool:
        return any(not s.contains(x, y) for s in self.inclusion)

    def breached_at(self, x: float, y: float, z_rel: float, home) -> int:
        """The fences a point breaches (enabled ones)."""
        en = self.enabled_fences()
        out = 0
        if en & FENCE_ALT_MAX and z_rel >= self.cfg.alt_max_m:
            out |= FENCE_ALT_MAX
        if en & FENCE_CIRCLE and math.hypot(x - home[0], y - home[1]) >= self.cfg.radius_m:
            out |= FENCE_CIRCLE
        if en & FENCE_POLYGON and self.outside_polygons(x, y) > 0:
            out |= FENCE_POLYGON
        return out

    def destination_ok(self, x: float, y: float, z_rel: float, home) -> bool:
        """AC_Fence::check_destination_within_fence (a GUIDED target)."""
        en = self.enabled_fences()
        if en & FENCE_ALT_MAX and z_rel > self.cfg.alt_max_m:
            return False
        if en & FENCE_CIRCLE and math.hypot(x - home[0], y - home[1]) > self.cfg.radius_m:
            return False
        if en & FENCE_POLYGON and self.outside_polygons(x, y) > 0:
            return False
        return True

    # -- the check ------------------------------------------------------------------------
    def _predicted(self, m, tgt, home) -> int:
        """Fences the vehicle is being sent through: its target lies outside and its
        stopping point is already outside."""
        en = self.enabled_fences()
        hx, hy, hz = home
        if isinstance(tgt, FlyLeg):
            dest = (tgt.x1_m, tgt.y1_m, tgt.z_m)
        elif isinstance(tgt, (HoldAt, TakeOff)):
            dest = (tgt.x_m, tgt.y_m, tgt.z_m)
        elif isinstance(tgt, FlyVelocity):
            dest = None
        else:
            return 0
        c = self.cfg
        U = math.hypot(m.vx, m.vy)
        D = U * U / (2.0 * c.brake_accel_mps2) + U * c.response_s
        px, py = (m.x + m.vx / U * D, m.y + m.vy / U * D) if U > 0.1 else (m.x, m.y)
        vz = max(m.vz, 0.0)
        pz = m.z + vz * vz / (2.0 * c.climb_decel_mps2) + vz * c.response_s - hz
        out = 0
        if dest is None:       # a velocity target: where it would stop
            return self.breached_at(px, py, pz, home) & en
        dx, dy, dz = dest
        if en & FENCE_ALT_MAX and not math.isnan(dz) and dz - hz > c.alt_max_m and pz >= c.alt_max_m:
            out |= FENCE_ALT_MAX
        if en & FENCE_CIRCLE and math.hypot(dx - hx, dy - hy) > c.radius_m and \
                math.hypot(px - hx, py - hy) >= c.radius_m:
            out |= FENCE_CIRCLE
        if en & FENCE_POLYGON and self.outside_inclusion(dx, dy) and self.outside_inclusion(px, py):
            out |= FENCE_POLYGON
        return out

    def check(self, m, armed: bool, landed: bool, target, home) -> FailsafeAction | None:
        if m is None or not m.pos_valid:
            return None                      # no position: the fence cannot be checked
        en = self.enabled_fences()
        if not en:
            self.breaches = 0
            return None
        hx, hy, hz = home
        now = self.breached_at(m.x, m.y, m.z - hz, home)
        if armed and not landed:
            now |= self._predicted(m, target, home)
        # how far outside, for the give-up rule
        d = 0.0
        if now & FENCE_ALT_MAX:
            d = max(d, m.z - hz - self.cfg.alt_max_m)
        if now & FENCE_CIRCLE:
            d = max(d, math.hypot(m.x - hx, m.y - hy) - self.cfg.radius_m)
        if now & FENCE_POLYGON:
            d = max(d, self.outside_polygons(m.x, m.y))
        self.breach_m = d
        new = now & ~self.breaches
        cleared = self.breaches and not now
        self.breaches = now
        if cleared:
            return FailsafeAction(FailsafeKind.FENCE, ACT_NONE, events=(
                FailsafeCleared("fence", "Fence breach cleared", Severity.NOTICE),)) \
                if not landed else None
        if not new or not armed:
            return None
        events = () if landed else (FailsafeTriggered("fence", f"{self.names(new)} breached", Severity.NOTICE),)
        act = FENCE_ACTIONS.get(self.cfg.action, ACT_RTL)
        if act == ACT_NONE:
            return FailsafeAction(FailsafeKind.FENCE, ACT_NONE, events=events)
        if landed:
            return FailsafeAction(FailsafeKind.FENCE, ACT_NONE, True, events)
        if d > FENCE_GIVE_UP_M:
            act = ACT_LAND
        return FailsafeAction(FailsafeKind.FENCE, act, False, events)


def _depth(shape, x: float, y: float) -> float:
    """How far inside a shape a point is (m)."""
    if isinstance(shape, Circle):
        return shape.radius - math.hypot(x - shape.center[0], y - shape.center[1])
    return polygon_boundary_distance(x, y, shape.vertices)
