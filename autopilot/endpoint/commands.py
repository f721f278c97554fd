"""COMMAND_LONG / COMMAND_INT (docs/contract.md §4.3): each command a handler that reads
the flight stack's status (`vs.flight.status()`) and calls the navigator's public commands
(`vs.flight.commands`), and returns the MAV_RESULT for the COMMAND_ACK (and
any message that must follow the ACK). An unknown command is UNSUPPORTED, never
silence; every DENIED / TEMPORARILY_REJECTED goes with a STATUSTEXT saying why; a
parameter that is NaN, infinite or out of its field's range is refused, never a crash.
A new command: a handler below, registered in `HANDLERS`."""
from __future__ import annotations

import math

from ..common.modes import Mode
from ..mavlink.dialect import FORCE_ARM_MAGIC, mav
from ..mavlink.items import index_of
from ..mavlink.modes import MODE_OF
from .system_commands import SYSTEM_HANDLERS

R = mav
INT32 = 2 ** 31


def _int(v, lo: int = -INT32, hi: int = INT32 - 1):
    """A command parameter as an int, or None when it is not a finite number in range."""
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    if not math.isfinite(f) or not lo <= f <= hi:
        return None
    return int(f)


def _deny(vs, text: str, result=R.MAV_RESULT_DENIED) -> int:
    vs.flight.commands.refuse(text)
    return result


def _location(vs, m, is_int):
    """(x, y, z) ENU from a command's lat/lon/alt (COMMAND_LONG: degrees in param5/6,
    AMSL in param7; COMMAND_INT: degE7 in x/y, z by its frame), or a refusal text."""
    if vs.origin is None:
        return None, "no origin yet"
    if is_int:
        lat, lon, alt = m.x * 1e-7, m.y * 1e-7, m.z
        rel = int(m.frame) in (3, 6, 10, 11)
    else:
        lat, lon, alt = m.param5, m.param6, m.param7
        rel = False
    if not all(math.isfinite(v) for v in (lat, lon, alt)) or abs(lat) > 90 or abs(lon) > 180:
        return None, "location out of range"
    x, y = vs.origin.to_enu(lat, lon)
    z = alt + vs.flight.status().nav.home[2] if rel else alt - vs.origin.alt_m
    return (x, y, z), None


def _arm(vs, m, is_int, after):
    cmd = vs.flight.commands
    p1 = m.param1
    if not math.isfinite(p1):
        return _deny(vs, f"Arm: param1 {p1} is not 0 or 1")
    if p1 >= 0.5:
        if vs.meas is None or vs.origin is None:
            cmd.refuse("Arm: waiting for sensor data and origin from the simulator")
            return R.MAV_RESULT_TEMPORARILY_REJECTED
        return R.MAV_RESULT_ACCEPTED if cmd.arm() else R.MAV_RESULT_FAILED
    force = _int(m.param2) == FORCE_ARM_MAGIC
    return R.MAV_RESULT_ACCEPTED if cmd.disarm(force=force) else R.MAV_RESULT_DENIED


def _set_mode(vs, m, is_int, after):
    number = _int(m.param2, 0, 2 ** 32 - 1)
    mode = MODE_OF.get(number) if number is not None else None
    if mode is None:
        return R.MAV_RESULT_UNSUPPORTED
    base = _int(m.param1, 0, 255)
    if base is None or not base & R.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        return _deny(vs, "Mode: param1 must set MAV_MODE_FLAG_CUSTOM_MODE_ENABLED")
    return R.MAV_RESULT_ACCEPTED if vs.flight.commands.set_mode(mode) else R.MAV_RESULT_FAILED


