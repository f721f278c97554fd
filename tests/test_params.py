"""ArduCopter's parameter table (issue 18 item 1): names, MAVLink types, defaults and
ranges; an out-of-range set stored with a warning, NaN/inf/unsafe values refused;
ArduCopter's names of uqh's gains; persistence by default (docs/contract.md §4.4, §4.7)."""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from autopilot.endpoint.parameters import pack_params
from autopilot.endpoint.process import build_parser, storage_folder
from autopilot.endpoint.storage import Storage
from autopilot.mavlink.dialect import mav
from autopilot.params import ALIASES, SPECS, TYPE_LIMITS, Params
from tools.harness import Vehicle as _HarnessVehicle
from vehicle import Vehicle

ROOT = Path(__file__).resolve().parent.parent

T = {"INT8": mav.MAV_PARAM_TYPE_INT8, "INT16": mav.MAV_PARAM_TYPE_INT16, "INT32": mav.MAV_PARAM_TYPE_INT32,
     "REAL32": mav.MAV_PARAM_TYPE_REAL32}

# (name, MAVLink type, ArduCopter's default, documented range) as ArduCopter 4.x declares them
ARDUCOPTER = [
    ("MOT_SPIN_MIN", "REAL32", 0.15, (0.0, 0.3)), ("MOT_SPIN_ARM", "REAL32", 0.10, (0.0, 0.2)),
    ("MOT_SPIN_MAX", "REAL32", 0.95, (0.9, 1.0)), ("MOT_THST_EXPO", "REAL32", 0.65, None),
    ("MOT_THST_HOVER", "REAL32", 0.35, None), ("MOT_PWM_MIN", "INT16", 1000, (0, 2000)),
    ("MOT_PWM_MAX", "INT16", 2000, (0, 2000)), ("MOT_PWM_TYPE", "INT8", 0, None),
    ("MOT_HOVER_LEARN", "INT8", 2, (0, 2)),
    ("WPNAV_SPEED", "REAL32", 1000.0, (10, 2000)), ("WPNAV_RADIUS", "REAL32", 200.0, (5, 1000)),
    ("WPNAV_SPEED_UP", "REAL32", 250.0, (10, 1000)), ("WPNAV_SPEED_DN", "REAL32", 150.0, (10, 500)),
    ("WPNAV_ACCEL_Z", "REAL32", 100.0, (50, 500)), ("WPNAV_RFND_USE", "INT8", 1, (0, 1)),
    ("WPNAV_JERK", "REAL32", 1.0, (1, 20)), ("WPNAV_TER_MARGIN", "REAL32", 10.0, (0.1, 100)),
    ("WPNAV_ACCEL_C", "REAL32", 0.0, (0, 500)),
    ("LOIT_SPEED", "REAL32", 1250.0, (20, 3500)), ("LOIT_ACC_MAX", "REAL32", 500.0, (100, 981)),
    ("LOIT_BRK_ACCEL", "REAL32", 250.0, (25, 250)), ("LOIT_BRK_DELAY", "REAL32", 1.0, (0, 2)),
    ("PILOT_SPEED_UP", "INT16", 250, (50, 500)), ("PILOT_ACCEL_Z", "INT16", 250, (50, 500)),
    ("RC1_MIN", "INT16", 1100, (800, 2200)), ("RC16_MAX", "INT16", 1900, (800, 2200)),
    ("RC8_TRIM", "INT16", 1500, (800, 2200)), ("RC3_DZ", "INT16", 0, (0, 200)),
    ("RCMAP_THROTTLE", "INT8", 3, (1, 16)), ("FLTMODE1", "INT8", 0, None), ("FLTMODE6", "INT8", 0, None),
    ("FLTMODE_CH", "INT8", 5, None), ("ARMING_CHECK", "INT32", 1, None),
    ("SERIAL0_PROTOCOL", "INT8", 2, None), ("SERIAL0_BAUD", "INT32", 115, None),
    ("SERIAL3_PROTOCOL", "INT8", 5, None), ("SR0_POSITION", "INT16", 10, (0, 50)),
    ("ATC_ANG_RLL_P", "REAL32", 4.5, (3, 12)), ("ATC_RAT_RLL_P", "REAL32", 0.135, None),
    ("PSC_POSZ_P", "REAL32", 1.0, None), ("COMPASS_OFS_X", "REAL32", 0.0, (-400, 400)),
    ("INS_ACCSCAL_Z", "REAL32", 1.0, (0.8, 1.2)),
    ("RTL_ALT", "INT32", 1000, None), ("LAND_SPEED", "INT16", 100, (30, 200)),   # uqh's defaults (§4.4)
    ("ANGLE_MAX", "INT16", 3500, (1000, 8000)), ("SYSID_THISMAV", "INT16", 1, None),
    ("FS_GCS_ENABLE", "INT8", 0, (0, 7)), ("FS_OPTIONS", "INT32", 16, None), ("FENCE_TYPE", "INT8", 7, None),
]


