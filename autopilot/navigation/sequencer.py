"""The mission sequencer, shaped like ArduPilot's AP_Mission: the items in order, the
current NAV command, the jumps, and the DO and CONDITION commands (docs/contract.md
§4.5). What each NAV command flies — its `start` and `verify` — is AUTO's
(modes/auto.py), handed in as a table {command: (start, verify)}.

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

A new DO or CONDITION command: a function below (a start and a verify for a CONDITION
command), registered in DO (or COND_START / COND_VERIFY), and its validation in
autopilot/mavlink/items.py; a new NAV command goes to modes/auto.py.
"""
from __future__ import annotations

import math

from ..common.events import ItemReached, ItemStarted, Severity, StatusText
from ..common.messages import FlyLeg
from ..common.modes import Mode
from ..common.mission import (CONDITION_DELAY, CONDITION_DISTANCE, CONDITION_YAW, DO_CHANGE_SPEED,
                              DO_FENCE_ENABLE, DO_JUMP, DO_LAND_START, DO_SET_HOME, DO_SET_ROI,
                              DO_SET_ROI_LOCATION, DO_SET_ROI_NONE, MissionItem, command_name,
                              is_condition_command, is_nav_command, yaw_is_relative)

MAX_JUMPS = 64          # AP_Mission: jumps followed in one search before giving up
MAX_STEPS = 256         # NAV commands completed at once in one step (a jump loop of them)


