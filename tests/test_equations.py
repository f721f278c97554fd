"""Each equation of the paper pinned with numbers (Eq. 1-8, 13, 16-17)."""
import math
import random

import numpy as np
import pytest

from autopilot.common.frames import GeoOrigin, enu_to_ned, ned_to_enu, wrap_pi, yaw_enu_to_ned, yaw_ned_to_enu
from autopilot.avoidance.zones import SafetyZones
from autopilot.common.geometry import Arc, Leg, Polygon, fillet
from autopilot.common.messages import Measurement
from autopilot.control.attitude import KD_TABLE, KP_TABLE, fuzzy_gains
from autopilot.control.controller import Controller
from autopilot.control.mixer import unmix
from autopilot.estimation.ekf import CrossTrackEKF
from autopilot.guidance.follower import FollowerConfig, LegFollower
from autopilot.guidance.laws import PaperLaw, cross_track, paper_heading, predict_xtrack, saturation
from autopilot.guidance.path import END, START, STOP_LEAD_M, STOP_SPEED_MPS, CornerConfig, build_path
from uqh_sitl.model.plant import Plant
from uqh_sitl.model.vehicle import load_vehicle, mix

V = load_vehicle()


def test_vehicle_file_has_the_qball_values():
    assert (V.m_kg, V.Km_N, V.wm_radps, V.uc_max) == (1.4, 120.0, 15.0, 0.05)
    assert V.hover_uc == pytest.approx(1.4 * 9.81 / 480)


def test_hover_equilibrium_thrust_equals_weight():
    p = Plant(V, x=0, y=0, z=50)
    p.s[12:16] = V.Km_N * V.hover_uc          # rotors at their steady state
    h = V.hover_uc / V.uc_max
    p.step([h] * 4, 2.0)
    assert sum(p.s[12:16]) == pytest.approx(V.m_kg * V.g_mps2, rel=1e-9)
    assert p.s[2] == pytest.approx(50.0, abs=1e-9)
    assert abs(p.s[5]) < 1e-9


def test_free_fall_without_thrust_is_g():
    p = Plant(V, z=100)
    p.step([0, 0, 0, 0], 1.0)
    # z'' = -g - K3 z'/m: drag is tiny, so close to 0.5 g t^2
    assert 100 - p.s[2] == pytest.approx(0.5 * 9.81, rel=5e-3)


def test_ground_stops_the_fall():
    p = Plant(V, z=0.5)
    p.step([0, 0, 0, 0], 2.0)
    assert p.s[2] == 0.0 and p.s[5] == 0.0


def test_mixer_inverse_is_identity():
    rng = random.Random(1)
    for _ in range(100):
        u = [rng.uniform(-5, 20), rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1)]
        back = mix(*unmix(*u, V.L_m, V.Cm_m), V.L_m, V.Cm_m)
        assert back == pytest.approx(u, abs=1e-12)
        r = [rng.uniform(0, 6) for _ in range(4)]
        assert unmix(*mix(*r, V.L_m, V.Cm_m), V.L_m, V.Cm_m) == pytest.approx(r, abs=1e-12)


def test_eq2_signs_match_eq1():
    """u1 > u2 gives u_theta > 0, which pitches up theta, which accelerates along the heading."""
    p = Plant(V, z=50)
    p.s[12:16] = V.Km_N * V.hover_uc
    h = V.hover_uc / V.uc_max
    p.step([h * 1.02, h * 0.98, h, h], 0.3)
    assert p.s[7] > 0 and p.s[3] > 0          # theta > 0 -> +x (heading East)
    p = Plant(V, z=50)
    p.s[12:16] = V.Km_N * V.hover_uc
    p.step([h, h, h * 1.02, h * 0.98], 0.3)
    assert p.s[6] > 0 and p.s[4] < 0          # phi > 0 -> to the right of East: -y


