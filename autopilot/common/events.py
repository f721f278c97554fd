"""Typed events that the stages report upwards (docs/architecture.md). Each says what
happened as data; `text` and `severity` are how it is told to a person (the endpoint
sends them as STATUSTEXT, `uqh-sitl run` writes them to the report). Ground-station
code reads state from messages, never from these texts.

Severities are the syslog levels (RFC 5424), the numbers MAV_SEVERITY uses too.
"""
from __future__ import annotations

import enum
from dataclasses import dataclass

from .modes import Mode


class Severity(enum.IntEnum):
    EMERGENCY = 0
    ALERT = 1
    CRITICAL = 2
    ERROR = 3
    WARNING = 4
    NOTICE = 5
    INFO = 6
    DEBUG = 7


class Event:
    """Base: every event has a severity and a text for people."""
    __slots__ = ()
    severity = Severity.INFO

    @property
    def text(self) -> str:          # pragma: no cover - every event overrides it
        raise NotImplementedError


@dataclass(frozen=True, slots=True)
class StatusText(Event):
    """A message with no state behind it (e.g. a refusal's reason)."""
    message: str
    level: Severity = Severity.INFO

    @property
    def severity(self):
        return self.level

    @property
    def text(self) -> str:
        return self.message


@dataclass(frozen=True, slots=True)
class ArmedChanged(Event):
    armed: bool

    @property
    def text(self) -> str:
        return "Arming motors" if self.armed else "Disarming motors"


@dataclass(frozen=True, slots=True)
class ModeChanged(Event):
    mode: Mode

    @property
    def text(self) -> str:
        return f"Mode {self.mode.value}"


@dataclass(frozen=True, slots=True)
class Landed(Event):
    @property
    def text(self) -> str:
        return "Landed"


@dataclass(frozen=True, slots=True)
class ItemStarted(Event):
    """Mission item `index` (0-based in the core; MAVLink seq = index + 1) is current."""
    index: int
    severity = Severity.DEBUG

    @property
    def text(self) -> str:
        return f"mission item {self.index + 1} started"


@dataclass(frozen=True, slots=True)
class ItemReached(Event):
    index: int

    @property
    def text(self) -> str:
        return f"Reached command #{self.index + 1}"


@dataclass(frozen=True, slots=True)
class SafePointUsed(Event):
    """A leg's end lies inside a safety zone: it is flown to its nearest safe point."""
    x_m: float
    y_m: float
    safe_x_m: float
    safe_y_m: float
    severity = Severity.WARNING

    @property
    def text(self) -> str:
        return "waypoint inside an obstacle zone: passing its nearest safe point"


@dataclass(frozen=True, slots=True)
class SensedReplan(Event):
    """A sensed obstacle (the obstacle database, issue 16) blocks the route ahead: the
    leg is planned again around it, `distance_m` ahead of the vehicle."""
    shapes: int            # the database's shapes the new plan avoids
    distance_m: float      # from the vehicle to where the route was blocked (m)
    severity = Severity.NOTICE

    @property
    def text(self) -> str:
        return f"sensed obstacle {self.distance_m:.0f} m ahead: re-planning ({self.shapes} sensed)"


@dataclass(frozen=True, slots=True)
class AvoidanceEngaged(Event):
    """A detour around `obstacle` (0-based), or across a corridor too narrow to fly
    (`narrow_gap`), on `side` (+1 left, -1 right), with `vertices` route corners.
    obstacle None and not narrow_gap: the line to the rejoin point is free itself."""
    obstacle: int | None
    narrow_gap: bool
    side: int
    vertices: int
    fence: bool = False        # around the outside of an inclusion fence
    severity = Severity.NOTICE

    @property
    def text(self) -> str:
        if self.obstacle is None and not self.narrow_gap and not self.fence:
            where = ""
        else:
            name = "a narrow gap" if self.narrow_gap else ("the fence" if self.obstacle is None
                                                            else f"obstacle {self.obstacle + 1}")
            where = f" {name} on the {'left' if self.side > 0 else 'right'}"
        return f"avoidance engaged:{where} ({self.vertices} vertices)"


@dataclass(frozen=True, slots=True)
class AvoidanceCleared(Event):
    reason: str
    severity = Severity.NOTICE

    @property
    def text(self) -> str:
        return f"avoidance cleared: {self.reason}"


@dataclass(frozen=True, slots=True)
class SafetyLimited(Event):
    """The safety layer (avoidance/safety.py) has started limiting the velocity demand
    (demand_mps -> limited_mps on that step), the nearest boundary considered
    margin_left_m outside AVOID_MARGIN (negative: inside it); slide or stop per
    AVOID_BEHAVE. Rate-limited by the layer."""
    slide: bool
    demand_mps: float
    limited_mps: float
    margin_left_m: float
    severity = Severity.WARNING

    @property
    def text(self) -> str:
        how = "sliding" if self.slide else "stopping"
        return f"Avoid: {how}, obstacle {self.margin_left_m:.1f} m beyond margin, demand {self.demand_mps:.1f} m/s"


@dataclass(frozen=True, slots=True)
class NoPath(Event):
    reason: str
    severity = Severity.CRITICAL

    @property
    def text(self) -> str:
        return self.reason


@dataclass(frozen=True, slots=True)
class FailsafeTriggered(Event):
    """A failsafe acted (kind "gcs", "battery", "fence", "ekf", "crash"); `message` in ArduCopter's
    words ("GCS Failsafe", "Polygon fence breached", ...); the mode change that follows is
    its own ModeChanged event."""
    kind: str
    message: str
    level: Severity = Severity.WARNING

    @property
    def severity(self):
        return self.level

    @property
    def text(self) -> str:
        return self.message


@dataclass(frozen=True, slots=True)
class FailsafeCleared(Event):
    kind: str
    message: str
    level: Severity = Severity.WARNING

    @property
    def severity(self):
        return self.level

    @property
    def text(self) -> str:
        return self.message


@dataclass(frozen=True, slots=True)
class HomeChanged(Event):
    """Home moved (DO_SET_HOME): ENU m."""
    x_m: float
    y_m: float
    z_m: float
    severity = Severity.INFO

    @property
    def text(self) -> str:
        return "New home set"
