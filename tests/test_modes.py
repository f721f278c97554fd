"""Each flight mode (autopilot/navigation/modes/) stepped on its own: a Navigator fed a
synthetic measurement stream and guidance statuses written by the test (no sockets, no
simulator, no plant). The asserts are the targets each mode sets, its stages in the
navigator's snapshot, and the events it emits."""
import dataclasses
import math

import pytest

from autopilot.common.events import ItemReached, ItemStarted, Landed, ModeChanged, StatusText
from autopilot.common.messages import (FlyLeg, FlyVelocity, GuidanceStatus, HoldAt, LandAt, Measurement, MotorsIdle,
                                       MotorsOff, TakeOff)
from autopilot.common.mission import NAV_LAND, NAV_LOITER_TIME, NAV_TAKEOFF, NAV_WAYPOINT, MissionItem
from autopilot.common.modes import Mode
from autopilot.navigation.context import DR_LAND_FLOOR_M
from autopilot.navigation.modes import MODES, AutoStage, GuidedSubMode, NoSubState, RtlStage
from autopilot.navigation.navigator import NavConfig, Navigator

pytestmark = pytest.mark.fast


class Stream:
    """The navigator and the world the test makes up: where the vehicle is, and what
    guidance reports."""

    def __init__(self, cfg: NavConfig | None = None, mode=Mode.GUIDED):
        self.nav = Navigator(cfg or NavConfig())
        self.t = 0.0
        self.step(0.0, 0.0, 0.0)
        assert self.nav.set_mode(mode)

    def step(self, x, y, z, vx=0.0, vy=0.0, vz=0.0, done=False, end_xy=None, dt=0.004, pos_valid=True):
        """One step at (x, y, z); done: guidance reports the current target completed
        (a leg ending at end_xy, by default its end)."""
        g = GuidanceStatus()
        tgt = self.nav.target
        if done:
            g.done = tgt
            g.end_xy = end_xy or ((tgt.x1_m, tgt.y1_m) if isinstance(tgt, FlyLeg) else None)
        g.z_target_m = z
        self.t += dt
        return self.nav.step(Measurement(self.t, x, y, z, vx, vy, vz, pos_valid=pos_valid), g)

    def events(self):
        ev, self.nav.events[:] = list(self.nav.events), []
        return ev

    def fly_up(self, z=10.0, x=0.0, y=0.0):
        """Armed in GUIDED, taken off to z over (x, y), holding there."""
        nav = self.nav
        assert nav.arm() and nav.takeoff(z)
        assert isinstance(nav.target, TakeOff) and nav.target.z_m == z
        self.step(x, y, z)
        assert same(nav.target, HoldAt(x, y, z)) and not nav.landed
        self.events()

    def sub(self):
        return self.nav.snapshot().sub_state


def same(a, b) -> bool:
    """Targets compare by identity (guidance's `done`): the same kind and values here,
    NaN equal to NaN."""
    def eq(u, v):
        return u == v or (isinstance(u, float) and isinstance(v, float) and math.isnan(u) and math.isnan(v))
    return type(a) is type(b) and all(eq(getattr(a, f.name), getattr(b, f.name)) for f in dataclasses.fields(a))


def texts(events):
    return [e.text for e in events]


def test_the_modes_armable_as_arducopter_and_each_entered_by_its_object():
    armable = {m for m, mode in MODES.items() if mode.allows_arming}
    assert armable == {Mode.STABILIZE, Mode.ALT_HOLD, Mode.AUTO, Mode.GUIDED, Mode.LOITER, Mode.POSHOLD}
    assert {m for m, mode in MODES.items() if not mode.requires_position} == {Mode.STABILIZE, Mode.ALT_HOLD, Mode.LAND}
    assert [m for m, mode in MODES.items() if mode.is_landing] == [Mode.LAND]
    s = Stream(mode=Mode.BRAKE)
    assert not s.nav.arm()
    assert texts(s.events())[-1] == "Arm: Mode not armable"


@pytest.mark.parametrize("mode", [Mode.LOITER, Mode.POSHOLD, Mode.BRAKE, Mode.GUIDED])
def test_a_holding_mode_holds_where_it_is_flying_and_idles_on_the_ground(mode):
    # (STABILIZE held before there was a pilot; it flies the sticks now: tests/test_pilot.py)
    s = Stream()
    assert s.nav.arm()
    s.nav.set_mode(Mode.LOITER if mode is not Mode.LOITER else Mode.STABILIZE)
    s.nav.set_mode(mode)
    assert isinstance(s.nav.target, MotorsIdle)       # armed on the ground: ground idle
    s = Stream()
    s.fly_up(8.0, 3.0, 4.0)
    s.step(3.5, 4.5, 7.5)
    s.nav.set_mode(Mode.LAND)
    assert s.nav.set_mode(mode)
    assert same(s.nav.target, HoldAt(3.5, 4.5, 7.5))
    assert s.events()[-1] == ModeChanged(mode)
    assert s.sub() in (NoSubState.NONE, GuidedSubMode.HOLD)


