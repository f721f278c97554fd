"""Telemetry (docs/contract.md §4.2): the message builders, reading the measurement and
the flight stack's published status (flight.py FlightStatus, never its internals); the
stream rates of each link are rates.py's. A new telemetry message: a builder here (or in
inertial_messages.py, target_messages.py), in `_builders`, and its group in rates.py
GROUPS (or a default rate in UNGROUPED_RATES).

Every builder copes with any measurement (NaN, inf, values beyond a field's range):
integers go through `_i` (clamped to the field's type), and the wire's `fit` catches
anything else before packing (autopilot/mavlink/wire.py).
"""
from __future__ import annotations

import math

from ..common.frames import enu_to_ned, rates_enu_to_ned
from ..common.messages import AVOID, DONE, NO_PATH, PATH, FlyLeg
from ..common.modes import LandedState, Mode
from ..estimation.imu import world_to_body  # noqa: F401 (re-exported: its old home)
from ..mavlink.dialect import mav
from ..mavlink.items import seq_of
from ..mavlink.modes import CUSTOM_MODE
from ..mavlink.wire import clamp_int
from .fields import I16, U16, U32, MessageBuilder, _att, _deg7, _f, _i, _latlon, _round, _yaw
from .fields import euler_rates_to_body, euler_to_quat, isa_pressure_pa  # noqa: F401 (re-exported: their old home)
from .inertial_messages import InertialMessages
from .proximity_messages import ProximityMessages
from .rates import (DATA_STREAM_GROUP, DEFAULT_RATES, GROUP_DEFAULT_HZ, GROUP_OF, GROUPS, SR_LINKS,  # noqa: F401 (re-exported)
                    UNGROUPED_RATES, LinkRates, StreamSchedule)
from .target_messages import TargetMessages

M = mav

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


AVOID_STATE = {PATH: 0, DONE: 0, AVOID: 1, NO_PATH: 2}
SAFETY_ACTING = 4        # "avoid" bit: the safety layer under the planner is limiting

_LANDED = {LandedState.ON_GROUND: mav.MAV_LANDED_STATE_ON_GROUND, LandedState.TAKEOFF: mav.MAV_LANDED_STATE_TAKEOFF,
           LandedState.IN_AIR: mav.MAV_LANDED_STATE_IN_AIR, LandedState.LANDING: mav.MAV_LANDED_STATE_LANDING}

class Streams(MessageBuilder):
    """The telemetry of the links: the message builders (here, inertial_messages.py,
    target_messages.py) and the stream schedule (rates.py, `schedule`), kept apart.
    `vs` is the VehicleServer (measurement, origin, sim time, the flight stack's status)."""

    def __init__(self, vs):
        super().__init__(vs)
        self.inertial = InertialMessages(vs)
        self.targets = TargetMessages(vs)
        self.errors: dict[int, int] = {}  # builder failures per message id
        i, tg, px = self.inertial, self.targets, ProximityMessages(vs)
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
            M.MAVLINK_MSG_ID_EKF_STATUS_REPORT: i.ekf_status,
            M.MAVLINK_MSG_ID_RC_CHANNELS: self.rc_channels,
            M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: self.servo_output,
            M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: tg.position_target_local,
            M.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT: tg.position_target_global,
            M.MAVLINK_MSG_ID_ATTITUDE_TARGET: tg.attitude_target,
            M.MAVLINK_MSG_ID_VIBRATION: i.vibration,
            M.MAVLINK_MSG_ID_RAW_IMU: i.raw_imu,
            M.MAVLINK_MSG_ID_SCALED_IMU: i.scaled_imu,
            M.MAVLINK_MSG_ID_SCALED_PRESSURE: i.scaled_pressure,
            M.MAVLINK_MSG_ID_OBSTACLE_DISTANCE: px.obstacle_distance,
            M.MAVLINK_MSG_ID_DISTANCE_SENSOR: px.distance_sensor,
            M.MAVLINK_MSG_ID_ADSB_VEHICLE: px.adsb_vehicle,
        }
        self.streamable = [mid for mid in self._builders
                           if mid not in (M.MAVLINK_MSG_ID_HEARTBEAT, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)]
        self.schedule = StreamSchedule(lambda: vs.p, self._builders, self.streamable)
        # the schedule's interface, as the server and the commands use it
        sc = self.schedule
        self.add_link, self.link, self.reset_rates = sc.add_link, sc.link, sc.reset_rates
        self.set_interval, self.interval_us, self.request_data_stream = \
            sc.set_interval, sc.interval_us, sc.request_data_stream
        self.observe, self.ekf_status = self.inertial.observe, self.inertial.ekf_status

    @property
    def links(self) -> dict:
        return self.schedule.links

    @property
    def next_any(self) -> float:
        return self.schedule.next_any

    def due(self, t_sim: float):
        """The streamed messages due at sim time t_sim -> [(link key, message)] (none
        before the first measurement)."""
        if self.vs.meas is None:
            return []
        return self.schedule.due(t_sim, self.build)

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

    # -- builders --------------------------------------------------------------------------
    def heartbeat(self):
        st = self.vs.flight.nav_status()
        base = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mav.MAV_MODE_FLAG_STABILIZE_ENABLED
        if st.mode is not Mode.STABILIZE and st.mode is not Mode.ALT_HOLD:   # (ArduCopter: position control on)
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
        nst = self.vs.flight.nav_status()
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
        st = self.vs.flight.nav_status()
        return mav.MAVLink_extended_sys_state_message(mav.MAV_VTOL_STATE_UNDEFINED,
                                                      _LANDED.get(st.landed_state, mav.MAV_LANDED_STATE_UNDEFINED))

    def mission_current(self):
        """As GCS_MAVLINK::send_mission_current: seq 0 while no NAV command is loaded (an
        upload not yet started nor made current: AP_Mission::get_current_nav_index), total
        the items without home (the last one's seq), mission_state from AP_Mission's state
        (never PAUSED: ArduPilot has no such state), mission_mode 1 in AUTO only (Copter's
        current_mode_requires_mission)."""
        fs = self._st()
        nav = fs.nav
        n = nav.mission_count
        seq = seq_of(nav.mission_index) if n and nav.mission_loaded else 0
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

    def rc_channels(self):
        """The 18 channels of the simulated transmitter with the ground station's overrides
        (autopilot/radio.py); the RSSI 254: the simulated receiver always has its signal."""
        ch = self.vs.flight.rc_channels()
        return mav.MAVLink_rc_channels_message(self._ms(), len(ch), *ch, 254)

    def servo_output(self):
        """The four rotor commands as PWM: 1000 us (0) .. 2000 us (uc_max), servo 1..4."""
        pwm = self._st().pwm
        us = [_i(1000 + 1000 * min(max(_f(u), 0.0), 1.0) if math.isfinite(_f(u)) else 1000, U16) for u in pwm]
        return mav.MAVLink_servo_output_raw_message(_i(self.vs.t_sim * 1e6 if math.isfinite(self.vs.t_sim) else 0,
                                                       U32) & 0xFFFFFFFF, 0, *us, *([0] * (16 - len(us))))
