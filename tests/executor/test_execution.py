"""End to end: a goal carried out by the humanoid in simulation, graded, and replayed.

One short pick-and-place at the small scenario's 5 ms step (a green tea bag from the left
of the table to the right half, T2) feeds every test here: its report, the true pose of
the object at the end, the replay's decoded Meshcat commands, and a headless Chromium
screenshot of the replay.
"""

import base64
import math
import re

import numpy as np
import pytest
import umsgpack

from executor.execution.params import ExecutionParams
from executor.execution.pipeline import execute_task
from executor.execution.verdicts import SUCCESSES
from executor.motion.collision import Obstacle, SceneState
from executor.motion.ik import top_down_pose
from executor.motion.moves import Move, plan_motion
from executor.motion.scene import PlanningScene
from executor.world.diagram import build_world
from executor.world.layout import Layout
from executor.world.scenario import SCENARIOS_DIR, load_scenario
from executor.world.tasks import ShelfPose, satisfies
from tests.executor.browser import assert_scene_drawn
from tests.executor.goal_fixtures import ground_truth_goal_fixture

SMALL = SCENARIOS_DIR / "test_small.scenario.yaml"


def _pose(x: float, y: float, yaw: float, z: float) -> np.ndarray:
    X = np.eye(4)
    X[:2, :2] = [[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]]
    X[:3, 3] = [x, y, z]
    return X


@pytest.fixture(scope="module")
def scenario():
    return load_scenario(SMALL)


@pytest.fixture(scope="module")
def goal(scenario):
    # A ground-truth test fixture, not a taught goal: fitted from T2's true predicate.
    return ground_truth_goal_fixture(build_world(scenario), "T2", seed=1)


@pytest.fixture(scope="module")
def layout(scenario):
    top = scenario.table.top_z
    kinds = scenario.kinds
    return Layout(
        ShelfPose.default(scenario),
        {
            # The work: a green tea bag on the left, within the right arm's reach.
            "teabag_green": _pose(0.22, 0.21, 0.3, top + 0.5 * kinds["teabag"].size[2]),
            # Bystanders: a red tea bag on the right, a marker on the left.
            "teabag_red": _pose(0.44, -0.33, -0.4, top + 0.5 * kinds["teabag"].size[2]),
            "marker_blue": _pose(0.45, 0.3, 1.2, top + 0.5 * kinds["marker"].size[2]),
        },
        {"teabag_green": "table", "teabag_red": "table", "marker_blue": "table"},
    )


@pytest.fixture(scope="module")
def run(scenario, goal, layout, tmp_path_factory):
    """Execute T2 on the layout with a Meshcat recording; the world's final state too."""
    from pydrake.geometry import Meshcat

    from executor.execution.replay import ReplayRecorder

    meshcat = Meshcat()
    world = build_world(scenario, meshcat=meshcat)
    context = world.create_context()
    world.apply_layout(context, layout)
    recorder = ReplayRecorder(meshcat)
    report = execute_task(world, context, goal, "T2", seed=3, params=ExecutionParams(), replay=recorder)
    out = tmp_path_factory.mktemp("replay")
    html = out / "replay.html"
    html.write_text(recorder.finish(), encoding="utf-8")
    return report, world, context, html


def test_the_object_ends_inside_its_target_and_both_verdicts_agree(run, scenario):
    report, world, context, _ = run
    assert [o.truth for o in report.objects] == ["teabag_green"], report.to_json()
    result = report.objects[0]
    assert result.stage == "done", result
    assert result.verdict_true in SUCCESSES and result.verdict_learned in SUCCESSES
    assert result.attempts >= 1 and result.arm in ("left", "right")
    # The true end pose: resting in the right half of the table, off the shelf.
    truth = {t.name: t for t in world.object_truths(context)}["teabag_green"]
    assert satisfies(truth, scenario.task("T2"), scenario, world.shelf_pose(context))
    assert result.signed_distance_m is not None and result.signed_distance_m > 0
    # Nothing else was knocked about, and the time was accounted for.
    assert report.disturbed == () and report.bystanders == 2
    skipped = {s.truth: s.reason for s in report.skipped}
    assert "hC fails" in skipped["teabag_red"] and "hC fails" in skipped["marker_blue"]
    assert report.timing.simulated_s > 5 and report.timing.planning_s > 0
    # An open table: the one tea bag fits, in thought, in the learned and the true region.
    assert (report.room.objects, report.room.learned_region, report.room.true_region) == (1, 1, 1)
    print(report.to_json()["objects"], report.timing)


def test_report_json_names_every_field_the_commands_promise(run):
    report = run[0]
    document = report.to_json()
    assert {"task", "seed", "objects", "disturbed", "timing"} <= set(document)
    assert {"planning_s", "simulated_s", "wall_s"} <= set(document["timing"])
    fields = {"id", "verdict_learned", "verdict_true", "margin", "signed_distance_m", "stage", "reason", "attempts"}
    assert fields <= set(document["objects"][0])
    assert document["room"] == {"objects": 1, "learned_region": 1, "true_region": 1}


