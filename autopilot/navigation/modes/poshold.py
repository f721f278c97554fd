"""POSHOLD (ArduCopter's ModePosHold, simplified: guidance/pilot.py says how): the
sticks a velocity up to LOIT_SPEED, centred it brakes at once at PHLD_BRAKE_ANGLE and
holds the position; the throttle a climb rate as ALT_HOLD. Entered flying it holds
where it is until the sticks move (as LOITER)."""
from __future__ import annotations

from ...common.messages import PilotVelocity
from .loiter import LoiterMode


class PosHoldMode(LoiterMode):
    target = PilotVelocity(True)
