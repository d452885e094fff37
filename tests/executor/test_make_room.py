"""Bystanders moved out of a selected object's way (`ExecutionParams.make_room`).

The scene: T3 (green tea bags onto the shelf) with the shelf top packed by every object but
the one to do (`faults.fill_target`), so that no spot of the goal's region is free. The
objects on the shelf that the goal does not select may be moved: put down outside hE's
region (a surface other than the goal's is tried first), one or two of them leave the tea
bag a spot. With `make_room=0` the robot moves only what the goal selects, and the tea bag
fails at place (as in test_faults.py).
"""

import dataclasses

import numpy as np
import pytest

from executor.execution.params import ExecutionParams
from executor.execution.pipeline import execute_task
from executor.execution.verdicts import SUCCESSES
from executor.motion.placement import satisfies_placement
from executor.world.diagram import build_world
from executor.world.layout import sample_layout
from executor.world.scenario import load_scenario
from tests.executor.goal_fixtures import ground_truth_goal_fixture


def _full_shelf(layout_seed: int):
    scenario = load_scenario(overrides="plant_config: {time_step: 0.005}\nfaults: {fill_target: true}")
    layout = sample_layout(scenario, np.random.default_rng(layout_seed), task="T3")
    world = build_world(scenario)
    # A ground-truth test fixture, not a taught goal: fitted from T3's true predicate.
    goal = ground_truth_goal_fixture(build_world(load_scenario(overrides="plant_config: {time_step: 0.005}")), "T3",
                                     seed=1)
    return world, goal, layout


@pytest.fixture(scope="module")
def full_shelf():
    return _full_shelf(2)


def _execute(full_shelf, params: ExecutionParams):
    world, goal, layout = full_shelf
    context = world.create_context()
    world.apply_layout(context, layout)
    return world, context, execute_task(world, context, goal, "T3", seed=3, params=params)


def test_the_tea_bag_at_the_image_border_is_done_after_making_room():
    world, goal, layout = _full_shelf(0)
    context = world.create_context()
    world.apply_layout(context, layout)
    report = execute_task(world, context, goal, "T3", seed=3, params=ExecutionParams())
    (result,) = report.objects
    assert result.stage == "done" and result.verdict_true in SUCCESSES, result


def test_a_bystander_moved_off_the_goals_region_leaves_the_object_a_spot(full_shelf):
    world, context, report = _execute(full_shelf, ExecutionParams())
    _, goal, layout = full_shelf
    (result,) = report.objects
    assert result.stage == "done" and result.verdict_true in SUCCESSES, result
    assert report.room.learned_region == 0  # nothing fit before anything moved
    assert 1 <= len(report.moved_aside) <= ExecutionParams().make_room
    shelf = world.shelf_pose(context)
    for aside in report.moved_aside:
        assert aside.for_id == result.id and aside.blocked == "place" and aside.stage == "done", aside
        # It was on the shelf, among the goal's region, and not in the task.
        assert layout.supports[aside.truth] == "shelf" and not aside.truth.startswith("teabag_green")
        # Put down outside hE's region, where it now lies.
        x, y, _ = aside.target
        assert not satisfies_placement(goal.expectations, [[x, y]], (shelf.x, shelf.y, shelf.yaw))[0]
        p = world.object_poses(context)[aside.truth].translation()
        assert np.hypot(p[0] - x, p[1] - y) < 0.02
    # Moved on purpose, they are not bystanders, and nothing else was disturbed.
    assert report.disturbed == ()
    assert report.bystanders == len(layout.poses) - 1 - len(report.moved_aside)
    document = report.to_json()
    assert [m["truth"] for m in document["moved_aside"]] == [m.truth for m in report.moved_aside]


def test_without_making_room_the_object_fails_at_place(full_shelf):
    _, _, report = _execute(full_shelf, dataclasses.replace(ExecutionParams(), make_room=0))
    (result,) = report.objects
    assert result.stage == "place" and "no free placement inside the goal's region" in result.reason
    assert report.moved_aside == ()


def test_make_room_is_validated():
    with pytest.raises(ValueError, match=r"make_room=-1 must be >= 0"):
        ExecutionParams(make_room=-1)


@pytest.fixture(scope="module")
def t1_seed_17():
    from executor.experiments.evaluation import scene_layout

    scenario = load_scenario()
    world = build_world(scenario, time_step=0.005)
    return scenario, world, ground_truth_goal_fixture(world, "T1"), scene_layout(scenario, "T1", 17)[0]


def _run_t1_seed_17(t1_seed_17, params: ExecutionParams):
    scenario, world, goal, layout = t1_seed_17
    context = world.create_context()
    world.apply_layout(context, layout)
    report = execute_task(world, context, goal, "T1", seed=17, params=params)
    books = [m for m in report.moved_aside if m.truth == "book_blue"]
    assert books and all(m.blocked == "place" for m in books), report.to_json()["moved_aside"]
    assert books[-1].stage == "done", books[-1]
    return report, books[-1], world.shelf_pose(context)


def test_a_bystander_on_the_goals_support_is_pushed_along_it_when_nothing_off_it_is_free(t1_seed_17):
    """T1 (markers onto the shelf) in the first layout of seed 17: a marker already on the
    shelf and the book in its middle leave no spot for the two markers still to do. With the
    numerical IK (its postures those its initial guesses lead to) no arm reaches a free spot
    for the book on the table outside hE's region: it is moved along the shelf instead, to a
    spot that leaves room for both markers, and the first is placed. The goal is the true
    predicate's, so that the scene tests making room, not what was learned."""
    scenario, _, goal, _ = t1_seed_17
    numerical = ExecutionParams(motion=dataclasses.replace(ExecutionParams().motion, ik="numerical"))
    report, aside, shelf = _run_t1_seed_17(t1_seed_17, numerical)
    # Still on the shelf top, now inside hE's region.
    x, y, z = aside.target
    assert abs(z - scenario.shelf_z()) < 1e-6
    assert satisfies_placement(goal.expectations, [[x, y]], (shelf.x, shelf.y, shelf.yaw))[0]
    done = {o.truth for o in report.objects if o.stage == "done"}
    assert "marker_blue" in done, report.to_json()["objects"]


def test_a_bystander_goes_to_another_surface_first_where_an_arm_reaches_one(t1_seed_17):
    """The same scene with the closed-form IK (every posture of a pose): the right arm
    reaches a free spot on the table for the book, a surface other than the goal's, which
    is tried first; both markers are then placed."""
    scenario, _, goal, _ = t1_seed_17
    report, aside, _ = _run_t1_seed_17(t1_seed_17, ExecutionParams())
    assert abs(aside.target[2] - scenario.table.top_z) < 1e-6, aside
    assert all(o.verdict_true in SUCCESSES for o in report.objects), report.to_json()["objects"]
