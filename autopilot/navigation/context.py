"""What a flight mode works with (docs/architecture.md, navigation): the measurement,
home, the configuration, an `emit` for events, the current target and the primitives
that set it — fly a leg, go to a point, hold, land, take off — and the nose (yaw). The
modes (modes/) and the mission commands (modes/auto.py) get this object, never the
navigator; the navigator keeps arming, home, mode switching and the failsafe actions,
and reads what its modes asked for from here.

The few calls that belong to the navigator (disarm at the end of a mission on the
ground, DO_SET_HOME, DO_FENCE_ENABLE) go through named methods below.
"""
from __future__ import annotations

import enum
import math

from ..common.events import Landed, Severity, StatusText
from ..common.frames import wrap_pi
from ..common.messages import YAW_FIXED, YAW_RATE, YAW_ROI, FlyLeg, FlyVelocity, HoldAt, LandAt, TakeOff, YawTarget
from ..common.messages import GuidanceTarget, PilotInput
from ..guidance.pilot import PilotConfig
from .land_detector import LandDetector

GUIDED_MIN_ALT_M = 0.5          # a GUIDED target lower than this above home is refused
DR_LAND_FLOOR_M = -math.inf     # landing on a dead-reckoned height: the setpoint never stops
# (stopping a dead-reckoned descent below the ground would lift the vehicle off again): it
# counts as landed this far below where the ground should be, so much the more the higher
# the descent began, the estimate's error growing with time
DR_LANDED_BELOW_M = 1.5
DR_LANDED_PER_M = 0.1


class After(enum.Enum):
    """What follows a command's target when it is done (outside AUTO and RTL)."""
    NOTHING = "nothing"
    HOLD = "hold"
    LAND = "land"


