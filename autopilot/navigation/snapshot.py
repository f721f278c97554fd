"""The navigator's public status: one frozen NavSnapshot per step (docs/architecture.md),
for the endpoint and reports to read instead of the navigator's attributes; and
telemetry's NavStatus, built from the same state."""
from __future__ import annotations

import enum
from dataclasses import dataclass

from ..common.messages import FlyLeg, LandAt, NavStatus, NavTarget, TakeOff, YawTarget
from ..common.modes import LandedState, Mode
from .modes import MODES


@dataclass(frozen=True, slots=True)
class NavSnapshot:
    t_s: float | None          # the step's sim time (None: no step yet)
    mode: Mode
    sub_state: enum.Enum       # the mode's stage: AutoStage, RtlStage, GuidedSubMode or NoSubState
    armed: bool
    landed: bool
    target: NavTarget          # what guidance flies
    leg: FlyLeg | None         # the leg flown (None: not flying a leg)
    yaw: YawTarget | None      # the nose, when not the course
    mission_index: int         # the current mission item (core index, 0-based)
    mission_count: int
    mission_active: bool
    mission_loaded: bool       # started or made current since the upload (MISSION_CURRENT: 0 if not)
    home: tuple                # (x, y, z) ENU m
    speed_mps: float           # the speed commanded now
    no_path: bool
    failsafe_gcs: bool
    failsafe_battery: int      # 0 none, 1 low, 2 critical
    failsafe_ekf: bool
    fence_breaches: int        # bitmask as FENCE_TYPE


def snapshot_of(nav) -> NavSnapshot:
    c = nav.ctx
    tgt = c.target
    fs = nav.failsafes
    seq = nav.seq
    return NavSnapshot(c.t, nav.mode, MODES[nav.mode].sub_state(c), nav.armed, nav.landed, tgt,
                       tgt if isinstance(tgt, FlyLeg) else None, c.yaw, seq.index, len(seq.items), seq.active,
                       seq.loaded, nav.home, c.speed_mps, nav.no_path, fs.gcs_active, fs.batt_level, fs.ekf_active,
                       fs.fence.breaches)


def status_of(nav) -> NavStatus:
    """Telemetry's NavStatus (common.messages), the pre-arm checks evaluated now."""
    tgt = nav.ctx.target
    if not nav.armed or nav.landed:
        ls = LandedState.ON_GROUND
    elif isinstance(tgt, TakeOff):
        ls = LandedState.TAKEOFF
    elif isinstance(tgt, LandAt):
        ls = LandedState.LANDING
    else:
        ls = LandedState.IN_AIR
    fs = nav.failsafes
    f = fs.fence
    return NavStatus(nav.mode, nav.armed, nav.landed, ls, nav.home, nav.seq.index,
                     len(nav.seq.items), nav.seq.active, nav.speed_mps, nav.no_path, tgt,
                     fence_present=bool(f.present()), fence_enabled=bool(f.enabled_fences()),
                     fence_breached=bool(f.breaches), fence_breaches=f.breaches,
                     failsafe_gcs=fs.gcs_active, failsafe_battery=fs.batt_level,
                     failsafe_ekf=fs.ekf_active, pos_valid=nav.pos_ok,
                     prearm_ok=nav.armed or not nav.prearm_failures(), yaw=nav.ctx.yaw)
