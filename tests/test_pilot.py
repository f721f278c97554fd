"""A pilot on the sticks (issue 17), in memory: the whole vehicle (tests/vehicle.py) fed
RC_CHANNELS_OVERRIDE and MANUAL_CONTROL as encoded MAVLink, the plant flying what the
pilot modes make of them (STABILIZE, ALT_HOLD, LOITER, POSHOLD), the radio failsafe,
the mode switch, and the radio's channel rules (autopilot/radio.py)."""
from __future__ import annotations

import math

import pytest

from autopilot.common.geometry import Polygon
from autopilot.flight import FlightStack
from autopilot.guidance.pilot import (PilotConfig, climb_rate_mps, lean_angles, loiter_stopping_distance_m,
                                     poshold_stopping_distance_m)
from autopilot.mavlink.dialect import mav
from autopilot.mavlink.wire import MavWire
from autopilot.radio import Radio, RadioConfig, switch_position, stick_angle, stick_range
from vehicle import Vehicle

U16 = 65535
I16 = 32767


def override(v, sysid=1, src=None, **ch):
    """RC_CHANNELS_OVERRIDE with c1=..c18= set, every other channel released (0) on 1-8 and
    ignored (0) on 9-18, as MAVProxy's `rc` sends."""
    vals = [0] * 18
    for k, x in ch.items():
        vals[int(k[1:]) - 1] = x
    msg = mav.MAVLink_rc_channels_override_message(sysid, 1, *vals)
    if src is None:
        v.send(msg)
    else:
        v.send(msg, signed_by=MavWire(src, 190))


def rc(v):
    v.send(mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_REQUEST_MESSAGE, 0, mav.MAVLINK_MSG_ID_RC_CHANNELS,
                                            0, 0, 0, 0, 0, 0))
    got = v.take("RC_CHANNELS")
    assert got, "no RC_CHANNELS"
    m = got[-1]
    return [getattr(m, f"chan{i}_raw") for i in range(1, 19)], m


def speed(v):
    return math.hypot(float(v.plant.s[3]), float(v.plant.s[4]))


def fly_with(v, seconds, **ch):
    """Keep the overrides alive (1 Hz, as MAVProxy re-sends them) for `seconds`."""
    for _ in range(int(round(seconds))):
        override(v, **ch)
        v.step(250)


def airborne(mode="LOITER", alt=10.0, **params):
    v = Vehicle("paper-2", params=params or None)
    v.guided_takeoff(alt, settle_s=2.0)
    override(v, c3=1500)                         # throttle centred: hold the height
    assert v.set_mode(mode) == mav.MAV_RESULT_ACCEPTED
    v.step(25)
    return v


# -- the radio's rules -------------------------------------------------------------------
def test_rc_channels_report_18_channels_of_the_transmitter_and_echo_the_overrides():
    v = Vehicle("paper-2")
    v.step(5)
    ch, m = rc(v)
    assert m.chancount == 18 and m.rssi == 254
    assert ch[:4] == [1500, 1500, 1100, 1500] and set(ch[4:]) == {1500}   # sticks centred, throttle low
    override(v, c1=1600, c3=1300, c9=1700, c18=1234)
    v.step(1)
    ch, _ = rc(v)
    assert (ch[0], ch[2], ch[8], ch[17], ch[1]) == (1600, 1300, 1700, 1234, 1500)
    # chan1..8: UINT16_MAX ignores (keeps the override), 0 releases; chan9..18: 0 and
    # UINT16_MAX ignore, UINT16_MAX - 1 releases (the MAVLink spec)
    override(v, c1=U16, c3=0, c9=0, c18=U16 - 1)
    v.step(1)
    ch, _ = rc(v)
    assert (ch[0], ch[2], ch[8], ch[17]) == (1600, 1100, 1700, 1500)
    # RC_OVERRIDE_TIME (3 s) without a new one: back to the transmitter
    v.step(int(2.9 / 0.004))
    assert rc(v)[0][0] == 1600
    v.step(int(0.2 / 0.004))
    assert rc(v)[0][0] == 1500 and rc(v)[0][8] == 1500


