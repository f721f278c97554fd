"""Simulator <-> autopilot link (UDP 4560): the messages of one exchange step
(docs/contract.md §3).

Sim -> autopilot, one datagram per step: HIL_SENSOR (time_usec = the step's sim time,
body-frame specific force and rates, static pressure and temperature), ATTITUDE and
LOCAL_POSITION_NED (the latter missing while the position is lost), and every 100 ms
of sim time BATTERY_STATUS. Autopilot -> sim: HIL_ACTUATOR_CONTROLS answering that
step (time_usec), with SAFETY_ARMED in `mode` when armed. Sim time is an integer number
of microseconds so that both ends, and the in-process runner, compute the same floats.

Three parts, each used by both processes and by `uqh-sitl run`:
- the field tuples of each message (`*_fields`) and their float32 rounding
  (`wire_fields`), so one process flies exactly what two processes fly;
- `FastCodec`: a struct codec for the per-step frames (standard MAVLink 2, checked
  against pymavlink in tests/test_simlink.py) that never raises on what it reads or
  packs;
- `StepDecoder`: fields -> Measurement / ImuSample / BatteryState, with the range checks
  that keep non-finite or absurd values out of the flight stack, and the prediction of
  position and velocity from the IMU while no position comes.
"""
from __future__ import annotations

import math
import os
import struct

from .dialect import mav

from ..common.frames import (GRAVITY_MPS2, attitude_enu_to_ned, attitude_ned_to_enu, enu_to_ned,
                             ned_to_enu, rates_enu_to_ned, rates_ned_to_enu)
from ..common.messages import BatteryState, ImuSample, Measurement
from ..estimation.inertial import integrate_imu

ARMED = mav.MAV_MODE_FLAG_SAFETY_ARMED
ID_ATT, ID_LPN, ID_ACT = 30, 32, 93
ID_HIL_SENSOR, ID_BATT = 107, 147
_CLASSES = {ID_ATT: mav.MAVLink_attitude_message, ID_LPN: mav.MAVLink_local_position_ned_message,
            ID_ACT: mav.MAVLink_hil_actuator_controls_message, ID_HIL_SENSOR: mav.MAVLink_hil_sensor_message,
            ID_BATT: mav.MAVLink_battery_status_message}
# wire layout and crc_extra from pymavlink's definitions (fields in wire order)
_FMT = {i: struct.Struct(c.unpacker.format) for i, c in _CLASSES.items()}
_CRC_EXTRA = {i: c.crc_extra for i, c in _CLASSES.items()}
_HDR = struct.Struct("<BBBBBBBHB")
_HDR_BODY = struct.Struct("<BBBBBBHB")   # the header after the start byte (what the CRC covers)
_CRC = struct.Struct("<H")
_F4 = struct.Struct("<4f")

BATTERY_PERIOD_US = 100_000          # BATTERY_STATUS every 100 ms of sim time
# HIL_SENSOR fields_updated: accel, gyro, abs pressure, pressure alt, temperature (no mag)
HIL_SENSOR_FIELDS = 0x7 | 0x38 | 0x200 | 0x800 | 0x1000

# What a step may carry (beyond: the step is rejected, docs/contract.md §3). Generous,
# but they keep every derived telemetry integer (mm, cm/s, 1e-7 deg) in range.
POS_H_MAX_M, POS_V_MAX_M, VEL_MAX_MPS = 1.0e6, 1.0e5, 1.0e3
ANGLE_MAX_RAD, RATE_MAX_RADPS, ACCEL_MAX_MPS2 = 1.0e3, 1.0e3, 1.0e4
PRESS_MAX_HPA, TEMP_MIN_C, TEMP_MAX_C = 2000.0, -100.0, 150.0
VOLT_MAX_V, CURR_MAX_A = 100.0, 1000.0


def lockstep_core(port: int, allowed) -> int | None:
    """The core both ends of a fast lockstep pin themselves to, chosen alike without
    talking: from the port of the link's listening end (`udpin`), among the cores the
    process may use (so several SITLs spread over the cores). None: nothing to choose
    (one core), or UQH_AUTOPIN=0 in the environment."""
    cores = sorted(allowed)
    if len(cores) < 2 or os.environ.get("UQH_AUTOPIN", "1") == "0":
        return None
    return cores[port % len(cores)]


