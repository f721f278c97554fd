"""`uqh-gcs plot` draws as the report does: GD_TS and AVD_MARGIN of the flight (from
summary.json, or the tlog's PARAM_VALUEs), the scenario's name (from the report folder),
the report's default only when nothing says otherwise, with a note."""
import json
import struct

import pytest

import groundstation.plot as gplot
from autopilot.mavlink.wire import MavWire
from autopilot.mavlink.dialect import mav
from autopilot.mavlink.items import MISSION
from uqh_sitl.evaluation.report import write_report
from uqh_sitl.scenarios.scenario import load_scenario


@pytest.fixture
def drawn(monkeypatch):
    calls = []

    def fake(scn, a, out, margin=5.0, Ts=1.0, crash=None):
        calls.append({"name": scn.name, "margin": margin, "Ts": Ts, "rows": len(a), "obstacles": len(scn.obstacles),
                      "crash": crash})
    monkeypatch.setattr(gplot, "plot_report", fake)
    return calls


def _folder(tmp_path, summary_extra, drop=()):
    from uqh_sitl.api import RunResult
    scn = load_scenario("paper-2")
    res = RunResult(scn, [(t * 0.02, 5 + t, 20, 10, 1, 0, 0, 0, 0, 0, 0.1, 0.1, "AUTO", 0.5, 0.5, 0.5, 0.5)
                          for t in range(50)], [5.0, 6.0], [20.0, 20.0])
    write_report(res, tmp_path, plots=False)
    s = json.loads((tmp_path / "summary.json").read_text())
    s.update(summary_extra)
    for k in drop:
        s.pop(k, None)
    (tmp_path / "summary.json").write_text(json.dumps(s))
    return tmp_path


def test_folder_plot_takes_ts_margin_and_name_from_the_report(tmp_path, drawn):
    gplot.plot(_folder(tmp_path, {"gd_ts_s": 0.25, "avd_margin_m": 7.5}), tmp_path / "out")
    assert drawn == [{"name": "paper-2", "margin": 7.5, "Ts": 0.25, "rows": 50, "obstacles": 3, "crash": None}]


def test_folder_plot_marks_the_reports_crash(tmp_path, drawn):
    crash = {"t_s": 16.496, "x_m": 94.04, "y_m": 56.58, "vz_mps": -13.95, "vh_mps": 9.9, "tilt_deg": 24.2}
    gplot.plot(_folder(tmp_path, {"outcome": "crash", "crash": crash}), tmp_path / "out")
    assert drawn[-1]["crash"] == crash
    gplot.plot(_folder(tmp_path, {"outcome": "crash", "crash": {"t_s": "soon"}}), tmp_path / "out")
    assert drawn[-1]["crash"] is None          # not a crash record: nothing marked


def test_a_report_that_does_not_say_uses_the_defaults_and_says_so(tmp_path, drawn, capsys):
    # a report folder from before the settings were written into summary.json
    gplot.plot(_folder(tmp_path, {}, drop=("gd_ts_s", "avd_margin_m")), tmp_path / "out")
    assert drawn[0]["Ts"] == 0.5 and drawn[0]["margin"] == 5.0          # the parameter table's, not 1 s
    err = capsys.readouterr().err
    assert "GD_TS" in err and "AVD_MARGIN" in err


def _tlog(path, ts=None, margin=None, n=30):
    w = MavWire(1, 1)
    with open(path, "wb") as f:
        def put(msg, t):
            f.write(struct.pack(">Q", int(1.7e15 + t * 1e6)) + w.pack(msg))
        for name, v in (("GD_TS", ts), ("AVD_MARGIN", margin)):
            if v is not None:
                put(mav.MAVLink_param_value_message(name.encode(), v, 9, 90, 3), 0)
        for k in range(n):
            put(mav.MAVLink_local_position_ned_message(k * 100, 20, 5 + k, -10, 0, 1, 0), k * 0.1)


def test_tlog_plot_takes_ts_and_margin_from_its_param_values_and_the_name_from_the_folder(tmp_path, drawn):
    _folder(tmp_path, {"gd_ts_s": 0.9})
    _tlog(tmp_path / "flight.tlog", ts=0.25, margin=6.0)
    gplot.plot(tmp_path / "flight.tlog", tmp_path / "out")
    assert drawn == [{"name": "paper-2", "margin": 6.0, "Ts": 0.25, "rows": 30, "obstacles": 0, "crash": None}]


