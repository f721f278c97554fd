"""World truth: the un-inflated obstacles, collisions and clearance. An obstacle may
move (uqh_sitl/world/motion.py, docs/contract.md §6): the checks then take the sim time
and use where it is then; the static ones are checked exactly as without them."""
from __future__ import annotations

import math

import numpy as np

from autopilot.common.geometry import Circle

from .motion import placed


class World:
    def __init__(self, obstacles, body_radius_m: float = 0.2, motion=None):
        """motion: {index into obstacles: Motion} of the moving ones (None: all static)."""
        self.obstacles = list(obstacles)
        self.body = body_radius_m
        self.motion = dict(motion or {})
        fixed = [o for i, o in enumerate(self.obstacles) if i not in self.motion]
        # each moving obstacle: its shape where the scenario draws it, its motion, a circle
        # round it (centre, radius) for a quick rejection, and a world of it alone
        self._moving = []
        for i in sorted(self.motion):
            o = self.obstacles[i]
            if isinstance(o, Circle):
                c, R = o.center, o.radius
            else:
                v = np.asarray(o.vertices, dtype=float)
                c = tuple(v.mean(axis=0).tolist())
                R = float(np.hypot(v[:, 0] - c[0], v[:, 1] - c[1]).max())
            self._moving.append((o, self.motion[i], c, R, World([o], body_radius_m)))
        polys = [o for o in fixed if not isinstance(o, Circle)]
        circles = [o for o in fixed if isinstance(o, Circle)]
        self._polys = [np.asarray(p.vertices, dtype=float) for p in polys]
        self._circ = np.array([[c.center[0], c.center[1], c.radius] for c in circles]).reshape(-1, 3)
        edges = []
        for v in self._polys:
            edges.append(np.hstack([v, np.roll(v, -1, axis=0)]))
        self._edges = np.vstack(edges) if edges else np.zeros((0, 4))
        bb = [(v[:, 0].min(), v[:, 1].min(), v[:, 0].max(), v[:, 1].max()) for v in self._polys]
        bb += [(x - r, y - r, x + r, y + r) for x, y, r in self._circ]
        self._bbox = np.array(bb, dtype=float).reshape(-1, 4)
        self._shapes = polys + circles
        self._ref = (0.0, 0.0)
        self._free2 = -1.0
        if self._moving:
            self.collided = self._collided_moving

    def at(self, t: float) -> list:
        """Every obstacle (scenario order) where it is at t."""
        return [placed(o, self.motion.get(i), t) for i, o in enumerate(self.obstacles)]

    def _collided_moving(self, x: float, y: float, t: float = 0.0) -> bool:
        """`collided` of a world with moving obstacles: those where they are at t, then
        the static ones."""
        for o, mo, c, R, _ in self._moving:
            dx, dy = mo.offset_at(t)
            if math.hypot(x - dx - c[0], y - dy - c[1]) < R + self.body and o.distance(x - dx, y - dy) < self.body:
                return True
        return World.collided(self, x, y)

    def collided(self, x: float, y: float, t: float = 0.0) -> bool:
        """Vehicle body (a disk of body_radius) touches an obstacle (a moving one where it
        is at sim time t). Called every exchange step: after an exact clearance c of the
        static obstacles is computed, nothing of them can be touched before the vehicle
        has moved c - body from there, so most calls are one distance check."""
        if not len(self._bbox):
            return False
        dx, dy = x - self._ref[0], y - self._ref[1]
        if dx * dx + dy * dy < self._free2:
            return False
        c = float(self._clearance_fixed([x], [y])[0])
        free = c - self.body
        if free > 0.5:
            self._ref = (x, y)
            self._free2 = (free - 0.25) ** 2
            return False
        b = self.body
        bb = self._bbox
        cand = np.nonzero((x > bb[:, 0] - b) & (x < bb[:, 2] + b) &
                          (y > bb[:, 1] - b) & (y < bb[:, 3] + b))[0]
        for k in cand.tolist():
            if self._shapes[k].distance(x, y) < b:
                return True
        return False

    def clearance(self, xs, ys, ts=None) -> np.ndarray:
        """Distance from each point to the nearest obstacle (0 inside), vectorised; ts: the
        sim time of each point (s), where the moving obstacles are then (None: t = 0)."""
        out = self._clearance_fixed(xs, ys)
        if self._moving:
            xs = np.asarray(xs, dtype=float)
            ys = np.asarray(ys, dtype=float)
            ts = np.zeros(xs.shape) if ts is None else np.asarray(ts, dtype=float)
            for _, mo, _, _, alone in self._moving:
                dx, dy = mo.offset(ts)
                out = np.minimum(out, alone._clearance_fixed(xs - dx, ys - dy))
        return out

    def _clearance_fixed(self, xs, ys) -> np.ndarray:
        xs = np.asarray(xs, dtype=float)
        ys = np.asarray(ys, dtype=float)
        out = np.full(xs.shape, np.inf)
        for i0 in range(0, len(xs), 4096):
            x = xs[i0:i0 + 4096, None]
            y = ys[i0:i0 + 4096, None]
            d = np.full(x.shape[0], np.inf)
            if len(self._edges):
                ax, ay, bx, by = (self._edges[:, i][None] for i in range(4))
                dx, dy = bx - ax, by - ay
                L2 = np.where(dx * dx + dy * dy == 0, 1.0, dx * dx + dy * dy)
                t = np.clip(((x - ax) * dx + (y - ay) * dy) / L2, 0.0, 1.0)
                d = np.minimum(d, np.hypot(x - ax - t * dx, y - ay - t * dy).min(axis=1))
                for v in self._polys:
                    inside = np.zeros(x.shape[0], dtype=bool)
                    x1, y1 = v[:, 0][None], v[:, 1][None]
                    x2, y2 = np.roll(v[:, 0], -1)[None], np.roll(v[:, 1], -1)[None]
                    with np.errstate(divide="ignore", invalid="ignore"):
                        cross = ((y1 > y) != (y2 > y)) & (x < x1 + (y - y1) * (x2 - x1) / (y2 - y1))
                    inside = cross.sum(axis=1) % 2 == 1
                    d[inside] = 0.0
            if len(self._circ):
                cx, cy, r = (self._circ[:, i][None] for i in range(3))
                d = np.minimum(d, np.maximum(np.hypot(x - cx, y - cy) - r, 0.0).min(axis=1))
            out[i0:i0 + 4096] = d
        return out
