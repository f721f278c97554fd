"""Random multi-leg missions (issues 8 and 13): fly N seeded missions, judge each from
its trajectory, print the fleet figures beside the targets and the failing seeds.

    python bench/missions.py [N | --n N] [--family multi|hard] [--noisy | --both] [--seed0 S]
                             [--jobs 2] [--plot DIR] [--csv FILE] [--no-obstacles]
                             [--param NAME=VALUE ...]

--family multi (default): the 3-6 waypoint missions at 10 m and 10 m/s of issue 8;
hard: the harder family of issue 13 (6-12 waypoints, each at its own altitude and leg
speed, walls, passages; `uqh_sitl.missions.generate.generate_hard`), judged with its bounds.
Without --noisy or --both the missions are noise-free. --plot DIR writes DIR/<name>.png
for every failing mission (top view: obstacles, safety zones, waypoints and their safe
points, the reference route, the flown path; and the height against the distance flown
with each waypoint's altitude); --plot-all draws the passing ones too. --csv writes one
line of figures per mission.

The length and time figures count a mission that skipped a waypoint or missed the goal
as not meeting any bound (ratio inf): its flown length is short for the wrong reason.
"""
from __future__ import annotations

import argparse
import csv
import math
import multiprocessing as mp
import sys
import textwrap
import time
import warnings
from collections import Counter
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from uqh_sitl.evaluation.judge import Zones, obstacle_geometry  # noqa: E402
from uqh_sitl.missions.generate import AVD_GAP_M, MARGIN_M, fly_mission  # noqa: E402


def fly(job):
    """(seed, noisy, plot_dir, plot_all, obstacles) -> one row of figures (and a picture)."""
    seed, noisy, plot_dir, plot_all, obstacles, params, family = job
    t0 = time.perf_counter()
    scn, info, res, v = fly_mission(seed, noisy, obstacles, params, family=family)
    row = {"seed": seed, "noisy": noisy, "family": family, "name": scn.name, "outcome": res.outcome,
           "n_wp": len(scn.path), "n_obs": len(scn.obstacles),
           "placements": " ".join(f"{w}:{k}" for w, k in info.placements),
           "wall_s": time.perf_counter() - t0, "sim_s": res.sim_time_s, **v.summary()}
    row["reasons"] = "; ".join(v.reasons)
    row["tags"] = " ".join(failure_tags(scn, res, v))
    row["events"] = " | ".join(f"{t:.1f} {e}" for t, e in res.events)[:2000]
    if plot_dir and (plot_all or not v.passed):
        plot_mission(scn, v, np.asarray(res.xs), np.asarray(res.ys),
                     Path(plot_dir) / f"{scn.name}.png", outcome=res.outcome, events=res.events,
                     rows=res.rows)
    return row


