"""Flight modes, as the core knows them. Their ArduCopter custom_mode numbers are a
wire matter: autopilot/mavlink/modes.py."""
from __future__ import annotations

import enum


class Mode(enum.Enum):
    STABILIZE = "STABILIZE"
    ALT_HOLD = "ALT_HOLD"
    POSHOLD = "POSHOLD"
    AUTO = "AUTO"
    GUIDED = "GUIDED"
    LOITER = "LOITER"
    RTL = "RTL"
    LAND = "LAND"
    BRAKE = "BRAKE"


class LandedState(enum.Enum):
    ON_GROUND = "on ground"
    TAKEOFF = "takeoff"
    IN_AIR = "in air"
    LANDING = "landing"