def test_rotor_lag_time_constant_is_one_over_wm():
    p = Plant(V, z=100)
    tau = 1.0 / V.wm_radps
    n = round(tau / p.dt)
    p.step([1, 1, 1, 1], n * p.dt)
    expected = V.Km_N * V.uc_max * (1 - math.exp(-V.wm_radps * n * p.dt))
    assert p.s[12] == pytest.approx(expected, rel=1e-6)
    assert p.s[12] / (V.Km_N * V.uc_max) == pytest.approx(1 - math.exp(-1), abs=0.01)


def test_pwm_commands_saturate():
    p = Plant(V, z=100)
    p.step([5, -3, 1, 0], 2.0)
    assert p.s[12] == pytest.approx(V.Km_N * V.uc_max, rel=1e-4)
    assert p.s[13] == pytest.approx(0.0, abs=1e-9)


def test_eq4_cross_track_sign_right_of_travel_positive():
    assert cross_track(5, -1, 0, 0, 10, 0) == pytest.approx(1.0)   # travelling East, south is right
    assert cross_track(5, 1, 0, 0, 10, 0) == pytest.approx(-1.0)
    # the paper's start (5, 20) is 14.6 m left of (0,0)->(250,150)
    assert cross_track(5, 20, 0, 0, 250, 150) == pytest.approx(-14.58, abs=0.01)
    rng = random.Random(2)
    for _ in range(50):
        a = (rng.uniform(-50, 50), rng.uniform(-50, 50))
        b = (rng.uniform(-50, 50), rng.uniform(-50, 50))
        x, y = rng.uniform(-99, 99), rng.uniform(-99, 99)
        assert Leg(a, b).xtrack(x, y) == pytest.approx(cross_track(x, y, *a, *b), abs=1e-9)


def test_eq5_prediction():
    assert predict_xtrack(2.0, 10.0, 0.1, 1.0) == pytest.approx(2.0 + 10 * math.sin(0.1))
    assert predict_xtrack(-3.0, 8.0, -0.2, 0.5) == pytest.approx(-3.0 + 4 * math.sin(-0.2))


def test_eq7_saturation_odd_bounded_zero_at_zero():
    T1, T2, T3 = math.pi / 3, 0.4, 5.0
    assert saturation(0.0, T1, T2, T3) == 0.0
    for e in np.linspace(0.01, 500, 400):
        f = saturation(e, T1, T2, T3)
        assert saturation(-e, T1, T2, T3) == -f
        assert 0 < f <= T1
    assert saturation(5.0, T1, T2, T3) == pytest.approx(T1 / 2)      # |eps| = T3: half of T1
    assert saturation(1e4, T1, T2, T3) == pytest.approx(T1)
    assert saturation(1e-9, T1, T2, T3) == pytest.approx(T1 / (1 + math.exp(T2 * T3)))


def test_eq8_turns_towards_the_path():
    # right of a path heading East (eps > 0): turn left, i.e. psi_d > psi_p
    assert paper_heading(0.0, 3.0, 1.0, math.pi / 3, 0.4, 5.0) > 0
    assert paper_heading(0.0, -3.0, 1.0, math.pi / 3, 0.4, 5.0) < 0
    assert paper_heading(0.3, 0.0, 1.0, math.pi / 3, 0.4, 5.0) == pytest.approx(0.3)


def test_fuzzy_rule_tables_at_the_set_centres():
    centres = [-1, -2 / 3, -1 / 3, 0, 1 / 3, 2 / 3, 1]
    for i, e in enumerate(centres):
        for j, de in enumerate(centres):
            kp, kd = fuzzy_gains(e, de)
            assert kp == pytest.approx(KP_TABLE[i][j])
            assert kd == pytest.approx(KD_TABLE[i][j])
    assert fuzzy_gains(5.0, -9.0) == fuzzy_gains(1.0, -1.0)          # clamped to the universe
    kp, kd = fuzzy_gains(1 / 6, 0.0)     # halfway between e ZO and PS at de ZO: K'p B/B, K'd B/S
    assert (kp, kd) == (pytest.approx(1.0), pytest.approx(0.5))
    kp, _ = fuzzy_gains(0.0, 1 / 6)      # between ZO/ZO (B) and ZO/PS (S)
    assert kp == pytest.approx(0.5)