def failure_tags(scn, res, v) -> list:
    """Rough failure-mode tags, a first sort for a developer (the pictures say more):
    collision, no_path, timeout; for the first waypoint missed, whether its target (it
    or its safe point) lies 0.5 m deep in a concave obstacle's convex-hull zone, where the
    autopilot cannot go (skip:hull), whether it is inside a true zone (skip:in-zone), and whether avoidance was active when the vehicle was
    active between the previous pass and reaching a later waypoint (skip:avoiding) or
    not (skip:on-path); clearance < 3 m near a waypoint
    (close:corner) or elsewhere (close:leg); length ratio > 1.4 with every waypoint passed
    (long); time ratio > 1.3 (slow)."""
    from shapely.geometry import Point
    from uqh_sitl.evaluation.judge import Circle
    tags = []
    if v.collided:
        tags.append("collision")
    if res.outcome in ("no_path", "timeout", "crash"):
        tags.append(res.outcome)
    if v.ground_impact:
        tags.append("ground")
    if v.max_speed_excess_mps is not None and v.max_speed_excess_mps > 1.0:
        tags.append("overspeed")
    if any("> ANGLE_MAX" in r for r in v.reasons):
        tags.append("tilt")
    if any("its altitude" in r for r in v.reasons):
        tags.append("altitude")
    missed = [w for w in v.waypoints if w.passed_t_s is None]
    if missed:
        w = missed[0]
        tgt = Point(w.target)
        hull_zone = any(not isinstance(o, Circle) and obstacle_geometry(o).convex_hull.area > 1.01 * obstacle_geometry(o).area
                        and obstacle_geometry(o).convex_hull.buffer(MARGIN_M - 0.5).contains(tgt)
                        for o in scn.obstacles)
        if hull_zone:
            tags.append("skip:hull")
        if w.in_zone:
            tags.append("skip:in-zone")
        # avoidance active between the previous pass and reaching any later waypoint
        xs, ys = np.asarray(res.xs), np.asarray(res.ys)
        i = w.index
        t0 = v.waypoints[i - 2].passed_t_s if i >= 2 else 0.0
        k0 = int(round(t0 / 0.004))
        t1 = res.sim_time_s
        for p in scn.path[i + 1:]:
            hit = np.nonzero(np.hypot(xs[k0:] - p[0], ys[k0:] - p[1]) <= 2.0)[0]
            if len(hit):
                t1 = min(t1, (k0 + hit[0] + 1) * 0.004)
        avoiding = any(r[12].endswith(":avoid") for r in res.rows if t0 <= r[0] <= t1)
        tags.append("skip:avoiding" if avoiding else "skip:on-path")
    if not v.collided and v.min_clearance_m < 3.0:
        xs, ys = np.asarray(res.xs), np.asarray(res.ys)
        from uqh_sitl.evaluation.judge import obstacle_distance_m
        c = np.min([obstacle_distance_m(o, xs, ys) for o in scn.obstacles], axis=0)
        k = int(np.argmin(c))
        near = min(math.dist((xs[k], ys[k]), p) for p in scn.path[1:])
        tags.append("close:corner" if near < 15.0 else "close:leg")
    if v.all_waypoints_in_order and any(r.startswith("length ratio") for r in v.reasons):
        tags.append("long")
    if any(r.startswith("time ratio") for r in v.reasons):
        tags.append("slow")
    return tags


