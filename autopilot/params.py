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
from dataclasses import dataclass, replace
from pathlib import Path

import yaml

from .control.airframe import QBALL_X4
from .guidance.laws import LAW_L1, LAW_NAMES, LAW_PAPER, LAW_PROP  # noqa: F401 (re-exported)


# MAVLink parameter types and what each can hold (ArduPilot's AP_Int8/16/32, AP_Float)
TYPE_LIMITS = {"INT8": (-128, 127), "INT16": (-32768, 32767), "INT32": (-2 ** 31, 2 ** 31 - 1),
               "REAL32": (-3.4028234663852886e38, 3.4028234663852886e38)}


@dataclass(frozen=True)
class ParamSpec:
    """One parameter. [lo, hi] is the documented range. uqh's own parameters refuse a
    value outside it; ArduCopter's (`arducopter`) store it with a warning, as
    ArduCopter does, and refuse only outside [safe_lo, safe_hi]: what uqh knows to be
    unsafe or meaningless in flight (None: the type's limits). `acts` False: stored,
    served and persisted only (hardware uqh does not simulate)."""
    name: str
    default: float
    kind: type  # int or float
    desc: str
    lo: float = -math.inf
    hi: float = math.inf
    ptype: str = ""         # MAVLink type name; "" is INT32 for int, REAL32 for float
    safe_lo: float | None = None
    safe_hi: float | None = None
    acts: bool = True
    readonly: bool = False
    arducopter: bool = False

    @property
    def mav_type(self) -> str:
        return self.ptype or ("INT32" if self.kind is int else "REAL32")

    @property
    def safe(self) -> tuple[float, float]:
        """The bounds outside which a set is refused."""
        if not self.arducopter:
            return self.lo, self.hi
        tlo, thi = TYPE_LIMITS[self.mav_type]
        return (tlo if self.safe_lo is None else self.safe_lo), (thi if self.safe_hi is None else self.safe_hi)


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
                "EXTRA2": 4, "EXTRA3": 1, "PARAMS": 0, "ADSB": 5}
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


# -- ArduCopter's parameters (issue 18): names, MAVLink types, units, documented ranges
# and defaults as ArduCopter 4.x declares them (ArduCopter/Parameters.cpp, AP_Motors,
# AC_AttitudeControl, AC_PosControl, AC_WPNav, AC_Loiter, RC_Channel, AP_Arming,
# AP_SerialManager, GCS_MAVLink, AP_InertialSensor, AP_Compass). docs/contract.md §4.4
# lists each with "acts" or "stored".


def _ac(name, default, ptype, desc, lo=None, hi=None, safe=(None, None), acts=False, readonly=False):
    kind = float if ptype == "REAL32" else int
    tlo, thi = TYPE_LIMITS[ptype]
    return ParamSpec(name, kind(default), kind, desc, tlo if lo is None else lo, thi if hi is None else hi,
                     ptype, safe[0], safe[1], acts, readonly, True)


