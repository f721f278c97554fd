"""The server's message dispatch (docs/architecture.md, endpoint): one handler per
ground-station message type, in `MESSAGE_HANDLERS` keyed on the type name, as the
commands' `HANDLERS` (commands.py) are keyed on the command. A handler gets the server,
the message, its link and peer and the wall time, and returns the replies
[(link, peer, msg)]. The mission and parameter protocols take every type of their
prefix (`PREFIX_HANDLERS`). A new message: a handler here, registered below.

The checks before dispatch (target, signing) stay in server.py `VehicleServer._handle`."""
from __future__ import annotations

import math

from ..common.events import Severity, StatusText
from ..mavlink.dialect import mav
from ..mavlink.modes import MODE_OF
from ..mavlink.proximity import scan_from_message
from .commands import HANDLERS, ack, run_command
from .guided import handle_global, handle_local
from .validate import check_command, check_mission_item, check_position_target


def _heartbeat(vs, m, link, peer, now):
    if m.get_srcSystem() == vs.p["SYSID_MYGCS"]:
        vs.flight.commands.gcs_heartbeat()          # the GCS failsafe's clock (navigation/failsafe.py)
    return []


def _command(vs, m, link, peer, now):
    """COMMAND_LONG / COMMAND_INT -> the COMMAND_ACK, then any message the command asked for."""
    is_int = m.get_type() == "COMMAND_INT"
    bad = check_command(m, is_int, int(m.command) in HANDLERS)
    after = []    # a requested message follows its COMMAND_ACK
    if bad is not None:
        res, why = bad
        vs.refuse(f"command {m.command} refused: {why}")
    else:
        try:
            res = run_command(vs, m, is_int, after.append)
        except Exception as e:
            vs.report_error(f"running command {m.command}", e, m)
            res, after = mav.MAV_RESULT_FAILED, []
    return [(link, peer, msg) for msg in [ack(m, res)] + after]


def _mission_set_current(vs, m, link, peer, now):
    return [(link, peer, msg) for msg in vs.missions.set_current(m)]


def _mission_item(vs, m, link, peer, now):
    """MISSION_ITEM(_INT): an item that fails its checks ends the peer's upload with the
    error (spec); a valid one goes to the mission protocol."""
    bad = check_mission_item(m)
    if bad is None:
        return _mission(vs, m, link, peer, now)
    code, why = bad
    mt = int(getattr(m, "mission_type", 0))
    rx = vs.missions.server.rx.get(mt)
    if rx is None or rx.peer != (link, peer):
        return []
    del vs.missions.server.rx[mt]
    vs.emit(StatusText(f"upload rejected: {why}", Severity.WARNING))
    return [(link, peer, mav.MAVLink_mission_ack_message(m.get_srcSystem(), m.get_srcComponent(), code, mt))]


def _mission(vs, m, link, peer, now):
    # the mission server knows a peer as (link, address): its retries go back on the
    # link the transfer came on
    return [(lk, pp, msg) for (lk, pp), msg in vs.missions.server.handle(m, (link, peer), now)]


def _param(vs, m, link, peer, now):
    return vs.params.handle(m, link, peer)


def _set_mode(vs, m, link, peer, now):
    mode = MODE_OF.get(int(m.custom_mode))
    ok = mode is not None and int(m.base_mode) & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and \
        vs.flight.commands.set_mode(mode)
    # ArduPilot acknowledges SET_MODE with a COMMAND_ACK for command 11
    return [(link, peer, mav.MAVLink_command_ack_message(mav.MAVLINK_MSG_ID_SET_MODE,
                                                         mav.MAV_RESULT_ACCEPTED if ok else mav.MAV_RESULT_FAILED,
                                                         0, 0, m.get_srcSystem(), m.get_srcComponent()))]


def _position_target(handler):
    def handle(vs, m, link, peer, now):
        why = check_position_target(m)
        if why is not None:
            vs.refuse(f"{m.get_type()} ignored: {why}")
        else:
            handler(vs, m)                     # endpoint/guided.py
        return []
    return handle


def _ftp(vs, m, link, peer, now):
    out = [(link, peer, r) for r in vs.ftp.handle(m, (link, peer), now)]
    out += [(link, peer, r) for r in vs.take_ftp_extra()]
    return out


def _setup_signing(vs, m, link, peer, now):
    vs.setup_signing(m)
    return []