@pytest.mark.parametrize("name, ptype, default, rng", ARDUCOPTER)
def test_arducopters_parameters_have_its_types_defaults_and_ranges(name, ptype, default, rng):
    s = SPECS[name]
    assert s.arducopter and s.mav_type == ptype and Params()[name] == pytest.approx(default)
    assert s.kind is (float if ptype == "REAL32" else int)
    if rng:
        assert (s.lo, s.hi) == pytest.approx(rng)


def test_the_table_is_consistent():
    names = Params.names()
    assert len(names) == len(set(names)) and all(len(n) <= 16 for n in names)
    # all of ArduCopter 4.x's WPNAV_* (MAVProxy's `param show WPNAV*`)
    assert {n for n in names if n.startswith("WPNAV_")} == {
        "WPNAV_SPEED", "WPNAV_RADIUS", "WPNAV_SPEED_UP", "WPNAV_SPEED_DN", "WPNAV_ACCEL", "WPNAV_ACCEL_Z",
        "WPNAV_RFND_USE", "WPNAV_JERK", "WPNAV_TER_MARGIN", "WPNAV_ACCEL_C"}
    assert {f"RC{c}_{f}" for c in range(1, 17) for f in ("MIN", "MAX", "TRIM", "DZ")} <= set(names)
    assert {f"SERIAL{n}_{f}" for n in range(8) for f in ("PROTOCOL", "BAUD", "OPTIONS")} <= set(names)
    p = Params()
    for n in names:
        s = SPECS[n]
        tlo, thi = TYPE_LIMITS[s.mav_type]
        lo, hi = s.safe
        # defaults inside the documented range, the safe bounds and the type
        assert tlo <= lo <= s.lo <= p[n] <= s.hi <= hi <= thi or (not s.arducopter and lo == s.lo), n
        assert s.arducopter or (lo, hi) == (s.lo, s.hi)


def test_param_value_carries_arducopters_type():
    v = Vehicle()
    for name, ptype in (("MOT_SPIN_MIN", "REAL32"), ("MOT_PWM_MIN", "INT16"), ("FLTMODE1", "INT8"),
                        ("ARMING_CHECK", "INT32"), ("GD_LAW", "INT32")):
        v.send(mav.MAVLink_param_request_read_message(1, 1, name.encode(), -1))
        pv = v.take("PARAM_VALUE")[0]
        assert pv.param_id == name and pv.param_type == T[ptype], name
    # the packed file (MAVLink FTP) carries the same types, as MAVProxy decodes them
    from MAVProxy.modules.lib.param_ftp import ftp_param_decode
    got = {n.decode(): t for n, _v, t in ftp_param_decode(pack_params(v.flight.p, None)).params}
    assert got["MOT_PWM_MIN"] == 2 and got["FLTMODE1"] == 1 and got["ARMING_CHECK"] == 3 and got["MOT_SPIN_MIN"] == 4