def test_eq16_gain_ranges():
    c = Controller()
    for e, r in [(0.0, 0.0), (0.3, 0.0), (0.1, 2.0), (-0.2, -0.5)]:
        c.yaw.torque(e, r)
        assert 0.64 <= c.yaw.kp <= 1.44 and 0.22 <= c.yaw.kd <= 0.48


def test_mixer_gives_thrust_and_tilt_priority_over_yaw():
    c = Controller()
    w = V.m_kg * 9.81
    pwm = c.mixer.mix(w, 0.0, 0.0, 10.0)                      # absurd yaw demand
    assert all(0.0 <= u <= 1.0 for u in pwm)
    u = [x * V.Km_N * V.uc_max for x in pwm]
    uz, uth, uph, ups = mix(*u, V.L_m, V.Cm_m)
    assert uz == pytest.approx(w) and uth == pytest.approx(0) and uph == pytest.approx(0)
    assert ups > 0


def test_ekf_converges_on_a_straight_run():
    rng = random.Random(3)
    ekf = CrossTrackEKF(0.05, 0.02, 0.3)
    U, d = 10.0, 0.2
    ekf.update(8.0, 0.0)    # a poor first measurement
    for _ in range(300):
        ekf.update(U * math.cos(d) + rng.gauss(0, 0.3), U * math.sin(d) + rng.gauss(0, 0.3))
    assert ekf.Uf == pytest.approx(U, abs=0.15)
    assert ekf.dpsi == pytest.approx(d, abs=0.02)


def test_ekf_prediction_equals_eq5_on_noise_free_input():
    cfg = FollowerConfig()
    f = LegFollower(cfg, PaperLaw(1.0, math.pi / 3, 1.5, 3.0), CrossTrackEKF(0.05, 0.02, 0.1))
    f.start(0, 0, 1000, 0, math.nan, True)
    U, chi = 10.0, -0.15        # course 0.15 rad right of the path: dpsi = +0.15
    x, y = 0.0, 5.0
    for k in range(100):
        m = Measurement(k * 0.02, x, y, 10, U * math.cos(chi), U * math.sin(chi), 0, 0, 0, chi)
        f.update(m, m.t)
        x += U * math.cos(chi) * 0.02
        y += U * math.sin(chi) * 0.02
    eps = f.leg.xtrack(m.x, m.y)
    assert f.ekf.Uf == pytest.approx(U, abs=1e-6)
    assert f.ekf.dpsi == pytest.approx(0.15, abs=1e-6)
    assert f.eps_hat == pytest.approx(eps + U * cfg.ts_s * math.sin(0.15), abs=1e-5)


def test_frames_round_trip_and_projection():
    assert ned_to_enu(*enu_to_ned(1.0, 2.0, 3.0)) == (1.0, 2.0, 3.0)
    assert enu_to_ned(1.0, 2.0, 3.0) == (2.0, 1.0, -3.0)
    assert yaw_enu_to_ned(0.0) == pytest.approx(math.pi / 2)        # East
    assert yaw_enu_to_ned(math.pi / 2) == pytest.approx(0.0)        # North
    for a in np.linspace(-3, 3, 13):
        assert yaw_ned_to_enu(yaw_enu_to_ned(a)) == pytest.approx(wrap_pi(a))
    o = GeoOrigin(48.6656, 6.1557)
    lat, lon = o.to_latlon(0.0, 1000.0)
    assert lat - 48.6656 == pytest.approx(1000 / 6371000 * 180 / math.pi, rel=1e-6)
    for e, n in [(250, 150), (-3000, 1234.5), (0.01, -0.02)]:
        assert o.to_enu(*o.to_latlon(e, n)) == pytest.approx((e, n), abs=1e-6)


