"""The navigator: commands, modes and the mission in; the current NavTarget (and the
nose's YawTarget) out (docs/architecture.md). Stepped with each measurement and the
guidance status of the previous step; commands are method calls returning whether they
were accepted, with the reason of a refusal told as a StatusText event. Events queue in
`events`.

ArduCopter is the reference for what each mode does (docs/contract.md §4): GUIDED
targets (position, velocity, yaw), RTL (climb to RTL_ALT, return to home or the nearest
rally point around the obstacles, loiter, land), BRAKE, the pre-arm checks, auto-disarm
on the ground, and the failsafes of failsafe.py carried out here.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from ..common.events import (ArmedChanged, FailsafeTriggered, HomeChanged, Landed, ModeChanged, Severity,
                             StatusText)
from ..common.frames import wrap_pi
from ..common.messages import (YAW_FIXED, YAW_RATE, YAW_ROI, FlyLeg, FlyVelocity, HoldAt, LandAt, MotorsIdle,
                               MotorsOff, NavStatus, TakeOff, YawTarget)
from ..common.mission import DO_LAND_START
from ..common.modes import LandedState, Mode
from .failsafe import (ACT_AUTO_LAND_START, ACT_BRAKE_LAND, ACT_LAND, ACT_NONE, ACT_RTL, ACT_SMARTRTL,
                       ACT_SMARTRTL_LAND, ACT_TERMINATE, FENCE_ALT_MAX, FailsafeConfig, Failsafes, FenceConfig)
from .land_detector import LandDetector, TouchdownDetector
from .modes import MODES
from .sequencer import MissionSequencer

OFF = MotorsOff()
_AUTO, _RTL = Mode.AUTO, Mode.RTL   # (an enum member lookup costs ~80 ns, twice per step)
IDLE = MotorsIdle()
_AIR_TARGETS = (FlyLeg, HoldAt, FlyVelocity)   # targets flown in the air: a touch-down there is watched
# what follows a command's target when it is done (outside AUTO and RTL)
THEN_HOLD, THEN_LAND = "hold", "land"
GUIDED_MIN_ALT_M = 0.5          # a GUIDED target lower than this above home is refused
DR_LAND_FLOOR_M = -math.inf     # landing on a dead-reckoned height: the setpoint never stops
# (stopping a dead-reckoned descent below the ground would lift the vehicle off again): it
# counts as landed this far below where the ground should be, so much the more the higher
# the descent began, the estimate's error growing with time
DR_LANDED_BELOW_M = 1.5
DR_LANDED_PER_M = 0.1
LIMIT_XY_M = 1.0e6              # larger local coordinates are nonsense, refused
LIMIT_V_MPS = 50.0


@dataclass(frozen=True, slots=True)
class NavConfig:
    cruise_mps: float = 10.0      # WPNAV_SPEED
    takeoff_alt_m: float = 10.0   # TKOFF_ALT
    rtl_alt_m: float = 10.0       # RTL_ALT (cm on the wire)
    speed_max_mps: float = 20.0   # DO_CHANGE_SPEED is clamped to it
    goto_hold_m: float = 2.0      # a go-to closer than this holds there at once
    rtl_alt_final_m: float = 0.0  # RTL_ALT_FINAL (0: land)
    rtl_climb_min_m: float = 0.0  # RTL_CLIMB_MIN
    rtl_speed_mps: float = 0.0    # RTL_SPEED (0: WPNAV_SPEED)
    rtl_loiter_s: float = 5.0     # RTL_LOIT_TIME
    rtl_cone_slope: float = 3.0   # RTL_CONE_SLOPE (< 0.5: no cone)
    disarm_delay_s: float = 10.0  # DISARM_DELAY (0: never)
    guided_timeout_s: float = 3.0  # GUID_TIMEOUT: a velocity target without update stops
    rally_limit_m: float = 300.0  # RALLY_LIMIT_KM (0: any distance)
    rally_incl_home: bool = True  # RALLY_INCL_HOME
    circle_rate_dps: float = 20.0  # CIRCLE_RATE: LOITER_TURNS speed on its circle
    circle_radius_m: float = 10.0  # CIRCLE_RADIUS: LOITER_TURNS without a radius


class Navigator:
    def __init__(self, cfg: NavConfig | None = None, safe_point=None):
        self.cfg = cfg or NavConfig()
        self.safe_point = safe_point or (lambda x, y: (x, y))   # the avoidance's answer
        self.mode = Mode.STABILIZE
        self.armed = False
        self.landed = True
        self.home = (0.0, 0.0, 0.0)      # ENU where armed (at the first fix before that)
        self.home_locked = False         # set by DO_SET_HOME: arming keeps it
        self.m = None                    # the last measurement
        self.t = None
        self.target = OFF
        self.yaw: YawTarget | None = None    # the nose, when not the course
        self.target_done = False         # the current target completed on this step
        self.leg_end = (0.0, 0.0)        # where the last leg really ended
        self.cruise_alt_m = self.cfg.takeoff_alt_m
        self.speed_override = None       # DO_CHANGE_SPEED; otherwise WPNAV_SPEED
        self.leg_speed_mps = None        # a command's own speed limit (circles, RTL)
        self.no_path = False
        self.events: list = []
        self.seq = MissionSequencer()
        self.land = LandDetector()
        self.touchdown = TouchdownDetector()   # touching down outside a landing
        self.failsafes = Failsafes()
        self.battery = None              # common.messages.BatteryState (None: not measured)
        self.ctrl = None                 # common.messages.ControlStatus of the last step (crash check)
        self.rally: list = []            # common.mission.RallyPoint
        self.rtl = None                  # RTL state while returning (RTL mode or an RTL item)
        self._then = None
        self._idle_since = None          # armed on the ground since (auto-disarm)
        self._velocity_until = None      # a GUIDED velocity target's expiry
        self._brake = None               # (HoldAt braking, the leg to fly once stopped)
        self._dr_landed_z = None         # a dead-reckoned landing is done below this height

    def configure(self, cfg: NavConfig, fs: FailsafeConfig | None = None, fence: FenceConfig | None = None) -> None:
        self.cfg = cfg
        if fs is not None:
            self.failsafes.configure(fs, fence or self.failsafes.fence.cfg)

    @property
    def fence(self):
        return self.failsafes.fence

    @property
    def speed_mps(self) -> float:
        v = self.speed_override if self.speed_override is not None else self.cfg.cruise_mps
        if self.rtl is not None and self.cfg.rtl_speed_mps > 0:
            v = self.cfg.rtl_speed_mps
        if self.leg_speed_mps is not None:
            v = min(v, self.leg_speed_mps)
        return v

    @property
    def mission(self):
        return self.seq.items

    @property
    def pos_ok(self) -> bool:
        return self.m is not None and self.m.pos_valid and self.failsafes.position_ok

    # -- the step ---------------------------------------------------------------------------
    def step(self, m, g):
        """After measurement m, with the guidance status g of the previous step."""
        if self.t is None:
            self.home = (m.x, m.y, m.z)   # at the first fix, again when armed (ArduPilot)
        self.t = m.t
        self.m = m
        if not self.armed:
            self.landed = True
            self.target = OFF
            self._failsafes()            # disarmed: breaches and GCS loss are still reported
            return OFF
        tgt = self.target
        done = False
        b = self._brake
        if b is not None:
            if tgt is not b[0]:
                self._brake = None                 # the target changed meanwhile
            elif math.hypot(m.vx, m.vy) < 1.0:    # stopped: now the leg
                self._brake = None
                self.target = tgt = FlyLeg(m.x, m.y, *b[1])
        if self._brake is not None:
            pass                                   # braking before a leg: nothing is done yet
        elif isinstance(tgt, FlyLeg):
            if g.done is tgt:
                done = True
                self.leg_end = g.end_xy
            elif g.no_path and not self.no_path:
                self._on_no_path()
                return self.target
        elif isinstance(tgt, TakeOff):
            if m.z > 0.3:
                self.landed = False
            done = m.z >= tgt.z_m - 0.5
        elif isinstance(tgt, HoldAt):
            done = not math.isnan(tgt.z_m) and abs(m.z - tgt.z_m) < 0.2    # (its climb is smooth to the end)
        elif isinstance(tgt, LandAt):
            if tgt.floor_m == DR_LAND_FLOOR_M and m.pos_valid:
                self.land_at(m.x, m.y)            # the position is back: land on it
                tgt = self.target
            if not m.pos_valid and self._dr_landed_z is not None:
                touched = m.z < self._dr_landed_z
            else:
                touched = self.land.update(m)
            if touched:
                self.landed = True
                self.armed = False
                self.rtl = None
                self.emit(Landed())
        elif isinstance(tgt, FlyVelocity):
            if self._velocity_until is not None and m.t > self._velocity_until:
                self._velocity_until = None
                self.hold_here()         # GUID_TIMEOUT: no new velocity, stop
        if isinstance(tgt, _AIR_TARGETS) and m.pos_valid and not self.landed and \
                self.touchdown.update(m, g.z_target_m):
            self._touched_down()
            done = False
        self.target_done = done
        if self.rtl is not None and self.mode is _RTL:
            self._rtl_update(done)
        elif self.mode is _AUTO and self.seq.active:
            self.seq.update(self)
        elif done and isinstance(tgt, (FlyLeg, TakeOff)):
            if self._then == THEN_LAND:
                self.land_at(*self.leg_end) if isinstance(tgt, FlyLeg) else self.land_at(m.x, m.y)
            else:
                self._hold_after(tgt)
        if self.landed or self._idle_since is not None:   # (otherwise it has nothing to do)
            self._auto_disarm()
        acts = self._check_failsafes()
        if acts:
            self._failsafe_actions(acts)
        if not self.armed:
            self.target = OFF
        return self.target

    def _hold_after(self, tgt) -> None:
        if isinstance(tgt, FlyLeg):
            self.hold_at(self.leg_end[0], self.leg_end[1], self.cruise_alt_m)
        elif isinstance(tgt, TakeOff):
            # hold at the take-off's target height, not where the climb's setpoint was
            self.hold_at(self.m.x, self.m.y, tgt.z_m)

    def _touched_down(self) -> None:
        """On the ground without landing (a target at or below the ground): what
        ArduCopter does when land_complete comes in a flying mode — the motors to ground
        idle (make_safe_ground_handling), the mission not advanced, landed state
        ON_GROUND, and the auto-disarm after DISARM_DELAY (auto_disarm_check). RTL or
        AUTO from there stay on the ground (a new take-off is needed)."""
        self.landed = True
        self.rtl = None
        self.seq.stop()
        self.target = IDLE
        self._then = None
        self.touchdown.reset()
        d = self.cfg.disarm_delay_s
        self.emit(Landed())
        self.emit(StatusText(f"Touched down in {self.mode.value}: motors idle" +
                             (f", disarming in {d:g} s" if d > 0 else ""), Severity.WARNING))

    def _on_no_path(self) -> None:
        self.no_path = True
        self.seq.stop()
        self.rtl = None
        self.mode = Mode.LOITER
        self.emit(ModeChanged(Mode.LOITER))
        self.hold_here()

    def _auto_disarm(self) -> None:
        """ArduCopter's auto_disarm_check: armed, landed and idle for DISARM_DELAY."""
        d = self.cfg.disarm_delay_s
        if d <= 0 or not self.armed or not self.landed or not isinstance(self.target, MotorsIdle):
            self._idle_since = None
            return
        if self._idle_since is None:
            self._idle_since = self.t
        elif self.t - self._idle_since >= d:
            self._idle_since = None
            self.emit(StatusText("Auto disarmed", Severity.INFO))
            self.disarm(force=True)

    # -- failsafes -----------------------------------------------------------------------------
    def _check_failsafes(self):
        m = self.m
        return self.failsafes.check(self.t, m, self.armed, self.landed, self.mode, self.target, self.home,
                                    self.battery, self.ctrl)

    def _failsafes(self) -> None:
        self._failsafe_actions(self._check_failsafes())

    def _failsafe_actions(self, acts) -> None:
        for act in acts:
            for ev in act.events:
                self.emit(ev)
            if act.disarm:
                self.disarm(force=True)
            elif self.armed:
                self.do_failsafe_action(act.action, act.kind)
                if act.kind == "ekf" and act.action != ACT_NONE:
                    self.emit(FailsafeTriggered("ekf", f"EKF Failsafe: changed to {self.mode.value} Mode",
                                                Severity.CRITICAL))

    def do_failsafe_action(self, action: int, kind: str = "") -> None:
        """Copter::do_failsafe_action."""
        if action == ACT_NONE:
            return
        if action == ACT_LAND:
            self._set_mode_failsafe(Mode.LAND)
        elif action == ACT_RTL:
            self._rtl_or_land()
        elif action == ACT_SMARTRTL:
            self.emit(StatusText("SmartRTL Unavailable, Trying RTL Mode", Severity.WARNING))
            self._rtl_or_land()
        elif action == ACT_SMARTRTL_LAND:
            self.emit(StatusText("SmartRTL Unavailable, Using Land Mode", Severity.WARNING))
            self._set_mode_failsafe(Mode.LAND)
        elif action == ACT_TERMINATE:
            self.disarm(force=True)
        elif action == ACT_AUTO_LAND_START:
            if not self._jump_to_landing():
                self.emit(StatusText("Trying RTL Mode", Severity.WARNING))
                self._rtl_or_land()
        elif action == ACT_BRAKE_LAND:
            if not self._set_mode_failsafe(Mode.BRAKE):
                self.emit(StatusText("Trying Land Mode", Severity.WARNING))
                self._set_mode_failsafe(Mode.LAND)

    def _set_mode_failsafe(self, mode: Mode) -> bool:
        return self.set_mode(mode)

    def _rtl_or_land(self) -> None:
        if not self._set_mode_failsafe(Mode.RTL):
            self._set_mode_failsafe(Mode.LAND)

    def _jump_to_landing(self) -> bool:
        """AP_Mission::jump_to_landing_sequence: AUTO from the nearest DO_LAND_START."""
        best, best_d = None, math.inf
        m = self.m
        for i, it in enumerate(self.seq.items):
            if it.command != DO_LAND_START:
                continue
            if it.has_position:
                d = math.hypot(it.x - m.x, it.y - m.y)
            else:
                j = self.seq.next_nav(i)
                nxt = self.seq.items[j] if j is not None else None
                if nxt is None or not nxt.has_position:
                    continue
                d = math.hypot(nxt.x - m.x, nxt.y - m.y)
            if d < best_d:
                best, best_d = i, d
        if best is None or not self.pos_ok:
            self.emit(StatusText("Unable to start landing sequence", Severity.WARNING))
            return False
        self.set_mode(Mode.AUTO, resume=False)
        self.seq.start(self, best)
        self.emit(StatusText("Landing sequence start", Severity.INFO))
        return True

    def gcs_heartbeat(self, t_s: float | None = None) -> None:
        """A HEARTBEAT from the ground station (SYSID_MYGCS) arrived (sim time; None: now)."""
        t = self.t if t_s is None else t_s
        self.failsafes.gcs_heartbeat(0.0 if t is None else t)   # before the first step: sim time 0

    # -- commands (True: accepted) -------------------------------------------------------------
    def refuse(self, text: str) -> bool:
        self.emit(StatusText(text, Severity.WARNING))
        return False

    def prearm_failures(self) -> list[str]:
        """ArduCopter's pre-arm checks that uqh has: the reasons, "PreArm: ..." (empty:
        armable)."""
        out = []
        m = self.m
        if m is None:
            return ["PreArm: Waiting for sensor data"]
        if not self.pos_ok:
            out.append("PreArm: Need Position Estimate")
        fence = self.fence
        if fence.enabled and not fence.present():
            out.append("PreArm: Fences enabled, but none selected")
        elif fence.enabled_fences():
            c = fence.cfg
            if fence.enabled_fences() & 2 and c.radius_m < c.margin_m:
                out.append("PreArm: Circle FENCE_MARGIN is greater than FENCE_RADIUS")
            home = (m.x, m.y, m.z) if not self.home_locked else self.home
            breached = fence.breached_at(m.x, m.y, m.z - home[2], home) & ~FENCE_ALT_MAX
            if breached:
                out.append(f"PreArm: Vehicle breaching {fence.names(breached)}")
        b = self.battery
        if b is not None:
            fs = self.failsafes
            c = fs.cfg
            remaining = c.batt_capacity_mah - b.consumed_mah
            if c.batt_crt_volt > 0 and 0 < b.voltage_v < c.batt_crt_volt:
                out.append("PreArm: Battery 1 below critical voltage failsafe")
            elif c.batt_low_volt > 0 and 0 < b.voltage_v < c.batt_low_volt:
                out.append("PreArm: Battery 1 below low voltage failsafe")
            if c.batt_crt_mah > 0 and remaining < c.batt_crt_mah:
                out.append("PreArm: Battery 1 below critical capacity failsafe")
            elif c.batt_low_mah > 0 and remaining < c.batt_low_mah:
                out.append("PreArm: Battery 1 below low capacity failsafe")
        return out

    def run_prearm_checks(self) -> bool:
        """MAV_CMD_RUN_PREARM_CHECKS: every failing check as a STATUSTEXT."""
        fails = self.prearm_failures()
        for text in fails:
            self.emit(StatusText(text, Severity.CRITICAL))
        return not fails

    def arm(self) -> bool:
        if self.armed:
            return True
        if self.m is None:
            return self.refuse("Arm: waiting for sensor data")
        if not MODES[self.mode].arming:
            return self.refuse("Arm: Mode not armable")
        fails = self.prearm_failures()
        if fails:
            return self.refuse(fails[0])
        self.armed = True
        m = self.m
        if not self.home_locked:
            self.home = (m.x, m.y, m.z)
        self.target = IDLE
        self.no_path = False
        self.rtl = None
        self._idle_since = None
        self.failsafes.batt_level = 0
        self.emit(ArmedChanged(True))
        if self.mode is Mode.AUTO:
            self.seq.start(self, 0, restart=True)
        return True

    def disarm(self, force: bool = False) -> bool:
        if not self.armed:
            return True
        if not self.landed and not force:
            return self.refuse("Disarm: vehicle is flying (force to disarm)")
        self.armed = False
        self.target = OFF
        self.seq.stop()
        self.rtl = None
        self.emit(ArmedChanged(False))
        return True

    def set_mode(self, mode: Mode, resume: bool = True) -> bool:
        """Change the flight mode (ArduCopter: entering the mode it is in does nothing)."""
        if mode not in MODES:
            return False
        if mode is self.mode and self.m is not None:
            return True
        rule = MODES[mode]
        if self.m is not None and rule.requires_position and not self.pos_ok and self.armed:
            return self.refuse(f"Mode change to {mode.value} failed: requires position")
        if mode is Mode.AUTO and not self.seq.items and self.m is not None:
            return self.refuse("Mode change to AUTO failed: no mission")
        leaving_auto = self.mode is Mode.AUTO and mode is not Mode.AUTO
        self.mode = mode
        if leaving_auto:
            self.seq.stop()
        self.rtl = None
        self.leg_speed_mps = None
        self.yaw = None
        self._velocity_until = None
        if self.m is None:
            return True
        if self.armed:
            if mode is Mode.AUTO and not resume:
                pass                         # the caller starts the mission where it wants
            else:
                getattr(self, rule.entry)()
        self.emit(ModeChanged(mode))
        return True

    def takeoff(self, alt_m: float) -> bool:
        if not self.armed or self.mode not in (Mode.GUIDED, Mode.AUTO):
            return self.refuse("Takeoff: arm first, in GUIDED" if not self.armed else
                               f"Takeoff: not in mode {self.mode.value}")
        if not math.isfinite(alt_m) or alt_m <= 0 or alt_m > 10000:
            return self.refuse(f"Takeoff: altitude {alt_m} refused")
        self.seq.stop()
        self.take_off(alt_m)
        self._then = THEN_HOLD
        return True

    def start_mission(self) -> bool:
        if not self.armed or not self.seq.items:
            return self.refuse("Mission start: no mission" if not self.seq.items else
                               "Mission start: arm first")
        if self.mode is not Mode.AUTO and not self.set_mode(Mode.AUTO, resume=False):
            return False
        self.no_path = False
        self.seq.start(self, 0 if self.landed else self.seq.index, restart=self.landed)
        return True

    def goto(self, x: float, y: float, alt_m: float) -> bool:
        """GUIDED go-to (ENU m, alt above the origin)."""
        return self.guided_position(x, y, alt_m)

    # -- GUIDED targets (ArduCopter's ModeGuided) -----------------------------------------------
    def _guided_ok(self, what: str) -> bool:
        if not self.armed or self.mode is not Mode.GUIDED or self.landed:
            return self.refuse(f"{what}: only in GUIDED, flying")
        return True

    def guided_position(self, x: float, y: float, z: float, yaw: YawTarget | None = None) -> bool:
        """Fly to (x, y) ENU at height z (ENU above the origin), around the obstacles;
        a target inside a safety zone is flown to its nearest safe point."""
        if not self._guided_ok("Guided"):
            return False
        vals = (x, y, z)
        if not all(math.isfinite(v) for v in vals) or abs(x) > LIMIT_XY_M or abs(y) > LIMIT_XY_M:
            return self.refuse("Guided: position is not a number in range")
        if z - self.home[2] < GUIDED_MIN_ALT_M:
            return self.refuse(f"Guided: altitude {z - self.home[2]:.1f} m is below the ground")
        if z - self.home[2] > 10000:
            return self.refuse(f"Guided: altitude {z - self.home[2]:.0f} m refused")
        if not self.fence.destination_ok(x, y, z - self.home[2], self.home):
            return self.refuse("Guided: destination outside the fence")
        self.no_path = False
        self._velocity_until = None
        self.leg_speed_mps = None
        sx, sy = self.safe_point(x, y)
        if (sx, sy) != (x, y):
            self.emit(StatusText("Guided: target inside a zone: nearest safe point",
                                 Severity.WARNING))
        self.yaw = yaw
        self.go_to(sx, sy, z)
        self._then = THEN_HOLD
        return True

    def guided_velocity(self, vx: float, vy: float, vz: float, yaw: YawTarget | None = None) -> bool:
        """Fly a velocity (ENU m/s; vz 0 keeps the altitude) until GUID_TIMEOUT passes
        without a new one."""
        if not self._guided_ok("Guided"):
            return False
        if not all(math.isfinite(v) and abs(v) <= LIMIT_V_MPS for v in (vx, vy, vz)):
            return self.refuse("Guided: velocity is not a number in range")
        m = self.m
        # a velocity into a safety zone brakes instead (what AC_Avoid does in GUIDED)
        U = math.hypot(vx, vy)
        if U > 0.1:
            d = U * U / 6.0 + U
            px, py = m.x + vx / U * d, m.y + vy / U * d
            if self.safe_point(px, py) != (px, py):
                self.hold_here()
                return self.refuse("Guided: velocity into an obstacle zone: stopping")
        self.no_path = False
        self.yaw = yaw
        self.target = FlyVelocity(vx, vy, vz, self.home[2] + GUIDED_MIN_ALT_M)
        self._velocity_until = m.t + self.cfg.guided_timeout_s
        self._then = THEN_HOLD
        return True

    def guided_yaw(self, yaw: YawTarget) -> bool:
        """A yaw target alone (CONDITION_YAW as a command, or a SET_POSITION_TARGET with
        only yaw given): the position target stays."""
        if not self.armed or self.landed:
            return self.refuse("Yaw: only when flying")
        self.yaw = yaw
        return True

    def set_speed(self, speed_mps: float) -> bool:
        if not (math.isfinite(speed_mps) and speed_mps > 0):
            return False
        self.speed_override = min(speed_mps, self.cfg.speed_max_mps)
        return True

    def set_mission(self, items) -> None:
        """Replace the mission. Flying in AUTO, a new mission starts from its first item;
        an empty one (MISSION_COUNT 0, as ArduCopter) lets the item in flight finish,
        then the vehicle holds."""
        flying = self.flying_auto()
        self.seq.set_items(items)
        if flying and self.seq.items:
            self.no_path = False
            self.seq.start(self, 0, restart=True)
        elif flying and self.seq.cmd is not None:
            self.emit(StatusText("Auto mission changed but failed to restart command", Severity.CRITICAL))

    def set_current(self, index: int) -> bool:
        """Make item `index` current (MISSION_SET_CURRENT, DO_SET_MISSION_CURRENT); flying
        in AUTO, fly to it now, otherwise AUTO starts there."""
        if not 0 <= index < len(self.seq.items):
            return False
        if self.flying_auto():
            self.no_path = False
            self.rtl = None
            self.seq.start(self, index)
        else:
            self.seq.index = index
            self.seq.prev_wp = None
            self.seq.completed = False
        return True

    def set_home(self, x: float, y: float, z: float) -> bool:
        if not all(math.isfinite(v) for v in (x, y, z)) or abs(x) > LIMIT_XY_M or abs(y) > LIMIT_XY_M:
            return self.refuse("Set home: location out of range")
        self.home = (x, y, z)
        self.home_locked = True
        self.emit(HomeChanged(x, y, z))
        return True

    def set_home_here(self) -> bool:
        if not self.pos_ok:
            return self.refuse("Set home: no position")
        m = self.m
        return self.set_home(m.x, m.y, m.z)

    def set_rally(self, points) -> None:
        self.rally = list(points)

    def set_fence_geometry(self, exclusion, inclusion) -> None:
        self.fence.set_geometry(exclusion, inclusion)

    def fence_enable(self, value: int) -> bool:
        """DO_FENCE_ENABLE: 1 enable, 0 disable, 2 disable the floor (uqh has none)."""
        f = self.fence
        if value == 1:
            if not f.present():
                return self.refuse("Fence: none selected to enable")
            f.enabled = True
            self.emit(StatusText("Fence enabled", Severity.INFO))
        elif value == 0:
            f.enabled = False
            f.breaches = 0
            self.emit(StatusText("Fence disabled", Severity.INFO))
        elif value != 2:
            return self.refuse(f"Fence: enable value {value} unknown")
        return True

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

    # -- mode entries (MODES) ---------------------------------------------------------------
    def _enter_hold(self):
        m = self.m
        if self.landed:
            self.target = IDLE
            return
        self.hold_at(m.x, m.y, m.z)

    def _enter_brake(self):
        self._enter_hold()

    def _enter_auto(self):
        self.no_path = False
        if self.landed or self.seq.completed:
            self.seq.start(self, 0, restart=True)
        else:
            self.seq.start(self, self.seq.index)       # resume the item it was flying

    def _enter_land(self):
        tgt = self.target
        m = self.m
        floor = -0.5 if m.pos_valid else DR_LAND_FLOOR_M
        if self.landed:
            self.target = IDLE
            return
        if isinstance(tgt, HoldAt):
            self.land_at(tgt.x_m, tgt.y_m, floor)
        else:
            self.land_at(m.x, m.y, floor)

    def _enter_rtl(self):
        if self.landed:
            self.target = IDLE
            return
        self.rtl_start()

    # -- RTL (ArduCopter's ModeRTL: climb, return, loiter, land) -------------------------------
    def rtl_target(self):
        """Home, or the nearest rally point (AP_Rally::calc_best_rally_or_home_location)."""
        m = self.m
        hx, hy, _ = self.home
        best = None
        for r in self.rally:
            d = math.hypot(r.x - m.x, r.y - m.y)
            if best is None or d < best[0]:
                best = (d, r.x, r.y)
        if best is not None:
            lim = self.cfg.rally_limit_m
            if lim > 0 and best[0] > lim:
                best = None
            elif self.cfg.rally_incl_home and math.hypot(hx - m.x, hy - m.y) <= best[0]:
                best = None
        return (best[1], best[2]) if best is not None else (hx, hy)

    def rtl_return_alt(self, tx: float, ty: float) -> float:
        """ModeRTL::compute_return_target: RTL_ALT or higher by RTL_CLIMB_MIN, lowered by
        the cone near the target, below the fence's ceiling, never descending (ENU z)."""
        c = self.cfg
        m = self.m
        hz = self.home[2]
        cur = m.z - hz
        alt = max(c.rtl_alt_m, cur + max(0.0, c.rtl_climb_min_m))
        if c.rtl_cone_slope >= 0.5:
            alt = min(alt, max(math.hypot(tx - m.x, ty - m.y) * c.rtl_cone_slope, cur + 2.5))
        f = self.fence
        if f.enabled_fences() & FENCE_ALT_MAX:
            alt = min(alt, f.cfg.alt_max_m - f.cfg.margin_m)
        alt = max(alt, cur)
        return alt + hz

    def rtl_start(self) -> None:
        m = self.m
        tx, ty = self.rtl_target()
        z = self.rtl_return_alt(tx, ty)
        self.rtl = {"stage": "climb", "x": tx, "y": ty, "z": z, "until": None}
        self._then = None
        self.cruise_alt_m = z
        # stop and climb where RTL began (ArduCopter climbs at its stopping point; coming
        # back to where it was keeps it inside a fence it was about to leave), then return
        self.hold_at(m.x, m.y, z)

    def _rtl_return(self) -> None:
        r = self.rtl
        r["stage"] = "return"
        if not self.go_to(r["x"], r["y"], r["z"]):
            self._rtl_loiter()

    def _rtl_loiter(self) -> None:
        r = self.rtl
        r["stage"] = "loiter"
        r["until"] = self.t + self.cfg.rtl_loiter_s
        self.hold_at(self.leg_end[0], self.leg_end[1], r["z"])

    def _rtl_update(self, done: bool) -> None:
        r = self.rtl
        st = r["stage"]
        if st == "climb" and done and math.hypot(self.m.vx, self.m.vy) < 1.0:
            self._rtl_return()
        elif st == "return" and done:
            self._rtl_loiter()
        elif st == "loiter" and self.t >= r["until"]:
            final = self.cfg.rtl_alt_final_m
            if final > 0:
                r["stage"] = "final"
                self.hold_at(self.leg_end[0], self.leg_end[1], self.home[2] + final)
            else:
                r["stage"] = "land"
                self.land_at(*self.leg_end)

    def rtl_done(self) -> bool:
        r = self.rtl
        return r is None or (r["stage"] == "final" and self.target_done) or \
            (r["stage"] == "land" and self.landed)

    # -- primitives (the sequencer and the modes use these) ------------------------------------
    def emit(self, ev) -> None:
        self.events.append(ev)

    def flying_auto(self) -> bool:
        return self.mode is Mode.AUTO and self.armed and not self.landed

    def mission_ended(self) -> None:
        """AUTO past the last item: hold where it is (ModeAuto::exit_mission), or disarm
        when on the ground."""
        if not self.landed:
            self.hold_here()
        elif self.armed:
            self.disarm(force=True)

    def take_off(self, z_m: float) -> None:
        m = self.m
        self.landed = False
        self.target = TakeOff(m.x, m.y, z_m)

    def fly_leg(self, start_xy, end_xy, z_m, radius_m, stop_at_end=True, next_xy=None,
                next_speed_mps=math.nan, next_z_m=math.nan) -> None:
        if start_xy is None:
            self._leg_from_here(end_xy[0], end_xy[1], z_m, radius_m, stop_at_end, next_xy, next_speed_mps,
                                next_z_m)
            return
        x0, y0 = start_xy
        self.target = FlyLeg(x0, y0, end_xy[0], end_xy[1], z_m, radius_m, stop_at_end, next_xy, next_speed_mps,
                             next_z_m)

    def _leg_from_here(self, x, y, z_m, radius_m=math.nan, stop_at_end=True, next_xy=None,
                       next_speed_mps=math.nan, next_z_m=math.nan) -> None:
        """A leg from where the vehicle is. Moving fast away from it (more than 60 deg
        off), the vehicle first brakes to a stop (ArduCopter starts its legs from the
        stopping point): turning back at speed on the leg would swing wide."""
        m = self.m
        U = math.hypot(m.vx, m.vy)
        dx, dy = x - m.x, y - m.y
        d = math.hypot(dx, dy)
        if U > 2.0 and d > 1e-6 and (m.vx * dx + m.vy * dy) < 0.5 * U * d:
            brake = FlyVelocity(0.0, 0.0, 0.0, self.home[2] + GUIDED_MIN_ALT_M)
            self.target = brake
            self._brake = (brake, (x, y, z_m, radius_m, stop_at_end, next_xy, next_speed_mps, next_z_m))
            return
        self.target = FlyLeg(m.x, m.y, x, y, z_m, radius_m, stop_at_end, next_xy, next_speed_mps, next_z_m)

    def go_to(self, x: float, y: float, z_m: float) -> bool:
        """Fly a leg from here to (x, y) (its nearest safe point when inside a zone) and
        return True, or, when already within goto_hold_m of it, hold there and False."""
        m = self.m
        self.cruise_alt_m = z_m
        x, y = self.safe_point(x, y)
        if math.hypot(x - m.x, y - m.y) < self.cfg.goto_hold_m:
            self.leg_end = (x, y)
            self.hold_at(x, y, z_m)
            return False
        self._leg_from_here(x, y, z_m)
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
        self._dr_landed_z = None
        if floor_m == DR_LAND_FLOOR_M and m is not None:
            hz = self.home[2]
            self._dr_landed_z = hz - max(DR_LANDED_BELOW_M, DR_LANDED_PER_M * (m.z - hz))
        self.target = LandAt(x, y, floor_m)

    # -- telemetry ------------------------------------------------------------------------------
    def status(self) -> NavStatus:
        tgt = self.target
        if not self.armed or self.landed:
            ls = LandedState.ON_GROUND
        elif isinstance(tgt, TakeOff):
            ls = LandedState.TAKEOFF
        elif isinstance(tgt, LandAt):
            ls = LandedState.LANDING
        else:
            ls = LandedState.IN_AIR
        fs = self.failsafes
        f = fs.fence
        return NavStatus(self.mode, self.armed, self.landed, ls, self.home, self.seq.index,
                         len(self.seq.items), self.seq.active, self.speed_mps, self.no_path, tgt,
                         fence_present=bool(f.present()), fence_enabled=bool(f.enabled_fences()),
                         fence_breached=bool(f.breaches), fence_breaches=f.breaches,
                         failsafe_gcs=fs.gcs_active, failsafe_battery=fs.batt_level,
                         failsafe_ekf=fs.ekf_active, pos_valid=self.pos_ok,
                         prearm_ok=self.armed or not self.prearm_failures(), yaw=self.yaw)

