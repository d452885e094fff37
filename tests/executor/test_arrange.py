"""Placements arranged for the arms that carry the objects still to do (`executor.execution.arrange`).

The scene of seed 15 for T1 (markers on the shelf): the shelf turned 20 degrees, a red tea
bag in its middle and the green marker already lying across its right part, and two markers
to do, the red one that only the right hand takes and the blue one that only the left hand
takes. Put down on its own, at the
first free spot the right hand reaches, the red marker takes the left part of the shelf;
the left hand holding the blue one then meets the torso wherever it could still go, and
the blue marker is done only by handing it over to the right hand on the way (a relay; with
the numerical IK, which found fewer of the arms' postures, it was not done at all). Arranged
for both, the red marker goes to the right part and the blue one fits on the left, each
carried by its own hand alone.
"""

import dataclasses

import pytest

from executor.execution.params import ExecutionParams
from executor.execution.pipeline import execute_task
from executor.execution.verdicts import SUCCESSES
from executor.experiments.evaluation import scene_layout
from executor.world.diagram import build_world
from executor.world.scenario import load_scenario
from tests.executor.goal_fixtures import ground_truth_goal_fixture

SEED = 15


@pytest.fixture(scope="module")
def scene():
    scenario = load_scenario(overrides="plant_config: {time_step: 0.005}")
    world = build_world(scenario)
    # A ground-truth test fixture, not a taught goal: fitted from T1's true predicate.
    goal = ground_truth_goal_fixture(world, "T1", seed=1)
    layout, _ = scene_layout(scenario, "T1", SEED)
    return world, goal, layout


def _execute(scene, params: ExecutionParams):
    world, goal, layout = scene
    context = world.create_context()
    world.apply_layout(context, layout)
    return execute_task(world, context, goal, "T1", seed=SEED, params=params)


def test_arranged_the_first_marker_leaves_the_second_a_spot_its_arm_reaches(scene):
    report = _execute(scene, ExecutionParams())
    assert [(o.truth, o.arm) for o in report.objects] == [("marker_red", "right"), ("marker_blue", "left")]
    assert all(o.verdict_true in SUCCESSES and o.relays == 0 for o in report.objects), report.objects
    red, blue = (o.target for o in report.objects)
    assert red[1] < 0 < blue[1]  # each on its own hand's side


def test_placed_on_its_own_the_first_marker_takes_the_part_the_second_needs(scene):
    # Nor is anything moved out of the way (make_room=0): with that, the blue marker is done anyway.
    params = ExecutionParams(make_room=0)
    alone = dataclasses.replace(params, placement=dataclasses.replace(params.placement, arrange_objects=1))
    red, blue = _execute(scene, alone).objects
    assert red.verdict_true in SUCCESSES and red.target[1] > 0
    # The left hand cannot put it down: it is relayed to the right one, or not done.
    assert blue.relays >= 1 or blue.stage == "place", blue
    assert blue.arm == "right" or blue.verdict_true not in SUCCESSES, blue
