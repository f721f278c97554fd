"""Moving obstacles (issue 16; docs/contract.md §6 `velocity_mps`, `path`): how an
obstacle of the world moves, as the offset of its outline from where the scenario
draws it, at sim time t. Two kinds: a constant velocity from where it is drawn, or back
and forth between two points (its centre at the first at t = 0, turning at each end).
Every function takes t as a number or an array (numpy), so the world's checks and the
rangefinder's ray-cast stay vectorised. Speeds up to MAX_SPEED_MPS (3 m/s)."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from autopilot.common.geometry import Circle, Polygon

MAX_SPEED_MPS = 3.0


def centre_of(shape) -> tuple:
    """The point a `path` moves (m, ENU): a circle's centre, the mean of a polygon's vertices."""
    if isinstance(shape, Circle):
        return float(shape.center[0]), float(shape.center[1])
    v = np.asarray(shape.vertices, dtype=float)
    return float(v[:, 0].mean()), float(v[:, 1].mean())


@dataclass(frozen=True)
class Motion:
    """velocity_mps: a constant (vx, vy) from t = 0; or ends: the two offsets (m) between
    which the outline goes back and forth at speed_mps, at the first at t = 0."""
    velocity_mps: tuple = (0.0, 0.0)
    ends: tuple | None = None
    speed_mps: float = 0.0

    @classmethod
    def back_and_forth(cls, shape, a, b, speed_mps: float) -> "Motion":
        """The shape's centre between the points a and b (m) at speed_mps."""
        cx, cy = centre_of(shape)
        return cls(ends=((a[0] - cx, a[1] - cy), (b[0] - cx, b[1] - cy)), speed_mps=float(speed_mps))

    @property
    def max_speed_mps(self) -> float:
        return self.speed_mps if self.ends is not None else float(np.hypot(*self.velocity_mps))

    def offset_at(self, t: float) -> tuple:
        """(dx, dy) at one time t (s), in plain floats (the collision check's every step)."""
        if self.ends is None:
            return self.velocity_mps[0] * t, self.velocity_mps[1] * t
        (x0, y0), (x1, y1) = self.ends
        L = math.hypot(x1 - x0, y1 - y0)
        if L == 0.0:
            return x0, y0
        s = math.fmod(self.speed_mps * t, 2.0 * L)
        f = (s if s <= L else 2.0 * L - s) / L
        return x0 + f * (x1 - x0), y0 + f * (y1 - y0)

    def offset(self, t):
        """(dx, dy) at t (s): arrays of t's shape."""
        t = np.asarray(t, dtype=float)
        if self.ends is None:
            return self.velocity_mps[0] * t, self.velocity_mps[1] * t
        (x0, y0), (x1, y1) = self.ends
        L = float(np.hypot(x1 - x0, y1 - y0))
        if L == 0.0:
            return x0 + 0.0 * t, y0 + 0.0 * t
        s = np.mod(self.speed_mps * t, 2.0 * L)
        f = np.where(s <= L, s, 2.0 * L - s) / L
        return x0 + f * (x1 - x0), y0 + f * (y1 - y0)

    def velocity(self, t):
        """(vx, vy) at t (m/s)."""
        if self.ends is None:
            return self.velocity_mps
        (x0, y0), (x1, y1) = self.ends
        L = float(np.hypot(x1 - x0, y1 - y0))
        if L == 0.0:
            return 0.0, 0.0
        sign = np.where(np.mod(self.speed_mps * np.asarray(t, dtype=float), 2.0 * L) <= L, 1.0, -1.0)
        return sign * self.speed_mps * (x1 - x0) / L, sign * self.speed_mps * (y1 - y0) / L


def placed(shape, motion: Motion | None, t: float):
    """The shape (Polygon / Circle) where it is at t."""
    if motion is None:
        return shape
    dx, dy = motion.offset_at(t)
    if isinstance(shape, Circle):
        return Circle((shape.center[0] + dx, shape.center[1] + dy), shape.radius)
    return Polygon(tuple((x + dx, y + dy) for x, y in shape.vertices))
