"""Telemetry (docs/contract.md §4.2): the message builders, reading the measurement and
the stages' typed statuses (never their internals), and the stream rates of each link
in sim time: ArduCopter's stream groups (SRn_* parameters, REQUEST_DATA_STREAM) with
per-message overrides (SET_MESSAGE_INTERVAL). A new telemetry message: a builder here,
in `_builders`, and its group in GROUPS (or a default rate in UNGROUPED_RATES).

Every builder copes with any measurement (NaN, inf, values beyond a field's range):
integers go through `_i` (clamped to the field's type), and the wire's `fit` catches
anything else before packing (autopilot/mavlink/wire.py).
"""
from __future__ import annotations

import math

from ..common.frames import GRAVITY_MPS2, enu_to_ned, rates_enu_to_ned, yaw_enu_to_ned
from ..common.messages import (AVOID, COURSE, DONE, NO_PATH, PATH, FlyLeg, HoldAt, LandAt, MotorsIdle,
                               MotorsOff, TakeOff)
from ..common.modes import LandedState, Mode
from ..estimation.imu import ImuEstimate, VibeMeter, world_to_body
from ..mavlink.dialect import mav
from ..mavlink.items import seq_of
from ..mavlink.modes import CUSTOM_MODE
from ..mavlink.wire import clamp_int
from ..params import SR_DEFAULTS

VERSION = (4, 6, 0)   # reported as an ArduCopter-compatible flight_sw_version (DEV)

# ArduCopter 4.x's bits (GCS_MAVLINK_Copter::capabilities and the common ones) that uqh
# really serves: MISSION_FLOAT because legacy MISSION_ITEM is accepted and answered;
# FLIGHT_TERMINATION, SET_ATTITUDE_TARGET, TERRAIN and COMPASS_CALIBRATION are not, as uqh
# has no handler for them
CAPABILITIES = (mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT |
                mav.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT |
                mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT | mav.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT |
                mav.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE | mav.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY |
                mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT |
                mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED |
                mav.MAV_PROTOCOL_CAPABILITY_FTP)

M = mav
# ArduCopter's stream groups (GCS_MAVLink_Copter.cpp), restricted to what uqh sends;
# SRn_<GROUP> (Hz) sets every message of a group on link n, as REQUEST_DATA_STREAM does
GROUPS = {
    "RAW_SENS": (M.MAVLINK_MSG_ID_RAW_IMU, M.MAVLINK_MSG_ID_SCALED_PRESSURE),
    "EXT_STAT": (M.MAVLINK_MSG_ID_SYS_STATUS, M.MAVLINK_MSG_ID_MISSION_CURRENT, M.MAVLINK_MSG_ID_GPS_RAW_INT,
                 M.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT, M.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT),
    "RC_CHAN": (M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, M.MAVLINK_MSG_ID_RC_CHANNELS),
    "RAW_CTRL": (),
    "POSITION": (M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED),
    "EXTRA1": (M.MAVLINK_MSG_ID_ATTITUDE,),
    "EXTRA2": (M.MAVLINK_MSG_ID_VFR_HUD,),
    "EXTRA3": (M.MAVLINK_MSG_ID_SYSTEM_TIME, M.MAVLINK_MSG_ID_BATTERY_STATUS, M.MAVLINK_MSG_ID_EKF_STATUS_REPORT,
               M.MAVLINK_MSG_ID_VIBRATION),
    "PARAMS": (),        # the parameter list has its own pacing (parameters.py)
    "ADSB": (),
}
# uqh's defaults for SRn_* (Hz, params.py): the rates of the contract; ArduCopter's
# are 0 (its ground stations ask for streams at connect, as MAVProxy and Mission Planner do)
GROUP_DEFAULT_HZ = SR_DEFAULTS
GROUP_OF = {mid: g for g, mids in GROUPS.items() for mid in mids}
# REQUEST_DATA_STREAM's MAV_DATA_STREAM ids -> groups (0 = all but PARAMS)
DATA_STREAM_GROUP = {M.MAV_DATA_STREAM_RAW_SENSORS: "RAW_SENS", M.MAV_DATA_STREAM_EXTENDED_STATUS: "EXT_STAT",
                     M.MAV_DATA_STREAM_RC_CHANNELS: "RC_CHAN", M.MAV_DATA_STREAM_RAW_CONTROLLER: "RAW_CTRL",
                     M.MAV_DATA_STREAM_POSITION: "POSITION", M.MAV_DATA_STREAM_EXTRA1: "EXTRA1",
                     M.MAV_DATA_STREAM_EXTRA2: "EXTRA2", M.MAV_DATA_STREAM_EXTRA3: "EXTRA3"}
