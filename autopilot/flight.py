"""The flight stack, composed (docs/architecture.md): one `step(measurement)` per
exchange step, returning four PWM commands (0..1 of uc_max).

    navigation (modes, mission sequencer, land detector, failsafes)  --NavTarget-->
    guidance (leg follower: the paper's law + EKF, detours from avoidance)  --Setpoint-->
    safety layer (avoidance/safety.py: the horizontal velocity demand limited so that
                  the vehicle can stop before AVOID_MARGIN)  --Setpoint-->
    control (velocity, height PID, fuzzy-PD attitude, mixer)  --> PWM

This module only wires the stages together: it builds them, turns the parameter table
into their typed configurations and pushes those in after every change, and collects
their typed events (`take_events`); and it publishes one frozen `FlightStatus` per step
(`status()`) with the navigator's public commands (`commands`, a `NavCommands`): what
the endpoint reads and calls, nothing else (tests/test_architecture.py holds it).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from .avoidance.obstacle_db import ObstacleDbConfig, SensedConfig, SensedObstacles, carry_sides
from .avoidance.planner import DetourPlanner, PlannerConfig
from .avoidance.safety import Behaviour, SafetyConfig, SafetyLayer
from .avoidance.zones import SafetyZones
from .control.airframe import Airframe
from .control.controller import ControlConfig, Controller, FuzzyRange
from .estimation.ekf import CrossTrackEKF
from .guidance.follower import FollowerConfig, LegFollower
from .guidance.laws import make_law
from .common.events import SensedReplan
from .common.messages import ATTITUDE, COURSE, MOTORS_RUN, VELOCITY, BatteryState, ControlStatus, GuidanceStatus, \
    ImuSample, Measurement, NavStatus, Setpoint
from .guidance.pilot import PilotConfig
from .guidance.stage import Guidance, GuidanceConfig
from .mavlink.modes import MODE_OF
from .estimation.dead_reckoning import DeadReckoning
from .navigation.failsafe import FailsafeConfig, FenceConfig
from .navigation.navigator import NavConfig, Navigator
from .navigation.snapshot import NavSnapshot, snapshot_of
from .params import Params
from .radio import N_CHANNELS, Radio, RadioConfig


# with sensed obstacles: a course demand this far off the motion (cos 45 deg) above this
# speed is flown as a velocity (FlightStack._range_limit)
TURN_COS = math.cos(math.radians(45.0))
TURN_MIN_MPS = 2.0


@dataclass(frozen=True, slots=True)
class FlightStatus:
    """The flight stack's public status (docs/architecture.md): built when first read
    after a step or a command, and kept until the next one, so that every message of a
    step reads the same state. Guidance's, control's and the setpoint are copies.
    Telemetry's NavStatus (with the pre-arm checks, ~10 us more) is FlightStack.nav_status()."""
    nav: NavSnapshot            # mode, sub-state, target, leg, mission index, home, failsafe flags
    meas: Measurement | None    # what navigation flies on (dead-reckoned while the position is lost)
    mission_completed: bool     # flown past the last item
    takeoff_alt_m: float        # TKOFF_ALT, for a take-off without an altitude
    guidance: GuidanceStatus    # leg, cross-track estimates (Eq. 5), height target, detour state
    setpoint: Setpoint          # what control flies
    control: ControlStatus      # attitude targets, thrust, PWM
    pwm: tuple                  # the four motor commands, 0..1 of uc_max
    has_obstacles: bool         # exclusion zones loaded (avoidance present)
    avoiding: bool              # a detour around them flown now
    safety_acting: bool         # the safety layer limited the demand within the last second
    battery: BatteryState | None  # the simulator's battery measurement, if it sends one
    imu: ImuSample | None       # the simulator's IMU sample, if it sends one
    proximity: object = None    # the last proximity scan (common.messages.ProximityScan), if any
    oa_db: object = None        # the obstacle database's live points (common.messages.OaDbItems), if sensing

    @property
    def armed(self) -> bool:
        return self.nav.armed

    @property
    def landed(self) -> bool:
        return self.nav.landed


def _copy(obj):
    """A copy of a status object with __slots__ (the stages update theirs in place)."""
    c = object.__new__(type(obj))
    for name in type(obj).__slots__:
        setattr(c, name, getattr(obj, name))
    return c


