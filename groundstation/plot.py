"""`uqh-gcs plot`: the Fig. 6/7 pictures from a report folder or from a flight.tlog,
drawn as the report draws them: the prediction horizon GD_TS and the safety radius
AVD_MARGIN the flight used (summary.json of the folder, or the PARAM_VALUEs in the
tlog), and the scenario's name (scenario.yaml / summary.json beside it)."""
from __future__ import annotations

import csv
import json
import math
import struct
import sys
from pathlib import Path

import numpy as np

from autopilot.common.frames import GeoOrigin
from autopilot.common.mission import NAV_WAYPOINT
from autopilot.mavlink.items import FENCE, MISSION, Item
from uqh_sitl.api import Scenario, ScenarioError, load_scenario, path_xtrack, plot_report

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
    track, est, items, home, params = read_tlog(path)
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


# the messages a picture needs (MAVLink ids); every other record is skipped unread
_LPN, _NVF, _MII, _HOME, _PARAM = 32, 251, 73, 242, 22
_WANTED = frozenset((_LPN, _NVF, _MII, _HOME, _PARAM))
_LPN_S = struct.Struct("<I6f")          # LOCAL_POSITION_NED: time_boot_ms, x, y, z, vx, vy, vz
_NVF_S = struct.Struct("<If10s")        # NAMED_VALUE_FLOAT: time_boot_ms, value, name


def read_tlog(path: Path, progress: bool | None = None):
    """The track (t, east, north, up, v_east, v_north, v_up), the EKF's cross-track
    estimates {t: xt_est}, the mission and fence items {type: {seq: Item}}, the last
    HOME_POSITION and the parameters of a tlog (8-byte time stamp + MAVLink frame per
    record). The records are walked by their headers and only the few message types a
    picture needs are decoded (the two frequent ones with struct, the rest by pymavlink,
    which checks their CRC): a 100 MB log in seconds (bench/plot_tlog.py), where decoding
    every message took minutes. Bytes that are not a frame are skipped to the next magic."""
    from pymavlink.generator.mavcrc import x25crc

    from autopilot.mavlink.dialect import mav as apm
    try:
        data = path.read_bytes()
    except OSError as e:
        raise GcsError(f"{path}: cannot read ({e.strerror})") from None
    mav = apm.MAVLink(None)
    mav.robust_parsing = True
    track, est, items, home, params = [], {}, {MISSION: {}, FENCE: {}}, None, {}
    n = len(data)
    bar = _progress(n, path, progress)
    i = 0
    lpn, nvf = _LPN_S, _NVF_S
    while i + 8 < n:
        magic = data[i + 8]
        j = i + 8
        if magic == 0xFD:
            if j + 10 > n:
                break
            plen = data[j + 1]
            msgid = data[j + 7] | (data[j + 8] << 8) | (data[j + 9] << 16)
            flen = 12 + plen + (13 if data[j + 2] & 1 else 0)
            p0 = j + 10
        elif magic == 0xFE:
            if j + 6 > n:
                break
            plen = data[j + 1]
            msgid = data[j + 5]
            flen = 8 + plen
            p0 = j + 6
        else:
            # not a record start: on to the byte before the next one that could be a magic
            k = _next_magic(data, i + 9)
            if k < 0:
                break
            i = k - 8
            continue
        if j + flen > n:
            break
        nxt = j + flen
        if msgid in _WANTED:
            # a wanted frame counts only with its CRC (noise can look like a header)
            info = apm.mavlink_map.get(msgid)
            crc = x25crc(data[j + 1:p0 + plen])
            crc.accumulate(bytes((info.crc_extra,)) if info is not None else b"")
            if info is None or crc.crc != (data[p0 + plen] | (data[p0 + plen + 1] << 8)):
                k = _next_magic(data, i + 9)
                if k < 0:
                    break
                i = k - 8
                continue
        elif nxt + 8 < n and data[nxt + 8] != 0xFD and data[nxt + 8] != 0xFE:
            # an unwanted "frame" not followed by a record: noise; on byte by byte
            k = _next_magic(data, i + 9)
            if k < 0:
                break
            i = k - 8
            continue
        if msgid in _WANTED:
            if msgid == _LPN:
                pl = data[p0:p0 + plen].ljust(28, b"\0")
                tb, x, y, z, vx, vy, vz = lpn.unpack_from(pl)
                track.append([tb / 1000.0, y, x, -z, vy, vx, -vz])
            elif msgid == _NVF:
                tb, val, name = nvf.unpack_from(data[p0:p0 + plen].ljust(18, b"\0"))
                if name.rstrip(b"\0") == b"xt_est":
                    est[round(tb / 1000.0, 3)] = val
            else:
                try:
                    m = mav.decode(bytearray(data[j:j + flen]))
                except Exception:
                    m = None
                if m is not None:
                    if msgid == _MII and m.mission_type in items:
                        items[m.mission_type][m.seq] = Item.from_msg(m)
                    elif msgid == _HOME:
                        home = m
                    elif msgid == _PARAM:
                        params[param_name(m.param_id)] = float(m.param_value)
        i = nxt
        if bar is not None and i - bar.n > (1 << 22):
            bar.update(i - bar.n)
    if bar is not None:
        bar.update(n - bar.n)
        bar.close()
    return track, est, items, home, params


def _next_magic(data: bytes, start: int) -> int:
    """The index of the next byte that is a MAVLink magic (0xFD or 0xFE), or -1."""
    a = data.find(b"\xfd", start)
    b = data.find(b"\xfe", start)
    if a < 0:
        return b
    return a if b < 0 or a < b else b


def _progress(n: int, path: Path, progress: bool | None):
    """A progress bar on a terminal for a log over 20 MB (tqdm), else None."""
    if progress is None:
        progress = n > 20_000_000 and sys.stderr.isatty()
    if not progress:
        return None
    from tqdm import tqdm
    return tqdm(total=n, unit="B", unit_scale=True, desc=path.name, leave=False)


def _tlog_name(path: Path) -> str:
    """The scenario's name from the report folder the tlog sits in, else the file's."""
    s = _summary(path.parent)
    if isinstance(s.get("scenario"), str):
        return s["scenario"]
    try:
        return load_scenario(path.parent / "scenario.yaml").name
    except (ScenarioError, OSError):
        return path.name