def _timesync(vs, m, link, peer, now):
    if m.tc1 != 0:
        return []
    # a request (tc1 0): answer with our time, their ts1
    return [(link, peer, mav.MAVLink_timesync_message(int(vs.t_sim * 1e9) if math.isfinite(vs.t_sim) else 0,
                                                      m.ts1))]


def _request_data_stream(vs, m, link, peer, now):
    vs.request_data_stream(m, link)
    return []


def _set_gps_global_origin(vs, m, link, peer, now):
    vs.refuse("SET_GPS_GLOBAL_ORIGIN ignored: the origin comes from the simulator")
    return []


STICKS_NOTICE_S = 5.0      # sticks from another system than SYSID_MYGCS: said at most this often


def _from_pilots_gcs(vs, m, what: str, now: float) -> bool:
    """Sticks are taken from SYSID_MYGCS only, as ArduCopter's GCS_MAVLINK does (a second
    ground station cannot fly the vehicle). ArduCopter drops the others in silence, a
    classic trap with MAVSDK (system 245): uqh says so, at most every STICKS_NOTICE_S."""
    src, mine = m.get_srcSystem(), int(vs.p["SYSID_MYGCS"])
    if src == mine:
        return True
    last = vs.stick_notices.get(src)
    if last is None or now - last >= STICKS_NOTICE_S:
        vs.stick_notices[src] = now
        vs.refuse(f"{what} from system {src} ignored: SYSID_MYGCS is {mine}")
    return False


def _rc_override(vs, m, link, peer, now):
    """RC_CHANNELS_OVERRIDE to our system id (not a broadcast: sticks are for one
    vehicle) from SYSID_MYGCS."""
    if m.target_system == vs.sysid and _from_pilots_gcs(vs, m, "RC override", now):
        vs.flight.rc_override([getattr(m, f"chan{i}_raw", 0) for i in range(1, 19)])
    return []


def _manual_control(vs, m, link, peer, now):
    """MANUAL_CONTROL (QGC's joystick, MAVSDK's ManualControl) to our system id from
    SYSID_MYGCS: the axes override the stick channels (buttons are not used)."""
    if int(m.target) == vs.sysid and _from_pilots_gcs(vs, m, "MANUAL_CONTROL", now):
        vs.flight.manual_control(int(m.x), int(m.y), int(m.z), int(m.r))
    return []


def _obstacle_distance(vs, m, link, peer, now):
    """OBSTACLE_DISTANCE from a companion computer (or any link): the same proximity scan
    as the simulator's rangefinder sends (mavlink/proximity.py), at the sim time now."""
    meas = vs.flight.status().meas
    vs.flight.set_proximity(scan_from_message(m, meas.t if meas is not None else 0.0))
    return []


MESSAGE_HANDLERS = {
    "HEARTBEAT": _heartbeat,
    "COMMAND_LONG": _command,
    "COMMAND_INT": _command,
    "MISSION_SET_CURRENT": _mission_set_current,
    "MISSION_ITEM": _mission_item,
    "MISSION_ITEM_INT": _mission_item,
    "SET_MODE": _set_mode,
    "SET_POSITION_TARGET_GLOBAL_INT": _position_target(handle_global),
    "SET_POSITION_TARGET_LOCAL_NED": _position_target(handle_local),
    "FILE_TRANSFER_PROTOCOL": _ftp,
    "SETUP_SIGNING": _setup_signing,
    "TIMESYNC": _timesync,
    "REQUEST_DATA_STREAM": _request_data_stream,
    "SET_GPS_GLOBAL_ORIGIN": _set_gps_global_origin,
    "RC_CHANNELS_OVERRIDE": _rc_override,
    "MANUAL_CONTROL": _manual_control,
    "OBSTACLE_DISTANCE": _obstacle_distance,
}
# the protocols that take every message type of their prefix (MISSION_COUNT, _REQUEST_INT, ...)
PREFIX_HANDLERS = (("MISSION_", _mission), ("PARAM_", _param))


def handler_of(msg_type: str):
    """The handler of a message type, or None (ignored)."""
    h = MESSAGE_HANDLERS.get(msg_type)
    if h is None:
        for prefix, ph in PREFIX_HANDLERS:
            if msg_type.startswith(prefix):
                return ph
    return h
