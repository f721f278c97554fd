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
    monkeypatch.setattr(cli, "fly_fleet", lambda *a: calls.append(("fleet", *a)) or 3)
    assert gcs_main("fly", "paper-2", "--count", "1", "--out", str(tmp_path / "r"))[0] == 0
    assert gcs_main("fly", "paper-2", "--count", "3", "--instance", "5", "--speed", "2", "--seed", "7",
                    "--out", str(tmp_path / "f"))[0] == 3
    assert calls == [("one", tmp_path / "r", None),                # today's flight, today's folder
                     ("fleet", "paper-2", tmp_path / "f", 3, 5, "2", 7)]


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
    monkeypatch.setattr(fleet.subprocess, "Popen", Done)
    monkeypatch.setattr(fleet, "busy_port", lambda n: None)
    monkeypatch.setattr(fleet.os, "sched_getaffinity", lambda pid: {0, 1})
    assert fleet.fly_fleet("paper-2", tmp_path / "f", 3, 7) == 0
    assert [c[c.index("--instance") + 1] for c in cmds] == ["7", "8", "9"]
    assert [c[c.index("--out") + 1] for c in cmds] == [str(tmp_path / "f" / f"vehicle-{i}") for i in (1, 2, 3)]
    assert [c[c.index("--lockstep-core") + 1] for c in cmds] == ["1", "0", "1"]   # the last core first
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
    assert lines[2].startswith("2 vehicles: 2 of 2 goal_reached")
    assert sorted(f.name for f in out.iterdir()) == ["fleet.json", "vehicle-1", "vehicle-2"]
    rows = json.loads((out / "fleet.json").read_text())["vehicles"]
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