def _takeoff(vs, m, is_int, after):
    st = vs.flight.status()
    if st.armed and not st.landed:
        # ArduCopter's do_user_takeoff: no second take-off once off the ground; it sends
        # FAILED and no STATUSTEXT, and the vehicle keeps what it was doing
        return R.MAV_RESULT_FAILED
    alt = m.z if is_int else m.param7
    alt = st.takeoff_alt_m if not math.isfinite(alt) or alt <= 0 else alt
    return R.MAV_RESULT_ACCEPTED if vs.flight.commands.takeoff(alt) else R.MAV_RESULT_DENIED


def _mission_start(vs, m, is_int, after):
    return R.MAV_RESULT_ACCEPTED if vs.flight.commands.start_mission() else R.MAV_RESULT_DENIED


def _land(vs, m, is_int, after):
    return R.MAV_RESULT_ACCEPTED if vs.flight.commands.set_mode(Mode.LAND) else R.MAV_RESULT_FAILED


def _rtl(vs, m, is_int, after):
    return R.MAV_RESULT_ACCEPTED if vs.flight.commands.set_mode(Mode.RTL) else R.MAV_RESULT_FAILED


def _change_speed(vs, m, is_int, after):
    if vs.flight.commands.set_speed(m.param2):
        return R.MAV_RESULT_ACCEPTED
    return _deny(vs, f"Change speed: {m.param2} m/s refused (must be > 0)")


def _reposition(vs, m, is_int, after):
    if not is_int:
        return R.MAV_RESULT_UNSUPPORTED
    if vs.origin is None:
        return _deny(vs, "Reposition: no origin yet", R.MAV_RESULT_TEMPORARILY_REJECTED)
    cmd = vs.flight.commands
    loc, err = _location(vs, m, True)
    if err:
        return _deny(vs, f"Reposition: {err}")
    if vs.flight.status().nav.mode is not Mode.GUIDED and not cmd.set_mode(Mode.GUIDED):
        return R.MAV_RESULT_DENIED
    return R.MAV_RESULT_ACCEPTED if cmd.guided_position(*loc) else R.MAV_RESULT_DENIED


def _set_mission_current(vs, m, is_int, after):
    """MAV_CMD_DO_SET_MISSION_CURRENT: param1 the seq (0 counts as the first item),
    param2 1 resets the jump counters."""
    cmd = vs.flight.commands
    n = vs.flight.status().nav.mission_count
    seq = _int(m.param1, 0, 65535)
    if seq is None or n == 0 or seq > n:
        return _deny(vs, f"Mission: no item {m.param1} (1..{n})" if n else "Mission: no mission")
    if _int(m.param2) == 1:
        cmd.reset_jumps()
    if not cmd.set_current(index_of(max(seq, 1))):
        return _deny(vs, f"Mission: no item {seq}")
    after(vs.streams.mission_current())
    return R.MAV_RESULT_ACCEPTED


def _set_home(vs, m, is_int, after):
    """MAV_CMD_DO_SET_HOME: param1 1 (or no location) uses the current position."""
    cmd = vs.flight.commands
    lat_lon_zero = (m.x == 0 and m.y == 0) if is_int else (m.param5 == 0 and m.param6 == 0)
    if m.param1 == 1 or lat_lon_zero:
        return R.MAV_RESULT_ACCEPTED if cmd.set_home_here() else R.MAV_RESULT_FAILED
    loc, err = _location(vs, m, is_int)
    if err:
        return _deny(vs, f"Set home: {err}")
    if math.hypot(loc[0], loc[1]) > 50000.0:        # far_from_EKF_origin
        return _deny(vs, "Set home: too far from the origin (> 50 km)")
    return R.MAV_RESULT_ACCEPTED if cmd.set_home(*loc) else R.MAV_RESULT_FAILED


def _run_prearm_checks(vs, m, is_int, after):
    cmd = vs.flight.commands
    if vs.flight.status().armed:
        return _deny(vs, "PreArm: vehicle is armed", R.MAV_RESULT_TEMPORARILY_REJECTED)
    if vs.meas is None or vs.origin is None:
        cmd.refuse("PreArm: waiting for sensor data and origin")
    else:
        cmd.run_prearm_checks()
    return R.MAV_RESULT_ACCEPTED


