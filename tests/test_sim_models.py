"""The simulator's new models (docs/paper.md §7): the LiPo battery and its power model,
the IMU and barometer, the scenario keys and flags that drive them."""
import math
import random

import numpy as np
import pytest

from autopilot.common.frames import (body_frd_to_enu, enu_to_body_frd, euler_rates_to_body_frd, isa_altitude_m,
                                     isa_pressure_pa, isa_temperature_c)
from autopilot.mavlink.simlink import ID_BATT, ID_HIL_SENSOR, ID_LPN, battery_from_fields, wire_fields
from uqh_sitl.model.battery import Battery, cell_ocv_v, load_current_a, rotor_power_w
from uqh_sitl.model.plant import Plant
from uqh_sitl.scenarios.scenario import ScenarioError, parse_scenario
from uqh_sitl.world.sensors import Imu
from uqh_sitl.runner.simstep import SimSensors, exchange_period_us
from uqh_sitl.model.vehicle import load_vehicle

V = load_vehicle()
HOVER_T = V.m_kg * V.g_mps2 / 4          # N per rotor


# -- battery ---------------------------------------------------------------------------
def test_cell_resting_voltage_curve():
    assert cell_ocv_v(100) == 4.20 and cell_ocv_v(0) == 3.27 and cell_ocv_v(50) == 3.84
    assert cell_ocv_v(150) == 4.20 and cell_ocv_v(-5) == 3.27
    assert math.isclose(cell_ocv_v(55), (3.84 + 3.87) / 2)
    socs = np.linspace(0, 100, 201)
    assert all(np.diff([cell_ocv_v(s) for s in socs]) > 0)


def test_hover_power_and_current_by_hand():
    """Momentum theory for the bundled vehicle: T = 1.4 * 9.81 / 4 = 3.434 N per rotor,
    A = pi 0.127^2 = 0.0507 m^2: ideal 18.06 W per rotor, / (0.6 * 0.75) = 40.13 W,
    x 4 + 5 W avionics = 165.5 W; from a full 3S pack (12.6 V, 30 mOhm) that is
    I = (12.6 - sqrt(12.6^2 - 4 * 0.03 * 165.5)) / 0.06 = 13.57 A at 12.19 V."""
    ideal = HOVER_T ** 1.5 / math.sqrt(2 * 1.225 * math.pi * 0.127 ** 2)
    assert math.isclose(ideal, 18.06, abs_tol=0.01)
    assert math.isclose(rotor_power_w(HOVER_T, 1.225, 0.127, 0.6, 0.75), ideal / 0.45)
    b = Battery(V)
    p = b.power_w([HOVER_T] * 4)
    assert math.isclose(p, 4 * ideal / 0.45 + 5.0) and math.isclose(p, 165.5, abs_tol=0.1)
    s = b.update(0.0, p)
    assert math.isclose(s.current_a, 13.57, abs_tol=0.01) and math.isclose(s.voltage_v, 12.19, abs_tol=0.01)
    assert math.isclose(s.voltage_v, 12.6 - s.current_a * 0.03)
    assert math.isclose(s.voltage_v * s.current_a, p, rel_tol=1e-12)
    assert s.remaining_pct == 100 and s.consumed_mah == 0.0


def test_load_current_roots():
    for e, r, p in ((12.6, 0.03, 100.0), (11.1, 0.1, 300.0), (16.8, 0.0, 50.0)):
        i = load_current_a(p, e, r)
        assert math.isclose((e - i * r) * i, p, rel_tol=1e-12)
        assert i <= e / (2 * r) if r else True          # the smaller root
    assert load_current_a(1e6, 12.6, 0.03) == 12.6 / 0.06   # beyond the pack: its maximum power


def test_consumed_charge_is_the_integral_of_the_current():
    rng = random.Random(4)
    b = Battery(V, charge_pct=80.0)
    t, total, energy, prev_soc = 0.0, 0.0, 0.0, b.soc_pct()
    b.update(0.0, 150.0)
    for _ in range(500):
        dt = rng.uniform(0.05, 0.2)
        t += dt
        p = rng.uniform(20, 400)
        emf = 3 * cell_ocv_v(b.soc_pct())
        s = b.update(t, p)
        # this interval's current: p at the resting voltage of the state of charge before it
        assert math.isclose(s.current_a, load_current_a(p, emf, 0.03), rel_tol=1e-12)
        assert math.isclose(s.voltage_v, emf - s.current_a * 0.03, rel_tol=1e-12)
        total += s.current_a * dt / 3.6
        energy += s.voltage_v * s.current_a * dt
        assert s.consumed_mah == pytest.approx(total, rel=1e-12)
        assert b.soc_pct() < prev_soc
        prev_soc = b.soc_pct()
    assert b.energy_j == pytest.approx(energy, rel=1e-12)
    assert b.soc_pct() == pytest.approx(80.0 - 100 * total / 5000.0, rel=1e-9)
    assert s.remaining_pct == round(b.soc_pct())


