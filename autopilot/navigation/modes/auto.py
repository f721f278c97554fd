"""AUTO (ArduCopter's ModeAuto): flies the mission. The sequencer (../sequencer.py,
AP_Mission's role) keeps the items' order, the jumps and the DO and CONDITION items;
this module owns what each NAV command does: its `start` (what to fly; True: now in
flight) and its `verify` (is it done?), ModeAuto's *_start / verify_* functions, each
given the NavContext, the sequencer and the item. A command's stage is an AutoStage.

Splines and arcs (docs/contract.md §4.5 "Splines and arcs") are flown as chords of
ArduCopter's curves (autopilot/common/curves.py), one leg each, without a stop.

A new NAV command: its start and verify functions here, registered in NAV_COMMANDS,
and its validation in autopilot/mavlink/items.py.
"""
from __future__ import annotations

import enum
import math

from ...common.events import ItemReached, ItemStarted, Severity, StatusText
from ...common.geometry import Leg
from ...common.messages import FlyLeg
from ...common.modes import Mode
from ...common.curves import arc_exit_vector, arc_points, spline_points
from ...common.mission import (DO_CHANGE_SPEED, NAV_ARC_WAYPOINT, NAV_DELAY, NAV_LAND, NAV_LOITER_TIME,
                               NAV_LOITER_TURNS, NAV_LOITER_UNLIM, NAV_RETURN_TO_LAUNCH, NAV_SPLINE_WAYPOINT,
                               NAV_TAKEOFF, NAV_WAYPOINT, PATH_COMMANDS, command_name, is_condition_command)
from ..context import NavContext
from . import rtl
from .base import FlightMode, NoSubState

CIRCLE_CHORDS = 12      # LOITER_TURNS: the circle flown as this many legs per turn


class AutoStage(enum.Enum):
    """The stage of the NAV command in flight (None before its first)."""
    TAKEOFF = "takeoff"     # a mission started on the ground with a waypoint: its take-off
    LEG = "leg"             # flying to a waypoint (a curve's last chord)
    CURVE = "curve"         # on a spline's or arc's chords before its last
    HOLD = "hold"           # at a waypoint, its hold time (param1)
    APPROACH = "approach"   # flying to a loiter's, circle's or landing's position
    WAIT = "wait"           # loitering there
    CIRCLE = "circle"       # on a LOITER_TURNS circle
    DESCEND = "descend"     # a NAV_LAND's descent


class AutoMode(FlightMode):
    """Entered flying: resume the item it was flying (or from the start, when landed or
    past the end); left: the mission stops where it is."""

    def on_activation(self, ctx: NavContext) -> None:
        seq = ctx.mission
        ctx.clear_no_path()
        if ctx.landed or seq.completed:
            seq.start(ctx, 0, restart=True)
        else:
            seq.start(ctx, seq.index)       # resume the item it was flying

    def on_active(self, ctx: NavContext, done: bool) -> None:
        seq = ctx.mission
        if seq.active:
            seq.update(ctx)
        else:
            super().on_active(ctx, done)

    def on_inactive(self, ctx: NavContext) -> None:
        ctx.mission.stop()

    def sub_state(self, ctx: NavContext) -> enum.Enum:
        st = ctx.mission.stage
        return st if st is not None and ctx.mission.active else NoSubState.NONE


def flying_auto(ctx: NavContext) -> bool:
    return ctx.mode is Mode.AUTO and ctx.armed and not ctx.landed


def replace_mission(ctx: NavContext, items) -> None:
    """Replace the mission. Flying in AUTO, a new mission starts from its first item;
    an empty one (MISSION_COUNT 0, as ArduCopter) lets the item in flight finish,
    then the vehicle holds."""
    seq = ctx.mission
    flying = flying_auto(ctx)
    seq.set_items(items)
    if flying and seq.items:
        ctx.clear_no_path()
        seq.start(ctx, 0, restart=True)
    elif flying and seq.cmd is not None:
        ctx.emit(StatusText("Auto mission changed but failed to restart command", Severity.CRITICAL))


