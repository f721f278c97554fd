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


@pytest.mark.parametrize("module, line, contract", [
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
])
def test_a_forbidden_import_breaks_its_contract(tmp_path, module, line, contract):
    for d in ("autopilot", "uqh_sitl", "groundstation"):
        shutil.copytree(ROOT / d, tmp_path / d, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    f = tmp_path / module
    f.write_text(f"{line}  # a deliberate violation\n" + f.read_text())
    r = lint(tmp_path)
    assert r.returncode != 0
    names = [c["name"] for c in tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]["contracts"]]
    (name,) = [n for n in names if contract in n]
    text = " ".join(r.stdout.split())          # the report may wrap long names
    assert f"{name} BROKEN" in text, r.stdout[-3000:]


# -- the size and state limits inside autopilot/navigation (issue 14) ------------------------------
NAV_DIR = ROOT / "autopilot" / "navigation"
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
