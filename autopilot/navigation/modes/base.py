"""The base of the flight modes: shaped like PX4's NavigatorMode (on_activation when
entered, on_active every step, on_inactive when left) with ArduCopter's Mode
properties (allows_arming, requires_GPS, is_autopilot, is_landing,
crash_check_enabled) as class attributes. A mode keeps no state of its own: what it
changes is in the NavContext (context.py) it is given, so one instance serves every
navigator."""
from __future__ import annotations

import enum

from ...common.messages import FlyLeg, MotorsIdle, TakeOff
from ..context import After, NavContext


IDLE = MotorsIdle()


class NoSubState(enum.Enum):
    """A mode without stages."""
    NONE = "none"


class FlightMode:
    allows_arming = True        # may the vehicle be armed in this mode (ArduCopter's rules)
    requires_position = True    # Mode::requires_GPS
    is_autopilot = True         # Mode::is_autopilot (FS_OPTIONS "continue in pilot controlled modes")
    is_landing = False          # Mode::is_landing (FS_OPTIONS "continue if landing")
    crash_check_enabled = True  # Mode::crash_check_enabled (ArduCopter: off in ACRO, FLIP, THROW; uqh has none)

    def on_activation(self, ctx: NavContext) -> None:
        """Entered while armed (ArduCopter's Mode::init): set the first target."""

    def on_active(self, ctx: NavContext, done: bool) -> None:
        """Every armed step after the target's supervision; done: the current target
        completed on this step. By default a command's target is followed by what it
        asked for (a hold, or a landing) once done."""
        tgt = ctx.target
        if done and isinstance(tgt, (FlyLeg, TakeOff)):
            if ctx.after is After.LAND:
                ctx.land_at(*ctx.leg_end) if isinstance(tgt, FlyLeg) else ctx.land_at(ctx.m.x, ctx.m.y)
            else:
                hold_after(ctx, tgt)

    def arm_check(self, ctx: NavContext) -> str | None:
        """The mode's own reason to refuse arming (None: none): the pilot modes' throttle."""
        return None

    def on_inactive(self, ctx: NavContext) -> None:
        """Left for another mode (ArduCopter's Mode::exit)."""

    def sub_state(self, ctx: NavContext) -> enum.Enum:
        return NoSubState.NONE


def hold_after(ctx: NavContext, tgt) -> None:
    if isinstance(tgt, FlyLeg):
        ctx.hold_at(ctx.leg_end[0], ctx.leg_end[1], ctx.cruise_alt_m)
    elif isinstance(tgt, TakeOff):
        # hold at the take-off's target height, not where the climb's setpoint was
        ctx.hold_at(ctx.m.x, ctx.m.y, tgt.z_m)


def hold_or_idle(ctx: NavContext) -> None:
    """Hold where it is, or the motors to ground idle when on the ground."""
    if ctx.landed:
        ctx.target = IDLE
        return
    m = ctx.m
    ctx.hold_at(m.x, m.y, m.z)

