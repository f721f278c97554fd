"""Issue 16: obstacles nobody uploaded. The scenario's `known: false`, the simulated
scanning rangefinder (uqh_sitl/world/rangefinder.py), OBSTACLE_DISTANCE on the links,
the obstacle database (autopilot/avoidance/obstacle_db.py) and flights around obstacles
the vehicle only senses."""
import math

import numpy as np
import pytest

from autopilot.common.frames import GeoOrigin
from autopilot.common.geometry import Circle, Polygon
from autopilot.mavlink.items import fence_to_obstacles
from groundstation.formats import from_scenario
from uqh_sitl.evaluation.judge import judge
from uqh_sitl.evaluation.report import write_report  # noqa: F401  (the report writes `known: false`)
from uqh_sitl.scenarios.scenario import ScenarioError, parse_scenario

WALL = [[60, -20], [64, -20], [64, 20], [60, 20]]


def _scn(**over):
    d = {"start": [0, 0], "path": [[0, 0], [120, 0]], "speed": 5,
         "obstacles": [{"polygon": WALL, "known": False}, {"circle": {"center": [30, 30], "radius": 4}}]}
    d.update(over)
    return parse_scenario(d)


# -- 1. the scenario format -------------------------------------------------------------------
def test_known_false_is_in_the_world_but_not_in_the_fence():
    scn = _scn()
    assert len(scn.obstacles) == 2 and scn.unknown == frozenset({0})
    assert scn.known_obstacles == [scn.obstacles[1]]
    assert not scn.is_known(0) and scn.is_known(1)
    plan = from_scenario(scn)                       # what `uqh-gcs fly` uploads
    origin = GeoOrigin(*scn.home)
    fences = fence_to_obstacles(plan.fence, origin)[0]
    assert len(fences) == 1 and isinstance(fences[0], Circle)
    assert fences[0].center == pytest.approx((30, 30), abs=0.01)


def test_known_true_and_default_are_known():
    scn = _scn(obstacles=[{"polygon": WALL, "known": True}, {"circle": {"center": [30, 30], "radius": 4}}])
    assert scn.unknown == frozenset() and len(scn.known_obstacles) == 2


@pytest.mark.parametrize("entry, msg", [
    ({"polygon": WALL, "known": "no"}, "obstacles[0].known: expected true or false, got 'no'"),
    ({"polygon": WALL, "known": 0}, "obstacles[0].known: expected true or false, got 0"),
    ({"known": False}, "obstacles[0]: expected 'polygon"),
    ({"polygon": WALL, "known": False, "circle": {"center": [0, 0], "radius": 1}}, "obstacles[0]: expected 'polygon"),
])
def test_known_is_validated_with_one_line_naming_the_key(entry, msg):
    with pytest.raises(ScenarioError) as e:
        _scn(obstacles=[entry])
    assert str(e.value).startswith(msg) and "\n" not in str(e.value)


def test_a_waypoint_inside_an_unknown_obstacle_is_refused_too():
    with pytest.raises(ScenarioError, match=r"path\[1\]: \[62.0, 0.0\] is inside obstacles\[0\]"):
        _scn(path=[[0, 0], [62, 0]])


def test_the_judge_counts_a_collision_with_an_unknown_obstacle():
    scn = _scn()
    t = np.arange(1, 301) * 0.1
    xs = np.linspace(0, 120, 300)          # straight through the unknown wall
    ys = np.zeros(300)
    v = judge(scn, xs, ys, t=t)
    assert v.collided and v.min_clearance_m == 0.0
    assert v.collision_t_s == pytest.approx(float(t[np.argmax(xs >= 60 - 0.2)]), abs=0.11)
    # the same track with the wall known: the same verdict (the judge uses every obstacle)
    v2 = judge(_scn(obstacles=[{"polygon": WALL}]), xs, ys, t=t)
    assert v2.collided and v2.collision_t_s == v.collision_t_s