_STORED = " (stored: no such hardware or pilot input in uqh)"
_AC_SPECS = [
    # motors (AP_MotorsMulticopter): uqh's mixer is Eq. 2-3's (VEH_*), these are stored
    _ac("MOT_SPIN_MIN", 0.15, "REAL32", "thrust starts at this fraction of the output range" + _STORED, 0.0, 0.3),
    _ac("MOT_SPIN_ARM", 0.10, "REAL32", "motors spin when armed at this fraction of the output range" + _STORED,
        0.0, 0.2),
    _ac("MOT_SPIN_MAX", 0.95, "REAL32", "thrust saturates at this fraction of the output range" + _STORED, 0.9, 1.0),
    _ac("MOT_THST_EXPO", 0.65, "REAL32", "thrust curve exponent (0 linear, 1 second order)" + _STORED, -1.0, 1.0),
    _ac("MOT_THST_HOVER", 0.35, "REAL32", "hover thrust, fraction of full" + _STORED, 0.125, 0.6875),
    _ac("MOT_HOVER_LEARN", 2, "INT8", "hover thrust learning: 0 off, 1 learn, 2 learn and save" + _STORED, 0, 2),
    _ac("MOT_PWM_TYPE", 0, "INT8", "output type: 0 PWM, 1 OneShot, 2 OneShot125, 3 brushed, 4-7 DShot" + _STORED,
        0, 8),
    _ac("MOT_PWM_MIN", 1000, "INT16", "minimum motor PWM (us)" + _STORED, 0, 2000),
    _ac("MOT_PWM_MAX", 2000, "INT16", "maximum motor PWM (us)" + _STORED, 0, 2000),
    _ac("MOT_YAW_HEADROOM", 200, "INT16", "PWM kept for yaw control (us)" + _STORED, 0, 500),
    _ac("MOT_SPOOL_TIME", 0.5, "REAL32", "spool-up time from zero to min throttle (s)" + _STORED, 0.0, 2.0),
    _ac("MOT_SPOOL_TIM_DN", 0.0, "REAL32", "spool-down time (s; 0: MOT_SPOOL_TIME)" + _STORED, 0.0, 2.0),
    _ac("MOT_SAFE_DISARM", 0, "INT8", "1: no PWM output while disarmed" + _STORED, 0, 1),
    _ac("MOT_SAFE_TIME", 1.0, "REAL32", "time to enable/disable PWM output on arming (s)" + _STORED, 0.0, 5.0),
    _ac("MOT_SLEW_UP_TIME", 0.0, "REAL32", "output slew time, increasing (s)" + _STORED, 0.0, 0.5),
    _ac("MOT_SLEW_DN_TIME", 0.0, "REAL32", "output slew time, decreasing (s)" + _STORED, 0.0, 0.5),
    _ac("MOT_BAT_VOLT_MAX", 0.0, "REAL32", "battery compensation maximum voltage (V; 0 off)" + _STORED, 0.0, 35.0),
    _ac("MOT_BAT_VOLT_MIN", 0.0, "REAL32", "battery compensation minimum voltage (V; 0 off)" + _STORED, 0.0, 35.0),
    _ac("MOT_BAT_CURR_MAX", 0.0, "REAL32", "current limit (A; 0 off)" + _STORED, 0.0, 200.0),
    _ac("MOT_BAT_CURR_TC", 5.0, "REAL32", "current limit time constant (s)" + _STORED, 0.0, 10.0),
    _ac("MOT_BAT_IDX", 0, "INT8", "battery monitor used for compensation" + _STORED, 0, 1),
    _ac("MOT_BOOST_SCALE", 0.0, "REAL32", "booster motor output scale" + _STORED, 0.0, 5.0),
    # attitude controller (AC_AttitudeControl_Multi): uqh's is the paper's fuzzy PD
    # (YAW_/PIT_/ROL_*, in N m/rad), not these; ANGLE_MAX is served above and acts
    _ac("ATC_ANG_RLL_P", 4.5, "REAL32", "roll angle P (1/s)" + _STORED, 3.0, 12.0),
    _ac("ATC_ANG_PIT_P", 4.5, "REAL32", "pitch angle P (1/s)" + _STORED, 3.0, 12.0),
    _ac("ATC_ANG_YAW_P", 4.5, "REAL32", "yaw angle P (1/s)" + _STORED, 3.0, 12.0),
    _ac("ATC_ANG_LIM_TC", 1.0, "REAL32", "angle limit time constant (s)" + _STORED, 0.5, 10.0),
    _ac("ATC_ANGLE_BOOST", 1, "INT8", "throttle boost when leaning" + _STORED, 0, 1),
    _ac("ATC_ACCEL_R_MAX", 110000.0, "REAL32", "roll acceleration limit (cdeg/s/s)" + _STORED, 0.0, 180000.0),
    _ac("ATC_ACCEL_P_MAX", 110000.0, "REAL32", "pitch acceleration limit (cdeg/s/s)" + _STORED, 0.0, 180000.0),
    _ac("ATC_ACCEL_Y_MAX", 27000.0, "REAL32", "yaw acceleration limit (cdeg/s/s)" + _STORED, 0.0, 72000.0),
    _ac("ATC_RATE_FF_ENAB", 1, "INT8", "rate feed-forward on" + _STORED, 0, 1),
    _ac("ATC_RATE_R_MAX", 0.0, "REAL32", "roll rate limit (deg/s; 0 off)" + _STORED, 0.0, 1080.0),
    _ac("ATC_RATE_P_MAX", 0.0, "REAL32", "pitch rate limit (deg/s; 0 off)" + _STORED, 0.0, 1080.0),
    _ac("ATC_RATE_Y_MAX", 0.0, "REAL32", "yaw rate limit (deg/s; 0 off)" + _STORED, 0.0, 1080.0),
    _ac("ATC_SLEW_YAW", 6000.0, "REAL32", "yaw target slew rate (cdeg/s)" + _STORED, 500.0, 18000.0),
    _ac("ATC_INPUT_TC", 0.15, "REAL32", "attitude input time constant (s)" + _STORED, 0.0, 1.0),
    _ac("ATC_THR_MIX_MIN", 0.1, "REAL32", "throttle vs attitude priority, minimum" + _STORED, 0.1, 0.25),
    _ac("ATC_THR_MIX_MAX", 0.5, "REAL32", "throttle vs attitude priority, maximum" + _STORED, 0.5, 0.9),
    _ac("ATC_THR_MIX_MAN", 0.1, "REAL32", "throttle vs attitude priority, manual" + _STORED, 0.1, 0.9),
]
for _ax, _p, _i, _d in (("RLL", 0.135, 0.135, 0.0036), ("PIT", 0.135, 0.135, 0.0036), ("YAW", 0.18, 0.018, 0.0)):
    _AC_SPECS += [
        _ac(f"ATC_RAT_{_ax}_P", _p, "REAL32", f"{_ax} rate P" + _STORED, 0.0, 0.5 if _ax != "YAW" else 2.5),
        _ac(f"ATC_RAT_{_ax}_I", _i, "REAL32", f"{_ax} rate I" + _STORED, 0.0, 2.0 if _ax != "YAW" else 1.0),
        _ac(f"ATC_RAT_{_ax}_D", _d, "REAL32", f"{_ax} rate D" + _STORED, 0.0, 0.05 if _ax != "YAW" else 0.02),
        _ac(f"ATC_RAT_{_ax}_IMAX", 0.5, "REAL32", f"{_ax} rate integrator limit" + _STORED, 0.0, 1.0),
        _ac(f"ATC_RAT_{_ax}_FF", 0.0, "REAL32", f"{_ax} rate feed-forward" + _STORED, 0.0, 0.5),
        _ac(f"ATC_RAT_{_ax}_FLTT", 20.0 if _ax != "YAW" else 20.0, "REAL32", f"{_ax} target filter (Hz)" + _STORED,
            0.0, 100.0),
        _ac(f"ATC_RAT_{_ax}_FLTE", 0.0 if _ax != "YAW" else 2.5, "REAL32", f"{_ax} error filter (Hz)" + _STORED,
            0.0, 100.0),
        _ac(f"ATC_RAT_{_ax}_FLTD", 20.0 if _ax != "YAW" else 0.0, "REAL32", f"{_ax} derivative filter (Hz)" + _STORED,
            0.0, 100.0),
    ]