# -- corners: arcs, fillets and the speed along a path (docs/paper.md §6) ------------------
def test_arc_cross_track_is_eq4_on_its_tangent():
    """On a corner arc the paper's Eq. 4 is taken against the tangent at the closest
    point: that is the signed radial offset, > 0 right of travel."""
    rng = random.Random(4)
    for sweep in (1.2, -1.2, 2.5, -0.4):
        arc = Arc(3.0, -2.0, 7.0, 0.3, sweep)
        for _ in range(30):
            x, y = rng.uniform(-10, 16), rng.uniform(-15, 11)
            (px, py), ang = arc.tangent_at(x, y)
            t = arc._t(x, y)
            if not 0.0 < t < abs(sweep):
                continue
            eq4 = cross_track(x, y, px, py, px + math.cos(ang), py + math.sin(ang))
            assert arc.xtrack(x, y) == pytest.approx(eq4, abs=1e-9)
    left = Arc(0.0, 5.0, 5.0, -math.pi / 2, math.pi / 2)    # from (0, 0) East, turning left
    assert left.xtrack(1.0, -1.0) > 0 and left.xtrack(1.0, 1.0) < 0
    assert left.along(5.0, 5.0) == pytest.approx(5.0 * math.pi / 2)


@pytest.mark.parametrize("deg", [10, 45, 90, 135, 170])
def test_fillet_is_tangent_to_both_legs_and_cuts_R_sec_minus_1(deg):
    D = math.radians(deg)
    u, w = (1.0, 0.0), (math.cos(D), math.sin(D))
    X = (10.0, 0.0)
    arc, t = fillet(X, u, w, 4.0)
    assert t == pytest.approx(4.0 * math.tan(D / 2))
    assert (arc.x0, arc.y0) == pytest.approx((10.0 - t, 0.0))
    assert (arc.x1, arc.y1) == pytest.approx((10.0 + t * w[0], t * w[1]))
    mid = arc.point_at(arc.length / 2)
    assert math.dist(mid, X) == pytest.approx(4.0 * (1 / math.cos(D / 2) - 1), abs=1e-9)
    assert fillet(X, u, (-1.0, 0.0), 4.0) is None and fillet(X, u, u, 4.0) is None


def test_path_corner_at_a_waypoint_passes_within_its_cut_and_brakes_for_it():
    cfg = CornerConfig(a_turn_mps2=5.5, r_max_m=18.2, zone_cut_m=1.0, wp_cut_m=1.2, accel_mps2=3.0)
    # leg East to (100, 0), then North to (100, 100): a 90 deg corner at the waypoint
    p = build_path([(0, 0), (100, 0), (100, 100)], [START, END, END], [-1, -2], 1, cfg)
    arc = p.wp_arc
    assert isinstance(arc, Arc)
    R = 1.2 / (1 / math.cos(math.pi / 4) - 1)
    assert arc.R == pytest.approx(R)
    assert math.dist(arc.point_at(arc.length / 2), (100, 0)) == pytest.approx(1.2, abs=1e-9)
    v_arc = math.sqrt(5.5 * R)
    k_arc = p.elems.index(arc)
    assert p.cap[k_arc] == pytest.approx(v_arc)
    # braking to it: sqrt(v^2 + 2 a (d - lag)), and to the stop at the end of the next leg
    S_arc = p.S[k_arc]
    for d, lag in [(30.0, 0.0), (10.0, 2.0), (1.0, 3.0)]:
        assert p.speed_limit(0, S_arc - d, lag, 3.0) == pytest.approx(
            min(math.sqrt(v_arc ** 2 + 6.0 * max(d - lag, 0.0)),
                math.sqrt(STOP_SPEED_MPS ** 2 + 6.0 * max(p.length - (S_arc - d) - lag - STOP_LEAD_M, 0.0))))
    assert p.wp_normal == pytest.approx((math.sqrt(0.5), math.sqrt(0.5)))


