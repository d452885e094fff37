"""The `grounded` command: one tool for teaching, executing and evaluating goals.

Every command takes the same options where they apply (`--scenario`, `--seed`, `--out`,
`--library`) and exits with 0 when done, 1 when the task was carried out but not every
object succeeded, and 2 on bad usage or bad input (the message names the problem and
the fix).
"""

import argparse
import importlib
import sys
from collections.abc import Sequence

from executor import __version__
from executor.commands.usage import EXIT_BAD_INPUT, EXIT_OK, UserError

# Each command lives in executor/commands/<module>.py with `register(subparsers)`; the
# module is imported only to build the parser, heavy imports happen inside `run`.
COMMANDS = ("demo", "teach", "execute", "evaluate", "experiment", "render", "perception_report", "replay", "concepts")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="grounded",
        description=(
            "Teach a robot the goals of tabletop pick-and-place tasks from a few demonstrations, "
            "ground what it learned into reusable concepts, and execute a learned goal with a "
            "simulated humanoid in Drake."
        ),
        epilog="Run 'grounded COMMAND --help' for a command's options and an example.",
    )
    parser.add_argument("--version", action="version", version=f"grounded-goals {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(f"executor.commands.{name}").register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return EXIT_BAD_INPUT
    from executor.commands.run_folder import release_claims
    from perception.files import DataFormatError

    code: int | None = None
    try:
        code = int(args.run(args) or EXIT_OK)
    except (UserError, DataFormatError) as err:
        print(f"grounded {args.command}: error: {err}", file=sys.stderr)
        code = EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"grounded {args.command}: interrupted", file=sys.stderr)
        code = 130
    except BrokenPipeError:
        # The reader went away (e.g. `| head`): stop quietly, as command-line tools do.
        sys.stderr.close()
        code = EXIT_OK
    finally:
        # The --out folder's record says how the run ended (None: an unexpected error).
        release_claims(code)
    return code


if __name__ == "__main__":
    sys.exit(main())