def test_guided_position_flies_a_leg_from_here_then_holds_at_its_end():
    s = Stream()
    s.fly_up(12.0)
    assert s.nav.guided_position(40.0, 0.0, 12.0)
    assert same(s.nav.target, FlyLeg(0.0, 0.0, 40.0, 0.0, 12.0))
    assert s.sub() is GuidedSubMode.WP
    s.step(20.0, 0.0, 12.0, vx=10.0)
    assert isinstance(s.nav.target, FlyLeg) and s.sub() is GuidedSubMode.WP
    s.step(39.0, 0.5, 12.0, done=True, end_xy=(39.5, 0.25))
    assert same(s.nav.target, HoldAt(39.5, 0.25, 12.0))          # where the leg really ended
    assert s.sub() is GuidedSubMode.HOLD
    # refused outside GUIDED, with the reason
    s.nav.set_mode(Mode.LOITER)
    s.events()
    assert not s.nav.guided_position(0.0, 0.0, 12.0)
    assert texts(s.events()) == ["Guided: only in GUIDED, flying"]


def test_guided_velocity_stops_after_guid_timeout_without_a_new_one():
    s = Stream(NavConfig(guided_timeout_s=0.5))
    s.fly_up(10.0)
    assert s.nav.guided_velocity(2.0, 1.0, 0.0)
    assert same(s.nav.target, FlyVelocity(2.0, 1.0, 0.0, 0.5))      # the floor: 0.5 m above home
    assert s.sub() is GuidedSubMode.VELOCITY
    t0 = s.t
    while isinstance(s.nav.target, FlyVelocity):
        s.step(1.01, 0.51, 10.0, vx=2.0, vy=1.0)
    assert s.t - t0 == pytest.approx(0.5, abs=0.0041)            # GUID_TIMEOUT, to the step
    assert same(s.nav.target, HoldAt(1.01, 0.51, math.nan)) or (
        isinstance(s.nav.target, HoldAt) and s.nav.target.x_m == 1.01 and math.isnan(s.nav.target.z_m))
    assert s.sub() is GuidedSubMode.HOLD


def test_rtl_climbs_where_it_is_returns_loiters_and_lands_at_home_through_its_stages():
    s = Stream(NavConfig(rtl_alt_m=15.0, rtl_loiter_s=1.0))
    s.fly_up(10.0)
    assert s.nav.guided_position(60.0, 0.0, 10.0)
    s.step(60.0, 0.0, 10.0, done=True)
    s.events()
    assert s.nav.set_mode(Mode.RTL)
    assert same(s.nav.target, HoldAt(60.0, 0.0, 15.0))             # climb where RTL began
    assert s.sub() is RtlStage.CLIMB and s.nav.speed_mps == 10.0
    s.step(60.0, 0.0, 13.0, vz=2.0)
    assert s.sub() is RtlStage.CLIMB                            # not up yet
    s.step(60.0, 0.0, 15.0, vx=2.0)
    assert s.sub() is RtlStage.CLIMB                            # up, still moving: not yet
    s.step(60.0, 0.0, 15.0)
    assert s.sub() is RtlStage.RETURN
    assert same(s.nav.target, FlyLeg(60.0, 0.0, 0.0, 0.0, 15.0))    # home, at the return altitude
    s.step(30.0, 0.0, 15.0, vx=-10.0)
    assert s.sub() is RtlStage.RETURN
    s.step(0.2, 0.0, 15.0, done=True, end_xy=(0.0, 0.0))
    assert s.sub() is RtlStage.LOITER and same(s.nav.target, HoldAt(0.0, 0.0, 15.0))
    t_loiter = s.t
    while s.sub() is RtlStage.LOITER:
        s.step(0.0, 0.0, 15.0)
    assert s.t - t_loiter == pytest.approx(1.0, abs=0.005)     # RTL_LOIT_TIME
    assert s.sub() is RtlStage.LAND and same(s.nav.target, LandAt(0.0, 0.0, -0.5))
    z = 15.0
    while z > 0.0:
        z = max(z - 0.04, 0.0)
        s.step(0.0, 0.0, z, vz=-1.0 if z > 0 else 0.0)
    for _ in range(200):
        if not s.nav.armed:
            break
        s.step(0.0, 0.0, 0.0)
    assert not s.nav.armed and s.nav.landed and isinstance(s.nav.target, MotorsOff)
    assert Landed() in s.events()


def test_rtl_with_rtl_alt_final_holds_above_home_instead_of_landing():
    s = Stream(NavConfig(rtl_alt_m=10.0, rtl_loiter_s=0.0, rtl_alt_final_m=3.0))
    s.fly_up(10.0, 0.0, 30.0)
    s.nav.set_mode(Mode.RTL)
    s.step(0.0, 30.0, 10.0)
    assert s.sub() is RtlStage.RETURN
    s.step(0.0, 0.0, 10.0, done=True, end_xy=(0.0, 0.0))
    s.step(0.0, 0.0, 10.0)
    assert s.sub() is RtlStage.FINAL and same(s.nav.target, HoldAt(0.0, 0.0, 3.0))
    s.step(0.0, 0.0, 3.0)
    assert s.nav.armed and same(s.nav.target, HoldAt(0.0, 0.0, 3.0))


