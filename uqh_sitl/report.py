"""The report folder (DESIGN.md section 7): trajectory.csv, summary.json, path.png, xtrack.png."""
from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path

import numpy as np
import yaml

from autopilot.geometry import Circle, inflate_obstacle

from .world import World

COLUMNS = ["t", "x_east", "y_north", "z_up", "vx", "vy", "vz", "roll", "pitch", "yaw",
           "xtrack", "xtrack_est", "mode", "motor1", "motor2", "motor3", "motor4"]


def path_xtrack(path, xs, ys):
    """Distance to the desired polyline with the sign of Eq. 4 of the nearest leg."""
    xs = np.asarray(xs, dtype=float)
    ys = np.asarray(ys, dtype=float)
    best = np.full(xs.shape, np.inf)
    sign = np.ones(xs.shape)
    for (x0, y0), (x1, y1) in zip(path[:-1], path[1:]):
        dx, dy = x1 - x0, y1 - y0
        L = math.hypot(dx, dy) or 1.0
        t = np.clip(((xs - x0) * dx + (ys - y0) * dy) / (L * L), 0.0, 1.0)
        d = np.hypot(xs - x0 - t * dx, ys - y0 - t * dy)
        e = (dy * (xs - x0) - dx * (ys - y0)) / L
        closer = d < best
        best = np.where(closer, d, best)
        sign = np.where(closer, np.where(e >= 0, 1.0, -1.0), sign)
    return best * sign


def summarize(res) -> dict:
    scn = res.scenario
    a = np.array([r[:12] for r in res.rows], dtype=float).reshape(-1, 12)
    xs = np.asarray(res.xs)
    ys = np.asarray(res.ys)
    world = World(scn.obstacles)
    clearance = float(world.clearance(xs, ys).min()) if scn.obstacles and len(xs) else None
    # cross-track over the path-following flight: airborne, from the first horizontal
    # motion until the goal
    path = scn.path
    if len(a):
        t = a[:, 0]
        airborne = a[:, 3] > 0.5 * scn.altitude
        t0 = res.move_t if res.move_t is not None else math.inf
        t1 = res.goal_t if res.goal_t is not None else math.inf
        sel = airborne & (t >= t0) & (t <= t1)
        eps = a[:, 10]
        xtrack_rms = float(np.sqrt(np.mean(eps[sel] ** 2))) if sel.any() else None
        # the steady figure: the last 50 m of the path
        xl, yl = path[-1]
        if len(path) >= 2:
            xp, yp = path[-2]
            L = math.hypot(xl - xp, yl - yp) or 1.0
            s_to_end = ((xl - a[:, 1]) * (xl - xp) + (yl - a[:, 2]) * (yl - yp)) / L
            last = airborne & (s_to_end >= 0) & (s_to_end <= min(50.0, L)) & (t >= t0) & (t <= t1)
            xtrack_last50 = float(np.sqrt(np.mean(eps[last] ** 2))) if last.any() else None
        else:
            xtrack_last50 = None
        vmax = float(np.max(np.abs(path_xtrack(path, a[sel, 1], a[sel, 2])))) if sel.any() else None
    else:
        xtrack_rms = xtrack_last50 = vmax = None
    seg = np.hypot(np.diff(xs), np.diff(ys)) if len(xs) > 1 else np.zeros(0)
    pred = _prediction_rms(res)
    flight_time = None
    if res.takeoff_t is not None:
        flight_time = (res.landed_t if res.landed_t is not None else res.sim_time_s) - res.takeoff_t
    out = {
        "outcome": res.outcome,
        "reached_goal": bool(res.reached_goal),
        "collided": bool(res.collided),
        "min_clearance_m": _r(clearance),
        "xtrack_rms_m": _r(xtrack_rms),
        "path_length_m": _r(float(seg.sum())),
        "flight_time_s": _r(flight_time),
        "sim_time_s": _r(res.sim_time_s),
        "wall_time_s": _r(res.wall_time_s),
        # beyond DESIGN.md section 7
        "scenario": scn.name,
        "guidance_law": _law_name(res),
        "xtrack_rms_last50_m": _r(xtrack_last50),
        "xtrack_max_m": _r(vmax),
        "time_to_goal_s": _r(res.goal_t - res.move_t) if res.goal_t is not None and res.move_t is not None else None,
        "xtrack_pred_rms_ekf_m": _r(pred[0]),
        "xtrack_pred_rms_raw_m": _r(pred[1]),
        "events": [f"{t:.2f} {text}" for t, text in res.events],
    }
    return out


def _law_name(res):
    from autopilot.params import LAW_NAMES
    return LAW_NAMES.get(res.params["GD_LAW"], "?") if res.params is not None else "paper"