def make_current(ctx: NavContext, index: int) -> bool:
    """Make item `index` current (MISSION_SET_CURRENT, DO_SET_MISSION_CURRENT); flying
    in AUTO, fly to it now, otherwise AUTO starts there."""
    seq = ctx.mission
    if not 0 <= index < len(seq.items):
        return False
    if flying_auto(ctx):
        ctx.clear_no_path()
        ctx.rtl = None
        seq.start(ctx, index)
    else:
        seq.index = index
        seq.loaded = True
        seq.prev_wp = None
        seq.completed = False
    return True


def _seconds(v: float) -> float:
    return 0.0 if math.isnan(v) else max(v, 0.0)


def _leg_done(ctx: NavContext) -> bool:
    return ctx.target_done and isinstance(ctx.target, FlyLeg)


def _alt(ctx, seq, it, keep_dest: bool = False) -> float:
    """The item's altitude, resolved when it starts (ArduCopter's ModeAuto): NaN (altitude
    0 on the wire) keeps, for a waypoint or spline (keep_dest), the previous destination's
    altitude (loc_from_cmd's default_loc), else, and for loiters and circles, the current
    altitude. A target below home (an absolute altitude uploaded before home was known)
    is never flown into the ground: it keeps the altitude too, with a STATUSTEXT."""
    alt = it.alt
    if not math.isnan(alt) and alt < 0.0:
        ctx.emit(StatusText(f"Mission: {seq.index + 1} altitude {alt:.1f} m is below home: altitude kept",
                            Severity.WARNING))
        alt = math.nan
    if math.isnan(alt):
        alt = seq.dest_alt if keep_dest and seq.dest_alt is not None else ctx.m.z
    seq.dest_alt = alt
    return alt


# -- NAV commands: start (True: now in flight) and verify --------------------------------------
def _start_takeoff(ctx, seq, it, i):
    alt = it.alt if not math.isnan(it.alt) else ctx.cfg.takeoff_alt_m
    if ctx.landed:       # from the ground at least 1 m up (ModeAuto::takeoff_start)
        alt = max(alt, ctx.m.z + 1.0)
    ctx.cruise_alt_m = alt
    seq.dest_alt = alt
    seq.prev_wp = None
    seq.join = True
    if ctx.landed or ctx.m.z < alt - 0.5:
        ctx.take_off(alt)
        return True
    return False


def _verify_takeoff(ctx, seq, it):
    return ctx.target_done


def _start_waypoint(ctx, seq, it, i):
    m = ctx.m
    if ctx.landed:   # ArduPilot takes off for a mission that starts with a waypoint
        alt = it.alt if not math.isnan(it.alt) else 0.0
        seq.stage = AutoStage.TAKEOFF
        seq.join = True
        seq.dest_alt = alt if alt > 1 else ctx.cfg.takeoff_alt_m
        ctx.take_off(seq.dest_alt)
        return True
    origin = _origin3(ctx, seq)
    alt = _alt(ctx, seq, it, keep_dest=True)
    if it.has_position:
        wx, wy = it.x, it.y
    else:            # lat = lon = 0: where the last leg ended, or here (ArduPilot)
        wx, wy = seq.prev_wp if seq.prev_wp is not None else (m.x, m.y)
    join, seq.join = seq.join, False
    if join and seq.prev_wp is None:
        # the first leg after a take-off: join the leg ahead (docs/contract.md §5). When
        # the vehicle is already past this waypoint along the next leg, the waypoint
        # counts as passed and the next leg is flown from it, without flying back (a
        # straight one: a curve is flown whole from the waypoint)
        j = seq.next_nav(i)
        if j is not None and seq.items[j].command == NAV_WAYPOINT and \
                seq.items[j].has_position and _seconds(it.param1) == 0:
            nxt = seq.items[j]
            if math.hypot(nxt.x - wx, nxt.y - wy) > 1e-6 and \
                    Leg((wx, wy), (nxt.x, nxt.y)).along(m.x, m.y) > ctx.cfg.goto_hold_m:
                ctx.cruise_alt_m = alt
                seq.prev_wp = (wx, wy)
                ctx.emit(ItemReached(i))
                for k in range(i + 1, j):       # the commands between the two
                    seq.run_do(ctx, k) if not is_condition_command(seq.items[k].command) else seq.skip(ctx, k)
                seq.index = j
                seq.cmd = nxt
                ctx.emit(ItemStarted(j))
                ctx.emit(StatusText(f"Mission: {j + 1} {command_name(nxt.command)}"))
                return _start_waypoint(ctx, seq, nxt, j)
    ctx.cruise_alt_m = alt
    seq.stage = AutoStage.LEG
    seq.until_t = None
    cont, next_xy, next_v, next_z = _continuation(ctx, seq, i, it, (wx, wy, alt), origin)
    ctx.fly_leg(seq.prev_wp, (wx, wy), alt, it.param2, stop_at_end=not cont, next_xy=next_xy,
                next_speed_mps=next_v, next_z_m=next_z)
    return True