def _statustexts(v):
    v.poll()
    return [t.text for t in v.take("STATUSTEXT")]


def test_an_out_of_range_set_is_stored_with_one_warning_per_set(tmp_path):
    v = Vehicle(storage=tmp_path)
    v.step(2)
    _statustexts(v)
    for _ in range(2):                     # MAVProxy sends a set again when it waits: one warning each
        v.send(mav.MAVLink_param_set_message(1, 1, b"FS_EKF_THRESH", 100.0, mav.MAV_PARAM_TYPE_REAL32))
        assert not v.take("PARAM_ERROR")
        assert [m.param_value for m in v.take("PARAM_VALUE")] == [100.0]
        assert [t for t in _statustexts(v) if "FS_EKF_THRESH" in t] == ["FS_EKF_THRESH 100 outside 0..1: stored"]
    assert json.loads((tmp_path / "params.json").read_text())["FS_EKF_THRESH"] == 100.0
    # an integer parameter: rounded, stored, warned
    v.send(mav.MAVLink_param_set_message(1, 1, b"RC1_MIN", 700.4, mav.MAV_PARAM_TYPE_REAL32))
    assert v.take("PARAM_VALUE")[0].param_value == 700
    assert "RC1_MIN 700 outside 800..2200: stored" in _statustexts(v)
    # inside the range: no warning
    v.send(mav.MAVLink_param_set_message(1, 1, b"MOT_SPIN_MIN", 0.2, mav.MAV_PARAM_TYPE_REAL32))
    assert v.take("PARAM_VALUE")[0].param_value == pytest.approx(0.2)
    assert not [t for t in _statustexts(v) if "MOT_SPIN_MIN" in t]
    again = Vehicle(storage=tmp_path)
    assert again.flight.p["FS_EKF_THRESH"] == 100.0 and again.flight.p["RC1_MIN"] == 700
    assert again.flight.p["MOT_SPIN_MIN"] == pytest.approx(0.2)


@pytest.mark.parametrize("name, value, error, reason", [
    (b"WPNAV_SPEED", math.nan, "VALUE_OUT_OF_RANGE", "WPNAV_SPEED nan refused: not a finite number"),
    (b"MOT_SPIN_MIN", math.inf, "VALUE_OUT_OF_RANGE", "MOT_SPIN_MIN inf refused: not a finite number"),
    (b"ANGLE_MAX", 9000.0, "VALUE_OUT_OF_RANGE", "ANGLE_MAX 9000 refused: unsafe outside 100..8500"),
    (b"WPNAV_RADIUS", 0.0, "VALUE_OUT_OF_RANGE", "WPNAV_RADIUS 0 refused: unsafe outside 1..100000"),
    (b"FS_GCS_ENABLE", 9.0, "VALUE_OUT_OF_RANGE", "FS_GCS_ENABLE 9 refused: unsafe outside 0..7"),
    (b"FLTMODE1", 300.0, "VALUE_OUT_OF_RANGE", "FLTMODE1 300 refused: unsafe outside -128..127"),
    (b"COMPASS_DEV_ID", 5.0, "READ_ONLY", "Param write denied (COMPASS_DEV_ID)"),
    (b"GD_KC", 1e6, "VALUE_OUT_OF_RANGE", "parameter GD_KC: 1000000.0 outside [0.0, 10.0]"),  # uqh's own
])
def test_nan_inf_unsafe_and_read_only_values_are_refused_with_a_reason(tmp_path, name, value, error, reason):
    v = Vehicle(storage=tmp_path)
    before = v.flight.p[name.decode()]
    v.send(mav.MAVLink_param_set_message(1, 1, name, value, mav.MAV_PARAM_TYPE_REAL32))
    err = v.take("PARAM_ERROR")
    assert [e.error for e in err] == [getattr(mav, f"MAV_PARAM_ERROR_{error}")]
    assert [m.param_value for m in v.take("PARAM_VALUE")] == [pytest.approx(before)]    # the old value echoed
    assert reason in _statustexts(v)
    assert v.flight.p[name.decode()] == before and not (tmp_path / "params.json").exists()


