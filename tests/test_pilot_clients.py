"""A pilot over loopback (issue 17): uqh-autopilot and uqh-sitl as processes in real
time, a pymavlink client sending RC_CHANNELS_OVERRIDE (as MAVProxy's `rc`) and
MANUAL_CONTROL at 10 Hz (as QGroundControl's virtual joystick)."""
from __future__ import annotations

import math
import time

import pytest

from sitl import Sitl, arm_and_take_off, command, connect, recv

pytestmark = pytest.mark.process


def _rc(c, timeout=5.0, cond=None):
    c.mav.command_long_send(1, 1, 512, 0, 65, 0, 0, 0, 0, 0, 0)      # REQUEST_MESSAGE RC_CHANNELS
    return recv(c, "RC_CHANNELS", timeout, cond)


def _override(c, **ch):
    vals = [0] * 18
    for k, x in ch.items():
        vals[int(k[1:]) - 1] = x
    c.mav.rc_channels_override_send(1, 1, *vals)


def _latest(c, mtype):
    """The newest message of mtype: everything waiting is read first (a client that
    slept has seconds of telemetry queued)."""
    last = None
    while True:
        m = c.recv_match(blocking=False)
        if m is None:
            break
        if m.get_type() == mtype:
            last = m
    return last or recv(c, mtype, 5.0)


def _local(c):
    return _latest(c, "LOCAL_POSITION_NED")


def test_overrides_echo_stabilize_refuses_throttle_high_and_manual_control_flies_loiter(tmp_path):
    with Sitl(tmp_path, scenario="paper-2", speed="1") as s:
        c = connect(s.gcs_ports[0], timeout=30.0)
        # RC_CHANNELS_OVERRIDE comes back in RC_CHANNELS
        rc = _rc(c)
        assert rc is not None and rc.chancount == 18 and rc.chan3_raw == 1100
        _override(c, c1=1600, c3=1700)
        rc = _rc(c, cond=lambda m: m.chan1_raw == 1600)
        assert rc is not None and rc.chan3_raw == 1700 and rc.chan2_raw == 1500
        # STABILIZE refuses to arm with the throttle up, with ArduCopter's words
        assert command(c, 176, 1, 0) == 0                             # DO_SET_MODE STABILIZE
        end = time.monotonic() + 10
        res = None
        while time.monotonic() < end:                                 # (the simulator's first fix)
            res = command(c, 400, 1)
            txt = recv(c, "STATUSTEXT", 1.0, lambda m: "Throttle" in m.text)
            if txt is not None:
                break
        assert res != 0 and txt is not None and txt.text == "Arm: Throttle too high"
        _override(c, c1=0, c3=0)                                      # released: the transmitter's
        assert _rc(c, cond=lambda m: m.chan3_raw == 1100) is not None
        # take off in GUIDED, then LOITER with QGC's joystick at 10 Hz: half forward
        arm_and_take_off(c, 8.0)
        assert command(c, 176, 1, 5) == 0                             # LOITER
        p0 = _local(c)
        heading = _latest(c, "ATTITUDE").yaw                        # NED, clockwise from North
        end = time.monotonic() + 5.0
        while time.monotonic() < end:
            c.mav.manual_control_send(1, 500, 0, 500, 0, 0)           # x half forward, z centred
            time.sleep(0.1)
        p1 = _local(c)
        dn, de = p1.x - p0.x, p1.y - p0.y
        fwd = dn * math.cos(heading) + de * math.sin(heading)
        assert fwd > 8.0, (fwd, dn, de)
        assert abs(p1.z - p0.z) < 0.5                                 # the height held (NED z)
        # centred: it brakes and stops
        end = time.monotonic() + 10.0
        while time.monotonic() < end:
            c.mav.manual_control_send(1, 0, 0, 500, 0, 0)
            time.sleep(0.1)
        p2 = _local(c)
        assert math.hypot(p2.vx, p2.vy) < 0.3
        assert _latest(c, "HEARTBEAT").custom_mode == 5


def test_mavsdk_manual_control_flies_poshold(tmp_path):
    """MAVSDK's ManualControl (a scripting client, system 245): with SYSID_MYGCS 245, as
    on ArduCopter, start_position_control sets POSHOLD and half forward for 5 s moves it."""
    from mavsdk import ComponentType, Configuration, Mavsdk, log_subscribe
    from mavsdk.plugins.action import Action
    from mavsdk.plugins.manual_control import ManualControl
    from mavsdk.plugins.telemetry import Telemetry

    from sitl import free_port
    log_subscribe(lambda *a: True)
    port = free_port()
    params = tmp_path / "mygcs.yaml"
    params.write_text("SYSID_MYGCS: 245\n")          # sticks are taken from SYSID_MYGCS only
    with Sitl(tmp_path, scenario="paper-2", speed="1", gcs_ports=[port], extra_ap=["--params", str(params)]):
        m = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        try:
            m.add_any_connection(f"udpin://127.0.0.1:{port}")
            system = m.first_autopilot(20.0)
            assert system is not None, "MAVSDK found no autopilot"
            action, tel, mc = Action(system), Telemetry(system), ManualControl(system)
            action.set_takeoff_altitude(8.0)
            end = time.monotonic() + 15
            while True:                                   # (the simulator's first fix)
                try:
                    action.arm()
                    break
                except Exception:
                    assert time.monotonic() < end, "arming refused for 15 s"
                    time.sleep(0.5)
            action.takeoff()
            end = time.monotonic() + 30
            while tel.position_velocity_ned().position.down_m > -7.5:
                assert time.monotonic() < end, "no climb to 8 m"
                time.sleep(0.2)
            for _ in range(10):
                mc.set_manual_control_input(0.0, 0.0, 0.5, 0.0)
                time.sleep(0.1)
            mc.start_position_control()
            p0 = tel.position_velocity_ned().position
            end = time.monotonic() + 5.0
            while time.monotonic() < end:
                mc.set_manual_control_input(0.5, 0.0, 0.5, 0.0)   # x half forward, z centred
                time.sleep(0.1)
            p1 = tel.position_velocity_ned().position
            assert tel.flight_mode().name == "POSCTL"          # MAVSDK's name of POSHOLD
            assert math.hypot(p1.north_m - p0.north_m, p1.east_m - p0.east_m) > 8.0
            assert abs(p1.down_m - p0.down_m) < 0.5
        finally:
            m.destroy()
