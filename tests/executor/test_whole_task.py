"""The whole task as the measure: every object the true task wants moved counts, selected by
the learned goal or not; what it did not want moved counts against it; a scene is its
seed's first layout, as the scenario draws it.

The end-to-end cases run a taught goal, not a ground-truth fixture: T2's goal (green tea
bags to the right), taught by two simulated teachers, is executed on T4's scenes (tea bags
of any colour to the right). Its criteria reject the red and the blue tea bags that T4
wants moved: the evaluation must count them as missed, by hue, and the completion of the
whole task must drop accordingly. On T5's scenes (objects from the shelf to the left) with
both green tea bags on the shelf, it selects nothing at all, though T5 has work to do.
"""

import dataclasses
import json

import numpy as np
import pytest

from executor.cli import main
from executor.execution.results import ExecutionReport, ExecutionTiming, ObjectResult, task_figures
from executor.experiments.evaluation import EvaluationReport, evaluate_task, scene_layout
from executor.teaching.teaching import teach_task
from executor.world.scenario import load_scenario
from executor.world.tasks import in_task, satisfies



def _object(name: str, *, selected: bool, wanted: bool | None, verdict: str, moved: bool,
            stage: str = "done") -> ObjectResult:
    return ObjectResult(id=name, truth=name, stage=stage, reason="", attempts=int(moved), relays=0,
                        verdict_learned=verdict, verdict_true=verdict, margin=None, signed_distance_m=None,
                        selected=selected, wanted=wanted)


def _report(seed: int, objects: tuple[ObjectResult, ...]) -> ExecutionReport:
    return ExecutionReport(task="T4", seed=seed, time_step=0.005, objects=objects, skipped=(), disturbed=(),
                           bystanders=3, issues=(), timing=ExecutionTiming(1.0, 10.0, 5.0, 8.0))


def test_the_figures_count_the_whole_task_by_hand():
    objects = (
        _object("a", selected=True, wanted=True, verdict="clearly", moved=True),     # done
        _object("b", selected=True, wanted=True, verdict="almost", moved=True, stage="verify"),
        _object("c", selected=False, wanted=True, verdict="failed", moved=False, stage="not_selected"),
        _object("d", selected=False, wanted=True, verdict="failed", moved=False, stage="not_selected"),
        _object("e", selected=True, wanted=False, verdict="clearly", moved=True),    # a wrong move
        _object("f", selected=True, wanted=False, verdict="failed", moved=False, stage="ik"),  # not moved
    )
    f = task_figures(objects)
    # 4 wanted, 1 of them ends in the target; 2 not selected; 4 selected, 2 end in the
    # target; 3 moved as work, 1 of them not wanted.
    assert f == {"true_work": 4, "completed_true": 1, "completion_true": 0.25, "missed": 2, "selected": 4,
                 "success_rate_selected": 0.5, "moved_as_work": 3, "wrong_moves": 1, "wrong_move_rate": 0.3333}
    report = _report(0, objects)
    assert not report.succeeded and report.to_json()["completion_true"] == 0.25


def test_a_missed_object_or_a_wrong_move_is_no_success_and_no_work_is_none():
    done = _object("a", selected=True, wanted=True, verdict="clearly", moved=True)
    assert _report(0, (done,)).succeeded
    missed = _object("b", selected=False, wanted=True, verdict="failed", moved=False, stage="not_selected")
    assert not _report(0, (done, missed)).succeeded
    wrong = _object("c", selected=True, wanted=False, verdict="clearly", moved=True)
    assert not _report(0, (done, wrong)).succeeded
    # A scene with nothing to do has nothing to fail; an evaluation of such scenes only
    # measured nothing, and says so: no completion, not a success.
    empty = EvaluationReport("T4", 0, 0.005, (_report(0, ()), _report(1, ())))
    document = empty.to_json()
    assert document["true_work"] == 0 and document["completion_true"] is None and not empty.succeeded
    assert document["succeeded"] is False


@pytest.fixture(scope="module")
def scenario():
    return load_scenario()


