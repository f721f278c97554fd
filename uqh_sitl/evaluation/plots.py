"""The report's pictures (docs/contract.md §7): path.png (the paper's Fig. 6/8),
xtrack.png (Fig. 7/9) and height.png (a 3-D mission's height and speed against each
waypoint's altitude and leg speed), from trajectory columns."""
from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from autopilot.common.geometry import Circle, inflate_obstacle

from ..world.motion import centre_of, placed


def _moving_obstacle(ax, o, mo, a, labelled) -> None:
    """A moving obstacle: the track of its centre over the flight (dotted), its outline at
    t = 0 (faint) and where it was when the vehicle came closest to it (hatched, its time
    in the legend)."""
    from matplotlib.patches import Polygon as MplPolygon
    t = a[:, 0] if len(a) else np.zeros(1)
    cx, cy = centre_of(o)
    dx, dy = mo.offset(t)
    ax.plot(cx + dx, cy + dy, ":", color="saddlebrown", lw=1.0,
            label="Moving obstacle's track" if "track" not in labelled else None)
    labelled.add("track")
    if len(a):
        from ..world.obstacles import World
        k = int(np.argmin(World([o], motion={0: mo}).clearance(a[:, 1], a[:, 2], t)))
    else:
        k = 0
    for when, style in ((0.0, dict(fill=False, ec="saddlebrown", ls="--", lw=0.8)),
                        (float(t[k]), dict(fc="tab:orange", ec="saddlebrown", hatch="xx", alpha=0.8))):
        v = placed(o, mo, when).vertices
        label = None
        if when > 0.0 or k == 0:
            label = f"Moving obstacle (at t={when:.1f} s, closest)"
        elif "t0" not in labelled:
            label, _ = "Moving obstacle at t=0", labelled.add("t0")
        ax.add_patch(MplPolygon(v, closed=True, label=label, **style))