def plot_mission(scn, v, xs, ys, out: Path, outcome: str = "", events=(), rows=None):
    """Top view (zones, waypoints, reference route, flown path) and, with the run's rows,
    the height against the horizontal distance flown with each waypoint's altitude
    (+- 1 m) at its pass (or closest approach) and the ground contacts."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.parent.mkdir(parents=True, exist_ok=True)
    if rows:
        fig, (ax, az) = plt.subplots(1, 2, figsize=(16, 7.5), gridspec_kw={"width_ratios": [1.1, 1]})
    else:
        fig, ax = plt.subplots(figsize=(9, 8))
        az = None
    zones = Zones(scn.obstacles, MARGIN_M, AVD_GAP_M)
    for p in (zones.union.geoms if hasattr(zones.union, "geoms") else [zones.union]):
        if p.is_empty:
            continue
        ax.fill(*p.exterior.xy, color="orange", alpha=0.15, lw=0)
        ax.plot(*p.exterior.xy, color="orange", lw=0.8, ls="--")
        for h in p.interiors:
            ax.plot(*h.xy, color="orange", lw=0.8, ls="--")
    for k, o in enumerate(scn.obstacles):
        g = obstacle_geometry(o)
        ax.fill(*g.exterior.xy, color="0.35", alpha=0.85, lw=0)
        c = g.centroid
        ax.text(c.x, c.y, str(k), color="w", ha="center", va="center", fontsize=7)
    px, py = zip(*scn.path)
    ax.plot(px, py, "k:", lw=1, label="mission legs")
    if v.ref_route:
        rx, ry = zip(*v.ref_route)
        ax.plot(rx, ry, "g-", lw=1.6, alpha=0.7, label=f"reference route {v.ref_length_m:.0f} m")
    ax.plot(xs, ys, "b-", lw=1.1, label=f"flown {v.flown_length_m:.0f} m")
    for i, p in enumerate(scn.path):
        ax.add_patch(plt.Circle(p, 2.0, fill=False, color="r", lw=0.8))
        lab = f"{i}" + (f" {scn.waypoint_alt(i):g}m {scn.waypoint_speed(i):g}m/s" if scn.path_alt else "")
        ax.annotate(lab, p, textcoords="offset points", xytext=(4, 4), color="r", fontsize=7)
    for w in v.waypoints:
        if w.in_zone:
            ax.plot(*w.target, "mx", ms=7)
        if w.passed_t_s is None:
            ax.plot(*w.waypoint, "ro", ms=9, mfc="none", mew=2)
    ax.plot(*scn.start, "go", ms=7, label="start")
    ax.plot(*scn.goal, "r*", ms=12, label="goal")
    if v.collided and v.collision_t_s is not None:
        k = int(round(v.collision_t_s / 0.004)) - 1
        ax.plot(xs[k], ys[k], "kX", ms=12, label="collision")
    for c in v.ground_contacts:
        if not c.final_landing or c.hard:
            ax.plot(*c.xy, "kv", ms=11, mfc="y", label=f"ground {c.down_mps:.0f} m/s down")
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)
    lr = f"{v.length_ratio:.2f}" if v.length_ratio else "-"
    tr = f"{v.time_ratio_kin:.2f}" if v.time_ratio_kin else "-"
    ax.set_title(f"{scn.name}: {outcome}, clearance {v.min_clearance_m:.1f} m, length x{lr}, time x{tr}\n"
                 + "\n".join(textwrap.shorten(r, 120) for r in v.reasons[:5]), fontsize=8)
    ax.legend(fontsize=7, loc="best")
    ev = [e for _, e in events][:6]
    if ev:
        ax.text(0.01, 0.01, "\n".join(e[:90] for e in ev), transform=ax.transAxes, fontsize=6,
                va="bottom", color="0.3")
    if az is not None:
        a = np.array([r[:9] for r in rows], dtype=float)
        t, x, y, z = a[:, 0], a[:, 1], a[:, 2], a[:, 3]
        dist = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(x), np.diff(y)))])
        az.plot(dist, z, "b-", lw=1.1, label="height flown")
        vh = np.hypot(a[:, 4], a[:, 5])
        az2 = az.twinx()
        az2.plot(dist, vh, color="0.6", lw=0.7, label="horizontal speed")
        az2.set_ylabel("horizontal speed (m/s)", color="0.5")
        k_prev = 0
        for w in list(v.waypoints) + [None]:
            i = w.index if w is not None else len(scn.path) - 1
            p = scn.path[i]
            if w is not None and w.passed_t_s is not None:
                k = min(int(np.searchsorted(t, w.passed_t_s)), len(t) - 1)
            else:
                k = int(np.argmin(np.hypot(x - p[0], y - p[1])))
            alt = scn.waypoint_alt(i)
            ok = w is None or w.passed_t_s is not None
            az.errorbar(dist[k], alt, yerr=1.0, fmt="o" if ok else "x", color="g" if ok else "r", ms=6, capsize=3)
            az.annotate(f"{i}", (dist[k], alt), textcoords="offset points", xytext=(3, 5), fontsize=7, color="r")
            lim = scn.waypoint_speed(i)
            az2.hlines([lim, lim + 1.0], dist[k_prev], dist[k], colors=["0.4", "m"], linestyles=[":", "--"], lw=0.8)
            k_prev = k
        for c in v.ground_contacts:
            k = int(np.searchsorted(t, c.t_s))
            if not c.final_landing or c.hard:
                az.plot(dist[min(k, len(dist) - 1)], 0.0, "kv", ms=11, mfc="y")
        az.axhline(0, color="k", lw=0.8)
        az.set_xlabel("horizontal distance flown (m)")
        az.set_ylabel("height (m)")
        sx = f"{v.max_speed_excess_mps:+.1f}" if v.max_speed_excess_mps is not None else "-"
        tl = f"{v.max_tilt_deg:.0f}" if v.max_tilt_deg is not None else "-"
        az.set_title(f"height, waypoint altitudes (+-1 m); grey: speed, leg's speed (dotted) + 1 m/s (dashed): "
                     f"max excess {sx} m/s, "
                     f"max tilt {tl} deg", fontsize=8)
        az.grid(alpha=0.3)
        az.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    fig.savefig(out, dpi=80)
    plt.close(fig)


def _f(x, fmt="{:.2f}"):
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else fmt.format(x)


def _reasons(r) -> str:
    x = r["reasons"]
    return x if isinstance(x, str) else "; ".join(x)


def fleet(rows) -> dict:
    """The figures of the issues' targets over a set of judged missions."""
    n = len(rows)
    clear = np.array([r["min_clearance_m"] for r in rows], dtype=float)
    # a mission that skipped a waypoint or missed the goal meets no length or time bound
    # (its flown length is short for the wrong reason): inf
    done = [r["all_waypoints_in_order"] and r["goal_reached"] for r in rows]

    def ratio(key):
        return np.array([r[key] if ok and r[key] is not None else np.inf for r, ok in zip(rows, done)])

    def val(key, default=np.nan):
        return np.array([r[key] if r.get(key) is not None else default for r in rows], dtype=float)
    lr, tr, tp = ratio("length_ratio"), ratio("time_ratio_kin"), ratio("time_ratio_pure")
    lr_done = lr[np.isfinite(lr)]
    sx, tilt = val("max_speed_excess_mps"), val("max_tilt_deg")
    # the worst altitude error: at the passes, at the first waypoint missed on altitude, at the goal
    with warnings.catch_warnings():      # all-NaN columns: missions without heights
        warnings.simplefilter("ignore", RuntimeWarning)
        alt = np.nanmax(np.abs(np.vstack([val("max_alt_error_m"), val("missed_alt_error_m"),
                                          val("goal_alt_error_m")])), axis=0) if rows else np.array([])
    return {
        "n": n,
        "collisions": sum(r["collided"] or r["outcome"] == "collision" for r in rows),
        "ground": sum(bool(r["ground_impact"]) or r["outcome"] == "crash" for r in rows),
        "impact_max": max((r["impact_down_mps"] for r in rows if r.get("impact_down_mps") is not None), default=None),
        "all_in_order": sum(r["all_waypoints_in_order"] for r in rows),
        "alt_fail": sum("its altitude" in _reasons(r) for r in rows),
        "alt_max": float(np.nanmax(alt)) if np.isfinite(alt).any() else math.nan,
        "goal_reached": sum(r["goal_reached"] for r in rows),
        "speed_ok": int((np.nan_to_num(sx, nan=np.inf) <= 1.0).sum()),
        "speed_max": float(np.nanmax(sx)) if np.isfinite(sx).any() else math.nan,
        "tilt_ok": sum("> ANGLE_MAX" not in _reasons(r) for r in rows),
        "tilt_max": float(np.nanmax(tilt)) if np.isfinite(tilt).any() else math.nan,
        "clear_min": float(clear.min()), "clear_p5": float(np.percentile(clear, 5, method="lower")),
        "clear_median": float(np.median(clear)), "clear_ge4": int((clear >= 4.0).sum()),
        "clear_ge3": int((clear >= 3.0).sum()),
        "lr_p95": float(np.percentile(lr, 95, method="higher")), "lr_max": float(lr.max()),
        "lr_done": (f"{np.median(lr_done):.2f} / {lr_done.max():.2f} (of {len(lr_done)})" if len(lr_done) else "-"),
        "lr_le125": int((lr <= 1.25).sum()), "lr_le135": int((lr <= 1.35).sum()), "lr_le14": int((lr <= 1.4).sum()),
        "tr_max": float(tr.max()), "tr_p95": float(np.percentile(tr, 95, method="higher")),
        "tr_le13": int((tr <= 1.3).sum()), "tr_le15": int((tr <= 1.5).sum()),
        "tp_max": float(tp.max()), "tp_median": float(np.median(tp[np.isfinite(tp)])) if np.isfinite(tp).any() else math.nan,
        "tr_median": float(np.median(tr[np.isfinite(tr)])) if np.isfinite(tr).any() else math.nan,
        "passed": sum(r["passed"] for r in rows),
        "outcomes": dict(Counter(r["outcome"] for r in rows)),
    }