def test_arducopters_names_of_uqhs_gains_set_them():
    v = Vehicle()
    v.step(1)
    assert ALIASES == {"PSC_POSXY_P": "POS_KP", "PSC_VELXY_P": "VEL_KP", "PSC_VELXY_I": "VEL_KI"}
    v.send(mav.MAVLink_param_set_message(1, 1, b"PSC_POSXY_P", 0.9, mav.MAV_PARAM_TYPE_REAL32))
    echoed = {m.param_id: m.param_value for m in v.take("PARAM_VALUE")}
    assert echoed == {"PSC_POSXY_P": pytest.approx(0.9), "POS_KP": pytest.approx(0.9)}
    v.send(mav.MAVLink_param_set_message(1, 1, b"VEL_KP", 1.4, mav.MAV_PARAM_TYPE_REAL32))
    assert {m.param_id for m in v.take("PARAM_VALUE")} == {"VEL_KP", "PSC_VELXY_P"}
    v.step(1)
    assert v.flight.guidance.cfg.pos_kp == pytest.approx(0.9)
    assert v.flight.control.cfg.vel_kp == pytest.approx(1.4)
    v.send(mav.MAVLink_param_request_read_message(1, 1, b"PSC_VELXY_P", -1))
    assert v.take("PARAM_VALUE")[0].param_value == pytest.approx(1.4)


def test_aliases_persist_under_uqhs_name(tmp_path):
    v = Vehicle(storage=tmp_path)
    v.send(mav.MAVLink_param_set_message(1, 1, b"PSC_VELXY_I", 0.5, mav.MAV_PARAM_TYPE_REAL32))
    assert json.loads((tmp_path / "params.json").read_text()) == {"VEL_KI": 0.5}
    assert Vehicle(storage=tmp_path).flight.p["PSC_VELXY_I"] == 0.5


def test_the_default_storage_folder_is_per_instance():
    ap = build_parser()
    assert storage_folder(ap.parse_args([])) == "uqh-storage-4560"
    assert storage_folder(ap.parse_args(["--sim", "udpin:127.0.0.1:5123"])) == "uqh-storage-5123"
    assert storage_folder(ap.parse_args(["--storage", "mine"])) == "mine"
    assert storage_folder(ap.parse_args(["--no-storage"])) is None
    with pytest.raises(ValueError, match="--storage and --no-storage"):
        storage_folder(ap.parse_args(["--storage", "mine", "--no-storage"]))


def test_a_params_file_is_read_as_parameter_sets(tmp_path, capsys):
    from autopilot.endpoint.process import main
    bad = tmp_path / "bad.yaml"
    bad.write_text("ANGLE_MAX: 9000\n")
    assert main(["--params", str(bad), "--sim", "udpin:127.0.0.1:1", "--no-storage"]) == 2
    assert capsys.readouterr().err == f"uqh-autopilot: error: {bad}: ANGLE_MAX 9000 refused: unsafe outside 100..8500\n"
    p = Params.from_yaml(_write(tmp_path / "ok.yaml", "WPNAV_SPEED: 5000\nMOT_SPIN_MIN: 0.2\n"))
    assert p["WPNAV_SPEED"] == 5000 and p["MOT_SPIN_MIN"] == 0.2    # outside the range: stored, as a set


def _write(path, text):
    path.write_text(text)
    return path


