"""A simulated horizontal scanning rangefinder (issue 16): `sectors` rays of
`increment_deg` around the vehicle, the first from the nose, clockwise (the body-frame
layout of MAVLink's OBSTACLE_DISTANCE), cast against the world's true obstacles at the
vehicle's position and heading (the scan plane is held level, as on a gimbal). Each
sector reports the nearest return of `subrays` rays spread evenly across it, as a
companion computer reduces a lidar or depth image to the message's sectors (one ray at
the sector's centre misses a 1 m tree between two rays 2.6 m apart at 30 m).

The ray-cast is vectorised: rays x polygon edges in one numpy expression (ray against
segment, by cross products) and rays x circles analytically (the nearer root of the
quadratic); the obstacles within range are picked first by their bounding boxes.
Noise (Gaussian, noise_m 1-sigma) and drop-outs (a sector without a reading, with
probability dropout) come from their own seeded generator, so the other sensors'
random streams are the same with or without the rangefinder.

Moving obstacles (uqh_sitl/world/motion.py) are cast where they are at the scan's sim
time: their edges and circles, offset, are stacked after the static ones for that scan.
"""
from __future__ import annotations

import numpy as np

from autopilot.common.frames import sector_bearing_enu
from autopilot.common.geometry import Circle
from autopilot.mavlink.proximity import obstacle_distance_fields, scan_from_fields, wire_obstacle_distance