def test_a_lone_tlog_is_named_by_its_file(tmp_path, drawn, capsys):
    _tlog(tmp_path / "mine.tlog")
    gplot.plot(tmp_path / "mine.tlog", tmp_path / "out")
    assert drawn[0]["name"] == "mine.tlog" and drawn[0]["Ts"] == 0.5
    assert "no PARAM_VALUE" in capsys.readouterr().err


def _read_by_pymavlink(path):
    """The definition: every message decoded by pymavlink's reader (the old way)."""
    from pymavlink import mavutil
    from autopilot.mavlink.items import FENCE, MISSION, Item
    from groundstation.paramproto import param_name
    log = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    track, est, items, params = [], {}, {MISSION: {}, FENCE: {}}, {}
    while True:
        m = log.recv_match()
        if m is None:
            break
        t = m.get_type()
        if t == "LOCAL_POSITION_NED":
            track.append([m.time_boot_ms / 1000.0, m.y, m.x, -m.z, m.vy, m.vx, -m.vz])
        elif t == "NAMED_VALUE_FLOAT" and m.name.rstrip("\0") == "xt_est":
            est[round(m.time_boot_ms / 1000.0, 3)] = m.value
        elif t == "MISSION_ITEM_INT" and m.mission_type in items:
            items[m.mission_type][m.seq] = Item.from_msg(m)
        elif t == "PARAM_VALUE":
            params[param_name(m.param_id)] = float(m.param_value)
    return track, est, items, params


def _synthetic_tlog(p, noise: bool):
    import random
    rng, nrng = random.Random(5), random.Random(9)
    w = MavWire(1, 1)
    with open(p, "wb") as f:
        def put(msg, t):
            f.write(struct.pack(">Q", int(1.7e15 + t * 1e6)) + w.pack(msg))
        put(mav.MAVLink_param_value_message(b"GD_TS", 0.25, 9, 90, 3), 0)
        for k in range(3000):
            t = k * 0.02
            put(mav.MAVLink_local_position_ned_message(k * 20, rng.uniform(-99, 99), rng.uniform(-99, 99),
                                                       -10.0, 0.0, rng.uniform(-9, 9), 0.0), t)  # vz 0: truncated
            put(mav.MAVLink_attitude_message(k * 20, 0.1, 0.2, 0.3, 0, 0, 0), t)      # skipped unread
            if k % 5 == 0:
                put(mav.MAVLink_named_value_float_message(k * 20, b"xt_est", rng.uniform(-1, 1)), t)
                put(mav.MAVLink_named_value_float_message(k * 20, b"other", 7.0), t)
            if noise and k % 500 == 7:
                # bytes between records, a magic among them
                f.write(bytes([0xFD] + [nrng.randrange(256) for _ in range(nrng.randrange(1, 40))]))
            if k == 100:
                put(mav.MAVLink_mission_item_int_message(1, 1, 1, 3, 16, 0, 1, 0, 0, 0, 0, 486656000, 61557000,
                                                         10.0, 0), t)
        # the last record cut short (a log closed mid-write)
        f.write(struct.pack(">Q", 0) + w.pack(mav.MAVLink_local_position_ned_message(1, 2, 3, 4, 5, 6, 7))[:12])


def test_the_fast_tlog_reader_reads_what_pymavlink_reads(tmp_path):
    p = tmp_path / "clean.tlog"
    _synthetic_tlog(p, noise=False)
    track, est, items, home, params = gplot.read_tlog(p)
    want_track, want_est, want_items, want_params = _read_by_pymavlink(p)
    assert len(track) == 3000 and track == want_track
    assert est == want_est and len(est) == 600
    assert items == want_items and len(items[MISSION]) == 1
    assert params == want_params == {"GD_TS": pytest.approx(0.25)}


def test_the_fast_tlog_reader_skips_noise_between_records_and_loses_no_record(tmp_path):
    p = tmp_path / "noisy.tlog"
    _synthetic_tlog(p, noise=True)
    track, est, items, home, params = gplot.read_tlog(p)
    assert len(track) == 3000 and len(est) == 600 and len(items[MISSION]) == 1     # (pymavlink's reader loses some)
    clean = tmp_path / "clean.tlog"
    _synthetic_tlog(clean, noise=False)
    assert track == gplot.read_tlog(clean)[0]
