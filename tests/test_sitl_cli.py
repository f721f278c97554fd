"""`uqh-sitl run` as a user runs it, and scenario-file validation."""
import csv
import json
import subprocess
import sys
import textwrap

import pytest

from uqh_sitl.scenarios.scenario import ScenarioError, load_scenario, parse_scenario

pytestmark = pytest.mark.process

GOOD = {"start": [5, 20], "path": [[0, 0], [250, 150]]}


def run_cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "uqh_sitl.cli", *args], capture_output=True,
                          text=True, timeout=300, cwd=cwd)


def test_run_writes_the_report_folder(tmp_path):
    out = tmp_path / "rep"
    p = run_cli("run", "paper-1", "--out", str(out), cwd=tmp_path)   # bundled name, any directory
    assert p.returncode == 0, p.stderr
    assert "goal_reached" in p.stdout
    s = json.loads((out / "summary.json").read_text())
    for key in ("outcome", "reached_goal", "collided", "min_clearance_m", "xtrack_rms_m",
                "path_length_m", "flight_time_s", "sim_time_s", "wall_time_s"):
        assert key in s
    assert s["outcome"] == "goal_reached" and s["reached_goal"] and not s["collided"]
    with open(out / "trajectory.csv") as f:
        rows = list(csv.reader(f))
    assert rows[0] == ["t", "x_east", "y_north", "z_up", "vx", "vy", "vz", "roll", "pitch", "yaw",
                       "xtrack", "xtrack_est", "mode", "motor1", "motor2", "motor3", "motor4"]
    assert len(rows) > 1000
    for name in ("path.png", "xtrack.png", "height.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(out.glob(".*tmp*"))


def test_run_no_path_exits_3_and_still_reports(tmp_path):
    ring = "\n".join(f"  - circle: {{center: [{200 + 25 * c:.2f}, {25 * s:.2f}], radius: 10}}"
                     for c, s in [(1, 0), (0.7071, 0.7071), (0, 1), (-0.7071, 0.7071), (-1, 0),
                                  (-0.7071, -0.7071), (0, -1), (0.7071, -0.7071)])
    f = tmp_path / "walled.yaml"
    f.write_text(f"start: [0, 0]\npath: [[0, 0], [200, 0]]\nduration: 60\nobstacles:\n{ring}\n")
    p = run_cli("run", str(f), "--out", str(tmp_path / "o"), "--no-plots")
    assert p.returncode == 3, p.stderr
    assert json.loads((tmp_path / "o" / "summary.json").read_text())["outcome"] == "no_path"


@pytest.mark.parametrize("text,needle", [
    ("start: [5, 20]\n", "'path'"),
    ("start: [5, 20]\npath: [[0, 0], [9, 9]]\nbogus: 1\n", "'bogus'"),
    ("start: [5, x]\npath: [[0, 0], [9, 9]]\n", "start[1]"),
    ("start: [5, 20]\npath: [[0, 0], [9, 9]]\nobstacles:\n  - polygon: [[0, 50], [1, 50]]\n", "obstacles[0].polygon"),
    ("start: [5, 20]\npath: [[0, 0], [9, 9]]\nobstacles:\n  - polygon: [[0, 50], [10, 60], [10, 50], [0, 60]]\n", "self-intersecting"),
    ("start: [5, 20]\npath: [[0, 0], [9, 9]]\nobstacles:\n  - circle: {center: [5, 20], radius: 3}\n", "start"),
    ("start: [5, 20]\npath: [[0, 0], [50, 50]]\nobstacles:\n  - circle: {center: [50, 50], radius: 3}\n", "path[1]"),
    ("start: [5, 20]\npath: [[0, 0], [9, 9]]\nspeed: -1\n", "speed"),
    ("start: [5, 20]\npath: [[0, 0], [9, 9]]\nnoise: {position: 0.1, colour: 2}\n", "'colour'"),
    ("start: [5, 20\npath: oops", "not valid YAML"),
])
def test_bad_scenario_is_one_line_exit_2(tmp_path, text, needle):
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    out = tmp_path / "out"
    p = run_cli("run", str(f), "--out", str(out))
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in p.stderr
    assert not out.exists()          # nothing half-written


@pytest.mark.parametrize("args,needle", [
    (["run", "no-such-file.yaml"], "no such file"),
    (["run", "paper-1", "--seed", "x"], "--seed"),
    (["run", "paper-1", "--param", "NOPE=1"], "NOPE"),
    (["run", "paper-1", "--param", "GD_KC=abc"], "GD_KC"),
    (["run", "paper-1", "--law", "magic"], "--law"),
    (["fly"], "unrecognized arguments"),
])
def test_bad_flags_are_one_line_exit_2(tmp_path, args, needle):
    p = run_cli(*args, "--out", str(tmp_path / "o"))
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], p.stderr
    assert not (tmp_path / "o").exists()


def test_parse_accepts_the_design_example():
    scn = parse_scenario(dict(GOOD, name="x", home={"lat": 48.6656, "lon": 6.1557, "alt": 200},
                              altitude=10, speed=10, duration=80,
                              obstacles=[{"polygon": [[145, 65], [175, 65], [175, 95], [145, 95]]},
                                         {"circle": {"center": [95, 60], "radius": 8}}],
                              wind={"mean": [0, 0], "gust_std": 0},
                              noise={"position": 0.0, "velocity": 0.0, "heading_deg": 0.0}))
    assert scn.goal == (250.0, 150.0) and len(scn.obstacles) == 2


def test_overlapping_obstacles_are_valid():
    parse_scenario(dict(GOOD, obstacles=[{"polygon": [[100, 0], [110, 0], [110, 10], [100, 10]]},
                                         {"polygon": [[105, 5], [115, 5], [115, 15], [105, 15]]}]))


def test_bundled_scenarios_load():
    for name in ("paper-1", "paper-2", "paper-1-noisy", "paper-2-noisy"):
        scn = load_scenario(name)
        assert scn.start == (5.0, 20.0) and scn.path == [(0.0, 0.0), (250.0, 150.0)]
    assert len(load_scenario("paper-2").obstacles) == 3
    with pytest.raises(ScenarioError):
        load_scenario("paper-9")


def test_a_southern_home_with_a_negative_latitude_is_a_value_not_a_flag():
    # ArduPilot's default site (CMAC) is -35.36,149.16,584: argparse alone reads it as a flag
    from uqh_sitl.runner.process import build_parser
    a = build_parser().parse_args(["--home", "-35.363261,149.165230,584", "--seed", "-1",
                                   "--position-lost-at", "-.5"])
    assert (a.home, a.seed, a.position_lost_at) == ("-35.363261,149.165230,584", -1, "-.5")
    from groundstation.cli import build_parser as gcs_parser
    g = gcs_parser().parse_args(["fly", "paper-1", "--seed", "-2", "--timeout", "-1e-3"])
    assert (g.seed, g.timeout) == (-2, -1e-3)
    # a flag after a flag is still a flag
    with pytest.raises(SystemExit):
        build_parser().parse_args(["--home", "--seed", "1"])
