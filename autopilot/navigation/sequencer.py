"""The mission sequencer, shaped like ArduPilot's AP_Mission: the items in order, the
current NAV command, and for each command a `start` (what to fly) and a `verify` (is it
done?) (docs/contract.md §4.5).

- A NAV command (id <= MAV_CMD_NAV_LAST) stays current until verified; then
  MISSION_ITEM_REACHED and on to the next one.
- The DO commands standing before a NAV command run when it is reached: those before
  the first CONDITION command at once (before the NAV command starts, so that e.g.
  DO_SET_HOME precedes an RTL and DO_SET_ROI a waypoint); a CONDITION command and the
  DO commands after it while the NAV command flies, each after the condition holds.
  When the NAV command completes first, what is still waiting is dropped (AP_Mission).
- DO_JUMP: jump to its target seq, repeat count times (-1: for ever); the counts start
  again when the mission is started from the beginning ("Mission: N Jump k/n").
- A command uqh cannot fly is skipped when reached ("Skipping invalid cmd #C") and
  counted as reached; every command started is told as "Mission: N <type>".

Indices are the core's: items 0..n-1 (MAVLink's seq is index + 1, converted in
autopilot/mavlink/items.py only; the texts number items as MAVLink does).

A new mission command: a start function (and a verify one for a NAV or CONDITION
command) below, registered in START / VERIFY (or DO, or COND_START / COND_VERIFY), and
its validation in autopilot/mavlink/items.py.
"""
from __future__ import annotations

import math

from ..common.events import ItemReached, ItemStarted, Severity, StatusText
from ..common.geometry import Leg
from ..common.messages import FlyLeg
from ..common.modes import Mode
from ..common.mission import (CONDITION_DELAY, CONDITION_DISTANCE, CONDITION_YAW, DO_CHANGE_SPEED,
                              DO_FENCE_ENABLE, DO_JUMP, DO_LAND_START, DO_SET_HOME, DO_SET_ROI,
                              DO_SET_ROI_LOCATION, DO_SET_ROI_NONE, NAV_DELAY, NAV_LAND, NAV_LOITER_TIME,
                              NAV_LOITER_TURNS, NAV_LOITER_UNLIM, NAV_RETURN_TO_LAUNCH, NAV_SPLINE_WAYPOINT,
                              NAV_TAKEOFF, NAV_WAYPOINT, MissionItem, command_name, is_condition_command,
                              is_nav_command)

MAX_JUMPS = 64          # AP_Mission: jumps followed in one search before giving up
MAX_STEPS = 256         # NAV commands completed at once in one step (a jump loop of them)
CIRCLE_CHORDS = 12      # LOITER_TURNS: the circle flown as this many legs per turn


