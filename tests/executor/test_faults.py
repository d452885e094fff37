"""Injected faults (the scenario's `faults:` section): each has a defined outcome and loses
nothing.

| fault | outcome checked here |
|---|---|
| none (the default) | frames, friction and layouts exactly as without the section |
| pixel and depth noise | seeded frames; the execution still places the object (true verdict) |
| lost frames | captured again; all lost: a report whose failure is "perceive" at the first perception, stage "verify" at the end; a demonstration with a lost frame is dropped with the reason |
| slippery finger pads | every grasp slips: attempts = max_attempts, stage "grasp" saying so |
| full target region | stage "place", no free placement, room_in_true_region False |
| knocked-over object | lies on its side; skipped by a goal of upright objects (explained), picked from its footprint by a goal taught with it lying |

The executions use the small scenario at its 5 ms step and ground-truth goal fixtures.
"""

import math

import numpy as np
import pytest

from executor.execution.params import ExecutionParams
from executor.execution.pipeline import execute_task
from executor.execution.verdicts import SUCCESSES
from executor.teaching.recording import record_dataset
from executor.teaching.teachers import load_teachers
from executor.world.camera import Camera, make_perceiver, match_beliefs
from executor.world.diagram import build_world
from executor.world.layout import Layout, LayoutError, room_in_region, sample_layout
from executor.world.models import PAD_GEOMETRY
from executor.world.scenario import SCENARIOS_DIR, load_scenario, scenario_from_yaml, scenario_to_yaml
from executor.world.tasks import ShelfPose, bottom_z, location, satisfies
from executor.world.typed_yaml import ScenarioError
from perception.state import Dataset
from tests.executor.goal_fixtures import ground_truth_goal_fixture

SMALL = SCENARIOS_DIR / "test_small.scenario.yaml"


def _pose(x: float, y: float, yaw: float, z: float) -> np.ndarray:
    X = np.eye(4)
    X[:2, :2] = [[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]]
    X[:3, 3] = [x, y, z]
    return X


def _small(faults: str):
    return load_scenario(SMALL, overrides=f"faults: {faults}")


@pytest.fixture(scope="module")
def plain():
    scenario = load_scenario(SMALL)
    return scenario, build_world(scenario)


@pytest.fixture(scope="module")
def goals(plain):
    # Ground-truth test fixtures, not taught goals: fitted from T2's and T3's true predicates.
    _, world = plain
    return {task: ground_truth_goal_fixture(world, task, seed=1) for task in ("T2", "T3")}


def _left_teabag_layout(scenario, *others: str) -> Layout:
    """A green tea bag on the left of the table (within the left arm's reach), a red one
    on the right, and `others` of: "marker" (on the left)."""
    top = scenario.table.top_z
    kinds = scenario.kinds
    poses = {
        "teabag_green": _pose(0.22, 0.21, 0.3, top + 0.5 * kinds["teabag"].size[2]),
        "teabag_red": _pose(0.44, -0.33, -0.4, top + 0.5 * kinds["teabag"].size[2]),
    }
    if "marker" in others:
        poses["marker_blue"] = _pose(0.45, 0.3, 1.2, top + 0.5 * kinds["marker"].size[2])
    return Layout(ShelfPose.default(scenario), poses, {name: "table" for name in poses})


def _pad_friction(world) -> list[tuple[float, float]]:
    inspector = world.scene_graph.model_inspector()
    out = []
    for body_index in world.plant.GetBodyIndices(world.robot):
        for gid in world.plant.GetCollisionGeometriesForBody(world.plant.get_body(body_index)):
            if inspector.GetName(gid).endswith(f"::{PAD_GEOMETRY}"):
                friction = inspector.GetProximityProperties(gid).GetProperty("material", "coulomb_friction")
                out.append((friction.static_friction(), friction.dynamic_friction()))
    return out


# --- The section itself.


def test_without_a_faults_section_nothing_changes(plain):
    scenario, world = plain
    faults = scenario.faults
    assert (faults.pixel_noise, faults.depth_noise, faults.dropped_frame_rate, faults.dropped_frames,
            faults.finger_friction_scale, faults.fill_target, faults.knocked_over) == (0, 0, 0, [], 1.0, False, [])
    # The camera's frames are the renderer's, and it draws no random number.
    context = world.create_context()
    world.apply_layout(context, _left_teabag_layout(scenario))
    rng = np.random.default_rng(0)
    before = rng.bit_generator.state
    camera = Camera(world, rng)
    rgb, depth = camera.capture(context)
    exact_rgb, exact_depth = world.render(context)
    assert np.array_equal(rgb, exact_rgb) and np.array_equal(depth, exact_depth)
    assert rng.bit_generator.state == before
    # The pads keep the model's friction.
    assert _pad_friction(world) == [(1.0, 1.0)] * 4
    # Layouts are those of the seed.
    a = sample_layout(scenario, np.random.default_rng(5), task="T2")
    b = sample_layout(load_scenario(SMALL, overrides="faults: {}"), np.random.default_rng(5), task="T2")
    assert all(np.array_equal(a.poses[n], b.poses[n]) for n in a.names)


