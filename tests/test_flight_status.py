"""The flight stack's published status (autopilot/flight.py FlightStatus) and its command
interface (NavCommands), as the endpoint uses them (fast tier)."""
import dataclasses

import pytest

from autopilot.common.messages import Measurement
from autopilot.common.modes import Mode
from autopilot.flight import NAV_COMMANDS, FlightStack, NavCommands
from autopilot.params import Params


def test_one_frozen_status_per_step_and_a_command_shows_in_the_next_read():
    fs = FlightStack(Params())
    s0 = fs.status()
    assert fs.status() is s0                       # built once, kept until a step or a command
    with pytest.raises(dataclasses.FrozenInstanceError):
        s0.pwm = (1.0, 1.0, 1.0, 1.0)
    assert s0.nav.mode is Mode.STABILIZE and not s0.armed and s0.meas is None and not s0.avoiding
    assert fs.commands.set_speed(3.0) is True
    s1 = fs.status()
    assert s1 is not s0 and s1.nav.speed_mps == 3.0 and s0.nav.speed_mps != 3.0
    fs.step(Measurement(0.004))
    s2 = fs.status()
    assert s2 is not s1 and s2.meas is not None and s2.meas.t == 0.004 and s2.nav.t_s == 0.004
    # guidance's and control's statuses are copies: the next step leaves this one alone
    assert s2.guidance is not fs.guidance.status and s2.control is not fs.control.status
    leg_before = s2.guidance.z_target_m
    fs.step(Measurement(0.008, z=5.0))
    assert s2.guidance.z_target_m == leg_before and s2.meas.t == 0.004


def test_the_command_interface_has_the_navigators_commands_and_nothing_else():
    fs = FlightStack(Params())
    public = {n for n in dir(NavCommands) if not n.startswith("_")}
    assert public == set(NAV_COMMANDS) | {"reset_jumps"}
    for name in NAV_COMMANDS:
        assert callable(getattr(fs.nav, name)), name
    with pytest.raises(AttributeError):
        fs.commands.nav                             # noqa: B018 (no way through to the navigator)
    assert fs.commands.set_speed(-1.0) is False     # the navigator's answer, unchanged


def test_a_speed_above_what_is_flown_is_accepted_clamped_and_said():
    fs = FlightStack(Params())
    fs.take_events()
    assert fs.commands.set_speed(1e9) is True           # ArduCopter accepts it too
    assert fs.status().nav.speed_mps == 20.0
    texts = [e.text for e in fs.take_events() if hasattr(e, "text")]
    assert texts == ["Change speed: 1e+09 m/s is above the 20 m/s flown; flying 20 m/s"]
    assert fs.commands.set_speed(12.0) is True and fs.status().nav.speed_mps == 12.0
    assert not [e for e in fs.take_events() if hasattr(e, "text")]