def _commands(html: str) -> list[dict]:
    blobs = re.findall(r'fetch\("data:application/octet-binary;base64,([A-Za-z0-9+/=]+)"\)', html)
    return [umsgpack.unpackb(base64.b64decode(b)) for b in blobs]


def test_replay_holds_the_animation_regions_targets_and_verdicts(run):
    report, world, _, html = run
    commands = _commands(html.read_text(encoding="utf-8"))
    paths = {c.get("path", "") for c in commands if c["type"] == "set_object"}
    assert any(p.startswith("/execution/regions/location") for p in paths)
    assert any(p.startswith("/execution/regions/true") for p in paths)
    assert any(p.startswith("/execution/targets/") for p in paths)
    label = next(c for c in commands if c["type"] == "set_object" and c["path"].endswith("/label"))
    assert label["object"]["object"]["type"] == "_meshfile_object" and label["object"]["object"]["resources"]
    # Translucent regions.
    region = next(c for c in commands if c["type"] == "set_object" and "/regions/" in c["path"])
    assert region["object"]["materials"][0]["transparent"] and region["object"]["materials"][0]["opacity"] < 1
    animation = next(c for c in commands if c["type"] == "set_animation")
    tracks = {a["path"] for a in animation["animations"]}
    assert "/drake/visualizer/teabag_green/body" in tracks and "/drake/visualizer/humanoid/right_palm" in tracks
    by_path = {a["path"]: a["clip"] for a in animation["animations"]}
    frames = len(by_path["/drake/visualizer/teabag_green/body"]["tracks"][0]["keys"])
    # The recording covers the whole simulated execution at 30 frames per second.
    assert frames >= 0.9 * 30 * report.timing.simulated_s
    # The verdicts appear at the end, the targets when chosen.
    visible = by_path[f"/execution/verdicts/{report.objects[0].id}"]["tracks"][0]
    assert visible["name"] == ".visible" and [k["value"] for k in visible["keys"]] == [False, True]
    assert visible["keys"][1]["time"] >= 0.9 * frames


def test_replay_opens_in_headless_chromium_and_shows_the_scene(run):
    assert_scene_drawn(run[3])


def test_planning_scene_is_reusable_and_seeded(scenario):
    shelf = ShelfPose.default(scenario)
    scene = PlanningScene(scenario, seed=5)
    arm = "right"
    # The ready postures (the via point of most motions) are real, collision-free and the
    # arms' own: the left hand over the left of the table, the right over the right.
    for side, sign in (("left", 1.0), ("right", -1.0)):
        q = _robot(scene, side, scene.ready[side])
        assert scene.is_free(q)
        assert sign * scene.gripper_pose(side, q).translation()[1] > 0.15
    # A box over the straight way down forces a search (RRTConnect, seeded).
    X_pre = top_down_pose([0.36, -0.30, 0.85], math.radians(25))
    pre = scene.solve_ik(arm, X_pre, shelf=shelf, q_seed=scene.home, opening=0.06, state=SceneState())
    assert pre.success, pre.reason
    goal = pre.q[scene.arm_rows(arm)].copy()
    goal[7:] = scene.home[scene.arm_rows(arm)][7:]
    mid = scene.home.copy()
    mid[scene.arm_rows(arm)] = 0.5 * (scene.home[scene.arm_rows(arm)] + pre.q[scene.arm_rows(arm)])
    p = scene.gripper_pose(arm, mid).translation()
    boxed = SceneState((Obstacle("in the way", tuple(p), (0.08, 0.08, 0.08), 0.0),))

    def plan(on: PlanningScene, state: SceneState, seed: int) -> np.ndarray:
        return plan_motion(on, arm, on.home, [Move("approach", goal, state, 0.8, plan=True)], shelf=shelf,
                           seed=seed).path.q

    searched = plan(scene, boxed, 11)
    # Seeded: the same query on the same scene, and on a new scene, gives the same path.
    assert np.array_equal(plan(scene, boxed, 11), searched)
    assert np.array_equal(plan(PlanningScene(scenario, seed=5), boxed, 11), searched)
    # Reusable: after the boxed query the scene holds no trace of the box; a free query on
    # it is the same as on a new scene, and it goes where the box was.
    free = plan(scene, SceneState(), 11)
    assert np.array_equal(free, plan(PlanningScene(scenario, seed=5), SceneState(), 11))
    assert not np.array_equal(free, searched)
    scene.set_state(boxed, arm)
    assert not all(scene.is_free(_robot(scene, arm, q)) for q in free)
    scene.set_state(SceneState(), arm)


def _robot(scene: PlanningScene, arm: str, q9: np.ndarray) -> np.ndarray:
    """The robot's 18 positions: home, with `arm`'s 9 rows at `q9`."""
    q = scene.home.copy()
    q[scene.arm_rows(arm)] = q9
    return q