def test_storage_is_made_at_the_first_save_and_wiped_on_request(tmp_path):
    d = tmp_path / "uqh-storage-4560"
    s = Storage(d, lazy=True)
    assert not d.exists() and s.load("params.json", {}) == {}
    s.save("params.json", {"MOT_SPIN_MIN": 0.2})
    s.save("mission.json", [])
    (d / "fence.json.bad-1").write_text("kept for inspection")
    assert Storage(d, lazy=True).wipe() == ["mission.json", "params.json"]
    assert sorted(p.name for p in d.iterdir()) == ["fence.json.bad-1"]
    assert Storage(tmp_path / "nothing", lazy=True).wipe() == [] and not (tmp_path / "nothing").exists()


# -- over loopback: pymavlink against uqh-autopilot --------------------------------------
def _start(cwd, sim_port, gcs_port, *extra):
    """uqh-autopilot of this tree, run in the folder `cwd` (so this tree first on its path)."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))}
    return subprocess.Popen([sys.executable, "-m", "autopilot", "--sim", f"udpin:127.0.0.1:{sim_port}",
                             "--gcs", f"udpout:127.0.0.1:{gcs_port}", *extra], cwd=cwd, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)


_stop = _HarnessVehicle._stop     # terminate, then kill after 5 s


def _read(c, name):
    from sitl import recv
    c.mav.param_request_read_send(1, 1, name.encode(), -1)
    return recv(c, "PARAM_VALUE", 5, lambda m: m.param_id == name)


@pytest.mark.process
def test_pymavlink_sets_reads_and_the_values_persist_by_default(tmp_path):
    """MOT_SPIN_MIN read and set, WPNAV_SPEED 5000 stored with a STATUSTEXT, both back
    after a restart without --storage (the default folder in the working directory),
    gone after --wipe."""
    from sitl import connect, free_port, recv
    sim_port, gcs_port = free_port(), free_port()
    p = _start(tmp_path, sim_port, gcs_port)
    c = None
    try:
        c = connect(gcs_port)
        m = _read(c, "MOT_SPIN_MIN")
        assert m.param_value == pytest.approx(0.15) and m.param_type == mav.MAV_PARAM_TYPE_REAL32
        c.mav.param_set_send(1, 1, b"MOT_SPIN_MIN", 0.2, mav.MAV_PARAM_TYPE_REAL32)
        assert recv(c, "PARAM_VALUE", 5, lambda m: m.param_id == "MOT_SPIN_MIN").param_value == pytest.approx(0.2)
        c.mav.param_set_send(1, 1, b"WPNAV_SPEED", 5000, mav.MAV_PARAM_TYPE_REAL32)
        assert recv(c, "PARAM_VALUE", 5, lambda m: m.param_id == "WPNAV_SPEED").param_value == 5000
        st = recv(c, "STATUSTEXT", 5, lambda m: "WPNAV_SPEED" in m.text)
        assert st.text == "WPNAV_SPEED 5000 outside 10..2000: stored" and st.severity == mav.MAV_SEVERITY_WARNING
        c.close()
        c = None
        _stop(p)
        folder = tmp_path / f"uqh-storage-{sim_port}"
        assert json.loads((folder / "params.json").read_text()) == {"MOT_SPIN_MIN": pytest.approx(0.2),
                                                                    "WPNAV_SPEED": 5000.0}
        p = _start(tmp_path, sim_port, gcs_port)            # restarted in the same folder: kept
        c = connect(gcs_port)
        assert _read(c, "MOT_SPIN_MIN").param_value == pytest.approx(0.2)
        assert _read(c, "WPNAV_SPEED").param_value == 5000
        c.close()
        c = None
        _stop(p)
        p = _start(tmp_path, sim_port, gcs_port, "--wipe")  # started clean
        c = connect(gcs_port)
        assert _read(c, "MOT_SPIN_MIN").param_value == pytest.approx(0.15)
        assert _read(c, "WPNAV_SPEED").param_value == 1000
        time.sleep(0.2)
    finally:
        if c is not None:
            c.close()
        _stop(p)
    out = p.stdout.read()
    assert f"storage uqh-storage-{sim_port}" in out, out