class MissionSequencer:
    def __init__(self):
        self.items: list[MissionItem] = []
        self.index = 0             # the current NAV command (MISSION_CURRENT)
        self.cmd: MissionItem | None = None   # ... itself (kept when the list is replaced)
        self.active = False        # an item is being flown (AUTO, armed)
        self.completed = False     # flown past the end (AUTO entered again starts over)
        self.stage = None          # the current command's sub-stage
        self.until_t = None        # end of a timed stage (s)
        self.prev_wp = None        # where the last waypoint leg ended: the next leg starts there
        self.join = False          # the next waypoint may join the leg ahead (after a take-off)
        self.pending: list[int] = []   # DO / CONDITION commands waiting on a condition
        self.cond_started = False
        self.cond_until_t = None
        self.jumps: dict[int, int] = {}   # DO_JUMP index -> times run
        self.circle = None         # LOITER_TURNS: [(x, y)] chord points, next index
        self.orphan = False        # the command in flight is no longer in the list
        self.dest_alt = None       # the last NAV destination's altitude: what altitude 0 keeps

    def set_items(self, items) -> None:
        self.items = list(items)
        self.index = 0
        self.active = self.active and self.cmd is not None   # the command in flight may finish
        self.orphan = self.active
        self.prev_wp = None
        self.pending = []
        self.jumps = {}
        self.completed = False

    def stop(self) -> None:
        self.active = False
        self.prev_wp = None
        self.pending = []
        self.circle = None

    # -- running -------------------------------------------------------------------------
    def start(self, nav, index: int, restart: bool = False) -> None:
        """Run from item `index` (restart: from the beginning, jump counts cleared)."""
        if restart:
            self.jumps = {}
            self.join = True
        else:
            self.join = False
        self.active = True
        self.completed = False
        self.orphan = False
        self.prev_wp = None
        self.pending = []
        self.circle = None
        self.dest_alt = None       # (re)started: altitude 0 keeps the current altitude
        nav.leg_speed_mps = None
        nav.rtl = None
        self._advance(nav, index)

    def update(self, nav) -> None:
        """Verify the current NAV command; when complete, on to the next one; meanwhile
        the DO / CONDITION commands waiting behind it."""
        if not self.active or self.cmd is None:
            return
        cmd = self.cmd
        fn = VERIFY.get(cmd.command)
        if fn is None or fn(nav, self, cmd):
            self._complete(nav)
        elif self.pending:
            self._run_pending(nav)

    def _complete(self, nav) -> None:
        if self.orphan:           # its mission was replaced by an empty one: nothing follows
            self._end(nav)
            return
        nav.emit(ItemReached(self.index))
        self.pending = []
        nav.leg_speed_mps = None
        self.circle = None
        if nav.armed and nav.mode is Mode.AUTO:
            self._advance(nav, self.index + 1)
        else:
            self.active = False
            self.index = min(self.index + 1, max(len(self.items) - 1, 0))

    def _next_nav(self, nav, i: int):
        """From item i: (the next NAV command's index or None at the end, [the DO and
        CONDITION commands before it]), following jumps."""
        items = self.items
        dos = []
        jumps = MAX_JUMPS
        while i < len(items):
            it = items[i]
            c = it.command
            if c == DO_JUMP:
                jumps -= 1
                if jumps <= 0:
                    nav.emit(StatusText("Mission: jumps without a NAV command, stopped", Severity.WARNING))
                    return None, dos
                target = int(it.param1) if math.isfinite(it.param1) else -1
                if not 0 <= target < len(items):
                    return None, dos          # an invalid target ends the mission (AP_Mission)
                repeat = it.param2 if math.isfinite(it.param2) else 0
                if repeat < 0:
                    i = target                # repeat for ever
                    continue
                n = self.jumps.get(i, 0)
                if n < repeat:
                    self.jumps[i] = n + 1
                    nav.emit(StatusText(f"Mission: {i + 1} Jump {n + 1}/{int(repeat)}"))
                    i = target
                else:
                    i += 1
                continue
            if is_nav_command(c) and c in START:
                return i, dos
            dos.append(i)          # a DO, CONDITION, or a NAV command uqh cannot fly (skipped in order)
            i += 1
        return None, dos

    def _advance(self, nav, i: int) -> None:
        for _ in range(MAX_STEPS):
            nxt, dos = self._next_nav(nav, i)
            k = next((j for j, d in enumerate(dos) if is_condition_command(self.items[d].command)), len(dos))
            for d in dos[:k]:
                self._do(nav, d)
            if nxt is None:
                self._end(nav)
                return
            it = self.items[nxt]
            self.index = nxt
            self.cmd = it
            self.stage = None
            nav.emit(ItemStarted(nxt))
            nav.emit(StatusText(f"Mission: {nxt + 1} {command_name(it.command)}"))
            if START[it.command](nav, self, it, nxt):
                self.pending = dos[k:]
                self.cond_started = False
                return
            nav.emit(ItemReached(nxt))          # done at once (a take-off already there)
            i = nxt + 1
        nav.emit(StatusText("Mission: NAV commands loop without flying, stopped", Severity.WARNING))
        self._end(nav)

    def _end(self, nav) -> None:
        """Past the end: hold where it is (or disarm on the ground)."""
        self.index = max(len(self.items) - 1, 0)
        self.active = False
        self.completed = True
        self.cmd = None
        self.prev_wp = None
        self.pending = []
        nav.mission_ended()

    def _skip(self, nav, i: int) -> None:
        nav.emit(StatusText(f"Skipping invalid cmd #{self.items[i].command}", Severity.WARNING))
        nav.emit(ItemReached(i))

    def _do(self, nav, i: int) -> None:
        it = self.items[i]
        fn = DO.get(it.command)
        if fn is None:
            self._skip(nav, i)
            return
        nav.emit(StatusText(f"Mission: {i + 1} {command_name(it.command)}"))
        fn(nav, self, it)
        nav.emit(ItemReached(i))

    def _run_pending(self, nav) -> None:
        while self.pending:
            i = self.pending[0]
            it = self.items[i] if i < len(self.items) else None
            if it is None:
                self.pending = []
                return
            if is_condition_command(it.command):
                if it.command not in COND_VERIFY:
                    self._skip(nav, i)
                elif not self.cond_started:
                    self.cond_started = True
                    nav.emit(StatusText(f"Mission: {i + 1} {command_name(it.command)}"))
                    COND_START[it.command](nav, self, it)
                    if not COND_VERIFY[it.command](nav, self, it):
                        return
                    nav.emit(ItemReached(i))
                elif not COND_VERIFY[it.command](nav, self, it):
                    return
                else:
                    nav.emit(ItemReached(i))
                self.cond_started = False
            else:
                self._do(nav, i)
            self.pending.pop(0)

    def next_nav(self, i: int):
        """The index of the first NAV command after item i (not following jumps), or None."""
        for j in range(i + 1, len(self.items)):
            if is_nav_command(self.items[j].command):
                return j
        return None


