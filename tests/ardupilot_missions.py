"""ArduPilot's autotest missions (our copies in tests/data/ardupilot/) moved to a vehicle's
home, and ArduCopter's curves for them worked out from the formulas of docs/contract.md
§4.5, independently of autopilot/ (a cubic Hermite per spline, a circle per arc)."""
from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

from autopilot.common.frames import GeoOrigin
from autopilot.mavlink.items import home_item
from groundstation.formats import read_plan

DATA = Path(__file__).resolve().parent / "data" / "ardupilot"
SITL_HOME = (-35.363261, 149.165230, 584.0)     # ArduPilot SITL's default site (a home of 0, 0)
WP, SPLINE, ARC, TAKEOFF = 16, 82, 36, 22
NAV_LAST = 95


def load(name: str):
    """The file's items (item 0 = its home) and its home (lat, lon, alt)."""
    plan = read_plan(DATA / name)
    home = plan.home if (plan.home[0], plan.home[1]) != (0.0, 0.0) else SITL_HOME
    return plan.mission, home


def moved(items, file_home, origin: GeoOrigin):
    """The items with their positions moved from about file_home to about origin (ENU offsets
    kept; altitudes in frame 3 are above home and stay), item 0 the vehicle's home."""
    src = GeoOrigin(*file_home)
    out = [home_item(origin)]
    for it in items[1:]:
        if (it.x, it.y) != (0, 0):
            e, n = src.to_enu(it.lat, it.lon)
            lat, lon = origin.to_latlon(e, n)
            it = replace(it, x=int(round(lat * 1e7)), y=int(round(lon * 1e7)))
        out.append(replace(it, seq=len(out)))
    return out


def enu_points(items, origin: GeoOrigin):
    """seq -> (x, y) of the items with a location, about origin."""
    return {it.seq: origin.to_enu(it.lat, it.lon) for it in items[1:] if (it.x, it.y) != (0, 0)}


# -- ArduCopter's curves -----------------------------------------------------------------------
def hermite(p0, p1, v0, v1, n=400):
    """SplineCurve: p(t) = P0 + V0 t + (3(P1-P0) - 2V0 - V1) t^2 + (2(P0-P1) + V0 + V1) t^3,
    tangents scaled to 4 |P1 - P0| in sum when longer."""
    L = math.dist(p0, p1)
    s = math.sqrt(sum(c * c for c in v0)) + math.sqrt(sum(c * c for c in v1))
    f = 4.0 * L / s if s > 4.0 * L and s > 0 else 1.0
    v0 = [c * f for c in v0]
    v1 = [c * f for c in v1]
    out = []
    for k in range(n + 1):
        t = k / n
        h00, h10, h01, h11 = 2 * t**3 - 3 * t**2 + 1, t**3 - 2 * t**2 + t, -2 * t**3 + 3 * t**2, t**3 - t**2
        out.append(tuple(h00 * p0[i] + h10 * v0[i] + h01 * p1[i] + h11 * v1[i] for i in range(3)))
    return out


def circle_arc(a, b, angle_deg, n=400):
    """MAV_CMD_NAV_ARC_WAYPOINT: from a to b turning angle_deg, clockwise seen from above
    when positive; altitude linear along it."""
    th = math.radians(angle_deg)
    L = math.dist(a[:2], b[:2])
    if abs(th) < 1e-9:
        return [tuple(a[i] + k / n * (b[i] - a[i]) for i in range(3)) for k in range(n + 1)]
    R = L / (2 * abs(math.sin(th / 2)))
    ux, uy = (b[0] - a[0]) / L, (b[1] - a[1]) / L
    h = (L / 2) / math.tan(abs(th) / 2)                  # < 0 beyond a half turn
    rx, ry = (uy, -ux) if th > 0 else (-uy, ux)          # the side it turns to
    cx, cy = (a[0] + b[0]) / 2 + h * rx, (a[1] + b[1]) / 2 + h * ry
    a0 = math.atan2(a[1] - cy, a[0] - cx)
    return [(cx + R * math.cos(a0 - th * k / n), cy + R * math.sin(a0 - th * k / n), a[2] + k / n * (b[2] - a[2]))
            for k in range(n + 1)]


def arducopter_curves(flown, start):
    """{position in `flown`: reference polyline} for the splines and arcs among the NAV items
    in the order flown, each (command, x or None, y or None, z or None, param1); start: where
    the first leg starts (x, y, z). Points are ModeAuto::loc_from_cmd's: lat/lon 0 and
    altitude 0 are the previous destination's. AC_WPNav::set_spline_destination: the origin
    is the previous destination; the start tangent is the previous straight leg (flown on
    without a stop) or the previous spline's end tangent; the end tangent points from the
    origin to the next point when a spline follows, along the next leg otherwise, none
    after a hold or at the end."""
    def resolve(it, default):
        _, x, y, z, _ = it
        return (default[0] if x is None else x, default[1] if y is None else y, default[2] if not z else z)

    out = {}
    prev, prev_origin, prev_cmd, fast, v_end = tuple(start), tuple(start), None, False, (0, 0, 0)
    for k, it in enumerate(flown):
        cmd, p1 = it[0], it[4]
        dest = resolve(it, prev)
        nxt = flown[k + 1] if k + 1 < len(flown) else None
        hold = p1 if cmd in (WP, SPLINE) else 0.0
        v1 = (0, 0, 0)
        if cmd == SPLINE:
            if not fast:
                v0 = (0, 0, 0)
            elif prev_cmd == SPLINE:
                v0 = v_end
            else:
                v0 = tuple(prev[i] - prev_origin[i] for i in range(3))
            if nxt is not None and hold == 0:
                nl = resolve(nxt, dest)
                base = prev if nxt[0] == SPLINE else dest
                v1 = tuple(nl[i] - base[i] for i in range(3))
            out[k] = hermite(prev, dest, v0, v1)
        elif cmd == ARC:
            out[k] = circle_arc(prev, dest, p1)
        v_end = v1
        fast = cmd in (WP, SPLINE, ARC) and hold == 0 and nxt is not None and nxt[0] in (WP, SPLINE, ARC)
        prev_origin, prev, prev_cmd = prev, dest, cmd
    return out


def distance(p, poly) -> float:
    """Horizontal distance from p to the polyline."""
    best = math.inf
    for a, b in zip(poly, poly[1:]):
        dx, dy = b[0] - a[0], b[1] - a[1]
        L2 = dx * dx + dy * dy
        f = 0.0 if L2 == 0 else min(max(((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / L2, 0.0), 1.0)
        best = min(best, math.hypot(p[0] - a[0] - f * dx, p[1] - a[1] - f * dy))
    return best
