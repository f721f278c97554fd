"""LOITER (ArduCopter's ModeLoiter, AC_Loiter) and BRAKE (ModeBrake: stop and hold).

LOITER entered flying holds where the vehicle is (a HoldAt, as before there was a
pilot: the no-path LOITER of navigator.py is the same hold); once a live pilot moves a
stick, or the throttle out of its dead band, the sticks fly it (PilotVelocity,
guidance/pilot.py: velocity up to LOIT_SPEED, braking when centred, then a position
hold; the safety layer limits that velocity as any other). On the ground the motors
idle until the throttle asks to climb."""
from __future__ import annotations

from ...common.messages import HoldAt, PilotVelocity
from ..context import NavContext
from .base import FlightMode, hold_or_idle
from .pilot import PilotMode, pilot_ground_step, sticks_moved


class LoiterMode(PilotMode):
    target = PilotVelocity(False)

    def on_activation(self, ctx: NavContext) -> None:
        hold_or_idle(ctx)

    def on_active(self, ctx: NavContext, done: bool) -> None:
        if isinstance(ctx.target, HoldAt) and not ctx.landed and sticks_moved(ctx):
            ctx.target = self.target
        pilot_ground_step(ctx, self.target, False)


class BrakeMode(FlightMode):
    allows_arming = False
    is_autopilot = False

    def on_activation(self, ctx: NavContext) -> None:
        hold_or_idle(ctx)