def _leg_done(nav) -> bool:
    return nav.target_done and isinstance(nav.target, FlyLeg)


def _seconds(v: float) -> float:
    return 0.0 if math.isnan(v) else max(v, 0.0)


def _alt(nav, seq, it, keep_dest: bool = False) -> float:
    """The item's altitude, resolved when it starts (ArduCopter's ModeAuto): NaN (altitude
    0 on the wire) keeps, for a waypoint or spline (keep_dest), the previous destination's
    altitude (loc_from_cmd's default_loc), else, and for loiters and circles, the current
    altitude. A target below home (an absolute altitude uploaded before home was known)
    is never flown into the ground: it keeps the altitude too, with a STATUSTEXT."""
    alt = it.alt
    if not math.isnan(alt) and alt < 0.0:
        nav.emit(StatusText(f"Mission: {seq.index + 1} altitude {alt:.1f} m is below home: altitude kept",
                            Severity.WARNING))
        alt = math.nan
    if math.isnan(alt):
        alt = seq.dest_alt if keep_dest and seq.dest_alt is not None else nav.m.z
    seq.dest_alt = alt
    return alt


# -- NAV commands: start (True: now in flight) and verify --------------------------------------
def _start_takeoff(nav, seq, it, i):
    alt = it.alt if not math.isnan(it.alt) else nav.cfg.takeoff_alt_m
    if nav.landed:       # from the ground at least 1 m up (ModeAuto::takeoff_start)
        alt = max(alt, nav.m.z + 1.0)
    nav.cruise_alt_m = alt
    seq.dest_alt = alt
    seq.prev_wp = None
    seq.join = True
    if nav.landed or nav.m.z < alt - 0.5:
        nav.take_off(alt)
        return True
    return False


def _verify_takeoff(nav, seq, it):
    return nav.target_done


