"""The per-step fast paths of `uqh-sitl run` and the 250 Hz stages compute exactly what
their plain definitions compute (bench/rtf.py measures the speed; docs/notes/h-perf.md):
the compiled sim link against the interpreted link, the mixer's and the dead
reckoning's conditional expressions against min()/max(), the fuzzy-PD torque against
fuzzy_gains (Eq. 16-17), the battery failsafe's memo against a fresh state every step."""
import dataclasses
import math
import random
import struct

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from tools.examples import n_examples

from autopilot.common.messages import COURSE, MOTORS_RUN, BatteryState, Measurement, Setpoint
from autopilot.common.modes import Mode
from autopilot.control import kernel as control_kernel
from autopilot.control.attitude import FuzzyPD, fuzzy_gains
from autopilot.control.controller import ControlConfig, Controller, _fz
from autopilot.control.mixer import Mixer, unmix
from autopilot.mavlink.simlink import att_fields, lpn_fields, measurement_from_fields, wire_fields, ID_ATT, ID_LPN
from autopilot.estimation.dead_reckoning import DeadReckoning
from autopilot.navigation.failsafe import FailsafeConfig, Failsafes
from uqh_sitl.runner import simstep
from uqh_sitl.runner.run import run_scenario
from uqh_sitl.scenarios.scenario import load_scenario

SPECIAL = (0.0, -0.0, 1.0, -1.0, 1e-300, -1e-300, 1e300, -1e300, math.inf, -math.inf, math.nan)


def bits(x):
    return "nan" if x != x else struct.pack("<d", x)


def same(a, b):
    """Tuples equal bit for bit (the sign of zero counts, NaN equals NaN)."""
    return len(a) == len(b) and all(bits(x) == bits(y) for x, y in zip(a, b))


# -- the sim link -----------------------------------------------------------------------
def test_link_reference_is_what_the_autopilot_decodes_from_the_link():
    rng = random.Random(3)
    for _ in range(300):
        v = tuple(rng.uniform(-500, 500) for _ in range(6)) + tuple(rng.uniform(-4, 4) for _ in range(6))
        m = Measurement(0.25, *v)
        ref = measurement_from_fields(wire_fields(ID_LPN, lpn_fields(250000, m)),
                                      wire_fields(ID_ATT, att_fields(250000, m)), 0.25)
        got = simstep.link_reference(v)
        assert got[0] == simstep.LINK_OK
        assert same(got[1:], tuple(getattr(ref, k) for k in Measurement.__slots__[1:13]))
    assert simstep.link_reference((1e7,) + (0.0,) * 11)[0] == simstep.LINK_REJECTED   # beyond POS_H_MAX_M
    assert simstep.link_reference((1e39,) + (0.0,) * 11)[0] == simstep.LINK_REJECTED  # beyond float32
    assert simstep.link_reference((0.0,) * 8 + (math.inf,) + (0.0,) * 3)[0] == simstep.LINK_INTERPRETED


def _kernel():
    k = simstep.link_kernel()
    if k is None:
        pytest.skip("numba not in use (UQH_NO_NUMBA=1): run_scenario uses the interpreted link")
    return k


def test_compiled_link_is_the_interpreted_link_on_the_check_values():
    k = _kernel()
    vals = simstep.link_check_values()
    assert len(vals) > 200
    for v in vals:
        assert same(k(*v), simstep.link_reference(v)), v


@settings(max_examples=n_examples(300), deadline=None)
@given(st.lists(st.one_of(st.floats(-2e6, 2e6), st.floats(allow_nan=True, allow_infinity=True),
                          st.sampled_from(SPECIAL)), min_size=12, max_size=12))
def test_compiled_link_is_the_interpreted_link_on_any_values(v):
    assert same(_kernel()(*v), simstep.link_reference(tuple(v)))


def test_a_compiled_link_that_disagrees_is_recompiled_then_refused(monkeypatch):
    _kernel()

    class Stale:                 # as a stale numba cache would: one value off in the last bit
        recompiled = 0

        def __call__(self, *v):
            r = simstep.link_reference(v)
            return r[:1] + (math.nextafter(r[1], math.inf),) + r[2:] if r[0] == simstep.LINK_OK else r

        def recompile(self):
            self.recompiled += 1

    stale = Stale()
    monkeypatch.setattr(simstep, "_link_kernel", stale)
    with pytest.warns(RuntimeWarning, match="interpreted"):
        assert simstep._compile_link_kernel() is None
    assert stale.recompiled == 1