_AC_SPECS += [
    # position controller (AC_PosControl): PSC_POSXY_P, PSC_VELXY_P and _I are uqh's
    # POS_KP, VEL_KP and VEL_KI under ArduCopter's names (ALIASES below); the vertical
    # loop is the paper's height PID (HGT_*, in N/m), so PSC_*Z_* are stored
    _ac("PSC_POSZ_P", 1.0, "REAL32", "altitude P (1/s)" + _STORED, 1.0, 3.0),
    _ac("PSC_VELZ_P", 5.0, "REAL32", "climb rate P (1/s)" + _STORED, 1.0, 8.0),
    _ac("PSC_VELZ_I", 0.0, "REAL32", "climb rate I" + _STORED, 0.0, 10.0),
    _ac("PSC_VELZ_IMAX", 1000.0, "REAL32", "climb rate integrator limit" + _STORED, 1.0, 8000.0),
    _ac("PSC_ACCZ_P", 0.5, "REAL32", "vertical acceleration P" + _STORED, 0.2, 1.5),
    _ac("PSC_ACCZ_I", 1.0, "REAL32", "vertical acceleration I" + _STORED, 0.0, 3.0),
    _ac("PSC_ACCZ_D", 0.0, "REAL32", "vertical acceleration D" + _STORED, 0.0, 0.4),
    _ac("PSC_ACCZ_IMAX", 800.0, "REAL32", "vertical acceleration integrator limit" + _STORED, 0.0, 1000.0),
    _ac("PSC_VELXY_D", 0.5, "REAL32", "horizontal velocity D" + _STORED, 0.0, 1.0),
    _ac("PSC_VELXY_IMAX", 1000.0, "REAL32", "horizontal velocity integrator limit (cm/s/s)" + _STORED, 0.0, 4500.0),
    _ac("PSC_ANGLE_MAX", 0.0, "REAL32", "position controller lean limit (deg; 0: ANGLE_MAX)" + _STORED, 0.0, 45.0),
    _ac("PSC_JERK_XY", 5.0, "REAL32", "horizontal jerk limit (m/s/s/s)" + _STORED, 1.0, 20.0),
    _ac("PSC_JERK_Z", 5.0, "REAL32", "vertical jerk limit (m/s/s/s)" + _STORED, 5.0, 50.0),
    # waypoint navigation (AC_WPNav): SPEED, RADIUS, ACCEL, SPEED_UP, SPEED_DN, ACCEL_Z act (above)
    _ac("WPNAV_RFND_USE", 1, "INT8", "missions use a rangefinder for terrain following" + _STORED, 0, 1),
    _ac("WPNAV_JERK", 1.0, "REAL32", "horizontal jerk on missions (m/s/s/s)" + _STORED, 1.0, 20.0),
    _ac("WPNAV_TER_MARGIN", 10.0, "REAL32", "terrain following altitude margin (m)" + _STORED, 0.1, 100.0),
    _ac("WPNAV_ACCEL_C", 0.0, "REAL32", "cornering acceleration (cm/s/s; 0: 2 x WPNAV_ACCEL)" + _STORED, 0.0, 500.0),
    # LOITER (AC_Loiter) and POSHOLD: the pilot modes act on these (guidance/pilot.py, issue 17)
    _ac("LOIT_ANG_MAX", 0.0, "REAL32", "loiter pilot lean limit (deg; 0: 2/3 of ANGLE_MAX)", 0.0, 45.0, acts=True),
    _ac("LOIT_SPEED", 1250.0, "REAL32", "loiter horizontal speed limit (cm/s)", 20.0, 3500.0, acts=True),
    _ac("LOIT_ACC_MAX", 500.0, "REAL32", "loiter correction acceleration (cm/s/s)" + _STORED, 100.0, 981.0),
    _ac("LOIT_BRK_ACCEL", 250.0, "REAL32", "loiter braking acceleration (cm/s/s)", 25.0, 250.0, acts=True),
    _ac("LOIT_BRK_JERK", 500.0, "REAL32", "loiter braking jerk (cm/s/s/s)", 500.0, 5000.0, acts=True),
    _ac("LOIT_BRK_DELAY", 1.0, "REAL32", "loiter brake start delay (s)", 0.0, 2.0, acts=True),
    _ac("PHLD_BRAKE_RATE", 8, "INT16", "POSHOLD braking: lean angle rate (deg/s)", 4, 12, acts=True),
    _ac("PHLD_BRAKE_ANGLE", 3000, "INT16", "POSHOLD braking: lean angle limit (centidegrees)", 2000, 4500,
        acts=True),
    # pilot (ArduCopter/Parameters.cpp): the pilot modes act on these
    _ac("PILOT_SPEED_UP", 250, "INT16", "pilot climb rate limit (cm/s)", 50, 500, acts=True),
    _ac("PILOT_SPEED_DN", 0, "INT16", "pilot descent rate limit (cm/s; 0: PILOT_SPEED_UP)", 0, 500, acts=True),
    _ac("PILOT_ACCEL_Z", 250, "INT16", "pilot vertical acceleration (cm/s/s)", 50, 500, acts=True),
    _ac("PILOT_THR_FILT", 0.0, "REAL32", "throttle filter (Hz; 0 off)" + _STORED, 0.0, 10.0),
    _ac("PILOT_TKOFF_ALT", 0.0, "REAL32", "pilot take-off altitude (cm)" + _STORED, 0.0, 1000.0),
    _ac("PILOT_THR_BHV", 0, "INT16", "throttle behaviour bitmask" + _STORED, 0, 7),
    _ac("PILOT_Y_RATE", 202.5, "REAL32", "pilot yaw rate (deg/s)", 1.0, 500.0, acts=True),
    _ac("PILOT_Y_EXPO", 0.0, "REAL32", "pilot yaw expo" + _STORED, -0.5, 1.0),
    _ac("PILOT_Y_RATE_TC", 0.0, "REAL32", "pilot yaw rate time constant (s)" + _STORED, 0.0, 1.0),
    _ac("THR_DZ", 100, "INT16", "throttle dead band around mid stick in ALT_HOLD, LOITER, POSHOLD (of 1000)",
        0, 300, acts=True),
    # RC input (RC_Channel, RC_Channels): the simulated radio, overrides and MANUAL_CONTROL (autopilot/radio.py)
    _ac("RCMAP_ROLL", 1, "INT8", "roll input channel", 1, 16, acts=True),
    _ac("RCMAP_PITCH", 2, "INT8", "pitch input channel", 1, 16, acts=True),
    _ac("RCMAP_THROTTLE", 3, "INT8", "throttle input channel", 1, 16, acts=True),
    _ac("RCMAP_YAW", 4, "INT8", "yaw input channel", 1, 16, acts=True),
    _ac("FLTMODE_CH", 5, "INT8", "flight-mode switch channel (0 none)", 0, 16, acts=True),
    _ac("RC_OVERRIDE_TIME", 3.0, "REAL32", "RC override timeout (s; 0 overrides off, -1 never time out)", -1.0,
        120.0, acts=True),
    _ac("FS_THR_ENABLE", 1, "INT8", "radio failsafe when the pilot's input stops in a pilot mode: 0 off, 1 RTL, "
        "2 RTL, 3 land, 4 SmartRTL or RTL, 5 SmartRTL or land, 6 DO_LAND_START or RTL, 7 brake or land", 0, 7,
        acts=True),
    _ac("FS_THR_VALUE", 975, "INT16", "throttle PWM below which the radio is lost" + _STORED, 910, 1100),
]
_AC_SPECS += [_ac(f"FLTMODE{_n}", 0, "INT8", f"flight mode of switch position {_n} (ArduCopter's number; "
                  "0 STABILIZE)", 0, 29, acts=True)
              for _n in range(1, 7)]
