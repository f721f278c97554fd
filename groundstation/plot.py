"""`uqh-gcs plot`: the Fig. 6/7 pictures from a report folder or from a flight.tlog,
drawn as the report draws them: the prediction horizon GD_TS and the safety radius
AVD_MARGIN the flight used (summary.json of the folder, or the PARAM_VALUEs in the
tlog), and the scenario's name (scenario.yaml / summary.json beside it)."""
from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

from autopilot.common.frames import GeoOrigin
from autopilot.common.mission import NAV_WAYPOINT
from autopilot.mavlink.items import FENCE, MISSION, Item
from uqh_sitl.report import path_xtrack, plot_report
from uqh_sitl.scenario import Scenario, ScenarioError, load_scenario

from .client import GcsError, origin_of_home
from .formats import Plan, obstacles_of
from .paramproto import param_name

# the parameter table's defaults (autopilot/params.py), for a report that does not say
DEFAULT_GD_TS = 0.5
DEFAULT_AVD_MARGIN = 5.0


def plot(source: Path, out: Path | None = None):
    if source.is_dir():
        return _from_folder(source, out or source)
    if source.is_file():
        return _from_tlog(source, out or source.parent)
    raise GcsError(f"{source}: no such file or folder")


def _summary(folder: Path) -> dict:
    try:
        d = json.loads((folder / "summary.json").read_text())
        return d if isinstance(d, dict) else {}
    except (OSError, ValueError):
        return {}


def _figure(d: dict, key: str, default: float, what: str, warn) -> float:
    v = d.get(key)
    if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v):
        return float(v)
    warn(f"{what} not in the report: drawn with the default {default:g}")
    return default


def _warn(text):
    import sys
    print(f"uqh-gcs: note: {text}", file=sys.stderr)


def _from_folder(folder: Path, out: Path, warn=_warn):
    traj, scn_file = folder / "trajectory.csv", folder / "scenario.yaml"
    if not traj.exists() or not scn_file.exists():
        raise GcsError(f"{folder}: not a report folder (needs trajectory.csv and scenario.yaml)")
    try:
        scn = load_scenario(scn_file)
    except ScenarioError as e:
        raise GcsError(f"{folder}: {e}") from None
    summary = _summary(folder)
    if isinstance(summary.get("scenario"), str):
        scn.name = summary["scenario"]
    ts = _figure(summary, "gd_ts_s", DEFAULT_GD_TS, "GD_TS (gd_ts_s)", warn)
    margin = _figure(summary, "avd_margin_m", DEFAULT_AVD_MARGIN, "AVD_MARGIN (avd_margin_m)", warn)
    with open(traj) as f:
        rows = list(csv.reader(f))[1:]
    try:
        a = np.array([[float(v) for v in r[:12]] for r in rows]).reshape(-1, 12)
    except ValueError:
        raise GcsError(f"{traj}: not a trajectory (non-numeric value)") from None
    if not len(a):
        raise GcsError(f"{traj}: no rows to draw")
    out.mkdir(parents=True, exist_ok=True)
    crash = summary.get("crash")       # marked on the path when it is one (docs/contract.md §7)
    if not (isinstance(crash, dict) and all(isinstance(crash.get(k), (int, float)) for k in ("t_s", "x_m", "y_m"))):
        crash = None
    plot_report(scn, a, out, margin=margin, Ts=ts, crash=crash)
    return [out / "path.png", out / "xtrack.png"]


def _from_tlog(path: Path, out: Path, warn=_warn):
    import os
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil
    try:
        log = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    except Exception as e:
        raise GcsError(f"{path}: cannot read as a tlog ({e.__class__.__name__})") from None
    track, est, items, home, params = [], {}, {MISSION: {}, FENCE: {}}, None, {}
    t_sim = 0.0
    while True:
        try:
            m = log.recv_match()
        except Exception:
            break
        if m is None:
            break
        t = m.get_type()
        if hasattr(m, "time_boot_ms"):
            t_sim = m.time_boot_ms / 1000.0
        if t == "LOCAL_POSITION_NED":
            track.append([t_sim, m.y, m.x, -m.z, m.vy, m.vx, -m.vz])
        elif t == "NAMED_VALUE_FLOAT" and m.name.rstrip("\0") == "xt_est":
            est[round(t_sim, 3)] = m.value
        elif t == "MISSION_ITEM_INT" and m.mission_type in items:
            items[m.mission_type][m.seq] = Item.from_msg(m)
        elif t == "HOME_POSITION":
            home = m
        elif t == "PARAM_VALUE":
            params[param_name(m.param_id)] = float(m.param_value)
    if not track:
        raise GcsError(f"{path}: no LOCAL_POSITION_NED in the log")
    if home is not None:
        origin = origin_of_home(home)
    else:
        origin = (0.0, 0.0, 0.0)
    mission = [items[MISSION][k] for k in sorted(items[MISSION])]
    fence = [items[FENCE][k] for k in sorted(items[FENCE])]
    plan = Plan(mission, fence, origin)
    o = GeoOrigin(*origin)
    wps = [o.to_enu(it.lat, it.lon) for it in mission[1:] if it.command == NAV_WAYPOINT]
    path_pts = wps if len(wps) >= 2 else [tuple(track[0][1:3]), tuple(track[-1][1:3])]
    scn = Scenario(name=_tlog_name(path), start=tuple(track[0][1:3]), path=path_pts, obstacles=obstacles_of(plan))
    ts = _figure({"GD_TS": params.get("GD_TS")}, "GD_TS", DEFAULT_GD_TS, "GD_TS (no PARAM_VALUE in the tlog)", warn)
    margin = _figure({"AVD_MARGIN": params.get("AVD_MARGIN")}, "AVD_MARGIN", DEFAULT_AVD_MARGIN,
                     "AVD_MARGIN (no PARAM_VALUE in the tlog)", warn)
    a = np.zeros((len(track), 12))
    a[:, :7] = np.array(track)
    a[:, 10] = path_xtrack(path_pts, a[:, 1], a[:, 2])
    keys = sorted(est)
    for i, row in enumerate(a):
        j = np.searchsorted(keys, row[0], side="right") - 1 if keys else -1
        a[i, 11] = est[keys[j]] if j >= 0 else row[10]
    out.mkdir(parents=True, exist_ok=True)
    plot_report(scn, a, out, margin=margin, Ts=ts)
    return [out / "path.png", out / "xtrack.png"]


def _tlog_name(path: Path) -> str:
    """The scenario's name from the report folder the tlog sits in, else the file's."""
    s = _summary(path.parent)
    if isinstance(s.get("scenario"), str):
        return s["scenario"]
    try:
        return load_scenario(path.parent / "scenario.yaml").name
    except (ScenarioError, OSError):
        return path.name
