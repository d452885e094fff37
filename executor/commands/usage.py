"""What every `grounded` command tells its caller: the exit codes, and bad usage or input."""

import contextlib
from collections.abc import Iterator
from typing import Any

EXIT_OK = 0
EXIT_PARTIAL = 1
EXIT_BAD_INPUT = 2


class UserError(Exception):
    """Bad usage or bad input: printed as one clear message, exit code 2."""


@contextlib.contextmanager
def scenario_errors(scenario: Any) -> Iterator[None]:
    """What a scenario's own rules make impossible is the user's to fix: a layout they cannot
    draw, a task none of whose recordings could be kept. A `UserError` that names the file."""
    from executor.world.layout import LayoutError
    from learning.learner import NoUsableDemonstrationsError

    try:
        yield
    except (LayoutError, NoUsableDemonstrationsError) as err:
        raise UserError(f"{scenario.source_path or scenario.name}: {err}") from None
