"""uqh_sitl.api, the ground station's view of the simulator: the truth log read back as
typed rows, the simulator's command line, and that none of it loads the flight stack."""
import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

from groundstation.fly import _truth_rows
from uqh_sitl.api import TruthRow, read_truth_log, simulator_command
from uqh_sitl.runner.process import TRUTH_COLUMNS, build_parser

ROOT = Path(__file__).resolve().parents[1]


def _log(tmp_path, lines):
    p = tmp_path / "truth.csv"
    p.write_text(",".join(TRUTH_COLUMNS) + "\n" + "".join(ln + "\n" for ln in lines))
    return p


def test_the_truth_log_reads_back_as_named_rows(tmp_path):
    p = _log(tmp_path, ["0.0040,1.5,-2.25,0.0,0.1,0.2,-0.3,0.01,0.02,1.57,0.5,0.25,0.125,0.0,0",
                        "0.0080,1.6,-2.5,0.2,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,1",
                        "0.0120,1.7,-2.5,0.3"])          # cut short by the process's stop
    rows = read_truth_log(p)
    assert len(rows) == 2
    a, b = rows
    assert (a.t_s, a.x_m, a.y_m, a.z_m) == (0.004, 1.5, -2.25, 0.0)
    assert (a.vx_mps, a.vy_mps, a.vz_mps) == (0.1, 0.2, -0.3)
    assert (a.roll_rad, a.pitch_rad, a.yaw_rad) == (0.01, 0.02, 1.57)
    assert a.motors == (0.5, 0.25, 0.125, 0.0) and not a.motors_off and a.collided is False
    assert b.motors_off and b.collided is True
    with pytest.raises(AttributeError):
        a.z_m = 1.0                                     # frozen


def test_a_line_that_is_not_numbers_ends_the_log(tmp_path):
    p = _log(tmp_path, ["0.004," + ",".join(["0"] * 14), "0.008,x" + ",0" * 13, "0.012," + ",".join(["0"] * 14)])
    assert [r.t_s for r in read_truth_log(p)] == [0.004]


def test_the_ground_station_cuts_the_log_at_the_landing(tmp_path):
    on, off = "0.5,0.5,0.5,0.5", "0.0,0.0,0.0,0.0"
    lines = [f"0.004,0,0,0.0,0,0,0,0,0,0,{on},0",      # on the ground, motors running
             f"0.008,0,0,0.05,0,0,0,0,0,0,{off},0",    # motors 0 before take-off: not a landing
             f"0.012,0,0,1.0,0,0,0,0,0,0,{off},0",     # in the air, all four 0 a moment: not a landing
             f"0.016,0,0,0.05,0,0,0,0,0,0,{on},0",     # down, motors still running
             f"0.020,0,0,0.0,0,0,0,0,0,0,{off},0",     # down and disarmed: the landing
             f"0.024,0,0,0.0,0,0,0,0,0,0,{off},0"]
    p = _log(tmp_path, lines)
    assert [r.t_s for r in _truth_rows(p)] == [0.004, 0.008, 0.012, 0.016, 0.020]
    assert [r.t_s for r in _truth_rows(p, cut=False)][-1] == 0.024
    assert all(isinstance(r, TruthRow) for r in _truth_rows(p))


def test_the_simulator_command_is_the_simulator_process_with_these_flags(tmp_path):
    cmd = simulator_command("udpout:127.0.0.1:14999", "paper-1", "max", 7, truth_log=tmp_path / "t.csv",
                            log_hz=250, extra=["--cpu", "1"])
    assert cmd[:3] == [sys.executable, "-m", "uqh_sitl.runner.process"]
    assert importlib.util.find_spec(cmd[2]) is not None
    a = build_parser().parse_args(cmd[3:])
    assert (a.autopilot, a.scenario, a.speed, a.seed) == ("udpout:127.0.0.1:14999", "paper-1", "max", 7)
    assert (a.log, a.log_hz, a.wait_armed, a.cpu) == (str(tmp_path / "t.csv"), "250", True, 1)
    b = build_parser().parse_args(simulator_command("udpin:127.0.0.1:1", "x.yaml", wait_armed=False)[3:])
    assert b.log is None and not b.wait_armed


def test_the_ground_station_loads_no_part_of_the_flight_stack():
    # at run time as import-linter says statically: `uqh-gcs` starts the autopilot as a process
    code = ("import sys, groundstation.cli, groundstation.fly, groundstation.plot, uqh_sitl.api; "
            "print(' '.join(sorted(m for m in sys.modules if m.startswith('autopilot.'))))")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120,
                       env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
    assert r.returncode == 0, r.stderr[-2000:]
    loaded = r.stdout.split()
    assert "autopilot.mavlink.items" in loaded          # what it does use
    stages = ("autopilot.compose", "autopilot.flight", "autopilot.params", "autopilot.navigation",
              "autopilot.guidance", "autopilot.avoidance", "autopilot.control", "autopilot.endpoint")
    assert [m for m in loaded if m.startswith(stages)] == []