def test_a_waypoint_arc_is_no_wider_than_wp_r_max_and_its_speed_follows_it():
    """A corner flown slowly (a steep next leg) gets an arc sized for its speed: the
    straight before it is then flown at the leg's speed up to the braking point."""
    cfg = CornerConfig(a_turn_mps2=5.5, r_max_m=35.0, zone_cut_m=1.0, wp_cut_m=1.2, accel_mps2=3.0)
    pts = [(0, 0), (10, 0), (10 + 8 * math.cos(0.66), 8 * math.sin(0.66))]   # a 38 deg turn
    wide = build_path(pts, [START, END, END], [-1, -2], 1, cfg)
    tight = build_path(pts, [START, END, END], [-1, -2], 1, cfg, wp_r_max_m=1.5)
    assert wide.wp_arc.R > 5.0                    # the cut-limited arc: ~4.9 m of leg on it
    assert tight.wp_arc.R == pytest.approx(1.5)
    assert tight.wp_arc.length < 1.0
    assert tight.cap[tight.elems.index(tight.wp_arc)] == pytest.approx(math.sqrt(5.5 * 1.5))
    # the straight ends where the arc begins: 0.51 m before the corner, not ~4.9 m
    assert math.dist((tight.wp_arc.x0, tight.wp_arc.y0), (10, 0)) == pytest.approx(1.5 * math.tan(0.33))


