"""ArduCopter's custom_mode numbers (docs/contract.md §4.1): the only place where a
Mode meets its number on the wire."""
from __future__ import annotations

from ..common.modes import Mode

CUSTOM_MODE = {Mode.STABILIZE: 0, Mode.ALT_HOLD: 2, Mode.AUTO: 3, Mode.GUIDED: 4, Mode.LOITER: 5, Mode.RTL: 6,
               Mode.LAND: 9,
               Mode.POSHOLD: 16, Mode.BRAKE: 17}
MODE_OF = {v: k for k, v in CUSTOM_MODE.items()}
MODE_NAMES = {v: k.value for k, v in CUSTOM_MODE.items()}      # number -> "AUTO"
MODE_NUMBERS = {k.value: v for k, v in CUSTOM_MODE.items()}    # "AUTO" -> number