def test_drain_factor_and_start_charge():
    a, b = Battery(V), Battery(V, charge_pct=50.0, drain=10.0)
    assert math.isclose(b.voltage_v, 3 * 3.84)
    a.update(0.0, 150.0), b.update(0.0, 150.0)
    sa, sb = a.update(1.0, 150.0), b.update(1.0, 150.0)
    assert math.isclose(sb.consumed_mah / sb.current_a, 10 * sa.consumed_mah / sa.current_a)
    assert math.isclose(50.0 - b.soc_pct(), 10 * (100.0 - a.soc_pct()) * sb.current_a / sa.current_a)


def test_the_plant_integrates_rotor_power():
    """Hovering thrust held: the plant's rotor_work grows by 4 T^1.5 per second, and the
    simulator's 10 Hz battery report uses that mean power."""
    pl = Plant(V, x=0, y=0, z=50.0)
    pl.s[12:16] = HOVER_T
    cmd = HOVER_T / V.Km_N / V.uc_max
    sim = SimSensors(V, 4000)
    reports = []
    for k in range(251):
        for i, f in sim.step(pl, k):
            if i == ID_BATT:
                reports.append(battery_from_fields(wire_fields(i, f), k * 0.004))
        pl.step((cmd,) * 4, (k + 1) * 0.004)
    assert math.isclose(pl.rotor_work, 4 * HOVER_T ** 1.5 * 1.004, rel_tol=1e-9)
    assert [r.t for r in reports] == pytest.approx([0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0])
    b = Battery(V)
    hover = b.update(0.0, b.power_w([HOVER_T] * 4))
    assert all(abs(r.current_a - hover.current_a) < 0.02 for r in reports)
    assert reports[-1].consumed_mah == round(hover.current_a / 3.6)      # 1 s at ~13.6 A, whole mAh


def test_a_drained_battery_drops_below_batt_low_volt_in_a_short_hover():
    """The failsafe-test recipe (docs/paper.md §7): battery: {charge_pct: 25, drain: 20}
    takes a hovering vehicle below BATT_LOW_VOLT's 10.5 V in about 12 s."""
    pl = Plant(V, x=0, y=0, z=20.0)
    pl.s[12:16] = HOVER_T
    cmd = HOVER_T / V.Km_N / V.uc_max
    sim = SimSensors(V, 4000, charge_pct=25.0, drain=20.0)
    below = None
    for k in range(250 * 30):
        for i, f in sim.step(pl, k):
            if i == ID_BATT and below is None and battery_from_fields(wire_fields(i, f), 0).voltage_v < 10.5:
                below = k * 0.004
        pl.step((cmd,) * 4, (k + 1) * 0.004)
    assert below is not None and 8.0 < below < 16.0, below


# -- IMU and air data ------------------------------------------------------------------
def test_isa_pressure_and_temperature():
    assert isa_pressure_pa(0.0) == 101325.0 and isa_temperature_c(0.0) == 15.0
    assert isa_pressure_pa(1000.0) == pytest.approx(89874.6, abs=2)        # ICAO table: 898.75 hPa
    assert isa_pressure_pa(5000.0) == pytest.approx(54019.9, abs=5)        # 540.2 hPa
    assert isa_temperature_c(1000.0) == pytest.approx(8.5)
    for h in (-100.0, 0.0, 200.0, 3000.0):
        assert isa_altitude_m(isa_pressure_pa(h)) == pytest.approx(h, abs=1e-6)


def test_body_frame_conversions_against_rotation_matrices():
    rng = random.Random(2)

    def rot(phi, th, psi):
        cz, sz, cy, sy, cx, sx = math.cos(psi), math.sin(psi), math.cos(th), math.sin(th), math.cos(phi), math.sin(phi)
        rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
        ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
        rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
        return rz @ ry @ rx                     # body (x fwd, y left, z up) -> ENU, Eq. 1
    flu_frd = np.diag([1.0, -1.0, -1.0])
    for _ in range(200):
        phi, th, psi = (rng.uniform(-1.2, 1.2) for _ in range(3))
        v = np.array([rng.uniform(-10, 10) for _ in range(3)])
        r = rot(phi, th, psi)
        assert np.allclose(enu_to_body_frd(phi, th, psi, *v), flu_frd @ r.T @ v, atol=1e-12)
        assert np.allclose(body_frd_to_enu(phi, th, psi, *(flu_frd @ r.T @ v)), v, atol=1e-12)
        # body rates: the angular velocity of R(t), from the skew matrix R^T dR/dt
        rates = np.array([rng.uniform(-2, 2) for _ in range(3)])
        h = 1e-6
        dr = (rot(*(np.array([phi, th, psi]) + h * rates)) - rot(*(np.array([phi, th, psi]) - h * rates))) / (2 * h)
        w = r.T @ dr
        omega_flu = np.array([w[2, 1], w[0, 2], w[1, 0]])
        assert np.allclose(euler_rates_to_body_frd(phi, th, *rates), flu_frd @ omega_flu, atol=1e-6)


