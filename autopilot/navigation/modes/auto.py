"""AUTO (ArduCopter's ModeAuto): flies the mission. The sequencer (../sequencer.py,
AP_Mission's role) keeps the items' order, the jumps and the DO and CONDITION items;
this module owns what each NAV command does: its `start` (what to fly; True: now in
flight) and its `verify` (is it done?), ModeAuto's *_start / verify_* functions, each
given the NavContext, the sequencer and the item. A command's stage is an AutoStage.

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
from ...common.mission import (DO_CHANGE_SPEED, NAV_DELAY, NAV_LAND, NAV_LOITER_TIME, NAV_LOITER_TURNS,
                               NAV_LOITER_UNLIM, NAV_RETURN_TO_LAUNCH, NAV_SPLINE_WAYPOINT, NAV_TAKEOFF,
                               NAV_WAYPOINT, command_name, is_condition_command)
from ..context import NavContext
from . import rtl
from .base import FlightMode, NoSubState

CIRCLE_CHORDS = 12      # LOITER_TURNS: the circle flown as this many legs per turn


class AutoStage(enum.Enum):
    """The stage of the NAV command in flight (None before its first)."""
    TAKEOFF = "takeoff"     # a mission started on the ground with a waypoint: its take-off
    LEG = "leg"             # flying to a waypoint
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
    alt = _alt(ctx, seq, it, keep_dest=True)
    if it.has_position:
        wx, wy = it.x, it.y
    else:            # lat = lon = 0: where the last leg ended, or here (ArduPilot)
        wx, wy = seq.prev_wp if seq.prev_wp is not None else (m.x, m.y)
    join, seq.join = seq.join, False
    if join and seq.prev_wp is None:
        # the first leg after a take-off: join the leg ahead (docs/contract.md §5). When
        # the vehicle is already past this waypoint along the next leg, the waypoint
        # counts as passed and the next leg is flown from it, without flying back.
        j = seq.next_nav(i)
        if j is not None and seq.items[j].command in (NAV_WAYPOINT, NAV_SPLINE_WAYPOINT) and \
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
    hold = _seconds(it.param1)
    j = seq.next_nav(i)
    nxt = seq.items[j] if j is not None else None
    cont = hold == 0 and nxt is not None and nxt.command in (NAV_WAYPOINT, NAV_SPLINE_WAYPOINT)
    ctx.fly_leg(seq.prev_wp, (wx, wy), alt, it.param2, stop_at_end=not cont,
                next_xy=(nxt.x, nxt.y) if cont and nxt.has_position else None,
                next_speed_mps=_next_leg_speed(ctx, seq, i, j) if cont else math.nan,
                next_z_m=(nxt.alt if math.isfinite(nxt.alt) else alt) if cont else math.nan)
    return True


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
            _start_waypoint(ctx, seq, it, seq.index)    # airborne now: fly the waypoint itself
        return False
    if seq.stage is AutoStage.LEG:
        if not _leg_done(ctx):
            return False
        seq.prev_wp = ctx.leg_end
        hold = _seconds(it.param1)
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


NAV_START = {NAV_TAKEOFF: _start_takeoff, NAV_WAYPOINT: _start_waypoint, NAV_SPLINE_WAYPOINT: _start_waypoint,
         NAV_LOITER_TIME: _start_loiter_time, NAV_LOITER_UNLIM: _start_loiter_unlim,
         NAV_LOITER_TURNS: _start_loiter_turns, NAV_DELAY: _start_delay, NAV_LAND: _start_land,
         NAV_RETURN_TO_LAUNCH: _start_rtl}
NAV_VERIFY = {NAV_TAKEOFF: _verify_takeoff, NAV_WAYPOINT: _verify_waypoint, NAV_SPLINE_WAYPOINT: _verify_waypoint,
          NAV_LOITER_TIME: _verify_loiter_time, NAV_LOITER_UNLIM: _verify_loiter_unlim,
          NAV_LOITER_TURNS: _verify_loiter_turns, NAV_DELAY: _verify_delay, NAV_LAND: _verify_land,
          NAV_RETURN_TO_LAUNCH: _verify_rtl}
# the sequencer's table: NAV command -> (start, verify)
NAV_COMMANDS = {c: (NAV_START[c], NAV_VERIFY[c]) for c in NAV_START}