def test_overrides_count_only_when_addressed_to_us():
    v = Vehicle("paper-2")
    v.step(5)
    override(v, sysid=7, c1=1900)                # to another vehicle
    override(v, sysid=0, c1=1900)                # a broadcast: sticks are for one vehicle
    v.send(mav.MAVLink_manual_control_message(2, 0, 1000, 0, 0, 0))   # MANUAL_CONTROL to system 2
    v.step(1)
    assert rc(v)[0][:2] == [1500, 1500]
    override(v, src=245, c1=1900)                # to us, but not from SYSID_MYGCS (255): ArduCopter drops it
    v.send(mav.MAVLink_manual_control_message(1, 1000, 0, 0, 0, 0), signed_by=MavWire(245, 190))
    override(v, src=245, c1=1900)                # (said once, not per message)
    v.step(1)
    assert rc(v)[0][:2] == [1500, 1500]
    said = [t for t in v.texts() if "from system 245 ignored" in t]
    assert said == ["RC override from system 245 ignored: SYSID_MYGCS is 255"], said
    override(v, c1=1900)                         # from SYSID_MYGCS
    v.step(1)
    assert rc(v)[0][:2] == [1900, 1500]
    v.send(mav.MAVLink_param_set_message(1, 1, b"SYSID_MYGCS", 245, mav.MAV_PARAM_TYPE_INT16))
    v.send(mav.MAVLink_manual_control_message(1, 1000, 0, 0, 0, 0), signed_by=MavWire(245, 190))
    v.step(1)
    assert rc(v)[0][:2] == [1500, 1100]          # (MANUAL_CONTROL sets all four stick channels)


def test_manual_control_maps_its_axes_to_the_stick_channels_as_arducopter():
    v = Vehicle("paper-2", params={"RC2_MIN": 1000, "RC2_MAX": 2000})
    v.step(5)
    # x forward is the pitch channel low (reversed), y right the roll high, z 0..1000 the throttle
    v.send(mav.MAVLink_manual_control_message(1, 1000, -1000, 500, 0, 0))
    v.step(1)
    assert rc(v)[0][:4] == [1100, 1000, 1500, 1500]
    v.send(mav.MAVLink_manual_control_message(1, -500, 500, 1000, 250, 0))
    v.step(1)
    assert rc(v)[0][:4] == [1700, 1750, 1900, 1600]
    v.send(mav.MAVLink_manual_control_message(1, I16, I16, I16, I16, 0))   # INT16_MAX: release
    v.step(1)
    assert rc(v)[0][:4] == [1500, 1500, 1100, 1500]


def test_the_stick_normalisation_is_arducopter_s():
    assert stick_angle(1900, 1100, 1900, 1500, 0, False) == 1.0
    assert stick_angle(1300, 1100, 1900, 1500, 0, False) == -0.5
    assert stick_angle(1520, 1100, 1900, 1500, 30, False) == 0.0          # inside the dead zone
    assert stick_angle(1300, 1100, 1900, 1500, 0, True) == 0.5
    assert stick_range(1100, 1100, 1900, 0, False) == 0.0 and stick_range(1500, 1100, 1900, 0, False) == 0.5
    assert stick_range(1000, 1100, 1900, 0, False) == 0.0 and stick_range(1900, 1100, 1900, 0, True) == 0.0
    # ArduCopter's six mode-switch bands, and invalid readings
    assert [switch_position(p) for p in (1000, 1230, 1231, 1360, 1361, 1490, 1491, 1620, 1621, 1749, 1750, 2100)] \
        == [0, 0, 1, 1, 2, 2, 3, 3, 4, 4, 5, 5]
    assert switch_position(900) is None and switch_position(2200) is None
    cfg = PilotConfig()
    assert climb_rate_mps(0.5, cfg) == 0.0 and climb_rate_mps(0.6, cfg) == 0.0       # THR_DZ 100
    assert climb_rate_mps(1.0, cfg) == pytest.approx(2.5) and climb_rate_mps(0.0, cfg) == pytest.approx(-2.5)
    assert climb_rate_mps(0.8, cfg) == pytest.approx(2.5 * 0.2 / 0.4)
    th, ph = lean_angles(1.0, 1.0, math.radians(35))
    assert math.hypot(th, ph) == pytest.approx(math.radians(35)) and th == pytest.approx(ph)


