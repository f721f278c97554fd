"""Curved mission legs as ArduCopter shapes them (docs/contract.md §4.5 "Splines and
arcs"): NAV_SPLINE_WAYPOINT's cubic Hermite segment and NAV_ARC_WAYPOINT's circular arc,
in ENU metres (x east, y north, z up above home), and their sampling into the short
chords that AUTO flies (autopilot/navigation/modes/auto.py).

Spline (AC_WPNav::set_spline_destination, SplineCurve): from origin P0 to destination
P1 with tangent vectors V0, V1 (metres per unit of the curve's parameter t in 0..1),
    p(t) = P0 + V0 t + (3 (P1 - P0) - 2 V0 - V1) t^2 + (2 (P0 - P1) + V0 + V1) t^3,
in 3-D (the altitude follows the same cubic). When |V0| + |V1| exceeds
SPLINE_FACTOR |P1 - P0| both are scaled by SPLINE_FACTOR |P1 - P0| / (|V0| + |V1|).

Arc (MAVLink MAV_CMD_NAV_ARC_WAYPOINT): from the previous point A to the item's point B,
turning by param1 degrees in the horizontal plane, clockwise seen from above when
positive; the altitude changes linearly with the distance flown along it.
"""
from __future__ import annotations

import math

SPLINE_FACTOR = 4.0          # SplineCurve: |V0| + |V1| at most this many times |P1 - P0|
CHORD_M = 4.0                # curves are flown as chords of about this length ...
MIN_CHORDS = 4               # ... and at least this many
DENSE = 256                  # parameter steps used to measure a spline's length
ARC_MAX_DEG = 360.0          # |param1| above this is refused at upload (no such arc)


def _sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def _norm(v) -> float:
    return math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])


def spline_coefficients(p0, p1, v0, v1):
    """The cubic's coefficients (c0, c1, c2, c3) of p(t) = c0 + c1 t + c2 t^2 + c3 t^3,
    the tangents scaled down as SplineCurve does when they are long for the segment."""
    v0 = tuple(v0) if v0 is not None else (0.0, 0.0, 0.0)
    v1 = tuple(v1) if v1 is not None else (0.0, 0.0, 0.0)
    vel = _norm(v0) + _norm(v1)
    pos = _norm(_sub(p1, p0)) * SPLINE_FACTOR
    if vel > pos and vel > 0.0:
        f = pos / vel
        v0 = (v0[0] * f, v0[1] * f, v0[2] * f)
        v1 = (v1[0] * f, v1[1] * f, v1[2] * f)
    c2 = tuple(3.0 * (p1[k] - p0[k]) - 2.0 * v0[k] - v1[k] for k in range(3))
    c3 = tuple(2.0 * (p0[k] - p1[k]) + v0[k] + v1[k] for k in range(3))
    return tuple(p0), v0, c2, c3


def spline_point(c, t: float):
    c0, c1, c2, c3 = c
    return tuple(c0[k] + t * (c1[k] + t * (c2[k] + t * c3[k])) for k in range(3))


def spline_tangent(c, t: float):
    """dp/dt at t."""
    _, c1, c2, c3 = c
    return tuple(c1[k] + t * (2.0 * c2[k] + 3.0 * t * c3[k]) for k in range(3))