def _fence_enable(vs, m, is_int, after):
    v = _int(m.param1, 0, 2)
    if v is None:
        return _deny(vs, f"Fence: enable value {m.param1} unknown (0, 1, 2)")
    return R.MAV_RESULT_ACCEPTED if vs.flight.commands.fence_enable(v) else R.MAV_RESULT_DENIED


def _set_roi(vs, m, is_int, after):
    """DO_SET_ROI_LOCATION (and the legacy DO_SET_ROI with a location): the nose points
    at it; DO_SET_ROI_NONE (or a location of 0, 0) cancels."""
    cmd = vs.flight.commands
    no_loc = (m.x == 0 and m.y == 0) if is_int else (m.param5 == 0 and m.param6 == 0)
    if m.command == R.MAV_CMD_DO_SET_ROI_NONE or no_loc or \
            (m.command == R.MAV_CMD_DO_SET_ROI and m.param1 == 0):
        cmd.clear_yaw()
        return R.MAV_RESULT_ACCEPTED
    loc, err = _location(vs, m, is_int)
    if err:
        return _deny(vs, f"ROI: {err}")
    cmd.set_roi(loc[0], loc[1])
    return R.MAV_RESULT_ACCEPTED


def _condition_yaw(vs, m, is_int, after):
    cmd = vs.flight.commands
    if not all(math.isfinite(v) for v in (m.param1, m.param2, m.param3, m.param4)) or abs(m.param1) > 360:
        return _deny(vs, "Yaw: angle, rate, direction and relative flag must be numbers (angle within 360)")
    st = vs.flight.status()
    if not st.armed or st.landed or st.nav.mode not in (Mode.GUIDED, Mode.AUTO):
        return _deny(vs, "Yaw: only when flying in GUIDED or AUTO")
    cmd.condition_yaw(m.param1, m.param2, m.param3, m.param4 == 1)
    return R.MAV_RESULT_ACCEPTED


HANDLERS = {
    R.MAV_CMD_COMPONENT_ARM_DISARM: _arm,
    R.MAV_CMD_DO_SET_MODE: _set_mode,
    R.MAV_CMD_NAV_TAKEOFF: _takeoff,
    R.MAV_CMD_MISSION_START: _mission_start,
    R.MAV_CMD_NAV_LAND: _land,
    R.MAV_CMD_NAV_RETURN_TO_LAUNCH: _rtl,
    R.MAV_CMD_DO_CHANGE_SPEED: _change_speed,
    R.MAV_CMD_DO_REPOSITION: _reposition,
    R.MAV_CMD_DO_SET_MISSION_CURRENT: _set_mission_current,
    R.MAV_CMD_DO_SET_HOME: _set_home,
    R.MAV_CMD_RUN_PREARM_CHECKS: _run_prearm_checks,
    R.MAV_CMD_DO_FENCE_ENABLE: _fence_enable,
    R.MAV_CMD_DO_SET_ROI_LOCATION: _set_roi,
    R.MAV_CMD_DO_SET_ROI_NONE: _set_roi,
    R.MAV_CMD_DO_SET_ROI: _set_roi,
    R.MAV_CMD_CONDITION_YAW: _condition_yaw,
}
HANDLERS.update(SYSTEM_HANDLERS)   # the endpoint's own (telemetry requests, banner, reboot)


def run_command(vs, m, is_int: bool, after) -> int:
    """-> MAV_RESULT; messages that must follow the COMMAND_ACK go to after()."""
    h = HANDLERS.get(m.command)
    if h is None:
        return R.MAV_RESULT_UNSUPPORTED
    return h(vs, m, is_int, after)


def ack(m, result):
    return mav.MAVLink_command_ack_message(int(m.command), int(result), 0, 0,
                                           m.get_srcSystem(), m.get_srcComponent())
