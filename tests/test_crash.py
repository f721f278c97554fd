"""Crashes are crashes (issue 13, item 4): the plant's impact classification, the
autopilot's crash check (ArduCopter's FS_CRASH_CHECK) on synthetic measurement streams,
and a crash ending `uqh-sitl run` and `uqh-gcs fly` with outcome crash and exit 3."""
import dataclasses
import json
import math
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest

from autopilot.common.cli import Outcome
from autopilot.common.events import ArmedChanged, FailsafeTriggered, Severity
from autopilot.common.messages import ControlStatus, Measurement
from autopilot.common.modes import Mode
from autopilot.navigation.failsafe import (CRASH_CHECK_TRIGGER_S, FailsafeConfig, FailsafeKind, Failsafes,
                                          thrust_axis_error_cos)
from autopilot.navigation.navigator import Navigator
from uqh_sitl.model import plant as plant_mod
from uqh_sitl.model.plant import CRASH_TILT_DEG, CRASH_VH_MPS, CRASH_VZ_MPS, NHIT, NX, Impact, Plant, is_crash
from uqh_sitl.runner.process import crash_line, parse_crash_line
from uqh_sitl.scenarios.scenario import ScenarioError, load_scenario, parse_scenario
from uqh_sitl.model.vehicle import load_vehicle

V = load_vehicle()


def _hover_pwm():
    """The command (0..1 of uc_max) whose thrust holds the weight (Eq. 3 at rest)."""
    u = V.m_kg * V.g_mps2 / 4.0
    return u / (V.Km_N * V.uc_max)


def _fly_down(state, pwm, max_s=3.0):
    """Integrate from state with the commands held until the ground is touched -> (Impact, plant)."""
    p = Plant(V, 1000.0)
    p.set_state(state)
    for k in range(1, int(max_s / 0.004) + 1):
        hit = p.step(pwm, k * 0.004)
        if hit is not None:
            return hit, p
    return None, p


def _state(z=0.0, vx=0.0, vy=0.0, vz=0.0, phi=0.0, theta=0.0, thrust_each=None):
    s = np.zeros(NX)
    s[2], s[3], s[4], s[5], s[6], s[7] = z, vx, vy, vz, phi, theta
    if thrust_each is not None:
        s[12:16] = thrust_each
    return s


# -- the plant ---------------------------------------------------------------------------
def test_a_drop_from_5_m_with_the_motors_off_is_a_crash_at_sqrt_2_g_h():
    hit, p = _fly_down(_state(z=5.0), (0.0, 0.0, 0.0, 0.0))
    v_free = math.sqrt(2 * V.g_mps2 * 5.0)                 # 9.90 m/s without drag
    assert hit.crash and p.crash is hit and p.impact is hit
    assert -hit.vz_mps == pytest.approx(v_free, rel=0.01)   # drag takes a little
    assert -hit.vz_mps < v_free
    assert hit.t_s == pytest.approx(math.sqrt(2 * 5.0 / V.g_mps2), abs=0.005)
    assert hit.vh_mps == 0.0 and hit.tilt_deg == 0.0
    # the record is the contact, not the clamped state after it
    assert p.s[2] == 0.0 and p.s[5] == 0.0
    assert summary_crash_keys(hit) == {"t_s", "x_m", "y_m", "vz_mps", "vh_mps", "tilt_deg"}


def summary_crash_keys(hit):
    return set(hit.as_dict())


def test_a_landing_at_land_speed_is_not_a_crash_and_resting_is_no_impact():
    u = _hover_pwm()
    thrust = V.Km_N * V.uc_max * u
    # descending at 1 m/s (LAND_SPEED 100 cm/s), the thrust holding the weight
    hit, p = _fly_down(_state(z=0.3, vz=-1.0, vx=0.3, phi=math.radians(5), thrust_each=thrust), (u,) * 4)
    assert hit is not None and not hit.crash and p.crash is None
    assert hit.vz_mps == pytest.approx(-1.0, abs=0.05)
    # then idle: while the rotors spin down the thrust may lift it by micrometres (a hop,
    # no crash); resting, the ground is touched every step and that is no impact
    t0 = p.t
    for k in range(1, 50):
        h = p.step((0.05,) * 4, t0 + k * 0.004)
        assert h is None or abs(h.vz_mps) < 1e-3
    for k in range(50, 550):
        assert p.step((0.05,) * 4, t0 + k * 0.004) is None
    assert p.crash is None and p.s[2] == 0.0