def _origin3(ctx, seq):
    """Where a path leg starts (x, y, z): where the last one ended, at its destination's
    altitude, or here (ArduCopter: the previous destination, or the stopping point)."""
    m = ctx.m
    if seq.prev_wp is None:
        return (m.x, m.y, m.z)
    return (seq.prev_wp[0], seq.prev_wp[1], seq.dest_alt if seq.dest_alt is not None else m.z)


def _loc3(it, default):
    """ModeAuto::loc_from_cmd: the item's point, lat/lon 0 and altitude 0 taken from default."""
    x, y = (it.x, it.y) if it.has_position else (default[0], default[1])
    z = it.alt if math.isfinite(it.alt) and it.alt > 0.0 else default[2]
    return (x, y, z)


def _continuation(ctx, seq, i, it, end, origin):
    """(flown on, next_xy, next_speed, next_z) for the leg ending at item i's point `end`
    (x, y, z), flown from `origin`: on without a stop into a waypoint, spline or arc when
    no hold (a curve: towards its first chord's end). Sets seq.exit_vec, the tangent a
    spline after it starts with (ArduCopter: the straight leg, the spline's end tangent)."""
    curve = it.command in (NAV_SPLINE_WAYPOINT, NAV_ARC_WAYPOINT)
    hold = _hold_s(it)
    j = seq.next_nav_cmd(i) if curve else seq.next_nav(i)
    nxt = seq.items[j] if j is not None else None
    seq.exit_vec = None
    if not (hold == 0 and nxt is not None and nxt.command in PATH_COMMANDS):
        return False, None, math.nan, math.nan
    if it.command == NAV_SPLINE_WAYPOINT:
        seq.exit_vec = _spline_exit(seq, i, it, origin, end)
    elif it.command == NAV_ARC_WAYPOINT:
        seq.exit_vec = arc_exit_vector(origin, end, _arc_angle(it))
    else:
        seq.exit_vec = (end[0] - origin[0], end[1] - origin[1], end[2] - origin[2])
    next_xy = (nxt.x, nxt.y) if nxt.has_position else None
    next_z = nxt.alt if math.isfinite(nxt.alt) else end[2]
    if nxt.command != NAV_WAYPOINT and nxt.has_position:
        pts = _curve_points(seq, j, nxt, end, seq.exit_vec, _loc3(nxt, end))
        next_xy, next_z = pts[1][:2], pts[1][2]
    return True, next_xy, _next_leg_speed(ctx, seq, i, j), next_z


def _hold_s(it) -> float:
    """A waypoint's or spline's hold time (param1); an arc has none (param1 is its angle)."""
    return 0.0 if it.command == NAV_ARC_WAYPOINT else _seconds(it.param1)


def _arc_angle(it) -> float:
    return it.param1 if math.isfinite(it.param1) else 0.0


