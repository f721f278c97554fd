"""One world for several simulators (issue 17, docs/contract.md §8 "One world"): the
hub's barrier and its contact check between vehicles (uqh_sitl/world/shared.py), its
frames, the crash line naming the other vehicle, the rangefinder seeing the others;
and on loopback the hub process with simulators joining it."""
from __future__ import annotations

import json
import math
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from uqh_sitl.model.plant import Impact
from uqh_sitl.runner.process import crash_line, parse_crash_line
from uqh_sitl.world.shared import SharedWorld, decode_answer

ROOT = Path(__file__).resolve().parent.parent
HOME = (48.6656, 6.1557, 200.0)


def _world(n=2, homes=None, groups=None, radius=0.2):
    w = SharedWorld(n)
    for i in range(n):
        w.join(f"m{i}", i + 1, 4000, radius, (homes or [HOME] * n)[i], (groups or [""] * n)[i])
    return w


def _step(w, k, positions):
    """Every member reports step k -> {key: Answer}."""
    out = {}
    for i, p in enumerate(positions):
        out.update(w.report(f"m{i}", k, *p))
    return out


def test_head_on_vehicles_touch_at_the_first_step_closer_than_the_radii_both_told_the_same():
    # head-on at 5.25 m/s each along y = 0 from x = 0 and x = 80, 10 m up, 250 Hz steps: the
    # centres come 0.042 m closer each step; first below 0.2 + 0.2 m where 80 - 0.042 k < 0.4
    w = _world()
    ans = _step(w, 0, [(0.0, 0.0, 0.0), (80.0, 0.0, 0.0)])
    # the lease: a gap of 79.6 m closes at most 2 x 50 m/s x 4 ms = 0.4 m a step: 198 whole
    # steps (79.6 / 0.4 is 198.99... in floating point, rounded down: the safe side)
    assert (ans["m0"].touched, ans["m0"].free_until, ans["m1"].free_until) == (0, 198, 198)
    first, told = None, {"m0": [0], "m1": [0]}
    for k in range(1, 2000):
        x = 0.021 * k
        ans = _step(w, k, [(x, 0.0, 10.0), (80.0 - x, 0.0, 10.0)])
        for key, a in ans.items():
            told[key].append(k)
            assert a.k == k and a.free_until >= k
        if ans.get("m0") and ans["m0"].touched:
            first = k
            break
    assert first == 1896                                # 80 - 0.042 * 1896 = 0.368; 0.41 at 1895
    a, b = ans["m0"], ans["m1"]
    assert (a.touched, b.touched) == (2, 1) and a.free_until == b.free_until == first
    assert a.distance_m == b.distance_m == pytest.approx(0.368, abs=1e-9)
    # each sees the other where it is, in its own frame
    assert a.bodies[0][:4] == pytest.approx((2, 80.0 - 0.021 * first, 0.0, 10.0))
    # told far apart only as the lease grows by 25 steps (its end moves 1 - 0.042 / 0.4 =
    # 0.895 steps a step: every 28 steps), near each other every step
    assert told["m0"] == told["m1"] and told["m0"][1:4] == [27, 55, 83] and told["m0"][-5:] == list(range(1892, 1897))


def test_a_member_may_run_ahead_within_its_lease_and_no_further():
    w = _world()
    ans = _step(w, 0, [(0.0, 0.0, 0.0), (20.4, 0.0, 0.0)])   # lease: (20.4 - 0.4) / 0.4 = 50 steps
    assert ans["m0"].free_until == 50
    for k in range(1, 51):
        assert w.report("m0", k, 0.0, 0.0, 0.0) == []   # 2 has not moved: nothing judged
    with pytest.raises(ValueError, match="reported step 52 after step 50"):
        w.report("m0", 52, 0.0, 0.0, 0.0)
    for k in range(1, 50):
        w.report("m1", k, 20.4, 0.0, 0.0)
    # judged up to 50: 1 is at its lease's end (it waits), both leases grew 50 steps: told
    ans = w.report("m1", 50, 20.4, 0.0, 0.0)
    assert w.k == 51 and [(key, a.k, a.free_until) for key, a in ans] == [("m0", 50, 100), ("m1", 50, 100)]


def test_the_contact_is_in_3d_and_a_vehicle_above_another_is_no_contact():
    w = _world()                                         # near: no lease, told every step
    assert _step(w, 0, [(0.0, 0.0, 10.0), (0.0, 0.0, 10.5)])["m0"].touched == 0     # 0.5 m above
    ans = _step(w, 1, [(0.0, 0.0, 10.0), (0.2, 0.2, 10.2)])                           # 0.346 m
    assert ans["m0"].touched == 2 and ans["m0"].distance_m == pytest.approx(math.sqrt(0.12))