@pytest.mark.parametrize("lost", [None, (6.0, 1.5)])
def test_run_scenario_is_the_same_with_the_compiled_and_the_interpreted_link(monkeypatch, lost):
    _kernel()
    scn = dataclasses.replace(load_scenario("paper-2-noisy"), duration=12.0)
    if lost:
        scn = dataclasses.replace(scn, position_lost_at=lost[0], position_lost_for=lost[1])
    a = run_scenario(scn, seed=5)
    monkeypatch.setattr(simstep, "_KERNEL", [None])
    b = run_scenario(scn, seed=5)
    assert len(a.xs) == len(b.xs) > 2000
    assert a.xs == b.xs and a.ys == b.ys and a.rows == b.rows and a.events == b.events
    assert (a.rejected_steps, a.predicted_steps) == (b.rejected_steps, b.predicted_steps)
    if lost:
        assert a.predicted_steps == pytest.approx(1.5 * 250, abs=1)


# -- control --------------------------------------------------------------------------------
def mix_by_min_max(m, uz, u_th, u_ph, u_ps):
    """The mixer's definition (docs/paper.md §1), with min()/max() and unmix."""
    umax = m.u_max
    uz = min(max(uz, 0.0), 4.0 * umax)
    a = 0.25 * uz
    t = u_th / (2.0 * m.L)
    r = u_ph / (2.0 * m.L)
    t = min(max(t, -0.5 * umax), 0.5 * umax)      # tilt first, within the rotors' range
    r = min(max(r, -0.5 * umax), 0.5 * umax)
    need = max(abs(t), abs(r))
    a = min(max(a, need), umax - need)            # the collective makes room for it
    b = u_ps / (4.0 * m.Cm)
    b_hi = min(umax - (a + abs(t)), (a - abs(r)))
    b_lo = -min(a - abs(t), umax - (a + abs(r)))
    b = min(max(b, b_lo), b_hi) if b_hi >= b_lo else 0.0
    u = unmix(4.0 * a, 2.0 * m.L * t, 2.0 * m.L * r, 4.0 * m.Cm * b, m.L, m.Cm)
    k = 1.0 / umax
    return tuple(x * k for x in u)


def test_mixer_is_its_min_max_definition():
    m = Mixer(0.2, 0.0023, 12.0, 0.5)
    rng = random.Random(7)
    cases = [(rng.uniform(-5, 30), rng.gauss(0, 1), rng.gauss(0, 1), rng.gauss(0, 0.05)) for _ in range(3000)]
    cases += [(rng.choice(SPECIAL), rng.choice(SPECIAL), rng.choice(SPECIAL), rng.choice(SPECIAL)) for _ in range(3000)]
    cases += [(24.0, 0.0, 0.0, 0.1), (0.0, 1.0, -1.0, 0.0), (12.0, 5.0, 5.0, 5.0)]   # saturations
    for c in cases:
        assert same(m.mix(*c), mix_by_min_max(m, *c)), c


def test_fuzzy_pd_torque_is_eq15_with_the_gains_of_fuzzy_gains():
    pd = FuzzyPD(0.48, 1.08, 0.168, 0.36, 0.3, 1.5)
    rng = random.Random(11)
    for _ in range(5000):
        e, rate = rng.gauss(0, 0.3), rng.gauss(0, 2.0)
        u = pd.torque(e, rate)
        ec = min(max(e, -0.3), 0.3)
        kpn, kdn = fuzzy_gains(ec * pd.inv_e, -rate * pd.inv_de)
        kp, kd = 0.48 + pd.kp_span * kpn, 0.168 + pd.kd_span * kdn
        assert (bits(pd.kp), bits(pd.kd), bits(u)) == (bits(kp), bits(kd), bits(kp * ec - kd * rate))
    with pytest.raises(ValueError):          # as fuzzy_gains: int(NaN)
        pd.torque(0.1, math.nan)


def _attitude_kernel():
    k = control_kernel.attitude_kernel()
    if k is None:
        pytest.skip("numba not in use (UQH_NO_NUMBA=1): the controller runs the interpreted stages")
    return k