class MissionSequencer:
    def __init__(self, nav_commands=None):
        self.nav_commands = dict(nav_commands or {})   # NAV command -> (start, verify): AUTO's
        self.items: list[MissionItem] = []
        self.index = 0             # the current NAV command (MISSION_CURRENT)
        self.loaded = False        # a NAV command is loaded: started, or made current, since the upload
        self.cmd: MissionItem | None = None   # ... itself (kept when the list is replaced)
        self.active = False        # an item is being flown (AUTO, armed)
        self.completed = False     # flown past the end (AUTO entered again starts over)
        self.stage = None          # the current command's stage (modes.auto.AutoStage)
        self.until_t = None        # end of a timed stage (s)
        self.prev_wp = None        # where the last waypoint leg ended: the next leg starts there
        self.join = False          # the next waypoint may join the leg ahead (after a take-off)
        self.pending: list[int] = []   # DO / CONDITION commands waiting on a condition
        self.cond_started = False
        self.cond_until_t = None
        self.jumps: dict[int, int] = {}   # DO_JUMP index -> times run
        self.circle = None         # LOITER_TURNS: [(x, y)] chord points, next index
        self.curve = None          # a spline's or arc's chords: [[(x, y, z)], the chord flown]
        self.exit_vec = None       # the last path leg's end tangent (ENU m) when flown on without a stop
        self.orphan = False        # the command in flight is no longer in the list
        self.dest_alt = None       # the last NAV destination's altitude: what altitude 0 keeps

    def set_items(self, items) -> None:
        self.items = list(items)
        self.index = 0
        self.active = self.active and self.cmd is not None   # the command in flight may finish
        self.loaded = self.active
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
        self.curve = None

    # -- running -------------------------------------------------------------------------
    def start(self, ctx, index: int, restart: bool = False) -> None:
        """Run from item `index` (restart: from the beginning, jump counts cleared)."""
        if restart:
            self.jumps = {}
            self.join = True
        else:
            self.join = False
        self.active = True
        self.loaded = True
        self.completed = False
        self.orphan = False
        self.prev_wp = None
        self.pending = []
        self.circle = None
        self.dest_alt = None       # (re)started: altitude 0 keeps the current altitude
        ctx.leg_speed_mps = None
        ctx.rtl = None
        self._advance(ctx, index)

    def update(self, ctx) -> None:
        """Verify the current NAV command; when complete, on to the next one; meanwhile
        the DO / CONDITION commands waiting behind it."""
        if not self.active or self.cmd is None:
            return
        cmd = self.cmd
        fns = self.nav_commands.get(cmd.command)
        if fns is None or fns[1](ctx, self, cmd):
            self._complete(ctx)
        elif self.pending:
            self._run_pending(ctx)

    def _complete(self, ctx) -> None:
        if self.orphan:           # its mission was replaced by an empty one: nothing follows
            self._end(ctx)
            return
        ctx.emit(ItemReached(self.index))
        self.pending = []
        ctx.leg_speed_mps = None
        self.circle = None
        if ctx.armed and ctx.mode is Mode.AUTO:
            self._advance(ctx, self.index + 1)
        else:
            self.active = False
            self.index = min(self.index + 1, max(len(self.items) - 1, 0))

    def _next_nav(self, ctx, i: int):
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
                    ctx.emit(StatusText("Mission: jumps without a NAV command, stopped", Severity.WARNING))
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
                    ctx.emit(StatusText(f"Mission: {i + 1} Jump {n + 1}/{int(repeat)}"))
                    i = target
                else:
                    i += 1
                continue
            if is_nav_command(c) and c in self.nav_commands:
                return i, dos
            dos.append(i)          # a DO, CONDITION, or a NAV command uqh cannot fly (skipped in order)
            i += 1
        return None, dos

    def _advance(self, ctx, i: int) -> None:
        for _ in range(MAX_STEPS):
            nxt, dos = self._next_nav(ctx, i)
            k = next((j for j, d in enumerate(dos) if is_condition_command(self.items[d].command)), len(dos))
            for d in dos[:k]:
                self.run_do(ctx, d)
            if nxt is None:
                self._end(ctx)
                return
            it = self.items[nxt]
            self.index = nxt
            self.cmd = it
            self.stage = None
            ctx.emit(ItemStarted(nxt))
            ctx.emit(StatusText(f"Mission: {nxt + 1} {command_name(it.command)}"))
            if self.nav_commands[it.command][0](ctx, self, it, nxt):
                self.pending = dos[k:]
                self.cond_started = False
                return
            ctx.emit(ItemReached(nxt))          # done at once (a take-off already there)
            i = nxt + 1
        ctx.emit(StatusText("Mission: NAV commands loop without flying, stopped", Severity.WARNING))
        self._end(ctx)

    def _end(self, ctx) -> None:
        """Past the end: hold where it is (or disarm on the ground)."""
        self.index = max(len(self.items) - 1, 0)
        self.active = False
        self.completed = True
        self.cmd = None
        self.prev_wp = None
        self.pending = []
        ctx.mission_ended()

    def skip(self, ctx, i: int) -> None:
        ctx.emit(StatusText(f"Skipping invalid cmd #{self.items[i].command}", Severity.WARNING))
        ctx.emit(ItemReached(i))

    def run_do(self, ctx, i: int) -> None:
        it = self.items[i]
        fn = DO.get(it.command)
        if fn is None:
            self.skip(ctx, i)
            return
        ctx.emit(StatusText(f"Mission: {i + 1} {command_name(it.command)}"))
        fn(ctx, self, it)
        ctx.emit(ItemReached(i))

    def _run_pending(self, ctx) -> None:
        while self.pending:
            i = self.pending[0]
            it = self.items[i] if i < len(self.items) else None
            if it is None:
                self.pending = []
                return
            if is_condition_command(it.command):
                if it.command not in COND_VERIFY:
                    self.skip(ctx, i)
                elif not self.cond_started:
                    self.cond_started = True
                    ctx.emit(StatusText(f"Mission: {i + 1} {command_name(it.command)}"))
                    COND_START[it.command](ctx, self, it)
                    if not COND_VERIFY[it.command](ctx, self, it):
                        return
                    ctx.emit(ItemReached(i))
                elif not COND_VERIFY[it.command](ctx, self, it):
                    return
                else:
                    ctx.emit(ItemReached(i))
                self.cond_started = False
            else:
                self.run_do(ctx, i)
            self.pending.pop(0)

    def next_nav_cmd(self, i: int):
        """The NAV command that will follow item i (AP_Mission::get_next_nav_cmd): jumps
        followed while they have repeats left, their counts not moved; None at the end."""
        j, jumps = i + 1, MAX_JUMPS
        while 0 <= j < len(self.items) and jumps > 0:
            it = self.items[j]
            if it.command == DO_JUMP:
                jumps -= 1
                target = int(it.param1) if math.isfinite(it.param1) else -1
                repeat = it.param2 if math.isfinite(it.param2) else 0
                if not 0 <= target < len(self.items):
                    return None
                j = target if repeat < 0 or self.jumps.get(j, 0) < repeat else j + 1
                continue
            if is_nav_command(it.command) and it.command in self.nav_commands:
                return j
            j += 1
        return None

    def next_nav(self, i: int):
        """The index of the first NAV command after item i (not following jumps), or None."""
        for j in range(i + 1, len(self.items)):
            if is_nav_command(self.items[j].command):
                return j
        return None


