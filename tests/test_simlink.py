"""The sim link codec (docs/contract.md §3): standard MAVLink 2 frames both ways, bit for
bit what pymavlink packs; decoding and packing that never raise; wire() equals the link."""
import math
import random
import struct

from hypothesis import given, settings, strategies as st
from tools.examples import n_examples
from pymavlink.dialects.v20 import ardupilotmega as mav

from autopilot.common.messages import BatteryState, ImuSample, Measurement
from autopilot.mavlink import simlink
from autopilot.mavlink.simlink import (ARMED, ID_ACT, ID_ATT, ID_BATT, ID_HIL_SENSOR, ID_LPN, FastCodec,
                                       StepDecoder, by_id, measurement_from_fields, step_fields, step_time_us,
                                       wire, wire_fields, wire_pwm)


def rand_meas(rng, t_us):
    return Measurement(t_us / 1e6, *(rng.uniform(-300, 300) for _ in range(6)),
                       *(rng.uniform(-3, 3) for _ in range(6)))


def rand_imu(rng, t):
    return ImuSample(t, *(rng.uniform(-30, 30) for _ in range(3)), *(rng.uniform(-5, 5) for _ in range(3)),
                     rng.uniform(80000, 102000), rng.uniform(-20, 40))


def rand_batt(rng, t):
    return BatteryState(t, rng.uniform(9, 12.6), rng.uniform(0, 60), rng.uniform(0, 5000), rng.randint(0, 100))


def test_frames_are_standard_mavlink_and_wire_equals_the_link():
    rng = random.Random(1)
    tx = FastCodec(200, 1)
    rx = mav.MAVLink(None)
    for k in range(200):
        t_us = k * 4000
        m = rand_meas(rng, t_us)
        data = tx.sensors(t_us, m)
        msgs = rx.parse_buffer(data)
        assert [x.get_type() for x in msgs] == ["LOCAL_POSITION_NED", "ATTITUDE"]
        assert msgs[0].time_boot_ms == t_us // 1000 and msgs[0].get_srcSystem() == 200
        fast, rest = FastCodec.split(data)
        assert rest == b"" and [f[0] for f in fast] == [ID_LPN, ID_ATT]
        got = measurement_from_fields(fast[0][1], fast[1][1])
        ref = wire(m)
        for name in Measurement.__slots__:
            assert getattr(got, name) == getattr(ref, name), name
        # float32 on the wire: close to, not equal to, the truth
        assert math.isclose(got.x, m.x, rel_tol=1e-6, abs_tol=1e-4)
        pwm = [rng.random() for _ in range(4)]
        act = rx.parse_buffer(tx.actuators(t_us, pwm, k % 2 == 0))[0]
        assert act.time_usec == t_us and list(act.controls[:4]) == list(wire_pwm(pwm))
        assert bool(act.mode & ARMED) == (k % 2 == 0)


def _pymavlink_message(msgid, fields):
    """The pymavlink message object of our field tuple (arrays regrouped)."""
    if msgid == ID_BATT:
        f = list(fields)
        return mav.MAVLink_battery_status_message(f[14], f[15], f[16], f[2], f[3:13], f[13], f[0], f[1], f[17],
                                                  f[18], f[19], f[20:24], f[24], f[25])
    if msgid == ID_ACT:
        return mav.MAVLink_hil_actuator_controls_message(fields[0], list(fields[2:18]), fields[18], fields[1])
    cls = simlink._CLASSES[msgid]
    return cls(*fields)


def test_every_sim_link_frame_is_byte_identical_to_pymavlinks():
    """Our struct codec packs exactly what pymavlink packs (payload truncation, CRC with
    crc_extra, sequence numbers), for all five messages, and pymavlink reads back the
    very values our decoder gives."""
    rng = random.Random(7)
    tx = FastCodec(200, 1)
    ref = mav.MAVLink(None, srcSystem=200, srcComponent=1)
    rx = mav.MAVLink(None)
    for k in range(100):
        t_us = k * 2500
        imu = rand_imu(rng, t_us / 1e6)
        fields = step_fields(t_us, rand_meas(rng, t_us), imu, rand_batt(rng, t_us / 1e6), k % 3 != 0,
                             pressure_alt_m=rng.uniform(0, 500), energy_j=rng.uniform(0, 2e5))
        fields.append((ID_ACT, simlink.actuator_fields(t_us, [rng.random() for _ in range(4)], k % 2 == 0)))
        for msgid, f in fields:
            ref.seq = tx.seq
            ours = tx.frame(msgid, *f)
            theirs = _pymavlink_message(msgid, wire_fields(msgid, f)).pack(ref)
            assert ours == theirs, (msgid, ours.hex(), theirs.hex())
            (got_id, got), = FastCodec.split(ours)[0]
            assert got_id == msgid and got == wire_fields(msgid, f)
            back = rx.parse_buffer(ours)[0]
            assert back.get_msgId() == msgid and back.get_srcSystem() == 200
    # pymavlink -> our decoder: the fields pymavlink reads are the ones we read
    for msgid, f in step_fields(4000, rand_meas(rng, 4000), rand_imu(rng, 0.004), rand_batt(rng, 0.004)):
        frame = _pymavlink_message(msgid, wire_fields(msgid, f)).pack(ref)
        assert FastCodec.split(frame)[0] == [(msgid, wire_fields(msgid, f))]