def test_a_body_faster_than_the_leases_bound_is_noted():
    w = _world()                                         # 50 m/s: 0.2 m a step
    _step(w, 0, [(0.0, 0.0, 0.0), (0.3, 0.0, 0.0)])
    _step(w, 1, [(0.0, 0.0, 0.19), (0.3, 0.0, 0.0)])
    assert w.too_fast == {}
    _step(w, 2, [(0.0, 0.0, 0.19), (0.3, 0.0, 0.5)])
    assert w.too_fast == {2: 2}


def test_no_one_is_judged_before_every_member_has_reported_the_step_and_one_gone_stays_put():
    w = _world(3)
    assert w.report("m0", 0, 0.0, 0.0, 0.0) == [] and w.report("m1", 0, 9.0, 0.0, 0.0) == []
    assert len(w.report("m2", 0, 0.0, 9.0, 0.0)) == 3
    with pytest.raises(ValueError, match="reported step 2 after step 0"):
        w.report("m0", 2, 0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="reported step 0 after step 0"):
        w.report("m2", 0, 0.0, 9.0, 0.0)                # twice
    assert w.report("m0", 1, 0.0, 0.0, 0.0) == [] and w.report("m2", 1, 0.0, 9.0, 0.0) == []
    # a member that leaves holds no one back; its body stays where it was last
    assert w.leave("m1") == [] and w.k == 2             # judged: nobody's lease ran low
    ans = dict(w.report("m0", 2, 8.9, 0.0, 0.0) + w.report("m2", 2, 0.0, 9.0, 0.0))
    assert ans["m0"].touched == 2 and ans["m0"].distance_m == pytest.approx(0.1)    # the parked vehicle
    assert ans["m0"].bodies[0][:3] == (2, 9.0, 0.0) and "m1" not in ans


def test_step_0_waits_for_every_member_or_start_and_late_joins_are_refused():
    w = SharedWorld(2)
    w.join("a", 1, 4000, 0.2, HOME)
    assert w.report("a", 0, 0.0, 0.0, 0.0) == []        # the second has not joined
    with pytest.raises(ValueError, match="system 1 is in the world already"):
        w.join("b", 1, 4000, 0.2, HOME)
    with pytest.raises(ValueError, match="exchange period 5000 us: the world steps every 4000 us"):
        w.join("b", 2, 5000, 0.2, HOME)
    assert [k for k, _ in w.start()] == ["a"]           # the hub's join time-out: on without it
    with pytest.raises(ValueError, match="join before it starts"):
        w.join("b", 2, 4000, 0.2, HOME)


def test_homes_apart_are_one_frame_each_member_sees_the_others_in_its_own():
    north = (HOME[0] + 0.001, HOME[1], HOME[2] + 5.0)  # 111.2 m north, 5 m higher
    w = _world(homes=[HOME, north])
    ans = _step(w, 0, [(0.0, 0.0, 0.0), (0.0, 0.0, 0.0)])
    x, y, z = ans["m0"].bodies[0][1:4]
    assert (x, z) == (pytest.approx(0.0, abs=1e-6), pytest.approx(5.0)) and y == pytest.approx(111.2, abs=0.2)
    x, y, z = ans["m1"].bodies[0][1:4]
    assert y == pytest.approx(-111.2, abs=0.2) and z == pytest.approx(-5.0)
    # 1 at (0, 111.2, 10) in its frame meets 2 at its home 5 m up (its home is 5 m higher)
    ans = _step(w, 1, [(0.0, -y, 10.0), (0.0, 0.0, 5.0)])
    assert ans["m0"].touched == 2 and ans["m1"].touched == 1


def test_copies_of_one_flight_are_neither_checked_nor_shown_to_each_other():
    w = _world(3, groups=["copies-1", "copies-1", ""])
    ans = _step(w, 0, [(0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.1, 0.0, 0.0)])
    assert ans["m0"].touched == 3 and ans["m1"].touched == 3 and ans["m2"].touched in (1, 2)
    assert [b[0] for b in ans["m0"].bodies] == [3] and sorted(b[0] for b in ans["m2"].bodies) == [1, 2]


def test_an_answer_survives_its_frame():
    w = _world()
    ans = _step(w, 0, [(1.5, -2.0, 0.25), (3.0, 4.0, 0.5)])["m0"]
    data = ans.encode()
    assert decode_answer(data[:-1]) is None
    assert decode_answer(data + b"\0") == (ans, len(data))


