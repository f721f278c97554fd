"""Scenario files (docs/contract.md §6): YAML, ENU metres from home.

`load_scenario` returns a validated Scenario or raises ScenarioError whose message
names the key and the reason (the CLIs print it as one line and exit 2).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import yaml

from autopilot.common.geometry import Circle, Polygon, is_simple_polygon

from ..world.motion import MAX_SPEED_MPS, Motion

DEFAULT_HOME = (48.6656, 6.1557, 200.0)


class ScenarioError(ValueError):
    pass


@dataclass
class Scenario:
    name: str
    start: tuple
    path: list
    altitude: float = 10.0
    speed: float = 10.0
    start_heading_deg: float = 0.0
    home: tuple = DEFAULT_HOME
    obstacles: list = field(default_factory=list)
    wind_mean: tuple = (0.0, 0.0)
    gust_std: float = 0.0
    gust_tau: float = 2.0
    noise: dict = field(default_factory=dict)
    duration: float = 80.0
    source: str = ""
    # per waypoint of `path` (docs/contract.md §6.1): its altitude (m above home) and the
    # speed (m/s) of the leg that ends there; None = the scenario's `altitude`/`speed`.
    # Empty lists mean all None (scenarios built in code).
    path_alt: list = field(default_factory=list)
    path_speed: list = field(default_factory=list)
    battery_charge_pct: float = 100.0           # state of charge at start
    battery_drain: float = 1.0                  # charge used this many times faster than drawn
    position_lost_at: float | None = None       # s: LOCAL_POSITION_NED stops (fault injection)
    position_lost_for: float = math.inf         # s: and comes back after this long
    motors_off_at: float | None = None          # s: the rotors get no command from then on (fault injection)
    # indices into `obstacles` of those with `known: false` (docs/contract.md §6): in the
    # simulator's world and collision check, never uploaded as fences (the vehicle senses them)
    unknown: frozenset = frozenset()
    # index into `obstacles` -> uqh_sitl.world.motion.Motion of those that move
    # (`velocity_mps`, or `path` and `speed_mps`; docs/contract.md §6): always unknown ones
    motion: dict = field(default_factory=dict)

    @property
    def goal(self):
        return self.path[-1]

    @property
    def known_obstacles(self) -> list:
        """The obstacles uploaded as exclusion fences (all but the `known: false` ones)."""
        return [o for i, o in enumerate(self.obstacles) if i not in self.unknown]

    def is_known(self, i: int) -> bool:
        return i not in self.unknown

    def waypoint_alt(self, i: int) -> float:
        a = self.path_alt[i] if i < len(self.path_alt) else None
        return self.altitude if a is None else a

    def waypoint_speed(self, i: int) -> float:
        v = self.path_speed[i] if i < len(self.path_speed) else None
        return self.speed if v is None else v


_KEYS = {"name", "home", "start", "start_heading_deg", "altitude", "speed", "path",
         "obstacles", "wind", "noise", "duration", "battery", "faults"}
_REQUIRED = {"start", "path"}
_NOISE_KEYS = {"position", "velocity", "heading_deg", "attitude_deg", "rate_dps"}


def _num(v, key, lo=-math.inf, hi=math.inf, lo_open=False):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ScenarioError(f"{key}: expected a number, got {v!r}")
    if v < lo or v > hi or (lo_open and v == lo):
        raise ScenarioError(f"{key}: {v} is out of range ({_range(lo, hi, lo_open)})")
    return float(v)


def _range(lo, hi, lo_open) -> str:
    """The valid range as a user reads it: '0 < v <= 20', '0.5 to 500', '>= 0'."""
    if math.isinf(hi):
        return f"{'>' if lo_open else '>='} {lo:g}"
    if lo_open:
        return f"{lo:g} < value <= {hi:g}"
    return f"{lo:g} to {hi:g}"


ALT_RANGE = (0.5, 500.0)      # m above home: `altitude` and per-waypoint altitudes
SPEED_RANGE = (0.0, 20.0)     # m/s, lower bound excluded


def _waypoint(v, key):
    """A path entry: [x, y], [x, y, alt] or {xy: [x, y], alt: a, speed: s} ->
    ((x, y), alt or None, speed or None)."""
    if isinstance(v, dict):
        w = _mapping(v, key, {"xy", "alt", "speed"})
        if "xy" not in w:
            raise ScenarioError(f"{key}: needs xy: [x, y]")
        alt = _num(w["alt"], f"{key}.alt", *ALT_RANGE) if "alt" in w else None
        speed = _num(w["speed"], f"{key}.speed", *SPEED_RANGE, lo_open=True) if "speed" in w else None
        return _point(w["xy"], f"{key}.xy"), alt, speed
    if isinstance(v, (list, tuple)) and len(v) == 3:
        return (_num(v[0], f"{key}[0]"), _num(v[1], f"{key}[1]")), _num(v[2], f"{key}[2]", *ALT_RANGE), None
    if not isinstance(v, (list, tuple)) or len(v) != 2:
        raise ScenarioError(f"{key}: expected [x, y], [x, y, alt] or {{xy: [x, y], alt: m, speed: m/s}}, got {v!r}")
    return _point(v, key), None, None


def _point(v, key, unit="metres"):
    if not isinstance(v, (list, tuple)) or len(v) != 2:
        raise ScenarioError(f"{key}: expected [x, y] in {unit}, got {v!r}")
    return (_num(v[0], f"{key}[0]"), _num(v[1], f"{key}[1]"))


def _mapping(v, key, allowed):
    if not isinstance(v, dict):
        raise ScenarioError(f"{key}: expected a mapping, got {v!r}")
    extra = set(v) - allowed
    if extra:
        raise ScenarioError(f"{key}: unknown key {sorted(extra)[0]!r}")
    return v


_MOTION_KEYS = {"velocity_mps", "path", "speed_mps"}


def _motion(m: dict, key: str, shape, unknown: bool) -> Motion:
    """A moving obstacle's keys -> Motion: `velocity_mps: [vx, vy]`, or `path: [[x, y],
    [x, y]]` (its centre's two ends, at the first at t = 0) with `speed_mps`; at most
    MAX_SPEED_MPS; only for an obstacle with known: false (a fence cannot move)."""
    first = sorted(m)[0]
    if not unknown:
        raise ScenarioError(f"{key}.{first}: a moving obstacle must be known: false (a fence cannot move)")
    if "velocity_mps" in m:
        if set(m) != {"velocity_mps"}:
            raise ScenarioError(f"{key}.velocity_mps: give velocity_mps, or path and speed_mps, not both")
        vx, vy = _point(m["velocity_mps"], f"{key}.velocity_mps", "m/s")
        if math.hypot(vx, vy) > MAX_SPEED_MPS:
            raise ScenarioError(f"{key}.velocity_mps: {math.hypot(vx, vy):g} m/s is faster than "
                                f"{MAX_SPEED_MPS:g} m/s")
        return Motion(velocity_mps=(vx, vy))
    if set(m) != {"path", "speed_mps"}:
        raise ScenarioError(f"{key}.{first}: a back-and-forth needs path: [[x, y], [x, y]] and speed_mps")
    p = m["path"]
    if not isinstance(p, list) or len(p) != 2:
        raise ScenarioError(f"{key}.path: expected two points [[x, y], [x, y]], got {p!r}")
    a, b = _point(p[0], f"{key}.path[0]"), _point(p[1], f"{key}.path[1]")
    if a == b:
        raise ScenarioError(f"{key}.path: its two points are the same")
    v = _num(m["speed_mps"], f"{key}.speed_mps", 0.0, MAX_SPEED_MPS, lo_open=True)
    return Motion.back_and_forth(shape, a, b, v)


def parse_scenario(data, name: str = "scenario", source: str = "") -> Scenario:
    if not isinstance(data, dict):
        raise ScenarioError("scenario: expected a mapping of keys at the top level")
    unknown = set(data) - _KEYS
    if unknown:
        raise ScenarioError(f"unknown key {sorted(unknown)[0]!r}")
    missing = _REQUIRED - set(data)
    if missing:
        raise ScenarioError(f"missing required key {sorted(missing)[0]!r}")
    s = Scenario(name=str(data.get("name", name)), start=_point(data["start"], "start"),
                 path=[], source=source)
    if "home" in data:
        h = _mapping(data["home"], "home", {"lat", "lon", "alt"})
        s.home = (_num(h.get("lat", DEFAULT_HOME[0]), "home.lat", -90, 90),
                  _num(h.get("lon", DEFAULT_HOME[1]), "home.lon", -180, 180),
                  _num(h.get("alt", DEFAULT_HOME[2]), "home.alt"))
    if "altitude" in data:
        s.altitude = _num(data["altitude"], "altitude", *ALT_RANGE)
    if "speed" in data:
        s.speed = _num(data["speed"], "speed", *SPEED_RANGE, lo_open=True)
    if "start_heading_deg" in data:
        s.start_heading_deg = _num(data["start_heading_deg"], "start_heading_deg")
    if "duration" in data:
        s.duration = _num(data["duration"], "duration", 0.0, 36000, lo_open=True)
    path = data["path"]
    if not isinstance(path, list) or len(path) < 1:
        raise ScenarioError("path: expected a list of [x, y] waypoints")
    wps = [_waypoint(p, f"path[{i}]") for i, p in enumerate(path)]
    s.path = [w[0] for w in wps]
    if any(w[1] is not None or w[2] is not None for w in wps):
        s.path_alt = [w[1] for w in wps]
        s.path_speed = [w[2] for w in wps]
    unknown = set()
    moves = {}
    for i, o in enumerate(data.get("obstacles") or []):
        key = f"obstacles[{i}]"
        if isinstance(o, dict) and "known" in o:
            if not isinstance(o["known"], bool):
                raise ScenarioError(f"{key}.known: expected true or false, got {o['known']!r}")
            if not o["known"]:
                unknown.add(i)
        if isinstance(o, dict) and _MOTION_KEYS & set(o):
            moves[i] = {k: o[k] for k in _MOTION_KEYS & set(o)}
        if isinstance(o, dict):
            o = {k: v for k, v in o.items() if k != "known" and k not in _MOTION_KEYS}
        if not isinstance(o, dict) or len(o) != 1:
            raise ScenarioError(f"{key}: expected 'polygon: [[x, y], ...]' or 'circle: {{center, radius}}'"
                                " (and optionally known: false, velocity_mps or path and speed_mps)")
        (kind, val), = o.items()
        if kind == "polygon":
            if not isinstance(val, list) or len(val) < 3:
                raise ScenarioError(f"{key}.polygon: needs at least 3 vertices")
            verts = tuple(_point(v, f"{key}.polygon[{j}]") for j, v in enumerate(val))
            if not is_simple_polygon(verts):
                raise ScenarioError(f"{key}.polygon: self-intersecting or degenerate")
            s.obstacles.append(Polygon(verts))
        elif kind == "circle":
            c = _mapping(val, f"{key}.circle", {"center", "radius"})
            if "center" not in c or "radius" not in c:
                raise ScenarioError(f"{key}.circle: needs center and radius")
            s.obstacles.append(Circle(_point(c["center"], f"{key}.circle.center"),
                                      _num(c["radius"], f"{key}.circle.radius", 0.0, lo_open=True)))
        else:
            raise ScenarioError(f"{key}: unknown obstacle type {kind!r}")
    s.unknown = frozenset(unknown)
    s.motion = {i: _motion(m, f"obstacles[{i}]", s.obstacles[i], i in unknown) for i, m in moves.items()}
    if "wind" in data:
        w = _mapping(data["wind"], "wind", {"mean", "gust_std", "gust_tau"})
        s.wind_mean = _point(w.get("mean", [0, 0]), "wind.mean", "m/s")
        s.gust_std = _num(w.get("gust_std", 0.0), "wind.gust_std", 0.0)
        s.gust_tau = _num(w.get("gust_tau", 2.0), "wind.gust_tau", 0.0, lo_open=True)
    if "noise" in data:
        n = _mapping(data["noise"], "noise", _NOISE_KEYS)
        s.noise = {k: _num(v, f"noise.{k}", 0.0) for k, v in n.items()}
    if "battery" in data:
        b = _mapping(data["battery"], "battery", {"charge_pct", "drain"})
        s.battery_charge_pct = _num(b.get("charge_pct", 100.0), "battery.charge_pct", 0.0, 100.0, lo_open=True)
        s.battery_drain = _num(b.get("drain", 1.0), "battery.drain", 0.0, 10000.0, lo_open=True)
    if "faults" in data:
        f = _mapping(data["faults"], "faults", {"position_lost_at", "position_lost_for", "motors_off_at"})
        if "motors_off_at" in f:
            s.motors_off_at = _num(f["motors_off_at"], "faults.motors_off_at", 0.0, 36000.0)
        if "position_lost_at" in f:
            s.position_lost_at = _num(f["position_lost_at"], "faults.position_lost_at", 0.0, 36000.0)
        if "position_lost_for" in f:
            if "position_lost_at" not in f:
                raise ScenarioError("faults.position_lost_for: needs faults.position_lost_at")
            s.position_lost_for = _num(f["position_lost_for"], "faults.position_lost_for", 0.0, 36000.0,
                                       lo_open=True)
    for label, pt in [("start", s.start)] + [(f"path[{i}]", p) for i, p in enumerate(s.path)]:
        for j, o in enumerate(s.obstacles):
            dx, dy = s.motion[j].offset_at(0.0) if j in s.motion else (0.0, 0.0)
            if o.contains(pt[0] - dx, pt[1] - dy):    # a moving one where it is at t = 0
                raise ScenarioError(f"{label}: {list(pt)} is inside obstacles[{j}]")
    return s


def bundled_scenario_path(name: str) -> Path:
    return Path(str(resources.files("uqh_sitl.scenarios").joinpath(f"{name}.yaml")))


def bundled_scenario_names() -> list[str]:
    return sorted(p.name[:-5] for p in resources.files("uqh_sitl.scenarios").iterdir()
                  if p.name.endswith(".yaml"))


def load_scenario(path: str | Path) -> Scenario:
    """Load a scenario file; a bare name (e.g. 'paper-1') finds a bundled scenario."""
    p = Path(path)
    if not p.is_file() and not p.suffix:
        bp = bundled_scenario_path(str(path))
        if bp.exists():
            p = bp
    try:
        text = p.read_text()
    except FileNotFoundError:
        hint = f" (bundled scenarios: {', '.join(bundled_scenario_names())})" if not p.suffix else ""
        raise ScenarioError(f"{path}: no such file{hint}") from None
    except (IsADirectoryError, PermissionError, UnicodeDecodeError) as e:
        raise ScenarioError(f"{path}: cannot read ({e.__class__.__name__})") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark else ""
        raise ScenarioError(f"{path}: not valid YAML{where}") from None
    try:
        return parse_scenario(data, name=p.stem, source=str(p))
    except ScenarioError as e:
        raise ScenarioError(f"{p.name}: {e}") from None
