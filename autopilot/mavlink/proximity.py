"""OBSTACLE_DISTANCE (330) <-> ProximityScan (issue 16), as the MAVLink spec defines it:
`distances[72]` in cm, sector i at `angle_offset + i * increment_f` degrees (positive
clockwise; `increment` in whole degrees when increment_f is 0), in MAV_FRAME_BODY_FRD
from the nose or, in MAV_FRAME_GLOBAL / LOCAL_NED (and frame 0, the default), from
north; `max_distance + 1` = no obstacle in that sector, UINT16_MAX = no reading (and the
sectors beyond the ones used); a value below min_distance is a reading at min_distance.

One decoder for every source: the simulator's rangefinder on the sim link, a companion
computer or a ground station on a GCS link, and `uqh-sitl run` in one process (which
rounds the float fields to float32 as the wire does, so it flies the same numbers).
"""
from __future__ import annotations

import math
import struct

import numpy as np

from ..common.messages import ProximityScan
from .dialect import mav

ID_OBSTACLE_DISTANCE = 330
UNKNOWN_CM = 0xFFFF
N_SECTORS = 72
_F32 = struct.Struct("<f")
_EARTH_FRAMES = {0, mav.MAV_FRAME_GLOBAL, mav.MAV_FRAME_LOCAL_NED}


def _f32(v: float) -> float:
    return _F32.unpack(_F32.pack(v))[0]


def obstacle_distance_fields(t_us: int, ranges_m, min_m: float, max_m: float, increment_deg: float,
                             angle_offset_deg: float = 0.0, sensor_type: int = mav.MAV_DISTANCE_SENSOR_LASER,
                             frame: int = mav.MAV_FRAME_BODY_FRD) -> tuple:
    """The message's fields in pymavlink's encode order from ranges in m (inf: clear, NaN:
    no reading); sectors beyond len(ranges_m) are UINT16_MAX."""
    max_cm = int(round(max_m * 100.0))
    min_cm = int(round(min_m * 100.0))
    r = np.asarray(ranges_m, dtype=float) * 100.0
    with np.errstate(invalid="ignore"):
        cm = np.where(np.isnan(r), UNKNOWN_CM, np.where(~(r <= max_cm), max_cm + 1,
                                                         np.maximum(np.rint(np.nan_to_num(r)), min_cm)))
    d = cm.astype(int).tolist() + [UNKNOWN_CM] * (N_SECTORS - len(cm))
    inc = float(increment_deg)
    return (int(t_us), int(sensor_type), d, min(int(round(inc)), 255), min_cm, max_cm, inc,
            float(angle_offset_deg), int(frame))


def wire_obstacle_distance(fields: tuple) -> tuple:
    """What a receiver decodes of these fields: the float fields as float32."""
    f = list(fields)
    f[6], f[7] = _f32(f[6]), _f32(f[7])
    return tuple(f)


def scan_from_fields(t_s: float, distances, increment: int, min_distance: int, max_distance: int,
                     increment_f: float, angle_offset: float, frame: int) -> ProximityScan | None:
    """-> ProximityScan, or None when the message cannot be a scan (no increment, no
    range, a frame that is neither body nor earth aligned, non-finite angles)."""
    inc = increment_f if increment_f and math.isfinite(increment_f) and increment_f > 0 else float(increment)
    if not (inc > 0.0 and math.isfinite(angle_offset)) or max_distance <= 0 or max_distance == UNKNOWN_CM:
        return None
    if frame != mav.MAV_FRAME_BODY_FRD and frame not in _EARTH_FRAMES:
        return None
    n = min(len(distances), N_SECTORS, int(360.0 / inc + 1e-6))
    max_m = max_distance / 100.0
    min_m = min_distance / 100.0
    c = np.asarray(distances[:n], dtype=float)
    r = np.where(c == UNKNOWN_CM, math.nan, np.where(c > max_distance, math.inf, np.maximum(c, min_distance) / 100.0))
    angles = angle_offset + np.arange(n) * inc
    return ProximityScan(float(t_s), tuple(angles.tolist()), tuple(r.tolist()), min_m, max_m,
                         frame == mav.MAV_FRAME_BODY_FRD)


def scan_from_message(msg, t_s: float) -> ProximityScan | None:
    """A pymavlink OBSTACLE_DISTANCE -> ProximityScan (None: not a usable scan)."""
    try:
        return scan_from_fields(t_s, list(msg.distances), int(msg.increment), int(msg.min_distance),
                                int(msg.max_distance), float(msg.increment_f), float(msg.angle_offset),
                                int(msg.frame))
    except (AttributeError, TypeError, ValueError):
        return None


def encode(fields: tuple):
    """The pymavlink message of obstacle_distance_fields (to pack or send)."""
    return mav.MAVLink_obstacle_distance_message(*fields)