def plot_report(scn, a, out: Path, margin: float = 5.0, Ts: float = 1.0, crash: dict | None = None,
                sensed_points=(), sensed_shapes=()) -> None:
    """Fig. 6/8 (path.png) and Fig. 7/9 (xtrack.png) from trajectory columns; crash:
    summary.json's `crash` (where and how fast the ground was hit), marked on the path."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon as MplPolygon

    fig, ax = plt.subplots(figsize=(7, 5.2))
    unknown = getattr(scn, "unknown", frozenset())
    motion = getattr(scn, "motion", {})
    labelled = set()
    for i, o in enumerate(scn.obstacles):
        if i in motion:
            _moving_obstacle(ax, o, motion[i], a, labelled)
            continue
        verts = o.vertices if not isinstance(o, Circle) else None
        # an obstacle the vehicle was not told about (known: false) is drawn hatched
        kind = "Unknown obstacle (sensed)" if i in unknown else "Obstacle"
        style = dict(fc="tab:orange", ec="saddlebrown", hatch="//", alpha=0.8) if i in unknown else \
            dict(fc="tab:red", ec="darkred", alpha=0.8)
        label = kind if kind not in labelled else None
        labelled.add(kind)
        if verts is not None:
            ax.add_patch(MplPolygon(verts, closed=True, label=label, **style))
        else:
            ax.add_patch(plt.Circle(o.center, o.radius, label=label, **style))
        z = inflate_obstacle(o, margin)
        ax.add_patch(MplPolygon(z, closed=True, fill=False, ec="tab:red", ls="--", lw=0.8,
                                label=f"Safety zone ({margin:g} m)" if i == 0 else None))
    px, py = zip(*scn.path)
    ax.plot(px, py, "k--", lw=1.2, label="Desired path")
    air = a[:, 3] > 0.3 if len(a) else np.zeros(0, dtype=bool)
    if air.any():
        ax.plot(a[air, 1], a[air, 2], "b-", lw=1.5, label="Real path")
    if len(sensed_points):
        # what the rangefinder saw (every point the obstacle database stored) and its shapes at the end
        P = np.asarray(sensed_points, dtype=float)
        ax.plot(P[:, 0], P[:, 1], ".", color="purple", ms=2, label="Sensed points")
    for j, o in enumerate(sensed_shapes):
        v = o.vertices
        ax.add_patch(MplPolygon(v, closed=True, fill=False, ec="purple", lw=0.8,
                                label="Sensed shapes (end)" if j == 0 else None))
    ax.plot(*scn.start, "go", ms=8, label="Start point")
    ax.plot(*scn.goal, "r*", ms=12, label="End point")
    if crash:
        vz, vh = crash.get("vz_mps") or 0.0, crash.get("vh_mps") or 0.0
        ax.plot(crash["x_m"], crash["y_m"], "kX", ms=13, mec="yellow", mew=1.0,
                label=f"Crash at t={crash['t_s']:.1f} s ({math.hypot(vz, vh):.1f} m/s)")
    ax.set_xlabel("East (m)")
    ax.set_ylabel("North (m)")
    ax.set_title(f"{scn.name}: path following and obstacle avoidance")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    fig.savefig(out / ".path.png.tmp.png", dpi=110)
    plt.close(fig)
    os.replace(out / ".path.png.tmp.png", out / "path.png")

    fig, ax = plt.subplots(figsize=(7, 3.8))
    if air.any():
        t = a[air, 0]
        # the paper plots left of the path as positive: -eps of Eq. 4
        ax.plot(t, -a[air, 10], "b-", lw=1.4, label="Real value")
        ax.plot(t + Ts, -a[air, 11], "r--", lw=1.2, label=f"Estimated value (EKF, Eq. 5, {Ts:g} s ahead)")
    ax.set_xlabel("Time (s)")
    ax.set_ylabel("Cross-track error (m), left +")
    ax.set_title(f"{scn.name}: cross-track error prediction")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / ".xtrack.png.tmp.png", dpi=110)
    plt.close(fig)
    os.replace(out / ".xtrack.png.tmp.png", out / "xtrack.png")
    plot_height(scn, a, out, crash)


def plot_height(scn, a, out: Path, crash: dict | None = None) -> None:
    """height.png: the height flown against time, each waypoint's altitude (+-1 m, the
    judge's tolerance) where the vehicle came closest to it, and the horizontal speed
    against the speed of the leg being flown (the leg whose waypoint is next)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.8))
    sx = ax.twinx()
    if len(a):
        t, x, y, z = a[:, 0], a[:, 1], a[:, 2], a[:, 3]
        ax.plot(t, z, "b-", lw=1.4, label="Height flown")
        sx.plot(t, np.hypot(a[:, 4], a[:, 5]), color="0.55", lw=0.9, label="Horizontal speed")
        k0 = 0
        for i, p in enumerate(scn.path[1:], 1):
            d = np.hypot(x[k0:] - p[0], y[k0:] - p[1])
            near = np.nonzero(d <= 2.0)[0]      # the pass (within 2 m), not the landing on the goal
            k = k0 + int(near[0] if len(near) else np.argmin(d))
            ax.errorbar(t[k], scn.waypoint_alt(i), yerr=1.0, fmt="o", color="green", ms=4, capsize=3,
                        label="Waypoint altitude (+-1 m)" if i == 1 else None)
            ax.annotate(str(i), (t[k], scn.waypoint_alt(i)), textcoords="offset points", xytext=(3, 4), fontsize=7)
            sx.hlines(scn.waypoint_speed(i), t[k0], t[k], colors="tab:purple", linestyles="dotted", lw=1.0,
                      label="Leg speed" if i == 1 else None)
            k0 = k
        if crash:
            ax.plot(crash["t_s"], 0.0, "kX", ms=11, mec="yellow", label="Crash")
    ax.set_xlabel("Time (s)")
    ax.set_ylabel("Height above home (m)")
    sx.set_ylabel("Horizontal speed (m/s)")
    ax.set_title(f"{scn.name}: height and speed")
    ax.grid(True, alpha=0.3)
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = sx.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, fontsize=7, loc="upper right")
    fig.tight_layout()
    fig.savefig(out / ".height.png.tmp.png", dpi=110)
    plt.close(fig)
    os.replace(out / ".height.png.tmp.png", out / "height.png")