def test_a_crash_into_another_vehicle_names_it_on_the_line_and_in_the_report():
    imp = Impact(13.1, 39.8, 0.0, 0.01, 5.0, 4.2, with_system=152)
    line = crash_line(imp)
    assert line.endswith(": contact with system 152") and parse_crash_line(line) == Impact(
        13.1, 39.8, 0.0, 0.01, 5.0, 4.2, 152)
    assert imp.crash and imp.as_dict()["with_system"] == 152
    ground = Impact(3.0, 1.0, 2.0, -3.0, 0.0, 2.0)
    assert parse_crash_line(crash_line(ground)) == ground and "with_system" not in ground.as_dict()


def test_the_rangefinder_sees_the_other_vehicles_as_circles():
    from uqh_sitl.world.rangefinder import Rangefinder
    rf = Rangefinder([], range_m=30.0, sectors=72, increment_deg=5.0, subrays=1)
    assert np.isinf(rf.cast(0.0, 0.0, 0.0)).all()
    rf.others = [(10.0, 0.0, 0.2)]                      # 10 m east; heading 0 (east, ENU): the nose
    r = rf.cast(0.0, 0.0, 0.0)
    assert r[0] == pytest.approx(9.8) and np.isinf(r[1:]).all()


def _free_port() -> int:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


@pytest.mark.process
def test_the_hub_serves_links_on_loopback_and_refuses_a_second_system_1():
    from uqh_sitl.runner.worldlink import WorldLink
    port = _free_port()
    hub = subprocess.Popen([sys.executable, "-m", "uqh_sitl.runner.worldhub", "--vehicles", "2", "--port", str(port)],
                           cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    links = []
    try:
        assert hub.stdout.readline().strip() == f"uqh-sitl world: listening on 127.0.0.1:{port} for 2 vehicles"
        addr = f"127.0.0.1:{port}"
        links.append(WorldLink(addr, 1, 4000, 0.2, HOME, start=(0.0, 0.0, 0.0)))
        with pytest.raises(ValueError, match="refused: system 1 is in the world already"):
            WorldLink(addr, 1, 4000, 0.2, HOME)
        links.append(WorldLink(addr, 2, 4000, 0.2, HOME, start=(0.3, 0.0, 0.0)))
        a, b = (ln.at(0, lambda: True) for ln in links)
        assert (a.touched, b.touched) == (2, 1) and a.distance_m == pytest.approx(0.3)
        links[0].report(1, 0.0, 0.0, 1.0)
        end = time.monotonic() + 0.3
        assert links[0].at(1, lambda: time.monotonic() < end) is None     # 2 has not reported: 1 waits
        links[1].report(1, 5.0, 0.0, 1.0)
        assert links[0].at(1, lambda: True) is False                      # no contact ...
        assert links[0].free_until == 1 + int(4.6 / 0.4) and links[0].bodies[0][:2] == (2, 5.0)  # ... a lease
        for ln in links:
            ln.close()
        assert hub.wait(timeout=10) == 0                 # everyone came and went
        assert "system 2 left at step 1" in hub.stdout.read()
    finally:
        for ln in links:
            ln.close()
        if hub.poll() is None:
            hub.kill()
            hub.wait()


# -- whole fleets in one world (uqh-gcs fly): their instances from 200 on (tests/sitl.py) ----
WORLD_FIRST = 200


def _fly(tmp_path, scenarios: dict, count=None, offset=0):
    """`uqh-gcs fly` of these scenarios (name -> YAML body; one with count: --count N) ->
    (exit code, stdout lines, stderr, fleet.json, out folder, first instance)."""
    from sitl import free_instances, stop, write_scenarios
    n = count or len(scenarios)
    k = free_instances(n, WORLD_FIRST + (os.getpid() + offset) % 40)
    files = write_scenarios(tmp_path, scenarios)
    out = tmp_path / "rep"
    cmd = [sys.executable, "-m", "groundstation.cli", "fly", *files, "--instance", str(k), "--out", str(out)]
    if count:
        cmd += ["--count", str(count)]
    p = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         env={**os.environ, "PYTHONPATH": str(ROOT)})
    try:
        stdout, stderr = p.communicate(timeout=400)
    finally:
        stop(p, wait_s=40)
    doc = json.loads((out / "fleet.json").read_text())
    return p.returncode, stdout.strip().splitlines(), stderr, doc, out, k


