"""`uqh-gcs fly --count N` (issue 17, docs/contract.md §2): N vehicles at once, instances
K..K + N - 1, a report folder each that holds that vehicle's flight and no other's, the
worst vehicle's exit code; bad counts are one line and exit 2. The loopback fleets take
their instances from 20 on (tests/sitl.py, free_instances): no other test's ports."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pytest

from autopilot.mavlink.dialect import mav
from groundstation import cli, client, fleet

ROOT = Path(__file__).resolve().parent.parent
FLEET_FIRST = 20          # the fleets' instances (tests/sitl.py: free_instances)


@pytest.fixture
def gcs_main(capsys):
    """cli.main in this process -> (exit code, stdout, stderr); its SIGTERM/SIGHUP
    handlers put back after."""
    before = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGHUP)}

    def run(*argv):
        try:
            rc = cli.main(list(argv))
        except SystemExit as e:                # argparse's own errors
            rc = e.code
        out, err = capsys.readouterr()
        return rc, out, err
    yield run
    for s, h in before.items():
        signal.signal(s, h)


@pytest.mark.parametrize("extra,needle", [
    (["--count", "0"], "--count 0: expected 1..32"),
    (["--count", "-1"], "--count -1: expected 1..32"),
    (["--count", "33"], "--count 33: expected 1..32"),
    (["--count", "two"], "--count"),
    (["--count", "2", "--connect", "udpin:127.0.0.1:1"], "--count and --connect"),
    (["--count", "4", "--instance", "252"], "the last, 255, is above 254"),
    (["--count", "2", "--instance", "255"], "--instance"),
])
def test_a_bad_count_is_one_line_and_exit_2_before_anything_starts(gcs_main, monkeypatch, extra, needle):
    started = []
    monkeypatch.setattr(fleet.subprocess, "Popen", lambda *a, **k: started.append(a))
    rc, out, err = gcs_main("fly", "paper-2", *extra)
    assert rc == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], err
    assert started == []


def test_count_1_is_the_one_vehicle_flight_and_n_goes_to_the_fleet(gcs_main, monkeypatch, tmp_path):
    import groundstation.fly as fly_mod
    calls = []

    def one(plan, out, **kw):
        calls.append(("one", out, kw["instance"]))
        return {k: 0 for k in ("flight_time_s", "min_clearance_m", "xtrack_rms_m", "xtrack_rms_last50_m",
                               "sim_time_s", "wall_time_s")} | {"outcome": "goal_reached"}
    monkeypatch.setattr(fly_mod, "fly", one)
    monkeypatch.setattr(cli, "fly_fleet", lambda *a, **k: calls.append(("fleet", *a, k["watch"])) or 3)
    assert gcs_main("fly", "paper-2", "--count", "1", "--out", str(tmp_path / "r"))[0] == 0
    assert gcs_main("fly", "paper-2", "--count", "3", "--instance", "5", "--speed", "2", "--seed", "7",
                    "--out", str(tmp_path / "f"))[0] == 3
    # several scenarios: the list is the fleet, vehicle i on the i-th (--count the same, or none)
    assert gcs_main("fly", "paper-2", "paper-1", "--count", "2", "--out", str(tmp_path / "g"))[0] == 3
    assert gcs_main("fly", "paper-1", "paper-2", "paper-1", "--watch", "tcp:127.0.0.1:5790",
                    "--out", str(tmp_path / "h"))[0] == 3
    assert calls == [("one", tmp_path / "r", None),                # today's flight, today's folder
                     ("fleet", "paper-2", tmp_path / "f", 3, 5, "2", 7, None),
                     ("fleet", ["paper-2", "paper-1"], tmp_path / "g", 2, 0, "max", 0, None),
                     ("fleet", ["paper-1", "paper-2", "paper-1"], tmp_path / "h", 3, 0, "max", 0,
                      "tcp:127.0.0.1:5790")]


@pytest.mark.parametrize("argv,needle", [
    (["paper-1", "paper-2", "--count", "3"], "2 scenarios and --count 3: give one scenario for every vehicle"),
    (["paper-1", "paper-2", "--count", "1"], "2 scenarios and --count 1"),
    (["paper-1", "nowhere.yaml"], "nowhere.yaml: no such file"),
    (["paper-1", "paper-2", "--connect", "udpin:127.0.0.1:1"], "several scenarios and --connect"),
    (["paper-1", "--watch", "udpout:127.0.0.1:14540"], "--watch udpout:127.0.0.1:14540: for a fleet"),
    (["paper-1", "--count", "2", "--watch", "udpin:127.0.0.1:14540"], "udpout:HOST:PORT or tcp:HOST:PORT"),
    (["paper-1", "--count", "2", "--watch", "14540"], "--watch '14540': expected"),
    (["paper-1", "--count", "3", "--watch", "udpout:127.0.0.1:14560"],
     "port 14560 is vehicle 2's own ground-station port (instance 1)"),
    (["paper-1", "--count", "2", "--instance", "4", "--watch", "udpout:localhost:4610"],
     "port 4610 is vehicle 2's simulator link (instance 5)"),
])
def test_bad_scenario_lists_and_watch_links_are_one_line_and_exit_2(gcs_main, monkeypatch, argv, needle):
    import groundstation.fly as fly_mod
    started = []
    monkeypatch.setattr(fleet.subprocess, "Popen", lambda *a, **k: started.append(a))
    monkeypatch.setattr(fly_mod, "fly", lambda *a, **k: started.append(a))
    rc, out, err = gcs_main("fly", *argv)
    assert rc == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], err
    assert started == []


def test_the_fleet_exit_code_is_the_worst_vehicle_s():
    assert fleet.worst([0, 0]) == 0
    assert fleet.worst([0, 3, 0]) == 3          # a crash (or any flight short of its goal) anywhere
    assert fleet.worst([3, 2, 0]) == 2          # a vehicle that could not be flown at all
    assert fleet.worst([0, -9]) == 3 and fleet.worst([1, 0]) == 3   # a ground station that died
    assert fleet.worst([]) == 0


def test_a_fleet_spreads_the_lockstep_pairs_over_the_cores(monkeypatch, tmp_path):
    cmds = []

    class Done:
        returncode = 0
        stdout = stderr = ()
        pid = 0

        def __init__(self, cmd, **kw):
            cmds.append(cmd)

        def wait(self, timeout=None):
            return 0

        def poll(self):
            return 0
    hubs = []

    class Hub:                           # the fleet's one world (a `uqh-sitl world` process)
        address = "127.0.0.1:4559"

        def __init__(self, count):
            hubs.append([count, "started"])

        def stop(self):
            hubs[-1][1] = "stopped"

        def warnings(self):
            return []
    monkeypatch.setattr(fleet.subprocess, "Popen", Done)
    monkeypatch.setattr(fleet, "WorldHub", Hub)
    monkeypatch.setattr(fleet, "busy_port", lambda n: None)
    monkeypatch.setattr(fleet.os, "sched_getaffinity", lambda pid: {0, 1})
    assert fleet.fly_fleet(["paper-2", "paper-1", "x.yaml"], tmp_path / "f", 3, 7) == 0
    # one world for all three, stopped after them; three scenarios: no copies, no group
    assert hubs == [[3, "stopped"]] and [c[c.index("--world-link") + 1] for c in cmds] == ["127.0.0.1:4559"] * 3
    assert not any("--world-group" in c for c in cmds)
    assert [c[c.index("fly") + 1] for c in cmds] == ["paper-2", "paper-1", "x.yaml"]   # vehicle i, scenario i
    # one watch port for all: vehicle 1's second port, 14540 + 10 K (none of the fleet's own)
    assert [c[c.index("--watch-link") + 1] for c in cmds] == ["udpout:127.0.0.1:14610"] * 3
    assert [c[c.index("--instance") + 1] for c in cmds] == ["7", "8", "9"]
    assert [c[c.index("--out") + 1] for c in cmds] == [str(tmp_path / "f" / f"vehicle-{i}") for i in (1, 2, 3)]
    assert [c[c.index("--lockstep-core") + 1] for c in cmds] == ["1", "0", "1"]   # the last core first
    cmds.clear()
    fleet.fly_fleet("paper-2", tmp_path / "q", 2, 1)           # a fleet from 1: QGC's 14550
    assert [c[c.index("--watch-link") + 1] for c in cmds] == ["udpout:127.0.0.1:14550"] * 2
    # copies of one scenario: one group in the world, not checked against each other
    assert [c[c.index("--world-group") + 1] for c in cmds] == ["copies-1"] * 2
    cmds.clear()
    fleet.fly_fleet("paper-2", tmp_path / "g", 2, 0, speed="4")
    assert not any("--lockstep-core" in c for c in cmds)       # real time: no pinning, as one vehicle


def test_a_busy_instance_port_is_one_line_and_exit_2(capsys, monkeypatch, tmp_path):
    monkeypatch.setattr(fleet, "busy_port", lambda n: 14570 if n == 2 else None)
    monkeypatch.setattr(fleet.subprocess, "Popen", lambda *a, **k: pytest.fail("started"))
    assert fleet.fly_fleet("paper-2", tmp_path / "f", 4, 0) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "instance 2's port 14570 is in use" in err[0]


class _Link:
    """A link that hands over the given messages, then nothing."""
    peers = ()

    def __init__(self, msgs):
        self.msgs = list(msgs)

    def recv_raw(self, timeout):
        return (self.msgs.pop(0), ("127.0.0.1", 1)) if self.msgs else None

    def parse(self, data):
        return [data]

    def send(self, msg, addr=None):
        pass

    def close(self):
        pass


def _from(sysid, msg):
    """msg as system `sysid` sent it (its header set)."""
    return mav.MAVLink(None).decode(bytearray(msg.pack(mav.MAVLink(None, srcSystem=sysid, srcComponent=1))))


def test_a_ground_station_for_one_system_hears_no_other(monkeypatch):
    """Instance N + 1's second ground-station port (14540 + 10 (N + 1)) is instance N's first
    (14550 + 10 N): in a fleet, vehicle N's ground station receives vehicle N + 1's
    telemetry too, and must keep out of it."""
    def hb():
        return mav.MAVLink_heartbeat_message(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 4, 3)

    def pos(x):
        return mav.MAVLink_local_position_ned_message(1000, x, 0, 0, 0, 0, 0)
    msgs = [_from(61, hb()), _from(62, hb()), _from(61, pos(1.0)), _from(62, pos(2.0))]
    monkeypatch.setattr(client, "open_link", lambda url: _Link(msgs))
    g = client.Gcs("udpin:127.0.0.1:15150", vehicle_sysid=61)
    seen = g.pump(0.0)
    assert g.target == (61, 1) and [m.get_srcSystem() for m in seen] == [61, 61]
    assert g.latest["LOCAL_POSITION_NED"].x == 1.0
    # without it, the last vehicle heartbeat names the target: the two get mixed
    monkeypatch.setattr(client, "open_link", lambda url: _Link(msgs))
    g = client.Gcs("udpin:127.0.0.1:15150")
    g.pump(0.0)
    assert g.target == (62, 1) and g.latest["LOCAL_POSITION_NED"].x == 2.0


def _systems(tlog: Path) -> Counter:
    """(system, component) of every message in a tlog."""
    from pymavlink import mavutil
    m = mavutil.mavlink_connection(str(tlog))
    seen = Counter()
    while (msg := m.recv_match()) is not None:
        seen[(msg.get_srcSystem(), msg.get_srcComponent())] += 1
    m.close()
    return seen


@pytest.mark.process
def test_two_vehicles_fly_at_once_each_report_its_own(tmp_path):
    from sitl import free_instances, stop
    k = free_instances(2, FLEET_FIRST + os.getpid() % 40)
    out = tmp_path / "rep"
    p = subprocess.Popen([sys.executable, "-m", "groundstation.cli", "fly", "paper-2", "--count", "2",
                          "--instance", str(k), "--out", str(out)], cwd=ROOT, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, env={**os.environ, "PYTHONPATH": str(ROOT)})
    try:
        stdout, stderr = p.communicate(timeout=400)
    finally:
        stop(p, wait_s=40)                # its own clean-up first, then by force
    assert p.returncode == 0, stderr[-3000:]
    lines = stdout.strip().splitlines()
    assert len(lines) == 3, stdout
    for i in (1, 2):
        assert lines[i - 1].startswith(f"vehicle {i} (instance {k + i - 1}, system {k + i}): paper-2: goal_reached")
        assert lines[i - 1].endswith(f"-> {out / f'vehicle-{i}'}")
    # the same scenario twice: copies standing on one spot, the separation reported, not judged
    assert lines[2].startswith("2 vehicles: 2 of 2 goal_reached | one scenario: separation not judged")
    assert sorted(f.name for f in out.iterdir()) == ["fleet.json", "fleet.png", "vehicle-1", "vehicle-2"]
    doc = json.loads((out / "fleet.json").read_text())
    assert [(q["vehicles"], q["judged"], q["collision"]) for q in doc["pairs"]] == [([1, 2], False, False)]
    assert doc["pairs"][0]["min_separation_m"] < 0.4
    rows = doc["vehicles"]
    for i, row in enumerate(rows):
        folder = out / f"vehicle-{i + 1}"
        s = json.loads((folder / "summary.json").read_text())
        assert s["outcome"] == "goal_reached" and s["reached_goal"], s
        assert (row["instance"], row["system_id"], row["exit_code"]) == (k + i, k + i + 1, 0)
        assert (row["sim_port"], row["gcs_port"]) == (4560 + 10 * (k + i), 14550 + 10 * (k + i))
        # every message its ground station kept came from its own vehicle (system k + i + 1)
        seen = _systems(folder / "flight.tlog")
        assert set(seen) == {(k + i + 1, 1)} and seen[(k + i + 1, 1)] > 500, seen
    ps = subprocess.run(["ps", "-eo", "args"], capture_output=True, text=True).stdout
    assert str(out) not in ps and f"--instance {k} " not in ps


class _NoGcs:
    def __init__(self, *a, **k):
        pass

    def close(self):
        pass


@pytest.mark.parametrize("watch,links", [
    (None, ["--instance", "140"]),                          # one vehicle: both default links, as before
    ("udpout:127.0.0.1:14740", ["--instance", "140", "--gcs", "udpout:127.0.0.1:15950",
                                "--gcs", "udpout:127.0.0.1:14740"]),   # a fleet's: its own, and the watch port
])
def test_a_fleet_vehicle_sends_its_second_link_to_the_watch_port(monkeypatch, tmp_path, watch, links):
    import groundstation.fly as fly_mod
    from groundstation.formats import read_plan
    from uqh_sitl.api import load_scenario
    seen = []

    def start(self, args, name, capture=False):
        seen.append(args)
        raise client.GcsError("stopped here")
    monkeypatch.setattr(fly_mod.Processes, "start", start)
    monkeypatch.setattr(fly_mod, "Gcs", _NoGcs)
    plan = read_plan(load_scenario("paper-2").source)
    with pytest.raises(client.GcsError):
        fly_mod.fly(plan, tmp_path / "r", instance=140, watch=watch)
    cmd = seen[0]
    assert cmd[cmd.index("autopilot") + 1:cmd.index("--storage")] == links


def _track(v, t0, pts, hz=50):
    """A straight-line track through pts (x, y, z), one row per 1/hz s from t0."""
    from groundstation.fleetworld import Track
    import numpy as np
    return Track(v, np.arange(len(pts), dtype=np.int64) + round(t0 * hz), np.asarray(pts, dtype=float))


def test_separation_is_the_closest_approach_at_equal_sim_time():
    import numpy as np
    from groundstation.fleetworld import separations
    s = np.linspace(0.0, 1.0, 201)                       # 4 s at 50 Hz
    east = [(80 * u, 0.0, 10.0) for u in s]              # (0, 0) -> (80, 0)
    north = [(40.0, -40 + 80 * u, 10.0) for u in s]      # (40, -40) -> (40, 40): the same point at 2 s
    late = [(40.0, -40 + 80 * u, 10.0) for u in s]       # the same path one second later
    apart = [(80 * u, 30.0, 10.0) for u in s]            # 30 m north of the first, abreast
    parked = [(40.0, 1.0 - 0.1 * i, 0.0) for i in range(11)]   # on the ground, still by 0.2 s, at (40, 0)
    tracks = [_track(1, 0.0, east), _track(2, 0.0, north), _track(3, 1.0, late), _track(4, 0.0, apart),
              _track(5, 0.0, parked)]
    pairs = {(p.a, p.b): p for p in separations(tracks, {1: 0.2, 2: 0.2, 3: 0.2, 4: 0.25, 5: 0.2})}
    assert pairs[(1, 2)].min_m < 1e-9 and pairs[(1, 2)].t_s == pytest.approx(2.0) and pairs[(1, 2)].collided
    assert pairs[(1, 2)].where == pytest.approx((40.0, 0.0))
    # a second late, the crossing point is passed 20 m apart at best: (d / sqrt 2) at 20 m/s relative
    assert pairs[(1, 3)].min_m == pytest.approx(20 / 2 ** 0.5, abs=0.01) and not pairs[(1, 3)].collided
    assert pairs[(1, 4)].min_m == pytest.approx(30.0) and pairs[(1, 4)].limit_m == pytest.approx(0.45)
    assert not pairs[(1, 4)].collided
    assert pairs[(3, 4)].min_m == pytest.approx(25 * 2 ** 0.5)        # at 3.25 s: (40, 5) and (65, 30)
    # after its end (landed) a vehicle stays where it ended: 2 flies 10 m over 5's last point at 2 s
    assert pairs[(2, 5)].min_m == pytest.approx(10.0) and pairs[(2, 5)].t_s == pytest.approx(2.0)


def test_two_vehicles_passing_through_each_other_between_rows_collide():
    """Head-on at 20 m/s each: 0.8 m per row; sampled only at the rows, the closest would be
    0.4 m, not a collision; between the rows the two are 0 m apart."""
    from groundstation.fleetworld import separations
    a = [(0.4 * i, 0.0, 10.0) for i in range(101)]
    b = [(40.2 - 0.4 * i, 0.0, 10.0) for i in range(101)]
    (p,) = separations([_track(1, 0.0, a), _track(2, 0.0, b)], {1: 0.2, 2: 0.2})
    assert p.min_m < 1e-9 and p.collided and p.t_s == pytest.approx(50.25 / 50)


def test_copies_of_one_scenario_are_reported_but_not_judged():
    from groundstation.fleetworld import describe, separations
    same = [(float(i), 0.0, 10.0) for i in range(50)]
    (p,) = separations([_track(1, 0.0, same), _track(2, 0.0, same)], {1: 0.2, 2: 0.2}, same={(1, 2)})
    assert p.min_m == 0.0 and not p.judged and not p.collided
    assert describe([p]) == "one scenario: separation not judged"


def test_homes_apart_are_placed_by_latitude_and_longitude():
    from groundstation.fleetworld import home_offset
    x, y, z = home_offset((48.6656 + 0.001, 6.1557, 205.0), (48.6656, 6.1557, 200.0))
    assert (x, z) == (pytest.approx(0.0, abs=1e-6), 5.0) and y == pytest.approx(111.2, abs=0.2)
    x, y, _ = home_offset((48.6656, 6.1557 + 0.001, 200.0), (48.6656, 6.1557, 200.0))
    assert x == pytest.approx(73.6, abs=0.2) and y == pytest.approx(0.0, abs=0.01)


# Three vehicles, a scenario each (no obstacle in anyone's way): 1 flies east along y = 0,
# 2 north along x = 40, through 1's path at the same time (both reach (40, 0) after 40 m
# at 5 m/s); 3 flies abreast of 1, 30 m to its north. The obstacle is 3's only, off every path.
CROSSING = {
    "cross-east": "start: [0, 0]\nstart_heading_deg: 0\npath: [[0, 0], [80, 0]]\n",
    "cross-north": "start: [40, -40]\nstart_heading_deg: 90\npath: [[40, -40], [40, 40]]\n",
    "abreast": "start: [0, 30]\nstart_heading_deg: 0\npath: [[0, 30], [80, 30]]\n"
               "obstacles:\n  - polygon: [[20, 10], [26, 10], [26, 16], [20, 16]]\n",
}


def _heartbeats(port: int, seen: dict, stop_at: float, done):
    """A pymavlink listener on the watch port: the vehicles' system ids it hears a HEARTBEAT
    from (the simulator never sends there), until stop_at or done() is set."""
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255)
    try:
        while time.monotonic() < stop_at and not done.is_set():
            m = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
            if m is not None and m.autopilot != mav.MAV_AUTOPILOT_INVALID:
                seen[m.get_srcSystem()] = seen.get(m.get_srcSystem(), 0) + 1
    finally:
        conn.close()


@pytest.mark.process
def test_three_vehicles_on_three_scenarios_in_one_world_two_crash_one_watcher_hears_all(tmp_path):
    import threading
    from sitl import free_instances, stop, write_scenarios
    k = free_instances(3, FLEET_FIRST + (os.getpid() + 7) % 40)
    files = write_scenarios(tmp_path, CROSSING)
    out = tmp_path / "rep"
    watch = 14540 + 10 * k                 # the default watch port: vehicle 1's second port
    seen, done = {}, threading.Event()
    th = threading.Thread(target=_heartbeats, args=(watch, seen, time.monotonic() + 400, done), daemon=True)
    th.start()
    time.sleep(0.5)                        # bound before the vehicles send
    p = subprocess.Popen([sys.executable, "-m", "groundstation.cli", "fly", *files, "--instance", str(k),
                          "--out", str(out)], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         env={**os.environ, "PYTHONPATH": str(ROOT)})
    try:
        stdout, stderr = p.communicate(timeout=400)
    finally:
        stop(p, wait_s=40)
        done.set()
        th.join(timeout=5)
    # every vehicle was heard on the one watch port, by its own system id, and no other system
    assert set(seen) == {k + 1, k + 2, k + 3} and min(seen.values()) >= 3, seen
    assert p.returncode == 3, stderr[-3000:]             # two crashed into each other: short of the goal
    lines = stdout.strip().splitlines()
    assert len(lines) == 4, stdout
    for i, (name, outcome) in enumerate(zip(CROSSING, ("crash", "crash", "goal_reached"))):
        assert lines[i].startswith(f"vehicle {i + 1} (instance {k + i}, system {k + i + 1}): {name}: {outcome} ")
    for i in range(3):
        assert f"-> {out / f'vehicle-{i + 1}'}" in lines[i]
    # one world: 1 and 2 meet at (40, 0), both crash there at one sim time
    assert "; crashed into vehicle 2 at t=" in lines[0] and "; crashed into vehicle 1 at t=" in lines[1]
    assert lines[0].split("crashed into vehicle 2 at t=")[1][:6] == lines[1].split("crashed into vehicle 1 at t=")[1][:6]
    assert "crashed" not in lines[2] and "collided" not in "".join(lines)
    assert lines[3].startswith("3 vehicles: 1 of 3 goal_reached | closest 1-2 ") and \
        "| 1-2 crashed into each other |" in lines[3]
    doc = json.loads((out / "fleet.json").read_text())
    rows = doc["vehicles"]
    assert [(r["scenario"], r["outcome"], r["crashed_into"], r["collided_with"]) for r in rows] == [
        ("cross-east", "crash", 2, []), ("cross-north", "crash", 1, []), ("abreast", "goal_reached", None, [])]
    assert {r["watch"] for r in rows} == {f"udpout:127.0.0.1:{watch}"}
    pairs = {tuple(q["vehicles"]): q for q in doc["pairs"]}
    assert set(pairs) == {(1, 2), (1, 3), (2, 3)}
    # the trajectories' cross-check agrees with the world
    assert pairs[(1, 2)]["collision"] and pairs[(1, 2)]["world_contact"]
    assert pairs[(1, 2)]["min_separation_m"] < 0.4 == pairs[(1, 2)]["radii_sum_m"]
    assert pairs[(1, 2)]["at_xy"] == pytest.approx([40, 0], abs=1.0)
    assert pairs[(1, 3)]["min_separation_m"] == pytest.approx(30.0, abs=0.5) and not pairs[(1, 3)]["collision"]
    # 2 at (40, s - 40), 3 at (s, 30) until 2 crashes at s = 40 (their closest would have been
    # at s = 55, 21.2 m): then 30 m
    assert pairs[(2, 3)]["min_separation_m"] == pytest.approx(30.0, abs=0.5) and not pairs[(2, 3)]["collision"]
    assert not pairs[(1, 3)]["world_contact"] and not pairs[(2, 3)]["world_contact"]
    assert (out / "fleet.png").stat().st_size > 20000
    for i in range(3):
        seen_t = _systems(out / f"vehicle-{i + 1}" / "flight.tlog")
        assert set(seen_t) == {(k + i + 1, 1)}, seen_t      # each ground station heard its own vehicle only


def test_different_scenarios_that_start_on_one_spot_are_refused_before_anything_starts(gcs_main, monkeypatch,
                                                                                        tmp_path):
    """paper-1 and paper-2 both start at (5, 20): in one world that is a crash at t = 0, so
    the fleet says so in one line (exit 2) instead of flying it; copies of one scenario
    and vehicles 1 m apart are flown."""
    started = []
    monkeypatch.setattr(fleet.subprocess, "Popen", lambda *a, **k: started.append(a))
    out = tmp_path / "out"
    rc, so, err = gcs_main("fly", "paper-1", "paper-2", "--out", str(out), "--instance", "90")
    lines = err.strip().splitlines()
    assert rc == 2 and so == "" and len(lines) == 1, err
    assert "vehicles 1 (paper-1) and 2 (paper-2) start 0.00 m apart" in lines[0]
    assert started == [] and not out.exists()
    near = tmp_path / "near.yaml"
    near.write_text("start: [5, 21]\npath: [[5, 21], [60, 21]]\n")
    groups = fleet.world_groups(["paper-1", str(near)])
    assert fleet.overlapping_starts(["paper-1", str(near)], groups) is None          # 1 m apart
    assert fleet.overlapping_starts(["paper-1", "paper-1"], fleet.world_groups(["paper-1"] * 2)) is None