for _ch in range(1, 17):
    _AC_SPECS += [_ac(f"RC{_ch}_MIN", 1100, "INT16", f"RC{_ch} minimum PWM (us)", 800, 2200, acts=True),
                  _ac(f"RC{_ch}_TRIM", 1500, "INT16", f"RC{_ch} trim PWM (us)", 800, 2200, acts=True),
                  _ac(f"RC{_ch}_MAX", 1900, "INT16", f"RC{_ch} maximum PWM (us)", 800, 2200, acts=True),
                  _ac(f"RC{_ch}_REVERSED", 0, "INT8", f"RC{_ch} reversed", 0, 1, acts=True),
                  _ac(f"RC{_ch}_DZ", 0, "INT16", f"RC{_ch} dead zone (us)", 0, 200, acts=True)]
_AC_SPECS += [
    # arming (AP_Arming; navigation/prearm.py): position, sensor data and fence are
    # mandatory; ARMING_CHECK gates the battery (256) and the RC throttle rule (64)
    _ac("ARMING_CHECK", 1, "INT32", "pre-arm checks bitmask (1 all, 0 none; 64 RC, 256 battery act)",
        0, 2 ** 31 - 1, acts=True),
    _ac("ARMING_ACCTHRESH", 0.75, "REAL32", "accelerometer consistency threshold (m/s/s)" + _STORED, 0.25, 3.0),
    _ac("ARMING_RUDDER", 2, "INT8", "arm with rudder: 0 no, 1 arm, 2 arm and disarm" + _STORED, 0, 2),
    _ac("ARMING_MIS_ITEMS", 0, "INT32", "required mission items bitmask" + _STORED),
    _ac("ARMING_OPTIONS", 0, "INT32", "arming options bitmask" + _STORED),
]
# serial ports (AP_SerialManager): uqh's links are the --gcs/--sim URLs
_SERIAL = {0: (2, 115), 1: (2, 57), 2: (2, 57), 3: (5, 38), 4: (5, 38), 5: (-1, 57), 6: (-1, 57), 7: (-1, 57)}
for _n, (_proto, _baud) in _SERIAL.items():
    _AC_SPECS += [_ac(f"SERIAL{_n}_PROTOCOL", _proto, "INT8", f"serial {_n} protocol (2 MAVLink 2, 5 GPS, -1 none)"
                      + _STORED, -1, 50),
                  _ac(f"SERIAL{_n}_BAUD", _baud, "INT32", f"serial {_n} baud rate (kbaud code, 115 = 115200)" + _STORED),
                  _ac(f"SERIAL{_n}_OPTIONS", 0, "INT16", f"serial {_n} options bitmask" + _STORED, 0, 8191)]