def test_faults_round_trip_through_yaml():
    scenario = _small("{pixel_noise: 3.5, dropped_frames: [2, 5], finger_friction_scale: 0.3, fill_target: true, "
                      "knocked_over: [pill_bottle_orange]}")
    again = scenario_from_yaml(scenario_to_yaml(scenario))
    assert again.faults == scenario.faults


@pytest.mark.parametrize(
    "text, key, quoted",
    [
        ("{pixel_noise: -1}", "faults.pixel_noise", "-1"),
        ("{depth_noise: 2.0}", "faults.depth_noise", "2.0"),
        ("{dropped_frame_rate: 1.5}", "faults.dropped_frame_rate", "1.5"),
        ("{dropped_frames: [2, 2]}", "faults.dropped_frames[1]", "2"),
        ("{dropped_frames: [0]}", "faults.dropped_frames[0]", "0"),
        ("{finger_friction_scale: 1.2}", "faults.finger_friction_scale", "1.2"),
        ("{knocked_over: [teabag_grene]}", "faults.knocked_over[0]", "'teabag_grene'"),
        ("{knocked_over: [marker_blue]}", "faults.knocked_over[0]", "already lies on its side"),
        ("{knocked_over: [book_red, book_red]}", "faults.knocked_over[1]", "named twice"),
        ("{fill_target: yes please}", "faults.fill_target", "expected true or false"),
        ("{fill_traget: true}", "faults.fill_traget", "'fill_target'"),
    ],
)
def test_a_bad_fault_names_its_key_and_value(text, key, quoted):
    with pytest.raises(ScenarioError) as info:
        _small(text)
    message = str(info.value)
    assert str(SMALL) in message and key in message and quoted in message, message


# --- The camera: noise and lost frames.


def test_noise_is_seeded_and_frames_are_lost_at_their_rate_and_numbers():
    scenario = _small("{pixel_noise: 4.0, depth_noise: 0.002, dropped_frame_rate: 0.3, dropped_frames: [2]}")
    world = build_world(scenario)
    context = world.create_context()
    world.apply_layout(context, _left_teabag_layout(scenario))
    exact_rgb, exact_depth = world.render(context)
    frames = [Camera(world, np.random.default_rng([7, 1])) for _ in range(2)]
    first = [[camera.capture(context) for _ in range(12)] for camera in frames]
    # The same seed gives the same frames and the same losses; frame 2 is always lost.
    lost = [k for k, frame in enumerate(first[0], start=1) if frame is None]
    assert lost == [k for k, frame in enumerate(first[1], start=1) if frame is None]
    assert 2 in lost and 3 <= len(lost) <= 9 and frames[0].lost == len(lost) and frames[0].captured == 12
    kept = [(a, b) for a, b in zip(*first) if a is not None]
    assert all(np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1]) for a, b in kept)
    rgb, depth = kept[0][0]
    # The noise has the asked spread (clipping at 0 and 255 aside) and the truth is unchanged.
    assert 3.0 < float(np.std(rgb.astype(float) - exact_rgb)) < 4.5
    finite = np.isfinite(exact_depth)
    assert 0.0015 < float(np.std((depth - exact_depth)[finite])) < 0.0025
    assert np.array_equal(world.render(context)[0], exact_rgb)
    # Another seed, other noise.
    other = Camera(world, np.random.default_rng([8, 1]))
    frame = next(f for f in (other.capture(context) for _ in range(12)) if f is not None)
    assert not np.array_equal(frame[0], rgb)