SR_LINKS = 4              # SR0_* .. SR3_*: the first four --gcs links
# streamed outside ArduCopter's groups (Hz of sim time); 0: on request only
UNGROUPED_RATES = {
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    M.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: 10.0,   # "xt_est": the EKF prediction of Eq. 5
    M.MAVLINK_MSG_ID_NAMED_VALUE_INT: 4.0,      # "avoid": 1 while a detour is flown, 2 no path, +4 safety layer
    M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 0.0,
    M.MAVLINK_MSG_ID_ATTITUDE_TARGET: 0.0,
    M.MAVLINK_MSG_ID_SCALED_IMU: 0.0,
}
# the default rate of each streamed message with the default SRn_* values (the contract)
DEFAULT_RATES = {**{mid: float(GROUP_DEFAULT_HZ[g]) for mid, g in GROUP_OF.items()},
                 **{k: v for k, v in UNGROUPED_RATES.items() if v > 0}}

AVOID_STATE = {PATH: 0, DONE: 0, AVOID: 1, NO_PATH: 2}
SAFETY_ACTING = 4        # "avoid" bit: the safety layer under the planner is limiting

_LANDED = {LandedState.ON_GROUND: mav.MAV_LANDED_STATE_ON_GROUND, LandedState.TAKEOFF: mav.MAV_LANDED_STATE_TAKEOFF,
           LandedState.IN_AIR: mav.MAV_LANDED_STATE_IN_AIR, LandedState.LANDING: mav.MAV_LANDED_STATE_LANDING}

# EKF_STATUS_REPORT flags
EKF_ATTITUDE = mav.EKF_ATTITUDE
EKF_GOOD_POSITION = (mav.EKF_VELOCITY_HORIZ | mav.EKF_VELOCITY_VERT | mav.EKF_POS_HORIZ_REL |
                     mav.EKF_POS_VERT_ABS | mav.EKF_PRED_POS_HORIZ_REL)
EKF_GOOD_ABSOLUTE = mav.EKF_POS_HORIZ_ABS | mav.EKF_PRED_POS_HORIZ_ABS
POS_GATE_M, VEL_GATE_MPS, YAW_GATE_RAD = 1.0, 1.0, 0.2   # EKF_STATUS_REPORT test-ratio scales

# the earth field the magnetometer fields model (no magnetometer is simulated): NED
# milligauss, about central Europe's
MAG_NED_MGAUSS = (220.0, 5.0, 420.0)
ISA_P0_PA, ISA_T0_C = 101325.0, 15.0

I16, U16, I32, U32 = (-32768, 32767), (0, 65535), (-2 ** 31, 2 ** 31 - 1), (0, 2 ** 32 - 1)


def _i(v, rng=I32) -> int:
    return clamp_int(v, *rng)


def _f(v: float) -> float:
    """A float for a message field: anything that is not a number becomes NaN."""
    try:
        return float(v)
    except (TypeError, ValueError, OverflowError):
        return math.nan


def _yaw(psi: float) -> float:
    """The paper's yaw -> MAVLink yaw; NaN when it is not a number (the frames helper
    needs a finite angle)."""
    return yaw_enu_to_ned(psi) if math.isfinite(psi) else math.nan


def _att(phi: float, theta: float, psi: float):
    return phi, -theta, _yaw(psi)


def _latlon(origin, x: float, y: float):
    if math.isfinite(x) and math.isfinite(y):
        return origin.to_latlon(x, y)
    return math.nan, math.nan


def _finite(*vals) -> bool:
    return all(math.isfinite(v) for v in vals)


def _deg7(v: float) -> int:
    return clamp_int(round(v * 1e7) if math.isfinite(v) else v, *I32)


def euler_to_quat(roll: float, pitch: float, yaw: float):
    """NED Euler angles (ZYX) -> quaternion (w, x, y, z); identity when not numbers."""
    if not _finite(roll, pitch, yaw):
        return 1.0, 0.0, 0.0, 0.0
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


def euler_rates_to_body(roll: float, pitch: float, droll: float, dpitch: float, dyaw: float):
    """NED Euler-angle rates -> body rates (p, q, r)."""
    if not _finite(roll, pitch):
        return math.nan, math.nan, math.nan
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    return droll - dyaw * sp, dpitch * cr + dyaw * cp * sr, dyaw * cp * cr - dpitch * sr


def isa_pressure_pa(alt_amsl_m: float) -> float:
    """The ICAO standard atmosphere's static pressure at an altitude (troposphere)."""
    h = min(max(alt_amsl_m, -1000.0), 11000.0)
    return ISA_P0_PA * (1.0 - 2.25577e-5 * h) ** 5.25588


