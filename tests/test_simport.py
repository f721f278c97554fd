"""The autopilot's simulator port (docs/contract.md §3) in memory: bound to one
simulator, strangers ignored, nothing non-finite flown, any datagram survived, steps
taken once, and the new sim-link data (battery, IMU, position loss) handed to the flight
stack."""
import math
import random

from hypothesis import given, settings, strategies as st
from tools.examples import n_examples

from autopilot.common.messages import BatteryState, ImuSample, Measurement
from autopilot.endpoint.simport import REBIND_S, RESTART_AFTER, SimPort
from autopilot.mavlink.dialect import mav
from autopilot.mavlink.simlink import ID_ACT, FastCodec
from autopilot.mavlink.wire import MavWire

SIM_A = ("127.0.0.1", 40001)
SIM_B = ("127.0.0.1", 40002)


class FakeFlight:
    """Records what the port gives the flight stack."""

    def __init__(self):
        self.armed = False
        self.steps, self.batteries, self.imus = [], [], []
        self.n = 0

    def step(self, m):
        self.steps.append(m)
        self.n += 1
        return (0.01 * self.n, 0.2, 0.3, 0.4)

    def set_battery(self, b):
        self.batteries.append(b)

    def set_imu(self, s):
        self.imus.append(s)


class FakeServer:
    def __init__(self):
        self.origins, self.meas = [], []

    def set_origin(self, lat, lon, alt):
        self.origins.append((lat, lon, alt))

    def on_measurement(self, m):
        self.meas.append(m)


def port(peer=None):
    f, s = FakeFlight(), FakeServer()
    return SimPort(f, s, 1, MavWire(1, 1).parse, peer=peer), f, s


tx = FastCodec(200, 1)
sim_wire = MavWire(200, 1)


def step(t_us, m=None, imu=True, batt=None, position=True, origin=None):
    m = m or Measurement(t_us / 1e6, 1.0, 2.0, 3.0)
    data = tx.sensors(t_us, m, ImuSample(t_us / 1e6, az_mps2=-9.81) if imu is True else imu or None, batt,
                      position)
    if origin:
        data = sim_wire.pack(mav.MAVLink_gps_global_origin_message(*origin, 0)) + data
    return data


def answer(data):
    (msgid, f), = FastCodec.split(data)[0]
    assert msgid == ID_ACT
    return f[0], f[2:6]


def test_steps_once_repeats_answered_and_battery_imu_handed_over():
    p, f, s = port()
    b = BatteryState(0.0, 11.1, 12.0, 5.0, 90)
    t, pwm = answer(p.receive(step(0, batt=b), SIM_A, 0.0))
    assert t == 0 and len(f.steps) == 1 and p.stepped
    assert len(f.batteries) == 1 and f.batteries[0].voltage_v == 11.1 and f.batteries[0].remaining_pct == 90
    assert len(f.imus) == 1 and f.imus[0].az_mps2 == struct_f32(-9.81)
    again = p.receive(step(0), SIM_A, 0.01)                # the simulator re-sends step 0
    assert answer(again) == (0, pwm) and len(f.steps) == 1 and not p.stepped
    assert answer(p.receive(step(4000), SIM_A, 0.02))[0] == 4000 and len(f.steps) == 2
    assert p.stats["steps"] == 2 and p.stats["repeats"] == 1


def struct_f32(x):
    import struct
    return struct.unpack("<f", struct.pack("<f", x))[0]


def test_nan_and_out_of_range_steps_are_answered_with_the_last_commands_not_flown():
    p, f, _ = port()
    _, pwm0 = answer(p.receive(step(0), SIM_A, 0.0))
    for k, bad in enumerate([Measurement(0, math.nan), Measurement(0, 0, 0, 0, math.inf), Measurement(0, 5e6),
                             Measurement(0, psi=math.nan)], start=1):
        t, pwm = answer(p.receive(step(k * 4000, bad), SIM_A, 0.0))
        assert t == k * 4000 and pwm == pwm0             # the lockstep goes on with the last commands
    t, pwm = answer(p.receive(step(20000, imu=ImuSample(0.02, ax_mps2=math.nan)), SIM_A, 0.0))
    assert pwm == pwm0
    assert len(f.steps) == 1 and p.stats["rejected"] == 5
    for m in f.steps:
        assert all(math.isfinite(getattr(m, n)) for n in Measurement.__slots__ if n != "pos_valid")
    # the next good step is flown
    assert answer(p.receive(step(24000), SIM_A, 0.0))[1] != pwm0 and len(f.steps) == 2


def test_a_stranger_is_ignored_and_counted_origin_included():
    p, f, s = port()
    p.receive(step(0, origin=(486656000, 61557000, 200000)), SIM_A, 0.0)
    home = [(486656000 * 1e-7, 61557000 * 1e-7, 200.0)]
    assert s.origins == home and p.peer == SIM_A
    # another sender: valid steps, a far origin, garbage: nothing of it counts
    for k in range(10):
        assert p.receive(step(4000 * (k + 1), Measurement(0, 500.0), origin=(0, 0, 0)), SIM_B, 0.1) is None
    assert p.receive(b"\xfd\x01", SIM_B, 0.1) is None
    assert s.origins == home and len(f.steps) == 1
    assert p.stats["strangers"] == 11
    # the bound simulator is still served
    assert answer(p.receive(step(4000), SIM_A, 0.2))[0] == 4000 and len(f.steps) == 2


