"""A campaign spec (docs/campaigns.md): parse, validate, expand into tasks.

Everything that can be wrong with a spec is found here, before anything flies: an
unknown key, law, parameter or generator option, a value out of the parameter table's
range, a scenario file that is missing or does not parse, a glob that matches nothing.
SpecError's message names the problem (the CLI prints it as one line, exit 2).

A task is a plain dict (picklable and JSON-able, the same on every engine):
    key      the run's identity for resume: scenario source, variant, seed, law, params
    source   "paper-1", "scenarios/a.yaml", "missions?noisy=true", ...
    scenario {"text", "name", "path"} for a file, {"generator", "options"} for a generator
    variant  {"name", "wind", "noise"} applied to the scenario (may be empty)
    seed, law, params {NAME: value}
"""
from __future__ import annotations

import glob
import itertools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from .generators import GENERATORS

_KEYS = {"name", "scenarios", "seeds", "laws", "params", "speeds", "variants", "batch"}
_VARIANT_KEYS = {"name", "wind", "noise"}
_WIND_KEYS = {"mean", "gust_std", "gust_tau"}
_NOISE_KEYS = {"position", "velocity", "heading_deg", "attitude_deg", "rate_dps"}
MAX_RUNS = 10_000_000


class SpecError(ValueError):
    pass


@dataclass
class Spec:
    text: str                        # the spec as written (stored in the results' metadata)
    name: str
    scenarios: list                  # [(source, scenario-dict for the task, judge)]
    seeds: list
    laws: list
    params: dict                     # NAME -> [values]
    variants: list                   # [{"name", "wind", "noise"}]
    speeds: list = field(default_factory=lambda: [None])   # m/s; None: the scenario's
    batch: int | None = None
    base: str = "."                  # the folder relative scenario paths are read from
    tasks: list = field(default_factory=list)

    @property
    def swept(self) -> list:
        """The swept columns: the parameters, and speed_mps when speeds are given."""
        return list(self.params) + (["speed_mps"] if self.speeds != [None] else [])

    @property
    def param_names(self) -> list:
        return list(self.params)


def _law_names() -> list:
    from ..runner.run import LAW_NAMES
    return list(LAW_NAMES.values())


def _is_num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _range_values(v, what: str, integer: bool = False) -> list:
    """A list, one number, or a range {from, count[, step]} / {from, to, step} /
    {from, to, count} (to inclusive)."""
    if isinstance(v, list):
        if not v:
            raise SpecError(f"{what}: empty list")
        return v
    if _is_num(v) or isinstance(v, str):
        return [v]
    if not isinstance(v, dict):
        raise SpecError(f"{what}: expected a list or a range {{from, to, step}}, got {v!r}")
    bad = set(v) - {"from", "to", "step", "count"}
    if bad:
        raise SpecError(f"{what}: unknown range key {sorted(bad)[0]!r} (from, to, step, count)")
    for k, x in v.items():
        if not _is_num(x):
            raise SpecError(f"{what}: range {k} must be a number, got {x!r}")
    if "from" not in v:
        raise SpecError(f"{what}: a range needs 'from'")
    a = v["from"]
    if "count" in v:
        n = v["count"]
        if n != int(n) or n < 1:
            raise SpecError(f"{what}: count must be a positive integer, got {n!r}")
        n = int(n)
        if "to" in v and "step" in v:
            raise SpecError(f"{what}: give two of to, step, count")
        if "to" in v:
            b = v["to"]
            out = [a + (b - a) * i / (n - 1) for i in range(n)] if n > 1 else [a]
        else:
            out = [a + v.get("step", 1) * i for i in range(n)]
    elif "to" in v and "step" in v:
        s = v["step"]
        if s == 0 or (v["to"] - a) / s < 0:
            raise SpecError(f"{what}: step {s} never reaches {v['to']} from {a}")
        n = int(math.floor((v["to"] - a) / s + 1e-9)) + 1
        out = [a + s * i for i in range(n)]
    else:
        raise SpecError(f"{what}: a range needs count, or to and step")
    if len(out) > MAX_RUNS:
        raise SpecError(f"{what}: {len(out)} values is more than {MAX_RUNS}")
    out = [round(x, 9) for x in out]
    if integer:
        out = [int(x) if x == int(x) else x for x in out]
    return out


def _seeds(v) -> list:
    seeds = _range_values(v, "seeds", integer=True)
    for s in seeds:
        if isinstance(s, bool) or not isinstance(s, int) or s < 0:
            raise SpecError(f"seeds: {s!r} is not a non-negative integer")
    if len(set(seeds)) != len(seeds):
        raise SpecError("seeds: a seed is listed twice")
    return seeds


def _scenario_file(path: Path, source: str) -> dict:
    """Read and validate one scenario file as `uqh-sitl run` loads it."""
    from ..scenarios.scenario import ScenarioError, load_scenario
    try:
        scn = load_scenario(path)
    except ScenarioError as e:
        raise SpecError(f"scenarios: {e}") from None
    p = Path(scn.source)
    return {"text": p.read_text(), "name": p.stem, "path": str(p)}


