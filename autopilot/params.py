"""The autopilot's one parameter table (as ArduPilot's AP_Param), also served over the
MAVLink parameter protocol (docs/contract.md §4).

Names are at most 16 characters (MAVLink param_id), each with its type, unit (in the
description), range and default. Every tunable gain of guidance, estimation,
avoidance and control is here. The core stages never read this table: the composition
(autopilot/flight.py) turns it into their typed configurations and pushes them in
after every change, so all are live-settable.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import yaml

from .control.airframe import QBALL_X4
from .guidance.laws import LAW_L1, LAW_NAMES, LAW_PAPER, LAW_PROP  # noqa: F401 (re-exported)


@dataclass(frozen=True)
class ParamSpec:
    name: str
    default: float
    kind: type  # int or float
    desc: str
    lo: float = -math.inf
    hi: float = math.inf


_SPECS = [
    # guidance (paper Eq. 4-8)
    ParamSpec("GD_LAW", LAW_PAPER, int, "guidance law: 0 paper (EKF prediction + saturation), 1 proportional (Eq. 6 on raw eps), 2 L1 (Park, Deyst & How 2007)", 0, 2),
    ParamSpec("GD_KC", 1.0, float, "Kc of Eq. 8 (rad per rad of f)", 0.0, 10.0),
    ParamSpec("GD_TS", 0.5, float, "Ts of Eq. 5: prediction horizon (s)", 0.0, 10.0),
    ParamSpec("GD_T1", math.pi / 3, float, "T1 of Eq. 7: saturation level (rad)", 0.0, math.pi / 2),
    ParamSpec("GD_T2", 1.5, float, "T2 of Eq. 7: slope (1/m)", 0.0, 10.0),
    ParamSpec("GD_T3", 3.0, float, "T3 of Eq. 7: half-saturation distance (m)", 0.0, 100.0),
    ParamSpec("GD_RATE_HZ", 50.0, float, "guidance and EKF rate (Hz)", 1.0, 250.0),
    ParamSpec("GD_PROP_KC", 0.05, float, "proportional law gain (rad/m), Eq. 6 on raw eps", 0.0, 5.0),
    ParamSpec("GD_L1_DIST", 20.0, float, "L1 law: look-ahead distance L1 (m)", 1.0, 500.0),
    ParamSpec("GD_L1_TAU", 0.35, float, "L1 law: heading lead that yields the commanded turn rate (s)", 0.01, 5.0),
    # EKF on [Uf, dpsi] (Eq. 9-12, filterpy)
    ParamSpec("EKF_Q_U", 0.05, float, "process noise of Uf per step (m/s, 1-sigma)", 0.0, 10.0),
    ParamSpec("EKF_Q_DPSI", 0.02, float, "process noise of dpsi per step (rad, 1-sigma)", 0.0, 3.0),
    ParamSpec("EKF_R_VEL", 0.1, float, "velocity measurement noise (m/s, 1-sigma)", 1e-4, 10.0),
    # mission / navigation
    # ArduCopter's names in ArduCopter's units and ranges (flight.py converts to SI)
    ParamSpec("WPNAV_SPEED", 1000.0, float, "forward speed Uf_ref (cm/s, as ArduCopter)", 20.0, 2000.0),
    ParamSpec("WPNAV_RADIUS", 200.0, float, "default waypoint acceptance radius (cm, as ArduCopter)", 5.0, 1000.0),
    ParamSpec("WPNAV_ACCEL", 300.0, float, "horizontal acceleration limit of the position hold and braking "
              "(cm/s/s, as ArduCopter)", 50.0, 500.0),
    ParamSpec("WPNAV_SPEED_UP", 250.0, float, "climb rate limit on 3-D mission legs (cm/s, as ArduCopter)",
              10.0, 1000.0),
    ParamSpec("WPNAV_SPEED_DN", 150.0, float, "descent rate limit on 3-D mission legs (cm/s, as ArduCopter)",
              10.0, 500.0),
    ParamSpec("WPNAV_ACCEL_Z", 100.0, float, "vertical acceleration on 3-D mission legs (cm/s/s, as ArduCopter)",
              20.0, 500.0),
    ParamSpec("TKOFF_ALT", 10.0, float, "default take-off altitude (m)", 1.0, 120.0),
    ParamSpec("TKOFF_SPEED", 2.5, float, "climb rate on take-off (m/s)", 0.2, 5.0),
    ParamSpec("LAND_SPEED", 100, int, "descent rate on landing (cm/s, as ArduCopter)", 30, 200),
    ParamSpec("RTL_ALT", 1000, int, "RTL altitude above home, the least RTL climbs to (cm, as ArduCopter)", 200, 300000),
    # avoidance (paper section IV)
    ParamSpec("AVD_ENABLE", 1, int, "obstacle avoidance on exclusion fences", 0, 1),
    ParamSpec("AVD_MARGIN", 5.0, float, "safety radius: obstacles inflated by it (m)", 0.0, 100.0),
    ParamSpec("AVD_HORIZON", 60.0, float, "look-ahead along the intended track (m)", 5.0, 2000.0),
    ParamSpec("AVD_REJOIN", 20.0, float, "rejoin the path this far past a blocked stretch (m)", 0.0, 500.0),
    ParamSpec("AVD_GAP", 4.0, float, "corridors narrower than this between safety zones are closed (m)", 0.0, 100.0),
    ParamSpec("AVD_CUT", 0.5, float, "corner arcs on a route may cut this far into a safety zone (m)", 0.0, 50.0),
    ParamSpec("AVD_HYST", 1.0, float, "a route is re-planned only when the vehicle is this far off it, into a zone (m)", 0.0, 20.0),
    ParamSpec("AVD_RATE_HZ", 10.0, float, "rate of the blocking checks (Hz)", 1.0, 50.0),
    # the safety layer under the planner (ArduCopter's AC_Avoid simple avoidance, avoidance/safety.py)
    ParamSpec("AVOID_ENABLE", 3, int, "safety layer sources, bitmask as ArduCopter: 1 fence (exclusion "
              "fences' outlines), 2 proximity, 4 beacon (2 and 4: no such sensors yet)", 0, 7),
    ParamSpec("AVOID_MARGIN", 2.0, float, "the safety layer stops the vehicle this far from an obstacle (m)", 0.5, 10.0),
    ParamSpec("AVOID_BEHAVE", 0, int, "safety layer: 0 slide along the boundary, 1 stop (scale the whole demand)", 0, 1),
    ParamSpec("AVOID_ACCEL_MAX", 5.0, float, "braking the safety layer plans with (m/s/s); below the tilt "
              "limit's g tan(ANGLE_MAX)", 0.5, 9.0),
    # corners (docs/paper.md §6)
    ParamSpec("GD_WP_CUT", 0.6, float, "the arc at a waypoint passes within this fraction of its acceptance radius", 0.05, 1.0),
    # height PID (Eq. 14) + hover feed-forward
    ParamSpec("HGT_KP", 5.6, float, "height P (N/m)", 0.0, 100.0),
    ParamSpec("HGT_KI", 1.0, float, "height I (N/(m s))", 0.0, 100.0),
    ParamSpec("HGT_KD", 5.6, float, "height D (N s/m)", 0.0, 100.0),
    ParamSpec("HGT_IMAX", 3.0, float, "height integrator limit (N)", 0.0, 50.0),
    # fuzzy-PD attitude (Eq. 15-17); ranges from natural frequency 4-6 rad/s
    ParamSpec("YAW_KP_MIN", 0.64, float, "yaw Kp min (N m/rad)", 0.0, 100.0),
    ParamSpec("YAW_KP_MAX", 1.44, float, "yaw Kp max (N m/rad)", 0.0, 100.0),
    ParamSpec("YAW_KD_MIN", 0.22, float, "yaw Kd min (N m s/rad)", 0.0, 100.0),
    ParamSpec("YAW_KD_MAX", 0.48, float, "yaw Kd max (N m s/rad)", 0.0, 100.0),
    ParamSpec("YAW_E_RNG", 0.3, float, "yaw error that maps to NB/PB (rad); also the error clamp", 0.01, 3.14),
    ParamSpec("YAW_DE_RNG", 1.0, float, "yaw error rate that maps to NB/PB (rad/s)", 0.01, 20.0),
    ParamSpec("PIT_KP_MIN", 0.48, float, "pitch Kp min (N m/rad)", 0.0, 100.0),
    ParamSpec("PIT_KP_MAX", 1.08, float, "pitch Kp max (N m/rad)", 0.0, 100.0),
    ParamSpec("PIT_KD_MIN", 0.168, float, "pitch Kd min (N m s/rad)", 0.0, 100.0),
    ParamSpec("PIT_KD_MAX", 0.36, float, "pitch Kd max (N m s/rad)", 0.0, 100.0),
    ParamSpec("PIT_E_RNG", 0.3, float, "pitch error that maps to NB/PB (rad)", 0.01, 3.14),
    ParamSpec("PIT_DE_RNG", 1.5, float, "pitch error rate that maps to NB/PB (rad/s)", 0.01, 20.0),
    ParamSpec("ROL_KP_MIN", 0.48, float, "roll Kp min (N m/rad)", 0.0, 100.0),
    ParamSpec("ROL_KP_MAX", 1.08, float, "roll Kp max (N m/rad)", 0.0, 100.0),
    ParamSpec("ROL_KD_MIN", 0.168, float, "roll Kd min (N m s/rad)", 0.0, 100.0),
    ParamSpec("ROL_KD_MAX", 0.36, float, "roll Kd max (N m s/rad)", 0.0, 100.0),
    ParamSpec("ROL_E_RNG", 0.3, float, "roll error that maps to NB/PB (rad)", 0.01, 3.14),
    ParamSpec("ROL_DE_RNG", 1.5, float, "roll error rate that maps to NB/PB (rad/s)", 0.01, 20.0),
    # velocity / position loops (not in the paper; docs/paper.md §4)
    ParamSpec("VEL_KP", 1.0, float, "forward speed loop: accel per m/s of error (1/s)", 0.0, 20.0),
    ParamSpec("VEL_KI", 0.3, float, "forward speed loop integral (1/s^2)", 0.0, 20.0),
    ParamSpec("VEL_LAT_KP", 3.0, float, "course loop: course rate per rad of course error (1/s); velocity loop gain in hold", 0.0, 20.0),
    ParamSpec("VEL_ACC_FF", 1.0, float, "forward speed loop: fraction of the braking ramp's slope fed forward", 0.0, 1.0),
    ParamSpec("VEL_FF_LAG", 0.15, float, "braking starts this much earlier with the feed-forward (s of speed)", 0.0, 3.0),
    ParamSpec("POS_KP", 0.6, float, "position hold: velocity per m of error (1/s)", 0.0, 10.0),
    ParamSpec("ANGLE_MAX", 3500, int, "tilt limit for pitch and roll commands (centidegrees, as ArduCopter)",
              1000, 8000),
    # the autopilot's model of its airframe (mixer, hover feed-forward): control/airframe.py
    ParamSpec("VEH_MASS", QBALL_X4.mass_kg, float, "vehicle mass (kg)", 0.01, 100.0),
    ParamSpec("VEH_ARM_L", QBALL_X4.arm_m, float, "arm length L of Eq. 2 (m)", 0.01, 10.0),
    ParamSpec("VEH_CM", QBALL_X4.cm_m, float, "yaw moment coefficient Cm of Eq. 2 (m)", 1e-4, 1.0),
    ParamSpec("VEH_KM", QBALL_X4.km_N, float, "rotor gain Km of Eq. 3 (N)", 0.01, 10000.0),
    ParamSpec("VEH_UC_MAX", QBALL_X4.uc_max, float, "PWM command saturation uc_max", 1e-4, 10.0),
]

# ArduPilot parameters that QGroundControl reads without checking (docs/clients.md);
# served beside the project's own, not used by the flight stack.
_COMPAT = "ArduPilot compatibility parameter (read by QGroundControl)"
_SPECS += [
    ParamSpec("SYSID_THISMAV", 1, int, "MAVLink system id of the vehicle (applies at the next boot or reboot; "
              "uqh-autopilot --sysid overrides it)", 1, 255),
    ParamSpec("RCMAP_ROLL", 1, int, _COMPAT, 1, 16),
    ParamSpec("RCMAP_PITCH", 2, int, _COMPAT, 1, 16),
    ParamSpec("RCMAP_THROTTLE", 3, int, _COMPAT, 1, 16),
    ParamSpec("RCMAP_YAW", 4, int, _COMPAT, 1, 16),
]
for _ch in range(1, 5):
    _SPECS += [ParamSpec(f"RC{_ch}_MIN", 1000, int, _COMPAT, 800, 2200),
               ParamSpec(f"RC{_ch}_MAX", 2000, int, _COMPAT, 800, 2200),
               ParamSpec(f"RC{_ch}_TRIM", 1500, int, _COMPAT, 800, 2200)]
_SPECS += [
    # ranges: ArduCopter's where its metadata gives one, else the physical one (noted)
    ParamSpec("COMPASS_DEV_ID", 0, int, _COMPAT + "; read-only (no compass is simulated)", 0, 0),
    ParamSpec("COMPASS_DEV_ID2", 0, int, _COMPAT + "; read-only", 0, 0),
    ParamSpec("COMPASS_DEV_ID3", 0, int, _COMPAT + "; read-only", 0, 0),
    ParamSpec("INS_ACCOFFS_X", 0.001, float, _COMPAT + " (m/s/s)", -3.5, 3.5),
    ParamSpec("INS_ACCOFFS_Y", 0.001, float, _COMPAT + " (m/s/s)", -3.5, 3.5),
    ParamSpec("INS_ACCOFFS_Z", 0.001, float, _COMPAT + " (m/s/s)", -3.5, 3.5),
    ParamSpec("BATT_MONITOR", 4, int, _COMPAT + " (monitor type)", 0, 30),
    ParamSpec("BATT_CAPACITY", 5000, int, "simulated battery capacity (mAh)", 100, 100000),
    ParamSpec("BATT_LOW_VOLT", 10.5, float, "low battery voltage (V; 0 off; range physical, ArduCopter gives none)",
              0.0, 100.0),
    ParamSpec("BATT_LOW_MAH", 0.0, float, "low battery capacity left (mAh; 0 off)", 0.0, 1000000.0),
    ParamSpec("BATT_FS_LOW_ACT", 0, int, "low battery action: 0 none, 1 land, 2 RTL, 3 SmartRTL or RTL, "
              "4 SmartRTL or land, 5 terminate, 6 DO_LAND_START or RTL, 7 brake or land", 0, 7),
    ParamSpec("BATT_CRT_VOLT", 0.0, float, "critical battery voltage (V; 0 off)", 0.0, 100.0),
    ParamSpec("BATT_CRT_MAH", 0.0, float, "critical battery capacity left (mAh; 0 off)", 0.0, 1000000.0),
    ParamSpec("BATT_FS_CRT_ACT", 0, int, "critical battery action (as BATT_FS_LOW_ACT)", 0, 7),
    ParamSpec("FS_GCS_ENABLE", 0, int, "GCS failsafe: 0 off, 1 RTL, 2 RTL or continue the mission, "
              "3 SmartRTL or RTL, 4 SmartRTL or land, 5 land, 6 DO_LAND_START or RTL, 7 brake or land", 0, 7),
    ParamSpec("FS_GCS_TIMEOUT", 5.0, float, "GCS failsafe timeout (s)", 2.0, 120.0),
    ParamSpec("FS_OPTIONS", 0, int, "failsafe options (bitmask)", 0, 65535),
]
# ArduCopter's SRn_* stream rates (Hz) of the first four ground-station links
# (endpoint/streams.py GROUPS): applied at boot and reboot; REQUEST_DATA_STREAM sets
# them live without storing them, as ArduCopter does
SR_DEFAULTS = {"RAW_SENS": 1, "EXT_STAT": 1, "RC_CHAN": 1, "RAW_CTRL": 0, "POSITION": 10, "EXTRA1": 10,
                "EXTRA2": 4, "EXTRA3": 1, "PARAMS": 0, "ADSB": 0}
for _n in range(4):
    _SPECS += [ParamSpec(f"SR{_n}_{_g}", _d, int, f"link {_n} stream rate of the {_g} group (Hz)", 0, 50)
               for _g, _d in SR_DEFAULTS.items()]

# -- navigation: failsafes, fences, RTL, rally, GUIDED (ArduCopter's names, units,
# defaults and ranges; autopilot/flight.py converts to SI for the navigator). Rows for
# names already served above as compatibility parameters replace those in place.
_NAV_SPECS = [
    ParamSpec("FS_GCS_ENABLE", 0, int, "GCS failsafe action: 0 off, 1 RTL, 2 RTL (was continue in AUTO), "
              "3 SmartRTL or RTL, 4 SmartRTL or Land, 5 Land, 6 AUTO at DO_LAND_START or RTL, 7 Brake or Land", 0, 7),
    ParamSpec("FS_GCS_TIMEOUT", 5.0, float, "GCS failsafe timeout (s) without a HEARTBEAT from SYSID_MYGCS", 2.0, 120.0),
    ParamSpec("FS_OPTIONS", 16, int, "failsafe options bitmask: 1 continue in AUTO on RC loss, 2 continue in AUTO "
              "on GCS loss, 4 continue in GUIDED on RC loss, 8 continue if landing, 16 continue in pilot "
              "modes on GCS loss, 32 release gripper (ArduCopter's default 16)", 0, 65535),
    ParamSpec("FS_EKF_ACTION", 1, int, "position-loss (EKF) failsafe: 0 report, 1 Land in position modes, "
              "2 AltHold (uqh: Land), 3 Land in every mode", 0, 3),
    ParamSpec("FS_EKF_THRESH", 0.8, float, "EKF failsafe threshold (0 turns the check off; uqh: on/off only)", 0.0, 1.0),
    ParamSpec("FS_CRASH_CHECK", 1, int, "crash check: 0 off, 1 disarm after 2 s leaning over 15 deg, over 30 deg "
              "off the attitude target, slower than 10 m/s and accelerating less than 3 m/s/s", 0, 1),
    ParamSpec("SYSID_MYGCS", 255, int, "system id of the ground station whose HEARTBEAT feeds the GCS failsafe", 1, 255),
    ParamSpec("BATT_LOW_VOLT", 10.5, float, "battery low voltage (V) for BATT_LOW_TIMER: low failsafe (0 off)", 0.0, 100.0),
    ParamSpec("BATT_LOW_MAH", 0.0, float, "battery remaining capacity (mAh) below which the low failsafe triggers (0 off)", 0.0, 1000000.0),
    ParamSpec("BATT_FS_LOW_ACT", 0, int, "low battery action: 0 none, 1 Land, 2 RTL, 3 SmartRTL or RTL, "
              "4 SmartRTL or Land, 5 Terminate, 6 AUTO at DO_LAND_START or RTL, 7 Brake or Land", 0, 7),
    ParamSpec("BATT_CRT_VOLT", 0.0, float, "battery critical voltage (V) for BATT_LOW_TIMER: critical failsafe (0 off)", 0.0, 100.0),
    ParamSpec("BATT_CRT_MAH", 0.0, float, "battery remaining capacity (mAh) below which the critical failsafe triggers (0 off)", 0.0, 1000000.0),
    ParamSpec("BATT_FS_CRT_ACT", 0, int, "critical battery action (values as BATT_FS_LOW_ACT)", 0, 7),
    ParamSpec("BATT_LOW_TIMER", 10, int, "seconds below a voltage threshold before its failsafe (0: no voltage failsafe)", 0, 120),
    ParamSpec("FENCE_ENABLE", 0, int, "geofence: 0 off, 1 on (DO_FENCE_ENABLE switches it without storing)", 0, 1),
    ParamSpec("FENCE_TYPE", 7, int, "fence types bitmask: 1 max altitude, 2 circle around home, 4 inclusion/exclusion "
              "polygons and circles (8 min altitude: not supported)", 0, 15),
    ParamSpec("FENCE_ACTION", 1, int, "fence breach action: 0 report only, 1 RTL or Land, 2 Land, 3 SmartRTL or RTL "
              "or Land, 4 Brake or Land, 5 SmartRTL or Land", 0, 5),
    ParamSpec("FENCE_ALT_MAX", 100.0, float, "fence maximum altitude above home (m)", 10.0, 1000.0),
    ParamSpec("FENCE_RADIUS", 300.0, float, "circular fence radius around home (m)", 30.0, 10000.0),
    ParamSpec("FENCE_MARGIN", 2.0, float, "distance to keep from the fence (m)", 1.0, 10.0),
    ParamSpec("DISARM_DELAY", 10, int, "seconds armed on the ground before disarming by itself (0: never)", 0, 127),
    ParamSpec("RTL_ALT_FINAL", 0, int, "RTL final altitude (cm) above the return point; 0 lands", 0, 1000),
    ParamSpec("RTL_CLIMB_MIN", 0, int, "RTL minimum climb before returning (cm)", 0, 3000),
    ParamSpec("RTL_SPEED", 0, int, "RTL horizontal speed (cm/s); 0 uses WPNAV_SPEED", 0, 2000),
    ParamSpec("RTL_LOIT_TIME", 5000, int, "RTL loiter over the return point before descending (ms)", 0, 60000),
    ParamSpec("RTL_CONE_SLOPE", 3.0, float, "RTL cone slope limiting the climb near home (below 0.5: no cone)", 0.0, 10.0),
    ParamSpec("RALLY_LIMIT_KM", 0.3, float, "a rally point further than this (km) is not used; 0: any distance", 0.0, 1000.0),
    ParamSpec("RALLY_INCL_HOME", 1, int, "RTL may return home when it is nearer than every rally point", 0, 1),
    ParamSpec("GUID_TIMEOUT", 3.0, float, "GUIDED velocity target expiry without an update (s)", 0.1, 5.0),
    ParamSpec("CIRCLE_RADIUS", 1000.0, float, "NAV_LOITER_TURNS circle radius when the item gives none (cm)", 0.0, 200000.0),
    ParamSpec("CIRCLE_RATE", 20.0, float, "NAV_LOITER_TURNS angular rate on the circle (deg/s)", 1.0, 90.0),
]
_nav_named = {s.name: s for s in _NAV_SPECS}
_SPECS = [_nav_named.get(s.name, s) for s in _SPECS] + \
    [s for s in _NAV_SPECS if s.name not in {t.name for t in _SPECS}]

SPECS = {s.name: s for s in _SPECS}


class ParamError(ValueError):
    pass


class Params:
    """Name -> value, validated against the table. `version` counts changes so that
    modules can cache derived values and refresh them after a set."""

    def __init__(self, overrides: dict | None = None):
        self._v = {s.name: s.kind(s.default) for s in _SPECS}
        self.version = 0
        for k, val in (overrides or {}).items():
            self.set(k, val)

    @staticmethod
    def names():
        return [s.name for s in _SPECS]

    @staticmethod
    def spec(name: str) -> ParamSpec | None:
        return SPECS.get(name)

    def __getitem__(self, name: str):
        return self._v[name]

    def get(self, name: str, default=None):
        return self._v.get(name, default)

    def items(self):
        return [(n, self._v[n]) for n in self.names()]

    def set(self, name: str, value) -> float:
        spec = SPECS.get(name)
        if spec is None:
            raise ParamError(f"unknown parameter {name!r}")
        try:
            f = float(value)
        except (TypeError, ValueError):
            raise ParamError(f"parameter {name}: {value!r} is not a number") from None
        if not math.isfinite(f) or not spec.lo <= f <= spec.hi:
            raise ParamError(f"parameter {name}: {value!r} outside [{spec.lo}, {spec.hi}]")
        # integers round half away from zero, as ArduPilot's AP_Param::set_float
        self._v[name] = (math.floor(f + 0.5) if f >= 0 else math.ceil(f - 0.5)) if spec.kind is int else f
        self.version += 1
        return self._v[name]

    @classmethod
    def from_yaml(cls, path: str | Path) -> "Params":
        data = yaml.safe_load(Path(path).read_text()) or {}
        if not isinstance(data, dict):
            raise ParamError(f"{path}: expected a mapping NAME: value")
        return cls(data)

    def to_dict(self) -> dict:
        return dict(self.items())