def _start_waypoint(nav, seq, it, i):
    m = nav.m
    if nav.landed:   # ArduPilot takes off for a mission that starts with a waypoint
        alt = it.alt if not math.isnan(it.alt) else 0.0
        seq.stage = "takeoff"
        seq.join = True
        seq.dest_alt = alt if alt > 1 else nav.cfg.takeoff_alt_m
        nav.take_off(seq.dest_alt)
        return True
    alt = _alt(nav, seq, it, keep_dest=True)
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
                    Leg((wx, wy), (nxt.x, nxt.y)).along(m.x, m.y) > nav.cfg.goto_hold_m:
                nav.cruise_alt_m = alt
                seq.prev_wp = (wx, wy)
                nav.emit(ItemReached(i))
                for k in range(i + 1, j):       # the commands between the two
                    seq._do(nav, k) if not is_condition_command(seq.items[k].command) else seq._skip(nav, k)
                seq.index = j
                seq.cmd = nxt
                nav.emit(ItemStarted(j))
                nav.emit(StatusText(f"Mission: {j + 1} {command_name(nxt.command)}"))
                return _start_waypoint(nav, seq, nxt, j)
    nav.cruise_alt_m = alt
    seq.stage = "leg"
    seq.until_t = None
    hold = _seconds(it.param1)
    j = seq.next_nav(i)
    nxt = seq.items[j] if j is not None else None
    cont = hold == 0 and nxt is not None and nxt.command in (NAV_WAYPOINT, NAV_SPLINE_WAYPOINT)
    nav.fly_leg(seq.prev_wp, (wx, wy), alt, it.param2, stop_at_end=not cont,
                next_xy=(nxt.x, nxt.y) if cont and nxt.has_position else None,
                next_speed_mps=_next_leg_speed(nav, seq, i, j) if cont else math.nan,
                next_z_m=(nxt.alt if math.isfinite(nxt.alt) else alt) if cont else math.nan)
    return True


def _next_leg_speed(nav, seq, i: int, j: int) -> float:
    """The speed the leg after item i will be flown at, when the DO_CHANGE_SPEED items
    between it and the next NAV item j change it (NaN: unchanged): the leg into i brakes
    to it before the waypoint, so that no leg is flown faster than its speed + 1 m/s."""
    v = math.nan
    for k in range(i + 1, j):
        d = seq.items[k]
        if d.command == DO_CHANGE_SPEED:
            if d.param2 > 0 and math.isfinite(d.param2):
                v = min(d.param2, nav.cfg.speed_max_mps)
            elif d.param2 == -2:
                v = nav.cfg.cruise_mps
    return v


def _verify_waypoint(nav, seq, it):
    if seq.stage == "takeoff":
        if nav.target_done:
            seq.stage = None
            _start_waypoint(nav, seq, it, seq.index)    # airborne now: fly the waypoint itself
        return False
    if seq.stage == "leg":
        if not _leg_done(nav):
            return False
        seq.prev_wp = nav.leg_end
        hold = _seconds(it.param1)
        if hold <= 0:
            return True
        seq.stage = "hold"                 # NAV_WAYPOINT param1: hold there that long
        seq.until_t = nav.m.t + hold
        nav.hold_at_end()
        return False
    return seq.stage == "hold" and nav.m.t >= seq.until_t


def _go_then(nav, seq, it, then_stage) -> bool:
    """Fly to the item's position (stage 'approach': False), or, when already there,
    hold (stage `then_stage`: True)."""
    m = nav.m
    seq.prev_wp = None
    x, y = (it.x, it.y) if it.has_position else (m.x, m.y)
    alt = _alt(nav, seq, it)
    nav.cruise_alt_m = alt
    seq.stage = "approach"
    if nav.go_to(x, y, alt):
        return False
    seq.stage = then_stage
    return True


def _start_loiter_time(nav, seq, it, i):
    if _go_then(nav, seq, it, "wait"):
        seq.until_t = nav.m.t + _seconds(it.param1)
    return True


def _verify_loiter_time(nav, seq, it):
    if seq.stage == "approach":
        if _leg_done(nav):
            nav.hold_at_end()
            seq.stage = "wait"
            seq.until_t = nav.m.t + _seconds(it.param1)
        return False
    return nav.m.t >= seq.until_t


