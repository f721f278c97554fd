"""The navigator: commands, modes and the mission in; the current NavTarget (and the
nose's YawTarget) out (docs/architecture.md). Stepped with each measurement and the
guidance status of the previous step; commands are method calls returning whether they
were accepted, with the reason of a refusal told as a StatusText event. Events queue in
`events`; `snapshot()` is the public status of the last step.

The navigator keeps arming, home, the mode switch, the supervision of the target flown
(done, landed, touched down, braking, GUIDED velocity timeout), auto-disarm and the
failsafe actions (the checks are failsafe.py's). What each mode flies is its object in
modes/ (AUTO's mission commands in modes/auto.py, the items' order in sequencer.py),
working on the NavContext (context.py): the target and its primitives.

ArduCopter is the reference for what each mode does (docs/contract.md §4).
"""
from __future__ import annotations

import math
from functools import partial
from dataclasses import dataclass

from ..common.events import ArmedChanged, HomeChanged, Landed, ModeChanged, Severity, StatusText
from ..common.messages import FlyLeg, FlyVelocity, HoldAt, LandAt, MotorsIdle, MotorsOff, NavStatus, TakeOff
from ..guidance.pilot import PilotConfig
from ..common.modes import Mode
from .context import DR_LAND_FLOOR_M, After, NavContext
from .failsafe import FailsafeConfig, Failsafes, FenceConfig
from .failsafe_response import FailsafeResponse
from .land_detector import AutoDisarm, TouchdownDetector
from .modes import MODES, guided
from .modes import auto
from .modes.auto import NAV_COMMANDS
from .prearm import prearm_failures
from .sequencer import MissionSequencer
from .snapshot import NavSnapshot, snapshot_of, status_of

OFF = MotorsOff()
IDLE = MotorsIdle()
_AIR_TARGETS = (FlyLeg, HoldAt, FlyVelocity)   # targets flown in the air: a touch-down there is watched
LIMIT_XY_M = guided.LIMIT_XY_M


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
    arming_checks: int = 1        # ARMING_CHECK bitmask (1: all; prearm.py)
    guided_timeout_s: float = 3.0  # GUID_TIMEOUT: a velocity target without update stops
    rally_limit_m: float = 300.0  # RALLY_LIMIT_KM (0: any distance)
    rally_incl_home: bool = True  # RALLY_INCL_HOME
    circle_rate_dps: float = 20.0  # CIRCLE_RATE: LOITER_TURNS speed on its circle
    circle_radius_m: float = 10.0  # CIRCLE_RADIUS: LOITER_TURNS without a radius


