"""Held-out scores that count what perception missed, and a small generalisation run."""

import dataclasses
import json
import types

import numpy as np
import pytest

from executor.commands.experiment import generalisation_table
from executor.experiments.experiment import HeldoutObjects, heldout_score, observe_heldout, score_heldout
from executor.experiments.generalisation import GeneralisationConfig, run_generalisation
from executor.teaching.teachers import TeacherSet, load_teachers
from executor.world.layout import LayoutError
from executor.world.scenario import SCENARIOS_DIR, load_scenario
from learning.goal import CRITERION, EXPECTATION, GoalTerm, TaskGoal
from learning.model import PerceptModel


def _goal() -> TaskGoal:
    # hC: width within 1 cm of 0.05 m; hE: x within 5 cm of 0.5 m (boxes of tau = 0.01 / 0.05).
    width = PerceptModel(sigma_floor=0.004).fit([[0.05]])
    x = PerceptModel(sigma_floor=0.02).fit([[0.5]])
    return TaskGoal("T", (GoalTerm("width", CRITERION, width),), (GoalTerm("x", EXPECTATION, x),))


def _objects(unseen_work: int, unseen_done: int) -> HeldoutObjects:
    # Four objects seen: work (selected), work (missed: too wide), done (held), neither.
    values = {"width": np.array([[0.05], [0.08], [0.05], [0.08]]), "x": np.array([[0.1], [0.1], [0.5], [0.1]])}
    work = np.array([True, True, False, False])
    done = np.array([False, False, True, False])
    unseen = unseen_work + unseen_done + 1  # and one unseen object that is neither
    return HeldoutObjects(values, work, done, unseen_work, unseen_done, unseen, scenes=1, objects=4 + unseen)


def test_objects_perception_missed_count_against_recall_hand_computed():
    seen_only = score_heldout(_objects(0, 0), _goal())
    assert (seen_only["criteria_precision"], seen_only["criteria_recall"]) == (1.0, 0.5)
    assert (seen_only["goal_precision"], seen_only["goal_recall"]) == (1.0, 1.0)
    missed = score_heldout(_objects(unseen_work=2, unseen_done=1), _goal())
    # Two unseen objects were work, one was done: no goal selects or holds them.
    assert missed["counts"]["criteria"] == {"tp": 1, "fp": 0, "fn": 3}
    assert missed["counts"]["goal"] == {"tp": 1, "fp": 0, "fn": 1}
    assert (missed["criteria_recall"], missed["goal_recall"]) == (0.25, 0.5)
    assert missed["unseen"] == 4
    # Decided right: the selected work, the held done, the one neither; and the unseen
    # object that is neither work nor done. Of 8.
    assert missed["accuracy"] == pytest.approx(4 / 8)
    assert heldout_score(missed) == pytest.approx(np.mean([1.0, 0.25, 1.0, 0.5]))


def test_a_precision_with_nothing_predicted_counts_zero():
    figures = {"criteria_precision": None, "criteria_recall": 0.0, "goal_precision": 1.0, "goal_recall": None}
    assert heldout_score(figures) == pytest.approx(np.mean([0.0, 0.0, 1.0]))


def test_heldout_objects_round_trip():
    objects = _objects(1, 1)
    again = HeldoutObjects.from_json(json.loads(json.dumps(objects.to_json())))
    assert again.to_json() == objects.to_json()


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("generalisation")
    scenario = load_scenario(SCENARIOS_DIR / "test_small.scenario.yaml")
    default = load_teachers()
    unusual = load_teachers(SCENARIOS_DIR / "unusual_teachers.yaml")
    sets = {
        "default": TeacherSet(demonstrations_per_task=3, satisfied_share=default.satisfied_share,
                              teachers=default.teachers[:2]),
        "unusual_teachers": TeacherSet(demonstrations_per_task=3, satisfied_share=unusual.satisfied_share,
                                       teachers=unusual.teachers),
    }
    config = GeneralisationConfig(seed=0, orderings=2, heldout_scenes=2, n_values=(1, 2))
    document = run_generalisation(scenario, out, teacher_sets=sets, tasks=["T3"], config=config,
                                  cache_dir=out / "cache")
    return out, document