def _start_loiter_unlim(nav, seq, it, i):
    _go_then(nav, seq, it, "wait")
    return True


def _verify_loiter_unlim(nav, seq, it):
    if seq.stage == "approach" and _leg_done(nav):
        nav.hold_at_end()
        seq.stage = "wait"
    return False                           # until the mission is moved on


def _start_loiter_turns(nav, seq, it, i):
    """NAV_LOITER_TURNS: param1 turns around the item's position on a circle of radius
    |param3| (0: CIRCLE_RADIUS), clockwise unless param3 < 0, at CIRCLE_RATE."""
    m = nav.m
    seq.prev_wp = None
    cx, cy = (it.x, it.y) if it.has_position else (m.x, m.y)
    r = abs(it.param3) if math.isfinite(it.param3) and abs(it.param3) >= 1.0 else nav.cfg.circle_radius_m
    ccw = math.isfinite(it.param3) and it.param3 < 0
    turns = _seconds(it.param1)
    a0 = math.atan2(m.y - cy, m.x - cx) if math.hypot(m.x - cx, m.y - cy) > 0.1 else 0.0
    n = max(int(math.ceil(turns * CIRCLE_CHORDS)), 1 if turns > 0 else 0)
    step = (2.0 * math.pi / CIRCLE_CHORDS) * (1 if ccw else -1)
    pts = [(cx + r * math.cos(a0 + k * step), cy + r * math.sin(a0 + k * step)) for k in range(n + 1)]
    seq.circle = [pts, 0]
    nav.leg_speed_mps = max(1.0, r * math.radians(nav.cfg.circle_rate_dps))
    alt = _alt(nav, seq, it)
    nav.cruise_alt_m = alt
    seq.stage = "approach"
    if not nav.go_to(pts[0][0], pts[0][1], alt):
        _circle_next(nav, seq)
    return True


def _circle_next(nav, seq) -> bool:
    """The next chord of the circle; False when the turns are flown."""
    pts, k = seq.circle
    if k + 1 >= len(pts):
        return False
    seq.stage = "circle"
    seq.circle[1] = k + 1
    last = k + 2 >= len(pts)
    nav.fly_leg(pts[k], pts[k + 1], nav.cruise_alt_m, math.nan, stop_at_end=last,
                next_xy=None if last else pts[k + 2])
    return True


def _verify_loiter_turns(nav, seq, it):
    if seq.circle is None:
        return True
    if seq.stage in ("approach", "circle") and _leg_done(nav):
        return not _circle_next(nav, seq)
    if seq.stage == "approach" and not isinstance(nav.target, FlyLeg):
        return not _circle_next(nav, seq)
    return False


def _start_delay(nav, seq, it, i):
    """NAV_DELAY: wait param1 s where it is (on the ground: stays there)."""
    seq.prev_wp = None
    if _seconds(it.param1) == 0 and not math.isnan(it.param1) and it.param1 < 0:
        nav.emit(StatusText("NAV_DELAY at a time of day: unsupported, no delay", Severity.WARNING))
    seq.until_t = nav.m.t + _seconds(it.param1)
    if not nav.landed:
        nav.hold_here()
    return True


def _verify_delay(nav, seq, it):
    return nav.m.t >= seq.until_t


def _start_land(nav, seq, it, i):
    m = nav.m
    seq.prev_wp = None
    x, y = (it.x, it.y) if it.has_position else (m.x, m.y)
    seq.stage = "approach"
    if nav.go_to(x, y, nav.cruise_alt_m if nav.cruise_alt_m > 0.5 else m.z):
        return True
    seq.stage = "descend"
    nav.land_at(*nav.leg_end)      # already there: its safe point
    return True


def _verify_land(nav, seq, it):
    if seq.stage == "approach":
        if _leg_done(nav):
            seq.stage = "descend"
            nav.land_at(*nav.leg_end)
        return False
    return nav.landed


def _start_rtl(nav, seq, it, i):
    seq.prev_wp = None
    if nav.landed:
        return False
    nav.rtl_start()
    return True


