"""Test-suite hooks: tests marked `slow` run only when asked for with `-m slow`.

`make soak` runs `pytest -m slow tests/test_soak.py`; a plain `pytest -q` (as in CI)
skips them, even when their file is named on the command line.
"""

import pytest


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if "slow" in (config.getoption("-m") or ""):
        return
    skip = pytest.mark.skip(reason="slow: run with -m slow (make soak)")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)
