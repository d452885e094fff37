"""`grounded execute` and `grounded evaluate`: options, help and bad input (exit code 2).

The commands' real work is tested end to end in test_execution.py (the library they call);
here only what the commands add, which needs no simulation.
"""

import numpy as np
import pytest

from executor.cli import build_parser, main
from executor.commands.execute import execution_params
from executor.execution.params import ExecutionParams
from learning.goal import CRITERION, EXPECTATION, GoalTerm, TaskGoal
from learning.model import PerceptModel


@pytest.fixture
def t1_goal_file(tmp_path):
    rng = np.random.default_rng(0)
    model = PerceptModel(sigma_floor=1e-3).fit(rng.normal(size=(10, 2)))
    goal = TaskGoal("T1", (GoalTerm("location", CRITERION, model),), (GoalTerm("location", EXPECTATION, model),))
    return goal.save(tmp_path / "goal_T1.json")


@pytest.mark.parametrize("command", ["execute", "evaluate"])
def test_help_has_an_example_and_the_shared_options(command, capsys):
    with pytest.raises(SystemExit):
        main([command, "--help"])
    text = capsys.readouterr().out
    assert "example" in text and f"grounded {command} --task" in text
    for option in ("--task", "--goal", "--library", "--seed", "--out", "--scenario", "--time-step"):
        assert option in text


def test_defaults(tmp_path):
    args = build_parser().parse_args(["execute", "--task", "T1", "--out", str(tmp_path)])
    assert args.scenario is None and args.seed == 0 and args.goal is None and args.time_step == 0.005
    args = build_parser().parse_args(["evaluate", "--task", "T1", "--out", str(tmp_path)])
    assert args.scenes == 20
    # Objects the goal does not select may be moved out of the way, unless --leave-others.
    assert execution_params(args).make_room == ExecutionParams().make_room > 0
    args = build_parser().parse_args(["execute", "--task", "T1", "--leave-others", "--out", str(tmp_path)])
    assert execution_params(args).make_room == 0


def test_bad_input_exits_with_2_and_says_why(tmp_path, t1_goal_file, capsys):
    assert main(["execute", "--task", "T9", "--goal", str(t1_goal_file), "--out", str(tmp_path)]) == 2
    assert "unknown task 'T9'" in capsys.readouterr().err
    assert main(["execute", "--task", "T2", "--goal", str(t1_goal_file), "--out", str(tmp_path)]) == 2
    assert "is a goal of 'T1', not of --task T2" in capsys.readouterr().err
    assert main(["execute", "--task", "T1", "--goal", str(tmp_path / "none.json"), "--out", str(tmp_path)]) == 2
    capsys.readouterr()
    assert main(["evaluate", "--task", "T1", "--scenes", "0", "--goal", str(t1_goal_file), "--out", str(tmp_path)]) == 2
    assert "--scenes 0 must be at least 1" in capsys.readouterr().err
    assert main(["execute", "--task", "T1", "--time-step", "0.5", "--goal", str(t1_goal_file),
                 "--out", str(tmp_path)]) == 2
    assert "--time-step 0.5" in capsys.readouterr().err
    assert not any(tmp_path.glob("*.html"))


def test_a_layout_the_scenario_cannot_draw_is_bad_input(tmp_path, t1_goal_file, capsys):
    from executor.world.scenario import SCENARIOS_DIR

    full = tmp_path / "full.scenario.yaml"
    full.write_text(f"base: {SCENARIOS_DIR / 'test_small.scenario.yaml'}\nname: full\nfaults:\n  fill_target: true\n")
    goal = t1_goal_file.with_name("goal_T2.json")
    goal.write_text(t1_goal_file.read_text().replace('"task": "T1"', '"task": "T2"'))
    assert main(["execute", "--task", "T2", "--scenario", str(full), "--goal", str(goal), "--no-replay",
                 "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert f"grounded execute: error: {full}: " in err and "fill" in err
    assert not (tmp_path / "out").exists()
    # The same for evaluate, where a LayoutError (a RuntimeError) used to meet the clause for
    # Ray's first and leave as a traceback.
    assert main(["evaluate", "--task", "T2", "--scenario", str(full), "--goal", str(goal), "--scenes", "1",
                 "--out", str(tmp_path / "eval")]) == 2
    err = capsys.readouterr().err
    assert f"grounded evaluate: error: {full}: " in err and "fill" in err
    assert not (tmp_path / "eval" / "evaluation.json").exists()