def test_rc_override_time_zero_refuses_overrides_and_minus_one_keeps_them():
    r = Radio(RadioConfig(override_time_s=0.0))
    r.override([1800] + [0] * 17, 0.0)
    assert r.effective()[0] == 1500
    r = Radio(RadioConfig(override_time_s=-1.0))
    r.override([1800] + [0] * 17, 0.0)
    r.update(1000.0)
    assert r.effective()[0] == 1800


# -- LOITER ------------------------------------------------------------------------------
def test_loiter_half_forward_stick_for_5_s_moves_it_forward_and_centred_it_brakes_within_arducopter_s_distance():
    v = airborne("LOITER")
    x0, y0, z0 = v.pos
    psi = float(v.plant.s[8])
    fly_with(v, 5, c2=1300, c3=1500)             # pitch half forward (1500 - 200 of 400)
    x1, y1, _ = v.pos
    fwd = (x1 - x0) * math.cos(psi) + (y1 - y0) * math.sin(psi)
    side = -(x1 - x0) * math.sin(psi) + (y1 - y0) * math.cos(psi)
    assert fwd > 10.0 and abs(side) < 0.5, (fwd, side)
    v_rel = speed(v)
    assert 3.0 < v_rel < 12.5
    fly_with(v, 10, c3=1500)                      # centred
    x2, y2, z2 = v.pos
    d_stop = math.hypot(x2 - x1, y2 - y1)
    d_ac = loiter_stopping_distance_m(v_rel, PilotConfig())
    assert speed(v) < 0.1
    assert d_stop < d_ac + 1.0, (d_stop, d_ac)    # the velocity target's distance plus the loops' lag
    assert abs(z2 - z0) < 0.3                     # the height held meanwhile
    # and it stays there
    fly_with(v, 5, c3=1500)
    assert math.hypot(v.pos[0] - x2, v.pos[1] - y2) < 0.3


def test_loiter_full_stick_reaches_loit_speed_and_no_more():
    v = airborne("LOITER")                        # LOIT_SPEED 1250 cm/s
    top = 0.0
    for _ in range(20):
        fly_with(v, 1, c2=1100, c3=1500)          # full forward
        top = max(top, speed(v))
    assert speed(v) == pytest.approx(12.5, rel=0.02)
    assert top < 12.5 * 1.02


def test_poshold_moves_with_the_stick_and_brakes_at_once_when_centred():
    v = airborne("POSHOLD")
    fly_with(v, 5, c1=1700, c3=1500)             # roll half right
    x1, y1, _ = v.pos
    v_rel = speed(v)
    assert v_rel > 4.0
    fly_with(v, 8, c3=1500)
    d = math.hypot(v.pos[0] - x1, v.pos[1] - y1)
    # braking at once at PHLD_BRAKE_RATE towards PHLD_BRAKE_ANGLE (no delay, no drag phase)
    d_model = poshold_stopping_distance_m(v_rel, PilotConfig())
    assert speed(v) < 0.1 and d < d_model + 1.0, (d, d_model)


@pytest.mark.parametrize("mode", ["LOITER", "POSHOLD"])
def test_the_safety_layer_stops_a_pilot_before_avoid_margin(mode):
    v = airborne(mode)
    x, y, _ = v.pos
    psi = float(v.plant.s[8])
    # a wall 30 m ahead, across the heading
    cx, cy = x + 30.0 * math.cos(psi), y + 30.0 * math.sin(psi)
    nx, ny = -math.sin(psi), math.cos(psi)
    fx, fy = math.cos(psi), math.sin(psi)
    wall = Polygon(tuple((cx + a * nx + b * fx, cy + a * ny + b * fy) for a, b in ((-50, 0), (50, 0), (50, 10),
                                                                                   (-50, 10))))
    v.flight.set_fence([wall])
    closest = math.inf
    for _ in range(15):
        fly_with(v, 1, c2=1100, c3=1500)          # full forward, at the wall
        closest = min(closest, wall.distance(*v.pos[:2]))
    assert closest > 2.0 - 0.3, closest            # AVOID_MARGIN 2 m
    assert closest < 4.0                           # and it did go there