def test_pymavlink_frames_decode_and_others_pass_through():
    out = mav.MAVLink(None, 1, 1)
    data = (mav.MAVLink_hil_actuator_controls_message(8000, [0.5, 0.25, 0, 1] + [0] * 12, ARMED, 0).pack(out) +
            mav.MAVLink_heartbeat_message(2, 3, 0, 0, 0, 3).pack(out) +
            mav.MAVLink_gps_global_origin_message(486656000, 61557000, 200000, 0).pack(out))
    fast, rest = FastCodec.split(data)
    assert fast[0][0] == ID_ACT and fast[0][1][0] == 8000 and fast[0][1][2:6] == (0.5, 0.25, 0.0, 1.0)
    assert [m.get_type() for m in mav.MAVLink(None).parse_buffer(rest)] == ["HEARTBEAT", "GPS_GLOBAL_ORIGIN"]


def test_corrupt_frames_are_dropped_and_the_next_frame_survives():
    tx = FastCodec(200, 1)
    data = bytearray(tx.sensors(4000, Measurement(0.004, 1, 2, 3)))
    data[12] ^= 0xFF             # a payload byte of the first frame
    fast, _ = FastCodec.split(bytes(data))
    assert [f[0] for f in fast] == [ID_ATT]
    # a corrupted length byte must not swallow the frame after it
    data = bytearray(tx.sensors(4000, Measurement(0.004, 1, 2, 3)))
    data[1] = 200
    assert [f[0] for f in FastCodec.split(bytes(data))[0]] == [ID_ATT]
    # a payload longer than the message (with a valid CRC) is refused, not unpacked
    payload = bytes(40)
    body = bytes([len(payload), 0, 0, 0, 200, 1, ID_ATT, 0, 0]) + payload
    frame = b"\xfd" + body + struct.pack("<H", simlink.x25(body, simlink._CRC_EXTRA[ID_ATT]))
    assert FastCodec.split(frame) == ([], b"")
    assert FastCodec.split(b"\x00garbage" * 3) == ([], b"")   # nothing that could be a frame
    assert FastCodec.split(b"") == ([], b"")


@settings(max_examples=n_examples(600), deadline=None)
@given(st.binary(max_size=400))
def test_random_bytes_never_raise(data):
    fast, rest = FastCodec.split(data)
    assert isinstance(rest, bytes)
    for msgid, f in fast:
        assert len(f) == len(simlink._CODES[msgid])


def _valid_step(seed):
    rng = random.Random(seed)
    t_us = rng.randrange(0, 10 ** 9, 4000)
    return b"".join(FastCodec(200, 1).frame(i, *f) for i, f in step_fields(
        t_us, rand_meas(rng, t_us), rand_imu(rng, t_us / 1e6), rand_batt(rng, t_us / 1e6)))


@settings(max_examples=n_examples(600), deadline=None)
@given(st.integers(0, 1000), st.lists(st.tuples(st.integers(0, 10 ** 6), st.integers(0, 255)), max_size=8),
       st.integers(0, 400), st.booleans())
def test_mutated_datagrams_never_raise(seed, flips, cut, cut_it):
    """Bit flips, overwritten bytes and truncation anywhere in a valid step."""
    data = bytearray(_valid_step(seed))
    for pos, val in flips:
        data[pos % len(data)] = val
    if cut_it:
        data = data[:cut % (len(data) + 1)]
    fast, _ = FastCodec.split(bytes(data))
    msgs = by_id(fast)
    if step_time_us(msgs) is not None:
        m, imu, batt = StepDecoder().step(step_time_us(msgs), msgs)
        for v in ([] if m is None else [m.x, m.y, m.z, m.vx, m.vy, m.vz, m.phi, m.theta, m.psi]):
            assert math.isfinite(v)