def _scenarios(v, base: Path) -> list:
    from ..scenarios.scenario import bundled_scenario_names
    if v is None:
        raise SpecError("scenarios: missing (bundled names, files, globs or {generator: NAME})")
    items = v if isinstance(v, list) else [v]
    if not items:
        raise SpecError("scenarios: empty list")
    out = []
    for it in items:
        if isinstance(it, str):
            if it in bundled_scenario_names():
                out.append((it, _scenario_file(Path(it), it), False))
                continue
            pattern = it if Path(it).is_absolute() else str(base / it)
            if glob.has_magic(it):
                hits = sorted(glob.glob(pattern))
                if not hits:
                    raise SpecError(f"scenarios: {it!r} matches no file")
                for h in hits:
                    src = str(Path(h).relative_to(base)) if not Path(it).is_absolute() else h
                    out.append((src, _scenario_file(Path(h), src), False))
            else:
                if not Path(pattern).is_file():
                    raise SpecError(f"scenarios: {it}: no such file (bundled scenarios: "
                                    f"{', '.join(bundled_scenario_names())})")
                out.append((it, _scenario_file(Path(pattern), it), False))
        elif isinstance(it, dict) and "generator" in it:
            name = it["generator"]
            gen = GENERATORS.get(name)
            if gen is None:
                raise SpecError(f"scenarios: unknown generator {name!r} (known: {', '.join(GENERATORS)})")
            opts = {}
            for k, x in it.items():
                if k == "generator":
                    continue
                typ = gen.options.get(k)
                if typ is None:
                    known = ", ".join(gen.options) or "none"
                    raise SpecError(f"scenarios: generator {name}: unknown option {k!r} (options: {known})")
                if typ is bool and not isinstance(x, bool):
                    raise SpecError(f"scenarios: generator {name}: {k} must be true or false, got {x!r}")
                if typ in (int, float) and not _is_num(x):
                    raise SpecError(f"scenarios: generator {name}: {k} must be a number, got {x!r}")
                opts[k] = typ(x)
            src = name + ("?" + "&".join(f"{k}={json.dumps(opts[k])}" for k in sorted(opts)) if opts else "")
            out.append((src, {"generator": name, "options": opts}, gen.judge))
        else:
            raise SpecError(f"scenarios: {it!r}: expected a bundled name, a file, a glob or {{generator: NAME}}")
    srcs = [s for s, _, _ in out]
    dup = next((s for s in srcs if srcs.count(s) > 1), None)
    if dup:
        raise SpecError(f"scenarios: {dup!r} is listed twice")
    return out


def _laws(v) -> list:
    names = _law_names()
    if v is None:
        return ["paper"]
    laws = v if isinstance(v, list) else [v]
    if not laws:
        raise SpecError("laws: empty list")
    for law in laws:
        if law not in names:
            raise SpecError(f"laws: unknown law {law!r} (known: {', '.join(names)})")
    if len(set(laws)) != len(laws):
        raise SpecError("laws: a law is listed twice")
    return list(laws)


def _params(v) -> dict:
    from ..runner.run import make_params
    if v is None:
        return {}
    if not isinstance(v, dict):
        raise SpecError(f"params: expected NAME: [values], got {v!r}")
    out = {}
    for name, vals in v.items():
        name = str(name).upper()
        if name == "GD_LAW":
            raise SpecError("params: GD_LAW is swept with laws:, not params:")
        if name == "WPNAV_SPEED":   # uqh_sitl.runner.run sets it from the scenario's speed
            raise SpecError("params: WPNAV_SPEED is the scenario's speed: sweep it with speeds: [m/s, ...]")
        values = _range_values(vals, f"params: {name}")
        for x in values:
            if not _is_num(x):
                raise SpecError(f"params: {name}: {x!r} is not a number")
            try:
                make_params(overrides={name: x})     # the parameter table's own check
            except ValueError as e:
                raise SpecError(f"params: {e}") from None
        if len(set(values)) != len(values):
            raise SpecError(f"params: {name}: a value is listed twice")
        out[name] = [float(x) for x in values]
    return out


def _speeds(v) -> list:
    if v is None:
        return [None]
    speeds = _range_values(v, "speeds")
    for x in speeds:
        if not _is_num(x) or not 0.2 <= x <= 20.0:    # WPNAV_SPEED's range, in m/s
            raise SpecError(f"speeds: {x!r} is not a speed in [0.2, 20] m/s")
    if len(set(speeds)) != len(speeds):
        raise SpecError("speeds: a speed is listed twice")
    return [float(x) for x in speeds]


