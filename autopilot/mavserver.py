"""The vehicle's MAVLink endpoint towards ground stations, sans-IO.

    handle(msg, link, peer, now_wall) -> [(link, peer | None, msg)]   (None: all peers)
    poll(now_wall)                     -> [(link, peer | None, msg)]   streams, timeouts, events

Identity, streams (SET_MESSAGE_INTERVAL, in sim time), commands with COMMAND_ACK,
parameters, the mission/fence server, FTP NAK, signing policy and persistence. The
flight stack is stepped by the process with sensor data; this object only reads it
and commands it.
"""
from __future__ import annotations

import json
import math
import os
import struct
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mav

from .flight import (GUIDED, LAND, LOITER, MODE_NAMES, SEV_INFO, SEV_WARNING, FlightStack)
from .frames import GeoOrigin, attitude_enu_to_ned, enu_to_ned, ned_to_enu, rates_enu_to_ned, yaw_enu_to_ned
from .mavitems import (FENCE, MISSION, Item, fence_to_obstacles, home_item, mission_to_enu,
                       validate_fence, validate_mission)
from .missionproto import ACCEPTED, MissionServer
from .params import ParamError, Params

VERSION = (4, 6, 0)   # reported as an ArduCopter-compatible flight_sw_version (DEV)

CAPABILITIES = (mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT |
                mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT | mav.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT |
                mav.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE |
                mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT |
                mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED)

# default stream rates (Hz of sim time)
DEFAULT_RATES = {
    mav.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    mav.MAVLINK_MSG_ID_ATTITUDE: 10.0,
    mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 10.0,
    mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 10.0,
    mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    mav.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
    mav.MAVLINK_MSG_ID_VFR_HUD: 4.0,
    mav.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT: 4.0,
    mav.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    mav.MAVLINK_MSG_ID_BATTERY_STATUS: 1.0,
    mav.MAVLINK_MSG_ID_GPS_RAW_INT: 1.0,
    mav.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: 10.0,   # "xt_est": the EKF prediction of Eq. 5
}

# messages that change the vehicle: refused unsigned when a signing key is set
GUARDED = {"COMMAND_LONG", "COMMAND_INT", "PARAM_SET", "MISSION_COUNT", "MISSION_ITEM",
           "MISSION_ITEM_INT", "MISSION_CLEAR_ALL", "MISSION_SET_CURRENT", "SET_MODE",
           "SET_POSITION_TARGET_GLOBAL_INT", "SET_POSITION_TARGET_LOCAL_NED", "SETUP_SIGNING"}

FORCE_ARM_MAGIC = 21196


class Storage:
    """Mission, fence, parameters and signing key in one folder (JSON)."""

    def __init__(self, folder: str | os.PathLike | None):
        self.dir = Path(folder) if folder else None
        if self.dir:
            self.dir.mkdir(parents=True, exist_ok=True)

    def load(self, name: str, default):
        if not self.dir or not (self.dir / name).exists():
            return default
        try:
            return json.loads((self.dir / name).read_text())
        except (OSError, ValueError):
            return default

    def save(self, name: str, data) -> None:
        if not self.dir:
            return
        tmp = self.dir / f".{name}.tmp"
        tmp.write_text(json.dumps(data, indent=1))
        os.replace(tmp, self.dir / name)   # atomic: a crash never leaves half a file