@pytest.mark.parametrize("what, kw, crash", [
    ("vz 1.9 m/s down", dict(vz=-1.9), False),
    ("vz 2.3 m/s down", dict(vz=-2.3), True),
    ("sliding 0.8 m/s", dict(vz=-0.5, vx=0.8), False),
    ("sliding 1.3 m/s", dict(vz=-0.5, vx=-0.9, vy=0.9), True),
    ("tilted 25 deg", dict(vz=-0.5, phi=math.radians(25)), False),
    ("tilted 33 deg", dict(vz=-0.5, phi=math.radians(20), theta=math.radians(26)), True),
])
def test_each_threshold_of_a_crash_at_contact(what, kw, crash):
    hit, p = _fly_down(_state(z=0.0004, **kw), (0.0,) * 4, max_s=0.1)
    assert hit is not None, what
    assert hit.t_s == pytest.approx(0.001, abs=1e-9)       # the first physics step
    assert hit.crash is crash and (p.crash is not None) is crash, (what, hit)
    assert hit.vh_mps == pytest.approx(math.hypot(kw.get("vx", 0.0), kw.get("vy", 0.0)), abs=1e-3)
    tilt = math.degrees(math.acos(math.cos(kw.get("phi", 0.0)) * math.cos(kw.get("theta", 0.0))))
    assert hit.tilt_deg == pytest.approx(tilt, abs=1e-3)


def test_crash_thresholds_are_the_documented_ones():
    assert (CRASH_VZ_MPS, CRASH_VH_MPS, CRASH_TILT_DEG) == (2.0, 1.0, 30.0)
    assert not is_crash(-2.0, 1.0, 30.0)
    assert is_crash(-2.01, 0.0, 0.0) and is_crash(0.0, 1.01, 0.0) and is_crash(0.0, 0.0, 30.1)
    assert not is_crash(5.0, 0.0, 0.0)       # going up is not hitting the ground


def test_the_compiled_and_the_interpreted_kernel_record_the_same_impact():
    kernel = plant_mod.rk4_steps
    interp = getattr(kernel, "py_func", None)
    if interp is None:
        pytest.skip("numba not in use (UQH_NO_NUMBA=1): only the interpreted kernel")
    p = np.array([V.m_kg, V.g_mps2, V.L_m, V.Ix_kgm2, V.Iy_kgm2, V.Iz_kgm2, V.K1, V.K2, V.K3, V.K4, V.K5, V.K6,
                  V.Cm_m, V.Km_N, V.wm_radps, V.uc_max])
    out = []
    for f in (kernel, interp):
        s = _state(z=0.7, vx=3.0, vy=-1.0, vz=-4.0, phi=0.4, theta=-0.3)
        s[9], s[10], s[11] = 0.5, -0.2, 0.1
        hit, work, dout, acc = np.zeros(NHIT), np.zeros((5, NX)), np.zeros(NX), np.zeros(1)
        ground = f(s, np.array([0.2, 0.9, 0.4, 0.1]), p, 1.0, -2.0, 0.0, 0.001, 300, work, dout, acc, hit)
        out.append((ground, s.tobytes(), hit.tobytes(), dout.tobytes(), acc.tobytes()))
    assert out[0] == out[1]
    assert out[0][0] and np.frombuffer(out[0][2])[0] > 0


def test_crash_line_round_trip():
    c = Impact(16.496, 94.0409, -56.5772, -13.9478, 9.904, 24.1728)
    back = parse_crash_line(crash_line(c))
    assert back == Impact(16.496, 94.04, -56.58, -13.95, 9.9, 24.2)
    assert parse_crash_line("uqh-sitl: collision at t=3.000 s, (1.00, 2.00)") is None


def test_scenario_fault_motors_off_at():
    s = parse_scenario({"start": [0, 0], "path": [[0, 0], [50, 0]], "faults": {"motors_off_at": 12.5}})
    assert s.motors_off_at == 12.5
    assert parse_scenario({"start": [0, 0], "path": [[0, 0], [50, 0]]}).motors_off_at is None
    with pytest.raises(ScenarioError, match="faults.motors_off_at"):
        parse_scenario({"start": [0, 0], "path": [[0, 0], [50, 0]], "faults": {"motors_off_at": -1}})


def test_outcome_strings_and_exit_codes():
    assert [o.value for o in Outcome] == ["goal_reached", "no_path", "collision", "crash", "timeout"]
    assert Outcome.GOAL_REACHED.exit_code == 0
    assert {o.exit_code for o in Outcome if o is not Outcome.GOAL_REACHED} == {3}
    assert json.dumps({"outcome": Outcome.CRASH}) == '{"outcome": "crash"}'


