"""SET_POSITION_TARGET_LOCAL_NED and SET_POSITION_TARGET_GLOBAL_INT (GUIDED), read as
ArduCopter reads them (docs/contract.md §4.3, GUIDED targets):

- LOCAL_NED: x, y from the origin, z as the altitude above home (negative up);
  LOCAL_OFFSET_NED: offsets from the current position (north, east, down);
  BODY_NED and BODY_OFFSET_NED: offsets from the current position rotated by the
  current heading (x forward, y right, z down) -- MAVProxy's `position 20 0 0` flies
  20 m ahead at the same altitude. Velocities: NED, rotated by the heading in the BODY
  frames. Yaw: absolute (NED, rad), relative to the current heading in BODY_OFFSET_NED.
- GLOBAL_INT: lat/lon (degE7), alt AMSL (GLOBAL, GLOBAL_INT), above home
  (GLOBAL_RELATIVE_ALT, _INT) or above the terrain (GLOBAL_TERRAIN_ALT, _INT; the
  terrain is flat here: above home).
- type_mask (POSITION_TARGET_TYPEMASK): a position target when a position axis is
  given (an ignored axis keeps its current value), else a velocity target when a
  velocity axis is given (an ignored vz keeps the altitude, ignored vx/vy stop), else a
  yaw or yaw-rate target alone; accelerations are not supported (refused). Ignoring
  everything stops the vehicle where it is (ArduCopter's "input is not valid so stop").

A target the vehicle cannot fly (not GUIDED, NaN, out of range, below the ground,
outside the fence, an unsupported frame) is refused with a STATUSTEXT and the vehicle
keeps flying what it had: these messages have no acknowledgement.
"""
from __future__ import annotations

import math

from ..common.frames import heading_ned_to_enu, ned_to_enu, wrap_pi, yaw_ned_to_enu
from ..common.messages import YAW_FIXED, YAW_RATE, YawTarget
from ..common.modes import Mode

FRAME_LOCAL_NED, FRAME_LOCAL_OFFSET_NED, FRAME_BODY_NED, FRAME_BODY_OFFSET_NED = 1, 7, 8, 9
LOCAL_FRAMES = {FRAME_LOCAL_NED, FRAME_LOCAL_OFFSET_NED, FRAME_BODY_NED, FRAME_BODY_OFFSET_NED}
GLOBAL_ABS = {0, 5}            # GLOBAL, GLOBAL_INT: AMSL
GLOBAL_REL = {3, 6, 10, 11}    # RELATIVE_ALT(_INT), TERRAIN_ALT(_INT): above home

IGN_X, IGN_Y, IGN_Z = 1, 2, 4
IGN_VX, IGN_VY, IGN_VZ = 8, 16, 32
IGN_ACC = 64 | 128 | 256
IGN_YAW, IGN_YAW_RATE = 1024, 2048


def _refuse(cmd, text: str) -> None:
    cmd.refuse(f"Guided: {text}")


def _yaw_target(st, mask: int, yaw: float, yaw_rate: float, relative: bool):
    """-> (YawTarget or None, error text or None)."""
    if not mask & IGN_YAW:
        if not math.isfinite(yaw):
            return None, "yaw is not a number"
        if relative:
            psi = wrap_pi(st.meas.psi - yaw)           # NED yaw is clockwise, ENU counter-clockwise
        else:
            psi = yaw_ned_to_enu(yaw)
        return YawTarget(YAW_FIXED, psi_rad=psi), None
    if not mask & IGN_YAW_RATE:
        if not math.isfinite(yaw_rate) or abs(yaw_rate) > 10.0:
            return None, "yaw rate is not a number in range"
        return YawTarget(YAW_RATE, rate_radps=-yaw_rate), None
    return None, None


def _guided_ready(vs) -> bool:
    cmd, st = vs.flight.commands, vs.flight.status()
    if st.nav.mode is not Mode.GUIDED:
        _refuse(cmd, f"position targets are flown in GUIDED only (mode {st.nav.mode.value})")
        return False
    if st.meas is None:
        _refuse(cmd, "no position yet")
        return False
    return True


def _fly(cmd, st, mask, pos, vel, yaw_t) -> None:
    """pos (x, y, z) ENU or None, vel (vx, vy, vz) ENU or None."""
    if pos is not None:
        cmd.guided_position(*pos, yaw=yaw_t)
    elif vel is not None:
        cmd.guided_velocity(*vel, yaw=yaw_t)
    elif yaw_t is not None:
        cmd.guided_yaw(yaw_t)
    elif (mask & IGN_ACC) != IGN_ACC:
        _refuse(cmd, "acceleration targets are not supported")
    else:
        if st.armed and not st.landed:
            cmd.hold_here()
        _refuse(cmd, "target ignores every field: stopping")


