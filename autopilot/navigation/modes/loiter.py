"""The holding modes: LOITER, STABILIZE (uqh has no pilot: it holds a position) and
BRAKE (ArduCopter's ModeBrake stops and holds). Entered flying, they hold where the
vehicle is; on the ground, the motors idle."""
from __future__ import annotations

from ..context import NavContext
from .base import FlightMode, hold_or_idle


class LoiterMode(FlightMode):
    is_autopilot = False

    def on_activation(self, ctx: NavContext) -> None:
        hold_or_idle(ctx)


class StabilizeMode(LoiterMode):
    pass


class BrakeMode(LoiterMode):
    allows_arming = False
