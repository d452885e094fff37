"""The true region's spots for putting the work down in thought (`executor.execution.room`), how an
evaluation sums the room, and the ground-truth check that sets aside layouts without room
before they are executed; the count itself is checked end to end in test_execution.py (an
open table: all fit) and test_faults.py (a full region: none fit)."""

import dataclasses

import numpy as np
import pytest

from executor.execution.params import ExecutionParams
from executor.execution.results import ExecutionReport, ExecutionTiming, MovedAside, ObjectResult
from executor.execution.room import Room, scene_room, true_region_candidates
from executor.experiments import evaluation
from executor.experiments.evaluation import EvaluationReport, scene_layout
from executor.motion.placement_rules import PlacementRules
from executor.world.layout import LayoutError, sample_layout
from executor.world.scenario import load_scenario
from executor.world.tasks import Region, polygon_signed_distance, rectangle


def test_true_region_spots_are_deep_enough_and_deepest_first():
    # A 20 x 12 cm rectangle with a 4 x 4 cm hole 5 cm right of its centre.
    hole = rectangle([0.05, 0.0], [0.04, 0.04])
    area = Region("r", (rectangle([0.0, 0.0], [0.20, 0.12]),), (hole,))
    spots = true_region_candidates(area, depth=0.02, step=0.005)
    points = np.array([s.p_W for s in spots])
    depth = np.asarray(area.signed_distance(points))
    assert np.all(depth >= 0.02 - 1e-12)
    assert np.all(np.diff([s.activation for s in spots]) <= 0)
    assert np.allclose([s.activation for s in spots], depth)
    # Nothing within 2 cm of the hole (so none in the 3 cm gap right of it, at its height);
    # the deepest spots are left of it, 6 cm from the long sides and at least that from it.
    assert np.all(-polygon_signed_distance(hole, points) >= 0.02 - 1e-12)
    assert not np.any((points[:, 0] > 0.07) & (np.abs(points[:, 1]) < 0.02))
    assert abs(spots[0].activation - 0.06) < 1e-9 and -0.045 < spots[0].p_W[0] < -0.025
    # 2 cm inside: 16 x 8 cm; 2 cm off the hole takes about 56 cm2 of it (the hole grown by
    # 2 cm, round-cornered, clipped at the band's end): about 72 cm2, 4 spots a cm2.
    assert abs(len(spots) - 72 * 4) < 0.1 * 72 * 4, len(spots)


def test_room_reads_as_json():
    assert Room(objects=3, learned_region=2, true_region=3).to_json() == {
        "objects": 3, "learned_region": 2, "true_region": 3}


def _result(name: str, verdict: str) -> ObjectResult:
    stage = "done" if verdict == "clearly" else "place"
    return ObjectResult(id=name, truth=name, stage=stage, reason="", attempts=1, relays=0, verdict_learned=verdict,
                        verdict_true=verdict, margin=None, signed_distance_m=None)


def _scene(seed: int, verdicts: list[str], room: Room | None) -> ExecutionReport:
    objects = tuple(_result(f"o{seed}{k}", v) for k, v in enumerate(verdicts))
    return ExecutionReport(task="T1", seed=seed, time_step=0.005, objects=objects, skipped=(), disturbed=(),
                           bystanders=5, issues=(), timing=ExecutionTiming(1.0, 10.0, 5.0, 8.0), room=room)


def test_an_evaluation_sums_the_room():
    evaluation = EvaluationReport("T1", 0, 0.005, (
        _scene(0, ["clearly", "failed"], Room(objects=2, learned_region=2, true_region=2)),
        _scene(1, ["failed", "failed"], Room(objects=2, learned_region=0, true_region=1)),
        _scene(2, ["clearly"], None),  # the shelf unseen: no room was measured
    ))
    document = evaluation.to_json()
    assert document["room"] == {"objects": 4, "learned_region": 2, "true_region": 3}
    assert document["success_rate_selected"] == 0.4