def test_binding_needs_a_valid_step_and_another_simulator_may_take_over_after_silence():
    p, f, s = port()
    # an origin alone or garbage does not bind
    assert p.receive(sim_wire.pack(mav.MAVLink_gps_global_origin_message(1, 2, 3, 0)), SIM_B, 0.0) is None
    assert p.peer is None and s.origins == []
    p.receive(step(0), SIM_A, 0.0)
    p.receive(step(4000), SIM_A, 1.0)
    assert p.receive(step(0), SIM_B, 1.0 + REBIND_S / 2) is None        # A is alive
    # A silent for longer than REBIND_S: B (a restarted simulator) binds, at its own time 0
    assert answer(p.receive(step(0, origin=(1, 2, 3)), SIM_B, 1.0 + 2 * REBIND_S))[0] == 0
    assert p.peer == SIM_B and s.origins == [(1e-7, 2e-7, 3e-3)] and len(f.steps) == 3
    assert p.stats["restarts"] == 1


def test_an_explicit_simulator_address_never_changes():
    p, f, _ = port(peer=SIM_A)
    assert p.receive(step(0), SIM_B, 0.0) is None
    assert p.receive(step(0), SIM_B, 1000.0) is None
    assert p.peer == SIM_A and not f.steps
    assert answer(p.receive(step(0), SIM_A, 1000.0))[0] == 0


def test_older_steps_are_dropped_and_a_restart_starts_a_new_timeline():
    p, f, _ = port()
    for k in range(5):
        p.receive(step(k * 4000), SIM_A, 0.0)
    assert p.receive(step(8000), SIM_A, 0.0) is None              # a late duplicate of step 2
    assert len(f.steps) == 5 and p.stats["stale"] == 1
    assert answer(p.receive(step(20000), SIM_A, 0.0))[0] == 20000
    # late copies of any older step, even many in a row, are only stale
    assert [p.receive(step(4000 * k), SIM_A, 0.0) for k in (1, 2, 3, 1, 2, 3, 4)] == [None] * 7
    assert len(f.steps) == 6 and p.stats["restarts"] == 0
    # the simulator restarted at 0: after RESTART_AFTER re-sends of its step 0 it is followed
    answers = [p.receive(step(0), SIM_A, 0.0) for _ in range(RESTART_AFTER)]
    assert answers[:-1] == [None] * (RESTART_AFTER - 1) and answer(answers[-1])[0] == 0
    assert p.stats["restarts"] == 1 and f.steps[-1].t == 0.0


def test_position_loss_gives_predicted_measurements():
    p, f, _ = port()
    for k in range(10):
        p.receive(step(k * 4000, Measurement(0, 1.0 + 0.004 * k, 2.0, 3.0, 1.0)), SIM_A, 0.0)
    for k in range(10, 20):
        p.receive(step(k * 4000, Measurement(k * 0.004), imu=ImuSample(0, az_mps2=-9.81), position=False),
                  SIM_A, 0.0)
    lost = f.steps[10:]
    assert all(not m.pos_valid for m in lost) and all(m.pos_valid for m in f.steps[:10])
    # flying on at 1 m/s East (no acceleration): x keeps growing, the rest held
    assert abs(lost[-1].x - (1.0 + 0.004 * 19)) < 1e-4 and abs(lost[-1].vx - 1.0) < 1e-4
    assert p.stats["predicted"] == 10


@settings(max_examples=n_examples(300), deadline=None)
@given(st.binary(max_size=300), st.integers(0, 2), st.floats(0, 10))
def test_any_datagram_from_anyone_never_raises(data, who, now):
    p, f, _ = port()
    p.receive(step(0), SIM_A, 0.0)
    out = p.receive(data, [SIM_A, SIM_B, "x"][who], now)
    assert out is None or isinstance(out, bytes)
    for m in f.steps:
        assert all(math.isfinite(getattr(m, n)) for n in ("x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi"))


@settings(max_examples=n_examples(300), deadline=None)
@given(st.integers(0, 10 ** 6), st.lists(st.tuples(st.integers(0, 10 ** 4), st.integers(0, 255)), max_size=6))
def test_mutated_steps_from_the_simulator_never_raise(seed, flips):
    rng = random.Random(seed)
    p, f, _ = port()
    p.receive(step(0), SIM_A, 0.0)
    data = bytearray(step(4000, Measurement(0, *(rng.uniform(-1e3, 1e3) for _ in range(6))),
                          batt=BatteryState(0, 11.0, 10.0, 1.0, 50)))
    for pos, val in flips:
        data[pos % len(data)] = val
    out = p.receive(bytes(data), SIM_A, 0.0)
    assert out is None or isinstance(out, bytes)
    for m in f.steps:
        assert all(math.isfinite(getattr(m, n)) for n in ("x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi"))