# -- ALT_HOLD, STABILIZE -------------------------------------------------------------------
def test_alt_hold_holds_the_altitude_within_0_2_m_centred_and_climbs_at_pilot_speed_up():
    v = airborne("ALT_HOLD")
    z0 = v.pos[2]
    lo = hi = z0
    for _ in range(20):
        override(v, c3=1500)
        for _ in range(25):
            v.step(10)
            lo, hi = min(lo, v.pos[2]), max(hi, v.pos[2])
    assert hi - z0 < 0.2 and z0 - lo < 0.2, (lo, z0, hi)
    fly_with(v, 3, c3=1900)                       # full throttle: PILOT_SPEED_UP
    z1 = v.pos[2]
    fly_with(v, 2, c3=1900)
    assert (v.pos[2] - z1) / 2.0 == pytest.approx(2.5, abs=0.2)
    fly_with(v, 3, c3=1500)                       # centred again: it stops climbing
    assert abs(float(v.plant.s[5])) < 0.2


def test_stabilize_s_attitude_follows_the_sticks():
    v = airborne("STABILIZE")
    fly_with(v, 1, c1=1700, c3=1500)              # roll half right: 17.5 deg
    phi, theta = float(v.plant.s[6]), float(v.plant.s[7])
    assert math.degrees(phi) == pytest.approx(17.5, abs=1.5) and abs(math.degrees(theta)) < 1.5
    fly_with(v, 1, c2=1100, c3=1500)              # pitch full forward: 35 deg nose down
    phi, theta = float(v.plant.s[6]), float(v.plant.s[7])
    assert math.degrees(theta) == pytest.approx(35.0, abs=2.0) and abs(math.degrees(phi)) < 1.5
    fly_with(v, 2, c3=1500)                       # centred: level
    assert abs(math.degrees(float(v.plant.s[6]))) < 1.0 and abs(math.degrees(float(v.plant.s[7]))) < 1.0
    # the yaw stick turns the nose at PILOT_Y_RATE's share
    psi0 = float(v.plant.s[8])
    fly_with(v, 1, c4=1700, c3=1500)              # half right: 101 deg/s clockwise
    turned = math.degrees(-(float(v.plant.s[8]) - psi0))
    assert 60.0 < turned < 110.0, turned


@pytest.mark.parametrize("checks,refused", [(1, True), (64, True), (0, False), (256, False)])
def test_the_throttle_low_rule_is_arming_check_bit_64(checks, refused):
    """AP_Arming_Copter checks the throttle with ARMING_CHECK 1 or its RC bit (64)."""
    v = Vehicle("paper-2", params={"ARMING_CHECK": checks})
    v.step(5)
    assert v.set_mode("STABILIZE") == mav.MAV_RESULT_ACCEPTED
    override(v, c3=1300)
    v.step(1)
    got = v.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert got == (mav.MAV_RESULT_FAILED if refused else mav.MAV_RESULT_ACCEPTED)
    assert ("Arm: Throttle too high" in v.texts()) == refused


def test_stabilize_arms_only_with_the_throttle_low_then_takes_off_on_the_throttle_and_lands():
    v = Vehicle("paper-2")
    v.step(5)
    assert v.set_mode("STABILIZE") == mav.MAV_RESULT_ACCEPTED
    override(v, c3=1300)
    v.step(1)
    assert v.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_FAILED
    assert "Arm: Throttle too high" in v.texts()
    override(v, c3=1100)
    v.step(1)
    assert v.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED
    assert type(v.flight.status().nav.target).__name__ == "MotorsIdle"   # throttle at the bottom: idle
    # a pilot's hand on the throttle, 10 times a second: a climb rate around mid stick (hover)
    def hand(z_goal, seconds):
        for _ in range(int(seconds * 10)):
            z, vz = v.pos[2], float(v.plant.s[5])
            rate = min(max(0.8 * (z_goal - z), -0.6), 0.6)
            thr = min(max(0.5 + 0.15 * (rate - vz), 0.0), 1.0)
            override(v, c3=int(1100 + 800 * thr))
            v.step(25)
    hand(3.0, 8.0)
    assert abs(v.pos[2] - 3.0) < 0.5 and not v.flight.status().landed
    hand(-0.5, 8.0)                               # down to the ground
    fly_with(v, 2, c3=1100)                       # throttle off on the ground
    st = v.flight.status()
    assert st.landed and st.armed and v.pos[2] < 0.2 and type(st.nav.target).__name__ == "MotorsIdle"
    fly_with(v, 11, c3=1100)                      # DISARM_DELAY (10 s) idle on the ground
    assert not v.flight.status().armed and "Auto disarmed" in v.texts()