def test_an_evaluation_counts_the_objects_moved_aside_and_their_planning():
    aside = MovedAside(id="b7", truth="book_blue", for_id="o00", blocked="place", stage="done", reason="",
                       arm="right", target=(0.35, 0.04, 0.87), planning_s=0.25)
    scene = dataclasses.replace(_scene(0, ["clearly"], None), moved_aside=(aside,))
    document = EvaluationReport("T4", 0, 0.005, (scene, _scene(1, ["clearly"], None))).to_json()
    assert document["moved_aside"] == 1 and document["disturbed"] == 0
    assert document["pick_and_places"] == 1 and document["planning_s_median"] == 0.25
    assert document["reports"][0]["moved_aside"] == [{**dataclasses.asdict(aside), "target": [0.35, 0.04, 0.87]}]


# --- Scenes with room for their work.


# Scenes are put down in thought with the executor's default rules, each spot deep enough
# inside the true region to be graded clearly.
PARAMS = ExecutionParams()
DEPTH = PARAMS.thresholds.clearly_distance


def _rules(scenario) -> PlacementRules:
    return PlacementRules(scenario, PARAMS.placement, PARAMS.grasp)


@pytest.fixture(scope="module")
def world_t3():
    """The default world, its rules, and the first seed whose first T3 layout has a shelf
    too full for the green tea bag still on the table (seed 5 with today's layouts)."""
    scenario = load_scenario()
    rules = _rules(scenario)
    for seed in range(40):
        layout = sample_layout(scenario, np.random.default_rng(seed), task="T3")
        room = scene_room(rules, layout, "T3", depth=DEPTH)
        if room.true_region < room.objects:
            return scenario, rules, seed
    raise AssertionError("no T3 layout of seeds 0-39 lacks room: the layouts no longer crowd the shelf")


def test_the_ground_truth_room_counts_the_true_work(world_t3):
    scenario, rules, full_seed = world_t3
    # T3's work is the green tea bag the layout leaves on the table (the other is on the shelf).
    layout = sample_layout(scenario, np.random.default_rng(full_seed), task="T3")
    room = scene_room(rules, layout, "T3", depth=DEPTH)
    assert (room.objects, room.learned_region, room.true_region) == (1, 0, 0)
    # On an empty shelf every layout's work fits; the fill_target fault packs it full.
    filled = load_scenario(overrides="faults: {fill_target: true}")
    layout = sample_layout(filled, np.random.default_rng(0), task="T3")
    room = scene_room(_rules(filled), layout, "T3", depth=DEPTH)
    assert room.objects == 1 and room.true_region == 0


def test_with_scenes_with_room_a_layout_without_room_is_set_aside_and_the_seed_draws_the_next(world_t3):
    scenario, rules, full_seed = world_t3
    layout, redrawn = scene_layout(scenario, "T3", full_seed, scenes_with_room=True)
    assert redrawn >= 1
    room = scene_room(rules, layout, "T3", depth=DEPTH)
    assert room.objects >= 1 and room.true_region == room.objects
    # The same seed draws the same scene; without --scenes-with-room it is the first layout.
    again, redrawn_again = scene_layout(scenario, "T3", full_seed, scenes_with_room=True)
    assert redrawn_again == redrawn and again.to_json() == layout.to_json()
    first, none = scene_layout(scenario, "T3", full_seed)
    assert none == 0
    assert first.to_json() == sample_layout(scenario, np.random.default_rng(full_seed), task="T3").to_json()
    # A scene with room is its seed's first layout, as before the check.
    kept, zero = scene_layout(scenario, "T3", 0, scenes_with_room=True)
    assert zero == 0 and kept.to_json() == sample_layout(scenario, np.random.default_rng(0), task="T3").to_json()


def test_no_layout_with_room_is_bad_input_that_names_the_way_out(world_t3, monkeypatch):
    scenario, _, full_seed = world_t3
    monkeypatch.setattr(evaluation, "SCENE_DRAWS", 1)
    with pytest.raises(LayoutError, match=r"none of 1 layouts for T3 .* has room .* leave out --scenes-with-room"):
        scene_layout(scenario, "T3", full_seed, scenes_with_room=True)
    # A target filled on purpose is executed as it is drawn.
    filled = load_scenario(overrides="faults: {fill_target: true}")
    assert scene_layout(filled, "T3", full_seed, scenes_with_room=True)[1] == 0