HEAD_ON = {
    "east": "start: [0, 0]\nstart_heading_deg: 0\npath: [[0, 0], [80, 0]]\n",
    "west": "start: [80, 0]\nstart_heading_deg: 180\npath: [[80, 0], [0, 0]]\n",
}


@pytest.mark.process
def test_two_vehicles_head_on_in_one_world_both_crash_where_and_when_they_meet(tmp_path):
    rc, lines, err, doc, out, k = _fly(tmp_path, HEAD_ON)
    assert rc == 3, err[-3000:]
    assert len(lines) == 3, lines
    crashes = []
    for i, other in ((1, 2), (2, 1)):
        s = json.loads((out / f"vehicle-{i}" / "summary.json").read_text())
        assert s["outcome"] == "crash" and not s["reached_goal"], s
        c = s["crash"]
        assert c["with_system"] == k + other            # the other vehicle, by its system id
        assert f"crashed into vehicle {other} at t=" in lines[i - 1]
        crashes.append(c)
    a, b = crashes
    # mirror images meeting half-way: one sim time, 0.4 m apart (the two radii) about x = 40
    assert a["t_s"] == b["t_s"] and 10.0 < a["t_s"] < 20.0
    assert a["x_m"] == pytest.approx(40.0 - 0.2, abs=0.1) and b["x_m"] == pytest.approx(40.0 + 0.2, abs=0.1)
    assert abs(a["y_m"]) < 0.1 and abs(b["y_m"]) < 0.1 and a["vh_mps"] == pytest.approx(5.0, abs=0.3)
    assert 0.36 <= b["x_m"] - a["x_m"] < 0.4
    # the trajectories' cross-check: the same pair, at the same time (to one 50 Hz row)
    (pair,) = doc["pairs"]
    assert pair["judged"] and pair["collision"] and pair["world_contact"]
    assert pair["at_t_s"] == pytest.approx(a["t_s"], abs=0.021) and pair["at_xy"] == pytest.approx([40, 0], abs=0.3)
    assert [r["crashed_into"] for r in doc["vehicles"]] == [2, 1]
    assert "warning" not in err and "| 1-2 crashed into each other |" in lines[2]
    # each trajectory ends at the contact
    for i, c in ((1, a), (2, b)):
        last = (out / f"vehicle-{i}" / "trajectory.csv").read_text().strip().splitlines()[-1].split(",")
        assert float(last[0]) == pytest.approx(c["t_s"]) and float(last[1]) == pytest.approx(c["x_m"], abs=0.01)


@pytest.mark.process
def test_two_vehicles_flying_apart_in_one_world_both_reach_their_goals(tmp_path):
    apart = {
        "out-east": "start: [2, 0]\nstart_heading_deg: 0\npath: [[2, 0], [42, 0]]\n",
        "out-west": "start: [-2, 0]\nstart_heading_deg: 180\npath: [[-2, 0], [-42, 0]]\n",
    }
    rc, lines, err, doc, out, k = _fly(tmp_path, apart, offset=11)
    assert rc == 0, err[-3000:]
    for i, name in enumerate(apart):
        assert lines[i].startswith(f"vehicle {i + 1} (instance {k + i}, system {k + i + 1}): {name}: goal_reached")
    assert lines[2].startswith("2 vehicles: 2 of 2 goal_reached | closest 1-2 4.00 m at t=0.0 s")
    assert "crashed" not in "".join(lines)
    assert [(r["outcome"], r["crashed_into"]) for r in doc["vehicles"]] == [("goal_reached", None)] * 2
    (pair,) = doc["pairs"]
    assert pair["judged"] and not pair["collision"] and not pair["world_contact"]
    assert "one shared world" in doc["world"]


@pytest.mark.process
def test_four_vehicles_fly_at_once_in_one_world(tmp_path):
    rc, lines, err, doc, out, k = _fly(tmp_path, {"short": "start: [0, 0]\npath: [[0, 0], [30, 0]]\n"},
                                       count=4, offset=23)
    assert rc == 0, err[-3000:]
    assert len(lines) == 5 and lines[4].startswith("4 vehicles: 4 of 4 goal_reached | one scenario")
    rows = doc["vehicles"]
    assert [(r["system_id"], r["outcome"], r["crashed_into"]) for r in rows] == [
        (k + i + 1, "goal_reached", None) for i in range(4)]
    # copies of one flight in one world: not checked against each other, and they fly the same
    times = {json.loads((out / f"vehicle-{i}" / "summary.json").read_text())["flight_time_s"] for i in range(1, 5)}
    assert len(times) == 1 and len(doc["pairs"]) == 6 and not any(q["judged"] for q in doc["pairs"])