def test_a_lost_first_perception_fails_explained_and_moves_nothing(goals):
    scenario = _small("{dropped_frame_rate: 1.0}")
    world = build_world(scenario)
    context = world.create_context()
    world.apply_layout(context, _left_teabag_layout(scenario))
    before = {n: X.translation().copy() for n, X in world.object_poses(context).items()}
    report = execute_task(world, context, goals["T2"], "T2", seed=3, params=ExecutionParams(capture_attempts=2))
    assert not report.succeeded and report.failure.startswith("perceive: ")
    # The task's work is still counted, none of it done: the green tea bag to move.
    (missed,) = report.objects
    assert (missed.truth, missed.stage, missed.selected, missed.wanted) == ("teabag_green", "not_selected", False, True)
    assert missed.reason.startswith("the scene was not seen") and report.figures["completion_true"] == 0.0
    assert "lost 2 frames in a row" in report.failure and "nothing was selected or moved" in report.failure
    assert report.to_json()["failure"] == report.failure
    after = world.object_poses(context)
    assert all(np.linalg.norm(after[n].translation() - p) < 2e-3 for n, p in before.items())


def test_noisy_frames_are_used_lost_ones_captured_again_and_an_unseen_end_is_explained(goals):
    # The first frame is lost (captured again); the three frames of the verification too.
    scenario = _small("{pixel_noise: 4.0, depth_noise: 0.001, dropped_frames: [1, 3, 4, 5]}")
    world = build_world(scenario)
    context = world.create_context()
    world.apply_layout(context, _left_teabag_layout(scenario))
    report = execute_task(world, context, goals["T3"], "T3", seed=3)
    assert any(issue.startswith("camera: frame 1 lost") and issue.endswith("captured again") for issue in report.issues)
    (result,) = report.objects
    # Planned and placed from noisy frames: one pick-and-place, and truly on the shelf ...
    assert result.truth == "teabag_green" and result.attempts == 1 and result.relays == 0, result
    assert result.verdict_true in SUCCESSES
    truth = {t.name: t for t in world.object_truths(context)}["teabag_green"]
    assert satisfies(truth, scenario.task("T3"), scenario, world.shelf_pose(context))
    # ... but the end state was not seen: explained at "verify", nothing claimed.
    assert result.stage == "verify" and result.margin is None and result.verdict_learned == "failed"
    assert "not seen (the camera lost 3 frames in a row" in result.reason, result.reason
    assert report.disturbed == ()


def test_a_demonstration_whose_frame_is_lost_is_dropped_with_the_reason(tmp_path):
    # Every demonstration's end frame W(tE) is lost; the start frames are noisy.
    scenario = _small("{pixel_noise: 3.0, dropped_frames: [2]}")
    teachers = load_teachers()
    name = teachers.teachers[0].name
    dataset = record_dataset(scenario, "T2", seed=0, teachers=teachers, teacher_names=[name], per_teacher=2,
                             cache_dir=tmp_path)
    # Nothing lost: every demonstration is accounted for, none is used, each says why.
    assert dataset.demonstrations == () and len(dataset.dropped) == 2
    assert [d.id for d in dataset.dropped] == [f"T2-{name}-1", f"T2-{name}-2"]
    reasons = [d.reason for d in dataset.dropped]
    assert any("the camera lost the frame of the end state W(tE)" in r for r in reasons), reasons
    # The cache holds the whole dataset, and no partial file is left beside it.
    files = sorted(p for p in tmp_path.rglob("*") if p.is_file())
    assert len(files) == 1 and files[0].suffix == ".json", files
    assert [d.reason for d in Dataset.load(files[0]).dropped] == reasons


# --- Slippery fingers.


def test_slippery_fingers_are_retried_then_the_slip_is_explained(goals):
    scenario = _small("{finger_friction_scale: 0.0}")
    world = build_world(scenario)
    assert _pad_friction(world) == [(0.0, 0.0)] * 4
    context = world.create_context()
    world.apply_layout(context, _left_teabag_layout(scenario, "marker"))
    report = execute_task(world, context, goals["T2"], "T2", seed=3, params=ExecutionParams(max_attempts=2))
    (result,) = report.objects
    assert result.truth == "teabag_green" and result.stage == "grasp", result
    assert result.attempts == 2 and result.relays == 0
    assert "every one of 2 grasps failed" in result.reason and "the grasp slipped or dropped it" in result.reason
    # The arm went home each time; the tea bag is back on the table, nothing else moved.
    truth = {t.name: t for t in world.object_truths(context)}["teabag_green"]
    assert location(truth, scenario, world.shelf_pose(context)) == "table"
    assert report.disturbed == ()
    assert np.allclose(world.robot_positions(context), world.home_positions(), atol=0.05)


# --- A full target region.