def _spline_exit(seq, i, it, origin, dest):
    """The spline's end tangent (AC_WPNav::set_spline_destination): none after a hold or
    at the end; towards the next point from its origin when a spline follows, else
    along the next leg."""
    j = seq.next_nav_cmd(i) if _seconds(it.param1) == 0 else None
    if j is None:
        return None
    n = seq.items[j]
    nx = _loc3(n, dest)
    base = origin if n.command == NAV_SPLINE_WAYPOINT else dest
    v = (nx[0] - base[0], nx[1] - base[1], nx[2] - base[2])
    return v if any(abs(c) > 1e-9 for c in v) else None


def _curve_points(seq, i, it, origin, v0, dest):
    """The chords' points of spline or arc item i from origin to dest (x, y, z)."""
    if it.command == NAV_ARC_WAYPOINT:
        return arc_points(origin, dest, _arc_angle(it))
    return spline_points(origin, dest, v0, _spline_exit(seq, i, it, origin, dest))


def _start_curve(ctx, seq, it, i):
    """NAV_SPLINE_WAYPOINT, NAV_ARC_WAYPOINT: the curve from where the last leg ended (or
    here) to the item's point, flown as chords without a stop (docs/contract.md §4.5).
    On the ground it takes off first, as a waypoint; a zero-length one is reached at once."""
    if ctx.landed:
        return _start_waypoint(ctx, seq, it, i)
    origin = _origin3(ctx, seq)
    v0 = seq.exit_vec if seq.prev_wp is not None else None
    alt = _alt(ctx, seq, it, keep_dest=True)      # (after the origin: it moves dest_alt)
    dest = (it.x, it.y, alt) if it.has_position else (origin[0], origin[1], alt)
    seq.join = False
    seq.until_t = None
    if math.dist(origin, dest) < 0.05:
        seq.prev_wp = (dest[0], dest[1])
        return False
    pts = _curve_points(seq, i, it, origin, v0, dest)
    tail = _continuation(ctx, seq, i, it, dest, origin)
    seq.curve = [pts, 1, tail]
    _fly_chord(ctx, seq, it)
    return True


def _fly_chord(ctx, seq, it) -> None:
    """The curve's chord seq.curve[1] (from point k - 1 to k), on into the next one; the
    last one ends as the item's leg does."""
    pts, k, tail = seq.curve
    b = pts[k]
    start = seq.prev_wp if k == 1 else pts[k - 1][:2]
    ctx.cruise_alt_m = b[2]
    if k == len(pts) - 1:
        cont, next_xy, next_v, next_z = tail
        seq.stage = AutoStage.LEG
        ctx.fly_leg(start, b[:2], b[2], math.nan, stop_at_end=not cont, next_xy=next_xy,
                    next_speed_mps=next_v, next_z_m=next_z)
        return
    seq.stage = AutoStage.CURVE
    n = pts[k + 1]
    ctx.fly_leg(start, b[:2], b[2], math.nan, stop_at_end=False, next_xy=n[:2], next_z_m=n[2])


def _verify_curve(ctx, seq, it):
    if seq.stage is AutoStage.CURVE:
        if _leg_done(ctx):
            seq.curve[1] += 1
            _fly_chord(ctx, seq, it)
        return False
    return _verify_waypoint(ctx, seq, it)


def _next_leg_speed(ctx, seq, i: int, j: int) -> float:
    """The speed the leg after item i will be flown at, when the DO_CHANGE_SPEED items
    between it and the next NAV item j change it (NaN: unchanged): the leg into i brakes
    to it before the waypoint, so that no leg is flown faster than its speed + 1 m/s."""
    v = math.nan
    for k in range(i + 1, j):
        d = seq.items[k]
        if d.command == DO_CHANGE_SPEED:
            if d.param2 > 0 and math.isfinite(d.param2):
                v = min(d.param2, ctx.cfg.speed_max_mps)
            elif d.param2 == -2:
                v = ctx.cfg.cruise_mps
    return v