finite = st.floats(allow_nan=False, allow_infinity=False)
anyfloat = st.one_of(st.floats(), st.sampled_from([1e300, -1e300, 3.5e38, math.inf, -math.inf, math.nan]))
anyint = st.one_of(st.integers(-2 ** 70, 2 ** 70), st.sampled_from([-1, 0, 2 ** 31, 2 ** 32, 2 ** 64]))


@settings(max_examples=n_examples(400), deadline=None)
@given(st.sampled_from(sorted(simlink._CLASSES)), st.data())
def test_packing_any_values_never_raises(msgid, data):
    """Values out of any field's range are clamped (integers) or become +-inf (floats),
    counted, never an exception: the simulator and the autopilot keep going."""
    codes = simlink._CODES[msgid]
    fields = [data.draw(anyfloat if c == "f" else anyint) for c in codes]
    before = simlink.PackCounter.clamped
    frame = FastCodec(200, 1).frame(msgid, *fields)
    (got_id, got), = FastCodec.split(frame)[0]
    assert got_id == msgid
    try:
        expect = struct.unpack(simlink._FMT[msgid].format, struct.pack(simlink._FMT[msgid].format, *fields))
        assert simlink.PackCounter.clamped == before
    except (struct.error, OverflowError):
        expect = [(math.copysign(math.inf, v) if abs(v) > simlink._F32_MAX else
                   struct.unpack("<f", struct.pack("<f", v))[0]) if c == "f" else
                  min(max(v, simlink._INT_RANGE[c][0]), simlink._INT_RANGE[c][1]) for c, v in zip(codes, fields)]
        assert simlink.PackCounter.clamped == before + 1
    for g, e in zip(got, expect):
        assert g == e or (math.isnan(g) and math.isnan(e))


def test_non_finite_or_absurd_values_are_rejected_not_flown():
    dec = StepDecoder()
    ok = Measurement(0.0, 1, 2, 3)
    fields = dict(step_fields(4000, ok, ImuSample(0.004, az_mps2=-9.81)))
    assert dec.step(4000, {i: wire_fields(i, f) for i, f in fields.items()})[0] is not None
    for bad in (Measurement(0.0, math.nan), Measurement(0.0, 0, 0, math.inf), Measurement(0.0, 2e6),
                Measurement(0.0, 0, 0, 0, 1e4), Measurement(0.0, 1e39), Measurement(0.0, psi=math.nan)):
        f = {i: wire_fields(i, x) for i, x in step_fields(8000, bad, ImuSample(0.008))}
        assert dec.step(8000, f)[0] is None
    for bad in (ImuSample(0.0, ax_mps2=math.nan), ImuSample(0.0, gz_radps=math.inf), ImuSample(0.0, pressure_pa=0.0),
                ImuSample(0.0, temperature_c=1e3)):
        f = {i: wire_fields(i, x) for i, x in step_fields(8000, ok, bad)}
        assert dec.step(8000, f)[0] is None
    assert dec.rejected == 10


def test_step_time_comes_from_hil_sensor_in_microseconds():
    """Exchange periods that are not whole milliseconds (2500 us at 400 Hz) keep their
    time; the messages must agree on it."""
    m = Measurement()
    for t_us in (0, 2500, 5000, 7500, 123456789):
        msgs = by_id(FastCodec.split(FastCodec(200, 1).sensors(t_us, m, ImuSample()))[0])
        assert step_time_us(msgs) == t_us
    msgs = by_id(FastCodec.split(FastCodec(200, 1).sensors(4000, m))[0])     # no HIL_SENSOR: ms
    assert step_time_us(msgs) == 4000
    msgs[ID_ATT] = (5,) + msgs[ID_ATT][1:]
    assert step_time_us(msgs) is None                                          # LPN says 4 ms
    assert step_time_us({ID_LPN: msgs[ID_LPN]}) is None                        # no ATTITUDE