def spline_points(p0, p1, v0, v1, chord_m: float = CHORD_M):
    """Points of the spline from p0 to p1 (both included), about chord_m apart along it
    (horizontally), at least MIN_CHORDS chords; [p0, p1] for a zero-length one."""
    if _norm(_sub(p1, p0)) < 1e-6:
        return [tuple(p0), tuple(p1)]
    c = spline_coefficients(p0, p1, v0, v1)
    dense = [spline_point(c, k / DENSE) for k in range(DENSE + 1)]
    s = [0.0]
    for a, b in zip(dense, dense[1:]):
        s.append(s[-1] + math.hypot(b[0] - a[0], b[1] - a[1]))
    if s[-1] < 1e-3:               # a vertical spline: its ends
        return [tuple(p0), tuple(p1)]
    n = max(MIN_CHORDS, int(math.ceil(s[-1] / chord_m)))
    out, j = [tuple(p0)], 0
    for k in range(1, n):
        target = s[-1] * k / n
        while s[j + 1] < target:
            j += 1
        f = (target - s[j]) / (s[j + 1] - s[j]) if s[j + 1] > s[j] else 0.0
        a, b = dense[j], dense[j + 1]
        out.append(tuple(a[m] + f * (b[m] - a[m]) for m in range(3)))
    out.append(tuple(p1))
    return out


def arc_geometry(a, b, angle_deg: float):
    """(centre (x, y), radius, start angle, signed sweep) of the arc from a to b turning
    angle_deg (clockwise seen from above when positive; ENU angles are counter-
    clockwise, so the sweep is -angle). None for a straight leg: angle 0, a zero-length
    chord, or a full turn (no circle through two distinct points turns 360 deg)."""
    th = math.radians(angle_deg)
    cx, cy = b[0] - a[0], b[1] - a[1]
    L = math.hypot(cx, cy)
    if L < 1e-6 or abs(th) < 1e-6 or abs(abs(th) - 2.0 * math.pi) < 1e-6:
        return None
    R = L / (2.0 * abs(math.sin(th / 2.0)))
    # the centre sits on the chord's bisector, on the side the vehicle turns to when
    # the arc is less than a half turn (right for clockwise), the other side beyond
    h = (L / 2.0) / math.tan(abs(th) / 2.0)
    side = -1.0 if th > 0 else 1.0          # left normal (-cy, cx) times side
    mx, my = (a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0
    ox, oy = mx + side * h * (-cy / L), my + side * h * (cx / L)
    a0 = math.atan2(a[1] - oy, a[0] - ox)
    return (ox, oy), R, a0, -th


def arc_points(a, b, angle_deg: float, chord_m: float = CHORD_M):
    """Points of the arc from a to b (x, y, z; both included), about chord_m apart, the
    altitude linear in the distance along it; [a, b] when the leg is straight."""
    g = arc_geometry(a, b, angle_deg)
    if g is None:
        return [tuple(a), tuple(b)]
    (ox, oy), R, a0, sweep = g
    n = max(MIN_CHORDS, int(math.ceil(abs(sweep) * R / chord_m)))
    out = [tuple(a)]
    for k in range(1, n):
        f = k / n
        ang = a0 + sweep * f
        out.append((ox + R * math.cos(ang), oy + R * math.sin(ang), a[2] + f * (b[2] - a[2])))
    out.append(tuple(b))
    return out


def arc_exit_vector(a, b, angle_deg: float):
    """The direction the arc leaves b in (3-D, the chord's length long): what a spline
    after it takes as its start tangent (uqh's choice, docs/contract.md §4.5)."""
    g = arc_geometry(a, b, angle_deg)
    d = _sub(b, a)
    if g is None:
        return d
    (ox, oy), R, a0, sweep = g
    ang = a0 + sweep
    s = 1.0 if sweep > 0 else -1.0
    L = _norm(d)
    tx, ty = -math.sin(ang) * s, math.cos(ang) * s
    length = abs(sweep) * R
    return (tx * L, ty * L, d[2] * L / length if length > 0 else 0.0)


def distance_to_polyline(p, pts) -> float:
    """Horizontal distance from p to the polyline pts (the sampled curve)."""
    best = math.inf
    for a, b in zip(pts, pts[1:]):
        dx, dy = b[0] - a[0], b[1] - a[1]
        L2 = dx * dx + dy * dy
        f = 0.0 if L2 <= 0 else min(max(((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / L2, 0.0), 1.0)
        best = min(best, math.hypot(p[0] - a[0] - f * dx, p[1] - a[1] - f * dy))
    return best