# -- the crash check (FS_CRASH_CHECK) ------------------------------------------------------
def _stream(fs, nav, seconds, phi_deg=40.0, v=(0.0, 0.0, 0.0), a=(0.0, 0.0, 0.0), t0=0.0, hz=250):
    """Measurements at hz for `seconds`, tilted phi_deg while the target stays level;
    -> [(t, FailsafeAction)]."""
    acts = []
    n = int(round(seconds * hz))
    for k in range(n + 1):
        t = t0 + k / hz
        nav.m = Measurement(t, 0.0, 0.0, 0.2, v[0] + a[0] * t, v[1] + a[1] * t, v[2] + a[2] * t,
                            math.radians(phi_deg), 0.0, 0.3)
        for act in fs.check(t, nav.m, nav.armed, nav.landed, nav.mode, nav.target, nav.home, nav.battery, nav.ctrl):
            acts.append((t, act))
    return acts


def _nav(**kw):
    ctrl = ControlStatus()          # the attitude target: level
    d = dict(armed=True, landed=False, mode=Mode.AUTO, m=None, ctrl=ctrl, battery=None, home=(0.0, 0.0, 0.0),
             target=None)
    d.update(kw)
    return SimpleNamespace(**d)


def test_tilted_40_deg_for_2_1_s_disarms_with_crash_disarming():
    fs, nav = Failsafes(), _nav()
    acts = _stream(fs, nav, 2.1)
    assert len(acts) == 1
    t, act = acts[0]
    assert act.kind is FailsafeKind.CRASH and act.disarm
    assert t == pytest.approx(CRASH_CHECK_TRIGGER_S, abs=0.005)
    (ev,) = act.events
    assert isinstance(ev, FailsafeTriggered) and ev.severity == Severity.EMERGENCY
    assert ev.message == "Crash: Disarming: AngErr=40>30, Accel=0.0<3.0"


def test_tilted_for_1_9_s_then_level_does_not_disarm():
    fs, nav = Failsafes(), _nav()
    assert _stream(fs, nav, 1.9) == []
    # level again for a moment: the 2 s start over
    assert _stream(fs, nav, 0.1, phi_deg=0.0, t0=1.904) == []
    assert _stream(fs, nav, 1.9, t0=2.008) == []


@pytest.mark.parametrize("why, nav_kw, cfg_kw, stream_kw", [
    ("FS_CRASH_CHECK 0", {}, {"crash_check": False}, {}),
    ("landed", {"landed": True}, {}, {}),
    ("disarmed", {"armed": False}, {}, {}),
    ("no attitude target", {"ctrl": None}, {}, {}),
    ("leaning less than 15 deg", {}, {}, {"phi_deg": 14.0}),
    ("the target is tilted too", {"ctrl_phi_d_deg": 35.0}, {}, {}),
    ("moving at 10 m/s", {}, {}, {"v": (8.0, 6.0, 0.0)}),
    ("accelerating at 4 m/s^2", {}, {}, {"v": (0.0, 0.0, 0.0), "a": (0.0, 0.0, -4.0)}),
])
def test_crash_check_stays_quiet(why, nav_kw, cfg_kw, stream_kw):
    phi_d = nav_kw.pop("ctrl_phi_d_deg", None)
    nav = _nav(**nav_kw)
    if phi_d is not None:
        nav.ctrl.phi_d = math.radians(phi_d)
    fs = Failsafes(FailsafeConfig(**cfg_kw))
    assert _stream(fs, nav, 3.0, **stream_kw) == [], why


def test_accelerating_only_at_first_delays_the_disarm():
    # 4 m/s^2 for 2 s (the 1 Hz filtered acceleration passes 3 m/s^2 at 1.4 s), then a
    # steady speed, tilted: the filtered acceleration must fall below 3 m/s^2 (0.14 s)
    # before the 2 s count
    fs, nav = Failsafes(), _nav()
    assert _stream(fs, nav, 2.0, a=(0.0, 0.0, -4.0)) == []
    acts = _stream(fs, nav, 3.0, v=(0.0, 0.0, -8.0), t0=2.004)
    assert len(acts) == 1 and acts[0][1].disarm
    assert 2.004 + CRASH_CHECK_TRIGGER_S + 0.1 < acts[0][0] < 2.004 + CRASH_CHECK_TRIGGER_S + 0.3


def test_thrust_axis_error_is_the_angle_between_the_two_axes():
    def axis(phi, theta, psi):          # Eq. 1's thrust direction (ENU)
        sps, cps, sph, cph, sth, cth = math.sin(psi), math.cos(psi), math.sin(phi), math.cos(phi), \
            math.sin(theta), math.cos(theta)
        return np.array([sps * sph + cps * sth * cph, sps * sth * cph - cps * sph, cth * cph])
    rng = np.random.default_rng(4)
    for _ in range(200):
        a, b, c, d, psi = rng.uniform(-1.4, 1.4, 5)
        assert thrust_axis_error_cos(a, b, c, d) == pytest.approx(float(axis(a, b, psi) @ axis(c, d, psi)), abs=1e-12)


