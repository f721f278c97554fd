"""`uqh-gcs plot` draws as the report does: GD_TS and AVD_MARGIN of the flight (from
summary.json, or the tlog's PARAM_VALUEs), the scenario's name (from the report folder),
the report's default only when nothing says otherwise, with a note."""
import json
import struct

import pytest

import groundstation.plot as gplot
from autopilot.mavlink.wire import MavWire
from autopilot.mavlink.dialect import mav
from uqh_sitl.report import write_report
from uqh_sitl.scenario import load_scenario


@pytest.fixture
def drawn(monkeypatch):
    calls = []

    def fake(scn, a, out, margin=5.0, Ts=1.0, crash=None):
        calls.append({"name": scn.name, "margin": margin, "Ts": Ts, "rows": len(a), "obstacles": len(scn.obstacles),
                      "crash": crash})
    monkeypatch.setattr(gplot, "plot_report", fake)
    return calls


def _folder(tmp_path, summary_extra, drop=()):
    from uqh_sitl.run import RunResult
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
