"""The layering of README "How it is built", checked with import-linter: the contracts in
pyproject.toml hold on the tree, and they do catch a violation (a copy of the tree with
one forbidden import breaks exactly the contract that names it)."""
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import tomllib

from groundstation.fly import GD_LAW_NAMES

ROOT = Path(__file__).resolve().parents[1]
LINT = [sys.executable, "-c", "import sys; from importlinter.cli import lint_imports_command; "
        "sys.exit(lint_imports_command())"]


def lint(cwd: Path):
    env = dict(os.environ, PYTHONPATH=str(cwd), COLUMNS="400")
    return subprocess.run(LINT + ["--config", str(cwd / "pyproject.toml"), "--no-cache"], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=120)


def test_the_import_contracts_hold():
    r = lint(ROOT)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-2000:]
    assert "0 broken" in r.stdout


FORBIDDEN = [
    ("autopilot/control/mixer.py", "import socket", "the core imports no pymavlink, no sockets"),
    ("autopilot/guidance/laws.py", "import uqh_sitl.model.plant", "the autopilot never imports the simulator"),
    ("autopilot/common/geometry.py", "from autopilot.mavlink import items", "autopilot.common imports nothing else"),
    ("autopilot/avoidance/zones.py", "from autopilot.guidance import laws", "data flows one way"),
    ("groundstation/plot.py", "from autopilot.flight import FlightStack", "the ground station never loads the flight"),
    # the flight stack through the simulator's runner: an indirect import is one too
    ("groundstation/plot.py", "from uqh_sitl.runner.run import run_scenario", "the ground station never loads the flight"),
    ("groundstation/formats.py", "from uqh_sitl.evaluation import judge", "only through uqh_sitl.api"),
    ("uqh_sitl/evaluation/report.py", "from autopilot.params import Params", "the simulator imports no stage"),
    ("uqh_sitl/missions/generate.py", "from autopilot.guidance.laws import LAW_NAMES", "the simulator imports no stage"),
    ("uqh_sitl/cli.py", "from autopilot.compose import make_params", "only uqh_sitl.runner.run composes"),
    ("autopilot/endpoint/process.py", "from autopilot import compose", "only uqh_sitl.runner.run composes"),
]
# One copy of the tree per round instead of one per case (each lint is a process of ~0.25 s):
# a round holds at most one violation per contract, and a case passes only when its own
# importer is named under its contract's heading, so no case can pass on another's line.
ROUND = [sum(c[2] == case[2] for c in FORBIDDEN[:i]) for i, case in enumerate(FORBIDDEN)]


def broken_sections(report: str) -> dict:
    """The 'Broken contracts' part of import-linter's report: {contract name: its text}."""
    lines = report.split("Broken contracts", 1)[-1].splitlines()
    out, name = {}, None
    for i, ln in enumerate(lines):
        if ln.strip() and i + 1 < len(lines) and set(lines[i + 1].strip()) == {"-"} \
                and len(lines[i + 1].strip()) == len(ln.strip()):
            name = ln.strip()
            out[name] = ""
        elif name is not None:
            out[name] += ln + "\n"
    return out


@pytest.fixture(scope="module")
def lint_round(tmp_path_factory):
    done = {}

    def run(r: int):
        if r not in done:
            root = tmp_path_factory.mktemp(f"forbidden-round-{r}")
            for d in ("autopilot", "uqh_sitl", "groundstation"):
                shutil.copytree(ROOT / d, root / d, ignore=shutil.ignore_patterns("__pycache__"))
            shutil.copy(ROOT / "pyproject.toml", root / "pyproject.toml")
            for (module, line, _), rr in zip(FORBIDDEN, ROUND):
                if rr == r:
                    f = root / module
                    f.write_text(f"{line}  # a deliberate violation\n" + f.read_text())
            done[r] = lint(root)
        return done[r]
    return run


@pytest.mark.parametrize("case", range(len(FORBIDDEN)), ids=[f"{m}-{ln}" for m, ln, _ in FORBIDDEN])
def test_a_forbidden_import_breaks_its_contract(lint_round, case):
    module, line, contract = FORBIDDEN[case]
    r = lint_round(ROUND[case])
    assert r.returncode != 0
    names = [c["name"] for c in tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]["contracts"]]
    (name,) = [n for n in names if contract in n]
    text = " ".join(r.stdout.split())          # the report may wrap long names
    assert f"{name} BROKEN" in text, r.stdout[-3000:]
    importer = module[:-3].replace("/", ".")
    assert f"{importer} ->" in broken_sections(r.stdout)[name], r.stdout[-3000:]


