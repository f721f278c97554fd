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
