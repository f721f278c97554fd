"""The scenario generators a campaign spec can name (`scenarios: [{generator: NAME, ...}]`).

One registry, GENERATORS: name -> Generator. A generator makes a Scenario from a seed and
its options; `judge` says whether each run is also judged by uqh_sitl.evaluation.judge (the
multi-leg families: waypoints passed, length and time ratios). Registering a family is
one line, e.g.

    GENERATORS["hard"] = Generator(hard_mission, judge=True, options={"noisy": bool})
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable


@dataclass(frozen=True)
class Generator:
    make: Callable            # (seed, **options) -> Scenario
    judge: bool | dict = False   # judge every run with uqh_sitl.evaluation.judge.judge_run (a dict: with these bounds)
    options: dict = field(default_factory=dict)   # option name -> type (bool, int, float)
    doc: str = ""


def _missions(seed: int, noisy: bool = False):
    from ..missions.generate import generate_mission
    return generate_mission(seed, noisy)[0]


def _hard(seed: int, noisy: bool = False):
    from ..missions.generate import generate_mission
    return generate_mission(seed, noisy, family="hard")[0]


def _hard_bounds() -> dict:
    from ..missions.generate import judge_bounds
    return judge_bounds("hard")


def _fields(seed: int, duration: float = 90.0):
    from ..missions.fields import random_field
    return random_field(seed, duration_s=duration)


GENERATORS: dict[str, Generator] = {
    "missions": Generator(_missions, judge=True, options={"noisy": bool},
                          doc="the random multi-leg missions (uqh_sitl.missions.generate.generate_mission)"),
    "hard": Generator(_hard, judge=_hard_bounds(), options={"noisy": bool},
                      doc="the harder missions of issue 13: per-waypoint altitudes and speeds, walls, passages "
                          "(uqh_sitl.missions.generate.generate_mission family='hard'), judged with its bounds"),
    "fields": Generator(_fields, judge=True, options={"duration": float},
                        doc="the paper's single-leg random obstacle fields (uqh_sitl.missions.fields.random_field)"),
}