def test_a_full_target_region_fails_at_place_with_no_room():
    # The default world's nine objects fill the shelf top for T3 (green tea bags on the shelf).
    scenario = load_scenario(overrides="plant_config: {time_step: 0.005}\nfaults: {fill_target: true}")
    layout = sample_layout(scenario, np.random.default_rng(0), task="T3")
    (work,) = [n for n, support in layout.supports.items() if support == "table" and n.startswith("teabag_green")]
    assert not room_in_region(scenario, layout.shelf, layout.truths(scenario), work, scenario.task("T3"))
    world = build_world(scenario)
    goal = ground_truth_goal_fixture(build_world(load_scenario(overrides="plant_config: {time_step: 0.005}")), "T3",
                                     seed=1)
    context = world.create_context()
    world.apply_layout(context, layout)
    # Moving only what the goal selects (no bystander moved out of the way: test_make_room.py).
    report = execute_task(world, context, goal, "T3", seed=3, params=ExecutionParams(make_room=0))
    (result,) = report.objects
    assert result.truth == work and result.stage == "place", result
    assert "no free placement inside the goal's region" in result.reason, result.reason
    assert result.room_in_true_region is False and result.attempts == 0
    # Put down in thought, it fits neither the learned region nor the true one.
    assert (report.room.objects, report.room.learned_region, report.room.true_region) == (1, 0, 0)
    assert report.disturbed == ()


def test_a_region_too_large_to_fill_is_refused():
    # The small world's four other objects cannot fill the right half of the table.
    scenario = _small("{fill_target: true}")
    with pytest.raises(LayoutError, match=r"fill_target: .* never filled table_right for T2"):
        sample_layout(scenario, np.random.default_rng(0), task="T2")


# --- A knocked-over object.


def test_a_knocked_over_object_lies_on_its_side_and_is_seen():
    scenario = _small("{knocked_over: [teabag_green, pill_bottle_orange]}")
    layout = sample_layout(scenario, np.random.default_rng(0), task="T2")
    for name in ("teabag_green", "pill_bottle_orange"):
        X = np.asarray(layout.poses[name])
        kind = scenario.kinds[scenario.object(name).kind]
        # Its frame's y axis is vertical and its bottom on its support.
        assert abs(X[2, 1]) == 1.0
        surface = scenario.shelf_z() if layout.supports[name] == "shelf" else scenario.table.top_z
        assert abs(bottom_z(X, kind) - surface) < 1e-9
    world = build_world(scenario)
    context = world.create_context()
    world.apply_layout(context, layout)
    world.settle(world.make_simulator(context), max_time=1.0)
    poses = world.object_poses(context)
    assert all(abs(poses[n].rotation().matrix()[2, 1]) > 0.99 for n in ("teabag_green", "pill_bottle_orange"))
    state = make_perceiver(world).perceive(*world.render(context))
    names = match_beliefs(state.beliefs, {n: X.translation()[:2] for n, X in poses.items()})
    seen = {name: state.belief(belief_id) for belief_id, name in names.items()}
    # The tea bag on its edge is seen as a 2 cm wide blob, the bottle as its side.
    assert seen["teabag_green"].values["width"][0] < 0.035
    assert 0.06 < seen["pill_bottle_orange"].values["height"][0] < 0.095


def test_a_knocked_over_object_is_skipped_explained_or_picked_from_its_footprint(goals):
    layout_scenario = _small("{knocked_over: [teabag_green]}")
    world = build_world(layout_scenario)
    layout = _left_teabag_layout(layout_scenario, "marker")
    X = np.array(layout.poses["teabag_green"])
    X[:3, :3] = X[:3, :3] @ np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])
    X[2, 3] = layout_scenario.table.top_z + 0.5 * layout_scenario.kinds["teabag"].size[1]
    layout = Layout(layout.shelf, {**layout.poses, "teabag_green": X}, layout.supports)
    # A goal fitted on upright tea bags: the one on its edge is not among them, and says why.
    context = world.create_context()
    world.apply_layout(context, layout)
    report = execute_task(world, context, goals["T2"], "T2", seed=3)
    # The true task still wants it moved: it is reported as the work the goal did not select.
    (missed,) = report.objects
    assert (missed.truth, missed.stage, missed.selected) == ("teabag_green", "not_selected", False), missed
    assert "hC fails on width" in missed.reason and "width" in missed.rejected_by, missed
    # A goal fitted on scenes where it lies so: picked from its perceived footprint, placed.
    goal = ground_truth_goal_fixture(world, "T2", seed=1)
    context = world.create_context()
    world.apply_layout(context, layout)
    report = execute_task(world, context, goal, "T2", seed=3)
    (result,) = report.objects
    assert result.truth == "teabag_green" and result.stage == "done" and result.verdict_true in SUCCESSES, result
    truth = {t.name: t for t in world.object_truths(context)}["teabag_green"]
    assert abs(truth.X_WO[2, 1]) > 0.99, "it is put down as it was picked, on its edge"