def table(groups: dict, family: str = "multi") -> str:
    """Markdown table: one column per group of missions, and the targets (issue 13's
    "Done when"; for the multi family also issue 8's length and time bounds)."""
    names = list(groups)
    F = {k: fleet(v) for k, v in groups.items()}
    L_MAX, T_MAX = (1.35, 1.5) if family == "hard" else (1.4, 1.3)

    def pct(a, n):
        return f"{a}/{n} ({100 * a / n:.0f} %)"

    def col(fn):
        return [fn(F[k]) for k in names]
    lines = [("figure", *names, "target"),
             ("missions", *col(lambda f: str(f["n"])), ""),
             ("collisions", *col(lambda f: str(f["collisions"])), "0"),
             ("ground impacts (worst m/s down)", *col(lambda f: f"{f['ground']} ({_f(f['impact_max'], '{:.1f}')})"), "0"),
             ("clearance min / p5 / median (m)", *col(lambda f: f"{f['clear_min']:.2f} / {f['clear_p5']:.2f} / "
                                                    f"{f['clear_median']:.2f}"), ">= 3 on all"),
             ("clearance >= 3 m", *col(lambda f: pct(f["clear_ge3"], f["n"])), "all"),
             ("clearance >= 4 m", *col(lambda f: pct(f["clear_ge4"], f["n"])), ">= 95 %"),
             ("every waypoint in order, 2 m / 1 m alt.", *col(lambda f: pct(f["all_in_order"], f["n"])), "all"),
             ("  missed on altitude; worst |alt. error| at a waypoint (m)",
              *col(lambda f: f"{f['alt_fail']}; {_f(f['alt_max'])}"), "0; <= 1"),
             ("goal reached", *col(lambda f: pct(f["goal_reached"], f["n"])), "all"),
             ("speed <= leg's + 1 m/s (max excess m/s)", *col(lambda f: f"{pct(f['speed_ok'], f['n'])} "
                                                            f"({_f(f['speed_max'])})"), "all (<= 1)"),
             ("tilt <= ANGLE_MAX (max deg)", *col(lambda f: f"{pct(f['tilt_ok'], f['n'])} ({_f(f['tilt_max'], '{:.1f}')})"),
              "all (<= 35)"),
             (f"length ratio <= {L_MAX:g}", *col(lambda f: pct(f["lr_le135"] if family == "hard" else f["lr_le14"], f["n"])),
              "all"),
             ("length ratio p95 / max", *col(lambda f: f"{_f(f['lr_p95'])} / {_f(f['lr_max'])}"),
              f"(<= 1.25 p95, multi) / <= {L_MAX:g}"),
             ("length ratio median / max of complete missions", *col(lambda f: f["lr_done"]), "(info)"),
             (f"time ratio <= {T_MAX:g} (kinematic ref.{', per leg' if family == 'hard' else ''})",
              *col(lambda f: pct(f["tr_le15"] if family == "hard" else f["tr_le13"], f["n"])), "all"),
             ("time ratio median of complete / p95 / max",
              *col(lambda f: f"{_f(f['tr_median'])} / {_f(f['tr_p95'])} / {_f(f['tr_max'])}"), f"max <= {T_MAX:g}"),
             ("time ratio (length / speed) median of complete / max",
              *col(lambda f: f"{_f(f['tp_median'])} / {_f(f['tp_max'])}"), "(info)"),
             ("missions passing every per-mission bound", *col(lambda f: pct(f["passed"], f["n"])), "all"),
             ("outcomes", *col(lambda f: ", ".join(f"{o} {c}" for o, c in sorted(f["outcomes"].items()))), "")]
    w = [max(len(str(r[i])) for r in lines) for i in range(len(lines[0]))]
    out = ["| " + " | ".join(str(c).ljust(w[i]) for i, c in enumerate(r)) + " |" for r in lines]
    out.insert(1, "|" + "|".join("-" * (x + 2) for x in w) + "|")
    return "\n".join(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("n_pos", type=int, nargs="?", metavar="N")
    ap.add_argument("--n", type=int, help="missions per variant (or the positional N)")
    ap.add_argument("--family", choices=["multi", "hard"], default="multi")
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--noisy", action="store_true", help="the noisy variant only")
    g.add_argument("--both", action="store_true", help="noise-free and noisy")
    ap.add_argument("--seed0", type=int, default=0)
    ap.add_argument("--jobs", type=int, default=2, help="worker processes (at most 2)")
    ap.add_argument("--plot", metavar="DIR")
    ap.add_argument("--plot-all", action="store_true")
    ap.add_argument("--csv", metavar="FILE")
    ap.add_argument("--no-obstacles", action="store_true",
                    help="the same waypoints without obstacles: the corners alone")
    ap.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                    help="an autopilot parameter other than its default (repeatable)")
    a = ap.parse_args(argv)
    n = a.n if a.n is not None else a.n_pos
    if n is None or n < 1:
        ap.exit(2, "missions.py: the number of missions (N or --n) must be a positive integer\n")
    params = {}
    for kv in a.param:
        k, sep, v = kv.partition("=")
        try:
            params[k.strip().upper()] = float(v)
        except ValueError:
            ap.exit(2, f"missions.py: --param {kv!r}: expected NAME=number\n")
    jobs = max(1, min(a.jobs, 2))
    variants = [False, True] if a.both else [a.noisy]
    work = [(s, nz, a.plot, a.plot_all, not a.no_obstacles, params or None, a.family)
            for nz in variants for s in range(a.seed0, a.seed0 + n)]
    t0 = time.perf_counter()
    rows = []
    with mp.get_context("fork").Pool(jobs) as pool:
        for k, r in enumerate(pool.imap_unordered(fly, work, chunksize=1), 1):
            rows.append(r)
            if k % 25 == 0:
                print(f"  {k}/{len(work)} missions, {time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)
    rows.sort(key=lambda r: (r["noisy"], r["seed"]))
    wall = time.perf_counter() - t0
    groups = {("noisy" if nz else "noise-free"): [r for r in rows if r["noisy"] == nz] for nz in variants}
    print(f"{a.family} missions seeds {a.seed0}..{a.seed0 + n - 1}: {len(rows)} flights, "
          f"{sum(r['sim_s'] for r in rows):.0f} s simulated in {wall:.0f} s wall with {jobs} workers\n")
    print(table(groups, a.family))
    for name, rs in groups.items():
        bad = [r for r in rs if not r["passed"]]
        print(f"\n{name}: {len(bad)} failing missions")
        for r in bad:
            print(f"  seed {r['seed']:4d} [{r['outcome']}] {r['reasons']}   ({r['placements']}) tags: {r['tags']}")
        tags = Counter(t for r in bad for t in r["tags"].split())
        print(f"  tags: {dict(sorted(tags.items()))}")
    if a.csv:
        keys = [k for k in rows[0] if k != "reasons"] + ["reasons"]
        with open(a.csv, "w", newline="") as f:
            w = csv.DictWriter(f, keys)
            w.writeheader()
            w.writerows(rows)


if __name__ == "__main__":
    main()
