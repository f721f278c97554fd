"""`uqh-sitl campaign report RESULTS.parquet [--out DIR]`: the summary table per group
(every run of one scenario source, variant, law and parameter values, over its seeds)
and the plots.

success: the judge's verdict where the run was judged (`passed`), else the outcome
goal_reached; an error row counts as a failure. The interval is Wilson's score interval
at 95 % (z = 1.96), which stays inside [0, 1] and is honest at 0 or n successes where
the normal approximation collapses to a point."""
from __future__ import annotations

import json
import math
from collections import defaultdict
from pathlib import Path

import numpy as np

from .store import META_INFO, META_SPEC, read_results

Z95 = 1.959964


class ReportError(ValueError):
    pass


def wilson_interval(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k/n."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (max(0.0, c - h), min(1.0, c + h))


def success(r: dict) -> bool:
    if r.get("error"):
        return False
    return bool(r["passed"]) if r.get("passed") is not None else r.get("outcome") == "goal_reached"


def _pct(vals, q):
    v = np.asarray([x for x in vals if x is not None and math.isfinite(x)], dtype=float)
    return float(np.percentile(v, q)) if len(v) else None


def group_name(r: dict, swept) -> str:
    parts = [r["source"]] + ([r["variant"]] if r.get("variant") else []) + [r["law"]]
    parts += [f"{p}={r[p]:g}" for p in swept if r.get(p) is not None]
    return " ".join(parts)


def summarize_groups(rows, swept) -> list[dict]:
    groups = defaultdict(list)
    for r in rows:
        groups[group_name(r, swept)].append(r)
    out = []
    for name, rs in groups.items():
        n, k = len(rs), sum(success(r) for r in rs)
        lo, hi = wilson_interval(k, n)
        clear = [r["min_clearance_m"] for r in rs]
        tr = [r.get("time_ratio_kin") for r in rs]
        lr = [r.get("length_ratio") for r in rs]
        out.append({"group": name, "n": n, "success": k, "rate": k / n, "ci_lo": lo, "ci_hi": hi,
                    "errors": sum(bool(r.get("error")) for r in rs),
                    "collisions": sum(bool(r.get("collided")) for r in rs),
                    "clear_min": _pct(clear, 0), "clear_p5": _pct(clear, 5), "clear_p50": _pct(clear, 50),
                    "time_ratio_p50": _pct(tr, 50), "time_ratio_p95": _pct(tr, 95),
                    "length_ratio_p50": _pct(lr, 50), "length_ratio_p95": _pct(lr, 95),
                    "flight_time_p50": _pct([r["flight_time_s"] for r in rs], 50),
                    "rows": rs})
    return out


def _f(x, fmt="{:.2f}"):
    return "-" if x is None else fmt.format(x)


def table(groups) -> str:
    head = ("| group | runs | success (95 % CI) | errors | collisions | clearance min / p5 / p50 (m) "
            "| time ratio p50 / p95 | length ratio p50 / p95 | flight time p50 (s) |")
    lines = [head, "|" + "|".join(["---"] * 9) + "|"]
    for g in groups:
        lines.append(
            f"| {g['group']} | {g['n']} | {100 * g['rate']:.1f} % ({100 * g['ci_lo']:.1f}-{100 * g['ci_hi']:.1f}) "
            f"| {g['errors']} | {g['collisions']} | {_f(g['clear_min'])} / {_f(g['clear_p5'])} / {_f(g['clear_p50'])} "
            f"| {_f(g['time_ratio_p50'])} / {_f(g['time_ratio_p95'])} "
            f"| {_f(g['length_ratio_p50'])} / {_f(g['length_ratio_p95'])} | {_f(g['flight_time_p50'], '{:.1f}')} |")
    return "\n".join(lines)


# ------------------------------------------------------------------------------ plots

def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def plot_success_vs(rows, swept, param, path: Path) -> None:
    """Success rate (Wilson 95 % bars) against one swept parameter, one line per the
    other dimensions."""
    plt = _plt()
    others = [p for p in swept if p != param]
    lines = defaultdict(lambda: defaultdict(list))
    for r in rows:
        lines[group_name({**r, param: None}, others)][r[param]].append(success(r))
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for name, by_x in sorted(lines.items()):
        xs = sorted(by_x)
        ks = [sum(by_x[x]) for x in xs]
        ns = [len(by_x[x]) for x in xs]
        p = [k / n for k, n in zip(ks, ns)]
        ci = [wilson_interval(k, n) for k, n in zip(ks, ns)]
        ax.errorbar(xs, p, yerr=[[pi - c[0] for pi, c in zip(p, ci)], [c[1] - pi for pi, c in zip(p, ci)]],
                    marker="o", capsize=3, label=name)
    ax.set_xlabel(param)
    ax.set_ylabel("success rate")
    ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title(f"success rate vs {param} (95 % Wilson interval)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def plot_cdf(groups, column: str, xlabel: str, path: Path, max_lines: int = 10) -> bool:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    drawn = 0
    for g in groups[:max_lines]:
        v = np.sort([r[column] for r in g["rows"] if r.get(column) is not None and math.isfinite(r[column])])
        if not len(v):
            continue
        ax.step(np.concatenate([[v[0]], v]), np.arange(len(v) + 1) / len(v), where="post",
                label=f"{g['group']} ({len(v)})")
        drawn += 1
    if drawn:
        ax.set_xlabel(xlabel)
        ax.set_ylabel("fraction of runs <= x")
        ax.set_ylim(0, 1.02)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
        ax.set_title(f"CDF of {column}" + (f" (first {max_lines} groups)" if len(groups) > max_lines else ""),
                     fontsize=10)
        fig.tight_layout()
        fig.savefig(path, dpi=90)
    plt.close(fig)
    return bool(drawn)


def worst_rows(rows, k: int) -> list:
    """Failed runs first (collisions first), then by clearance, lowest first."""
    def badness(r):
        c = r.get("min_clearance_m")
        return (success(r), not r.get("collided"), c if c is not None else math.inf)
    out, seen = [], set()
    for r in sorted((r for r in rows if not r.get("error")), key=badness):
        flight = (r["scenario"], r["seed"], r["outcome"], r["min_clearance_m"], r["flight_time_s"])
        if flight not in seen:       # a sweep that changed nothing: one picture of the flight
            seen.add(flight)
            out.append(r)
        if len(out) == k:
            break
    return out


def plot_worst(flights, path: Path) -> None:
    """flights: [(row, Scenario, RunResult)]: obstacles, mission legs, flown path."""
    from autopilot.common.geometry import Circle
    plt = _plt()
    n = len(flights)
    cols = min(n, 2)
    fig, axes = plt.subplots((n + cols - 1) // cols, cols, figsize=(6.5 * cols, 5.5 * ((n + cols - 1) // cols)),
                             squeeze=False)
    from ..evaluation.judge import Zones
    for ax, (r, scn, res) in zip(axes.flat, flights):
        zones = Zones(scn.obstacles, res.margin_m).union
        for p in (zones.geoms if hasattr(zones, "geoms") else [zones]):
            if not p.is_empty:
                ax.fill(*p.exterior.xy, color="orange", alpha=0.15, lw=0)
                ax.plot(*p.exterior.xy, color="orange", lw=0.7, ls="--")
        for o in scn.obstacles:
            if isinstance(o, Circle):
                ax.add_patch(plt.Circle(o.center, o.radius, color="0.35"))
            else:
                ax.fill(*zip(*o.vertices), color="0.35")
        px, py = zip(*scn.path)
        ax.plot(px, py, "k:", lw=1, label="mission legs")
        ax.plot(px, py, "r+", ms=8)
        ax.plot(res.xs, res.ys, "b-", lw=1.1, label=f"flown (safety zones {res.margin_m:g} m dashed)")
        ax.plot(*scn.start, "go", ms=6)
        ax.plot(*scn.goal, "r*", ms=11)
        if res.collided and res.xs:
            ax.plot(res.xs[-1], res.ys[-1], "kX", ms=11, label="collision")
        ax.set_aspect("equal")
        ax.grid(alpha=0.3)
        ax.set_title(f"{r['scenario']} seed {r['seed']} {r['law']}: {r['outcome']}, clearance "
                     f"{_f(r['min_clearance_m'])} m\n{(r.get('reasons') or '')[:90]}", fontsize=8)
        ax.legend(fontsize=7, loc="best")
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def _replay(rows, meta):
    """Re-fly rows (the flights are deterministic) from the spec stored in the file."""
    from .runner import fly_task
    from .spec import parse_spec
    info = json.loads(meta.get(META_INFO.decode(), "{}"))
    spec = parse_spec(meta[META_SPEC.decode()], base=info.get("base", "."))
    by_key = {t["key"]: t for t in spec.tasks}
    out = []
    for r in rows:
        t = by_key.get(r["key"])
        if t is not None:
            scn, res = fly_task(t)
            out.append((r, scn, res))
    return out


def write_campaign_report(results, out_dir, replay: bool = True, worst: int = 4) -> str:
    """Print-ready summary table; writes summary.md, groups.json and the plots in out_dir."""
    p = Path(results)
    if not p.exists():
        raise ReportError(f"{results}: no such file")
    try:
        t, meta = read_results(p)
    except Exception as e:
        raise ReportError(f"{results}: not a campaign results file ({type(e).__name__})") from None
    if t is None or t.num_rows == 0:
        raise ReportError(f"{results}: no rows")
    info = json.loads(meta.get(META_INFO.decode(), "{}"))
    swept = info.get("swept", [])
    rows = t.to_pylist()
    groups = summarize_groups(rows, swept)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    text = table(groups)
    notes = []
    for param in swept:
        if len({r[param] for r in rows if r.get(param) is not None}) > 1:
            plot_success_vs(rows, swept, param, out / f"success_vs_{param}.png")
            notes.append(f"success_vs_{param}.png")
    if plot_cdf(groups, "min_clearance_m", "minimum clearance (m)", out / "clearance_cdf.png"):
        notes.append("clearance_cdf.png")
    if plot_cdf(groups, "time_ratio_kin", "time ratio (flown / kinematic reference)", out / "time_ratio_cdf.png"):
        notes.append("time_ratio_cdf.png")
    bad = worst_rows(rows, worst)
    if replay and bad and META_SPEC.decode() in meta:
        try:
            flights = _replay(bad, meta)
        except Exception as e:   # a spec whose files moved: the table and the other plots stand
            flights = []
            notes.append(f"(worst runs not re-flown: {type(e).__name__}: {e})")
        if flights:
            plot_worst(flights, out / "worst_runs.png")
            notes.append("worst_runs.png")
    errors = [r for r in rows if r.get("error")]
    body = [f"# Campaign {info.get('name', p.stem)}: {len(rows)} runs", "", text, ""]
    if bad:
        body += ["Worst runs:", ""] + [f"- {r['scenario']} seed {r['seed']} {r['law']}: {r['outcome']}, "
                                       f"clearance {_f(r['min_clearance_m'])} m {r.get('reasons') or ''}"
                                       for r in bad] + [""]
    if errors:
        body += [f"{len(errors)} runs raised, e.g. {errors[0]['source']} seed {errors[0]['seed']}: "
                 f"{errors[0]['error'].splitlines()[0]}", ""]
    body += ["Plots: " + ", ".join(notes) if notes else "No plots."]
    (out / "summary.md").write_text("\n".join(body) + "\n")
    (out / "groups.json").write_text(json.dumps([{k: v for k, v in g.items() if k != "rows"} for g in groups],
                                                indent=1) + "\n")
    return "\n".join(body)
