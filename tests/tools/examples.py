"""How many random examples a property test draws: all of them in the whole suite (what
CI runs), a fifth in the fast tier alone (`python -m pytest -m fast`, the developer's
quick loop; README "Tests"). conftest.py sets UQH_FAST_TIER=1 when only the fast tier is
selected, before the test modules are imported."""
import os


def n_examples(n: int, fast: int | None = None) -> int:
    """n, or in the fast tier alone `fast` (default n // 5, at least 10)."""
    if os.environ.get("UQH_FAST_TIER") != "1":
        return n
    return fast if fast is not None else max(10, n // 5)
