"""One task -> one row. The flight is `uqh-sitl run`'s: uqh_sitl.runner.run.make_params and
run_scenario with the task's seed, and the figures are metrics.summarize's (summary.json),
so a row equals what `uqh-sitl run` reports for the same flight. A task that raises
becomes a row with `outcome` "error" and the exception in `error`."""
from __future__ import annotations

import math
import time
import traceback

import pyarrow as pa

# the summary.json figures a row carries (metrics.summarize), in this order
SUMMARY_COLUMNS = [
    ("outcome", pa.string()), ("reached_goal", pa.bool_()), ("collided", pa.bool_()),
    ("min_clearance_m", pa.float64()), ("flight_time_s", pa.float64()), ("xtrack_rms_m", pa.float64()),
    ("path_length_m", pa.float64()), ("time_to_goal_s", pa.float64()),
    ("xtrack_rms_last50_m", pa.float64()), ("xtrack_max_m", pa.float64()),
    ("xtrack_pred_rms_ekf_m", pa.float64()), ("xtrack_pred_rms_raw_m", pa.float64()),
    ("sim_time_s", pa.float64()), ("wall_time_s", pa.float64()),
]
# the judge's figures (uqh_sitl.evaluation.judge.Verdict), where the scenario's generator has a judge
JUDGE_COLUMNS = [
    ("passed", pa.bool_()), ("n_waypoints", pa.int64()), ("waypoints_passed", pa.int64()),
    ("all_waypoints_in_order", pa.bool_()), ("goal_reached", pa.bool_()),
    ("judge_min_clearance_m", pa.float64()), ("flown_length_m", pa.float64()),
    ("ref_length_m", pa.float64()), ("length_ratio", pa.float64()), ("flown_time_s", pa.float64()),
    ("ref_time_pure_s", pa.float64()), ("ref_time_kin_s", pa.float64()),
    ("time_ratio_pure", pa.float64()), ("time_ratio_kin", pa.float64()),
    ("max_speed_excess_mps", pa.float64()), ("max_tilt_deg", pa.float64()), ("max_alt_error_m", pa.float64()),
    ("n_ground_contacts", pa.int64()), ("reasons", pa.string()),
]
HEAD_COLUMNS = [("key", pa.string()), ("source", pa.string()), ("scenario", pa.string()),
                ("variant", pa.string()), ("seed", pa.int64()), ("law", pa.string()), ("speed_mps", pa.float64())]
TAIL_COLUMNS = [("events", pa.string()), ("cpu_time_s", pa.float64()), ("task_wall_s", pa.float64()),
                ("error", pa.string())]
# columns that measure the machine, not the flight: excluded when rows are compared
TIMING_COLUMNS = ("wall_time_s", "cpu_time_s", "task_wall_s")


def schema(param_names) -> pa.Schema:
    """The results' columns: identity, one float column per swept parameter (named as
    the parameter), the summary figures, the judge's, events, timing, error."""
    return pa.schema(HEAD_COLUMNS + [(n, pa.float64()) for n in param_names] + SUMMARY_COLUMNS
                     + JUDGE_COLUMNS + TAIL_COLUMNS)


def build_scenario(task):
    """The task's Scenario: its file's text parsed as load_scenario does, or its
    generator's, then the variant's wind and noise."""
    import yaml

    from ..scenarios.scenario import parse_scenario
    from .generators import GENERATORS
    s = task["scenario"]
    if "generator" in s:
        scn = GENERATORS[s["generator"]].make(task["seed"], **s["options"])
    else:
        scn = parse_scenario(yaml.safe_load(s["text"]), name=s["name"], source=s["path"])
    v = task.get("variant") or {}
    if v.get("wind") is not None:
        scn.wind_mean = tuple(v["wind"]["mean"])
        scn.gust_std = v["wind"]["gust_std"]
        scn.gust_tau = v["wind"]["gust_tau"]
    if v.get("noise") is not None:
        scn.noise = dict(v["noise"])
    if task.get("speed") is not None:
        scn.speed = float(task["speed"])
    return scn


def fly_task(task):
    """(Scenario, RunResult) of a task: the flight `uqh-sitl run --seed S --law L --param ...` flies."""
    from ..runner.run import make_params, run_scenario
    scn = build_scenario(task)
    params = make_params(overrides=task["params"], law=task["law"])
    return scn, run_scenario(scn, seed=task["seed"], params=params)


def _num(v):
    return None if v is None or (isinstance(v, float) and not math.isfinite(v)) else float(v)


def run_task(task) -> dict:
    """Fly one task and return its row (never raises for a failing flight)."""
    t0 = time.perf_counter()
    row = {"key": task["key"], "source": task["source"], "scenario": None,
           "variant": (task.get("variant") or {}).get("name", ""), "seed": task["seed"],
           "law": task["law"], "speed_mps": task.get("speed"), **{k: float(v) for k, v in task["params"].items()},
           "error": None}
    try:
        from ..evaluation.metrics import summarize
        scn, res = fly_task(task)
        s = summarize(res)
        row["scenario"] = s["scenario"]
        row["speed_mps"] = float(scn.speed)
        row.update({k: s[k] for k, _ in SUMMARY_COLUMNS})
        row["events"] = "\n".join(s["events"])
        row["cpu_time_s"] = res.cpu_time_s
        if task.get("judge"):
            from ..evaluation.judge import judge_run
            v = judge_run(res, **(task["judge"] if isinstance(task["judge"], dict) else {}))
            row.update(passed=v.passed, n_waypoints=len(v.waypoints) + 1,
                       waypoints_passed=v.n_passed_in_order + (1 if v.goal_reached else 0),
                       all_waypoints_in_order=v.all_waypoints_in_order, goal_reached=v.goal_reached,
                       judge_min_clearance_m=_num(v.min_clearance_m), flown_length_m=_num(v.flown_length_m),
                       ref_length_m=_num(v.ref_length_m), length_ratio=_num(v.length_ratio),
                       flown_time_s=_num(v.flown_time_s), ref_time_pure_s=_num(v.ref_time_pure_s),
                       ref_time_kin_s=_num(v.ref_time_kin_s), time_ratio_pure=_num(v.time_ratio_pure),
                       time_ratio_kin=_num(v.time_ratio_kin), max_speed_excess_mps=_num(v.max_speed_excess_mps),
                       max_tilt_deg=_num(v.max_tilt_deg), max_alt_error_m=_num(v.max_alt_error_m),
                       n_ground_contacts=len(v.ground_contacts), reasons="; ".join(v.reasons))
    except Exception as e:   # a run that raises is a row, never a lost campaign
        row["outcome"] = "error"
        row["error"] = f"{type(e).__name__}: {e}\n" + "".join(traceback.format_exc(limit=-3))
    row["task_wall_s"] = time.perf_counter() - t0
    return row


def run_batch(tasks) -> list:
    """A batch of tasks (one engine task of a few seconds) -> their rows."""
    return [run_task(t) for t in tasks]


def comparable(row: dict) -> dict:
    """A row without the machine's timing (what must be equal on every engine)."""
    return {k: v for k, v in row.items() if k not in TIMING_COLUMNS}
