"""What every `grounded` command tells its caller: the exit codes, and bad usage or input."""

EXIT_OK = 0
EXIT_PARTIAL = 1
EXIT_BAD_INPUT = 2


class UserError(Exception):
    """Bad usage or bad input: printed as one clear message, exit code 2."""
