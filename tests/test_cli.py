"""The command-line tool: every command has --help with an example, and the shared options
mean the same everywhere."""

import pytest

from executor.cli import COMMANDS, build_parser, main

NAMES = [c.replace("_", "-") for c in COMMANDS]


def test_the_tool_lists_every_command(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["--help"])
    assert exit_info.value.code == 0
    text = capsys.readouterr().out
    for name in NAMES:
        assert name in text
    assert set(NAMES) == {"demo", "teach", "execute", "evaluate", "experiment", "render", "perception-report",
                          "replay", "concepts"}


@pytest.mark.parametrize("name", NAMES)
def test_every_command_has_help_with_an_example(name, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main([name, "--help"])
    assert exit_info.value.code == 0
    text = capsys.readouterr().out
    assert "example" in text and f"grounded {name}" in text


@pytest.mark.parametrize("name", ["demo", "teach", "execute", "evaluate", "render", "perception-report"])
def test_scenario_and_seed_are_shared(name):
    subparsers = next(a for a in build_parser()._actions if a.dest == "command")
    options = {o for action in subparsers.choices[name]._actions for o in action.option_strings}
    assert {"--scenario", "--seed", "--out"} <= options


def test_no_command_is_bad_usage(capsys):
    assert main([]) == 2


def test_version(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["--version"])
    assert exit_info.value.code == 0 and capsys.readouterr().out.startswith("grounded-goals ")