# the navigator's public commands, as the endpoint may call them (NavCommands)
NAV_COMMANDS = ("refuse", "gcs_heartbeat", "arm", "disarm", "set_mode", "takeoff", "start_mission", "set_speed",
                "guided_position", "guided_velocity", "guided_yaw", "hold_here", "set_current", "set_home",
                "set_home_here", "run_prearm_checks", "fence_enable", "clear_yaw", "set_roi", "condition_yaw")


def _nav_command(name):
    def command(self, *args, **kw):
        try:
            return getattr(self._stack.nav, name)(*args, **kw)
        finally:
            self._stack.changed()       # the next status() shows what the command did
    command.__name__ = command.__qualname__ = name
    command.__doc__ = f"Navigator.{name}"
    return command


class NavCommands:
    """The navigator's public commands (NAV_COMMANDS) and nothing else: each call
    refreshes the published status."""

    __slots__ = ("_stack",)

    def __init__(self, stack):
        self._stack = stack

    def reset_jumps(self) -> None:
        """DO_SET_MISSION_CURRENT's param2 1: every DO_JUMP counter back to its start."""
        self._stack.nav.seq.jumps = {}
        self._stack.changed()


for _name in NAV_COMMANDS:
    setattr(NavCommands, _name, _nav_command(_name))


# -- the parameter table (ArduCopter's units) -> the stages' typed configurations, in SI --------
def planner_config(p: Params) -> PlannerConfig:
    """The detour planner's block (AVD_*; WPNAV_SPEED cm/s, ANGLE_MAX centidegrees)."""
    return PlannerConfig(p["AVD_HORIZON"], p["AVD_REJOIN"], p["AVD_CUT"], p["WPNAV_SPEED"] / 100.0,
                         p["ANGLE_MAX"] / 100.0)


def pilot_config(p: Params) -> PilotConfig:
    """The pilot modes' block of the table (ArduCopter's units) in SI."""
    angle_max = math.radians(p["ANGLE_MAX"] / 100.0)
    loit = math.radians(p["LOIT_ANG_MAX"]) if p["LOIT_ANG_MAX"] > 0 else angle_max * 2.0 / 3.0
    return PilotConfig(
        angle_max_rad=angle_max, yaw_rate_radps=math.radians(p["PILOT_Y_RATE"]), thr_dz=p["THR_DZ"] / 1000.0,
        speed_up_mps=p["PILOT_SPEED_UP"] / 100.0, speed_dn_mps=p["PILOT_SPEED_DN"] / 100.0,
        accel_z_mps2=p["PILOT_ACCEL_Z"] / 100.0, loit_speed_mps=p["LOIT_SPEED"] / 100.0,
        loit_angle_rad=min(loit, angle_max), brk_accel_mps2=p["LOIT_BRK_ACCEL"] / 100.0,
        brk_jerk_mps3=p["LOIT_BRK_JERK"] / 100.0, brk_delay_s=p["LOIT_BRK_DELAY"],
        brake_gain=0.5 * p["VEL_KP"], pos_kp=p["POS_KP"],
        phld_rate_radps=math.radians(p["PHLD_BRAKE_RATE"]),
        phld_angle_rad=math.radians(p["PHLD_BRAKE_ANGLE"] / 100.0))


def radio_config(p: Params) -> RadioConfig:
    """RCn_*, RCMAP_*, RC_OVERRIDE_TIME and the mode switch (FLTMODE_CH, FLTMODE1..6
    as the core's modes; a number uqh has no mode for switches nothing)."""

    def per_channel(suffix, default):
        return tuple(p.get(f"RC{i}_{suffix}", default) for i in range(1, N_CHANNELS + 1))
    return RadioConfig(
        mins=per_channel("MIN", 1100), maxs=per_channel("MAX", 1900), trims=per_channel("TRIM", 1500),
        dzs=per_channel("DZ", 0), reversed=tuple(bool(v) for v in per_channel("REVERSED", 0)),
        rcmap=(p["RCMAP_ROLL"], p["RCMAP_PITCH"], p["RCMAP_THROTTLE"], p["RCMAP_YAW"]),
        override_time_s=p["RC_OVERRIDE_TIME"], fltmode_ch=p["FLTMODE_CH"],
        fltmodes=tuple(MODE_OF.get(p[f"FLTMODE{i}"]) for i in range(1, 7)))