def test_the_compiled_control_stage_is_in_use_where_numba_is():
    """A kernel that the check at first use refuses would make the tests below skip: with
    numba installed (and UQH_NO_NUMBA unset) it must be the one in use."""
    import os
    pytest.importorskip("numba")
    if os.environ.get("UQH_NO_NUMBA"):
        pytest.skip("UQH_NO_NUMBA=1")
    assert control_kernel.attitude_kernel() is control_kernel.stage
    assert Controller()._kernel is control_kernel.stage


def test_compiled_control_stage_is_the_interpreted_one_on_the_check_values():
    k = _attitude_kernel()
    objs = control_kernel.stage_objects()
    r = [control_kernel.stage_same(k, v, objs) for v in control_kernel.check_values()]
    assert False not in r
    assert r.count(True) > 1500 and r.count(None) > 50     # compared, and handed over (NaN, inf)


FLOAT = st.one_of(st.floats(-50.0, 50.0), st.floats(allow_nan=True, allow_infinity=True),
                  st.sampled_from(control_kernel.SPECIAL))


def _stage_row(height_on, horizontal, st16, cruise5, u_int=0.0, turn_sign=0.0):
    vx, vy = cruise5[2], cruise5[3]
    return (height_on, horizontal, *st16, *cruise5, math.hypot(vx, vy), u_int, turn_sign)


@settings(max_examples=n_examples(500), deadline=None)
@given(st.booleans(), st.sampled_from((0, 1, 2)), st.lists(FLOAT, min_size=16, max_size=16),
       st.lists(FLOAT, min_size=6, max_size=6), st.sampled_from((-1.0, 0.0, 1.0)))
def test_compiled_control_stage_is_the_interpreted_one_on_any_values(height_on, horizontal, v, cr, turn_sign):
    row = _stage_row(height_on, horizontal, v, cr[:5], cr[5], turn_sign)
    assert control_kernel.stage_same(_attitude_kernel(), row) is not False


@settings(max_examples=n_examples(300), deadline=None)
@given(st.floats(-1e4, 1e4), st.floats(-1e4, 1e4))
def test_compiled_height_loop_cos_is_math_cos(theta, phi):
    """The kernel's cos is the C library's, as math.cos: the bounded and the unbounded
    branch at any tilt, hover state otherwise."""
    v = _stage_row(True, 2, (0.0, 0.004, 10.0, 0.0, 10.0, 0.0, 0.5, 0.0, theta, 0.0, 0.0, phi, 0.0, 0.0, 0.0, 0.0),
                   (0.0,) * 5)
    assert control_kernel.stage_same(_attitude_kernel(), v) is True
    v = _stage_row(True, 2, (0.0, 0.004, 30.0, 0.0, 10.0, 0.0, 0.5, 0.0, theta, 0.0, 0.0, phi, 0.0, 0.0, 0.0, 0.0),
                   (0.0,) * 5)
    assert control_kernel.stage_same(_attitude_kernel(), v) is True


@settings(max_examples=n_examples(300), deadline=None)
@given(st.floats(-1e6, 1e6), st.floats(-1e6, 1e6))
def test_compiled_attitude_targets_atan2_is_math_atan2(ax, ay):
    """The kernel's atan2, cos and sqrt are math's: the attitude targets of any
    acceleration, within and beyond the tilt limit, signed zeros included."""
    for a, b in ((ax, ay), (ax * 1e-3, ay * 1e-3), (-0.0, ay), (ax, -0.0)):
        v = _stage_row(True, 1, (0.0, 0.004, 10.0, 0.0, 10.0, 0.0, 0.5, a, 0.0, 0.0, b, 0.0, 0.0, 0.0, 0.0, 0.0),
                       (0.0,) * 5)
        assert control_kernel.stage_same(_attitude_kernel(), v) is True


@settings(max_examples=n_examples(300), deadline=None)
@given(st.floats(0.0, 20.0), st.floats(-7.0, 7.0), st.floats(-20.0, 20.0), st.floats(-20.0, 20.0),
       st.floats(-3.0, 3.0), st.floats(-1.0, 1.0), st.sampled_from((-1.0, 0.0, 1.0)), st.floats(-7.0, 7.0))
