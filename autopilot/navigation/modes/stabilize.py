"""STABILIZE (ArduCopter's ModeStabilize): the sticks' lean angles up to ANGLE_MAX, the
throttle stick straight to the motors (mid stick hovers), the yaw stick a turn rate;
no position needed. Arming wants the throttle at its bottom."""
from __future__ import annotations

from ...common.messages import PilotAngle
from .pilot import PilotMode


class StabilizeMode(PilotMode):
    requires_position = False
    manual_throttle = True
    target = PilotAngle(True)
