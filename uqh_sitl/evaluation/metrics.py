"""Flight metrics (docs/contract.md §7): the summary.json figures computed from a run's
trajectory and the guidance quantities it recorded."""
from __future__ import annotations

import math

import numpy as np

from ..world.obstacles import World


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
    world = World(scn.obstacles, motion=getattr(scn, "motion", None))
    ts = (np.arange(len(xs)) + 1) * 0.004           # each position's sim time (after its 4 ms step)
    clearance = float(world.clearance(xs, ys, ts).min()) if scn.obstacles and len(xs) else None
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
        # where and how fast the ground was hit (plant.Impact), null without a crash
        "crash": res.crash.as_dict() if getattr(res, "crash", None) is not None else None,
        "min_clearance_m": _r(clearance),
        "xtrack_rms_m": _r(xtrack_rms),
        "path_length_m": _r(float(seg.sum())),
        "flight_time_s": _r(flight_time),
        "sim_time_s": _r(res.sim_time_s),
        "wall_time_s": _r(res.wall_time_s),
        # beyond the required keys (docs/contract.md §7)
        "scenario": scn.name,
        "guidance_law": res.law,
        "gd_ts_s": res.ts_s,                # the settings flown, for `uqh-gcs plot`
        "avd_margin_m": res.margin_m,
        "xtrack_rms_last50_m": _r(xtrack_last50),
        "xtrack_max_m": _r(vmax),
        "time_to_goal_s": _r(res.goal_t - res.move_t) if res.goal_t is not None and res.move_t is not None else None,
        "xtrack_pred_rms_ekf_m": _r(pred[0]),
        "xtrack_pred_rms_raw_m": _r(pred[1]),
        "events": [f"{t:.2f} {text}" for t, text in res.events],
    }
    return out


def _r(v, nd=4):
    return None if v is None or (isinstance(v, float) and not math.isfinite(v)) else round(float(v), nd)


def _prediction_rms(res):
    """RMS error of the Ts-ahead cross-track prediction (Eq. 5), EKF vs raw kinematic,
    against the true eps Ts later on the same leg; airborne path following only."""
    if not res.pred or not res.truth_eps:
        return (None, None)
    Ts = res.ts_s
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