def handle_local(vs, m) -> None:
    """SET_POSITION_TARGET_LOCAL_NED."""
    if not _guided_ready(vs):
        return
    cmd, st = vs.flight.commands, vs.flight.status()
    frame = int(m.coordinate_frame)
    if frame not in LOCAL_FRAMES:
        _refuse(cmd, f"frame {frame} not supported (LOCAL_NED, LOCAL_OFFSET_NED, BODY_NED, BODY_OFFSET_NED)")
        return
    mask = int(m.type_mask)
    cur = st.meas
    body = frame in (FRAME_BODY_NED, FRAME_BODY_OFFSET_NED)
    yaw_t, err = _yaw_target(st, mask, m.yaw, m.yaw_rate, frame == FRAME_BODY_OFFSET_NED)
    if err:
        _refuse(cmd, err)
        return
    pos = vel = None
    if (mask & (IGN_X | IGN_Y | IGN_Z)) != (IGN_X | IGN_Y | IGN_Z):
        n = 0.0 if mask & IGN_X else m.x
        e = 0.0 if mask & IGN_Y else m.y
        d = 0.0 if mask & IGN_Z else m.z
        if not all(math.isfinite(v) for v in (n, e, d)):
            _refuse(cmd, "position is not a number")
            return
        if frame == FRAME_LOCAL_NED:
            x, y, z = ned_to_enu(n, e, d)
            z += st.nav.home[2]                                   # z: altitude above home
            # MAVLink x is north (ENU y), y is east (ENU x)
            pos = (cur.x if mask & IGN_Y else x, cur.y if mask & IGN_X else y,
                   cur_z(st) if mask & IGN_Z else z)
        else:
            dx, dy, dz = heading_ned_to_enu(n, e, d, cur.psi) if body else ned_to_enu(n, e, d)
            pos = (cur.x + dx, cur.y + dy, cur_z(st) + dz)
    elif (mask & (IGN_VX | IGN_VY | IGN_VZ)) != (IGN_VX | IGN_VY | IGN_VZ):
        vn = 0.0 if mask & IGN_VX else m.vx
        ve = 0.0 if mask & IGN_VY else m.vy
        vd = 0.0 if mask & IGN_VZ else m.vz
        if not all(math.isfinite(v) for v in (vn, ve, vd)):
            _refuse(cmd, "velocity is not a number")
            return
        vel = heading_ned_to_enu(vn, ve, vd, cur.psi) if body else ned_to_enu(vn, ve, vd)
    _fly(cmd, st, mask, pos, vel, yaw_t)


def handle_global(vs, m) -> None:
    """SET_POSITION_TARGET_GLOBAL_INT."""
    if not _guided_ready(vs):
        return
    cmd, st = vs.flight.commands, vs.flight.status()
    frame = int(m.coordinate_frame)
    if frame not in GLOBAL_ABS | GLOBAL_REL:
        _refuse(cmd, f"frame {frame} not supported (GLOBAL_INT, GLOBAL_RELATIVE_ALT_INT, GLOBAL_TERRAIN_ALT_INT)")
        return
    if vs.origin is None:
        _refuse(cmd, "no origin yet")
        return
    mask = int(m.type_mask)
    cur = st.meas
    yaw_t, err = _yaw_target(st, mask, m.yaw, m.yaw_rate, False)
    if err:
        _refuse(cmd, err)
        return
    pos = vel = None
    if (mask & (IGN_X | IGN_Y | IGN_Z)) != (IGN_X | IGN_Y | IGN_Z):
        lat, lon = int(m.lat_int), int(m.lon_int)
        if not mask & IGN_X and not -90 * 10 ** 7 <= lat <= 90 * 10 ** 7:
            _refuse(cmd, f"latitude {lat * 1e-7} out of range")
            return
        if not mask & IGN_Y and not -180 * 10 ** 7 <= lon <= 180 * 10 ** 7:
            _refuse(cmd, f"longitude {lon * 1e-7} out of range")
            return
        lat_d, lon_d = lat * 1e-7, lon * 1e-7
        if mask & (IGN_X | IGN_Y):                  # an ignored one: where the vehicle is
            clat, clon = vs.origin.to_latlon(cur.x, cur.y)
            lat_d = clat if mask & IGN_X else lat_d
            lon_d = clon if mask & IGN_Y else lon_d
        x, y = vs.origin.to_enu(lat_d, lon_d)
        if mask & IGN_Z:
            z = cur_z(st)
        else:
            alt = float(m.alt)
            if not math.isfinite(alt):
                _refuse(cmd, "altitude is not a number")
                return
            z = alt - vs.origin.alt_m if frame in GLOBAL_ABS else alt + st.nav.home[2]
        pos = (x, y, z)
    elif (mask & (IGN_VX | IGN_VY | IGN_VZ)) != (IGN_VX | IGN_VY | IGN_VZ):
        vn = 0.0 if mask & IGN_VX else m.vx
        ve = 0.0 if mask & IGN_VY else m.vy
        vd = 0.0 if mask & IGN_VZ else m.vz
        if not all(math.isfinite(v) for v in (vn, ve, vd)):
            _refuse(cmd, "velocity is not a number")
            return
        vel = ned_to_enu(vn, ve, vd)
    _fly(cmd, st, mask, pos, vel, yaw_t)


def cur_z(st) -> float:
    """The altitude target kept for an ignored z: the current hold or leg height, else
    where the vehicle is."""
    tgt = st.nav.target
    z = getattr(tgt, "z_m", math.nan)
    return z if isinstance(z, float) and math.isfinite(z) else st.meas.z