def _verify_waypoint(ctx, seq, it):
    if seq.stage is AutoStage.TAKEOFF:
        if ctx.target_done:
            seq.stage = None
            NAV_START[it.command](ctx, seq, it, seq.index)    # airborne now: fly the item itself
        return False
    if seq.stage is AutoStage.LEG:
        if not _leg_done(ctx):
            return False
        seq.prev_wp = ctx.leg_end
        hold = _hold_s(it)
        if hold <= 0:
            return True
        seq.stage = AutoStage.HOLD                 # NAV_WAYPOINT param1: hold there that long
        seq.until_t = ctx.m.t + hold
        ctx.hold_at_end()
        return False
    return seq.stage is AutoStage.HOLD and ctx.m.t >= seq.until_t


def _go_then(ctx, seq, it, then_stage) -> bool:
    """Fly to the item's position (stage 'approach': False), or, when already there,
    hold (stage `then_stage`: True)."""
    m = ctx.m
    seq.prev_wp = None
    x, y = (it.x, it.y) if it.has_position else (m.x, m.y)
    alt = _alt(ctx, seq, it)
    ctx.cruise_alt_m = alt
    seq.stage = AutoStage.APPROACH
    if ctx.go_to(x, y, alt):
        return False
    seq.stage = then_stage
    return True


def _start_loiter_time(ctx, seq, it, i):
    if _go_then(ctx, seq, it, AutoStage.WAIT):
        seq.until_t = ctx.m.t + _seconds(it.param1)
    return True


def _verify_loiter_time(ctx, seq, it):
    if seq.stage is AutoStage.APPROACH:
        if _leg_done(ctx):
            ctx.hold_at_end()
            seq.stage = AutoStage.WAIT
            seq.until_t = ctx.m.t + _seconds(it.param1)
        return False
    return ctx.m.t >= seq.until_t


def _start_loiter_unlim(ctx, seq, it, i):
    _go_then(ctx, seq, it, AutoStage.WAIT)
    return True


def _verify_loiter_unlim(ctx, seq, it):
    if seq.stage is AutoStage.APPROACH and _leg_done(ctx):
        ctx.hold_at_end()
        seq.stage = AutoStage.WAIT
    return False                           # until the mission is moved on


def _start_loiter_turns(ctx, seq, it, i):
    """NAV_LOITER_TURNS: param1 turns around the item's position on a circle of radius
    |param3| (0: CIRCLE_RADIUS), clockwise unless param3 < 0, at CIRCLE_RATE."""
    m = ctx.m
    seq.prev_wp = None
    cx, cy = (it.x, it.y) if it.has_position else (m.x, m.y)
    r = abs(it.param3) if math.isfinite(it.param3) and abs(it.param3) >= 1.0 else ctx.cfg.circle_radius_m
    ccw = math.isfinite(it.param3) and it.param3 < 0
    turns = _seconds(it.param1)
    a0 = math.atan2(m.y - cy, m.x - cx) if math.hypot(m.x - cx, m.y - cy) > 0.1 else 0.0
    n = max(int(math.ceil(turns * CIRCLE_CHORDS)), 1 if turns > 0 else 0)
    step = (2.0 * math.pi / CIRCLE_CHORDS) * (1 if ccw else -1)
    pts = [(cx + r * math.cos(a0 + k * step), cy + r * math.sin(a0 + k * step)) for k in range(n + 1)]
    seq.circle = [pts, 0]
    ctx.leg_speed_mps = max(1.0, r * math.radians(ctx.cfg.circle_rate_dps))
    alt = _alt(ctx, seq, it)
    ctx.cruise_alt_m = alt
    seq.stage = AutoStage.APPROACH
    if not ctx.go_to(pts[0][0], pts[0][1], alt):
        _circle_next(ctx, seq)
    return True


def _circle_next(ctx, seq) -> bool:
    """The next chord of the circle; False when the turns are flown."""
    pts, k = seq.circle
    if k + 1 >= len(pts):
        return False
    seq.stage = AutoStage.CIRCLE
    seq.circle[1] = k + 1
    last = k + 2 >= len(pts)
    ctx.fly_leg(pts[k], pts[k + 1], ctx.cruise_alt_m, math.nan, stop_at_end=last,
                next_xy=None if last else pts[k + 2])
    return True


