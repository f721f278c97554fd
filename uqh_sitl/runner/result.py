"""The result of one flight, whoever flew it: `uqh-sitl run` (runner/run.py) or
`uqh-gcs fly` (from the simulator's truth log or telemetry). A plain record; building it
needs no part of the flight stack."""
from __future__ import annotations

from dataclasses import dataclass, field

from autopilot.common.cli import Outcome

from ..scenarios.scenario import Scenario


@dataclass
class RunResult:
    scenario: Scenario
    rows: list                      # trajectory rows (report.COLUMNS), at log_hz
    xs: list                        # true position at every exchange step
    ys: list
    outcome: Outcome = Outcome.TIMEOUT
    reached_goal: bool = False
    collided: bool = False
    crash: object = None            # the crash (plant.Impact: where, when, how fast), or None
    touchdown: object = None        # the last touch of the ground from the air (plant.Impact), or None
    sim_time_s: float = 0.0
    wall_time_s: float = 0.0
    takeoff_t: float | None = None
    landed_t: float | None = None
    move_t: float | None = None     # first horizontal motion (> 0.5 m/s)
    goal_t: float | None = None     # first time within 5 m of the goal
    events: list = field(default_factory=list)
    pred: list = field(default_factory=list)   # (t, eps_hat_ekf, eps_hat_raw) on the mission leg
    truth_eps: list = field(default_factory=list)  # (t, eps) true, at the guidance rate
    law: str = "paper"              # the guidance law flown (GD_LAW)
    margin_m: float = 5.0           # the safety radius flown (AVD_MARGIN)
    ts_s: float = 0.5               # the prediction horizon of Eq. 5 flown (GD_TS)
    wp_radius_m: float = 2.0        # the default acceptance radius flown (WPNAV_RADIUS)
    accel_mps2: float = 3.0         # the horizontal acceleration limit flown (WPNAV_ACCEL)
    angle_max_deg: float = 35.0     # the tilt limit flown (ANGLE_MAX), for the judge
    gap_m: float = 4.0              # corridors closed narrower than this (AVD_GAP), for the judge
    cpu_time_s: float = 0.0         # process CPU time of the loop (a figure a loaded machine disturbs less)
    battery: object = None          # the simulated pack at the end (uqh_sitl.model.battery.Battery)
    rejected_steps: int = 0         # sensor steps the flight stack refused (values out of range)
    predicted_steps: int = 0        # steps flown without a position (pos_valid False)
    # the rangefinder and the obstacle database (issue 16), when the rangefinder ran
    sensed: bool = False
    sensed_replans: int = 0         # re-plans a sensed obstacle on the route caused
    sensed_points: list = field(default_factory=list)   # the database's points at the end (ENU)
    sensed_shapes: list = field(default_factory=list)   # its shapes then (Polygon / Circle)