# sensor calibration (AP_InertialSensor, AP_Compass): the simulated sensors are ideal.
# INS_ACCOFFS_* default to 0.001, not ArduCopter's 0, so that QGroundControl does not
# take the accelerometer for uncalibrated (docs/clients.md)
for _ax in "XYZ":
    _AC_SPECS += [_ac(f"INS_ACCOFFS_{_ax}", 0.001, "REAL32", "accelerometer offset (m/s/s)" + _STORED, -3.5, 3.5),
                  _ac(f"INS_ACCSCAL_{_ax}", 1.0, "REAL32", "accelerometer scale" + _STORED, 0.8, 1.2),
                  _ac(f"INS_GYROFFS_{_ax}", 0.0, "REAL32", "gyro offset (rad/s)" + _STORED),
                  _ac(f"COMPASS_OFS_{_ax}", 0.0, "REAL32", "compass offset (mGauss)" + _STORED, -400.0, 400.0),
                  _ac(f"COMPASS_DIA_{_ax}", 1.0, "REAL32", "compass soft-iron diagonal" + _STORED, 0.8, 1.2)]
_AC_SPECS += [
    _ac("COMPASS_ENABLE", 1, "INT8", "compass on" + _STORED, 0, 1),
    _ac("COMPASS_USE", 1, "INT8", "first compass used for yaw" + _STORED, 0, 1),
    _ac("COMPASS_LEARN", 0, "INT8", "compass offset learning" + _STORED, 0, 3),
    _ac("COMPASS_DEC", 0.0, "REAL32", "magnetic declination (rad)" + _STORED, -math.pi, math.pi),
    _ac("COMPASS_DEV_ID", 0, "INT32", "first compass device id; read-only (no compass is simulated)",
        readonly=True),
    _ac("COMPASS_DEV_ID2", 0, "INT32", "second compass device id; read-only", readonly=True),
    _ac("COMPASS_DEV_ID3", 0, "INT32", "third compass device id; read-only", readonly=True),
    _ac("BATT_MONITOR", 4, "INT8", "battery monitor type (4 analog voltage and current)" + _STORED, 0, 30),
    # proximity and the obstacle database (issue 16; AP_Proximity, AP_OADatabase). uqh's
    # defaults differ from ArduCopter's (0, 0): the proximity data comes by MAVLink
    # (OBSTACLE_DISTANCE from the simulator or a companion) and the planner uses it
    _ac("PRX1_TYPE", 2, "INT8", "proximity sensor: 0 none (OBSTACLE_DISTANCE ignored), 2 MAVLink (the "
        "simulator's rangefinder or a companion computer); other ArduCopter types are taken as 2", 0, 20,
        acts=True),
    _ac("OA_TYPE", 3, "INT8", "path planning around sensed obstacles: 0 disabled (sensed obstacles reach the "
        "safety layer only), 1 BendyRuler, 2 Dijkstra (fences only), 3 both; uqh's visibility graph serves "
        "1 and 3 (fences and sensed), 0 and 2 (fences only)", 0, 3, acts=True),
    _ac("OA_DB_SIZE", 100, "INT16", "obstacle database: the most points it keeps (0: no database)", 0, 10000,
        safe=(0, 10000), acts=True),
    _ac("OA_DB_EXPIRE", 10, "INT8", "obstacle database: a point is forgotten this long after it was last seen (s)",
        0, 127, safe=(0, 127), acts=True),
    _ac("OA_DB_OUTPUT", 2, "INT8", "obstacle database points sent to ground stations as ADSB_VEHICLE \"OA_DB\": "
        "0 none, 1 high importance only, 2 high and normal, 3 all; uqh's points are normal (ArduCopter's "
        "default 1 sends none of its proximity points)", 0, 3, safe=(0, 3), acts=True),
]