def _verify_loiter_turns(ctx, seq, it):
    if seq.circle is None:
        return True
    if seq.stage in (AutoStage.APPROACH, AutoStage.CIRCLE) and _leg_done(ctx):
        return not _circle_next(ctx, seq)
    if seq.stage is AutoStage.APPROACH and not isinstance(ctx.target, FlyLeg):
        return not _circle_next(ctx, seq)
    return False


def _start_delay(ctx, seq, it, i):
    """NAV_DELAY: wait param1 s where it is (on the ground: stays there)."""
    seq.prev_wp = None
    if _seconds(it.param1) == 0 and not math.isnan(it.param1) and it.param1 < 0:
        ctx.emit(StatusText("NAV_DELAY at a time of day: unsupported, no delay", Severity.WARNING))
    seq.until_t = ctx.m.t + _seconds(it.param1)
    if not ctx.landed:
        ctx.hold_here()
    return True


def _verify_delay(ctx, seq, it):
    return ctx.m.t >= seq.until_t


def _start_land(ctx, seq, it, i):
    m = ctx.m
    # lat = lon = 0: where it is, which for ArduCopter after a waypoint is that waypoint
    # (its stopping point, the leg flown to a stop); uqh's leg is done within its radius,
    # so the waypoint itself, as a waypoint at 0, 0 takes it
    x, y = (it.x, it.y) if it.has_position else (seq.prev_wp if seq.prev_wp is not None else (m.x, m.y))
    seq.prev_wp = None
    seq.stage = AutoStage.APPROACH
    if ctx.go_to(x, y, ctx.cruise_alt_m if ctx.cruise_alt_m > 0.5 else m.z):
        return True
    seq.stage = AutoStage.DESCEND
    ctx.land_at(*ctx.leg_end)      # already there: its safe point
    return True


def _verify_land(ctx, seq, it):
    if seq.stage is AutoStage.APPROACH:
        if _leg_done(ctx):
            seq.stage = AutoStage.DESCEND
            ctx.land_at(*ctx.leg_end)
        return False
    return ctx.landed


def _start_rtl(ctx, seq, it, i):
    seq.prev_wp = None
    if ctx.landed:
        return False
    rtl.start(ctx)
    return True


def _verify_rtl(ctx, seq, it):
    if ctx.rtl is not None:
        rtl.update(ctx, ctx.target_done)
    return rtl.finished(ctx)


NAV_START = {NAV_TAKEOFF: _start_takeoff, NAV_WAYPOINT: _start_waypoint, NAV_SPLINE_WAYPOINT: _start_curve,
         NAV_ARC_WAYPOINT: _start_curve,
         NAV_LOITER_TIME: _start_loiter_time, NAV_LOITER_UNLIM: _start_loiter_unlim,
         NAV_LOITER_TURNS: _start_loiter_turns, NAV_DELAY: _start_delay, NAV_LAND: _start_land,
         NAV_RETURN_TO_LAUNCH: _start_rtl}
NAV_VERIFY = {NAV_TAKEOFF: _verify_takeoff, NAV_WAYPOINT: _verify_waypoint, NAV_SPLINE_WAYPOINT: _verify_curve,
          NAV_ARC_WAYPOINT: _verify_curve,
          NAV_LOITER_TIME: _verify_loiter_time, NAV_LOITER_UNLIM: _verify_loiter_unlim,
          NAV_LOITER_TURNS: _verify_loiter_turns, NAV_DELAY: _verify_delay, NAV_LAND: _verify_land,
          NAV_RETURN_TO_LAUNCH: _verify_rtl}
# the sequencer's table: NAV command -> (start, verify)
NAV_COMMANDS = {c: (NAV_START[c], NAV_VERIFY[c]) for c in NAV_START}
