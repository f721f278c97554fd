"""Test tiers (README "Tests"): every test is `fast` (in memory, the whole tier well under
30 s), `flight` (whole simulated flights in one process, seconds each) or `process`
(starts uqh-autopilot / uqh-sitl / clients on loopback). A module or test marks itself
`flight` or `process`; everything else is `fast`.

    python -m pytest -q -m fast -n 2   # the fast tier on both cores (pytest-xdist)
    python -m pytest -q                # everything (what CI runs, on one core)
"""
import os
import sys
from pathlib import Path

import pytest

# Bytecode, kept out of the source tree. With PYTHONDONTWRITEBYTECODE=1 (this machine and
# many CI images set it) every xdist worker would compile the project and rewrite the
# asserts of all 50 test modules again on every run: ~5 s of the fast tier's 30. The
# caches go to .pytest_cache/pycache instead (pytest's own folder, which git ignores),
# so the tree stays as clean as the setting asks. The processes the tests start keep
# the setting as it is.
if sys.dont_write_bytecode and not sys.pycache_prefix:
    sys.pycache_prefix = str(Path(__file__).resolve().parent.parent / ".pytest_cache" / "pycache")
    sys.dont_write_bytecode = False

TIERS = ("fast", "flight", "process")


def pytest_configure(config):
    # the fast tier alone draws a fifth of the property tests' examples (tests/tools/examples.py)
    if (config.getoption("markexpr", "") or "").strip() == "fast":
        os.environ["UQH_FAST_TIER"] = "1"
    config.addinivalue_line("markers", "fast: in-memory tests of the sans-IO objects (the fast tier)")
    config.addinivalue_line("markers", "flight: whole simulated flights in one process")
    config.addinivalue_line("markers", "process: starts processes and talks to them over loopback")


def pytest_collection_modifyitems(items):
    for item in items:
        if item.get_closest_marker("slow") and not item.get_closest_marker("process"):
            item.add_marker(pytest.mark.flight)     # many whole flights: the flight tier
        if not any(item.get_closest_marker(t) for t in ("flight", "process")):
            item.add_marker(pytest.mark.fast)