def nav_configs(p: Params, nav_cfg: NavConfig, angle_max_deg: float) -> tuple:
    """The navigation block of the table (failsafes, fences, RTL, rally; ArduCopter
    units) -> the navigator's configurations, in SI: (NavConfig, FailsafeConfig,
    FenceConfig), nav_cfg with the RTL, rally and arming fields replaced."""
    # the stopping distance of the fence check: braking at the tilt limit (most of it)
    brake = 0.85 * 9.81 * math.tan(math.radians(angle_max_deg))
    return (dataclasses.replace(
        nav_cfg, rtl_alt_final_m=p["RTL_ALT_FINAL"] / 100.0, rtl_climb_min_m=p["RTL_CLIMB_MIN"] / 100.0,
        rtl_speed_mps=p["RTL_SPEED"] / 100.0, rtl_loiter_s=p["RTL_LOIT_TIME"] / 1000.0,
        rtl_cone_slope=p["RTL_CONE_SLOPE"], disarm_delay_s=float(p["DISARM_DELAY"]),
        guided_timeout_s=p["GUID_TIMEOUT"], rally_limit_m=p["RALLY_LIMIT_KM"] * 1000.0,
        rally_incl_home=bool(p["RALLY_INCL_HOME"]), circle_rate_dps=p["CIRCLE_RATE"],
        circle_radius_m=p["CIRCLE_RADIUS"] / 100.0, arming_checks=int(p["ARMING_CHECK"])),
        FailsafeConfig(
            gcs_enable=p["FS_GCS_ENABLE"], gcs_timeout_s=p["FS_GCS_TIMEOUT"], options=p["FS_OPTIONS"],
            batt_capacity_mah=float(p["BATT_CAPACITY"]), batt_low_volt=p["BATT_LOW_VOLT"],
            batt_low_mah=float(p["BATT_LOW_MAH"]), batt_crt_volt=p["BATT_CRT_VOLT"],
            batt_crt_mah=float(p["BATT_CRT_MAH"]), batt_low_timer_s=float(p["BATT_LOW_TIMER"]),
            batt_low_act=p["BATT_FS_LOW_ACT"], batt_crt_act=p["BATT_FS_CRT_ACT"],
            ekf_action=p["FS_EKF_ACTION"], ekf_thresh=p["FS_EKF_THRESH"],
            crash_check=bool(p["FS_CRASH_CHECK"]), thr_enable=p["FS_THR_ENABLE"]),
        FenceConfig(
            enable=bool(p["FENCE_ENABLE"]), types=p["FENCE_TYPE"], action=p["FENCE_ACTION"],
            alt_max_m=p["FENCE_ALT_MAX"], radius_m=p["FENCE_RADIUS"], margin_m=p["FENCE_MARGIN"],
            brake_accel_mps2=brake))


