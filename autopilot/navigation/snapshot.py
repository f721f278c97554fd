"""The navigator's public status: one frozen snapshot per step (docs/architecture.md),
for the endpoint and reports to read instead of the navigator's attributes."""
from __future__ import annotations

import enum
from dataclasses import dataclass

from ..common.messages import FlyLeg, NavTarget, YawTarget
from ..common.modes import Mode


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
    home: tuple                # (x, y, z) ENU m
    speed_mps: float           # the speed commanded now
    no_path: bool
    failsafe_gcs: bool
    failsafe_battery: int      # 0 none, 1 low, 2 critical
    failsafe_ekf: bool
    fence_breaches: int        # bitmask as FENCE_TYPE
