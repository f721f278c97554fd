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
