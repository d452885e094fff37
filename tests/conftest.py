"""Test-suite hooks.

- Tests marked `slow` run only when asked for with `-m slow`: `make soak` runs
  `pytest -m slow tests/test_soak.py`; a plain `pytest -q` (as in CI) skips them, even when
  their file is named on the command line.
- Hypothesis draws the same examples on every run (profile "repeatable"), so that a run of
  the suite passes or fails the same way on every machine. To search new examples, run with
  `HYPOTHESIS_PROFILE=explore` (random draws, more of them).
"""

import os

import pytest
from hypothesis import settings

settings.register_profile("repeatable", derandomize=True)
settings.register_profile("explore", derandomize=False, max_examples=200)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "repeatable"))


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if "slow" in (config.getoption("-m") or ""):
        return
    skip = pytest.mark.skip(reason="slow: run with -m slow (make soak)")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)
