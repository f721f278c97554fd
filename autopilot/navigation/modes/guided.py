"""GUIDED (ArduCopter's ModeGuided): targets sent by the ground station — a position
(flown around the obstacles), a velocity (stopping after GUID_TIMEOUT without a new
one), a yaw — and the take-off command. Entered flying, it holds where it is. Its
sub-mode is the kind of target it flies."""
from __future__ import annotations

import enum
import math

from ...common.events import Severity, StatusText
from ...common.messages import FlyLeg, FlyVelocity, HoldAt, LandAt, TakeOff, YawTarget
from ...common.modes import Mode
from ..context import GUIDED_MIN_ALT_M, After, NavContext
from .base import FlightMode, hold_or_idle

LIMIT_XY_M = 1.0e6              # larger local coordinates are nonsense, refused
LIMIT_V_MPS = 50.0


class GuidedSubMode(enum.Enum):
    """ArduCopter's ModeGuided::SubMode, as far as uqh flies them."""
    IDLE = "idle"          # on the ground
    TAKEOFF = "takeoff"
    WP = "wp"              # a position target: a leg around the obstacles
    VELOCITY = "velocity"
    HOLD = "hold"
    LAND = "land"


_SUB = {TakeOff: GuidedSubMode.TAKEOFF, FlyLeg: GuidedSubMode.WP, FlyVelocity: GuidedSubMode.VELOCITY,
        HoldAt: GuidedSubMode.HOLD, LandAt: GuidedSubMode.LAND}


class GuidedMode(FlightMode):
    def on_activation(self, ctx: NavContext) -> None:
        hold_or_idle(ctx)

    def sub_state(self, ctx: NavContext) -> enum.Enum:
        return _SUB.get(type(ctx.target), GuidedSubMode.IDLE)


def _ok(ctx: NavContext, what: str) -> bool:
    if not ctx.armed or ctx.mode is not Mode.GUIDED or ctx.landed:
        return ctx.refuse(f"{what}: only in GUIDED, flying")
    return True


def fly_to(ctx: NavContext, x: float, y: float, z: float, yaw: YawTarget | None = None) -> bool:
    """Fly to (x, y) ENU at height z (ENU above the origin), around the obstacles;
    a target inside a safety zone is flown to its nearest safe point."""
    if not _ok(ctx, "Guided"):
        return False
    hz = ctx.home[2]
    if not all(math.isfinite(v) for v in (x, y, z)) or abs(x) > LIMIT_XY_M or abs(y) > LIMIT_XY_M:
        return ctx.refuse("Guided: position is not a number in range")
    if z - hz < GUIDED_MIN_ALT_M:
        return ctx.refuse(f"Guided: altitude {z - hz:.1f} m is below the ground")
    if z - hz > 10000:
        return ctx.refuse(f"Guided: altitude {z - hz:.0f} m refused")
    if not ctx.fence.destination_ok(x, y, z - hz, ctx.home):
        return ctx.refuse("Guided: destination outside the fence")
    ctx.clear_no_path()
    ctx.velocity_until = None
    ctx.leg_speed_mps = None
    sx, sy = ctx.safe_point(x, y, (ctx.m.x, ctx.m.y))     # an exit it can reach
    if (sx, sy) != (x, y):
        ctx.emit(StatusText("Guided: target inside a zone: nearest safe point", Severity.WARNING))
    ctx.yaw = yaw
    ctx.go_to(sx, sy, z)
    ctx.after = After.HOLD
    return True


def fly_velocity(ctx: NavContext, vx: float, vy: float, vz: float, yaw: YawTarget | None = None) -> bool:
    """Fly a velocity (ENU m/s; vz 0 keeps the altitude) until GUID_TIMEOUT passes
    without a new one."""
    if not _ok(ctx, "Guided"):
        return False
    if not all(math.isfinite(v) and abs(v) <= LIMIT_V_MPS for v in (vx, vy, vz)):
        return ctx.refuse("Guided: velocity is not a number in range")
    m = ctx.m
    # a velocity into a safety zone brakes instead (what AC_Avoid does in GUIDED)
    U = math.hypot(vx, vy)
    if U > 0.1:
        d = U * U / 6.0 + U
        px, py = m.x + vx / U * d, m.y + vy / U * d
        if ctx.safe_point(px, py) != (px, py):
            ctx.hold_here()
            return ctx.refuse("Guided: velocity into an obstacle zone: stopping")
    ctx.clear_no_path()
    ctx.yaw = yaw
    ctx.target = FlyVelocity(vx, vy, vz, ctx.home[2] + GUIDED_MIN_ALT_M)
    ctx.velocity_until = m.t + ctx.cfg.guided_timeout_s
    ctx.after = After.HOLD
    return True


def set_yaw(ctx: NavContext, yaw: YawTarget) -> bool:
    """A yaw target alone (CONDITION_YAW as a command, or a SET_POSITION_TARGET with
    only yaw given): the position target stays."""
    if not ctx.armed or ctx.landed:
        return ctx.refuse("Yaw: only when flying")
    ctx.yaw = yaw
    return True
