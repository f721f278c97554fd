"""Mission items as the flight stack sees them: ENU metres from home, no MAVLink.

The core numbers items 0..n-1; the conversion from and to MAVLink items (frames,
lat/lon, item 0 = home, seq = index + 1, DO_JUMP targets) lives in one place,
autopilot/mavlink/items.py. Commands keep their MAV_CMD numbers: they name the
behaviour (docs/contract.md §4.5). A mission may hold any MAVLink mission command; the
sequencer (autopilot/navigation/sequencer.py) flies the ones it knows and skips the
others with a STATUSTEXT, as ArduCopter does.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

NAV_WAYPOINT = 16
NAV_LOITER_UNLIM = 17
NAV_LOITER_TURNS = 18
NAV_LOITER_TIME = 19
NAV_RETURN_TO_LAUNCH = 20
NAV_LAND = 21
NAV_TAKEOFF = 22
NAV_ARC_WAYPOINT = 36        # ArduCopter 4.7: an arc from the previous point to this one
NAV_SPLINE_WAYPOINT = 82
NAV_DELAY = 93
NAV_LAST = 95                 # MAV_CMD_NAV_LAST: ids up to it are NAV commands (AP_Mission)
CONDITION_DELAY = 112
CONDITION_DISTANCE = 114
CONDITION_YAW = 115
CONDITION_LAST = 159
DO_JUMP = 177
DO_CHANGE_SPEED = 178
DO_SET_HOME = 179
DO_LAND_START = 189
DO_SET_ROI_LOCATION = 195
DO_SET_ROI_NONE = 197
DO_SET_ROI = 201
DO_FENCE_ENABLE = 207

# what the sequencer flies; every other command is stored, served back and skipped
NAV_COMMANDS = {NAV_WAYPOINT, NAV_LOITER_TIME, NAV_RETURN_TO_LAUNCH, NAV_LAND, NAV_TAKEOFF,
                NAV_LOITER_UNLIM, NAV_LOITER_TURNS, NAV_DELAY, NAV_SPLINE_WAYPOINT, NAV_ARC_WAYPOINT}
# the NAV commands flown as one leg to a point, joined without a stop (a waypoint's corner)
PATH_COMMANDS = (NAV_WAYPOINT, NAV_SPLINE_WAYPOINT, NAV_ARC_WAYPOINT)
SUPPORTED_COMMANDS = NAV_COMMANDS | {DO_CHANGE_SPEED, DO_JUMP, DO_SET_HOME, DO_LAND_START,
                                     DO_SET_ROI_LOCATION, DO_SET_ROI_NONE, DO_SET_ROI, DO_FENCE_ENABLE,
                                     CONDITION_DELAY, CONDITION_DISTANCE, CONDITION_YAW}

# short names in ArduPilot's "Mission: N <type>" STATUSTEXT (AP_Mission::Mission_Command::type)
COMMAND_NAMES = {
    NAV_WAYPOINT: "WP", NAV_LOITER_UNLIM: "LoitUnlim", NAV_LOITER_TURNS: "LoitTurns",
    NAV_LOITER_TIME: "LoitTime", NAV_RETURN_TO_LAUNCH: "RTL", NAV_LAND: "Land",
    NAV_TAKEOFF: "Takeoff", NAV_SPLINE_WAYPOINT: "SplineWP", NAV_ARC_WAYPOINT: "ArcWP", NAV_DELAY: "Delay",
    CONDITION_DELAY: "CondDelay", CONDITION_DISTANCE: "CondDist", CONDITION_YAW: "CondYaw",
    DO_JUMP: "Jump", DO_CHANGE_SPEED: "ChangeSpeed", DO_SET_HOME: "SetHome",
    DO_LAND_START: "LandStart", DO_SET_ROI_LOCATION: "SetROI", DO_SET_ROI_NONE: "ROINone",
    DO_SET_ROI: "SetROI", DO_FENCE_ENABLE: "FenceEnable",
}


def is_nav_command(command: int) -> bool:
    """AP_Mission's rule: ids up to MAV_CMD_NAV_LAST are navigation commands (they stay
    current until verified); the others are DO / CONDITION commands."""
    return 0 <= command <= NAV_LAST


def is_condition_command(command: int) -> bool:
    return NAV_LAST < command <= CONDITION_LAST


def yaw_is_relative(param4: float) -> bool:
    """CONDITION_YAW's param4 as ArduPilot reads it: AP_Mission stores it as an unsigned
    byte, so any value that truncates to non-zero (3, 1.5, -1) means relative, 0 or
    0.5 (and NaN, "not given") absolute (docs/contract.md §4.5)."""
    return math.isfinite(param4) and abs(param4) >= 1.0


def command_name(command: int) -> str:
    return COMMAND_NAMES.get(command, f"cmd {command}")


@dataclass(frozen=True)
class MissionItem:
    command: int
    x: float = math.nan      # ENU east from home (m); NaN = "here"
    y: float = math.nan      # ENU north from home (m)
    alt: float = math.nan    # above home (m); NaN = keep
    param1: float = math.nan
    param2: float = math.nan
    param3: float = math.nan
    param4: float = math.nan

    @property
    def has_position(self) -> bool:
        return not (math.isnan(self.x) or math.isnan(self.y))


@dataclass(frozen=True)
class RallyPoint:
    """A rally point (MAV_MISSION_TYPE_RALLY): where RTL may return instead of home.
    ENU metres from the origin, alt above home (m)."""
    x: float
    y: float
    alt: float