def test_a_steep_next_leg_gives_the_followers_waypoint_arc_its_slow_speed_radius():
    """LegFollower with corner_climb_s: the corner speed is the next leg's route over the
    climb time, and its arc radius v^2 / a_turn (at least R_MIN_ARC_M), so that only the
    corner is flown slowly (hard-436 crawled 10 s along a 5 m arc at 0.35 m/s)."""
    from autopilot.common.messages import Measurement
    from autopilot.guidance.path import R_MIN_ARC_M
    cfg = FollowerConfig(cruise_mps=14.0)
    f = LegFollower(cfg, PaperLaw(1.0, math.pi / 3, 1.5, 3.0), CrossTrackEKF(0.05, 0.02, 0.1))
    nxt = (10 + 7 * math.cos(0.66), 7 * math.sin(0.66))
    m = Measurement(0.0, 0.0, 0.0, 28.0, 3.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    f.start(0.0, 0.0, 10.0, 0.0, 2.0, False, next_xy=nxt, corner_climb_s=15.0)
    f.update(m, 0.0)
    arc = f.path.wp_arc
    v_corner = 7.0 / 15.0
    assert arc.R == pytest.approx(max(v_corner ** 2 / f._corner_cfg().a_turn_mps2, R_MIN_ARC_M))
    assert f.path.cap[f.path.elems.index(arc)] == pytest.approx(v_corner, rel=1e-6)
    # without the steep leg the same corner keeps its wide, cut-limited arc
    g = LegFollower(cfg, PaperLaw(1.0, math.pi / 3, 1.5, 3.0), CrossTrackEKF(0.05, 0.02, 0.1))
    g.start(0.0, 0.0, 10.0, 0.0, 2.0, False, next_xy=nxt)
    g.update(m, 0.0)
    assert g.path.wp_arc.R > 5.0


def test_path_reversal_and_sharp_corners_in_a_zone_stop_there():
    cfg = CornerConfig()
    p = build_path([(0, 0), (50, 0), (0, 0)], [START, END, END], [-1, -2], 1, cfg)
    assert p.wp_arc is None and p.stop_after[0] and len(p.elems) == 2
    assert (50.0, STOP_SPEED_MPS, STOP_LEAD_M) in [(round(s, 6), v, f) for s, v, f in p.stops]
    # a 90 deg corner at a waypoint on the edge of a zone that fills the inside of the
    # turn: the arc may cut zone_cut_m into it and no more
    free = build_path([(0, 0), (100, 0), (100, -100)], [START, END, END], [-1, -2], 1,
                      CornerConfig(zone_cut_m=0.3, wp_cut_m=1.2))
    zs = SafetyZones([Polygon(((60, -40), (99.4, -40), (99.4, -0.4), (60, -0.4)))], 0.0)
    assert any(zs.inside(pt) for pt in free.wp_arc.points(0.02))     # the free arc would cut it
    q = build_path([(0, 0), (100, 0), (100, -100)], [START, END, END], [-1, -2], 1,
                   CornerConfig(zone_cut_m=0.3, wp_cut_m=1.2), zs)
    arc = q.wp_arc
    assert arc is not None and arc.R < free.wp_arc.R
    assert all(zs.inside(pt, 0.3 + 1e-6) == [] for pt in arc.points(0.02))


def test_route_around_a_circle_zone_is_one_curve_at_any_cruise_speed():
    """A route along a circle's zone (a circumscribed 32-gon, the planner's vertices) flown
    at a slow cruise (turn radius 3.7 m < the zone's 8.8 m): the arcs at its vertices take
    the outline's own radius and meet end to end, so the route stays on the zone's edge
    (no straight pieces between short sharp arcs, which the course followed 1.5-1.9 m
    into the zone), and the follower leads no joint between them."""
    from autopilot.common.geometry import CIRCLE_SIDES, Circle, circle_polygon
    from autopilot.guidance.follower import _curvature_changes
    from autopilot.guidance.path import ZONE
    zr = 3.8 + 5.0
    zs = SafetyZones([Circle((0.0, 0.0), 3.8)], 5.0)
    ring = circle_polygon((0.0, 0.0), zr, CIRCLE_SIDES)
    run = ring[2:12]                                    # 10 vertices, 101 deg of the outline
    a, b = run[0], run[-1]
    start = (a[0] + 30.0 * (a[0] - run[1][0]), a[1] + 30.0 * (a[1] - run[1][1]))
    end = (b[0] + 30.0 * (b[0] - run[-2][0]), b[1] + 30.0 * (b[1] - run[-2][1]))
    pts = [start] + run + [end]
    kinds = [START] + [ZONE] * len(run) + [END]
    slow = CornerConfig(a_turn_mps2=5.5, r_max_m=4.5 ** 2 / 5.5, zone_cut_m=0.5)
    p = build_path(pts, kinds, [0] * (len(pts) - 1), len(pts) - 1, slow, zs)
    arcs = [e for e in p.elems if isinstance(e, Arc)]
    inner = arcs[1:-1]
    assert len(inner) >= 6
    assert all(e.R == pytest.approx(zr, rel=0.02) for e in inner)
    k0, k1 = p.elems.index(inner[0]), p.elems.index(inner[-1])
    assert all(e.length < 1e-6 for e in p.elems[k0:k1] if isinstance(e, Leg))
    for e in inner:
        d = [math.hypot(x, y) for x, y in e.points(0.05)]
        assert min(d) >= zr - 0.5 and max(d) <= zr / math.cos(math.pi / CIRCLE_SIDES) + 1e-6
    assert not any(_curvature_changes(e, f) for e, f in zip(inner, inner[1:]))
    assert _curvature_changes(p.elems[0], arcs[0])


def test_path_speed_limit_slope_is_the_ramps_derivative():
    # braking to the stop at the end of a straight 100 m path: the slope reported is
    # -dv/ds of the ramp sqrt(v_stop^2 + 2 a (d - lag - lead)), 0 on its flat parts
    p = build_path([(0, 0), (100, 0)], [START, END], [-1], 1, CornerConfig())
    a, h = 3.0, 1e-4
    for s, lag in [(70.0, 0.0), (90.0, 1.5), (97.0, 0.3), (99.0, 0.0)]:
        v = p.speed_limit(0, s, lag, a)
        slope = p.slope
        num = -(p.speed_limit(0, s + h, lag, a) - p.speed_limit(0, s - h, lag, a)) / (2 * h)
        assert slope == pytest.approx(num, rel=1e-4) and slope == pytest.approx(a / v)
    p.speed_limit(0, 99.8, 0.0, a)          # within the stop's lead: the ramp is flat
    assert p.slope == 0.0


def test_speed_loop_tracks_a_braking_ramp_with_the_feed_forward():
    """The speed loop on a point mass following U_ref(t) = 10 - 3 t: with the ramp's
    slope fed forward the error stays under 0.05 m/s after 0.5 s; the P loop alone
    (VEL_KP 1/s) lags it by ~ a / VEL_KP (its integral only acts near the held speed)."""
    from autopilot.control.velocity import VelocityLoops

    def fly(ff):
        vl = VelocityLoops(1.0, 0.3, 3.0, math.radians(35.0))
        dt, U, errs = 0.004, 10.0, []
        for k in range(int(2.5 / dt)):
            t = k * dt
            ref = 10.0 - 3.0 * t
            ax, ay = vl.cruise_accel(dt, ref, 0.0, U, 0.0, 0.0, -3.0 if ff else 0.0)
            assert abs(ay) < 1e-9                 # along the heading only
            U += ax * dt
            if t >= 0.5:
                errs.append(U - ref)
        return max(abs(e) for e in errs)
    assert fly(True) < 0.05
    assert fly(False) > 1.0


def test_follower_feeds_the_braking_ramp_forward_only_where_it_limits():
    f = LegFollower(FollowerConfig(), PaperLaw(1.0, math.pi / 3, 1.5, 3.0), CrossTrackEKF(0.05, 0.02, 0.1))
    f.start(0.0, 0.0, 100.0, 0.0, 2.0, True)
    m = Measurement()
    m.x, m.y, m.vx, m.vy, m.psi, m.t = 10.0, 0.0, 10.0, 0.0, 0.0, 0.0
    f.update(m, 0.0)
    v = f.speed_limit(10.0, 0.0, 10.0)
    assert v > 10.0 and f.accel_ff == 0.0          # far from the stop: cruise
    m.x = 90.0
    f.update(m, 0.1)
    U = 7.0
    v = f.speed_limit(90.0, 0.0, U)
    d = 10.0 - 0.15 * U - STOP_LEAD_M               # VEL_FF_LAG 0.15 s of the speed
    assert v == pytest.approx(math.sqrt(STOP_SPEED_MPS ** 2 + 6.0 * d))
    # on the ramp dv/dt = -(a / v) (U + 0.15 dv/dt): -a U / (v + 0.15 a)
    assert f.accel_ff == pytest.approx(-3.0 * U / (v + 0.15 * 3.0))
    # without the feed-forward the distance pays the P loop's lag U / VEL_KP instead
    f.configure(FollowerConfig(accel_ff=0.0), f.law)
    v0 = f.speed_limit(90.0, 0.0, U)
    assert f.accel_ff == 0.0
    assert v0 == pytest.approx(math.sqrt(STOP_SPEED_MPS ** 2 + 6.0 * (10.0 - U - STOP_LEAD_M)) - 0.3)


def test_a_stop_after_a_fast_arc_is_braked_for_early_until_the_arc_is_left():
    # a 90 deg corner (arc R 7.5 m, its speed 6.4 m/s) 7.5 m before the stop at the end:
    # the stop's ramp would brake on the arc harder than the tilt the turn leaves
    # (U^2 / R + accel > a_lim), so on the arc it pays turn_stop_lag, past it stop_lag
    cfg = CornerConfig(wp_cut_m=10.0)
    p = build_path([(0, 0), (100, 0), (100, 15)], [START, END, END], [-1, -2], 1, cfg)
    arc = p.wp_arc
    assert isinstance(arc, Arc) and arc.R == pytest.approx(7.5)
    k_arc = p.elems.index(arc)
    S_stop = p.length
    assert S_stop == pytest.approx(p.S[k_arc] + arc.length + 7.5)
    ramp = lambda d, lag: math.sqrt(STOP_SPEED_MPS ** 2 + 6.0 * max(d - lag - STOP_LEAD_M, 0.0))
    on_arc = p.S[k_arc] + arc.length - 0.5
    assert p.speed_limit(k_arc, on_arc, 9.0, 3.0, 0.0, 3.0) == pytest.approx(ramp(S_stop - on_arc, 3.0))
    assert p.binding_lag(0.0, 3.0, 9.0) == 3.0
    after = S_stop - 5.0
    assert p.speed_limit(k_arc + 1, after, 9.0, 3.0, 0.0, 3.0) == pytest.approx(ramp(5.0, 0.0))
    assert p.binding_lag(0.0, 3.0, 9.0) == 0.0
    # on a straight path the stop is braked for late from anywhere
    q = build_path([(0, 0), (100, 0)], [START, END], [-1], 1, cfg)
    assert q.speed_limit(0, 92.0, 9.0, 3.0, 0.5, 3.0) == pytest.approx(ramp(8.0, 0.5))