# ArduCopter's parameters that uqh already served (above) and that act: their MAVLink
# type, ArduCopter's documented range where it differs from uqh's old one, and the
# bounds beyond which uqh refuses a set (None: the type's limits). Enumerations uqh
# acts on (failsafe actions, AVOID_BEHAVE) and identities are refused outside their
# values; rates, speeds and distances must be positive and finite-sized.
_AC_ACTING = {
    "WPNAV_SPEED": ("REAL32", (10.0, 2000.0), (1.0, 10000.0)),
    "WPNAV_RADIUS": ("REAL32", None, (1.0, 100000.0)),
    "WPNAV_ACCEL": ("REAL32", None, (1.0, 2000.0)),
    "WPNAV_SPEED_UP": ("REAL32", None, (1.0, 10000.0)),
    "WPNAV_SPEED_DN": ("REAL32", None, (1.0, 10000.0)),
    "WPNAV_ACCEL_Z": ("REAL32", (50.0, 500.0), (1.0, 2000.0)),
    "LAND_SPEED": ("INT16", None, (1, 5000)),
    "RTL_ALT": ("INT32", None, (0, 1000000)),
    "ANGLE_MAX": ("INT16", None, (100, 8500)),
    "SYSID_THISMAV": ("INT16", None, (1, 255)),
    "SYSID_MYGCS": ("INT16", None, (1, 255)),
    "BATT_CAPACITY": ("INT32", None, (1, None)),
    "BATT_LOW_VOLT": ("REAL32", None, (0.0, 1000.0)),
    "BATT_LOW_MAH": ("REAL32", None, (0.0, 1e9)),
    "BATT_CRT_VOLT": ("REAL32", None, (0.0, 1000.0)),
    "BATT_CRT_MAH": ("REAL32", None, (0.0, 1e9)),
    "BATT_FS_LOW_ACT": ("INT8", None, (0, 7)),
    "BATT_FS_CRT_ACT": ("INT8", None, (0, 7)),
    "BATT_LOW_TIMER": ("INT32", None, (0, None)),
    "FS_GCS_ENABLE": ("INT8", None, (0, 7)),
    "FS_GCS_TIMEOUT": ("REAL32", None, (0.1, 1e6)),
    "FS_OPTIONS": ("INT32", None, (0, None)),
    "FS_EKF_ACTION": ("INT8", None, (0, 3)),
    "FS_EKF_THRESH": ("REAL32", None, (0.0, 1e6)),
    "FS_CRASH_CHECK": ("INT8", None, (0, 1)),
    "FENCE_ENABLE": ("INT8", None, (0, 1)),
    "FENCE_TYPE": ("INT8", None, (0, 127)),
    "FENCE_ACTION": ("INT8", None, (0, 5)),
    "FENCE_ALT_MAX": ("REAL32", None, (0.1, 1e5)),
    "FENCE_RADIUS": ("REAL32", None, (0.1, 1e7)),
    "FENCE_MARGIN": ("REAL32", None, (0.0, 1000.0)),
    "DISARM_DELAY": ("INT8", None, (0, 127)),
    "RTL_ALT_FINAL": ("INT16", None, (0, None)),
    "RTL_CLIMB_MIN": ("INT16", None, (0, None)),
    "RTL_SPEED": ("INT16", None, (0, 10000)),
    "RTL_LOIT_TIME": ("INT32", None, (0, None)),
    "RTL_CONE_SLOPE": ("REAL32", None, (0.0, 1000.0)),
    "RALLY_LIMIT_KM": ("REAL32", None, (0.0, 1e5)),
    "RALLY_INCL_HOME": ("INT8", None, (0, 1)),
    "GUID_TIMEOUT": ("REAL32", None, (0.01, 1e6)),
    "CIRCLE_RADIUS": ("REAL32", None, (0.0, 10000000.0)),
    "CIRCLE_RATE": ("REAL32", None, (1.0, 90.0)),      # uqh flies the circle clockwise only
    "AVOID_ENABLE": ("INT8", None, (0, 127)),
    "AVOID_MARGIN": ("REAL32", None, (0.0, 1000.0)),
    "AVOID_BEHAVE": ("INT8", None, (0, 1)),
    "AVOID_ACCEL_MAX": ("REAL32", None, (0.1, 100.0)),
}
for _n in range(4):
    _AC_ACTING.update({f"SR{_n}_{_g}": ("INT16", None, (0, 50)) for _g in SR_DEFAULTS})


