"""A fleet's vehicles in one frame (issue 17, docs/contract.md §2): their flown paths
side by side, how close each pair came, and one picture of all (OUT/fleet.png).

The vehicles of `uqh-gcs fly --count N` fly in one world (its simulators check every
vehicle against the others while flying, groundstation/fleet.py); this is the
cross-check of that world from what the reports hold, the trajectories: after the flights, each vehicle's truth trajectory (its report's trajectory.csv, the
simulator's truth at 50 Hz) is put in vehicle 1's frame (each scenario's home placed by
its latitude, longitude and altitude) and compared with every other at equal sim time.
The time base is each vehicle's own sim time from its arming: every simulator holds
t = 0 until its vehicle is armed, and the world compares its members at equal step
counts, so sim time is the one clock the vehicles share. Before its first row a vehicle is where it stands;
after its last (landed, or crashed) it stays where it ended. Two vehicles closer than the
sum of their body radii (the vehicle file's, as the simulator's obstacle check uses it)
collided with each other. Vehicles flying the same scenario file are copies of one
flight (`fly SCENARIO --count N`, one group in the world, not checked against each
other): their separation is reported but not judged, since they stand on one spot from
the start.
"""
from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from autopilot.common.frames import GeoOrigin

ROWS_HZ = 50            # trajectory.csv's rows: the simulator's truth at every 1/50 s of sim time


@dataclass
class Track:
    """One vehicle's flown path in the fleet's frame: k the sim-time step (t = k / 50 s)."""
    vehicle: int
    k: np.ndarray         # int steps, increasing
    xyz: np.ndarray       # (n, 3) ENU metres in the fleet's frame


def home_offset(home, home0) -> tuple:
    """Where home (lat, lon, alt) lies in the ENU frame of home0, metres."""
    x, y = GeoOrigin(home0[0], home0[1]).to_enu(home[0], home[1])
    return x, y, home[2] - home0[2]


def read_track(folder: Path, vehicle: int, offset=(0.0, 0.0, 0.0)) -> Track | None:
    """A report folder's trajectory.csv, shifted by offset; None without rows."""
    ks, pts = [], []
    try:
        with open(folder / "trajectory.csv", newline="") as f:
            for row in csv.DictReader(f):
                ks.append(round(float(row["t"]) * ROWS_HZ))
                pts.append((float(row["x_east"]) + offset[0], float(row["y_north"]) + offset[1],
                            float(row["z_up"]) + offset[2]))
    except (OSError, KeyError, ValueError):
        return None
    if not ks:
        return None
    return Track(vehicle, np.asarray(ks, dtype=np.int64), np.asarray(pts, dtype=float))


def _at(track: Track, grid: np.ndarray) -> np.ndarray:
    """Positions on the grid of steps: the last row at or before each step (the first row
    before the track starts, the last after it ends)."""
    i = np.clip(np.searchsorted(track.k, grid, side="right") - 1, 0, len(track.k) - 1)
    return track.xyz[i]


@dataclass
class Pair:
    a: int                  # vehicle numbers, a < b
    b: int
    min_m: float            # the smallest distance between the two centres
    t_s: float              # when (sim time from arming)
    where: tuple            # midpoint then (x, y), the fleet's frame
    limit_m: float          # the sum of their body radii
    judged: bool            # False: the same scenario flown twice (copies, not neighbours)

    @property
    def collided(self) -> bool:
        return self.judged and self.min_m < self.limit_m

    def row(self) -> dict:
        return {"vehicles": [self.a, self.b], "min_separation_m": round(self.min_m, 3), "at_t_s": round(self.t_s, 3),
                "at_xy": [round(v, 2) for v in self.where], "radii_sum_m": round(self.limit_m, 3),
                "judged": self.judged, "collision": self.collided}


def separations(tracks: list[Track], radius: dict, same: set = frozenset()) -> list[Pair]:
    """Every pair of tracks: the closest they came at equal sim time (between two rows,
    both move in a straight line: the closest point of that step counts, so two
    vehicles passing through each other between rows are not missed). radius:
    vehicle -> body radius; same: pairs (a, b), a < b, flying one scenario (not judged)."""
    pairs = []
    for i, ta in enumerate(tracks):
        for tb in tracks[i + 1:]:
            grid = np.arange(min(ta.k[0], tb.k[0]), max(ta.k[-1], tb.k[-1]) + 1)
            pa, pb = _at(ta, grid), _at(tb, grid)
            rel = pa - pb
            if len(grid) > 1:
                step = rel[1:] - rel[:-1]
                n2 = np.einsum("ij,ij->i", step, step)
                s = np.clip(-np.einsum("ij,ij->i", rel[:-1], step) / np.where(n2 > 0, n2, 1.0), 0.0, 1.0)
                s[n2 == 0] = 0.0
                d = np.linalg.norm(rel[:-1] + s[:, None] * step, axis=1)
                j = int(np.argmin(d))
                frac = float(s[j])
            else:
                d, j, frac = np.linalg.norm(rel, axis=1), 0, 0.0
            nxt = min(j + 1, len(grid) - 1)
            a, b = sorted((ta.vehicle, tb.vehicle))
            mid = ((1 - frac) * (pa[j, :2] + pb[j, :2]) + frac * (pa[nxt, :2] + pb[nxt, :2])) / 2.0
            pairs.append(Pair(a, b, float(d[j]), (float(grid[j]) + frac) / ROWS_HZ, (float(mid[0]), float(mid[1])),
                              radius[ta.vehicle] + radius[tb.vehicle], (a, b) not in same))
    return pairs