class VehicleServer:
    def __init__(self, fs: FlightStack, storage: Storage | None = None, sysid: int = 1,
                 compid: int = 1, signing_key: bytes | None = None):
        self.fs = fs
        self.p: Params = fs.p
        self.storage = storage or Storage(None)
        self.sysid, self.compid = sysid, compid
        self.origin: GeoOrigin | None = None
        self.items = {MISSION: [], FENCE: []}
        self.inclusion = []
        self.rates = dict(DEFAULT_RATES)
        self._next = {}
        self._next_any = -math.inf
        self.t_sim = 0.0
        self._hb_wall = -math.inf
        self._hb_sim = -math.inf
        self.meas = None
        self.missions = MissionServer(self)
        self.signing_key = signing_key
        self._param_queue = []
        self.boot_wall = None
        self.battery_mah = 0.0
        self._load()

    # -- persistence ----------------------------------------------------------------------
    def _load(self):
        st = self.storage
        for k, v in st.load("params.json", {}).items():
            try:
                self.p.set(k, v)
            except ParamError:
                pass
        self.items[MISSION] = [Item.from_json(d) for d in st.load("mission.json", [])]
        self.items[FENCE] = [Item.from_json(d) for d in st.load("fence.json", [])]
        if self.signing_key is None and st.load("signing.json", None):
            self.signing_key = bytes.fromhex(st.load("signing.json", {})["key"])

    def _save_params(self):
        defaults = Params(vehicle=None)
        changed = {k: v for k, v in self.p.items() if defaults[k] != v}
        self.storage.save("params.json", changed)

    # -- the store protocol of MissionServer -------------------------------------------------
    def commit(self, mission_type: int, items):
        items = list(items)
        if mission_type == MISSION:
            if len(items) <= 1:
                items = []     # only item 0 (home) means empty (ArduPilot, MAVSDK clear)
            res, text = validate_mission(items)
        elif mission_type == FENCE:
            res, text = validate_fence(items)
        else:
            return mav.MAV_MISSION_UNSUPPORTED, f"mission type {mission_type}"
        if res != ACCEPTED:
            return res, text
        items = [Item(**{**it.__dict__, "seq": i, "mission_type": mission_type}) for i, it in enumerate(items)]
        self.items[mission_type] = items
        self.storage.save("mission.json" if mission_type == MISSION else "fence.json",
                          [it.to_json() for it in items])
        self._apply(mission_type)
        what = "mission" if mission_type == MISSION else "fence"
        n = max(len(items) - 1, 0) if mission_type == MISSION else len(items)
        self.fs._text(SEV_INFO, f"{what} received: {n} items" if items else f"{what} cleared")
        return ACCEPTED, ""

    def items_of(self, mission_type: int):
        if mission_type == MISSION:
            return [self._home_item()] + self.items[MISSION][1:] if self.items[MISSION] else [self._home_item()]
        return self.items.get(mission_type, [])

    def _home_item(self) -> Item:
        o = self.origin or GeoOrigin(0, 0, 0)
        lat, lon = o.to_latlon(self.fs.home[0], self.fs.home[1])
        return home_item(o, lat, lon, o.alt_m + self.fs.home[2])

    def _apply(self, mission_type: int):
        if self.origin is None:
            return
        if mission_type == MISSION:
            self.fs.set_mission(mission_to_enu(self.items[MISSION], self.origin) if self.items[MISSION] else [])
        else:
            exc, inc = fence_to_obstacles(self.items[FENCE], self.origin)
            self.inclusion = inc
            self.fs.set_fence(exc)

    # -- from the sim link ------------------------------------------------------------------------
    def set_origin(self, lat: float, lon: float, alt: float) -> None:
        o = self.origin
        if o is not None and (o.lat_deg, o.lon_deg, o.alt_m) == (lat, lon, alt):
            return
        self.origin = GeoOrigin(lat, lon, alt)
        self._apply(MISSION)
        self._apply(FENCE)

    def on_measurement(self, m) -> None:
        """After the flight stack stepped on m (sim time m.t)."""
        if self.meas is not None:
            dt = m.t - self.meas.t
            amps = self._current_a()
            self.battery_mah += amps * dt / 3.6
        self.meas = m
        self.t_sim = m.t

    def _current_a(self) -> float:
        # a simple battery: current proportional to the commanded thrust
        return 1.0 + 40.0 * sum(self.fs.pwm) / 4.0

    # -- GCS messages ----------------------------------------------------------------------------
    def handle(self, m, link, peer, now: float):
        t = m.get_type()
        if t == "BAD_DATA":
            return []
        tsys = getattr(m, "target_system", None)
        if tsys not in (None, 0, self.sysid):
            return []
        out = []

        def reply(msg):
            out.append((link, peer, msg))

        if self.signing_key is not None and t in GUARDED and not m.get_signed():
            self.fs._text(SEV_WARNING, f"unsigned {t} refused (signing is on)")
            if t in ("COMMAND_LONG", "COMMAND_INT"):
                reply(self._ack(m.command, mav.MAV_RESULT_DENIED, m))
            elif t in ("MISSION_COUNT", "MISSION_CLEAR_ALL"):
                reply(mav.MAVLink_mission_ack_message(m.get_srcSystem(), m.get_srcComponent(),
                                                      mav.MAV_MISSION_DENIED, getattr(m, "mission_type", 0)))
            elif t == "PARAM_SET":
                name = _pname(m.param_id)
                if self.p.spec(name):
                    reply(self._param_value(name))
            return out
        if t == "HEARTBEAT":
            return []
        if self.fs.events or self.missions.events:
            self._next_any = -math.inf
        if t in ("COMMAND_LONG", "COMMAND_INT"):
            after = []    # a requested message follows its COMMAND_ACK
            res = self._command(m, t == "COMMAND_INT", after.append)
            reply(self._ack(m.command, res, m))
            for msg in after:
                reply(msg)
        elif t.startswith("MISSION_") and t not in ("MISSION_SET_CURRENT",):
            out += [(link, pp, msg) for pp, msg in self.missions.handle(m, peer, now)]
        elif t == "MISSION_SET_CURRENT":
            if 1 <= m.seq <= len(self.fs.mission):
                self.fs.seq = m.seq - 1
                if self.fs.mode == 3 and self.fs.armed and not self.fs.landed:
                    self.fs._start_item(m.seq - 1)
            reply(self._mission_current())
        elif t == "PARAM_REQUEST_LIST":
            self._param_queue = [(link, peer, n) for n in self.p.names()]
        elif t == "PARAM_REQUEST_READ":
            names = self.p.names()
            name = _pname(m.param_id)
            if m.param_index >= 0:
                if m.param_index < len(names):
                    reply(self._param_value(names[m.param_index]))
            elif self.p.spec(name):
                reply(self._param_value(name))
        elif t == "PARAM_SET":
            name = _pname(m.param_id)
            if self.p.spec(name):
                try:
                    self.p.set(name, m.param_value)
                    self._save_params()
                except ParamError as e:
                    self.fs._text(SEV_WARNING, str(e))
                out.append((link, None, self._param_value(name)))
        elif t == "SET_MODE":
            if self.fs.set_mode(int(m.custom_mode)):
                pass
        elif t == "SET_POSITION_TARGET_GLOBAL_INT":
            if self.origin is not None and self.fs.mode == GUIDED:
                x, y = self.origin.to_enu(m.lat_int * 1e-7, m.lon_int * 1e-7)
                alt = m.alt if m.coordinate_frame in (3, 6) else m.alt - self.origin.alt_m
                self.fs.goto(x, y, alt)
        elif t == "SET_POSITION_TARGET_LOCAL_NED":
            if self.fs.mode == GUIDED:
                x, y, z = ned_to_enu(m.x, m.y, m.z)
                self.fs.goto(x, y, z - self.fs.home[2])
        elif t == "FILE_TRANSFER_PROTOCOL":
            reply(self._ftp_nak(m))
        elif t == "SETUP_SIGNING":
            key = bytes(m.secret_key)
            self.signing_key = None if not any(key) else key
            self.storage.save("signing.json", {"key": key.hex()} if self.signing_key else None)
            self.fs._text(SEV_INFO, "signing " + ("on" if self.signing_key else "off"))
        return out

    # -- commands -------------------------------------------------------------------------------
    def _ack(self, command, result, m):
        return mav.MAVLink_command_ack_message(int(command), int(result), 0, 0,
                                               m.get_srcSystem(), m.get_srcComponent())

    def _command(self, m, is_int: bool, reply):
        c = m.command
        fs = self.fs
        R = mav
        if c == R.MAV_CMD_COMPONENT_ARM_DISARM:
            if m.param1 >= 0.5:
                if self.meas is None or self.origin is None:
                    fs._text(SEV_WARNING, "Arm: waiting for sensor data and origin from the simulator")
                    return R.MAV_RESULT_TEMPORARILY_REJECTED
                return R.MAV_RESULT_ACCEPTED if fs.arm() else R.MAV_RESULT_FAILED
            return R.MAV_RESULT_ACCEPTED if fs.disarm(force=int(m.param2) == FORCE_ARM_MAGIC) else R.MAV_RESULT_DENIED
        if c == R.MAV_CMD_DO_SET_MODE:
            mode = int(m.param2)
            if not int(m.param1) & R.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED or mode not in MODE_NAMES:
                return R.MAV_RESULT_UNSUPPORTED if mode not in MODE_NAMES else R.MAV_RESULT_DENIED
            return R.MAV_RESULT_ACCEPTED if fs.set_mode(mode) else R.MAV_RESULT_FAILED
        if c == R.MAV_CMD_NAV_TAKEOFF:
            alt = m.param7 if is_int is False else m.z
            alt = fs.p["TKOFF_ALT"] if not math.isfinite(alt) or alt <= 0 else alt
            return R.MAV_RESULT_ACCEPTED if fs.takeoff(alt) else R.MAV_RESULT_DENIED
        if c == R.MAV_CMD_MISSION_START:
            if not fs.mission:
                fs._text(SEV_WARNING, "Mission start: no mission")
                return R.MAV_RESULT_DENIED
            return R.MAV_RESULT_ACCEPTED if fs.start_mission() else R.MAV_RESULT_DENIED
        if c == R.MAV_CMD_NAV_LAND:
            return R.MAV_RESULT_ACCEPTED if fs.set_mode(LAND) else R.MAV_RESULT_FAILED
        if c == R.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return R.MAV_RESULT_ACCEPTED if fs.set_mode(6) else R.MAV_RESULT_FAILED
        if c == R.MAV_CMD_DO_CHANGE_SPEED:
            return R.MAV_RESULT_ACCEPTED if fs.set_speed(m.param2) else R.MAV_RESULT_DENIED
        if c == R.MAV_CMD_DO_REPOSITION:
            if not is_int or self.origin is None:
                return R.MAV_RESULT_UNSUPPORTED if not is_int else R.MAV_RESULT_TEMPORARILY_REJECTED
            if fs.mode != GUIDED:
                fs.set_mode(GUIDED)
            x, y = self.origin.to_enu(m.x * 1e-7, m.y * 1e-7)
            alt = m.z if m.frame in (3, 6) else m.z - self.origin.alt_m
            return R.MAV_RESULT_ACCEPTED if fs.goto(x, y, alt) else R.MAV_RESULT_DENIED
        if c == R.MAV_CMD_SET_MESSAGE_INTERVAL:
            mid, us = int(m.param1), m.param2
            if mid not in self._builders():
                return R.MAV_RESULT_UNSUPPORTED
            if us < 0:
                self.rates[mid] = 0.0
            elif us == 0:
                self.rates[mid] = DEFAULT_RATES.get(mid, 1.0)
            else:
                self.rates[mid] = 1e6 / us
            self._next.pop(mid, None)
            self._next_any = -math.inf
            return R.MAV_RESULT_ACCEPTED
        if c == R.MAV_CMD_GET_MESSAGE_INTERVAL:
            mid = int(m.param1)
            rate = self.rates.get(mid, 0.0)
            reply(mav.MAVLink_message_interval_message(mid, int(1e6 / rate) if rate > 0 else -1))
            return R.MAV_RESULT_ACCEPTED
        if c in (R.MAV_CMD_REQUEST_MESSAGE, R.MAV_CMD_GET_HOME_POSITION,
                 R.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES):
            mid = {R.MAV_CMD_GET_HOME_POSITION: R.MAVLINK_MSG_ID_HOME_POSITION,
                   R.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: R.MAVLINK_MSG_ID_AUTOPILOT_VERSION}.get(c, int(m.param1))
            b = self._builders().get(mid)
            msg = b() if b else None
            if msg is None:
                return R.MAV_RESULT_UNSUPPORTED if b is None else R.MAV_RESULT_TEMPORARILY_REJECTED
            reply(msg)
            return R.MAV_RESULT_ACCEPTED
        return R.MAV_RESULT_UNSUPPORTED

    # -- outgoing -------------------------------------------------------------------------------
    def poll(self, now: float):
        out = []
        fs = self.fs
        if self.boot_wall is None:
            self.boot_wall = now
        # heartbeat: 1 Hz of sim time, and at least 1 Hz of wall time
        if self.t_sim - self._hb_sim >= 1.0 or now - self._hb_wall >= 1.0:
            self._hb_sim, self._hb_wall = self.t_sim, now
            out.append((None, None, self._heartbeat()))
        if self.meas is not None and self.t_sim >= self._next_any:
            builders = self._builders()
            for mid, rate in self.rates.items():
                if rate <= 0.0:
                    continue
                nxt = self._next.get(mid, -math.inf)
                if self.t_sim >= nxt:
                    self._next[mid] = max(nxt + 1.0 / rate, self.t_sim) if nxt > -math.inf else self.t_sim + 1.0 / rate
                    msg = builders[mid]()
                    if msg is not None:
                        out.append((None, None, msg))
            self._next_any = min((self._next.get(mid, -math.inf) for mid, r in self.rates.items() if r > 0),
                                 default=math.inf)
        for link, peer, name in self._param_queue[:40]:
            out.append((link, peer, self._param_value(name)))
        del self._param_queue[:40]
        out += [(None, pp, msg) for pp, msg in self.missions.tick(now)]
        for kind, text in self.missions.events:
            fs._text(SEV_WARNING, text)
        self.missions.events.clear()
        for ev in fs.events:
            if ev[0] == "text":
                out.append((None, None, mav.MAVLink_statustext_message(ev[1], ev[2][:50].encode())))
            elif ev[0] == "reached":
                out.append((None, None, mav.MAVLink_mission_item_reached_message(ev[1] + 1)))
            elif ev[0] == "current":
                out.append((None, None, self._mission_current()))
        fs.events.clear()
        return out

    def _builders(self):
        return {
            mav.MAVLINK_MSG_ID_HEARTBEAT: self._heartbeat,
            mav.MAVLINK_MSG_ID_SYS_STATUS: self._sys_status,
            mav.MAVLINK_MSG_ID_ATTITUDE: self._attitude,
            mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self._local_position,
            mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self._global_position,
            mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: self._extended_sys_state,
            mav.MAVLINK_MSG_ID_MISSION_CURRENT: self._mission_current,
            mav.MAVLINK_MSG_ID_VFR_HUD: self._vfr_hud,
            mav.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT: self._nav_controller,
            mav.MAVLINK_MSG_ID_HOME_POSITION: self._home_position,
            mav.MAVLINK_MSG_ID_BATTERY_STATUS: self._battery,
            mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION: self._autopilot_version,
            mav.MAVLINK_MSG_ID_GPS_RAW_INT: self._gps_raw,
            mav.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: self._xtrack_est,
        }

    def _ms(self) -> int:
        return int(self.t_sim * 1000) & 0xFFFFFFFF

    def _heartbeat(self):
        fs = self.fs
        base = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mav.MAV_MODE_FLAG_STABILIZE_ENABLED
        if fs.mode in (3, 4, 5, 6, 9):
            base |= mav.MAV_MODE_FLAG_GUIDED_ENABLED
        if fs.armed:
            base |= mav.MAV_MODE_FLAG_SAFETY_ARMED
        status = mav.MAV_STATE_ACTIVE if fs.armed and not fs.landed else mav.MAV_STATE_STANDBY
        return mav.MAVLink_heartbeat_message(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                             base, fs.mode, status, 3)

    def _sys_status(self):
        sensors = (mav.MAV_SYS_STATUS_SENSOR_3D_GYRO | mav.MAV_SYS_STATUS_SENSOR_3D_ACCEL |
                   mav.MAV_SYS_STATUS_SENSOR_3D_MAG | mav.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE |
                   mav.MAV_SYS_STATUS_SENSOR_GPS | mav.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS |
                   mav.MAV_SYS_STATUS_PREARM_CHECK)
        healthy = sensors if self.meas is not None else 0
        v, rem = self._battery_state()
        return mav.MAVLink_sys_status_message(sensors, sensors, healthy, 200, int(v * 1000),
                                              int(self._current_a() * 100), rem, 0, 0, 0, 0, 0, 0)

    def _battery_state(self):
        cap = self.p["BATT_CAPACITY"]
        rem = max(0.0, 1.0 - self.battery_mah / cap)
        return 10.8 + 1.8 * rem, int(round(100 * rem))

    def _battery(self):
        v, rem = self._battery_state()
        cells = [int(v * 1000 / 3)] * 3 + [65535] * 7
        return mav.MAVLink_battery_status_message(0, mav.MAV_BATTERY_FUNCTION_ALL, mav.MAV_BATTERY_TYPE_LIPO,
                                                  32767, cells, int(self._current_a() * 100),
                                                  int(self.battery_mah), -1, rem)

    def _attitude(self):
        m = self.meas
        r, p, y = attitude_enu_to_ned(m.phi, m.theta, m.psi)
        rr, pr, yr = rates_enu_to_ned(m.phi_rate, m.theta_rate, m.psi_rate)
        return mav.MAVLink_attitude_message(self._ms(), r, p, y, rr, pr, yr)

    def _local_position(self):
        m = self.meas
        x, y, z = enu_to_ned(m.x, m.y, m.z)
        vx, vy, vz = enu_to_ned(m.vx, m.vy, m.vz)
        return mav.MAVLink_local_position_ned_message(self._ms(), x, y, z, vx, vy, vz)

    def _global_position(self):
        if self.origin is None:
            return None
        m = self.meas
        lat, lon = self.origin.to_latlon(m.x, m.y)
        vx, vy, vz = enu_to_ned(m.vx, m.vy, m.vz)
        hdg = int(round(math.degrees(yaw_enu_to_ned(m.psi)) * 100)) % 36000
        return mav.MAVLink_global_position_int_message(
            self._ms(), int(round(lat * 1e7)), int(round(lon * 1e7)),
            int(round((self.origin.alt_m + m.z) * 1000)), int(round((m.z - self.fs.home[2]) * 1000)),
            int(vx * 100), int(vy * 100), int(vz * 100), hdg)

    def _gps_raw(self):
        if self.origin is None:
            return None
        m = self.meas
        lat, lon = self.origin.to_latlon(m.x, m.y)
        cog = int(round(math.degrees(yaw_enu_to_ned(math.atan2(m.vy, m.vx))) * 100)) % 36000
        return mav.MAVLink_gps_raw_int_message(int(self.t_sim * 1e6), 3, int(round(lat * 1e7)),
                                               int(round(lon * 1e7)),
                                               int(round((self.origin.alt_m + m.z) * 1000)),
                                               80, 120, int(math.hypot(m.vx, m.vy) * 100), cog, 12)

    def _extended_sys_state(self):
        fs = self.fs
        if fs.landed or not fs.armed:
            ls = mav.MAV_LANDED_STATE_ON_GROUND
        elif fs.phase == "climb":
            ls = mav.MAV_LANDED_STATE_TAKEOFF
        elif fs.phase == "descend":
            ls = mav.MAV_LANDED_STATE_LANDING
        else:
            ls = mav.MAV_LANDED_STATE_IN_AIR
        return mav.MAVLink_extended_sys_state_message(mav.MAV_VTOL_STATE_UNDEFINED, ls)

    def _mission_current(self):
        n = len(self.fs.mission)
        seq = self.fs.seq + 1 if n else 0
        return mav.MAVLink_mission_current_message(seq, n + 1 if n else 0)

    def _vfr_hud(self):
        m = self.meas
        U = math.hypot(m.vx, m.vy)
        hdg = int(round(math.degrees(yaw_enu_to_ned(m.psi)))) % 360
        thr = int(round(100 * sum(self.fs.pwm) / 4))
        alt = (self.origin.alt_m if self.origin else 0.0) + m.z
        return mav.MAVLink_vfr_hud_message(U, U, hdg, thr, alt, m.vz)

    def _nav_controller(self):
        fs = self.fs
        f = fs.follower
        th_d, ph_d, psi_d, _ = fs.ctrl.last
        m = self.meas
        wp_dist = 0
        target = math.degrees(yaw_enu_to_ned(psi_d))
        if f.legs and fs.phase == "follow":
            leg = f.legs[f.k]
            wp_dist = int(min(math.hypot(leg.x1 - m.x, leg.y1 - m.y), 65535))
            target = math.degrees(yaw_enu_to_ned(math.atan2(leg.y1 - m.y, leg.x1 - m.x)))
        xtrack = f.legs[f.k].xtrack(m.x, m.y) if f.legs else 0.0
        return mav.MAVLink_nav_controller_output_message(
            math.degrees(ph_d), math.degrees(-th_d), int(round(math.degrees(yaw_enu_to_ned(psi_d)))),
            int(round(target)), wp_dist, fs._z_d - m.z, fs.speed - math.hypot(m.vx, m.vy), xtrack)

    def _xtrack_est(self):
        f = self.fs.follower
        if not f.legs:
            return None
        return mav.MAVLink_named_value_float_message(self._ms(), b"xt_est", f.eps_hat_path)

    def _home_position(self):
        if self.origin is None:
            return None
        o = self.origin
        hx, hy, hz = self.fs.home
        lat, lon = o.to_latlon(hx, hy)
        n, e, d = enu_to_ned(hx, hy, hz)
        return mav.MAVLink_home_position_message(int(round(lat * 1e7)), int(round(lon * 1e7)),
                                                 int(round((o.alt_m + hz) * 1000)), n, e, d,
                                                 [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, self._ms() * 1000)

    def _autopilot_version(self):
        major, minor, patch = VERSION
        sw = (major << 24) | (minor << 16) | (patch << 8) | mav.FIRMWARE_VERSION_TYPE_DEV
        return mav.MAVLink_autopilot_version_message(CAPABILITIES, sw, 0, 0, 0, b"uqh00000", b"\0" * 8,
                                                     b"\0" * 8, 0, 0, 0x0155C1D0, b"\0" * 18)

    def _param_value(self, name: str):
        names = self.p.names()
        spec = self.p.spec(name)
        ptype = mav.MAV_PARAM_TYPE_INT32 if spec.kind is int else mav.MAV_PARAM_TYPE_REAL32
        return mav.MAVLink_param_value_message(name.encode(), float(self.p[name]), ptype,
                                               len(names), names.index(name))

    def _ftp_nak(self, m):
        """Answer any MAVLink FTP request with NAK FileNotFound: parameters then come by
        the parameter protocol at once (MAVProxy and QGC otherwise wait ~10 s)."""
        payload = bytes(m.payload)
        seq, session, opcode = struct.unpack_from("<HBB", payload, 0)
        resp = struct.pack("<HBBBBBBI", (seq + 1) & 0xFFFF, session, 129, 1, opcode, 0, 0, 0) + bytes([10])
        resp = resp.ljust(251, b"\0")
        return mav.MAVLink_file_transfer_protocol_message(0, m.get_srcSystem(), m.get_srcComponent(), list(resp))


def _pname(pid) -> str:
    if isinstance(pid, bytes):
        pid = pid.decode(errors="replace")
    return pid.split("\0", 1)[0].strip()
