"""The simulator as a ground station uses it (`uqh-gcs fly`, `uqh-gcs plot`): the command
that starts the simulator process, its truth log and crash line read back as typed
records, scenarios, the flight's result and its report folder.

This is the ground station's whole view of uqh_sitl (pyproject.toml: groundstation
imports no other module of it), and nothing here loads the flight stack: the ground
station runs the autopilot as a process of its own and never composes it.
"""
from __future__ import annotations

import csv
import sys
from dataclasses import dataclass
from pathlib import Path

from autopilot.common.cli import Outcome

from .evaluation.report import COLUMNS, path_xtrack, plot_report, write_report
from .model.plant import Impact
from .runner.process import TRUTH_COLUMNS, crash_line, parse_crash_line
from .runner.result import RunResult
from .scenarios.scenario import DEFAULT_HOME, Scenario, ScenarioError, load_scenario, parse_scenario
from .world.obstacles import World

__all__ = ["COLUMNS", "DEFAULT_HOME", "Impact", "Outcome", "RunResult", "Scenario", "ScenarioError", "TruthRow",
           "World", "crash_line", "load_scenario", "parse_crash_line", "parse_scenario", "path_xtrack",
           "plot_report", "read_truth_log", "simulator_command", "write_report", "body_radius_m", "world_command",
           "parse_world_line"]


@dataclass(frozen=True, slots=True)
class TruthRow:
    """One row of the simulator's truth log (runner/process.py TRUTH_COLUMNS): ENU, SI."""
    t_s: float
    x_m: float
    y_m: float
    z_m: float
    vx_mps: float
    vy_mps: float
    vz_mps: float
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    motors: tuple                 # the four commands, 0..1 of uc_max
    collided: bool = False        # the body touched an obstacle at this step

    @property
    def motors_off(self) -> bool:
        """Every motor command 0: disarmed (or, for a moment in the air, all saturated low)."""
        return all(m == 0.0 for m in self.motors)


def body_radius_m() -> float:
    """The radius of the body disk the simulator process checks against obstacles: its
    vehicle file's arm length L_m (runner/process.py; the bundled Qball-X4: 0.2 m)."""
    from .model.vehicle import load_vehicle
    return load_vehicle().L_m


def read_truth_log(path: str | Path) -> list[TruthRow]:
    """The truth log's rows, up to the first line cut short (the process stopped while
    writing it)."""
    n = len(TRUTH_COLUMNS)
    rows = []
    with open(path) as f:
        r = csv.reader(f)
        next(r, None)                                     # the header
        for line in r:
            try:
                v = [float(x) for x in line]
            except ValueError:
                break
            if len(v) < n:
                break
            rows.append(TruthRow(*v[:10], motors=tuple(v[10:14]), collided=bool(v[14])))
    return rows


def world_command(vehicles: int, port: int = 0, host: str = "127.0.0.1") -> list[str]:
    """The command line of a shared world's hub (`uqh-sitl world`, runner/worldhub.py) for
    that many vehicles; its first stdout line names its address (parse_world_line)."""
    return [sys.executable, "-m", "uqh_sitl.runner.worldhub", "--vehicles", str(vehicles), "--host", host,
            "--port", str(port)]


def parse_world_line(line: str) -> str | None:
    """The hub's first line -> its HOST:PORT (the simulators' --world), or None."""
    head = "uqh-sitl world: listening on "
    return line.split()[4] if line.startswith(head) and len(line.split()) > 4 else None


def simulator_command(autopilot_url: str, scenario_path: str, speed: str = "max", seed: int = 0,
                      truth_log: str | Path | None = None, log_hz: float = 50, wait_armed: bool = True,
                      extra: list | tuple = ()) -> list[str]:
    """The command line of the simulator process (`uqh-sitl` without a sub-command) flying
    scenario_path against the autopilot at autopilot_url; extra: further flags (--cpu N)."""
    cmd = [sys.executable, "-m", "uqh_sitl.runner.process", "--autopilot", autopilot_url,
           "--scenario", scenario_path, "--speed", speed, "--seed", str(seed)]
    if truth_log is not None:
        cmd += ["--log", str(truth_log), "--log-hz", str(log_hz)]
    if wait_armed:
        cmd.append("--wait-armed")
    return cmd + list(extra)
