"""Control that keeps the vehicle upright and 3-D legs (issue 13, docs/paper.md §9).

The fast tests fly the controller on the paper's plant (Eq. 1-3) with no navigation:
a height step of +-25 m asked at full speed, in a turn, in wind. The height PID then
asks for more (or less) thrust than the rotors have; the mixer must keep roll and pitch
(the collective gives way), so the attitude follows its targets and the tilt stays
within ANGLE_MAX. With the old thrust-first mixer the +25 m step saturated all four
rotors, left no torque, and the vehicle rolled over (79 deg, then into the ground).
The flight tests fly whole 3-D missions and check what the issue asks of them.
"""
import math

import pytest

from autopilot.common.messages import COURSE, MOTORS_RUN, Measurement, Setpoint
from autopilot.control.controller import ControlConfig, Controller
from autopilot.control.mixer import Mixer
from uqh_sitl.model.plant import Plant
from uqh_sitl.scenarios.scenario import parse_scenario
from uqh_sitl.model.vehicle import load_vehicle

V = load_vehicle()
ANGLE_MAX_DEG = 35.0


def _meas(t, s):
    return Measurement(t, *s[0:12].tolist())


def _fly(z0, z_step, speed, turn_rate_dps, wind, seconds=14.0, step_at=3.0, cfg=None):
    """Cruise at z0 and `speed`, course turning at turn_rate_dps, in `wind` (ENU m/s);
    at step_at the height target jumps by z_step. -> (max tilt deg, max attitude error
    deg after the step, min z after the step, final z, max speed)."""
    c = Controller(cfg)
    plant = Plant(V, z=z0)
    plant.s[3] = speed          # already cruising east
    plant.s[12:16] = V.m_kg * V.g_mps2 / 4.0
    sp = Setpoint()
    sp.motors, sp.horizontal, sp.speed_mps = MOTORS_RUN, COURSE, speed
    dt = 0.004
    tilt = err = 0.0
    zmin = math.inf
    vmax = 0.0
    for k in range(int(seconds / dt)):
        t = k * dt
        m = _meas(t, plant.s)
        sp.course_rad = math.radians(turn_rate_dps) * t
        sp.yaw_rad = sp.course_rad
        sp.z_m = z0 + (z_step if t >= step_at else 0.0)
        pwm = c.step(sp, m, dt)
        plant.step(pwm, t + dt, wind)
        phi, th = plant.s[6], plant.s[7]
        tilt = max(tilt, math.degrees(max(abs(phi), abs(th))))
        vmax = max(vmax, math.hypot(plant.s[3], plant.s[4]))
        if t >= step_at:
            st = c.status
            err = max(err, math.degrees(max(abs(st.theta_d - th), abs(st.phi_d - phi))))
            zmin = min(zmin, plant.s[2])
    return tilt, err, zmin, plant.s[2], vmax


@pytest.mark.parametrize("z0,dz", [(10.0, 25.0), (30.0, -25.0)])
@pytest.mark.parametrize("turn_dps,wind", [(0.0, (0.0, 0.0, 0.0)), (20.0, (0.0, 0.0, 0.0)), (20.0, (-8.0, 3.0, 0.0))])
def test_a_25_m_height_step_at_full_speed_keeps_the_vehicle_upright(z0, dz, turn_dps, wind):
    tilt, err, zmin, z_end, vmax = _fly(z0, dz, 15.0, turn_dps, wind)
    assert tilt <= ANGLE_MAX_DEG + 3.0, tilt          # the fuzzy-PD's overshoot of a 35 deg target
    assert err < 12.0, err                             # the attitude keeps following its targets
    assert zmin > min(z0, z0 + dz) - 3.0, zmin         # never dives (z0 - 25 = 5 m above the ground)
    assert abs(z_end - (z0 + dz)) < 3.0, z_end          # and gets there (the step alone, no ramp)


UNBOUNDED = ControlConfig(hgt_climb_max_mps=1e9, hgt_descent_max_mps=1e9, hgt_accel_max_mps2=1e9)


def test_the_mixer_alone_keeps_the_attitude_when_the_height_loop_asks_for_all_the_thrust():
    # the height loop unbounded (as before issue 13): the +25 m step saturates the collective
    tilt, err, zmin, z_end, vmax = _fly(10.0, 25.0, 15.0, 20.0, (0.0, 0.0, 0.0), cfg=UNBOUNDED)
    assert tilt <= ANGLE_MAX_DEG + 3.0 and err < 15.0 and zmin > 7.0     # (13 deg while saturated)


