"""The base of the pilot modes (STABILIZE, ALT_HOLD, LOITER, POSHOLD): the sticks fly
the vehicle through a pilot target (common.messages.PilotAngle / PilotVelocity, flown
by guidance/pilot.py). Here what ArduCopter's modes do around it: the motors idle on
the ground until the throttle asks to climb, the vehicle is airborne once it rises,
landed again when it settles on the ground with the throttle asking down (the motors
back to idle: auto-disarm after DISARM_DELAY), and arming refused with the throttle
high ("Arm: Throttle too high", AP_Arming_Copter's throttle check)."""
from __future__ import annotations

from ...common.messages import MotorsIdle, PilotAngle, PilotVelocity
from ...guidance.pilot import STICK_CENTRED, climb_rate_mps
from ..context import NavContext
from ..arming import ARMING_CHECK_RC, check_enabled
from .base import IDLE, FlightMode

LIFTED_M = 0.5           # this far above home the vehicle is flying (landed False)
ON_GROUND_M = 0.3        # below this a throttle back at its bottom idles the motors
PILOT_TARGETS = (PilotAngle, PilotVelocity)


def wants_climb(ctx: NavContext, manual_throttle: bool) -> bool:
    """The throttle asks to leave the ground: any throttle in STABILIZE, above the dead
    band where it is a climb rate."""
    p = ctx.pilot
    return p.throttle > 0.0 if manual_throttle else climb_rate_mps(p.throttle, ctx.pilot_cfg) > 0.0


def wants_down(ctx: NavContext, manual_throttle: bool) -> bool:
    p = ctx.pilot
    return p.throttle <= 0.05 if manual_throttle else climb_rate_mps(p.throttle, ctx.pilot_cfg) < 0.0


def sticks_moved(ctx: NavContext) -> bool:
    """A live pilot off centre (or the throttle out of its dead band)."""
    p = ctx.pilot
    return p.live and (abs(p.roll) >= STICK_CENTRED or abs(p.pitch) >= STICK_CENTRED or
                       abs(p.yaw) >= STICK_CENTRED or climb_rate_mps(p.throttle, ctx.pilot_cfg) != 0.0)


class PilotMode(FlightMode):
    is_autopilot = False
    manual_throttle = False          # Mode::has_manual_throttle (STABILIZE)
    target = PilotAngle(False)       # the pilot target this mode flies

    def on_activation(self, ctx: NavContext) -> None:
        ctx.target = IDLE if ctx.landed else self.target

    def on_active(self, ctx: NavContext, done: bool) -> None:
        pilot_ground_step(ctx, self.target, self.manual_throttle)

    def arm_check(self, ctx: NavContext) -> str | None:
        if check_enabled(ctx.cfg.arming_checks, ARMING_CHECK_RC) and wants_climb(ctx, self.manual_throttle):
            return "Arm: Throttle too high"
        return None


def pilot_ground_step(ctx: NavContext, target, manual_throttle: bool) -> None:
    """Take-off and landing under a pilot target (only while it, or the ground idle, is
    flown)."""
    tgt = ctx.target
    m = ctx.m
    h = m.z - ctx.home[2]
    if ctx.landed:
        if isinstance(tgt, MotorsIdle):
            if wants_climb(ctx, manual_throttle):
                ctx.target = target
                ctx.land.reset()
        elif isinstance(tgt, PILOT_TARGETS):
            if h > LIFTED_M:
                ctx.set_landed(False)
            elif h < ON_GROUND_M and not wants_climb(ctx, manual_throttle):
                ctx.target = IDLE
        return
    if not isinstance(tgt, PILOT_TARGETS):
        return
    if wants_down(ctx, manual_throttle):
        if ctx.land.update(m):
            ctx.set_landed(True)
            ctx.target = IDLE
    else:
        ctx.land.reset()