class NavContext:
    """The navigation state a mode may change, and the primitives."""

    __slots__ = ("_nav", "m", "t", "target", "target_done", "leg_end", "cruise_alt_m", "speed_override",
                 "leg_speed_mps", "yaw", "rtl", "brake", "dr_landed_z", "after", "velocity_until", "land",
                 "safe_point", "pilot", "pilot_cfg", "_gt")

    def __init__(self, nav, safe_point):
        self._nav = nav
        self.safe_point = safe_point     # avoidance's nearest safe point (x, y[, reach_from]) -> (x, y)
        self.m = None                    # the last measurement
        self.t = None
        self.target = None
        self.target_done = False         # the current target completed on this step
        self.leg_end = (0.0, 0.0)        # where the last leg really ended
        self.cruise_alt_m = nav.cfg.takeoff_alt_m
        self.speed_override = None       # DO_CHANGE_SPEED; otherwise WPNAV_SPEED
        self.leg_speed_mps = None        # a command's own speed limit (circles, RTL)
        self.yaw: YawTarget | None = None    # the nose, when not the course
        self.rtl = None                  # modes.rtl.RtlReturn while returning (RTL mode or an RTL item)
        self.brake = None                # (the FlyVelocity braking, the leg to fly once stopped)
        self.dr_landed_z = None          # a dead-reckoned landing is done below this height
        self.after = After.NOTHING
        self.velocity_until = None       # a GUIDED velocity target's expiry
        self.land = LandDetector()
        self.pilot = PilotInput()        # the pilot's sticks now (set_pilot)
        self.pilot_cfg = PilotConfig()   # the pilot modes' configuration (Navigator.configure)
        self._gt = GuidanceTarget(None, math.nan)   # the last published (guidance_target)

    def enter_mode(self) -> None:
        """What a mode change clears. The speed goes back to WPNAV_SPEED as ArduCopter's
        wp_and_spline_init does on entering AUTO, GUIDED or RTL: a mission's
        DO_CHANGE_SPEED does not outlive the mode it was flown in (before, a new AUTO or
        an RTL flew at the last mission's 4 m/s)."""
        self.rtl = None
        self.leg_speed_mps = None
        self.yaw = None
        self.velocity_until = None
        self.speed_override = None

    # -- what the navigator owns, read only ----------------------------------------------------
    @property
    def cfg(self):
        return self._nav.cfg

    @property
    def home(self):
        return self._nav.home

    @property
    def armed(self) -> bool:
        return self._nav.armed

    @property
    def landed(self) -> bool:
        return self._nav.landed

    @property
    def mode(self):
        return self._nav.mode

    def set_pilot(self, p: PilotInput) -> None:
        """The pilot's sticks changed: a live pilot's input stopping (or coming back) is
        the radio failsafe's, carried out by the navigator's failsafe response."""
        self._nav._response.pilot_changed(p)

    def set_landed(self, landed: bool) -> None:
        """A pilot mode took off (False) or settled on the ground (True, told as Landed)."""
        if landed and not self._nav.landed:
            self._nav.emit(Landed())
        self._nav.landed = landed

    @property
    def mission(self):
        """The sequencer (AUTO's)."""
        return self._nav.seq

    @property
    def rally(self) -> list:
        return self._nav.rally

    @property
    def fence(self):
        return self._nav.failsafes.fence

    @property
    def speed_mps(self) -> float:
        v = self.speed_override if self.speed_override is not None else self._nav.cfg.cruise_mps
        if self.rtl is not None and self._nav.cfg.rtl_speed_mps > 0:
            v = self._nav.cfg.rtl_speed_mps
        if self.leg_speed_mps is not None:
            v = min(v, self.leg_speed_mps)
        return v

    def guidance_target(self) -> GuidanceTarget:
        """The target, its speed and the nose as guidance flies them now: the same object
        while none of the three changed (a changed speed or nose alone keeps `what`)."""
        gt = self._gt
        v = self.speed_mps
        if gt.what is not self.target or gt.speed_mps != v or gt.yaw is not self.yaw:
            gt = self._gt = GuidanceTarget(self.target, v, self.yaw)
        return gt

    def emit(self, ev) -> None:
        self._nav.events.append(ev)

    def refuse(self, text: str) -> bool:
        """A command refused: its reason as a warning; False."""
        self._nav.events.append(StatusText(text, Severity.WARNING))
        return False

    def clear_no_path(self) -> None:
        """A new target: a route may exist again."""
        self._nav.no_path = False

    # -- the navigator's, asked for by mission items --------------------------------------------
    def mission_ended(self) -> None:
        """AUTO past the last item: hold where it is (ModeAuto::exit_mission), or disarm
        when on the ground."""
        if not self._nav.landed:
            self.hold_here()
        elif self._nav.armed:
            self._nav.disarm(force=True)

    def set_home(self, x: float, y: float, z: float) -> bool:
        return self._nav.set_home(x, y, z)

    def set_home_here(self) -> bool:
        return self._nav.set_home_here()

    def fence_enable(self, value: int) -> bool:
        return self._nav.fence_enable(value)

    def set_speed(self, speed_mps: float) -> bool:
        if not (math.isfinite(speed_mps) and speed_mps > 0):
            return False
        v_max = self._nav.cfg.speed_max_mps
        if speed_mps > v_max:
            # ArduCopter takes any speed and its controllers limit what is flown; uqh
            # flies at most v_max, and says so rather than clamp in silence
            self.emit(StatusText(f"Change speed: {speed_mps:g} m/s is above the {v_max:g} m/s flown; "
                                 f"flying {v_max:g} m/s", Severity.WARNING))
        self.speed_override = min(speed_mps, v_max)
        return True

    # -- primitives --------------------------------------------------------------------------
    def take_off(self, z_m: float) -> None:
        m = self.m
        self._nav.landed = False
        self.target = TakeOff(m.x, m.y, z_m)

    def fly_leg(self, start_xy, end_xy, z_m, radius_m, stop_at_end=True, next_xy=None,
                next_speed_mps=math.nan, next_z_m=math.nan) -> None:
        if start_xy is None:
            self.leg_from_here(end_xy[0], end_xy[1], z_m, radius_m, stop_at_end, next_xy, next_speed_mps,
                               next_z_m)
            return
        x0, y0 = start_xy
        self.target = FlyLeg(x0, y0, end_xy[0], end_xy[1], z_m, radius_m, stop_at_end, next_xy, next_speed_mps,
                             next_z_m)

    def leg_from_here(self, x, y, z_m, radius_m=math.nan, stop_at_end=True, next_xy=None,
                      next_speed_mps=math.nan, next_z_m=math.nan) -> None:
        """A leg from where the vehicle is. Moving fast away from it (more than 60 deg
        off), the vehicle first brakes to a stop (ArduCopter starts its legs from the
        stopping point): turning back at speed on the leg would swing wide."""
        m = self.m
        U = math.hypot(m.vx, m.vy)
        dx, dy = x - m.x, y - m.y
        d = math.hypot(dx, dy)
        if U > 2.0 and d > 1e-6 and (m.vx * dx + m.vy * dy) < 0.5 * U * d:
            brake = FlyVelocity(0.0, 0.0, 0.0, self._nav.home[2] + GUIDED_MIN_ALT_M)
            self.target = brake
            self.brake = (brake, (x, y, z_m, radius_m, stop_at_end, next_xy, next_speed_mps, next_z_m))
            return
        self.target = FlyLeg(m.x, m.y, x, y, z_m, radius_m, stop_at_end, next_xy, next_speed_mps, next_z_m)

    def go_to(self, x: float, y: float, z_m: float) -> bool:
        """Fly a leg from here to (x, y) (its nearest safe point when inside a zone) and
        return True, or, when already within goto_hold_m of it, hold there and False."""
        m = self.m
        self.cruise_alt_m = z_m
        x, y = self.safe_point(x, y, (m.x, m.y))      # an exit it can reach from here
        if math.hypot(x - m.x, y - m.y) < self._nav.cfg.goto_hold_m:
            self.leg_end = (x, y)
            self.hold_at(x, y, z_m)
            return False
        self.leg_from_here(x, y, z_m)
        return True

    def hold_at(self, x: float, y: float, z_m: float) -> None:
        self.target = HoldAt(x, y, z_m)

    def hold_here(self) -> None:
        self.target = HoldAt(self.m.x, self.m.y, math.nan)

    def hold_at_end(self) -> None:
        self.hold_at(self.leg_end[0], self.leg_end[1], self.cruise_alt_m)

    def land_at(self, x: float, y: float, floor_m: float | None = None) -> None:
        self.land.reset()
        m = self.m
        if floor_m is None:
            floor_m = -0.5 if m is None or m.pos_valid else DR_LAND_FLOOR_M
        self.dr_landed_z = None
        if floor_m == DR_LAND_FLOOR_M and m is not None:
            hz = self._nav.home[2]
            self.dr_landed_z = hz - max(DR_LANDED_BELOW_M, DR_LANDED_PER_M * (m.z - hz))
        self.target = LandAt(x, y, floor_m)

    # -- the nose (ArduCopter's auto_yaw) --------------------------------------------------------
    def set_roi(self, x: float, y: float) -> None:
        self.yaw = YawTarget(YAW_ROI, x_m=x, y_m=y)

    def clear_yaw(self) -> None:
        self.yaw = None

    def condition_yaw(self, angle_deg: float, rate_dps: float, direction: float, relative: bool) -> None:
        """CONDITION_YAW: angle in degrees clockwise from North (relative: from the
        current heading, direction +1 clockwise, -1 counter-clockwise)."""
        m = self.m
        rate = math.radians(rate_dps) if math.isfinite(rate_dps) and rate_dps > 0 else math.nan
        d = 1 if direction > 0 else (-1 if direction < 0 else 0)
        if relative:
            turn = math.radians(abs(angle_deg)) * (d if d else (1 if angle_deg >= 0 else -1))
            psi = wrap_pi(m.psi - turn)             # clockwise turns lower the ENU heading
        else:
            psi = wrap_pi(math.pi / 2.0 - math.radians(angle_deg))
        self.yaw = YawTarget(YAW_FIXED, psi_rad=psi, rate_radps=rate, direction=-d)

    def yaw_reached(self, tol_rad: float = math.radians(2.0)) -> bool:
        y = self.yaw
        if y is None or y.mode != YAW_FIXED:
            return True
        return abs(wrap_pi(self.m.psi - y.psi_rad)) <= tol_rad

    def yaw_rate(self, rate_radps: float) -> None:
        self.yaw = YawTarget(YAW_RATE, rate_radps=rate_radps)