class FlightStack:
    def __init__(self, params: Params | None = None, obstacles=(), mission=()):
        self.p = params or Params()
        p = self.p
        self.ekf = CrossTrackEKF(p["EKF_Q_U"], p["EKF_Q_DPSI"], p["EKF_R_VEL"])
        self.follower = LegFollower(FollowerConfig(), make_law(p["GD_LAW"], 1, 1, 1, 1, 1, 1, 1), self.ekf)
        self.guidance = Guidance(GuidanceConfig(), self.follower)
        self.nav = Navigator(NavConfig(), safe_point=self.follower.safe_point)
        self.control = Controller()
        self.nav.ctrl = self.control.status   # the attitude targets the crash check compares with
        self.safety = SafetyLayer()
        self._sp_safe = Setpoint()   # the setpoint as limited (guidance's own is left alone)
        self.obstacles: list = []
        self.inclusion: list = []    # inclusion fence shapes (Polygon / Circle), ENU
        self.dr = DeadReckoning()    # flies on while the position stream is lost
        self.radio = Radio()         # RC input: the simulated transmitter and the overrides (radio.py)
        self._zones_key = None
        self._pver = -1
        # sensed obstacles (issue 16): off until a proximity scan arrives
        self.sensed = SensedObstacles()
        self._sensing = False
        self._sensed_in_safety = None
        self._sp_range = Setpoint()
        self._push_params()
        self.set_fence(obstacles)
        self.nav.set_mission(mission)
        self.battery = None          # common.messages.BatteryState, from the simulator
        self.imu = None              # common.messages.ImuSample, from the simulator
        self.t = None
        self.pwm = (0.0, 0.0, 0.0, 0.0)
        self._status = None          # the FlightStatus published, once built
        self._nav_status = None      # telemetry's NavStatus, once built
        self.commands = NavCommands(self)

    # -- the published status ----------------------------------------------------------------
    def changed(self) -> None:
        """A step or a command changed the state: the next status() is built afresh."""
        self._status = self._nav_status = None

    def nav_status(self) -> NavStatus:
        """Telemetry's NavStatus (the pre-arm checks evaluated), kept as status() is; apart
        from it because only the heartbeat and the system status need it."""
        ns = self._nav_status
        if ns is None:
            ns = self._nav_status = self.nav.status()
        return ns

    def status(self) -> FlightStatus:
        """The frozen status of now (built once per step or command, when first read)."""
        st = self._status
        if st is None:
            nav = self.nav
            st = self._status = FlightStatus(
                snapshot_of(nav), nav.m, nav.seq.completed, nav.cfg.takeoff_alt_m,
                _copy(self.guidance.status), _copy(self.guidance.sp), _copy(self.control.status), self.pwm,
                bool(self.obstacles), self.avoiding, self.safety_acting, self.battery, self.imu,
                self.sensed.scan, self.sensed.db.items(self.t) if self._sensing and self.t is not None else None)
        return st

    # -- configuration ---------------------------------------------------------------------
    def set_fence(self, obstacles, inclusion=None) -> None:
        """The fence, ENU: the exclusion zones (obstacles) that avoidance flies around,
        and the inclusion shapes (polygons, circles) the vehicle must stay in (None:
        keep the current ones). Navigation checks both for breaches (FENCE_*);
        avoidance keeps its routes FENCE_MARGIN inside the inclusion shapes."""
        self._status = self._nav_status = None
        if inclusion is not None:
            self.inclusion = list(inclusion)
        self.obstacles = list(obstacles)
        self.nav.set_fence_geometry(self.obstacles, self.inclusion)
        self.safety.set_obstacles(self.obstacles)   # the true outlines, not the zones
        self.sensed.db.set_known(self.obstacles)    # returns on a fence are the fence's
        self._sensed_in_safety = None
        self._zones_key = self._zones_params()
        margin, gap, fence_margin = self._zones_key
        zones = SafetyZones(self.obstacles, margin, gap, inclusion=self.inclusion, fence_margin_m=fence_margin) \
            if self.obstacles or self.inclusion else None
        self.follower.set_planner(DetourPlanner(zones, planner_config(self.p)) if zones else None)

    def _zones_params(self):
        """What the safety zones are built from (m): AVD_MARGIN, AVD_GAP, FENCE_MARGIN."""
        p = self.p
        return (p["AVD_MARGIN"], p["AVD_GAP"], p["FENCE_MARGIN"])

    def set_mission(self, items) -> None:
        self._status = self._nav_status = None
        self.nav.set_mission(items)

    def set_rally(self, points) -> None:
        """Rally points (common.mission.RallyPoint, ENU): RTL goes to the nearest."""
        self._status = self._nav_status = None
        self.nav.set_rally(points)

    @property
    def zones_margin_m(self) -> float:
        """The safety radius the zones are inflated by (AVD_MARGIN)."""
        return self._zones_key[0]

    def set_battery(self, state) -> None:
        """The simulator's battery measurement (BatteryState): for the battery
        failsafe and arming checks, and telemetry."""
        self._status = self._nav_status = None
        self.battery = state
        self.nav.battery = state

    def set_imu(self, sample) -> None:
        """The simulator's raw IMU and air data (ImuSample), for telemetry."""
        self._status = self._nav_status = None
        self.imu = sample

    def set_proximity(self, scan) -> None:
        """A proximity scan (common.messages.ProximityScan, OBSTACLE_DISTANCE from the
        simulator or any link), taken in at the next step; ignored with PRX1_TYPE 0."""
        if self.p["PRX1_TYPE"] == 0 or scan is None:
            return
        self._status = None
        self.sensed.add_scan(scan)
        self._sensing = True

    def _push_params(self) -> None:
        """The parameter table -> each stage's typed configuration."""
        p = self.p
        self._pver = p.version
        self.ekf.tune(p["EKF_Q_U"], p["EKF_Q_DPSI"], p["EKF_R_VEL"])
        law = make_law(p["GD_LAW"], p["GD_KC"], p["GD_T1"], p["GD_T2"], p["GD_T3"], p["GD_PROP_KC"],
                       p["GD_L1_DIST"], p["GD_L1_TAU"])
        self.follower.configure(FollowerConfig(
            ts_s=p["GD_TS"], radius_m=p["WPNAV_RADIUS"] / 100.0, accel_mps2=p["WPNAV_ACCEL"] / 100.0, vel_kp=p["VEL_KP"],
            avoid=bool(p["AVD_ENABLE"]), check_hz=p["AVD_RATE_HZ"], hyst_m=p["AVD_HYST"],
            horizon_m=p["AVD_HORIZON"], lat_kp=p["VEL_LAT_KP"], angle_max_deg=p["ANGLE_MAX"] / 100.0,
            cruise_mps=p["WPNAV_SPEED"] / 100.0, wp_cut=p["GD_WP_CUT"], zone_cut_m=p["AVD_CUT"],
            accel_ff=p["VEL_ACC_FF"], ff_lag_s=p["VEL_FF_LAG"]), law)
        if self.follower.planner is not None:
            self.follower.planner.configure(planner_config(self.p))
        pilot = pilot_config(p)
        self.guidance.configure(GuidanceConfig(
            rate_hz=p["GD_RATE_HZ"], climb_mps=p["TKOFF_SPEED"], land_mps=p["LAND_SPEED"] / 100.0,
            up_mps=p["WPNAV_SPEED_UP"] / 100.0, dn_mps=p["WPNAV_SPEED_DN"] / 100.0,
            accel_z_mps2=p["WPNAV_ACCEL_Z"] / 100.0,
            pos_kp=p["POS_KP"], accel_mps2=p["WPNAV_ACCEL"] / 100.0, pilot=pilot))
        self.radio.configure(radio_config(p))
        self.nav.configure(NavConfig(cruise_mps=p["WPNAV_SPEED"] / 100.0, takeoff_alt_m=p["TKOFF_ALT"],
                                     rtl_alt_m=p["RTL_ALT"] / 100.0), pilot=pilot)

        def fz(pre):
            return FuzzyRange(p[pre + "_KP_MIN"], p[pre + "_KP_MAX"], p[pre + "_KD_MIN"], p[pre + "_KD_MAX"],
                              p[pre + "_E_RNG"], p[pre + "_DE_RNG"])
        # the safety layer reacts within the velocity loop's time constant (1 / VEL_LAT_KP)
        # plus the attitude's response (~0.1 s); AVOID_ENABLE bit 0: the fences' outlines
        self.safety.configure(SafetyConfig(
            enable=bool(p["AVOID_ENABLE"] & 1), margin_m=p["AVOID_MARGIN"], behave=Behaviour(p["AVOID_BEHAVE"]),
            accel_mps2=p["AVOID_ACCEL_MAX"], reaction_s=1.0 / max(p["VEL_LAT_KP"], 0.5) + 0.3))
        self.control.configure(ControlConfig(
            yaw=fz("YAW"), pitch=fz("PIT"), roll=fz("ROL"), hgt_kp=p["HGT_KP"], hgt_ki=p["HGT_KI"],
            hgt_kd=p["HGT_KD"], hgt_imax_N=p["HGT_IMAX"], vel_kp=p["VEL_KP"], vel_ki=p["VEL_KI"],
            vel_lat_kp=p["VEL_LAT_KP"], angle_max_deg=p["ANGLE_MAX"] / 100.0,
            # the height loop's bounds: 1 m/s above the fastest rate any stage asks for
            hgt_climb_max_mps=max(p["WPNAV_SPEED_UP"] / 100.0, p["TKOFF_SPEED"]) + 1.0,
            hgt_descent_max_mps=max(p["WPNAV_SPEED_DN"] / 100.0, p["TKOFF_SPEED"], p["LAND_SPEED"] / 100.0) + 1.0,
            airframe=Airframe(p["VEH_MASS"], p["VEH_ARM_L"], p["VEH_CM"], p["VEH_KM"], p["VEH_UC_MAX"])))
        self.sensed.configure(
            ObstacleDbConfig(size=p["OA_DB_SIZE"], expire_s=float(p["OA_DB_EXPIRE"])),
            SensedConfig(plan=p["OA_TYPE"] in (1, 3), safety=bool(p["AVOID_ENABLE"] & 2), rate_hz=p["AVD_RATE_HZ"],
                         margin_m=p["AVD_MARGIN"], block_tol_m=p["AVD_CUT"] + p["AVD_HYST"],
                         stop_margin_m=p["AVOID_MARGIN"], accel_mps2=p["AVOID_ACCEL_MAX"],
                         reaction_s=1.0 / max(p["VEL_LAT_KP"], 0.5) + 0.3))
        if self._zones_key is not None and self._zones_key != self._zones_params():
            self.set_fence(self.obstacles)   # zones follow a live AVD_MARGIN / AVD_GAP / FENCE_MARGIN
        self._push_nav_params()              # last: it reads the other stages' configurations

    def _push_nav_params(self) -> None:
        """The navigation block of the table -> the navigator's configurations."""
        self.nav.configure(*nav_configs(self.p, self.nav.cfg, self.control.cfg.angle_max_deg))

    # -- the step --------------------------------------------------------------------------
    def step(self, m) -> tuple:
        dt = 0.004 if self.t is None else m.t - self.t
        dt = 1e-6 if 1e-6 > dt else dt   # max(dt, 1e-6), as a conditional expression (NaN included)
        self.t = m.t
        self._status = self._nav_status = None
        if self.p.version != self._pver:
            self._push_params()
        nav = self.nav
        if not m.pos_valid:          # a lost position is dead-reckoned with the airframe model
            a = self.control.cfg.airframe
            self.dr.configure(a.mass_kg, a.km_N * a.uc_max)
        m = self.dr.update(m)        # (m itself when valid)
        sticks, switched = self.radio.update(m.t)
        if sticks is not None:
            nav.set_pilot(sticks)
            self.guidance.set_pilot(sticks)
        if switched is not None:
            nav.set_mode(switched)
        if self._sensing:
            self._sensed_step(m)
        nav.step(m, self.guidance.status)
        sp = self.guidance.step(nav.ctx.guidance_target(), m, dt)
        # (a pilot's lean angles, STABILIZE and ALT_HOLD: no velocity demand to limit)
        if sp.motors == MOTORS_RUN and sp.horizontal != ATTITUDE:
            if self._sensing:
                sp = self._range_limit(sp, m)
            sp = self._safety_limit(sp, m)
        self.pwm = self.control.step(sp, m, dt)
        self.dr.set_thrust(self.pwm)
        return self.pwm

    def _sensed_step(self, m) -> None:
        """The obstacle database (avoidance/obstacle_db.py): the scan in; at the planning
        rate its shapes to the safety layer, and when they block the route ahead the
        leg planned again around fences and sensed obstacles (the same rejoin)."""
        so = self.sensed
        if not so.update(m.t, m.x, m.y, m.psi):
            return
        shapes = so.shapes
        if so.now_shapes is not self._sensed_in_safety:     # moving obstacles where they are now
            self._sensed_in_safety = so.now_shapes
            self.safety.set_obstacles(self.obstacles + (list(so.now_shapes) if so.cfg.safety else []))
        f = self.follower
        if not (so.cfg.plan and f.active and f.path is not None and shapes):
            return
        pts = [(m.x, m.y)] + [(e.x1, e.y1) for e in f.path.elems[f.k:]]
        d = so.blocked_at(pts, (id(f.path), f.k))
        if d is not None:
            margin, gap, fence_margin = self._zones_key
            zones = SafetyZones(self.obstacles + list(shapes), margin, gap, inclusion=self.inclusion,
                                fence_margin_m=fence_margin, unbridged_from=len(self.obstacles))
            f.set_planner(DetourPlanner(zones, planner_config(self.p)), sides=carry_sides)
            so.replans += 1
            f.events.append(SensedReplan(len(shapes), d))

    def _range_limit(self, sp, m):
        """A course no faster than the vehicle can stop from within the range its sensor
        sees clear along it (less AVOID_MARGIN); and a course far off the vehicle's motion
        (a re-planned route that turns back) flown as the velocity it asks for, so that
        the velocity loop brakes the motion it has (the course loop turns the velocity at
        the speed it has, the turn first: a wide arc at speed into what made it re-plan,
        which the safety layer, seeing a demand away from it, does not stop); before
        both, a moving obstacle about to meet the vehicle: the velocity out of its way
        (SensedObstacles.evade); sp itself when none applies."""
        ev = self.sensed.evade(m.t, m.x, m.y, m.vx, m.vy)
        if ev is not None:             # a moving obstacle about to run into it: out of its way
            out = self._sp_range
            for name in Setpoint.__slots__:
                setattr(out, name, getattr(sp, name))
            out.horizontal, out.vx_mps, out.vy_mps = VELOCITY, ev[0], ev[1]
            out.speed_mps, out.accel_fwd_mps2 = math.hypot(*ev), 0.0
            return out
        if sp.horizontal != COURSE:
            return sp
        cap = self.sensed.speed_cap(m.t, sp.course_rad, m.psi)
        turn = m.vx * m.vx + m.vy * m.vy > TURN_MIN_MPS * TURN_MIN_MPS and \
            math.cos(sp.course_rad - math.atan2(m.vy, m.vx)) < TURN_COS
        if sp.speed_mps <= cap and not turn:
            return sp
        out = self._sp_range
        for name in Setpoint.__slots__:
            setattr(out, name, getattr(sp, name))
        v = cap if cap < sp.speed_mps else sp.speed_mps
        if turn:
            out.horizontal = VELOCITY
            out.vx_mps, out.vy_mps = v * math.cos(sp.course_rad), v * math.sin(sp.course_rad)
        out.speed_mps = v
        out.accel_fwd_mps2 = 0.0
        return out

    def _safety_limit(self, sp, m):
        """The horizontal demand (a course and speed, or a velocity) through the safety
        layer; when it limits, control flies the limited velocity (VELOCITY: the stiffer
        of the two loops, so the braking it plans is flown), else sp unchanged."""
        if sp.horizontal == COURSE:
            vdx, vdy = sp.speed_mps * math.cos(sp.course_rad), sp.speed_mps * math.sin(sp.course_rad)
        else:
            vdx, vdy = sp.vx_mps, sp.vy_mps
        lx, ly = self.safety.limit(m.t, m.x, m.y, m.vx, m.vy, vdx, vdy, m.phi, m.theta, m.psi)
        if not self.safety.acting:
            return sp
        out = self._sp_safe
        for name in Setpoint.__slots__:
            setattr(out, name, getattr(sp, name))
        out.horizontal = VELOCITY
        out.vx_mps, out.vy_mps = lx, ly
        out.accel_fwd_mps2 = 0.0
        return out

    # -- the pilot's input (the endpoint's RC_CHANNELS_OVERRIDE, MANUAL_CONTROL, RC_CHANNELS) --------
    def rc_override(self, values) -> None:
        """RC_CHANNELS_OVERRIDE's 18 raw channel values (radio.Radio.override)."""
        self.radio.override(values, self.t or 0.0)

    def manual_control(self, x: int, y: int, z: int, r: int) -> None:
        """MANUAL_CONTROL's axes (radio.Radio.manual_control)."""
        self.radio.manual_control(x, y, z, r, self.t or 0.0)

    def rc_channels(self) -> tuple:
        """The 18 channels' PWM now (what RC_CHANNELS reports)."""
        return self.radio.effective()

    # -- events ---------------------------------------------------------------------------
    def has_events(self) -> bool:
        return bool(self.nav.events or self.follower.events or self.safety.events)

    def take_events(self) -> list:
        """The stages' typed events since the last call (common/events.py), in order of
        the stages: navigation's, then guidance's, then the safety layer's."""
        out = self.nav.events + self.follower.events + self.safety.events
        self.nav.events.clear()
        self.follower.events.clear()
        self.safety.events.clear()
        return out

    # -- for telemetry and reports -------------------------------------------------------------
    @property
    def armed(self) -> bool:
        return self.nav.armed

    @property
    def landed(self) -> bool:
        return self.nav.landed

    @property
    def safety_acting(self) -> bool:
        """The safety layer limited the demand within the last second (held so that
        telemetry at a few Hz sees a short intervention)."""
        return self.t is not None and self.t - self.safety.acted_t < 1.0

    @property
    def avoiding(self) -> bool:
        return self.follower.mode == "avoid" and self.follower.active and \
            type(self.nav.target).__name__ == "FlyLeg"