class Navigator:
    def __init__(self, cfg: NavConfig | None = None, safe_point=None):
        self.cfg = cfg or NavConfig()
        self.mode = Mode.STABILIZE
        self.armed = False
        self.landed = True
        self.home = (0.0, 0.0, 0.0)      # ENU where armed (at the first fix before that)
        self.home_locked = False         # set by DO_SET_HOME: arming keeps it
        self.no_path = False
        self.events: list = []
        self.seq = MissionSequencer(NAV_COMMANDS)
        self.touchdown = TouchdownDetector()   # touching down outside a landing
        self.failsafes = Failsafes()
        self.battery = None              # common.messages.BatteryState (None: not measured)
        self.ctrl = None                 # common.messages.ControlStatus of the last step (crash check)
        self.rally: list = []            # common.mission.RallyPoint
        self.auto_disarm = AutoDisarm()  # armed, landed and idle for DISARM_DELAY
        self._snap = None                # the snapshot of the last step, once built
        self._response = FailsafeResponse(self)
        c = self.ctx = NavContext(self, safe_point or (lambda x, y, reach_from=None: (x, y)))   # what the modes get
        c.target = OFF
        # the commands the modes and the context carry out, as the navigator's (the endpoint
        # calls these): the nose, speed, GUIDED targets (modes/guided.py), the mission (modes/auto.py)
        self.set_roi, self.clear_yaw, self.condition_yaw = c.set_roi, c.clear_yaw, c.condition_yaw
        self.yaw_reached, self.yaw_rate, self.hold_here, self.set_speed = (c.yaw_reached, c.yaw_rate, c.hold_here,
                                                                           c.set_speed)
        self.refuse, self.set_pilot = c.refuse, c.set_pilot          # (PilotInput: the sticks changed)
        self.guided_position = self.goto = partial(guided.fly_to, c)   # (x, y, z ENU[, yaw]) -> accepted
        self.guided_velocity = partial(guided.fly_velocity, c)         # (vx, vy, vz[, yaw])
        self.guided_yaw = partial(guided.set_yaw, c)                   # (YawTarget)
        self.set_mission = partial(auto.replace_mission, c)            # (items)
        self.set_current = partial(auto.make_current, c)               # (index) -> accepted

    def configure(self, cfg: NavConfig, fs: FailsafeConfig | None = None, fence: FenceConfig | None = None,
                  pilot: PilotConfig | None = None) -> None:
        self.cfg = cfg
        self.ctx.pilot_cfg = pilot or self.ctx.pilot_cfg
        if fs is not None:
            self.failsafes.configure(fs, fence or self.failsafes.fence.cfg)

    # -- state the others read ----------------------------------------------------------------
    @property
    def mode(self) -> Mode:
        return self._mode

    @mode.setter
    def mode(self, mode: Mode) -> None:
        self._mode = mode
        self._active = MODES[mode]       # (looked up once: an enum's hash costs ~80 ns)

    @property
    def m(self):
        return self.ctx.m

    @m.setter
    def m(self, m) -> None:
        self.ctx.m = m

    @property
    def target(self):
        return self.ctx.target

    @target.setter
    def target(self, tgt) -> None:
        self.ctx.target = tgt

    @property
    def yaw(self):
        return self.ctx.yaw

    @property
    def fence(self):
        return self.failsafes.fence

    @property
    def speed_mps(self) -> float:
        return self.ctx.speed_mps

    @property
    def mission(self):
        return self.seq.items

    @property
    def pos_ok(self) -> bool:
        m = self.ctx.m
        return m is not None and m.pos_valid and self.failsafes.position_ok

    # -- the step ---------------------------------------------------------------------------
    def step(self, m, g):
        """After measurement m, with the guidance status g of the previous step."""
        c = self.ctx
        if c.t is None:
            self.home = (m.x, m.y, m.z)   # at the first fix, again when armed (ArduPilot)
        c.t = m.t
        c.m = m
        self._snap = None
        if not self.armed:
            self.landed = True
            c.target = OFF
            self._response.carry_out(self._check_failsafes())   # disarmed: breaches, GCS loss reported
            return OFF
        done = self._supervise(c, m, g)
        if done is None:
            return c.target                # no path: LOITER now
        c.target_done = done
        self._active.on_active(c, done)
        if (self.landed or self.auto_disarm.active) and self.auto_disarm.due(
                c.t, self.armed and self.landed and isinstance(c.target, MotorsIdle), self.cfg.disarm_delay_s):
            self.emit(StatusText("Auto disarmed", Severity.INFO))
            self.disarm(force=True)
        acts = self.failsafes.check(c.t, m, self.armed, self.landed, self._mode, c.target, self.home,  # (no hop)
                                    self.battery, self.ctrl)
        if acts:
            self._response.carry_out(acts)
        if not self.armed:
            c.target = OFF
        return c.target

    def _supervise(self, c: NavContext, m, g):
        """Whether the target flown completed on this step (None: no path, now LOITER);
        braking before a leg, landing, touching down and the velocity timeout here."""
        tgt = c.target
        done = False
        b = c.brake
        if b is not None:
            if tgt is not b[0]:
                c.brake = None                     # the target changed meanwhile
            elif math.hypot(m.vx, m.vy) < 1.0:    # stopped: now the leg
                c.brake = None
                c.target = tgt = FlyLeg(m.x, m.y, *b[1])
        if c.brake is not None:
            pass                                   # braking before a leg: nothing is done yet
        elif isinstance(tgt, FlyLeg):
            if g.done is tgt:
                done = True
                c.leg_end = g.end_xy
            elif g.no_path and not self.no_path:
                self._on_no_path()
                return None
        elif isinstance(tgt, TakeOff):
            if m.z > 0.3:
                self.landed = False
            done = m.z >= tgt.z_m - 0.5
        elif isinstance(tgt, HoldAt):
            done = not math.isnan(tgt.z_m) and abs(m.z - tgt.z_m) < 0.2    # (its climb is smooth to the end)
        elif isinstance(tgt, LandAt):
            self._landing(c, m, tgt)
        elif isinstance(tgt, FlyVelocity):
            if c.velocity_until is not None and m.t > c.velocity_until:
                c.velocity_until = None
                c.hold_here()            # GUID_TIMEOUT: no new velocity, stop
        if isinstance(tgt, _AIR_TARGETS) and m.pos_valid and not self.landed:
            td = self.touchdown      # (update's first test, where it has nothing to reset, without a call)
            if not (td.since is None and (g.z_target_m > td.SETPOINT_M or m.z > td.CLEAR_M)) and \
                    td.update(m, g.z_target_m):
                self._touched_down()
                done = False
        return done

    def _landing(self, c: NavContext, m, tgt) -> None:
        if tgt.floor_m == DR_LAND_FLOOR_M and m.pos_valid:
            c.land_at(m.x, m.y)            # the position is back: land on it
        if not m.pos_valid and c.dr_landed_z is not None:
            touched = m.z < c.dr_landed_z
        else:
            touched = c.land.update(m)
        if touched:
            self.landed = True
            self.armed = False
            c.rtl = None
            self.emit(Landed())

    def _touched_down(self) -> None:
        """On the ground without landing (a target at or below the ground): what
        ArduCopter does when land_complete comes in a flying mode — the motors to ground
        idle (make_safe_ground_handling), the mission not advanced, landed state
        ON_GROUND, and the auto-disarm after DISARM_DELAY (auto_disarm_check). RTL or
        AUTO from there stay on the ground (a new take-off is needed)."""
        self.landed = True
        c = self.ctx
        c.rtl = None
        self.seq.stop()
        c.target = IDLE
        c.after = After.NOTHING
        self.touchdown.reset()
        d = self.cfg.disarm_delay_s
        self.emit(Landed())
        self.emit(StatusText(f"Touched down in {self.mode.value}: motors idle" +
                             (f", disarming in {d:g} s" if d > 0 else ""), Severity.WARNING))

    def _on_no_path(self) -> None:
        self.no_path = True
        self.seq.stop()
        self.ctx.rtl = None
        self.mode = Mode.LOITER
        self.emit(ModeChanged(Mode.LOITER))
        self.ctx.hold_here()

    # -- failsafes -----------------------------------------------------------------------------
    def _check_failsafes(self):
        c = self.ctx
        return self.failsafes.check(c.t, c.m, self.armed, self.landed, self._mode, c.target, self.home,
                                    self.battery, self.ctrl)

    def gcs_heartbeat(self, t_s: float | None = None) -> None:
        """A HEARTBEAT from the ground station (SYSID_MYGCS) arrived (sim time; None: now)."""
        t = self.ctx.t if t_s is None else t_s
        self.failsafes.gcs_heartbeat(0.0 if t is None else t)   # before the first step: sim time 0

    # -- commands (True: accepted) -------------------------------------------------------------
    def emit(self, ev) -> None:
        self.events.append(ev)

    def prearm_failures(self) -> list[str]:
        """ArduCopter's pre-arm checks that uqh has: the reasons, "PreArm: ..." (empty:
        armable)."""
        return prearm_failures(self.ctx.m, self.pos_ok, self.fence, self.home, self.home_locked, self.battery,
                               self.failsafes.cfg, self.cfg.arming_checks)

    def run_prearm_checks(self) -> bool:
        """MAV_CMD_RUN_PREARM_CHECKS: every failing check as a STATUSTEXT."""
        fails = self.prearm_failures()
        for text in fails:
            self.emit(StatusText(text, Severity.CRITICAL))
        return not fails

    def arm(self) -> bool:
        if self.armed:
            return True
        m = self.ctx.m
        if m is None:
            return self.refuse("Arm: waiting for sensor data")
        why = self._active.arm_check(self.ctx) if self._active.allows_arming else "Arm: Mode not armable"
        if why:
            return self.refuse(why)
        fails = self.prearm_failures()
        if fails:
            return self.refuse(fails[0])
        self.armed = True
        if not self.home_locked:
            self.home = (m.x, m.y, m.z)
        self.ctx.target = IDLE
        self.no_path = False
        self.ctx.rtl = None
        self.auto_disarm.since = None
        self.failsafes.batt_level = 0
        self.emit(ArmedChanged(True))
        if self.mode is Mode.AUTO:
            self.seq.start(self.ctx, 0, restart=True)
        return True

    def disarm(self, force: bool = False) -> bool:
        if not self.armed:
            return True
        if not self.landed and not force:
            return self.refuse("Disarm: vehicle is flying (force to disarm)")
        self.armed = False
        self.ctx.target = OFF
        self.seq.stop()
        self.ctx.rtl = None
        self.emit(ArmedChanged(False))
        return True

    def set_mode(self, mode: Mode, resume: bool = True) -> bool:
        """Change the flight mode (ArduCopter: entering the mode it is in does nothing)."""
        if mode not in MODES:
            return False
        c = self.ctx
        if mode is self.mode and c.m is not None:
            return True
        new, old = MODES[mode], self._active
        if c.m is not None and new.requires_position and not self.pos_ok and self.armed:
            return self.refuse(f"Mode change to {mode.value} failed: requires position")
        if mode is Mode.AUTO and not self.seq.items and c.m is not None:
            return self.refuse("Mode change to AUTO failed: no mission")
        self.mode = mode
        if old is not new:
            old.on_inactive(c)
        c.enter_mode()
        if c.m is None:
            return True
        if self.armed and (mode is not Mode.AUTO or resume):   # (not resume: the caller starts the mission)
            new.on_activation(c)
        self.emit(ModeChanged(mode))
        return True

    def takeoff(self, alt_m: float) -> bool:
        if not self.armed or self.mode not in (Mode.GUIDED, Mode.AUTO):
            return self.refuse("Takeoff: arm first, in GUIDED" if not self.armed else
                               f"Takeoff: not in mode {self.mode.value}")
        if not math.isfinite(alt_m) or alt_m <= 0 or alt_m > 10000:
            return self.refuse(f"Takeoff: altitude {alt_m} refused")
        self.seq.stop()
        self.ctx.take_off(alt_m)
        self.ctx.after = After.HOLD
        return True

    def start_mission(self) -> bool:
        if not self.armed or not self.seq.items:
            return self.refuse("Mission start: no mission" if not self.seq.items else
                               "Mission start: arm first")
        if self.mode is not Mode.AUTO and not self.set_mode(Mode.AUTO, resume=False):
            return False
        self.no_path = False
        self.seq.start(self.ctx, 0 if self.landed else self.seq.index, restart=self.landed)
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
        m = self.ctx.m
        return self.set_home(m.x, m.y, m.z)

    def set_rally(self, points) -> None:
        self.rally = list(points)

    def set_fence_geometry(self, exclusion, inclusion) -> None:
        self.fence.set_geometry(exclusion, inclusion)

    def fence_enable(self, value: int) -> bool:
        """DO_FENCE_ENABLE: 1 enable, 0 disable, 2 disable the floor (uqh has none)."""
        return self.fence.enable_command(value, self.events.append)

    # -- status ---------------------------------------------------------------------------------
    def snapshot(self) -> NavSnapshot:
        """The public status of the last step (built once per step, when first asked)."""
        if self._snap is None:
            self._snap = snapshot_of(self)
        return self._snap

    def status(self) -> NavStatus:
        """Telemetry's view (with the pre-arm checks, evaluated now)."""
        return status_of(self)
