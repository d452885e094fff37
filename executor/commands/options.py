"""Options shared by the subcommands, so they are spelt and explained the same everywhere."""

import argparse
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from learning.learner import GoalLearner


def add_scenario(parser: argparse.ArgumentParser, default: str = "scenarios/default.scenario.yaml") -> None:
    parser.add_argument("--scenario", default=None, metavar="FILE", help=f"scenario YAML (default: {default})")


def add_choice_sets(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--choice-sets", action="store_true",
        help="size where the objects must start by the objects each teacher chose among, not by everything "
             "seen (GoalLearner(choice_sets=True); docs/learner.md)",
    )


def learner_of(args: argparse.Namespace) -> "GoalLearner | None":
    """The learner the options ask for, or None for the default."""
    from learning.learner import GoalLearner

    return GoalLearner(choice_sets=True) if getattr(args, "choice_sets", False) else None


def add_seed(parser: argparse.ArgumentParser, what: str = "every random choice") -> None:
    parser.add_argument("--seed", type=int, default=0, help=f"seed of {what} (default 0)")


def add_out(
    parser: argparse.ArgumentParser,
    *,
    required: bool = True,
    default: str | None = None,
    help_text: str = "folder to write the results into",
) -> None:
    """--out DIR and --overwrite (see `executor.commands.run_folder`)."""
    help_text += f" (default {default})" if default else ""
    help_text += "; a new or empty one, unless --overwrite"
    parser.add_argument("--out", required=required and default is None, default=default, metavar="DIR", help=help_text)
    add_overwrite(parser)


def add_overwrite(parser: argparse.ArgumentParser) -> None:
    """--overwrite, for a command that writes into an --out folder."""
    parser.add_argument(
        "--overwrite",
        action="store_true",
        help="write into --out even when it holds an earlier run's files (those of the same name are replaced); "
        "a folder a running command is writing into is refused all the same",
    )


def add_library(parser: argparse.ArgumentParser, *, help_text: str | None = None) -> None:
    parser.add_argument(
        "--library",
        default=None,
        metavar="FILE",
        help=help_text or "concept library JSON (created when it does not exist; default: none)",
    )


def add_task(parser: argparse.ArgumentParser, *, required: bool = True) -> None:
    parser.add_argument("--task", required=required, metavar="T", help="the task, e.g. T5 (see the scenario's tasks)")


def add_teachers(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--teachers", type=int, default=None, metavar="K", help="how many of the simulated teachers demonstrate (default: all)"
    )
    parser.add_argument(
        "--demos", type=int, default=None, metavar="N", help="demonstrations per teacher (default: the teachers file's, 8)"
    )
    parser.add_argument(
        "--teachers-file", default=None, metavar="FILE", help="teacher profiles YAML (default: scenarios/teachers.yaml)"
    )


def add_parallel(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--workers", type=int, default=1, metavar="N", help="spread the work over N local processes (default 1)"
    )
    parser.add_argument(
        "--ray",
        default=None,
        metavar="ADDRESS",
        help="run on an existing Ray cluster ('auto', 'ray://host:10001', or 'local' to start one here); "
        "needs pip install 'grounded-goals[cluster]'",
    )