def test_the_old_thrust_first_mixer_rolls_over_on_the_same_step(monkeypatch):
    """The tests above can fail: with the collective first (tilt torques limited to what
    it leaves) and the height loop unbounded, the +25 m step in a turn loses the attitude."""
    def thrust_first(self, uz, u_th, u_ph, u_ps):
        umax = self.u_max
        a = min(max(uz, 0.0), 4.0 * umax) / 4.0
        lim = max(min(a, umax - a), 0.0)
        t = min(max(u_th / self._l2, -lim), lim)
        r = min(max(u_ph / self._l2, -lim), lim)
        k = self._k
        return ((a + t) * k, (a - t) * k, (a + r) * k, (a - r) * k)
    monkeypatch.setattr(Mixer, "mix", thrust_first)
    tilt, err, zmin, z_end, vmax = _fly(10.0, 25.0, 15.0, 20.0, (0.0, 0.0, 0.0), cfg=UNBOUNDED)
    assert tilt > 45.0 or err > 20.0


def test_the_unbounded_height_loop_dives_on_a_25_m_descent():
    """... and the bounds matter on their own: unbounded, a -25 m step asked in a turn
    at 15 m/s asks for a free fall and reaches the ground (the mixer cannot help)."""
    tilt, err, zmin, z_end, vmax = _fly(30.0, -25.0, 15.0, 20.0, (0.0, 0.0, 0.0), cfg=UNBOUNDED)
    assert zmin < 1.0


def test_the_mixer_keeps_roll_and_pitch_when_the_collective_saturates():
    m = Mixer(V.L_m, V.Cm_m, V.Km_N, V.uc_max)
    umax = m.u_max
    d = 0.3 * umax                                 # per-rotor difference asked
    for uz in (4.0 * umax, 3.9 * umax, 0.0, 0.1 * umax):
        u = [x * umax for x in m.mix(uz, 2.0 * V.L_m * d, -2.0 * V.L_m * d, 0.05)]
        assert u[0] - u[1] == pytest.approx(2 * d) and u[2] - u[3] == pytest.approx(-2 * d)
        assert all(-1e-12 <= x <= umax + 1e-12 for x in u)
    # more than the rotors' range: the largest difference they have, about mid thrust
    u = [x * umax for x in m.mix(4.0 * umax, 2.0 * V.L_m * umax, 0.0, 0.0)]
    assert u[0] == pytest.approx(umax) and u[1] == pytest.approx(0.0)
    # within the range the collective is untouched (normal flight is unchanged)
    u = [x * umax for x in m.mix(2.0 * umax, 2.0 * V.L_m * 0.1 * umax, 0.0, 0.0)]
    assert sum(u) == pytest.approx(2.0 * umax)


# -- whole 3-D missions (flight tier) -----------------------------------------------------
def _mission(path, alts, speeds, wind=(0.0, 0.0), duration=200.0):
    return parse_scenario({
        "name": "3d", "start": list(path[0]), "duration": duration,
        "path": [{"xy": list(p), "alt": a, "speed": v} for p, a, v in zip(path, alts, speeds)],
        "wind": {"mean": list(wind), "gust_std": 0.0}})


def _passes(scn, rows):
    """Per waypoint after the first: (closest horizontal distance, |z - alt| there, the
    highest horizontal speed on the leg into it)."""
    out = []
    j0 = next(i for i, r in enumerate(rows) if r[3] > 1.0)
    for i in range(1, len(scn.path)):
        wx, wy = scn.path[i]
        js = range(j0, len(rows))
        j = min(js, key=lambda q: math.hypot(rows[q][1] - wx, rows[q][2] - wy) + 0.001 * q)
        near = [q for q in range(j0, len(rows)) if math.hypot(rows[q][1] - wx, rows[q][2] - wy) <= 2.0
                and q <= j + 250]
        dz = min((abs(rows[q][3] - scn.waypoint_alt(i)) for q in near), default=math.inf)
        vmax = max(math.hypot(r[4], r[5]) for r in rows[j0:j + 1])
        out.append((math.hypot(rows[j][1] - wx, rows[j][2] - wy), dz, vmax))
        j0 = j
    return out