def test_land_descends_where_it_holds_and_on_the_dead_reckoned_height_without_a_position():
    s = Stream()
    s.fly_up(8.0, 5.0, 5.0)
    s.step(5.3, 5.2, 8.0)
    assert s.nav.set_mode(Mode.LAND)
    assert same(s.nav.target, LandAt(5.0, 5.0, -0.5))                # where it was holding
    s = Stream()
    s.fly_up(8.0)
    s.step(1.0, 2.0, 8.0, pos_valid=False)
    s.nav.set_mode(Mode.LOITER)
    s.nav.target = FlyVelocity(0.0, 0.0, 0.0, 0.5)                # not holding
    assert s.nav.set_mode(Mode.LAND)                             # LAND needs no position
    assert same(s.nav.target, LandAt(1.0, 2.0, DR_LAND_FLOOR_M))
    assert s.nav.ctx.dr_landed_z == pytest.approx(-1.5)          # 1.5 m below home counts as landed


def test_auto_flies_its_items_through_their_stages_and_stops_when_left():
    s = Stream(mode=Mode.LOITER)
    s.nav.set_mission([MissionItem(NAV_TAKEOFF, alt=10.0), MissionItem(NAV_WAYPOINT, 30.0, 0.0, 10.0),
                       MissionItem(NAV_LOITER_TIME, 30.0, 30.0, 10.0, param1=2.0), MissionItem(NAV_LAND, 30.0, 30.0)])
    assert s.nav.set_mode(Mode.AUTO) and s.nav.arm()
    ev = s.events()
    assert ItemStarted(0) in ev and isinstance(s.nav.target, TakeOff) and s.nav.target.z_m == 10.0
    s.step(0.0, 0.0, 9.6)
    assert s.sub() is AutoStage.LEG and s.nav.snapshot().mission_index == 1
    assert isinstance(s.nav.target, FlyLeg) and (s.nav.target.x1_m, s.nav.target.y1_m) == (30.0, 0.0)
    assert ItemReached(0) in s.events()
    s.step(30.0, 0.0, 10.0, done=True)
    assert s.sub() is AutoStage.APPROACH and s.nav.snapshot().mission_index == 2
    s.step(30.0, 30.0, 10.0, done=True)
    assert s.sub() is AutoStage.WAIT and same(s.nav.target, HoldAt(30.0, 30.0, 10.0))
    t_wait = s.t
    while s.nav.snapshot().mission_index == 2:
        s.step(30.0, 30.0, 10.0)
    assert s.t - t_wait == pytest.approx(2.0, abs=0.005)       # LOITER_TIME param1
    assert s.sub() is AutoStage.DESCEND and same(s.nav.target, LandAt(30.0, 30.0, -0.5))   # there already
    assert "Mission: 4 Land" in texts(s.events())
    # leaving AUTO stops the mission where it is; coming back resumes the item
    s.nav.set_mode(Mode.LOITER)
    assert not s.nav.seq.active
    s.step(30.0, 30.0, 9.0, vz=-0.5)
    assert s.sub() is NoSubState.NONE and same(s.nav.target, HoldAt(30.0, 30.0, 10.0))   # where it was
    s.nav.set_mode(Mode.AUTO)
    s.step(30.0, 30.0, 9.0)
    assert s.nav.seq.active and s.nav.snapshot().mission_index == 3 and s.sub() is AutoStage.DESCEND


def test_the_snapshot_is_one_frozen_object_per_step():
    s = Stream()
    s.fly_up(10.0)
    a = s.nav.snapshot()
    assert s.nav.snapshot() is a
    with pytest.raises(AttributeError):
        a.mode = Mode.RTL
    s.nav.set_mode(Mode.LOITER)
    assert s.nav.snapshot() is a and a.mode is Mode.GUIDED      # a command shows at the next step
    s.nav.set_mode(Mode.GUIDED)
    s.step(0.0, 0.0, 10.0)
    b = s.nav.snapshot()
    assert b is not a and b.t_s > a.t_s
    assert (b.mode, b.armed, b.landed, b.home, b.target) == (Mode.GUIDED, True, False, (0.0, 0.0, 0.0),
                                                              s.nav.target)
    assert same(b.target, HoldAt(0.0, 0.0, 10.0))
    assert b.leg is None and not b.failsafe_gcs and b.failsafe_battery == 0


def test_a_touchdown_in_guided_idles_the_motors_and_tells_why():
    s = Stream()
    s.fly_up(5.0)
    assert s.nav.guided_position(20.0, 0.0, 5.0)
    for _ in range(300):
        s.step(1.0, 0.0, 0.1)           # the leg's setpoint on the ground (z_target 0.1)
        if s.nav.landed:
            break
    assert s.nav.landed and isinstance(s.nav.target, MotorsIdle)
    ev = s.events()
    assert Landed() in ev and StatusText("Touched down in GUIDED: motors idle, disarming in 10 s",
                                         ev[-1].level) == ev[-1]