def test_a_small_generalisation_run_writes_its_table_and_figure(small_run):
    out, document = small_run
    on_disk = json.loads((out / "generalisation.json").read_text())
    assert on_disk == json.loads(json.dumps(document))
    assert list(document["tasks"]) == ["T3"] and list(document["tasks"]["T3"]) == ["default", "unusual_teachers"]
    for row in document["tasks"]["T3"].values():
        k = row["demonstrations"]
        assert 1 <= k <= 6 and row["dropped"] == 6 - k
        assert row["n"] == sorted({1, 2, k}) and row["n"][-1] == k
        for mode in ("grounded", "continuous"):
            assert len(row[mode]) == len(row["n"]) and all(0.0 <= v <= 1.0 for v in row[mode])
            assert set(row["figures"][mode]) == {"criteria_precision", "criteria_recall", "goal_precision",
                                                 "goal_recall", "accuracy"}
            # Two orderings below n = all give a standard error; all demonstrations, one fit.
            assert len(row["sem"][mode]) == len(row["n"]) and row["sem"][mode][-1] == 0.0
            assert all(v >= 0.0 for v in row["sem"][mode])
    assert document["protocol"]["sources"] == {"T3": ["T1", "T2"]}
    assert document["protocol"]["choice_sets"] is False
    assert document["heldout"]["T3"]["objects"] == 2 * 5
    png = (out / "generalisation.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000


def test_grounded_learns_t3_from_one_demonstration_better_than_continuous(small_run):
    _, document = small_run
    row = document["tasks"]["T3"]["default"]
    # With "green", "tea bag" and "on the shelf" grounded, one demonstration does.
    assert row["grounded"][0] > row["continuous"][0] + 0.3


def test_choice_sets_is_an_option_of_the_experiments_learner(tmp_path):
    from executor.cli import build_parser
    from executor.commands.options import learner_of

    for command in ("generalisation", "questions"):
        plain = build_parser().parse_args(["experiment", command, "--out", str(tmp_path)])
        assert learner_of(plain) is None
        chosen = build_parser().parse_args(["experiment", command, "--out", str(tmp_path), "--choice-sets"])
        assert learner_of(chosen).choice_sets is True


def test_the_command_names_an_unknown_task(tmp_path, capsys):
    from executor.cli import main

    assert main(["experiment", "generalisation", "--out", str(tmp_path), "--tasks", "T6,T99"]) == 2
    err = capsys.readouterr().err
    assert "--tasks T6,T99: unknown tasks ['T99']" in err and "T11" in err
    # The paper's experiment has no --tasks: a usage error (exit code 2).
    with pytest.raises(SystemExit) as exited:
        main(["experiment", "paper", "--out", str(tmp_path), "--tasks", "T6"])
    assert exited.value.code == 2 and "unrecognized arguments: --tasks" in capsys.readouterr().err


def test_a_task_whose_heldout_scenes_cannot_be_drawn_is_an_error_not_a_score_of_zero():
    scenario = load_scenario(SCENARIOS_DIR / "test_small.scenario.yaml")
    # 1 m between any two objects: no layout of the table can be drawn.
    crowded = dataclasses.replace(scenario, layout=dataclasses.replace(
        scenario.layout, object_clearance=1.0, attempts_per_object=2, restarts=1))
    # The layout is drawn before the world is touched: a recorder that holds the scenario alone.
    recorder = types.SimpleNamespace(world=types.SimpleNamespace(scenario=crowded))
    with pytest.raises(LayoutError, match=r"none of task T3's 2 held-out scenes could be drawn .*Place fewer objects"):
        observe_heldout(recorder, "T3", scenes=2, seed=0)


def test_the_table_says_why_a_task_has_no_usable_demonstration():
    empty = {"n": [], "grounded": [], "continuous": [], "demonstrations": 0, "dropped": 8,
             "dropped_reasons": {"the layout could not be drawn: no layout of 13 objects found": 6,
                                 "ann found no free spot for book_red in shelf_top": 2}}
    table = generalisation_table({"tasks": {"H4": {"default": empty}}})
    assert ("| H4 | default | grounded | no usable demonstration (most often: the layout could not be drawn: "
            "no layout of 13 objects found) | 0 / 8 |") in table


def test_a_scenario_whose_source_tasks_cannot_be_demonstrated_is_a_clear_error(tmp_path, capsys):
    from executor.cli import main

    crowded = tmp_path / "crowded.scenario.yaml"
    crowded.write_text(f"base: {SCENARIOS_DIR / 'test_small.scenario.yaml'}\n"
                       "layout: {object_clearance: 0.19, attempts_per_object: 2, restarts: 1}\n")
    code = main(["experiment", "generalisation", "--scenario", str(crowded), "--tasks", "T3", "--orderings", "1",
                 "--heldout-scenes", "1", "--demos", "2", "--no-cache", "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2
    assert "task 'T1': no demonstration to learn from: all 10 recordings were dropped" in err
    assert "the layout could not be drawn" in err and "fewer objects in the scenario" in err


def test_the_ideal_observer_learns_from_the_same_demonstrations_and_orderings(small_run):
    from executor.experiments.ideal import ideal_table, run_ideal

    out, generalisation = small_run
    scenario = load_scenario(SCENARIOS_DIR / "test_small.scenario.yaml")
    default = load_teachers()
    sets = {"default": TeacherSet(demonstrations_per_task=3, satisfied_share=default.satisfied_share,
                                  teachers=default.teachers[:2])}
    config = GeneralisationConfig(seed=0, orderings=2, heldout_scenes=2, n_values=(1, 2))
    document = run_ideal(scenario, out / "ideal", teacher_sets=sets, tasks=["T3"], config=config,
                         bonuses=(0.0, 2.0), cache_dir=out / "cache")
    assert json.loads((out / "ideal" / "ideal.json").read_text()) == json.loads(json.dumps(document))
    row, learned = document["tasks"]["T3"]["default"], generalisation["tasks"]["T3"]["default"]
    # The recordings the learner was measured on (cached), and so the same n.
    assert row["n"] == learned["n"] and row["demonstrations"] == learned["demonstrations"]
    assert row["in_family"] is True
    for likelihood in ("size", "choice"):
        assert set(row[likelihood]) == {"0", "2"}
        for cells in row[likelihood].values():
            assert len(cells["score"]) == len(row["n"]) and all(0.0 <= v <= 1.0 for v in cells["score"])
            # Its hE is the truth: the score is at least the goal's half.
            assert all(v >= 0.5 for v in cells["score"])
    table = ideal_table(document, 2)
    assert "| T3 | default | yes |" in table and "size, 0 | size, 2 | choice, 0 | choice, 2" in table


def test_the_ideal_command_names_a_bad_prior(tmp_path, capsys):
    from executor.cli import main

    assert main(["experiment", "ideal", "--out", str(tmp_path), "--any-bonus", "0,lots"]) == 2
    assert "--any-bonus 0,lots: expected numbers of nats separated by commas" in capsys.readouterr().err
    assert main(["experiment", "ideal", "--out", str(tmp_path), "--tasks", "T99"]) == 2
    assert "unknown tasks ['T99']" in capsys.readouterr().err
