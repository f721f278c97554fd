"""RTL (ArduCopter's ModeRTL): climb to RTL_ALT where it is, return to home or the
nearest rally point around the obstacles, loiter RTL_LOIT_TIME, then land (or descend
to RTL_ALT_FINAL and hold). The return's state is an RtlReturn in the context (the
mission's NAV_RETURN_TO_LAUNCH flies the same return)."""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from ..context import After, NavContext
from .base import IDLE, FlightMode, NoSubState


class RtlStage(enum.Enum):
    CLIMB = "climb"        # to the return altitude, where RTL began
    RETURN = "return"      # the leg to the return point
    LOITER = "loiter"      # over it, RTL_LOIT_TIME
    FINAL = "final"        # down to RTL_ALT_FINAL, then hold
    LAND = "land"


@dataclass(slots=True)
class RtlReturn:
    stage: RtlStage
    x_m: float             # the return point (home or a rally point), ENU
    y_m: float
    z_m: float             # the return altitude, ENU
    until_s: float | None = None   # the end of the loiter


def return_point(ctx: NavContext):
    """Home, or the nearest rally point (AP_Rally::calc_best_rally_or_home_location)."""
    m = ctx.m
    hx, hy, _ = ctx.home
    cfg = ctx.cfg
    best = None
    for r in ctx.rally:
        d = math.hypot(r.x - m.x, r.y - m.y)
        if best is None or d < best[0]:
            best = (d, r.x, r.y)
    if best is not None:
        lim = cfg.rally_limit_m
        if lim > 0 and best[0] > lim:
            best = None
        elif cfg.rally_incl_home and math.hypot(hx - m.x, hy - m.y) <= best[0]:
            best = None
    return (best[1], best[2]) if best is not None else (hx, hy)


def return_alt(ctx: NavContext, tx: float, ty: float) -> float:
    """ModeRTL::compute_return_target: RTL_ALT or higher by RTL_CLIMB_MIN, lowered by
    the cone near the target, below the fence's ceiling, never descending (ENU z)."""
    c = ctx.cfg
    m = ctx.m
    hz = ctx.home[2]
    cur = m.z - hz
    alt = max(c.rtl_alt_m, cur + max(0.0, c.rtl_climb_min_m))
    if c.rtl_cone_slope >= 0.5:
        alt = min(alt, max(math.hypot(tx - m.x, ty - m.y) * c.rtl_cone_slope, cur + 2.5))
    f = ctx.fence
    if f.alt_max_enabled():
        alt = min(alt, f.cfg.alt_max_m - f.cfg.margin_m)
    alt = max(alt, cur)
    return alt + hz


def start(ctx: NavContext) -> None:
    m = ctx.m
    tx, ty = return_point(ctx)
    z = return_alt(ctx, tx, ty)
    ctx.rtl = RtlReturn(RtlStage.CLIMB, tx, ty, z)
    ctx.after = After.NOTHING
    ctx.cruise_alt_m = z
    # stop and climb where RTL began (ArduCopter climbs at its stopping point; coming
    # back to where it was keeps it inside a fence it was about to leave), then return
    ctx.hold_at(m.x, m.y, z)


def _loiter(ctx: NavContext, r: RtlReturn) -> None:
    r.stage = RtlStage.LOITER
    r.until_s = ctx.t + ctx.cfg.rtl_loiter_s
    ctx.hold_at(ctx.leg_end[0], ctx.leg_end[1], r.z_m)


def update(ctx: NavContext, done: bool) -> None:
    r = ctx.rtl
    st = r.stage
    if st is RtlStage.CLIMB and done and math.hypot(ctx.m.vx, ctx.m.vy) < 1.0:
        r.stage = RtlStage.RETURN
        if not ctx.go_to(r.x_m, r.y_m, r.z_m):
            _loiter(ctx, r)
    elif st is RtlStage.RETURN and done:
        _loiter(ctx, r)
    elif st is RtlStage.LOITER and ctx.t >= r.until_s:
        final = ctx.cfg.rtl_alt_final_m
        if final > 0:
            r.stage = RtlStage.FINAL
            ctx.hold_at(ctx.leg_end[0], ctx.leg_end[1], ctx.home[2] + final)
        else:
            r.stage = RtlStage.LAND
            ctx.land_at(*ctx.leg_end)


def finished(ctx: NavContext) -> bool:
    r = ctx.rtl
    return r is None or (r.stage is RtlStage.FINAL and ctx.target_done) or \
        (r.stage is RtlStage.LAND and ctx.landed)


class RtlMode(FlightMode):
    allows_arming = False

    def on_activation(self, ctx: NavContext) -> None:
        if ctx.landed:
            ctx.target = IDLE
            return
        start(ctx)

    def on_active(self, ctx: NavContext, done: bool) -> None:
        if ctx.rtl is not None:
            update(ctx, done)
        else:
            super().on_active(ctx, done)

    def sub_state(self, ctx: NavContext) -> enum.Enum:
        return ctx.rtl.stage if ctx.rtl is not None else NoSubState.NONE
