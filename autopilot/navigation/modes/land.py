"""LAND (ArduCopter's ModeLand): descend where it is (where it was holding, when
holding) and disarm on touch-down; without a position, on the dead-reckoned height."""
from __future__ import annotations

from ...common.messages import HoldAt
from ..context import DR_LAND_FLOOR_M, NavContext
from .base import IDLE, FlightMode


class LandMode(FlightMode):
    allows_arming = False
    requires_position = False
    is_landing = True

    def on_activation(self, ctx: NavContext) -> None:
        tgt = ctx.target
        m = ctx.m
        floor = -0.5 if m.pos_valid else DR_LAND_FLOOR_M
        if ctx.landed:
            ctx.target = IDLE
            return
        if isinstance(tgt, HoldAt):
            ctx.land_at(tgt.x_m, tgt.y_m, floor)
        else:
            ctx.land_at(m.x, m.y, floor)
