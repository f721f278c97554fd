"""Mission items as the flight stack sees them: ENU metres from home, no MAVLink.

Conversion from and to MAVLink items (frames, lat/lon, item 0 = home) lives in one
place, the MAVLink layer; scenario files convert here through `scenario_mission`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

NAV_WAYPOINT = 16
NAV_LOITER_TIME = 19
NAV_RETURN_TO_LAUNCH = 20
NAV_LAND = 21
NAV_TAKEOFF = 22
DO_CHANGE_SPEED = 178

NAV_COMMANDS = {NAV_WAYPOINT, NAV_LOITER_TIME, NAV_RETURN_TO_LAUNCH, NAV_LAND, NAV_TAKEOFF}
SUPPORTED_COMMANDS = NAV_COMMANDS | {DO_CHANGE_SPEED}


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


def scenario_mission(path, altitude_m: float, speed_mps: float | None = None):
    """Take off to altitude, follow the path waypoints, land at the last one."""
    items = [MissionItem(NAV_TAKEOFF, alt=altitude_m)]
    if speed_mps is not None:
        items.append(MissionItem(DO_CHANGE_SPEED, param1=1.0, param2=speed_mps))
    for x, y in path:
        items.append(MissionItem(NAV_WAYPOINT, float(x), float(y), altitude_m))
    lx, ly = path[-1]
    items.append(MissionItem(NAV_LAND, float(lx), float(ly), 0.0))
    return items