def _seconds(v: float) -> float:
    return 0.0 if math.isnan(v) else max(v, 0.0)


# -- DO commands (run at once) ----------------------------------------------------------------
def _do_change_speed(ctx, seq, it):
    if it.param2 > 0:
        ctx.set_speed(it.param2)
    elif it.param2 == -2:
        ctx.speed_override = None         # back to WPNAV_SPEED


def _do_set_home(ctx, seq, it):
    if it.param1 == 1 or not it.has_position:
        ctx.set_home_here()
    else:
        ctx.set_home(it.x, it.y, it.alt if not math.isnan(it.alt) else ctx.home[2])


def _do_land_start(ctx, seq, it):
    pass                                  # a marker: where AUTO jumps to land (DO_LAND_START)


def _do_set_roi(ctx, seq, it):
    if it.has_position and not (it.command == DO_SET_ROI and it.param1 == 0):
        ctx.set_roi(it.x, it.y)
    else:
        ctx.clear_yaw()


def _do_roi_none(ctx, seq, it):
    ctx.clear_yaw()


def _do_fence_enable(ctx, seq, it):
    ctx.fence_enable(int(it.param1) if math.isfinite(it.param1) else 1)


# -- CONDITION commands: start, verify -------------------------------------------------------------
def _cond_delay_start(ctx, seq, it):
    seq.cond_until_t = ctx.m.t + _seconds(it.param1)


def _cond_delay(ctx, seq, it):
    return ctx.m.t >= seq.cond_until_t


def _cond_distance_start(ctx, seq, it):
    pass


def _cond_distance(ctx, seq, it):
    """Within param1 m of the current NAV command's destination."""
    tgt = ctx.target
    m = ctx.m
    if isinstance(tgt, FlyLeg):
        return math.hypot(tgt.x1_m - m.x, tgt.y1_m - m.y) < _seconds(it.param1)
    return True


def _cond_yaw_start(ctx, seq, it):
    ctx.condition_yaw(it.param1 if math.isfinite(it.param1) else 0.0, it.param2, it.param3 if math.isfinite(it.param3) else 0,
                      yaw_is_relative(it.param4))


def _cond_yaw(ctx, seq, it):
    return ctx.yaw_reached()


DO = {DO_CHANGE_SPEED: _do_change_speed, DO_SET_HOME: _do_set_home, DO_LAND_START: _do_land_start,
      DO_SET_ROI_LOCATION: _do_set_roi, DO_SET_ROI: _do_set_roi, DO_SET_ROI_NONE: _do_roi_none,
      DO_FENCE_ENABLE: _do_fence_enable}
COND_START = {CONDITION_DELAY: _cond_delay_start, CONDITION_DISTANCE: _cond_distance_start,
              CONDITION_YAW: _cond_yaw_start}
COND_VERIFY = {CONDITION_DELAY: _cond_delay, CONDITION_DISTANCE: _cond_distance, CONDITION_YAW: _cond_yaw}
