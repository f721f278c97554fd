"""Persistence in the storage folder (docs/contract.md §4.7; `--storage DIR`, by default
./uqh-storage-PORT): mission, fence, rally, parameters and the signing key, one JSON
file each, written atomically.

What is loaded is checked: a file that is not JSON, or that its owner's check refuses,
is moved aside (`NAME.bad-N`, kept for inspection) and the vehicle boots with the
default for it and with every other file; the reason goes to the ground stations as a
STATUSTEXT (the owner emits it).
"""
from __future__ import annotations

import json
import math
import os
from pathlib import Path


class Storage:
    def __init__(self, folder: str | os.PathLike | None, lazy: bool = False):
        """lazy: make the folder at the first save (the default folder: a run that
        changes nothing, or stops on bad input, leaves none behind)."""
        self.dir = Path(folder) if folder else None
        if self.dir and (not lazy or self.dir.exists()):
            self.dir.mkdir(parents=True, exist_ok=True)   # a bad path is told at start
        self.quarantined: list[tuple[str, str]] = []     # (file, reason)

    def load(self, name: str, default):
        if not self.dir or not (self.dir / name).exists():
            return default
        try:
            return json.loads((self.dir / name).read_text())
        except (OSError, ValueError):
            return default

    def load_checked(self, name: str, default, check=None):
        """-> (data, problem): problem None when the file is absent or good; else the
        reason, the file moved aside and data the default. check(data) returns None or
        a reason (it may raise ValueError/TypeError/KeyError, also a reason)."""
        if not self.dir or not (self.dir / name).exists():
            return default, None
        try:
            data = json.loads((self.dir / name).read_text(), parse_constant=_constant)
        except (OSError, UnicodeDecodeError) as e:
            problem = f"unreadable ({e.__class__.__name__})"
        except ValueError as e:
            problem = f"not valid JSON ({str(e).split(':')[0]})"
        else:
            try:
                problem = check(data) if check else None
            except (ValueError, TypeError, KeyError, AttributeError, OverflowError) as e:
                problem = f"invalid ({e})"
            if problem is None:
                return data, None
        self.quarantine(name, problem)
        return default, problem

    def quarantine(self, name: str, reason: str) -> Path | None:
        """Move a stored file aside (NAME.bad-N) -> its new path."""
        if not self.dir or not (self.dir / name).exists():
            return None
        n = 1
        while (self.dir / f"{name}.bad-{n}").exists():
            n += 1
        dest = self.dir / f"{name}.bad-{n}"
        try:
            os.replace(self.dir / name, dest)
        except OSError:
            return None
        self.quarantined.append((name, reason))
        return dest

    def wipe(self) -> list[str]:
        """Delete the stored files (NAME.json; files moved aside are kept) -> their names."""
        if not self.dir or not self.dir.is_dir():
            return []
        gone = sorted(p.name for p in self.dir.glob("*.json"))
        for n in gone:
            (self.dir / n).unlink()
        return gone

    def save(self, name: str, data) -> None:
        if not self.dir:
            return
        self.dir.mkdir(parents=True, exist_ok=True)
        tmp = self.dir / f".{name}.tmp"
        tmp.write_text(json.dumps(data, indent=1))
        os.replace(tmp, self.dir / name)   # atomic: a crash never leaves half a file


def _constant(text: str):
    """NaN and +-Infinity in a stored file: NaN is a value items use ("default"),
    infinities are not (the check refuses what carries them)."""
    return {"NaN": math.nan, "Infinity": math.inf, "-Infinity": -math.inf}[text]