def _acting(s: ParamSpec) -> ParamSpec:
    ptype, rng, (slo, shi) = _AC_ACTING[s.name]
    lo, hi = rng or (s.lo, s.hi)
    return replace(s, ptype=ptype, lo=lo, hi=hi, safe_lo=slo, safe_hi=shi, arducopter=True)


_SPECS = [_acting(s) if s.name in _AC_ACTING else s for s in _SPECS]
_ac_named = {s.name: s for s in _AC_SPECS}
_SPECS = [_ac_named.get(s.name, s) for s in _SPECS] + \
    [s for s in _AC_SPECS if s.name not in {t.name for t in _SPECS}]

# ArduCopter's names for uqh's gains of the same meaning: one value, served under both
# names (uqh's defaults, not ArduCopter's: PSC_POSXY_P 1.0, PSC_VELXY_P 2.0, _I 1.0)
ALIASES = {"PSC_POSXY_P": "POS_KP", "PSC_VELXY_P": "VEL_KP", "PSC_VELXY_I": "VEL_KI"}
_by_name = {s.name: s for s in _SPECS}
_SPECS += [replace(_by_name[t], name=a, desc=f"ArduCopter's name of {t}: {_by_name[t].desc}")
           for a, t in ALIASES.items()]

SPECS = {s.name: s for s in _SPECS}
_NAMES = [s.name for s in _SPECS]