def _verify_rtl(nav, seq, it):
    if nav.rtl is not None:
        nav._rtl_update(nav.target_done)
    return nav.rtl_done()


# -- DO commands (run at once) ----------------------------------------------------------------
def _do_change_speed(nav, seq, it):
    if it.param2 > 0:
        nav.set_speed(it.param2)
    elif it.param2 == -2:
        nav.speed_override = None         # back to WPNAV_SPEED


def _do_set_home(nav, seq, it):
    if it.param1 == 1 or not it.has_position:
        nav.set_home_here()
    else:
        nav.set_home(it.x, it.y, it.alt if not math.isnan(it.alt) else nav.home[2])


def _do_land_start(nav, seq, it):
    pass                                  # a marker: where AUTO jumps to land (DO_LAND_START)


def _do_set_roi(nav, seq, it):
    if it.has_position and not (it.command == DO_SET_ROI and it.param1 == 0):
        nav.set_roi(it.x, it.y)
    else:
        nav.clear_yaw()


def _do_roi_none(nav, seq, it):
    nav.clear_yaw()


def _do_fence_enable(nav, seq, it):
    nav.fence_enable(int(it.param1) if math.isfinite(it.param1) else 1)


# -- CONDITION commands: start, verify -------------------------------------------------------------
def _cond_delay_start(nav, seq, it):
    seq.cond_until_t = nav.m.t + _seconds(it.param1)


def _cond_delay(nav, seq, it):
    return nav.m.t >= seq.cond_until_t


def _cond_distance_start(nav, seq, it):
    pass


def _cond_distance(nav, seq, it):
    """Within param1 m of the current NAV command's destination."""
    tgt = nav.target
    m = nav.m
    if isinstance(tgt, FlyLeg):
        return math.hypot(tgt.x1_m - m.x, tgt.y1_m - m.y) < _seconds(it.param1)
    return True


def _cond_yaw_start(nav, seq, it):
    nav.condition_yaw(it.param1 if math.isfinite(it.param1) else 0.0, it.param2, it.param3 if math.isfinite(it.param3) else 0,
                      it.param4 == 1)


def _cond_yaw(nav, seq, it):
    return nav.yaw_reached()


START = {NAV_TAKEOFF: _start_takeoff, NAV_WAYPOINT: _start_waypoint, NAV_SPLINE_WAYPOINT: _start_waypoint,
         NAV_LOITER_TIME: _start_loiter_time, NAV_LOITER_UNLIM: _start_loiter_unlim,
         NAV_LOITER_TURNS: _start_loiter_turns, NAV_DELAY: _start_delay, NAV_LAND: _start_land,
         NAV_RETURN_TO_LAUNCH: _start_rtl}
VERIFY = {NAV_TAKEOFF: _verify_takeoff, NAV_WAYPOINT: _verify_waypoint, NAV_SPLINE_WAYPOINT: _verify_waypoint,
          NAV_LOITER_TIME: _verify_loiter_time, NAV_LOITER_UNLIM: _verify_loiter_unlim,
          NAV_LOITER_TURNS: _verify_loiter_turns, NAV_DELAY: _verify_delay, NAV_LAND: _verify_land,
          NAV_RETURN_TO_LAUNCH: _verify_rtl}
DO = {DO_CHANGE_SPEED: _do_change_speed, DO_SET_HOME: _do_set_home, DO_LAND_START: _do_land_start,
      DO_SET_ROI_LOCATION: _do_set_roi, DO_SET_ROI: _do_set_roi, DO_SET_ROI_NONE: _do_roi_none,
      DO_FENCE_ENABLE: _do_fence_enable}
COND_START = {CONDITION_DELAY: _cond_delay_start, CONDITION_DISTANCE: _cond_distance_start,
              CONDITION_YAW: _cond_yaw_start}
COND_VERIFY = {CONDITION_DELAY: _cond_delay, CONDITION_DISTANCE: _cond_distance, CONDITION_YAW: _cond_yaw}