def test_the_navigator_disarms_on_a_crash_and_says_so():
    nav = Navigator()
    g = SimpleNamespace(done=None, no_path=False, end_xy=(0.0, 0.0))
    nav.step(Measurement(0.0), g)
    assert nav.set_mode(Mode.GUIDED) and nav.arm()
    nav.ctrl = ControlStatus()
    nav.landed = False               # (in the air: the take-off is not flown here)
    nav.target = SimpleNamespace()   # a target the step leaves alone
    events = []
    t = 0.0
    while nav.armed and t < 3.0:
        t += 0.004
        nav.step(Measurement(t, 0.0, 0.0, 3.0, phi=math.radians(45.0)), g)
        events += nav.events
        nav.events.clear()
    assert not nav.armed and t == pytest.approx(2.004, abs=0.01)
    texts = [e.message for e in events if isinstance(e, FailsafeTriggered)]
    assert texts == ["Crash: Disarming: AngErr=45>30, Accel=0.0<3.0"]
    assert any(isinstance(e, ArmedChanged) and not e.armed for e in events)


# -- whole flights -------------------------------------------------------------------------
CUT = {"start": [5, 20], "path": [[0, 0], [250, 150]], "duration": 60, "faults": {"motors_off_at": 15}}


@pytest.mark.flight
def test_motors_cut_after_the_goal_is_reached_is_still_a_crash():
    from uqh_sitl.runner.run import run_scenario
    # the goal is reached, the landing has begun: then the rotors stop at 10 m
    scn = load_scenario("paper-1")
    normal = run_scenario(dataclasses.replace(scn, duration=60.0))
    assert normal.outcome is Outcome.GOAL_REACHED and normal.crash is None
    assert not normal.touchdown.crash and -normal.touchdown.vz_mps < 1.2
    t_land = next(t for t, text in normal.events if "Land" in text)
    res = run_scenario(dataclasses.replace(scn, duration=60.0, motors_off_at=t_land + 0.5))
    assert res.reached_goal and res.outcome is Outcome.CRASH
    c = res.crash
    assert c is not None and c.crash and res.sim_time_s == pytest.approx(c.t_s, abs=0.004)
    # from about 10 m (less what the landing had descended in 0.5 s): about sqrt(2 g h)
    assert 11.0 < -c.vz_mps < 14.0
    assert math.hypot(c.x_m - 250, c.y_m - 150) < 3.0


@pytest.mark.process
def test_uqh_sitl_run_motors_cut_in_the_air_ends_crash_exit_3(tmp_path):
    import yaml
    f = tmp_path / "cut.yaml"
    f.write_text(yaml.safe_dump(CUT))
    out = tmp_path / "rep"
    p = subprocess.run([sys.executable, "-m", "uqh_sitl.cli", "run", str(f), "--out", str(out)],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 3, p.stderr
    assert "crash" in p.stdout
    s = json.loads((out / "summary.json").read_text())
    assert s["outcome"] == "crash" and not s["reached_goal"]
    c = s["crash"]
    assert set(c) == {"t_s", "x_m", "y_m", "vz_mps", "vh_mps", "tilt_deg"}
    assert 15.0 < c["t_s"] < 18.0 and c["vz_mps"] < -10.0 and c["vh_mps"] > 5.0
    assert s["sim_time_s"] == pytest.approx(c["t_s"], abs=0.004)
    assert (out / "path.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.process
def test_uqh_gcs_fly_motors_cut_ends_crash_exit_3_as_uqh_sitl_run(tmp_path):
    import yaml
    f = tmp_path / "cut.yaml"
    f.write_text(yaml.safe_dump(CUT))
    out = tmp_path / "fly"
    p = subprocess.run([sys.executable, "-m", "groundstation.cli", "fly", str(f), "--out", str(out)],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 3, p.stderr
    assert "the vehicle crashed at t=" in p.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["outcome"] == "crash"
    from uqh_sitl.runner.run import run_scenario
    from uqh_sitl.scenarios.scenario import load_scenario as load
    ref = run_scenario(load(f))
    assert ref.outcome is Outcome.CRASH
    c, r = s["crash"], ref.crash
    # the same flight over the two processes (lockstep, same seed): the same impact
    assert c["t_s"] == pytest.approx(r.t_s, abs=1e-6)
    assert (c["x_m"], c["y_m"], c["vz_mps"]) == pytest.approx((r.x_m, r.y_m, r.vz_mps), abs=0.01)
    assert s["flight_time_s"] == pytest.approx(ref.sim_time_s - ref.takeoff_t, abs=0.005)
    assert s["sim_time_s"] == pytest.approx(r.t_s, abs=0.004)