def battery_due(t_us: int, dt_us: int) -> bool:
    """Does the step at t_us carry BATTERY_STATUS? The first step of each 100 ms."""
    return t_us % BATTERY_PERIOD_US < dt_us


# -- the fields of each message, MAVLink units and frames ------------------------------
def lpn_fields(t_us: int, m: Measurement) -> tuple:
    x, y, z = enu_to_ned(m.x, m.y, m.z)
    vx, vy, vz = enu_to_ned(m.vx, m.vy, m.vz)
    return (t_us // 1000, x, y, z, vx, vy, vz)


def att_fields(t_us: int, m: Measurement) -> tuple:
    r, p, yw = attitude_enu_to_ned(m.phi, m.theta, m.psi)
    rr, pr, yr = rates_enu_to_ned(m.phi_rate, m.theta_rate, m.psi_rate)
    return (t_us // 1000, r, p, yw, rr, pr, yr)


def hil_sensor_fields(t_us: int, imu: ImuSample, pressure_alt_m: float = 0.0) -> tuple:
    """HIL_SENSOR: specific force (m/s^2) and rates (rad/s) in body FRD, abs_pressure in
    hPa, pressure_alt (m AMSL), temperature; no magnetometer, no differential pressure."""
    return (t_us, imu.ax_mps2, imu.ay_mps2, imu.az_mps2, imu.gx_radps, imu.gy_radps, imu.gz_radps,
            0.0, 0.0, 0.0, imu.pressure_pa / 100.0, 0.0, pressure_alt_m, imu.temperature_c, HIL_SENSOR_FIELDS, 0)


def battery_fields(b: BatteryState, energy_j: float | None = None) -> tuple:
    """BATTERY_STATUS: the pack voltage in cell 0 and the other cells UINT16_MAX (the
    spec's form when cell voltages are not measured), current in cA, consumed mAh and
    energy in hJ (-1: not known), temperature unknown (INT16_MAX), remaining %."""
    def num(v, scale, bad):
        return int(round(v * scale)) if math.isfinite(v) else bad
    hj = -1 if energy_j is None else num(energy_j, 0.01, -1)
    mv = num(b.voltage_v, 1000, 0xFFFF)
    return (num(b.consumed_mah, 1, -1), hj, 0x7FFF, 0xFFFF if mv == 0xFFFF else min(max(mv, 0), 0xFFFE),
            *([0xFFFF] * 9), num(b.current_a, 100, -1), 0, mav.MAV_BATTERY_FUNCTION_ALL, mav.MAV_BATTERY_TYPE_LIPO,
            num(b.remaining_pct, 1, -1), 0, 0, 0, 0, 0, 0, 0, 0)


def step_fields(t_us: int, m: Measurement, imu: ImuSample | None = None, battery: BatteryState | None = None,
                position: bool = True, pressure_alt_m: float = 0.0, energy_j: float | None = None) -> list:
    """[(msgid, fields)] of one sensor step, in datagram order: HIL_SENSOR (with imu),
    LOCAL_POSITION_NED (unless the position is lost), ATTITUDE, BATTERY_STATUS (with
    battery)."""
    out = [(ID_HIL_SENSOR, hil_sensor_fields(t_us, imu, pressure_alt_m))] if imu is not None else []
    if position:
        out.append((ID_LPN, lpn_fields(t_us, m)))
    out.append((ID_ATT, att_fields(t_us, m)))
    if battery is not None:
        out.append((ID_BATT, battery_fields(battery, energy_j)))
    return out


def by_id(fast) -> dict:
    """[(msgid, fields)] -> {msgid: fields} (the last of each kind wins)."""
    return {i: f for i, f in fast}


def actuator_fields(t_us: int, pwm, armed: bool) -> tuple:
    return (t_us, 0, *pwm, *([0.0] * 12), ARMED if armed else 0)


# -- packing that never raises ------------------------------------------------------------
def _expand(fmt: str) -> str:
    """'<iih10Hh' -> 'iihHHHHHHHHHHh': one code per field value."""
    out, num = [], ""
    for ch in fmt.lstrip("<"):
        if ch.isdigit():
            num += ch
        else:
            out.append(ch * int(num or 1))
            num = ""
    return "".join(out)


_CODES = {i: _expand(c.unpacker.format) for i, c in _CLASSES.items()}
_INT_RANGE = {"b": (-128, 127), "B": (0, 255), "h": (-32768, 32767), "H": (0, 65535),
              "i": (-2 ** 31, 2 ** 31 - 1), "I": (0, 2 ** 32 - 1), "q": (-2 ** 63, 2 ** 63 - 1),
              "Q": (0, 2 ** 64 - 1)}
_F32_MAX = 3.4028234663852886e38


def sanitize(msgid: int, fields) -> tuple:
    """fields made packable: integers clamped to their type (non-numbers -> 0), floats
    beyond float32 -> +-inf (the receiver then rejects them)."""
    out = []
    for code, v in zip(_CODES[msgid], fields):
        if code == "f":
            try:
                v = float(v)
            except (TypeError, ValueError):
                v = math.nan
            if abs(v) > _F32_MAX:
                v = math.copysign(math.inf, v)
        else:
            lo, hi = _INT_RANGE[code]
            try:
                v = int(v)
            except (TypeError, ValueError, OverflowError):
                v = 0
            v = lo if v < lo else hi if v > hi else v
        out.append(v)
    out += [0] * (len(_CODES[msgid]) - len(out))
    return tuple(out)


class PackCounter:
    """How many messages had to be sanitized to be packed (values out of range)."""
    clamped = 0


def pack_payload(msgid: int, fields) -> bytes:
    try:
        return _FMT[msgid].pack(*fields)
    except (struct.error, OverflowError, TypeError):
        PackCounter.clamped += 1
        return _FMT[msgid].pack(*sanitize(msgid, fields))


def wire_fields(msgid: int, fields) -> tuple:
    """What the receiver decodes from these fields: float32 rounding and clamping, no
    framing (for `uqh-sitl run`, identical to a frame through FastCodec.split)."""
    return _FMT[msgid].unpack(pack_payload(msgid, fields))


def wire_step(fields_list) -> dict:
    """wire_fields of each message of a step -> {msgid: fields}, as StepDecoder.step
    takes them (the fast path of `uqh-sitl run`)."""
    out = {}
    for i, f in fields_list:
        st = _FMT[i]
        try:
            out[i] = st.unpack(st.pack(*f))
        except (struct.error, OverflowError, TypeError):
            out[i] = wire_fields(i, f)
    return out


_LPN_ATT = struct.Struct("<" + _FMT[ID_LPN].format.lstrip("<") + _FMT[ID_ATT].format.lstrip("<"))


def wire_lpn_att(lpn, att):
    """wire_fields of LOCAL_POSITION_NED and ATTITUDE in one struct call -> (lpn, att), or
    None when a value needs clamping (then use wire_step)."""
    try:
        w = _LPN_ATT.unpack(_LPN_ATT.pack(*lpn, *att))
    except (struct.error, OverflowError, TypeError):
        return None
    return w[:7], w[7:]


def lpn_att_values(t_us: int, x, y, z, vx, vy, vz, phi, theta, psi, phi_rate, theta_rate, psi_rate) -> tuple:
    """lpn_fields(t_us, m) + att_fields(t_us, m) as one flat tuple, from the ENU values
    of a measurement (the usual step of `uqh-sitl run`, without a Measurement)."""
    ms = t_us // 1000
    return (ms, *enu_to_ned(x, y, z), *enu_to_ned(vx, vy, vz),
            ms, *attitude_enu_to_ned(phi, theta, psi), *rates_enu_to_ned(phi_rate, theta_rate, psi_rate))


def wire_lpn_att_values(values):
    """wire_lpn_att of lpn_att_values, flat (14 values), or None when a value needs
    clamping."""
    try:
        return _LPN_ATT.unpack(_LPN_ATT.pack(*values))
    except (struct.error, OverflowError, TypeError):
        return None


def wire(m: Measurement) -> Measurement:
    """What the autopilot decodes of a measurement after the link (float32, NED and back)."""
    return measurement_from_fields(wire_fields(ID_LPN, lpn_fields(0, m)), wire_fields(ID_ATT, att_fields(0, m)),
                                   t=m.t)


def wire_pwm(pwm):
    """HIL_ACTUATOR_CONTROLS carries float32 (what the simulator decodes of pwm)."""
    try:
        return _F4.unpack(_F4.pack(*pwm))
    except (struct.error, OverflowError, TypeError):
        return wire_fields(ID_ACT, actuator_fields(0, pwm, False))[2:6]


# -- the hot path: a struct codec for exactly the per-step messages ----------------------
# (ATTITUDE + LOCAL_POSITION_NED cost 3.5 us to encode and 3.7 us to decode, ~21 us
# through pymavlink's message objects; measured here). Frames are standard MAVLink 2
# (trailing zeros trimmed, X.25 CRC with crc_extra), so any MAVLink tool reads them;
# everything else on the link goes through pymavlink.
try:   # pymavlink's C CRC (fastcrc), when installed with it
    from pymavlink.dialects.v20.ardupilotmega import mcrf4xx as _mcrf4xx
except ImportError:  # pragma: no cover
    _mcrf4xx = None


def x25(data: bytes, extra: int) -> int:
    """MAVLink's X.25 (CRC-16/MCRF4XX) over data, then crc_extra."""
    if _mcrf4xx is not None:
        return _mcrf4xx(bytes((extra,)), _mcrf4xx(data, 0xFFFF))
    c = 0xFFFF
    for b in bytes(data) + bytes((extra,)):
        tmp = (b ^ c) & 0xFF
        tmp = (tmp ^ (tmp << 4)) & 0xFF
        c = ((c >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF
    return c


_EXTRA_BYTE = {i: bytes((c,)) for i, c in _CRC_EXTRA.items()}


class FastCodec:
    """Encoder/decoder of one end of the sim link (its own sequence numbers)."""

    def __init__(self, sysid: int, compid: int):
        self.sysid, self.compid = sysid, compid
        self.seq = 0

    def frame(self, msgid: int, *fields) -> bytes:
        fmt = _FMT[msgid]
        try:
            payload = fmt.pack(*fields)
        except (struct.error, OverflowError, TypeError):
            payload = pack_payload(msgid, fields)
        payload = payload.rstrip(b"\0") or b"\0"
        body = _HDR_BODY.pack(len(payload), 0, 0, self.seq, self.sysid, self.compid, msgid & 0xFFFF,
                              msgid >> 16) + payload
        self.seq = (self.seq + 1) & 0xFF
        if _mcrf4xx is not None:
            return b"\xfd" + body + _CRC.pack(_mcrf4xx(_EXTRA_BYTE[msgid], _mcrf4xx(body, 0xFFFF)))
        return b"\xfd" + body + _CRC.pack(x25(body, _CRC_EXTRA[msgid]))

    def sensors(self, t_us: int, m: Measurement, imu: ImuSample | None = None,
                battery: BatteryState | None = None, position: bool = True, **extra) -> bytes:
        """One step's datagram (see step_fields)."""
        return b"".join([self.frame(i, *f) for i, f in step_fields(t_us, m, imu, battery, position, **extra)])

    def actuators(self, t_us: int, pwm, armed: bool) -> bytes:
        return self.frame(ID_ACT, *actuator_fields(t_us, pwm, armed))

    @staticmethod
    def split(data: bytes):
        """-> ([(msgid, fields)], other_bytes): the hot messages decoded, the rest
        (heartbeat, origin, anything unknown) left for pymavlink. Never raises: a frame
        with a bad CRC or a payload longer than its message is dropped, and the scan
        resumes at the next start byte (a corrupted length cannot hide the next frame)."""
        out, rest = [], b""
        i, n = 0, len(data)
        while i + 12 <= n:
            if data[i] != 0xFD:
                if data[i] == 0xFE:              # MAVLink 1: pymavlink's
                    return out, rest + data[i:]
                j = data.find(b"\xfd", i + 1)
                if j < 0:
                    break
                i = j
                continue
            ln = data[i + 1]
            end = i + 12 + ln + (13 if data[i + 2] & 1 else 0)
            if end > n:                          # a datagram holds whole frames: corrupt
                j = data.find(b"\xfd", i + 1)
                if j < 0:
                    break
                i = j
                continue
            msgid = data[i + 7] | data[i + 8] << 8 | data[i + 9] << 16
            fmt = _FMT.get(msgid)
            if fmt is None or data[i + 2]:
                rest += data[i:end]
                i = end
                continue
            if ln <= fmt.size and _CRC.unpack_from(data, i + 10 + ln)[0] == \
                    x25(data[i + 1:i + 10 + ln], _CRC_EXTRA[msgid]):
                out.append((msgid, fmt.unpack(data[i + 10:i + 10 + ln].ljust(fmt.size, b"\0"))))
                i = end
            else:
                j = data.find(b"\xfd", i + 1)
                if j < 0:
                    break
                i = j
        return out, rest


# -- fields -> typed messages, validated -------------------------------------------------
def measurement_from_fields(lpn, att, t: float | None = None) -> Measurement | None:
    """LOCAL_POSITION_NED and ATTITUDE fields -> Measurement (t from time_boot_ms unless
    given), or None when a value is not finite or out of the link's ranges."""
    return measurement_from_lpn_att((*lpn, *att), lpn[0] / 1e3 if t is None else t)


def measurement_from_lpn_att(w, t: float) -> Measurement | None:
    """measurement_from_fields of LOCAL_POSITION_NED's and ATTITUDE's fields in one flat
    tuple (14 values, as wire_lpn_att_values returns them), at time t."""
    _, xn, ye, zd, vxn, vye, vzd, _, roll, pitch, yaw, rr, pr, yr = w
    H, V, W, A, R = POS_H_MAX_M, POS_V_MAX_M, VEL_MAX_MPS, ANGLE_MAX_RAD, RATE_MAX_RADPS
    # chained comparisons are False for NaN, so these also reject NaN and inf
    if not (-H < xn < H and -H < ye < H and -V < zd < V and -W < vxn < W and -W < vye < W and -W < vzd < W
            and -A < roll < A and -A < pitch < A and -A < yaw < A and -R < rr < R and -R < pr < R and -R < yr < R):
        return None
    x, y, z = ned_to_enu(xn, ye, zd)
    vx, vy, vz = ned_to_enu(vxn, vye, vzd)
    phi, theta, psi = attitude_ned_to_enu(roll, pitch, yaw)
    a, b, c = rates_ned_to_enu(rr, pr, yr)
    return Measurement(t, x, y, z, vx, vy, vz, phi, theta, psi, a, b, c)


def imu_from_fields(hs) -> ImuSample | None:
    t_us, ax, ay, az, gx, gy, gz = hs[:7]
    hpa, temp = hs[10], hs[13]
    G, R = ACCEL_MAX_MPS2, RATE_MAX_RADPS
    if not (-G < ax < G and -G < ay < G and -G < az < G and -R < gx < R and -R < gy < R and -R < gz < R
            and 0.0 < hpa < PRESS_MAX_HPA and TEMP_MIN_C < temp < TEMP_MAX_C):
        return None
    return ImuSample(t_us / 1e6, ax, ay, az, gx, gy, gz, hpa * 100.0, temp)


def battery_from_fields(bs, t: float) -> BatteryState | None:
    mah, _hj, _temp, v0 = bs[:4]
    ca, remaining = bs[13], bs[17]
    if v0 == 0xFFFF or not (0 <= v0 <= VOLT_MAX_V * 1000 and -CURR_MAX_A * 100 <= ca <= CURR_MAX_A * 100
                            and mah >= -1 and -1 <= remaining <= 100):
        return None
    return BatteryState(t, v0 / 1000.0, ca / 100.0, float(mah), remaining)


def step_time_us(msgs: dict) -> int | None:
    """The time (us) of the step in {msgid: fields}: HIL_SENSOR's time_usec, else
    ATTITUDE's time_boot_ms (a simulator without HIL_SENSOR); None without ATTITUDE or
    when the messages disagree on the time."""
    att = msgs.get(ID_ATT)
    if att is None:
        return None
    hs = msgs.get(ID_HIL_SENSOR)
    t_us = hs[0] if hs is not None else att[0] * 1000
    if att[0] != t_us // 1000:
        return None
    lpn = msgs.get(ID_LPN)
    if lpn is not None and lpn[0] != att[0]:
        return None
    return t_us


class StepDecoder:
    """One step's decoded fields -> (Measurement | None, ImuSample | None). Without a
    position (LOCAL_POSITION_NED missing) the measurement is a prediction with
    pos_valid=False: velocity and position integrated (trapezoid) from the last one with
    the IMU's specific force turned to ENU by the measured attitude, plus gravity; with
    no IMU, the position is held and the velocity taken as 0 (docs/contract.md §3)."""

    def __init__(self, gravity_mps2: float = GRAVITY_MPS2):
        self.g = gravity_mps2
        self.last: Measurement | None = None     # the last measurement handed out
        self._acc = None                         # its ENU acceleration (prediction only)
        self.rejected = 0                        # steps refused (a value out of range)
        self.predicted = 0                       # steps without a position (pos_valid False)
        self.battery_rejected = 0

    def reset(self) -> None:
        """A new timeline (the simulator restarted): nothing to predict from."""
        self.last = None
        self._acc = None

    def step(self, t_us: int, msgs: dict):
        """{msgid: fields} of the step at t_us (ATTITUDE required) -> (Measurement or None
        when rejected, ImuSample or None, BatteryState or None)."""
        t = t_us / 1e6
        get = msgs.get
        hs = get(ID_HIL_SENSOR)
        lpn = get(ID_LPN)
        imu = None
        if hs is not None:
            imu = imu_from_fields(hs)
        if hs is not None and imu is None:
            m = None
        elif lpn is not None:
            m = measurement_from_fields(lpn, msgs[ID_ATT], t)
            if m is not None:
                self.last, self._acc = m, None
        else:
            m = self._predict(t, msgs[ID_ATT], imu)
            self.predicted += m is not None
        if m is None:
            self.rejected += 1
        bs = get(ID_BATT)
        batt = None
        if bs is not None:
            batt = battery_from_fields(bs, t)
            self.battery_rejected += batt is None
        return m, imu, batt

    def position_step(self, t_us: int, lpn, att) -> Measurement | None:
        """step() of a step holding only LOCAL_POSITION_NED and ATTITUDE (the usual one)."""
        m = measurement_from_fields(lpn, att, t_us / 1e6)
        if m is None:
            self.rejected += 1
        else:
            self.last, self._acc = m, None
        return m

    def take(self, m: Measurement | None) -> Measurement | None:
        """A usual step decoded elsewhere (`uqh-sitl run`'s compiled link): the
        bookkeeping of position_step (None: rejected)."""
        if m is None:
            self.rejected += 1
        else:
            self.last = m
            self._acc = None
        return m

    def position_values_step(self, t_us: int, w) -> Measurement | None:
        """position_step() of the flat tuple of wire_lpn_att_values."""
        m = measurement_from_lpn_att(w, t_us / 1e6)
        if m is None:
            self.rejected += 1
        else:
            self.last = m
            self._acc = None
        return m

    def _predict(self, t: float, att, imu) -> Measurement | None:
        prev = self.last
        if prev is None:
            return None                          # nothing to predict from yet
        m = measurement_from_fields((0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), att, t)
        if m is None:
            return None
        m.pos_valid = False
        dt = t - prev.t
        if imu is None or not 0.0 < dt < 1.0:
            m.x, m.y, m.z = prev.x, prev.y, prev.z
            self._acc = None
        else:
            self._acc = integrate_imu(prev, m, self._acc, imu, dt, self.g)
            H, V, W = POS_H_MAX_M, POS_V_MAX_M, VEL_MAX_MPS
            if not (-H < m.x < H and -H < m.y < H and -V < m.z < V and -W < m.vx < W and -W < m.vy < W
                    and -W < m.vz < W):
                self._acc = None
                return None
        self.last = m
        return m
