"""Moving obstacles in the obstacle database (issue 16; docs/contract.md §5 "Sensed
obstacles"): each scan's returns are cut into blobs (neighbouring sectors whose returns
are within `cluster_m` of each other); a compact blob (every return within
TRACK_RADIUS_M of its centroid: a vehicle, a person, not a wall) is associated with
the track whose predicted centroid is nearest, within TRACK_GATE_M; the track's
velocity is the least-squares slope of its centroids over the last TRACK_WINDOW_S
(a filtered displacement: a centroid's noise of 0.2 m makes 0.2 m/s over 1 s). A track
is moving once it has TRACK_MIN_N centroids over at least TRACK_SPAN_S and a speed
between MOVING_MIN_MPS and MOVING_MAX_MPS (faster: an association across two objects,
not a motion); it is dropped TRACK_LOST_S after its last blob. Sans-IO: returns in,
tracks out; nothing here moves a static obstacle's shape (the database sweeps the
shapes of the clusters a moving track is in, obstacle_db.py)."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

TRACK_RADIUS_M = 3.0     # a blob larger than this is not tracked (walls do not move)
TRACK_EDGE_M = 3.0       # a blob's returns this short of the sensor's range at least
TRACK_GATE_M = 1.5       # a blob this far from a track's prediction (+ 0.5 s of its speed) is another
TRACK_WINDOW_S = 1.0     # the velocity: the slope of the centroids over this long
TRACK_SPAN_S = 0.5       # ... once they span this long
TRACK_MIN_N = 5          # ... and are this many
TRACK_LOST_S = 1.0       # a track without a blob this long is dropped
MOVING_MIN_MPS = 1.0     # slower: taken as static (a centroid wanders as the view changes)
TRACK_TRAVEL_M = 2.0     # ... and a track must have gone this far, + twice the largest half-width
                         # its blobs had, from where it was first seen (a static obstacle's centre
                         # estimate wanders as the side seen turns: 3.3 m past a 2.5 m tree 3.5 m off;
                         # travel - 2 half-widths <= 0.94 m over 24 static bench flights)
MOVING_MAX_MPS = 5.0     # faster: not a motion (a track that jumped between two obstacles)


@dataclass
class Track:
    id: int
    hist: list = field(default_factory=list)    # (t, x, y) of its blobs' centroids, the last TRACK_WINDOW_S
    vx_mps: float = 0.0
    vy_mps: float = 0.0
    moving: bool = False
    origin: tuple = ()       # its first centroid (x, y)
    half_m: float = 0.0      # its last blob's half-width across the line of sight (m)
    half_max_m: float = 0.0  # the largest its blobs had

    @property
    def last(self) -> tuple:
        return self.hist[-1]

    def predicted(self, t: float) -> tuple:
        t0, x, y = self.hist[-1]
        return x + self.vx_mps * (t - t0), y + self.vy_mps * (t - t0)

    @property
    def travel_m(self) -> float:
        """How far its centroid is from where it was first seen."""
        return math.hypot(self.hist[-1][1] - self.origin[0], self.hist[-1][2] - self.origin[1])

    def add(self, t: float, x: float, y: float, half_m: float = 0.0) -> None:
        self.half_m = half_m
        self.half_max_m = max(self.half_max_m, half_m)
        if not self.origin:
            self.origin = (x, y)
        self.hist.append((t, x, y))
        while self.hist[0][0] < t - TRACK_WINDOW_S:
            self.hist.pop(0)
        h = self.hist
        n = len(h)
        if n < TRACK_MIN_N or h[-1][0] - h[0][0] < TRACK_SPAN_S:
            self.moving = False
            return
        tm = sum(p[0] for p in h) / n
        xm = sum(p[1] for p in h) / n
        ym = sum(p[2] for p in h) / n
        den = sum((p[0] - tm) ** 2 for p in h)
        self.vx_mps = sum((p[0] - tm) * (p[1] - xm) for p in h) / den
        self.vy_mps = sum((p[0] - tm) * (p[2] - ym) for p in h) / den
        self.moving = MOVING_MIN_MPS <= math.hypot(self.vx_mps, self.vy_mps) <= MOVING_MAX_MPS and \
            self.travel_m >= TRACK_TRAVEL_M + 2.0 * self.half_max_m


def blobs(P: np.ndarray, sectors: np.ndarray, ranges: np.ndarray, max_m: float, cluster_m: float,
          x: float, y: float) -> list:
    """A scan's returns P (ENU, in sector order, `sectors` their sector indices; `ranges`
    every sector's range, inf clear, NaN no reading) seen from (x, y) -> [(cx, cy, half-width)] of
    the compact whole blobs: runs of neighbouring sectors (0 and n - 1 are neighbours)
    whose returns are within cluster_m of the previous one, every return within
    TRACK_RADIUS_M of their centroid and TRACK_EDGE_M short of the sensor's range, and
    the sector on each side clear or farther by cluster_m (the whole object in front of
    what is behind it: not a piece of a wall between two nearer obstacles, nor the part of
    one within range, which slide along it as the view changes). The
    centre of a blob is its returns' centroid moved away from the vehicle by pi / 4 of
    its half-width across the line of sight: the centre of a round obstacle, whose
    visible side's centroid (the returns evenly spread across it) is that far in front
    of it, and which otherwise wanders round the centre as the vehicle flies by."""
    n = len(P)
    n_sectors = len(ranges)
    if n == 0:
        return []
    nxt = np.roll(np.arange(n), -1)
    joined = (((sectors[nxt] - sectors) % n_sectors) == 1) & \
        (np.hypot(*(P[nxt] - P).T) < cluster_m)
    if n == 1:
        joined[:] = False
    if joined.all():
        runs = [np.arange(n)]
    else:
        start = int(np.nonzero(~joined)[0][0]) + 1      # a run begins after a break
        order = (np.arange(n) + start) % n
        cut = np.nonzero(~joined[order])[0]
        runs, a = [], 0
        for c in cut.tolist():
            runs.append(order[a:c + 1])
            a = c + 1
    out = []
    for r in runs:
        c = P[r].mean(axis=0)
        Q = P[r] - c
        if float(np.hypot(*Q.T).max()) > TRACK_RADIUS_M or not _whole(sectors[r], ranges, max_m, cluster_m):
            continue
        u = c - (x, y)
        u = u / (float(np.hypot(*u)) or 1.0)
        half = float(np.abs(Q[:, 0] * u[1] - Q[:, 1] * u[0]).max())
        out.append((float(c[0] + u[0] * half * math.pi / 4.0), float(c[1] + u[1] * half * math.pi / 4.0), half))
    return out


def _whole(sec: np.ndarray, ranges: np.ndarray, max_m: float, cluster_m: float) -> bool:
    """The run of sectors sec (in order) is a whole object: within range by TRACK_EDGE_M,
    and the sector before and the one after it clear or farther by cluster_m."""
    n = len(ranges)
    far = float(ranges[sec].max())
    if far > max_m - TRACK_EDGE_M or len(sec) >= n:
        return False
    for k in ((int(sec[0]) - 1) % n, (int(sec[-1]) + 1) % n):
        rk = float(ranges[k])
        if not (rk == math.inf or rk > far + cluster_m):     # nearer, or no reading (NaN)
            return False
    return True


class Tracker:
    """The tracks of the compact blobs, scan to scan."""

    def __init__(self):
        self.tracks: list = []
        self._next_id = 0

    def update(self, t: float, centroids: list) -> None:
        """One scan's compact blobs ((centre x, y, half-width), ENU) at sim time t."""
        self.tracks = [tr for tr in self.tracks if tr.last[0] >= t - TRACK_LOST_S]
        free = list(range(len(centroids)))
        for tr in sorted(self.tracks, key=lambda tr: -len(tr.hist)):    # the longest tracks first
            if not free:
                break
            px, py = tr.predicted(t)
            d = [math.hypot(centroids[j][0] - px, centroids[j][1] - py) for j in free]
            k = int(np.argmin(d))
            if d[k] <= TRACK_GATE_M + 0.5 * math.hypot(tr.vx_mps, tr.vy_mps):
                tr.add(t, *centroids[free.pop(k)])
        for j in free:
            tr = Track(self._next_id)
            self._next_id += 1
            tr.add(t, *centroids[j])
            self.tracks.append(tr)

    def moving(self, t: float) -> list:
        """The tracks moving now (seen within TRACK_LOST_S)."""
        return [tr for tr in self.tracks if tr.moving and tr.last[0] >= t - TRACK_LOST_S]
