"""Scenes spread over processes or a Ray cluster give the same evaluation as one process."""

import pytest

from executor.experiments.evaluation import evaluate_task, without_timing
from executor.world.diagram import build_world
from executor.world.scenario import SCENARIOS_DIR, load_scenario
from tests.executor.goal_fixtures import ground_truth_goal_fixture

SMALL = SCENARIOS_DIR / "test_small.scenario.yaml"


@pytest.fixture(scope="module")
def sweep():
    scenario = load_scenario(SMALL)
    # A ground-truth test fixture, not a taught goal: fitted from T2's true predicate.
    goal = ground_truth_goal_fixture(build_world(scenario), "T2", seed=1)
    return scenario, goal


def _evaluate(sweep, **where) -> dict:
    scenario, goal = sweep
    return evaluate_task(scenario, goal, "T2", scenes=2, seed=3, **where).to_json()


def test_workers_and_ray_give_the_same_evaluation(sweep):
    one = _evaluate(sweep)
    assert one["true_work"] >= 1 and one["pick_and_places"] >= 1
    two = _evaluate(sweep, workers=2)
    assert without_timing(two) == without_timing(one)
    on_ray = _evaluate(sweep, ray_address="local")
    assert without_timing(on_ray) == without_timing(one)
    # Only the wall-clock figures were left out of the comparison.
    assert one["reports"][0]["timing"]["simulated_s"] == two["reports"][0]["timing"]["simulated_s"]
