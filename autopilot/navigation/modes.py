"""The flight modes as a table: for each mode, whether arming is allowed in it, what
entering it does (a method name of the Navigator), and the properties ArduCopter's
failsafes ask of a mode (docs/contract.md §4.1). Every mode may be entered from every
other, except that a mode needing a position estimate is refused without one.

A new mode: a row here, its Mode in autopilot/common/modes.py, its custom_mode number
in autopilot/mavlink/modes.py, and the entry method in navigator.py."""
from __future__ import annotations

from dataclasses import dataclass

from ..common.modes import Mode


@dataclass(frozen=True)
class ModeRule:
    arming: bool                  # may the vehicle be armed in this mode (ArduCopter's rules)
    entry: str                    # Navigator method run on entering the mode while flying
    requires_position: bool = True    # Mode::requires_GPS (uqh has no pilot: its STABILIZE holds a position)
    autopilot: bool = True        # Mode::is_autopilot (FS_OPTIONS "continue in pilot controlled modes")
    landing: bool = False         # Mode::is_landing (FS_OPTIONS "continue if landing")
    crash_check: bool = True      # Mode::crash_check_enabled (ArduCopter: off in ACRO, FLIP, THROW; uqh has none)


MODES = {
    Mode.STABILIZE: ModeRule(arming=True, entry="_enter_hold", autopilot=False),  # no pilot here: holds
    Mode.AUTO: ModeRule(arming=True, entry="_enter_auto"),        # as AUTO_OPTIONS "allow arming"
    Mode.GUIDED: ModeRule(arming=True, entry="_enter_hold"),
    Mode.LOITER: ModeRule(arming=True, entry="_enter_hold", autopilot=False),
    Mode.RTL: ModeRule(arming=False, entry="_enter_rtl"),
    Mode.LAND: ModeRule(arming=False, entry="_enter_land", requires_position=False, landing=True),
    Mode.BRAKE: ModeRule(arming=False, entry="_enter_brake", autopilot=False),
}