def draw(out_png: Path, entries: list, pairs: list[Pair], title: str) -> None:
    """fleet.png: every vehicle's flown path in one top view, each its colour and label,
    its scenario's obstacles, start (circle) and goal (star); a collision between
    vehicles marked where it happened. entries: (vehicle, label, track or None,
    scenario, offset)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon as MplPolygon

    fig, ax = plt.subplots(figsize=(8, 6))
    colours = plt.get_cmap("tab10")
    drawn = {}            # an obstacle -> the vehicles whose scenario holds it
    for n, (v, _, _, scn, off) in enumerate(entries):
        for o in scn.obstacles:
            shape = _shape(o, off)
            drawn.setdefault(shape, (shape, []))[1].append(n)
    one_world = all(len(ns) == len(entries) for _, ns in drawn.values())
    label = "obstacle" + ("" if one_world else " (edge: whose scenario)")
    for shape, ns in drawn.values():
        # each scenario's obstacles are its vehicle's world only: edged in that vehicle's colour
        ec = "darkred" if one_world else colours(ns[0] % 10)
        style = dict(fc="tab:red", ec=ec, alpha=0.35, lw=1.5, label=label)
        label = None
        if shape[0] == "p":
            ax.add_patch(MplPolygon(shape[1], closed=True, **style))
        else:
            ax.add_patch(plt.Circle(shape[1], shape[2], **style))
    starts = {}
    for n, (v, label, track, scn, off) in enumerate(entries):
        col = colours(n % 10)
        lw = 1.4 + 1.6 * (len(entries) - 1 - n) / max(len(entries) - 1, 1)   # copies of one path stay visible
        path = np.array([(x + off[0], y + off[1]) for x, y in scn.path])
        ax.plot(path[:, 0], path[:, 1], ls=":", lw=0.8, color=col)
        sx, sy = scn.start[0] + off[0], scn.start[1] + off[1]
        gx, gy = scn.goal[0] + off[0], scn.goal[1] + off[1]
        if track is not None:
            ax.plot(track.xyz[:, 0], track.xyz[:, 1], lw=lw, color=col, label=label)
        else:
            ax.plot([], [], lw=lw, color=col, label=label + " (no trajectory)")
        ax.plot(sx, sy, "o", ms=8, mfc="white", mec=col, mew=2)
        ax.plot(gx, gy, "*", ms=14, color=col, mec="black", mew=0.5)
        here = starts.setdefault((round(sx, 1), round(sy, 1)), [])
        ax.annotate(str(v), (sx, sy), xytext=(6 + 9 * len(here), 6), textcoords="offset points", color=col,
                    weight="bold")
        here.append(v)
    ax.plot([], [], "o", ms=8, mfc="white", mec="grey", mew=2, ls="none", label="start")
    ax.plot([], [], "*", ms=12, color="grey", mec="black", mew=0.5, ls="none", label="goal")
    hit = [p for p in pairs if p.collided]
    at = {}
    for p in hit:
        ax.plot(*p.where, "X", ms=14, color="black")
        here = at.setdefault((round(p.where[0]), round(p.where[1])), [])
        ax.annotate(f"{p.a}-{p.b}: {p.min_m:.2f} m at t={p.t_s:.1f} s", p.where, xytext=(8, -14 - 12 * len(here)),
                    textcoords="offset points", fontsize=9)
        here.append(p)
    if hit:
        ax.plot([], [], "X", ms=10, color="black", ls="none", label="vehicles collided")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.set_title(title, fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    tmp = out_png.with_name("." + out_png.name + ".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(out_png)


def _shape(o, off) -> tuple:
    """An obstacle in the fleet's frame, to the centimetre: ("p", vertices) or ("c", centre, radius)."""
    if hasattr(o, "vertices"):
        return ("p", tuple((round(x + off[0], 2), round(y + off[1], 2)) for x, y in o.vertices))
    return ("c", (round(o.center[0] + off[0], 2), round(o.center[1] + off[1], 2)), round(o.radius, 2))


def describe(pairs: list[Pair]) -> str:
    """The summary line's part: the closest judged pair (a collision first)."""
    judged = [p for p in pairs if p.judged]
    if not pairs:
        return ""
    if not judged:
        return "one scenario: separation not judged"
    p = min(judged, key=lambda q: (not q.collided, q.min_m))
    n = sum(q.collided for q in judged)
    text = f"closest {p.a}-{p.b} {p.min_m:.2f} m at t={p.t_s:.1f} s"
    if n:
        text += f": {n} collision{'s' if n > 1 else ''} between vehicles"
    return text