def test_alt_hold_arms_with_the_throttle_in_its_dead_band_not_above():
    v = Vehicle("paper-2")
    v.step(5)
    assert v.set_mode("ALT_HOLD") == mav.MAV_RESULT_ACCEPTED
    override(v, c3=1800)
    v.step(1)
    assert v.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_FAILED
    override(v, c3=1500)
    v.step(1)
    assert v.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED
    fly_with(v, 4, c3=1800)
    assert v.pos[2] > 2.0


# -- the mode switch and the radio failsafe ----------------------------------------------
def test_the_flight_mode_channel_switches_modes_by_arducopter_s_bands():
    v = Vehicle("paper-2", params={"FLTMODE6": 5, "FLTMODE1": 2, "FLTMODE3": 4})
    v.guided_takeoff(10.0)
    override(v, c3=1500, c5=1800)                 # position 6: LOITER
    v.step(2)
    assert v.flight.status().nav.mode.value == "LOITER"
    override(v, c3=1500, c5=1400)                 # position 3: GUIDED
    v.step(2)
    assert v.flight.status().nav.mode.value == "GUIDED"
    override(v, c3=1500, c5=1000)                 # position 1: ALT_HOLD
    v.step(2)
    assert v.flight.status().nav.mode.value == "ALT_HOLD"
    v.take("HEARTBEAT")
    fly_with(v, 2, c3=1500, c5=1000)
    hb = v.take("HEARTBEAT")
    assert hb and hb[-1].custom_mode == 2             # ArduCopter's ALT_HOLD number


def test_the_radio_failsafe_returns_home_when_the_pilot_s_input_stops_in_a_pilot_mode():
    v = airborne("LOITER")
    fly_with(v, 2, c2=1300, c3=1500)
    v.texts()
    v.step(int(3.5 / 0.004))                      # no override for RC_OVERRIDE_TIME
    assert v.flight.status().nav.mode.value == "RTL"
    texts = v.texts()
    assert "Radio Failsafe" in texts and "Mode RTL" in texts
    override(v, c3=1500)
    v.step(1)
    assert "Radio Failsafe Cleared" in v.texts()


def test_no_radio_failsafe_with_fs_thr_enable_0_nor_outside_the_pilot_modes():
    v = airborne("LOITER", FS_THR_ENABLE=0)
    fly_with(v, 1, c3=1500)
    v.step(int(3.5 / 0.004))
    assert v.flight.status().nav.mode.value == "LOITER"
    v = airborne("GUIDED")
    fly_with(v, 1, c3=1500)
    v.step(int(3.5 / 0.004))
    assert v.flight.status().nav.mode.value == "GUIDED" and "Radio Failsafe" not in v.texts()


def test_without_a_pilot_loiter_holds_as_before():
    # no overrides ever: the transmitter's low throttle is not a pilot (a mission's LOITER holds)
    s = FlightStack()
    assert not s.radio.pilot.live
    v = Vehicle("paper-2")
    v.guided_takeoff(10.0, settle_s=1.0)
    assert v.set_mode("LOITER") == mav.MAV_RESULT_ACCEPTED
    z0 = v.pos[2]
    v.step(1000)
    assert type(v.flight.status().nav.target).__name__ == "HoldAt" and abs(v.pos[2] - z0) < 0.2


def test_rcmap_moves_the_sticks_and_the_transmitter_s_low_throttle_with_it():
    r = Radio(RadioConfig(rcmap=(1, 3, 2, 4)))       # a mode 1 transmitter: throttle on 2, pitch on 3
    assert r.effective()[:4] == (1500, 1100, 1500, 1500)
    r.override([0, 1500, 1300, 0] + [0] * 14, 1.0)
    p, _ = r.update(1.0)
    assert p.pitch == pytest.approx(0.5) and p.throttle == pytest.approx(0.5) and p.live
    # a shorter RC_OVERRIDE_TIME set meanwhile applies to the overrides held
    r.configure(RadioConfig(rcmap=(1, 3, 2, 4), override_time_s=0.5))
    p, _ = r.update(1.6)
    assert p is not None and not p.live and p.throttle == 0.0