@pytest.fixture(scope="module")
def t2_goal(scenario):
    """T2's goal taught by two teachers, three demonstrations each."""
    return teach_task("T2", scenario=scenario, seed=0, teacher_names=["ann", "ben"], per_teacher=3).goal


def _work(scenario, task: str, seed: int) -> set[str]:
    """Ground truth: what the first layout of `seed` wants moved for `task`."""
    spec = scenario.task(task)
    layout, _ = scene_layout(scenario, task, seed)
    return {t.name for t in layout.truths(scenario)
            if in_task(t, spec, scenario, layout.shelf) and not satisfies(t, spec, scenario, layout.shelf)}


def _first_seed(scenario, task: str, wanted) -> int:
    for seed in range(200):
        if wanted(_work(scenario, task, seed)):
            return seed
    raise AssertionError(f"no such {task} layout in 200 seeds: the scenario's layouts have changed")


def test_an_evaluation_counts_the_objects_a_taught_goal_misses(scenario, t2_goal):
    # A T4 scene whose work is one green tea bag, the red one and the blue one.
    seed = _first_seed(scenario, "T4", lambda w: w == {"teabag_green_1", "teabag_red", "teabag_blue"})
    evaluation = evaluate_task(scenario, t2_goal, "T4", scenes=1, seed=seed)
    document = evaluation.to_json()
    objects = {o["truth"]: o for o in document["reports"][0]["objects"]}
    # The goal selects the green one and leaves the others, each rejected by its hue.
    assert objects["teabag_green_1"]["selected"] and objects["teabag_green_1"]["wanted"]
    for name in ("teabag_red", "teabag_blue"):
        missed = objects[name]
        assert (missed["selected"], missed["wanted"], missed["stage"]) == (False, True, "not_selected"), missed
        assert "hue" in missed["rejected_by"] and "hC fails on hue" in missed["reason"]
        # It stayed where it was: never moved as work, and not listed among the skipped.
        assert missed["moved"] is False and missed["verdict_true"] == "failed"
        assert name not in {s["truth"] for s in document["reports"][0]["skipped"]}
    assert document["true_work"] == 3 and document["missed"] == 2 and sum(document["missed_by"].values()) == 2
    assert all(key.startswith("hC: ") and "hue" in key for key in document["missed_by"])
    # The whole task is at most a third done, whatever became of the green one; what the
    # robot did with what it chose is measured apart.
    green_done = objects["teabag_green_1"]["verdict_true"] in ("clearly", "barely")
    assert document["completion_true"] == (0.3333 if green_done else 0.0)
    assert document["success_rate_selected"] == (1.0 if green_done else 0.0)
    assert document["wrong_moves"] == 0 and not evaluation.succeeded


def test_an_empty_selection_with_true_work_is_not_a_success(scenario, t2_goal, tmp_path, capsys):
    # A T5 scene with both green tea bags on the shelf: T2's goal selects nothing in it.
    seed = _first_seed(scenario, "T5", lambda w: {"teabag_green_1", "teabag_green_2"} <= w)
    goal_file = tmp_path / "goal_T5.json"
    dataclasses.replace(t2_goal, task="T5").save(goal_file)
    out = tmp_path / "run"
    code = main(["execute", "--task", "T5", "--goal", str(goal_file), "--seed", str(seed), "--no-replay",
                 "--out", str(out)])
    printed = capsys.readouterr().out
    report = json.loads((out / "report.json").read_text())
    assert code == 1, printed
    assert report["selected"] == 0 and report["true_work"] == len(_work(scenario, "T5", seed))
    assert report["completion_true"] == 0.0 and report["missed"] == report["true_work"] and not report["succeeded"]
    assert "teabag_green_1" in printed and "missed" in printed and "completion_true 0.00" in printed


def test_the_scene_of_a_seed_is_its_first_layout_unless_scenes_with_room(scenario):
    from executor.world.layout import sample_layout

    for seed in (0, 7):
        layout, redrawn = scene_layout(scenario, "T1", seed)
        first = sample_layout(scenario, np.random.default_rng(seed), task="T1")
        assert redrawn == 0 and layout.to_json() == first.to_json()