def _g(v) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


class ParamError(ValueError):
    pass


class Params:
    """Name -> value, validated against the table. `version` counts changes so that
    modules can cache derived values and refresh them after a set. An alias
    (ALIASES) reads and sets the parameter it names."""

    def __init__(self, overrides: dict | None = None):
        self._v = {s.name: s.kind(s.default) for s in _SPECS if s.name not in ALIASES}
        self.version = 0
        for k, val in (overrides or {}).items():
            self.set(k, val)

    @staticmethod
    def names():
        return _NAMES

    @staticmethod
    def spec(name: str) -> ParamSpec | None:
        return SPECS.get(name)

    @staticmethod
    def canonical(name: str) -> str:
        """The name a value is kept (and persisted) under."""
        return ALIASES.get(name, name)

    def __getitem__(self, name: str):
        return self._v[ALIASES.get(name, name)]

    def get(self, name: str, default=None):
        return self._v.get(ALIASES.get(name, name), default)

    def items(self):
        return [(n, self[n]) for n in self.names()]

    def set(self, name: str, value) -> float:
        """Store `value` (integers rounded half away from zero, as ArduPilot's
        AP_Param::set_float) -> the value kept. Raises ParamError, the value unchanged,
        for an unknown name, a read-only parameter, NaN or infinity, and a value outside
        the parameter's safe bounds (ParamSpec.safe). A value outside the documented
        range but inside the safe bounds is stored: `range_warning` tells it."""
        spec = SPECS.get(name)
        if spec is None:
            raise ParamError(f"unknown parameter {name!r}")
        try:
            f = float(value)
        except (TypeError, ValueError):
            raise ParamError(f"parameter {name}: {value!r} is not a number") from None
        if spec.readonly:
            raise ParamError(f"Param write denied ({name})")     # ArduPilot's words
        if not math.isfinite(f):
            raise ParamError(f"{name} {_g(f)} refused: not a finite number")
        lo, hi = spec.safe
        if not lo <= f <= hi:
            if spec.arducopter:
                raise ParamError(f"{name} {_g(f)} refused: unsafe outside {_g(lo)}..{_g(hi)}")
            raise ParamError(f"parameter {name}: {value!r} outside [{spec.lo}, {spec.hi}]")
        kept = (math.floor(f + 0.5) if f >= 0 else math.ceil(f - 0.5)) if spec.kind is int else f
        self._v[ALIASES.get(name, name)] = kept
        self.version += 1
        return kept

    @staticmethod
    def range_warning(name: str, value) -> str | None:
        """The warning for a stored value outside the documented range, else None."""
        spec = SPECS.get(name)
        if spec is None or spec.lo <= value <= spec.hi:
            return None
        return f"{name} {_g(value)} outside {_g(spec.lo)}..{_g(spec.hi)}: stored"

    @classmethod
    def from_yaml(cls, path: str | Path) -> "Params":
        data = yaml.safe_load(Path(path).read_text()) or {}
        if not isinstance(data, dict):
            raise ParamError(f"{path}: expected a mapping NAME: value")
        try:
            return cls(data)
        except ParamError as e:
            raise ParamError(f"{path}: {e}") from None

    def to_dict(self) -> dict:
        return dict(self.items())