def test_imu_reads_gravity_at_rest_and_the_plant_acceleration_in_flight():
    pl = Plant(V, x=0, y=0, z=0.0)
    imu = Imu(home_alt_m=200.0)
    s = imu.sample(pl, 0.0)                      # resting on the ground, motors off
    assert (s.ax_mps2, s.ay_mps2, s.az_mps2) == (0.0, 0.0, -9.81)
    assert s.pressure_pa == pytest.approx(isa_pressure_pa(200.0)) and s.temperature_c == pytest.approx(13.7)
    # in the air, tilted, thrust above weight: the specific force is the plant's own
    # acceleration (finite difference of its velocity) minus gravity, in body FRD
    pl = Plant(V, x=0, y=0, z=30.0)
    pl.s[6], pl.s[7], pl.s[8] = 0.15, -0.1, 1.0
    pl.s[9], pl.s[10], pl.s[11] = 0.2, -0.1, 0.3
    pl.s[12:16] = (4.0, 3.8, 4.2, 3.9)
    cmds = tuple(float(u) / V.Km_N / V.uc_max for u in pl.s[12:16])
    pl.step(cmds, 0.004, (2.0, -1.0, 0.0))
    v0 = pl.s[3:6].copy()
    got = imu.sample(pl, 0.004)
    ref = Plant(V)
    ref.set_state(pl.s)
    ref._steps = pl._steps
    ref.step(cmds, 0.005, (2.0, -1.0, 0.0))
    acc = (ref.s[3:6] - v0) / 0.001
    want = enu_to_body_frd(pl.s[6], pl.s[7], pl.s[8], acc[0], acc[1], acc[2] + 9.81)
    assert np.allclose((got.ax_mps2, got.ay_mps2, got.az_mps2), want, atol=2e-3)
    assert np.allclose((got.gx_radps, got.gy_radps, got.gz_radps),
                       euler_rates_to_body_frd(*pl.s[6:8], *pl.s[9:12]), atol=1e-12)
    assert got.pressure_pa == pytest.approx(isa_pressure_pa(200.0 + pl.s[2]))


def test_hil_sensor_every_step_position_stops_at_the_fault():
    sim = SimSensors(V, 4000, position_lost_at=0.1, position_lost_for=0.05)
    pl = Plant(V)
    kinds = [[i for i, _ in sim.step(pl, k)] for k in range(50)]
    assert all(ID_HIL_SENSOR in ks for ks in kinds)
    lost = [k for k, ks in enumerate(kinds) if ID_LPN not in ks]
    assert lost == list(range(25, 38))       # [0.1 s, 0.15 s)
    assert [i for i, _ in sim.step(pl, 60, imu=False)] == [ID_LPN, 30]        # run's fast path: no IMU ...
    sim2 = SimSensors(V, 4000, position_lost_at=0.0)
    assert [i for i, _ in sim2.step(pl, 3, imu=False)] == [ID_HIL_SENSOR, 30]  # ... except while lost


# -- configuration ---------------------------------------------------------------------
def test_exchange_period_must_be_whole_microseconds():
    assert exchange_period_us(250) == 4000 and exchange_period_us(400) == 2500 and exchange_period_us(1e6) == 1
    assert exchange_period_us(2000) == 500 and exchange_period_us(3125) == 320
    for bad in (300, 333, 0, -5, math.nan, math.inf, 2e6, 7):
        with pytest.raises(ValueError, match="exchange-hz"):
            exchange_period_us(bad)


BASE = {"start": [0, 0], "path": [[10, 0]]}


def test_scenario_battery_and_fault_keys():
    s = parse_scenario({**BASE, "battery": {"charge_pct": 30, "drain": 20},
                        "faults": {"position_lost_at": 12.5, "position_lost_for": 3}})
    assert (s.battery_charge_pct, s.battery_drain, s.position_lost_at, s.position_lost_for) == (30, 20, 12.5, 3)
    s = parse_scenario(BASE)
    assert (s.battery_charge_pct, s.battery_drain, s.position_lost_at, s.position_lost_for) == (100, 1, None, math.inf)
    for bad, needle in (({"battery": {"charge_pct": 0}}, "battery.charge_pct"),
                        ({"battery": {"charge_pct": 101}}, "battery.charge_pct"),
                        ({"battery": {"drain": -1}}, "battery.drain"),
                        ({"battery": {"volts": 12}}, "unknown key 'volts'"),
                        ({"faults": {"position_lost_at": -1}}, "faults.position_lost_at"),
                        ({"faults": {"position_lost_for": 2}}, "needs faults.position_lost_at"),
                        ({"faults": {"gps": 1}}, "unknown key 'gps'"),
                        ({"faults": []}, "faults: expected a mapping")):
        with pytest.raises(ScenarioError, match=needle):
            parse_scenario({**BASE, **bad})