def _variants(v) -> list:
    if v is None:
        return [{"name": "", "wind": None, "noise": None}]
    if not isinstance(v, list) or not v:
        raise SpecError("variants: expected a list of {name, wind, noise}")
    out = []
    for i, var in enumerate(v):
        if not isinstance(var, dict) or "name" not in var:
            raise SpecError(f"variants[{i}]: expected a mapping with a name")
        bad = set(var) - _VARIANT_KEYS
        if bad:
            raise SpecError(f"variants[{i}]: unknown key {sorted(bad)[0]!r} (name, wind, noise)")
        wind = var.get("wind")
        if wind is not None:
            if not isinstance(wind, dict) or set(wind) - _WIND_KEYS:
                raise SpecError(f"variants[{i}]: wind: expected {{mean: [east, north], gust_std, gust_tau}}")
            m = wind.get("mean", [0.0, 0.0])
            if not (isinstance(m, list) and len(m) == 2 and all(_is_num(x) for x in m)):
                raise SpecError(f"variants[{i}]: wind: mean must be [east, north] m/s, got {m!r}")
            for k in ("gust_std", "gust_tau"):
                if k in wind and not (_is_num(wind[k]) and wind[k] >= 0):
                    raise SpecError(f"variants[{i}]: wind: {k} must be a number >= 0, got {wind[k]!r}")
            wind = {"mean": [float(x) for x in m], "gust_std": float(wind.get("gust_std", 0.0)),
                    "gust_tau": float(wind.get("gust_tau", 2.0))}
        noise = var.get("noise")
        if noise == "paper":
            from ..missions.generate import NOISE
            noise = dict(NOISE)
        elif noise == "none":
            noise = {}
        elif noise is not None:
            if not isinstance(noise, dict) or set(noise) - _NOISE_KEYS \
                    or not all(_is_num(x) and x >= 0 for x in noise.values()):
                raise SpecError(f"variants[{i}]: noise: expected paper, none or "
                                f"{{{', '.join(sorted(_NOISE_KEYS))}}} (numbers >= 0)")
            noise = {k: float(x) for k, x in noise.items()}
        out.append({"name": str(var["name"]), "wind": wind, "noise": noise})
    names = [x["name"] for x in out]
    if len(set(names)) != len(names):
        raise SpecError("variants: a name is listed twice")
    return out


def task_key(source: str, variant: dict, seed: int, law: str, params: dict, speed=None) -> str:
    """The run's identity (resume: a row with this key is not flown again)."""
    k = [source, variant, seed, law, sorted(params.items())] + ([speed] if speed is not None else [])
    return json.dumps(k, separators=(",", ":"))


def parse_spec(text: str, base: Path | str = ".", name: str = "campaign") -> Spec:
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        raise SpecError(f"not valid YAML{f' at line {mark.line + 1}' if mark else ''}") from None
    if not isinstance(data, dict):
        raise SpecError("expected a mapping (scenarios, seeds, laws, params, variants)")
    bad = set(data) - _KEYS
    if bad:
        raise SpecError(f"unknown key {sorted(bad)[0]!r} (known: {', '.join(sorted(_KEYS))})")
    if "seeds" not in data:
        raise SpecError("seeds: missing (a list, or {from: 0, count: N})")
    batch = data.get("batch")
    if batch is not None and (not isinstance(batch, int) or isinstance(batch, bool) or batch < 1):
        raise SpecError(f"batch: expected a positive integer, got {batch!r}")
    spec = Spec(text=text, name=str(data.get("name", name)),
                scenarios=_scenarios(data.get("scenarios"), Path(base)), seeds=_seeds(data["seeds"]),
                laws=_laws(data.get("laws")), params=_params(data.get("params")), speeds=_speeds(data.get("speeds")),
                variants=_variants(data.get("variants")), batch=batch, base=str(Path(base).resolve()))
    n = len(spec.scenarios) * len(spec.seeds) * len(spec.laws) * len(spec.variants) * len(spec.speeds) * \
        math.prod(len(v) for v in spec.params.values())
    if n > MAX_RUNS:
        raise SpecError(f"{n} runs is more than {MAX_RUNS}")
    spec.tasks = expand(spec)
    return spec


def load_spec(path: str | Path) -> Spec:
    p = Path(path)
    try:
        text = p.read_text()
    except FileNotFoundError:
        raise SpecError(f"{path}: no such file") from None
    except (IsADirectoryError, PermissionError, UnicodeDecodeError) as e:
        raise SpecError(f"{path}: cannot read ({e.__class__.__name__})") from None
    try:
        return parse_spec(text, base=p.parent, name=p.stem)
    except SpecError as e:
        raise SpecError(f"{p.name}: {e}") from None


def expand(spec: Spec) -> list:
    """The runs: the product scenarios x variants x speeds x laws x params x seeds, seeds
    innermost (a batch of neighbouring tasks flies one configuration)."""
    names = list(spec.params)
    tasks = []
    for (source, scn, judge), variant, speed, law, values in itertools.product(
            spec.scenarios, spec.variants, spec.speeds, spec.laws, itertools.product(*spec.params.values())):
        params = dict(zip(names, values))
        for seed in spec.seeds:
            tasks.append({"key": task_key(source, variant, seed, law, params, speed), "source": source,
                          "scenario": scn, "judge": judge, "variant": variant, "seed": seed,
                          "law": law, "params": params, "speed": speed})
    return tasks