# -- the size limits in all of autopilot/, the state limits inside autopilot/navigation (issue 14) --
AUTOPILOT_DIR = ROOT / "autopilot"
NAV_DIR = AUTOPILOT_DIR / "navigation"
MAX_CLASS_LINES, MAX_FUNCTION_LINES = 350, 60


def oversized(tree) -> list[str]:
    """The classes over MAX_CLASS_LINES and functions over MAX_FUNCTION_LINES lines (from
    the def / class line to the last of its body)."""
    import ast
    out = []
    for n in ast.walk(tree):
        if isinstance(n, (ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            lines = n.end_lineno - n.lineno + 1
            limit = MAX_CLASS_LINES if isinstance(n, ast.ClassDef) else MAX_FUNCTION_LINES
            if lines > limit:
                out.append(f"{n.name}: {lines} lines > {limit}")
    return out


def string_states(tree) -> list[str]:
    """State kept as strings: a string constant assigned to an attribute or an item
    (`self.stage = "climb"`, `r["stage"] = ...`), or compared with (`== "climb"`,
    `in ("approach", ...)`). Messages (f-strings, StatusText arguments) are not state."""
    import ast

    def is_str(e):
        return isinstance(e, ast.Constant) and isinstance(e.value, str)
    out = []
    for n in ast.walk(tree):
        if isinstance(n, ast.Assign) and is_str(n.value) and \
                any(isinstance(t, (ast.Attribute, ast.Subscript)) for t in n.targets):
            out.append(f"line {n.lineno}: a string assigned as state")
        elif isinstance(n, ast.Subscript) and is_str(n.slice):
            out.append(f"line {n.lineno}: a string key")
        elif isinstance(n, ast.Compare):
            for c in (n.left, *n.comparators):
                if is_str(c) or (isinstance(c, (ast.Tuple, ast.List, ast.Set)) and any(map(is_str, c.elts))):
                    out.append(f"line {n.lineno}: compared with a string")
    return out


def _nav_trees():
    import ast
    return [(p.relative_to(ROOT).as_posix(), ast.parse(p.read_text())) for p in sorted(NAV_DIR.rglob("*.py"))]


def test_navigation_has_no_class_over_350_lines_and_no_function_over_60():
    found = {path: bad for path, tree in _nav_trees() if (bad := oversized(tree))}
    assert found == {}


def test_autopilot_has_no_class_over_350_lines_and_no_function_over_60():
    import ast
    trees = [(p.relative_to(ROOT).as_posix(), ast.parse(p.read_text())) for p in sorted(AUTOPILOT_DIR.rglob("*.py"))]
    found = {path: bad for path, tree in trees if (bad := oversized(tree))}
    assert found == {}


def test_navigation_keeps_no_state_as_strings():
    found = {path: bad for path, tree in _nav_trees() if (bad := string_states(tree))}
    assert found == {}


def test_the_limit_checks_catch_what_they_look_for():
    import ast
    body = "\n".join(f"    x{i} = {i}" for i in range(61))
    assert oversized(ast.parse(f"def f():\n{body}\n")) == ["f: 62 lines > 60"]
    assert oversized(ast.parse("def f():\n" + "\n".join(body.splitlines()[:59]) + "\n")) == []
    src = ('class R:\n    def go(self):\n        self.stage = "climb"\n        if self.stage == "climb":\n'
           '            pass\n        r = {}\n        r["stage"] = 1\n        return self.stage in ("a", "b")\n')
    assert len(string_states(ast.parse(src))) == 4
    assert string_states(ast.parse('def f(x):\n    emit(StatusText(f"Mode {x}"))\n    return "text"\n')) == []


def test_the_modes_get_the_context_not_the_navigator():
    """No mode imports the navigator or names it (`nav`): they work on the NavContext."""
    import ast
    for p in sorted((NAV_DIR / "modes").glob("*.py")):
        tree = ast.parse(p.read_text())
        imported = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
        assert not any(m and m.endswith("navigator") for m in imported), p.name
        names = {n.id for n in ast.walk(tree) if isinstance(n, ast.Name)} | \
            {n.attr for n in ast.walk(tree) if isinstance(n, ast.Attribute)} | \
            {a.arg for n in ast.walk(tree) if isinstance(n, ast.arguments) for a in n.args}
        assert not names & {"nav", "_nav", "Navigator"}, p.name


def test_no_contract_has_an_exception():
    """The contracts say the truth as written: none ignores an import (issue 14), and every
    forbidden contract that allows indirect imports is one of the two whose names say so."""
    contracts = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]["contracts"]
    assert len(contracts) >= 8
    for c in contracts:
        assert not c.get("ignore_imports") and not c.get("ignored_imports"), c["name"]
    indirect = sorted(c["name"] for c in contracts if c.get("allow_indirect_imports"))
    assert indirect == ["the ground station sees the simulator only through uqh_sitl.api",
                        "the simulator imports no stage of the flight stack itself: it uses autopilot.common, "
                        "autopilot.mavlink and autopilot.compose"]


def test_the_ground_station_names_the_laws_as_the_autopilot_does():
    # the ground station's copy of GD_LAW's values (it may not import the autopilot's table)
    from autopilot.guidance.laws import LAW_NAMES
    assert GD_LAW_NAMES == LAW_NAMES


# -- the endpoint reads the flight stack's status and calls its commands, nothing else (issue 14) --
ENDPOINT_DIR = ROOT / "autopilot" / "endpoint"
# what the endpoint may use of a FlightStack: the published status, the navigator's public
# commands, the configuration and event calls, and the lockstep's per-step interface
# (simport.py steps it and reads `armed` and the outputs every step, which a status
# every step would cost)
FLIGHT_PUBLIC = {"status", "nav_status", "commands", "set_mission", "set_fence", "set_rally", "take_events", "has_events", "p",
                 "step", "set_battery", "set_imu", "armed", "pwm", "imu",
                 "rc_override", "manual_control", "rc_channels",      # the pilot's input (issue 17)
                 "set_proximity"}                                     # a proximity scan (issue 16)
# the stack's inner parts: never named in the endpoint, however reached
INNER_PARTS = {"follower", "ekf", "failsafes", "ctx", "planner", "navigator", "dr"}


def _chain_name(e):
    return e.attr if isinstance(e, __import__("ast").Attribute) else getattr(e, "id", None)


def endpoint_reach_throughs(tree) -> list[str]:
    """Where endpoint code reaches past the flight stack's status and public commands:
    `<x>.flight.<member>` with a member not in FLIGHT_PUBLIC (`.flight.nav.`,
    `.flight.guidance`, `.flight._status`, ...), `<x>.commands.<name>` with a name not a
    command (`.commands._stack`), an inner part named (`.follower`), or the stack
    aliased under another name (`f = vs.flight`)."""
    import ast
    from autopilot.flight import NAV_COMMANDS
    commands = set(NAV_COMMANDS) | {"reset_jumps"}
    out = []
    for n in ast.walk(tree):
        if isinstance(n, ast.Attribute):
            owner = _chain_name(n.value)
            if owner == "flight" and n.attr not in FLIGHT_PUBLIC:
                out.append(f"line {n.lineno}: .flight.{n.attr}")
            elif owner == "commands" and n.attr not in commands:
                out.append(f"line {n.lineno}: .commands.{n.attr}")
            if n.attr in INNER_PARTS:
                out.append(f"line {n.lineno}: .{n.attr}")
        elif isinstance(n, ast.Assign) and _chain_name(n.value) == "flight" and isinstance(n.value, ast.Attribute):
            names = [_chain_name(t) for t in n.targets]
            if any(name != "flight" for name in names):
                out.append(f"line {n.lineno}: the flight stack aliased as {names}")
    return out


def _endpoint_trees():
    import ast
    return [(p.relative_to(ROOT).as_posix(), ast.parse(p.read_text())) for p in sorted(ENDPOINT_DIR.rglob("*.py"))]


def test_the_endpoint_reads_only_the_status_and_calls_only_the_public_commands():
    found = {path: bad for path, tree in _endpoint_trees() if (bad := endpoint_reach_throughs(tree))}
    assert found == {}


def test_the_reach_through_check_catches_one():
    import ast
    bad = ("def f(vs):\n    nav = vs.flight.nav\n    vs.flight.nav.set_mode(1)\n    g = vs.flight\n"
           "    vs.flight.guidance.status.leg\n    vs.flight.commands._stack.nav\n    self.flight._status\n"
           "    x.follower.mode\n")
    found = sorted(endpoint_reach_throughs(ast.parse(bad)))
    assert found == ["line 2: .flight.nav", "line 3: .flight.nav", "line 4: the flight stack aliased as ['g']",
                     "line 5: .flight.guidance", "line 6: .commands._stack", "line 7: .flight._status",
                     "line 8: .follower"], found
    good = ("def f(vs):\n    st = vs.flight.status()\n    st.nav.home\n    vs.flight.commands.set_mode(1)\n"
            "    vs.flight.commands.reset_jumps()\n    self.flight = flight\n    vs.flight.set_fence([], [])\n")
    assert endpoint_reach_throughs(ast.parse(good)) == []


def test_the_endpoint_has_no_class_over_350_lines_and_no_function_over_60():
    found = {path: bad for path, tree in _endpoint_trees() if (bad := oversized(tree))}
    assert found == {}
