"""The report folder (docs/contract.md §7): trajectory.csv, summary.json, scenario.yaml,
path.png, xtrack.png. Metrics are in metrics.py, pictures in plots.py."""
from __future__ import annotations

import csv
import json
import os
from pathlib import Path

import numpy as np
import yaml

from autopilot.common.geometry import Circle

from ..world.motion import centre_of

from .metrics import path_xtrack, summarize  # noqa: F401 (path_xtrack: the report's public name)
from .plots import plot_report

COLUMNS = ["t", "x_east", "y_north", "z_up", "vx", "vy", "vz", "roll", "pitch", "yaw",
           "xtrack", "xtrack_est", "mode", "motor1", "motor2", "motor3", "motor4"]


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
           "path": _path_entries(scn), "duration": scn.duration,
           "obstacles": [_obstacle_entry(o, scn.is_known(i), getattr(scn, "motion", {}).get(i))
                         for i, o in enumerate(scn.obstacles)]}
    tmp = out / ".scenario.yaml.tmp"
    tmp.write_text(yaml.safe_dump(geo, sort_keys=False))
    os.replace(tmp, out / "scenario.yaml")
    if plots:
        plot_report(res.scenario, np.array([r[:12] for r in res.rows], dtype=float).reshape(-1, 12),
                    out, margin=res.margin_m, Ts=res.ts_s, crash=summary["crash"],
                    sensed_points=getattr(res, "sensed_points", ()), sensed_shapes=getattr(res, "sensed_shapes", ()))
    return summary


def _obstacle_entry(o, known: bool, motion=None) -> dict:
    """An obstacle as the scenario format writes it (`known: false` and a motion kept)."""
    e = {"circle": {"center": list(o.center), "radius": o.radius}} if isinstance(o, Circle) \
        else {"polygon": [list(v) for v in o.vertices]}
    if not known:
        e["known"] = False
    if motion is not None and motion.ends is None:
        e["velocity_mps"] = list(motion.velocity_mps)
    elif motion is not None:
        cx, cy = centre_of(o)
        e["path"] = [[cx + dx, cy + dy] for dx, dy in motion.ends]
        e["speed_mps"] = motion.speed_mps
    return e


def _path_entries(scn) -> list:
    """The path as the scenario format writes it (docs/contract.md §6): [x, y], or
    [x, y, alt] with a waypoint altitude, or {xy, alt, speed} with a waypoint speed."""
    out = []
    for i, p in enumerate(scn.path):
        a = scn.path_alt[i] if i < len(scn.path_alt) else None
        v = scn.path_speed[i] if i < len(scn.path_speed) else None
        if v is not None:
            out.append({"xy": list(p), **({"alt": a} if a is not None else {}), "speed": v})
        elif a is not None:
            out.append([*p, a])
        else:
            out.append(list(p))
    return out
