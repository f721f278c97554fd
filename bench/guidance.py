"""(c) The three guidance laws (GD_LAW) on the same scenarios.

Columns: outcome; cross-track RMS over the path-following flight and over the last
50 m of the path; maximum deviation from the path; time to converge (from the first
horizontal motion until |eps| < 0.5 m and stays there for 5 s; the start is 14.6 m off
the path in the paper's scenarios, 20 m in offset-20m); minimum clearance.

    python bench/guidance.py
"""
import numpy as np

from autopilot.params import LAW_NAMES, Params
from uqh_sitl.evaluation.report import path_xtrack, summarize
from uqh_sitl.runner.run import run_scenario
from uqh_sitl.scenarios.scenario import load_scenario, parse_scenario

SCENARIOS = ["paper-1", "paper-2", "paper-1-noisy", "paper-2-noisy"]


def converge_time(res, band=0.5, hold=5.0):
    """From the first horizontal motion until |eps| < band and stays so for `hold` s."""
    a = np.array([r[:12] for r in res.rows])
    t0 = res.move_t or 0.0
    sel = (a[:, 0] >= t0) & (a[:, 3] > 5)
    t = a[sel, 0]
    e = np.abs(path_xtrack(res.scenario.path, a[sel, 1], a[sel, 2]))
    for i in np.nonzero(e < band)[0]:
        win = (t >= t[i]) & (t <= t[i] + hold)
        if t[-1] >= t[i] + hold and (e[win] < band).all():
            return t[i] - t0
    return float("nan")


def main():
    scns = [load_scenario(n) for n in SCENARIOS]
    # 20 m beside the line and 20 m along it: the take-off joins the leg ahead (a start at
    # the first waypoint's abeam would fly to that waypoint first, as ArduCopter does)
    scns.append(parse_scenario({"name": "offset-20m", "start": [20, 20], "path": [[0, 0], [400, 0]],
                                "duration": 90}))
    print(f"{'scenario':14s} {'law':13s} {'outcome':13s} {'rms':>7s} {'rms50':>7s} {'max':>7s}"
          f" {'t_conv':>7s} {'clear':>7s}")
    for scn in scns:
        for law, name in LAW_NAMES.items():
            res = run_scenario(scn, params=Params({"GD_LAW": law}))
            s = summarize(res)
            clear = s["min_clearance_m"]
            print(f"{scn.name:14s} {name:13s} {s['outcome']:13s} {s['xtrack_rms_m']:7.3f}"
                  f" {s['xtrack_rms_last50_m']:7.3f} {s['xtrack_max_m']:7.2f}"
                  f" {converge_time(res):6.1f}s {clear if clear is not None else float('nan'):6.2f}m")
    print("units: m, s. rms over the path-following flight incl. avoidance detours.")


if __name__ == "__main__":
    main()