def _r(v, nd=4):
    return None if v is None or (isinstance(v, float) and not math.isfinite(v)) else round(float(v), nd)


def _prediction_rms(res):
    """RMS error of the Ts-ahead cross-track prediction (Eq. 5), EKF vs raw kinematic,
    against the true eps Ts later on the same leg; airborne path following only."""
    if not res.pred or not res.truth_eps:
        return (None, None)
    Ts = res.params["GD_TS"] if res.params is not None else 1.0
    P = np.array(res.pred, dtype=float)
    T = np.array(res.truth_eps, dtype=float)
    t0 = res.move_t if res.move_t is not None else 0.0
    t1 = res.goal_t if res.goal_t is not None else math.inf
    idx = np.searchsorted(T[:, 0], P[:, 0] + Ts)
    ok = (idx < len(T)) & (P[:, 0] >= t0 + 2.0) & (P[:, 0] + Ts <= t1)
    idx = np.minimum(idx, len(T) - 1)
    ok &= np.abs(T[idx, 0] - (P[:, 0] + Ts)) < 0.05
    ok &= T[idx, 2] == P[:, 3]
    if not ok.any():
        return (None, None)
    truth = T[idx[ok], 1]
    e_ekf = P[ok, 1] - truth
    e_raw = P[ok, 2] - truth
    return float(np.sqrt(np.mean(e_ekf ** 2))), float(np.sqrt(np.mean(e_raw ** 2)))


def write_report(res, out_dir, plots: bool = True) -> dict:
    """Write the folder atomically enough: files are written under temporary names and
    renamed, so a folder never holds a half-written file."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary = summarize(res)
    tmp = out / ".trajectory.csv.tmp"
    with open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(COLUMNS)
        for r in res.rows:
            w.writerow([f"{v:.4f}" if isinstance(v, float) else v for v in r])
    os.replace(tmp, out / "trajectory.csv")
    tmp = out / ".summary.json.tmp"
    tmp.write_text(json.dumps(summary, indent=2) + "\n")
    os.replace(tmp, out / "summary.json")
    # the geometry, so that `uqh-gcs plot DIR` can redraw the pictures
    scn = res.scenario
    geo = {"name": scn.name, "home": {"lat": scn.home[0], "lon": scn.home[1], "alt": scn.home[2]},
           "start": list(scn.start), "altitude": scn.altitude, "speed": scn.speed,
           "path": [list(p) for p in scn.path], "duration": scn.duration,
           "obstacles": [{"circle": {"center": list(o.center), "radius": o.radius}} if isinstance(o, Circle)
                         else {"polygon": [list(v) for v in o.vertices]} for o in scn.obstacles]}
    tmp = out / ".scenario.yaml.tmp"
    tmp.write_text(yaml.safe_dump(geo, sort_keys=False))
    os.replace(tmp, out / "scenario.yaml")
    if plots:
        plot_report(res.scenario, np.array([r[:12] for r in res.rows], dtype=float).reshape(-1, 12),
                    out, margin=res.params["AVD_MARGIN"] if res.params is not None else 5.0,
                    Ts=res.params["GD_TS"] if res.params is not None else 1.0)
    return summary


def plot_report(scn, a, out: Path, margin: float = 5.0, Ts: float = 1.0) -> None:
    """Fig. 6/8 (path.png) and Fig. 7/9 (xtrack.png) from trajectory columns."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon as MplPolygon

    fig, ax = plt.subplots(figsize=(7, 5.2))
    for i, o in enumerate(scn.obstacles):
        verts = o.vertices if not isinstance(o, Circle) else None
        if verts is not None:
            ax.add_patch(MplPolygon(verts, closed=True, fc="tab:red", ec="darkred", alpha=0.8,
                                    label="Obstacle" if i == 0 else None))
        else:
            ax.add_patch(plt.Circle(o.center, o.radius, fc="tab:red", ec="darkred", alpha=0.8,
                                    label="Obstacle" if i == 0 else None))
        z = inflate_obstacle(o, margin)
        ax.add_patch(MplPolygon(z, closed=True, fill=False, ec="tab:red", ls="--", lw=0.8,
                                label=f"Safety zone ({margin:g} m)" if i == 0 else None))
    px, py = zip(*scn.path)
    ax.plot(px, py, "k--", lw=1.2, label="Desired path")
    air = a[:, 3] > 0.3 if len(a) else np.zeros(0, dtype=bool)
    if air.any():
        ax.plot(a[air, 1], a[air, 2], "b-", lw=1.5, label="Real path")
    ax.plot(*scn.start, "go", ms=8, label="Start point")
    ax.plot(*scn.goal, "r*", ms=12, label="End point")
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
