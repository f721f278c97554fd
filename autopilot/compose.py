"""The flight stack composed for a simulator that runs it in its own process
(`uqh-sitl run`, uqh_sitl/runner/run.py): the one door into the autopilot's stages from
outside the autopilot package.

A simulator may import this module and autopilot.common / autopilot.mavlink, nothing
else of the autopilot (pyproject.toml contracts: only uqh_sitl.runner.run imports it,
no simulator module imports a stage itself). What it hands out is what the endpoint
process would have: the parameter table, the stack built from fence and mission as
MAVLink items (as the link uploads them), and the guidance laws' names.
"""
from __future__ import annotations

from .common.frames import GeoOrigin
from .flight import FlightStack
from .guidance.laws import LAW_NAMES
from .mavlink.items import fence_to_obstacles, mission_to_enu
from .params import Params

__all__ = ["FlightStack", "LAW_NAMES", "Params", "flight_stack", "law_name", "make_params"]


def make_params(path: str | None = None, overrides: dict | None = None, law: str | None = None) -> Params:
    """The autopilot's parameters for a run: a YAML file, then NAME=VALUE overrides, then
    the guidance law by name. Raises ValueError (ParamError) naming the bad one."""
    params = Params.from_yaml(path) if path else Params()
    for k, v in (overrides or {}).items():
        params.set(k, v)
    if law:
        params.set("GD_LAW", {v: k for k, v in LAW_NAMES.items()}[law])
    return params


def law_name(code: int) -> str:
    """GD_LAW's value -> the law's name ("?" for a value no law has)."""
    return LAW_NAMES.get(code, "?")


def flight_stack(params: Params, fence_items: list, mission_items: list, origin: GeoOrigin) -> FlightStack:
    """The flight stack with the fence's exclusion zones and the mission, both given as
    the MAVLink items a ground station uploads (mission_to_enu / fence_to_obstacles)."""
    return FlightStack(params, obstacles=fence_to_obstacles(fence_items, origin)[0],
                       mission=mission_to_enu(mission_items, origin))