def test_compiled_course_loop_is_cruise_accel(U_ref, course, vx, vy, a_ff, u_int, turn_sign, psi):
    """The course loop at any speed (below and above 2 m/s), course, state and heading:
    atan2, cos, sin and the yaw wrap are math's."""
    for k in (1.0, 0.05):
        v = _stage_row(True, 0, (0.0, 0.004, 10.0, 0.0, 10.0, 0.0, 0.5, 0.0, 0.02, 0.0, 0.0, -0.01, 0.0, psi + 0.1,
                                 psi, 0.0), (U_ref, course, vx * k, vy * k, a_ff), u_int, turn_sign)
        assert control_kernel.stage_same(_attitude_kernel(), v) is True


def test_compiled_control_stage_has_no_fused_multiply_add():
    """numba without fastmath must not contract a * b + c: the kernel compiled afresh from
    its source with the module's flags (cached code has no assembly to inspect)."""
    _attitude_kernel()
    from numba import njit
    fresh = njit(cache=False, fastmath=False)(control_kernel.stage.py_func)
    objs = control_kernel.stage_objects()
    fresh(np.array(control_kernel.kernel_config(*objs)), np.zeros(6), *control_kernel.check_values()[0])
    asm = "".join(fresh.inspect_asm(sig) for sig in fresh.signatures).lower()
    assert asm.count("mulsd") >= 30          # the loops' and the mixer's products are in it
    assert "fma" not in asm


def test_a_compiled_control_stage_that_disagrees_is_recompiled_then_refused(monkeypatch):
    real = _attitude_kernel()

    class Stale:                 # as a stale numba cache would: one value off in the last bit
        recompiled = 0

        def __call__(self, *v):
            r = real(*v)
            return (math.nextafter(r[0], math.inf),) + r[1:]

        def recompile(self):
            self.recompiled += 1

    stale = Stale()
    monkeypatch.setattr(control_kernel, "stage", stale)
    monkeypatch.setattr(control_kernel, "_KERNEL", [])
    with pytest.warns(RuntimeWarning, match="interpreted"):
        assert control_kernel.attitude_kernel() is None
    assert stale.recompiled == 1
    assert Controller()._kernel is None


def test_a_replaced_mixer_torque_height_or_tilt_turns_the_compiled_stage_off(monkeypatch):
    from autopilot.control.height import HeightPID
    from autopilot.control.velocity import VelocityLoops
    _attitude_kernel()
    assert Controller()._kernel is not None
    for cls, name, f in ((Mixer, "mix", lambda self, *u: (0.5,) * 4), (FuzzyPD, "torque", lambda self, e, r: 0.0),
                         (HeightPID, "thrust", lambda self, *a: 10.0),
                         (VelocityLoops, "attitude_targets", lambda self, ax, ay: (0.0, 0.0)),
                         (VelocityLoops, "cruise_accel", lambda self, *a: (0.0, 0.0))):
        monkeypatch.setattr(cls, name, f)
        assert Controller()._kernel is None, name
        monkeypatch.undo()


def _two_controllers():
    a, b = Controller(), Controller()
    b._kernel = None
    return a, b


def test_the_controller_raises_as_the_interpreted_one_on_a_nan_rate_or_an_infinite_angle():
    _attitude_kernel()
    for field, value in (("theta_rate", math.nan), ("psi_rate", math.nan), ("psi", math.inf),
                         ("theta", math.inf), ("phi", -math.inf)):
        msgs = []
        for c in _two_controllers():
            sp = Setpoint()
            sp.motors, sp.horizontal, sp.speed_mps, sp.z_m = MOTORS_RUN, COURSE, 3.0, 10.0
            m = Measurement(0.0, 0.0, 0.0, 9.0, 1.0, 0.0, 0.0, 0.01, 0.02, 0.3, 0.01, 0.02, 0.03)
            c.step(sp, m, 0.004)
            setattr(m, field, value)
            with pytest.raises(ValueError) as ei:
                c.step(sp, m, 0.004)
            msgs.append((str(ei.value), bits(c.height.z_int)))
        assert msgs[0] == msgs[1], field