class Rangefinder:
    def __init__(self, obstacles, range_m: float = 30.0, rate_hz: float = 10.0, sectors: int = 72,
                 increment_deg: float = 5.0, min_m: float = 0.2, noise_m: float = 0.0, dropout: float = 0.0,
                 seed: int = 0, subrays: int = 5, motion=None):
        if not (range_m > 0 and rate_hz > 0 and 0 < sectors <= 72 and increment_deg > 0):
            raise ValueError(f"rangefinder: range {range_m} m, rate {rate_hz} Hz, {sectors} sectors of "
                             f"{increment_deg} deg: each must be > 0 (at most 72 sectors)")
        self.range_m = float(range_m)
        self.rate_hz = float(rate_hz)
        self.period_us = int(round(1e6 / rate_hz))
        self.min_m = float(min_m)
        self.noise_m = float(noise_m)
        self.dropout = float(dropout)
        self.increment_deg = float(increment_deg)
        self.angles_deg = np.arange(sectors) * float(increment_deg)
        self.subrays = max(1, int(subrays))
        k = self.subrays
        self._ray_deg = (self.angles_deg[:, None] + ((np.arange(k) + 0.5) / k - 0.5)[None] * increment_deg).ravel()
        self._rng = np.random.default_rng([int(seed), 16])
        motion = dict(motion or {})
        obstacles = list(obstacles)
        fixed = [o for i, o in enumerate(obstacles) if i not in motion]
        self._edges, self._circ = _edges_circles(fixed)
        self._ebox = _boxes(self._edges)
        # the moving ones: their edges and circles where the scenario draws them, and the
        # motion of each edge's and circle's obstacle
        moving = sorted(motion)
        self._mv = [motion[i] for i in moving]
        self._mv_edges, self._mv_circ = _edges_circles([obstacles[i] for i in moving])
        self._mv_edge_of = np.array([j for j, i in enumerate(moving) if not isinstance(obstacles[i], Circle)
                                     for _ in range(len(obstacles[i].vertices))], dtype=int)
        self._mv_circ_of = np.array([j for j, i in enumerate(moving) if isinstance(obstacles[i], Circle)], dtype=int)
        self._next_us = 0
        # a shared world's other vehicles, [(x, y, radius)] in this vehicle's frame: seen as
        # circles (the simulator process sets them at every world step; empty alone)
        self.others = []

    @classmethod
    def for_vehicle(cls, vehicle, obstacles, seed: int = 0, motion=None) -> "Rangefinder":
        """The rangefinder of the vehicle file (prx_*), seeing these obstacles (motion: the
        moving ones', {index: Motion})."""
        return cls(obstacles, vehicle.prx_range_m, vehicle.prx_rate_hz, vehicle.prx_sectors,
                   vehicle.prx_increment_deg, vehicle.prx_min_m, vehicle.prx_noise_m, vehicle.prx_dropout, seed,
                   vehicle.prx_subrays, motion)

    def _geometry(self, t: float):
        """(edges, their boxes, circles) to cast against at sim time t."""
        if not self._mv:
            return self._edges, self._ebox, self._circ
        off = np.array([m.offset_at(t) for m in self._mv], dtype=float).reshape(-1, 2)
        E, C = self._edges, self._circ
        if len(self._mv_edges):
            o = off[self._mv_edge_of]
            E = np.vstack([E, self._mv_edges + np.hstack([o, o])])
        if len(self._mv_circ):
            C = np.vstack([C, self._mv_circ + np.hstack([off[self._mv_circ_of], np.zeros((len(self._mv_circ), 1))])])
        return E, (_boxes(E) if len(self._mv_edges) else self._ebox), C

    def due(self, t_us: int) -> bool:
        """A scan is taken at t_us (every period_us of sim time, from 0)."""
        if t_us >= self._next_us:
            self._next_us = (t_us // self.period_us + 1) * self.period_us
            return True
        return False

    def cast(self, x: float, y: float, psi: float, t: float = 0.0) -> np.ndarray:
        """True range of each sector (m; inf: nothing within range_m), noise-free: the
        nearest of its rays; moving obstacles where they are at sim time t (s)."""
        R = self.range_m
        th = sector_bearing_enu(self._ray_deg, psi)
        dx, dy = np.cos(th), np.sin(th)
        best = np.full(len(th), np.inf)
        E, b, C = self._geometry(t)
        if len(E):
            near = (b[:, 0] <= x + R) & (b[:, 2] >= x - R) & (b[:, 1] <= y + R) & (b[:, 3] >= y - R)
            if near.any():
                e = E[near]
                ax, ay = e[:, 0] - x, e[:, 1] - y          # edge start, from the vehicle
                ex, ey = e[:, 2] - e[:, 0], e[:, 3] - e[:, 1]
                den = dx[:, None] * ey[None] - dy[:, None] * ex[None]      # d x e
                with np.errstate(divide="ignore", invalid="ignore"):
                    t = (ax * ey - ay * ex)[None] / den                      # (a x e) / (d x e)
                    s = (ax[None] * dy[:, None] - ay[None] * dx[:, None]) / den   # (a x d) / (d x e)
                ok = (den != 0.0) & (t >= 0.0) & (s >= 0.0) & (s <= 1.0)
                best = np.minimum(best, np.where(ok, t, np.inf).min(axis=1))
        if self.others:             # a shared world's other vehicles
            C = np.vstack([C, np.asarray(self.others, dtype=float).reshape(-1, 3)])
        if len(C):
            fx, fy = x - C[:, 0], y - C[:, 1]
            near = np.hypot(fx, fy) - C[:, 2] <= R
            if near.any():
                fx, fy, r = fx[near], fy[near], C[near, 2]
                bq = dx[:, None] * fx[None] + dy[:, None] * fy[None]        # d . f
                cq = (fx * fx + fy * fy - r * r)[None]
                disc = bq * bq - cq
                with np.errstate(invalid="ignore"):
                    sq = np.sqrt(disc)
                t = np.where(cq < 0.0, 0.0, -bq - sq)        # inside a circle: touching
                ok = (disc >= 0.0) & (t >= 0.0)
                best = np.minimum(best, np.where(ok, t, np.inf).min(axis=1))
        best[best > R] = np.inf
        return best.reshape(len(self.angles_deg), self.subrays).min(axis=1)

    def scan(self, x: float, y: float, psi: float, t: float = 0.0) -> list:
        """The ranges a scan reports (m): noise on each return, drop-outs as NaN, inf
        where nothing is within range."""
        r = self.cast(x, y, psi, t)
        n = len(r)
        if self.noise_m > 0.0:
            hit = np.isfinite(r)
            r = np.where(hit, np.maximum(r + self._rng.normal(0.0, self.noise_m, n), self.min_m), r)
        if self.dropout > 0.0:
            r = np.where(self._rng.random(n) < self.dropout, np.nan, r)
        return r.tolist()

    def message_fields(self, t_us: int, x: float, y: float, psi: float) -> tuple:
        """A scan as OBSTACLE_DISTANCE's fields (pymavlink's encode order), body FRD."""
        return obstacle_distance_fields(t_us, self.scan(x, y, psi, t_us / 1e6), self.min_m, self.range_m,
                                        self.increment_deg)

    def wire_scan(self, t_us: int, x: float, y: float, psi: float):
        """A scan as the autopilot decodes it from the wire (`uqh-sitl run`): the
        message's fields, float32 where the wire is, through the autopilot's decoder."""
        f = wire_obstacle_distance(self.message_fields(t_us, x, y, psi))
        return scan_from_fields(t_us / 1e6, *f[2:])


def senses(scn) -> bool:
    """The simulator runs the rangefinder for this scenario: it holds an obstacle the
    autopilot is not told about (a scenario with everything known flies as before)."""
    return bool(getattr(scn, "unknown", ()))


def _edges_circles(shapes):
    """(edges (n, 4): x1 y1 x2 y2, circles (m, 3): x y r) of Polygons and Circles."""
    polys = [o for o in shapes if not isinstance(o, Circle)]
    circles = [o for o in shapes if isinstance(o, Circle)]
    edges = [np.hstack([v, np.roll(v, -1, axis=0)]) for v in (np.asarray(p.vertices, dtype=float) for p in polys)]
    return (np.vstack(edges) if edges else np.zeros((0, 4)),
            np.array([[c.center[0], c.center[1], c.radius] for c in circles], dtype=float).reshape(-1, 3))


def _boxes(E):
    return np.column_stack([np.minimum(E[:, 0], E[:, 2]), np.minimum(E[:, 1], E[:, 3]),
                            np.maximum(E[:, 0], E[:, 2]), np.maximum(E[:, 1], E[:, 3])])