@pytest.mark.flight
@pytest.mark.parametrize("wind", [(0.0, 0.0), (5.0, -3.0)])
def test_a_3d_mission_of_25_m_steps_at_15_mps_reaches_every_altitude(wind):
    from uqh_sitl.runner.run import run_scenario
    path = [(0, 0), (120, 0), (120, 90), (20, 90), (20, 10), (140, 40)]
    alts = [10, 35, 10, 30, 5, 28]
    speeds = [15, 15, 15, 8, 15, 5]
    scn = _mission(path, alts, speeds, wind)
    res = run_scenario(scn, seed=1)
    assert res.outcome == "goal_reached"
    rows = res.rows
    takeoff = next(i for i, r in enumerate(rows) if r[3] > 1.0)
    land = max(i for i, r in enumerate(rows) if r[3] > 1.0)
    assert min(r[3] for r in rows[takeoff + 250:land - 250]) > 3.0       # never near the ground in flight
    assert max(math.degrees(max(abs(r[7]), abs(r[8]))) for r in rows) <= ANGLE_MAX_DEG + 3.0
    for i, (d, dz, vmax) in enumerate(_passes(scn, rows), start=1):
        assert d <= 2.0, (i, d)
        assert dz <= 1.0, (i, dz)
        assert vmax <= max(speeds[i], speeds[i - 1] if i > 1 else 0) + 1.0, (i, vmax)


@pytest.mark.flight
def test_a_slower_next_leg_is_braked_to_before_its_waypoint():
    from uqh_sitl.runner.run import run_scenario
    scn = _mission([(0, 0), (150, 0), (150, 60)], [10, 10, 10], [15, 15, 3])
    res = run_scenario(scn, seed=2)
    assert res.outcome == "goal_reached"
    rows = res.rows
    after = [r for r in rows if r[2] > 3.0]           # on the leg into (150, 60), which asks 3 m/s
    assert max(math.hypot(r[4], r[5]) for r in after) <= 3.0 + 1.0


@pytest.mark.flight
def test_a_steep_next_leg_around_a_wall_is_entered_at_the_detours_pace_not_a_crawl():
    """wp1 -> wp2 descends 22 m over 19 m of straight line, but a wall lies across it:
    the route round the wall's end is ~100 m. The corner at wp1 is entered at the speed
    the descent allows over the route (about 6 m/s at WPNAV_SPEED_DN 1.5 m/s), not over
    the straight line (1.2 m/s): hard seed 302 crept at 0.7 m/s for 18 s that way and
    flew 1.56 x its time reference. The judge's kinematic reference gives the leg the
    route's length too."""
    from uqh_sitl.evaluation.judge import judge_run
    from uqh_sitl.runner.run import run_scenario
    scn = _mission([(0, 0), (60, 0), (60, 19)], [30, 30, 8], [10, 10, 10], (0.0, 0.0))
    scn.obstacles = parse_scenario({"start": [0, 0], "path": [[0, 0], [1, 0]], "obstacles": [
        {"polygon": [[20, 9], [100, 9], [100, 10], [20, 10]]}]}).obstacles
    res = run_scenario(scn, seed=3)
    assert res.outcome == "goal_reached" and not res.collided
    rows = res.rows
    near_wp1 = [r for r in rows if math.hypot(r[1] - 60.0, r[2]) < 6.0 and r[3] > 25.0]
    assert near_wp1 and min(math.hypot(r[4], r[5]) for r in near_wp1) > 3.0
    v = judge_run(res)
    assert v.passed, v.reasons
    assert v.time_ratio_kin < 1.5


@pytest.mark.flight
def test_a_level_leg_into_a_steep_descent_is_flown_at_speed_up_to_the_corner():
    """wp1 -> wp2 is level at 28 m and 14 m/s, 10 m long; wp2 -> wp3 turns 38 deg and
    descends 22 m over 7 m (15 s at WPNAV_SPEED_DN): the corner at wp2 is slow, and its
    arc is sized for that speed. Hard seed 436 had the cruise-sized arc there (~5 m of
    the level leg on it) and crawled it at 0.35 m/s for 10 s: 1.515 x its time."""
    from uqh_sitl.evaluation.judge import judge_run
    from uqh_sitl.missions.generate import judge_bounds
    from uqh_sitl.runner.run import run_scenario
    wp2 = (10.0, 40.0)
    wp3 = (wp2[0] + 7.0 * math.sin(0.66), wp2[1] + 7.0 * math.cos(0.66))
    scn = _mission([(0, 0), (10, 30), wp2, wp3], [28, 28, 28, 6], [8, 8, 14, 9], (0.0, 0.0))
    res = run_scenario(scn, seed=4)
    assert res.outcome == "goal_reached" and not res.collided
    rows = res.rows
    # 2-4 m before wp2 on the level leg: still moving (the braking to the corner's
    # ~0.5 m/s starts ~1 m out), not creeping
    before = [r for r in rows if 2.0 < wp2[1] - r[2] < 4.0 and abs(r[1] - 10.0) < 1.0 and r[3] > 26.0]
    assert before and min(math.hypot(r[4], r[5]) for r in before) > 1.5
    v = judge_run(res, **judge_bounds("hard"))
    assert v.passed, v.reasons
