"""ALT_HOLD (ArduCopter's ModeAltHold): the lean angles as STABILIZE, the throttle a
climb rate around THR_DZ of mid stick (PILOT_SPEED_UP / _DN), the height held with the
throttle centred; no position needed. Arming wants the throttle below the dead band's
top."""
from __future__ import annotations

from ...common.messages import PilotAngle
from .pilot import PilotMode


class AltHoldMode(PilotMode):
    requires_position = False
    target = PilotAngle(False)
