"""The flight modes as objects (docs/architecture.md, navigation): one file per mode,
each a FlightMode (base.py) with PX4's on_activation / on_active / on_inactive and
ArduCopter's mode properties; MODES maps each Mode to its object. Every mode may be
entered from every other, except that a mode needing a position estimate is refused
without one (navigator.py).

A new mode: its Mode in autopilot/common/modes.py, its custom_mode number in
autopilot/mavlink/modes.py, a FlightMode subclass in a file here, and a row below."""
from __future__ import annotations

from ...common.modes import Mode
from .auto import AutoMode, AutoStage
from .base import FlightMode, NoSubState
from .guided import GuidedMode, GuidedSubMode
from .land import LandMode
from .althold import AltHoldMode
from .loiter import BrakeMode, LoiterMode
from .poshold import PosHoldMode
from .rtl import RtlMode, RtlStage
from .stabilize import StabilizeMode

MODES: dict[Mode, FlightMode] = {
    Mode.STABILIZE: StabilizeMode(),     # the pilot modes: modes/pilot.py
    Mode.ALT_HOLD: AltHoldMode(),
    Mode.AUTO: AutoMode(),               # armable, as AUTO_OPTIONS "allow arming"
    Mode.GUIDED: GuidedMode(),
    Mode.LOITER: LoiterMode(),
    Mode.RTL: RtlMode(),
    Mode.LAND: LandMode(),
    Mode.POSHOLD: PosHoldMode(),
    Mode.BRAKE: BrakeMode(),
}

__all__ = ["MODES", "AltHoldMode", "PosHoldMode",
           "AutoMode", "AutoStage", "BrakeMode", "FlightMode", "GuidedMode", "GuidedSubMode", "LandMode",
           "LoiterMode", "NoSubState", "RtlMode", "RtlStage", "StabilizeMode"]
