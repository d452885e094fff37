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
def layouts_of(scenario: Any) -> Iterator[None]:
    """A layout the scenario's rules cannot draw is the user's to fix: a `UserError` that
    names the scenario file."""
    from executor.world.layout import LayoutError

    try:
        yield
    except LayoutError as err:
        raise UserError(f"{scenario.source_path or scenario.name}: {err}") from None
