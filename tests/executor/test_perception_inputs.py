"""Perception gets nothing of a scene but the camera's frames of it (docs/design.md §3): no frame
rendered with objects hidden or with the shelf where the simulator knows it stands, no
label image, no calibration that depends on the scene.

Each product path that perceives (recording demonstrations, the held-out accuracy of a
goal, an execution) runs here with the world watched: every render must be of a context
a layout was applied to, showing every object of that layout; every frame the pipeline is
given must be one of those renders; every perceiver must get the session's calibration
and nothing else. Wiring a background frame back (a render of a scratch context, or of
the scene with its objects hidden) or handing the pipeline the true shelf pose fails here.
"""

import ast
import math
from pathlib import Path

import numpy as np
import pytest

from executor.execution.pipeline import execute_task
from executor.experiments.experiment import heldout_accuracy
from executor.teaching.recording import Recorder, record_dataset
from executor.teaching.teachers import load_teachers
from executor.world.camera import calibrate
from executor.world.diagram import World, build_world
from executor.world.layout import Layout
from executor.world.scenario import SCENARIOS_DIR, load_scenario
from executor.world.tasks import ShelfPose
from perception.pipeline import Perceiver
from tests.executor.goal_fixtures import ground_truth_goal_fixture

ROOT = Path(__file__).resolve().parents[2]
SMALL = SCENARIOS_DIR / "test_small.scenario.yaml"


class Watch:
    """What the world rendered and what the pipeline was given, checked as it happens."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch) -> None:
        self.scenes: dict[int, frozenset[str]] = {}
        self.frames: list[int] = []
        self.perceived = 0
        self.calibrations: list[dict] = []
        apply_layout, render, init, perceive = World.apply_layout, World.render, Perceiver.__init__, Perceiver.perceive
        watch = self

        def watched_apply(world: World, context, layout: Layout) -> None:
            watch.scenes[id(context)] = frozenset(layout.poses)
            apply_layout(world, context, layout)

        def watched_render(world: World, context):
            held = watch.scenes.get(id(context))
            assert held is not None, "a context no layout was applied to was rendered (a background frame?)"
            shown = frozenset(world.object_poses(context))
            assert shown == held, f"the scene was rendered with {sorted(held - shown)} hidden"
            frame = render(world, context)
            watch.frames.append(id(frame[0]))
            return frame

        def no_labels(world: World, context):
            raise AssertionError("a label image was rendered outside the metrics")

        def watched_init(perceiver: Perceiver, calibration, **kwargs) -> None:
            assert set(kwargs) <= {"percepts", "params"}, f"the pipeline was given {sorted(kwargs)}"
            watch.calibrations.append(calibration.to_json())
            init(perceiver, calibration, **kwargs)

        def watched_perceive(perceiver: Perceiver, rgb, depth=None, **kwargs):
            assert id(rgb) in watch.frames, "the pipeline was given a frame that is no render of the scene"
            assert set(kwargs) <= {"time", "concepts"}, sorted(kwargs)
            watch.perceived += 1
            return perceive(perceiver, rgb, depth, **kwargs)

        monkeypatch.setattr(World, "apply_layout", watched_apply)
        monkeypatch.setattr(World, "render", watched_render)
        monkeypatch.setattr(World, "render_labels", no_labels)
        monkeypatch.setattr(Perceiver, "__init__", watched_init)
        monkeypatch.setattr(Perceiver, "perceive", watched_perceive)

    def check_one_calibration(self) -> None:
        # The calibration is the session's: the same for every scene, whatever its shelf.
        assert self.calibrations and all(c == self.calibrations[0] for c in self.calibrations)


@pytest.fixture(scope="module")
def small():
    scenario = load_scenario(SMALL)
    return scenario, build_world(scenario)


def test_the_world_has_no_background_frame():
    assert not hasattr(World, "render_background")


def test_recording_and_heldout_accuracy_perceive_only_the_scenes_frames(monkeypatch, small):
    scenario, world = small
    goal = ground_truth_goal_fixture(world, "T2", seed=1)
    watch = Watch(monkeypatch)
    teachers = load_teachers()
    recorder = Recorder(world, calibrate(world))
    dataset = record_dataset(scenario, "T2", seed=0, teachers=teachers, teacher_names=[teachers.teachers[0].name],
                             per_teacher=2, recorder=recorder, cache_dir=None)
    assert len(dataset.demonstrations) + len(dataset.dropped) == 2
    before = watch.perceived
    assert before >= 2
    heldout_accuracy(recorder, "T2", {"continuous": goal}, scenes=2, seed=0)
    assert watch.perceived == before + 2
    watch.check_one_calibration()


def test_an_execution_perceives_only_the_scenes_frames(monkeypatch, small):
    scenario, world = small
    goal = ground_truth_goal_fixture(world, "T2", seed=1)
    watch = Watch(monkeypatch)
    top = scenario.table.top_z + 0.5 * scenario.kinds["teabag"].size[2]
    # The green tea bag already on the right: the execution perceives, finds nothing to do
    # and verifies.
    poses = {"teabag_green": _pose(0.30, -0.30, 0.3, top), "teabag_red": _pose(0.25, 0.25, -0.4, top)}
    context = world.create_context()
    world.apply_layout(context, Layout(ShelfPose.default(scenario), poses, {n: "table" for n in poses}))
    report = execute_task(world, context, goal, "T2", seed=3)
    assert report.objects == () and watch.perceived >= 1
    watch.check_one_calibration()


def test_a_background_frame_wired_back_would_be_caught(monkeypatch, small):
    # The watch itself: a render of the scene with its objects hidden fails it.
    scenario, world = small
    Watch(monkeypatch)
    context = world.create_context()
    layout = Layout(ShelfPose.default(scenario), {"teabag_red": _pose(0.25, 0.25, 0.0, 0.76)}, {"teabag_red": "table"})
    world.apply_layout(context, layout)
    world.render(context)
    world.hide_objects(context)
    with pytest.raises(AssertionError, match=r"rendered with \['teabag_red'\] hidden"):
        world.render(context)
    with pytest.raises(AssertionError, match="no layout was applied"):
        world.render(world.create_context())


def test_no_product_code_renders_labels_or_hides_objects_to_perceive():
    # Labels are the metrics' (executor/experiments/perception_eval.py) alone; objects are
    # hidden only by the world's own layout handling.
    allowed = {
        "render_labels": {"executor/world/diagram.py", "executor/experiments/perception_eval.py"},
        "hide_objects": {"executor/world/diagram.py"},
    }
    found: dict[str, set[str]] = {name: set() for name in (*allowed, "render_background")}
    for package in ("executor", "perception"):
        for path in (ROOT / package).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text())):
                name = node.attr if isinstance(node, ast.Attribute) else getattr(node, "name", None)
                if name in found:
                    found[name].add(path.relative_to(ROOT).as_posix())
    assert found["render_background"] == set()
    for name, files in allowed.items():
        assert found[name] <= files, (name, found[name] - files)


def _pose(x: float, y: float, yaw: float, z: float) -> np.ndarray:
    X = np.eye(4)
    X[:2, :2] = [[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]]
    X[:3, 3] = [x, y, z]
    return X