class LinkRates:
    """The stream schedule of one link: group rates (SRn_*), per-message overrides."""

    def __init__(self, key, sr_index, params):
        self.key = key
        self.sr = sr_index
        self.group_hz = {}
        for g, d in GROUP_DEFAULT_HZ.items():
            v = params.get(f"SR{sr_index}_{g}") if sr_index is not None and sr_index < SR_LINKS else None
            self.group_hz[g] = float(v if v is not None else d)
        self.override: dict[int, float] = {}
        self.next: dict[int, float] = {}
        self.next_any = -math.inf
        self._active = None              # {msgid: period s} of what streams, cached

    def changed(self) -> None:
        self._active = None
        self.next_any = -math.inf

    def active(self, streamable) -> dict:
        if self._active is None:
            self._active = {mid: 1.0 / r for mid in streamable if (r := self.rate(mid)) > 0}
        return self._active

    def rate(self, mid: int) -> float:
        r = self.override.get(mid)
        if r is not None:
            return r
        g = GROUP_OF.get(mid)
        if g is not None:
            return self.group_hz[g]
        return UNGROUPED_RATES.get(mid, 0.0)



class Streams:
    """Builders and rates. `vs` is the VehicleServer (flight stack, origin, measurement)."""

    def __init__(self, vs):
        self.vs = vs
        self.links: dict = {}             # link key -> LinkRates
        self.next_any = -math.inf
        self.imu_est = ImuEstimate()
        self.imu_vibe = VibeMeter()       # from the simulator's ImuSample
        self._imu_seen = None
        self.errors: dict[int, int] = {}  # builder failures per message id
        self._builders = {
            M.MAVLINK_MSG_ID_HEARTBEAT: self.heartbeat,
            M.MAVLINK_MSG_ID_SYS_STATUS: self.sys_status,
            M.MAVLINK_MSG_ID_SYSTEM_TIME: self.system_time,
            M.MAVLINK_MSG_ID_ATTITUDE: self.attitude,
            M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self.local_position,
            M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self.global_position,
            M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: self.extended_sys_state,
            M.MAVLINK_MSG_ID_MISSION_CURRENT: self.mission_current,
            M.MAVLINK_MSG_ID_VFR_HUD: self.vfr_hud,
            M.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT: self.nav_controller,
            M.MAVLINK_MSG_ID_HOME_POSITION: self.home_position,
            M.MAVLINK_MSG_ID_BATTERY_STATUS: self.battery,
            M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: self.autopilot_version,
            M.MAVLINK_MSG_ID_GPS_RAW_INT: self.gps_raw,
            M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: self.xtrack_est,
            M.MAVLINK_MSG_ID_NAMED_VALUE_INT: self.avoid_state,
            M.MAVLINK_MSG_ID_EKF_STATUS_REPORT: self.ekf_status,
            M.MAVLINK_MSG_ID_RC_CHANNELS: self.rc_channels,
            M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: self.servo_output,
            M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: self.position_target_local,
            M.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT: self.position_target_global,
            M.MAVLINK_MSG_ID_ATTITUDE_TARGET: self.attitude_target,
            M.MAVLINK_MSG_ID_VIBRATION: self.vibration,
            M.MAVLINK_MSG_ID_RAW_IMU: self.raw_imu,
            M.MAVLINK_MSG_ID_SCALED_IMU: self.scaled_imu,
            M.MAVLINK_MSG_ID_SCALED_PRESSURE: self.scaled_pressure,
        }
        self.streamable = [mid for mid in self._builders
                           if mid not in (M.MAVLINK_MSG_ID_HEARTBEAT, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)]

    def builder(self, msgid: int):
        return self._builders.get(msgid)

    def build(self, msgid: int):
        """The message now, or None (not available yet, or its builder failed: the
        failure is counted and reported once by the server)."""
        b = self._builders.get(msgid)
        if b is None:
            return None
        try:
            return b()
        except Exception as e:               # a builder must never stop telemetry
            self.errors[msgid] = self.errors.get(msgid, 0) + 1
            self.vs.report_error(f"building message {msgid}", e)
            return None

    def observe(self, m) -> None:
        """Every measurement (for the derived IMU figures), and the simulator's IMU
        sample when there is one (vibration from the simulated accelerations)."""
        self.imu_est.update(m)
        s = self.vs.flight.imu          # (the sample itself: a status every step would cost the lockstep)
        if s is not None and s is not self._imu_seen:
            self._imu_seen = s
            self.imu_vibe.update(s.t, (s.ax_mps2, s.ay_mps2, s.az_mps2))

    # -- rates -----------------------------------------------------------------------------
    def add_link(self, key, sr_index) -> LinkRates:
        lr = LinkRates(key, sr_index, self.vs.p)
        self.links[key] = lr
        self.next_any = -math.inf
        return lr

    def link(self, key) -> LinkRates:
        lr = self.links.get(key)
        if lr is None:
            if None in self.links and len(self.links) == 1:
                return self.links[None]          # one unnamed link (tests, one-link use)
            lr = self.add_link(key, len(self.links))
        return lr

    def reset_rates(self) -> None:
        """At boot and reboot: every link's rates from its SRn_* parameters."""
        for key, lr in list(self.links.items()):
            self.links[key] = LinkRates(key, lr.sr, self.vs.p)
        self.next_any = -math.inf

    def set_interval(self, msgid: int, interval_us: float, link=None) -> bool:
        """SET_MESSAGE_INTERVAL on a link: < 0 stops, 0 the default rate, else the
        period (us)."""
        if msgid not in self._builders or msgid == M.MAVLINK_MSG_ID_HEARTBEAT:
            return False
        lr = self.link(link)
        if interval_us < 0:
            lr.override[msgid] = 0.0
        elif interval_us == 0:
            lr.override.pop(msgid, None)
        else:
            lr.override[msgid] = 1e6 / interval_us
        lr.next.pop(msgid, None)
        lr.changed()
        self.next_any = -math.inf
        return True

    def interval_us(self, msgid: int, link=None) -> int:
        if msgid == M.MAVLINK_MSG_ID_HEARTBEAT:
            return 1_000_000
        rate = self.link(link).rate(msgid) if msgid in self._builders else 0.0
        return clamp_int(1e6 / rate, 1, 2 ** 31 - 1) if rate > 0 else -1

    def request_data_stream(self, stream_id: int, rate_hz: int, start: bool, link=None):
        """REQUEST_DATA_STREAM: a group's rate (ALL: every group but PARAMS), replacing the
        per-message intervals of its messages -> [(group, Hz)] changed, or None for an
        unknown stream."""
        lr = self.link(link)
        hz = float(rate_hz) if start else 0.0
        if stream_id == M.MAV_DATA_STREAM_ALL:
            groups = [g for g in GROUPS if g != "PARAMS"]
        elif stream_id in DATA_STREAM_GROUP:
            groups = [DATA_STREAM_GROUP[stream_id]]
        else:
            return None
        for g in groups:
            lr.group_hz[g] = hz
            for mid in GROUPS[g]:
                lr.override.pop(mid, None)
                lr.next.pop(mid, None)
        lr.changed()
        self.next_any = -math.inf
        return [(g, hz) for g in groups]

    def due(self, t_sim: float):
        """The streamed messages due at sim time t_sim -> [(link key, message)]; a
        message due on several links is built once."""
        out = []
        if self.vs.meas is None or t_sim < self.next_any:
            return out
        if not self.links:
            self.add_link(None, 0)
        built = {}
        nxt_all = math.inf
        for key, lr in self.links.items():
            if t_sim >= lr.next_any:
                nxt_link = math.inf
                nexts = lr.next
                for mid, period in lr.active(self.streamable).items():
                    nxt = nexts.get(mid, -math.inf)
                    if t_sim >= nxt:
                        nxt = max(nxt + period, t_sim) if nxt > -math.inf else t_sim + period
                        nexts[mid] = nxt
                        msg = built[mid] if mid in built else built.setdefault(mid, self.build(mid))
                        if msg is not None:
                            out.append((key, msg))
                    if nxt < nxt_link:
                        nxt_link = nxt
                lr.next_any = nxt_link
            nxt_all = min(nxt_all, lr.next_any)
        self.next_any = nxt_all
        return out

    # -- builders --------------------------------------------------------------------------
    def _ms(self) -> int:
        return _i(self.vs.t_sim * 1000, U32) if math.isfinite(self.vs.t_sim) else 0

    def _us(self) -> int:
        return clamp_int(self.vs.t_sim * 1e6, 0, 2 ** 64 - 1) if math.isfinite(self.vs.t_sim) else 0

    def _st(self):
        """The flight stack's published status (flight.py FlightStatus)."""
        return self.vs.flight.status()

    def heartbeat(self):
        st = self._st().nav_status
        base = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mav.MAV_MODE_FLAG_STABILIZE_ENABLED
        if st.mode is not Mode.STABILIZE:
            base |= mav.MAV_MODE_FLAG_GUIDED_ENABLED
        if st.armed:
            base |= mav.MAV_MODE_FLAG_SAFETY_ARMED
        status = mav.MAV_STATE_ACTIVE if st.armed and not st.landed else mav.MAV_STATE_STANDBY
        return mav.MAVLink_heartbeat_message(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                             base, CUSTOM_MODE.get(st.mode, 0), status, 3)

    def sys_status(self):
        sensors = (mav.MAV_SYS_STATUS_SENSOR_3D_GYRO | mav.MAV_SYS_STATUS_SENSOR_3D_ACCEL |
                   mav.MAV_SYS_STATUS_SENSOR_3D_MAG | mav.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE |
                   mav.MAV_SYS_STATUS_SENSOR_GPS | mav.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS |
                   mav.MAV_SYS_STATUS_PREARM_CHECK)
        fs = self._st()
        nst = fs.nav_status
        healthy = sensors if self.vs.meas is not None else 0
        if not nst.prearm_ok:
            healthy &= ~mav.MAV_SYS_STATUS_PREARM_CHECK
        # the geofence: present with a fence to enforce, enabled with FENCE_ENABLE (or
        # DO_FENCE_ENABLE), healthy while not breached -- the health bit is set without a
        # fence too, as ArduPilot, else MAVProxy reports "fence breach" at connect
        if nst.fence_present:
            sensors |= mav.MAV_SYS_STATUS_GEOFENCE
        if not nst.fence_breached:
            healthy |= mav.MAV_SYS_STATUS_GEOFENCE
        # obstacle avoidance: present with exclusion zones, enabled with AVD_ENABLE,
        # unhealthy when no path was found (the vehicle then holds in LOITER)
        if fs.has_obstacles:
            sensors |= mav.MAV_SYS_STATUS_OBSTACLE_AVOIDANCE
            if not nst.no_path:
                healthy |= mav.MAV_SYS_STATUS_OBSTACLE_AVOIDANCE
        p = self.vs.p
        enabled = sensors if p["AVD_ENABLE"] or p["AVOID_ENABLE"] & 1 else \
            sensors & ~mav.MAV_SYS_STATUS_OBSTACLE_AVOIDANCE
        if not nst.fence_enabled:
            enabled &= ~mav.MAV_SYS_STATUS_GEOFENCE
        v, amps, _mah, rem = self._battery()
        return mav.MAVLink_sys_status_message(sensors, enabled, healthy, 200, _i(v * 1000, U16),
                                              _i(amps * 100, I16), _i(rem, (-1, 100)), 0, 0, 0, 0, 0, 0)

    def _battery(self):
        """(volts, amps, consumed mAh, % remaining): the simulator's measurement
        (FlightStatus.battery, BatteryState) when it sends one, else the endpoint's estimate."""
        s = self._st().battery
        if s is not None:
            return s.voltage_v, s.current_a, s.consumed_mah, s.remaining_pct
        b = self.vs.battery
        v, rem = b.state()
        return v, b.current_a(), b.consumed_mah, rem

    def system_time(self):
        vs = self.vs
        off = getattr(vs, "unix_offset", None)
        unix_us = 0 if off is None else clamp_int((vs.wall + off) * 1e6, 0, 2 ** 64 - 1)
        return mav.MAVLink_system_time_message(unix_us, self._ms())

    def battery(self):
        v, amps, mah, rem = self._battery()
        cells = [_i(v * 1000 / 3, U16)] * 3 + [65535] * 7
        return mav.MAVLink_battery_status_message(0, mav.MAV_BATTERY_FUNCTION_ALL, mav.MAV_BATTERY_TYPE_LIPO,
                                                  32767, cells, _i(amps * 100, I16),
                                                  _i(mah), -1, _i(rem, (-1, 100)))

    def attitude(self):
        m = self.vs.meas
        if m is None:
            return None
        r, p, y = _att(m.phi, m.theta, m.psi)
        rr, pr, yr = rates_enu_to_ned(m.phi_rate, m.theta_rate, m.psi_rate)
        return mav.MAVLink_attitude_message(self._ms(), r, p, y, rr, pr, yr)

    def local_position(self):
        m = self.vs.meas
        if m is None:
            return None
        x, y, z = enu_to_ned(m.x, m.y, m.z)
        vx, vy, vz = enu_to_ned(m.vx, m.vy, m.vz)
        return mav.MAVLink_local_position_ned_message(self._ms(), x, y, z, vx, vy, vz)

    def global_position(self):
        vs = self.vs
        m = vs.meas
        if vs.origin is None or m is None:
            return None
        lat, lon = _latlon(vs.origin, m.x, m.y)
        vx, vy, vz = enu_to_ned(m.vx, m.vy, m.vz)
        hdg = _i(round(math.degrees(_yaw(m.psi)) * 100) % 36000 if math.isfinite(m.psi) else 65535, U16)
        return mav.MAVLink_global_position_int_message(
            self._ms(), _deg7(lat), _deg7(lon), _i(_round((vs.origin.alt_m + m.z) * 1000)),
            _i(_round((m.z - self._st().nav.home[2]) * 1000)), _i(vx * 100, I16), _i(vy * 100, I16),
            _i(vz * 100, I16), hdg)

    def gps_raw(self):
        vs = self.vs
        m = vs.meas
        if vs.origin is None or m is None:
            return None
        lat, lon = _latlon(vs.origin, m.x, m.y)
        course = math.atan2(m.vy, m.vx)
        cog = round(math.degrees(_yaw(course)) * 100) % 36000 if math.isfinite(course) else 65535
        fix = mav.GPS_FIX_TYPE_3D_FIX if m.pos_valid else mav.GPS_FIX_TYPE_NO_FIX
        return mav.MAVLink_gps_raw_int_message(self._us(), fix, _deg7(lat), _deg7(lon),
                                               _i(_round((vs.origin.alt_m + m.z) * 1000)),
                                               80, 120, _i(math.hypot(m.vx, m.vy) * 100, U16), _i(cog, U16),
                                               12 if m.pos_valid else 0)

    def extended_sys_state(self):
        st = self._st().nav_status
        return mav.MAVLink_extended_sys_state_message(mav.MAV_VTOL_STATE_UNDEFINED,
                                                      _LANDED.get(st.landed_state, mav.MAV_LANDED_STATE_UNDEFINED))

    def mission_current(self):
        """As GCS_MAVLINK::send_mission_current: total the items without home (the last
        one's seq), mission_state from AP_Mission's state (never PAUSED: ArduPilot has no
        such state), mission_mode 1 in AUTO only (Copter's current_mode_requires_mission)."""
        fs = self._st()
        nav = fs.nav
        n = nav.mission_count
        seq = seq_of(nav.mission_index) if n else 0
        if n == 0:
            state = mav.MISSION_STATE_NO_MISSION
        elif fs.mission_completed:
            state = mav.MISSION_STATE_COMPLETE
        elif nav.mission_active:
            state = mav.MISSION_STATE_ACTIVE
        else:                                   # uploaded, or stopped by leaving AUTO
            state = mav.MISSION_STATE_NOT_STARTED
        return mav.MAVLink_mission_current_message(_i(seq, U16), _i(n, U16), state,
                                                   1 if nav.mode is Mode.AUTO else 0)

    def vfr_hud(self):
        vs = self.vs
        m = vs.meas
        if m is None:
            return None
        U = math.hypot(m.vx, m.vy)
        hdg = _i(round(math.degrees(_yaw(m.psi))) % 360 if math.isfinite(m.psi) else 0, I16)
        thr = _i(_round(100 * sum(self._st().control.pwm) / 4), U16)
        alt = (vs.origin.alt_m if vs.origin else 0.0) + m.z
        return mav.MAVLink_vfr_hud_message(U, U, hdg, thr, alt, m.vz)

    def nav_controller(self):
        vs = self.vs
        m = vs.meas
        if m is None:
            return None
        fs = self._st()
        g = fs.guidance
        c = fs.control
        wp_dist = 0
        target = math.degrees(_yaw(c.psi_d))
        leg = g.leg
        if leg is not None and isinstance(fs.nav.target, FlyLeg):
            wp_dist = _i(math.hypot(leg.x1 - m.x, leg.y1 - m.y), U16)
            target = math.degrees(_yaw(math.atan2(leg.y1 - m.y, leg.x1 - m.x)))
        xtrack = leg.xtrack(m.x, m.y) if leg is not None else 0.0
        return mav.MAVLink_nav_controller_output_message(
            math.degrees(c.phi_d), math.degrees(-c.theta_d), _i(_round(math.degrees(_yaw(c.psi_d))), I16),
            _i(_round(target), I16), wp_dist, g.z_target_m - m.z, fs.nav.speed_mps - math.hypot(m.vx, m.vy),
            xtrack)

    def xtrack_est(self):
        g = self._st().guidance
        if g.leg is None:
            return None
        return mav.MAVLink_named_value_float_message(self._ms(), b"xt_est", g.eps_hat_m)

    def avoid_state(self):
        """NAMED_VALUE_INT "avoid": 0 on the leg, 1 on a detour, 2 no path; + 4 while
        the safety layer limits the velocity (AVOID_*, within the last second)."""
        fs = self._st()
        st = AVOID_STATE.get(fs.guidance.follow, 0) if isinstance(fs.nav.target, FlyLeg) else 0
        if fs.nav.no_path:
            st = 2
        if fs.safety_acting:
            st |= SAFETY_ACTING
        return mav.MAVLink_named_value_int_message(self._ms(), b"avoid", st)

    def home_position(self):
        vs = self.vs
        if vs.origin is None:
            return None
        o = vs.origin
        hx, hy, hz = self._st().nav.home
        lat, lon = _latlon(o, hx, hy)
        n, e, d = enu_to_ned(hx, hy, hz)
        return mav.MAVLink_home_position_message(_deg7(lat), _deg7(lon), _i(_round((o.alt_m + hz) * 1000)), n, e, d,
                                                 [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, self._us())

    def autopilot_version(self):
        major, minor, patch = VERSION
        sw = (major << 24) | (minor << 16) | (patch << 8) | mav.FIRMWARE_VERSION_TYPE_DEV
        return mav.MAVLink_autopilot_version_message(CAPABILITIES, sw, 0, 0, 0, b"uqh00000", b"\0" * 8,
                                                     b"\0" * 8, 0, 0, 0x0155C1D0, b"\0" * 18)

    # -- estimator, RC, outputs, targets -----------------------------------------------------
    def ekf_status(self):
        """The estimator's state as EKF_STATUS_REPORT flags: attitude always measured;
        velocity and position (relative; absolute once the origin is known) while the
        simulator sends them (Measurement.pos_valid), constant-position mode while not.
        Test ratios from the residuals of a constant-velocity prediction."""
        vs = self.vs
        m = vs.meas
        if m is None:
            return mav.MAVLink_ekf_status_report_message(mav.EKF_UNINITIALIZED, 0, 0, 0, 0, 0, 0)
        flags = EKF_ATTITUDE
        if m.pos_valid:
            flags |= EKF_GOOD_POSITION
            if vs.origin is not None:
                flags |= EKF_GOOD_ABSOLUTE
        else:
            flags |= mav.EKF_CONST_POS_MODE
        e = self.imu_est
        return mav.MAVLink_ekf_status_report_message(
            flags, math.sqrt(e.vel_res2) / VEL_GATE_MPS, math.sqrt(e.pos_res2) / POS_GATE_M,
            math.sqrt(e.pos_res2) / POS_GATE_M, math.sqrt(e.yaw_res2) / YAW_GATE_RAD, 0.0, 0.0)

    def rc_channels(self):
        """No RC receiver in uqh's SITL: as ArduCopter with no RC input, no valid channels
        (chancount 0, values 0) and the RSSI unknown (255)."""
        return mav.MAVLink_rc_channels_message(self._ms(), 0, *([0] * 18), 255)

    def servo_output(self):
        """The four rotor commands as PWM: 1000 us (0) .. 2000 us (uc_max), servo 1..4."""
        pwm = self._st().pwm
        us = [_i(1000 + 1000 * min(max(_f(u), 0.0), 1.0) if math.isfinite(_f(u)) else 1000, U16) for u in pwm]
        return mav.MAVLink_servo_output_raw_message(_i(self.vs.t_sim * 1e6 if math.isfinite(self.vs.t_sim) else 0,
                                                       U32) & 0xFFFFFFFF, 0, *us, *([0] * (16 - len(us))))

    def _target(self):
        """(x, y, z) ENU of the navigator's destination, the setpoint's velocity (ENU),
        vertical rate, yaw -> or None when the motors are off or idle."""
        vs = self.vs
        fs = self._st()
        tgt = fs.nav.target
        if isinstance(tgt, (MotorsOff, MotorsIdle)) or vs.meas is None:
            return None
        sp = fs.setpoint
        if isinstance(tgt, FlyLeg):
            x, y = tgt.x1_m, tgt.y1_m
        elif isinstance(tgt, (TakeOff, HoldAt)):
            x, y = tgt.x_m, tgt.y_m
        elif isinstance(tgt, LandAt):
            x, y = tgt.x_m, tgt.y_m
        else:
            x, y = vs.meas.x, vs.meas.y
        if sp.horizontal == COURSE:
            vx, vy = sp.speed_mps * math.cos(sp.course_rad), sp.speed_mps * math.sin(sp.course_rad)
        else:
            vx, vy = sp.vx_mps, sp.vy_mps
        return x, y, sp.z_m, vx, vy, sp.vz_mps, sp.yaw_rad

    # position, velocity and yaw used; acceleration, force and yaw rate ignored
    TARGET_MASK = (mav.POSITION_TARGET_TYPEMASK_AX_IGNORE | mav.POSITION_TARGET_TYPEMASK_AY_IGNORE |
                   mav.POSITION_TARGET_TYPEMASK_AZ_IGNORE | mav.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)

    def position_target_local(self):
        t = self._target()
        if t is None:
            return None
        x, y, z, vx, vy, vz, yaw = t
        n, e, d = enu_to_ned(x, y, z)
        vn, ve, vd = enu_to_ned(vx, vy, vz)
        return mav.MAVLink_position_target_local_ned_message(self._ms(), mav.MAV_FRAME_LOCAL_NED, self.TARGET_MASK,
                                                             n, e, d, vn, ve, vd, 0, 0, 0, _yaw(yaw), 0)

    def position_target_global(self):
        t = self._target()
        if t is None or self.vs.origin is None:
            return None
        x, y, z, vx, vy, vz, yaw = t
        lat, lon = _latlon(self.vs.origin, x, y)
        vn, ve, vd = enu_to_ned(vx, vy, vz)
        return mav.MAVLink_position_target_global_int_message(
            self._ms(), mav.MAV_FRAME_GLOBAL_INT, self.TARGET_MASK, _deg7(lat), _deg7(lon), self.vs.origin.alt_m + z,
            vn, ve, vd, 0, 0, 0, _yaw(yaw), 0)

    def attitude_target(self):
        """Control's attitude targets (ControlStatus) as a quaternion and the collective
        thrust as 0..1 of the four rotors' maximum; body rates ignored."""
        vs = self.vs
        if vs.meas is None:
            return None
        c = self._st().control
        q = euler_to_quat(*_att(c.phi_d, c.theta_d, c.psi_d))
        p = vs.p
        umax = 4.0 * p["VEH_KM"] * p["VEH_UC_MAX"]
        thrust = min(max(c.uz_N / umax, 0.0), 1.0) if math.isfinite(c.uz_N) else 0.0
        mask = (mav.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE | mav.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE |
                mav.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE)
        return mav.MAVLink_attitude_target_message(self._ms(), mask, list(q), 0, 0, 0, thrust)

    # -- inertial and air data (the simulator's ImuSample, else derived) ----------------------
    def _imu(self):
        """(accel body m/s^2, gyro body rad/s, pressure Pa, temperature C) from the
        simulator's ImuSample when it sends one, else derived from the measurement."""
        vs = self.vs
        m = vs.meas
        if m is None:
            return None
        s = self._st().imu
        if s is not None:
            return ((s.ax_mps2, s.ay_mps2, s.az_mps2), (s.gx_radps, s.gy_radps, s.gz_radps), s.pressure_pa,
                    s.temperature_c)
        r, p, _y = _att(m.phi, m.theta, m.psi)
        dr, dp, dy = rates_enu_to_ned(m.phi_rate, m.theta_rate, m.psi_rate)
        alt = (vs.origin.alt_m if vs.origin else 0.0) + m.z
        temp = ISA_T0_C - 0.0065 * min(max(alt, -1000.0), 11000.0) if math.isfinite(alt) else ISA_T0_C
        return (self.imu_est.specific_force_body(m), euler_rates_to_body(r, p, dr, dp, dy),
                isa_pressure_pa(alt) if math.isfinite(alt) else ISA_P0_PA, temp)

    def _mag(self):
        m = self.vs.meas
        r, p, y = _att(m.phi, m.theta, m.psi)
        return world_to_body(MAG_NED_MGAUSS, r, p, y)

    def _imu_fields(self):
        imu = self._imu()
        if imu is None:
            return None
        acc, gyro, _p, temp = imu
        mg = [_i(a * 1000.0 / GRAVITY_MPS2, I16) for a in acc]
        mrad = [_i(g * 1000.0, I16) for g in gyro]
        mag = [_i(v, I16) for v in self._mag()]
        return mg, mrad, mag, _i(_round(temp * 100), I16)

    def raw_imu(self):
        f = self._imu_fields()
        if f is None:
            return None
        mg, mrad, mag, temp = f
        return mav.MAVLink_raw_imu_message(self._us(), *mg, *mrad, *mag, 0, temp)

    def scaled_imu(self):
        f = self._imu_fields()
        if f is None:
            return None
        mg, mrad, mag, temp = f
        return mav.MAVLink_scaled_imu_message(self._ms(), *mg, *mrad, *mag, temp)

    def scaled_pressure(self):
        imu = self._imu()
        if imu is None:
            return None
        _a, _g, pressure, temp = imu
        return mav.MAVLink_scaled_pressure_message(self._ms(), pressure / 100.0, 0.0, _i(_round(temp * 100), I16), 0)

    def vibration(self):
        vs = self.vs
        if vs.meas is None:
            return None
        meter = self.imu_vibe if self._st().imu is not None else self.imu_est.vibe
        vib = meter.value()
        return mav.MAVLink_vibration_message(self._us(), *vib, 0, 0, 0)


def _round(v):
    return round(v) if isinstance(v, float) and math.isfinite(v) else v