def test_prediction_without_position_follows_the_imu():
    """Position lost: velocity and position integrate the specific force turned to ENU
    by the attitude, plus gravity (here a constant 2 m/s^2 East at 10 degrees of roll)."""
    dec = StepDecoder(gravity_mps2=9.81)
    phi = math.radians(10)
    m0 = Measurement(0.0, 10, 20, 5, 1.0, 0, 0, phi, 0, 0)
    f = {i: wire_fields(i, x) for i, x in step_fields(0, m0, ImuSample(0.0, az_mps2=-9.81))}
    assert dec.step(0, f)[0].pos_valid
    # specific force for a = (2, 0, 0) ENU at attitude (phi, 0, 0): R^T (a + g up), FRD
    from autopilot.common.frames import enu_to_body_frd
    fx, fy, fz = enu_to_body_frd(phi, 0.0, 0.0, 2.0, 0.0, 9.81)
    for k in range(1, 251):
        t_us = k * 4000
        f = {i: wire_fields(i, x) for i, x in step_fields(
            t_us, Measurement(t_us / 1e6, phi=phi), ImuSample(t_us / 1e6, fx, fy, fz), position=False)}
        m, imu, _ = dec.step(t_us, f)
        assert not m.pos_valid and imu is not None
    # after 1 s: v = 1 + 2 = 3 m/s, x = 10 + 1 + 1 = 12 m (float32 on the wire)
    assert abs(m.vx - 3.0) < 1e-4 and abs(m.x - 12.0) < 1e-4
    assert abs(m.y - 20) < 1e-4 and abs(m.z - 5) < 1e-4 and abs(m.vz) < 1e-4
    assert dec.predicted == 250


def test_prediction_needs_a_fix_first_and_holds_without_imu():
    dec = StepDecoder()
    f = {i: wire_fields(i, x) for i, x in step_fields(0, Measurement(), position=False)}
    assert dec.step(0, f)[0] is None          # nothing to predict from: rejected
    f = {i: wire_fields(i, x) for i, x in step_fields(4000, Measurement(0.004, 3, 4, 5, 1, 1, 1))}
    dec.step(4000, f)
    f = {i: wire_fields(i, x) for i, x in step_fields(8000, Measurement(0.008), position=False)}
    m = dec.step(8000, f)[0]
    assert (m.x, m.y, m.z, m.vx, m.vy, m.vz, m.pos_valid) == (3, 4, 5, 0, 0, 0, False)


def test_battery_status_round_trip():
    b = BatteryState(1.0, 11.4321, 17.256, 1234.4, 77)
    (i, f), = [x for x in step_fields(1000, Measurement(), battery=b, energy_j=98765.0) if x[0] == ID_BATT]
    msg = mav.MAVLink(None).parse_buffer(FastCodec(200, 1).frame(i, *f))[0]
    assert msg.voltages[0] == 11432 and list(msg.voltages[1:]) == [65535] * 9
    assert msg.current_battery == 1726 and msg.current_consumed == 1234 and msg.energy_consumed == 988
    assert msg.battery_remaining == 77 and msg.type == mav.MAV_BATTERY_TYPE_LIPO
    got = simlink.battery_from_fields(wire_fields(i, f), 1.0)
    assert (got.voltage_v, got.current_a, got.consumed_mah, got.remaining_pct) == (11.432, 17.26, 1234.0, 77)
    assert simlink.battery_from_fields(wire_fields(i, simlink.battery_fields(BatteryState(0, math.nan))), 0) is None


def test_hil_sensor_carries_the_imu():
    imu = ImuSample(0.5, 0.1, -0.2, -9.8, 0.01, 0.02, -0.03, 98945.3, 13.7)
    frame = FastCodec(200, 1).frame(ID_HIL_SENSOR, *simlink.hil_sensor_fields(500000, imu, 200.0))
    msg = mav.MAVLink(None).parse_buffer(frame)[0]
    assert msg.get_type() == "HIL_SENSOR" and msg.time_usec == 500000
    assert math.isclose(msg.zacc, -9.8, rel_tol=1e-6) and math.isclose(msg.abs_pressure, 989.453, rel_tol=1e-6)
    assert math.isclose(msg.pressure_alt, 200.0) and math.isclose(msg.temperature, 13.7, rel_tol=1e-6)
    assert msg.fields_updated & 0x1FFF == 0x7 | 0x38 | 0x200 | 0x800 | 0x1000    # accel, gyro, baro, temp; no mag
    got = simlink.imu_from_fields(FastCodec.split(frame)[0][0][1])
    assert math.isclose(got.pressure_pa, 98945.3, rel_tol=1e-6) and got.t == 0.5


def test_both_ends_pick_the_same_core_from_the_link_port(monkeypatch):
    from autopilot.mavlink.simlink import lockstep_core
    assert lockstep_core(4560, {0, 1}) == 0 and lockstep_core(4561, {1, 0}) == 1
    assert lockstep_core(4562, {2, 5, 7}) == lockstep_core(4562, [7, 5, 2]) == 7     # 4562 % 3 = 2: the third
    assert lockstep_core(4560, {3}) is None                   # nothing to choose
    monkeypatch.setenv("UQH_AUTOPIN", "0")
    assert lockstep_core(4560, {0, 1}) is None