def test_the_controller_is_the_same_compiled_and_interpreted_in_every_horizontal_and_vertical_mode():
    _attitude_kernel()
    from autopilot.common.messages import ATTITUDE, VELOCITY
    rng = random.Random(5)
    (a, b), n = _two_controllers(), 0
    for k in range(3000):
        sp = Setpoint()
        sp.motors = MOTORS_RUN
        sp.horizontal = (COURSE, VELOCITY, ATTITUDE)[k // 50 % 3]
        sp.vertical = k // 150 % 2 == 1
        sp.speed_mps, sp.course_rad, sp.yaw_rad = rng.uniform(0, 15), rng.uniform(-4, 4), rng.uniform(-4, 4)
        sp.vx_mps, sp.vy_mps, sp.theta_d_rad, sp.phi_d_rad = (rng.gauss(0, 5), rng.gauss(0, 5), rng.gauss(0, 0.3),
                                                             rng.gauss(0, 0.3))
        sp.z_m, sp.vz_mps, sp.throttle = rng.uniform(0, 40), rng.gauss(0, 1), rng.uniform(-0.2, 1.2)
        m = Measurement(k * 0.004, 0.0, 0.0, rng.uniform(0, 40), rng.gauss(0, 5), rng.gauss(0, 5), rng.gauss(0, 2),
                        rng.gauss(0, 0.3), rng.gauss(0, 0.3), rng.uniform(-4, 4), rng.gauss(0, 1), rng.gauss(0, 1),
                        rng.gauss(0, 1))
        pa, pb = a.step(sp, m, 0.004), b.step(sp, m, 0.004)
        assert list(map(bits, pa)) == list(map(bits, pb)), k
        for x, y in ((a.status, b.status),):
            assert [bits(v) for v in (x.theta_d, x.phi_d, x.psi_d, x.uz_N)] == \
                [bits(v) for v in (y.theta_d, y.phi_d, y.psi_d, y.uz_N)], k
        assert bits(a.height.z_int) == bits(b.height.z_int), k
        assert (bits(a.velocity.u_int), a.velocity.turn_sign) == (bits(b.velocity.u_int), b.velocity.turn_sign), k
        assert [bits(pd.kp) for pd in (a.pitch, a.roll, a.yaw)] == [bits(pd.kp) for pd in (b.pitch, b.roll, b.yaw)]
        n += a.height.z_int != 0.0
    assert n > 500                       # the integrator ran


def test_run_scenario_is_the_same_with_the_compiled_and_the_interpreted_control_stage(monkeypatch):
    _attitude_kernel()
    scn = dataclasses.replace(load_scenario("paper-2-noisy"), duration=12.0)
    a = run_scenario(scn, seed=3)
    monkeypatch.setattr(control_kernel, "_KERNEL", [None])
    b = run_scenario(scn, seed=3)
    assert len(a.xs) == len(b.xs) > 2000
    assert a.xs == b.xs and a.ys == b.ys and a.rows == b.rows and a.events == b.events


def test_dead_reckoning_thrust_is_the_clamped_sum():
    dr = DeadReckoning(1.4, 6.0)
    rng = random.Random(13)
    for _ in range(2000):
        pwm = tuple(rng.choice((rng.uniform(-0.5, 1.5),) + SPECIAL) for _ in range(4))
        dr.set_thrust(pwm)
        c = [min(max(p, 0.0), 1.0) for p in pwm]
        ref = (c[0] + c[1] + c[2] + c[3]) * 6.0
        assert bits(dr._uz_cmd) == bits(ref), pwm


# -- the battery failsafe's memo ------------------------------------------------------------------
class _Nav:
    def __init__(self):
        self.m = Measurement()
        self.battery = None
        self.armed = True
        self.landed = False
        self.mode = Mode.AUTO


@pytest.mark.parametrize("seed, timer", [(1, 0.3), (3, 1.0), (3, 0.0), (1, 0.5)])
def test_battery_failsafe_with_a_state_held_for_100_ms_acts_as_with_a_new_state_every_step(seed, timer):
    """BatteryState comes at 10 Hz and the check runs at 250 Hz: skipping the steps on
    which nothing can change fires each level at the same step as evaluating them all
    (voltage timers running, levels reset as on arming, thresholds changed)."""
    rng = random.Random(seed)
    cfg = FailsafeConfig(batt_low_volt=10.5, batt_crt_volt=9.8, batt_low_timer_s=timer,
                         batt_low_mah=800.0, batt_crt_mah=300.0, batt_capacity_mah=5000.0, batt_low_act=2,
                         batt_crt_act=1)
    held, fresh = Failsafes(cfg), Failsafes(cfg)
    nh, nf = _Nav(), _Nav()
    log_h, log_f = [], []
    state = None
    for k in range(250 * 60):
        t = k * 0.004
        if k % 25 == 0:
            state = BatteryState(t, rng.choice((12.0, 10.4, 10.4, 10.0, 9.7, 9.7, 0.0)), 10.0,
                                 rng.choice((0.0,) * 12 + (4300.0, 4800.0)), 50)
        if k % 2000 == 1000:              # as arming does
            held.batt_level = fresh.batt_level = 0
        if k == 250 * 30:
            cfg = dataclasses.replace(cfg, batt_low_volt=11.0)
            held.cfg = fresh.cfg = cfg
        nh.battery = state
        nf.battery = BatteryState(state.t, state.voltage_v, state.current_a, state.consumed_mah,
                                  state.remaining_pct)
        for fs, nav, log in ((held, nh, log_h), (fresh, nf, log_f)):
            for act in fs.check(t, nav.m, nav.armed, nav.landed, nav.mode, None, (0.0, 0.0, 0.0), nav.battery):
                log.append((k, act.kind, act.action, tuple(e.message for e in act.events)))
    assert log_h == log_f
    assert len(log_h) >= 4
    if timer > 0:     # some levels came from a voltage timer, between two BatteryStates
        assert any(k % 25 for k, *_ in log_h)


# -- estimation: the EKF's calls ---------------------------------------------------------------
def test_cross_track_ekf_is_filterpy_called_with_a_fresh_measurement_each_time():
    """The measurement written in place and the state kept as floats give the filter
    filterpy gives with the arrays built at each call (the code before issue 13's h-speed2)."""
    from filterpy.kalman import ExtendedKalmanFilter

    from autopilot.common.frames import wrap_pi
    from autopilot.estimation import ekf as ekf_mod
    e = ekf_mod.CrossTrackEKF(0.05, 0.02, 0.3)
    ref = ExtendedKalmanFilter(dim_x=2, dim_z=2)
    ref.F, ref.P = np.eye(2), np.diag([25.0, 1.0])
    ref.Q, ref.R = np.diag([0.05 ** 2, 0.02 ** 2]), np.eye(2) * 0.3 ** 2
    rng = random.Random(17)
    zs = []
    for k in range(600):
        va, vc = rng.gauss(4.0, 3.0), rng.gauss(0.0, 2.0)     # also backwards: the U < 0 fold
        e.update(va, vc)
        if k == 0:
            ref.x = np.array([[math.hypot(va, vc)], [math.atan2(vc, va)]])
        else:
            ref.predict()
            ref.update(np.array([[va], [vc]]), ekf_mod._H, ekf_mod._hx)
            if ref.x[0, 0] < 0.0:
                ref.x[0, 0] = -ref.x[0, 0]
                ref.x[1, 0] += math.pi
            ref.x[1, 0] = wrap_pi(ref.x[1, 0])
            zs.append(e.kf.z)
        if k % 97 == 5:
            d = rng.uniform(-3.0, 3.0)
            e.rebase(d)
            ref.x[1, 0] = wrap_pi(ref.x[1, 0] + d)
        assert (bits(e.Uf), bits(e.dpsi)) == (bits(float(ref.x[0, 0])), bits(float(ref.x[1, 0]))), k
        assert type(e.Uf) is float and type(e.dpsi) is float
        assert e.kf.x.tobytes() == ref.x.tobytes() and e.kf.P.tobytes() == ref.P.tobytes(), k
    # filterpy's kf.z is its own copy of each measurement, not the array written in place
    assert len({id(z) for z in zs}) == len(zs) and zs[-1] is not e._z
    assert zs[0][0, 0] != zs[-1][0, 0]


def test_the_autopilot_alone_does_not_load_numba_for_the_control_stage():
    """The autopilot process does not pay numba's start for the compiled stage: a
    Controller built where numba is not loaded flies the interpreted classes."""
    import os
    import subprocess
    import sys
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    code = ("import sys; from autopilot.control.controller import Controller; c = Controller(); "
            "print('numba' in sys.modules, c._kernel is None)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True,
                         cwd=root, env=dict(os.environ, PYTHONPATH=root))
    assert out.stdout.split() == ["False", "True"]
