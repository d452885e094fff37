"""Arm motion on the real planning scene: key poses, timed moves within the model's limits,
the held object in the checker, and the dense check catching a trajectory made to collide."""

import math

import numpy as np
import pytest
from pydrake.math import RigidTransform

from executor.motion.collision import HeldObject, Obstacle, SceneState
from executor.motion.ik import BEYOND_REACH, COLLIDES, SELF_COLLISION, UNSOLVED, top_down_pose
from executor.motion.arm_ik import SphericalArm
from executor.motion.moves import Move, plan_motion, strays_into
from executor.motion.params import MotionParams
from executor.motion.planning import PlanningError, first_collision_batch
from executor.motion.scene import PlanningScene
from executor.world.scenario import load_scenario
from executor.world.tasks import ShelfPose


@pytest.fixture(scope="module")
def scenario():
    return load_scenario()


@pytest.fixture(scope="module")
def scene(scenario):
    return PlanningScene(scenario, seed=0)


@pytest.fixture(scope="module")
def numerical(scenario):
    """The scene with Drake's numerical IK (SNOPT from several initial guesses)."""
    return PlanningScene(scenario, params=MotionParams(ik="numerical"), seed=0)


@pytest.fixture(scope="module")
def shelf(scenario):
    return ShelfPose.default(scenario)


def _row(scene, arm, q, opening):
    out = np.asarray(q, dtype=float)[scene.arm_rows(arm)].copy()
    out[7:] = 0.5 * opening
    return out


@pytest.fixture(scope="module")
def approach(scene, shelf):
    """Right arm: open, then from home to above a point on the right of the table and down."""
    arm = "right"
    X_pre = top_down_pose([0.36, -0.30, 0.85], math.radians(25))
    X_at = top_down_pose([0.36, -0.30, 0.775], math.radians(25))
    pre = scene.solve_ik(arm, X_pre, shelf=shelf, q_seed=scene.home, opening=0.06, state=SceneState())
    at = scene.solve_ik(arm, X_at, shelf=shelf, q_seed=pre.q, opening=0.06, state=SceneState())
    assert pre.success and at.success, (pre.reason, at.reason)
    moves = [
        Move("open", _row(scene, arm, scene.home, 0.06), SceneState(), 0.5),
        Move("approach", _row(scene, arm, pre.q, 0.06), SceneState(), 0.8, plan=True),
        Move("descend", _row(scene, arm, at.q, 0.06), SceneState(), 0.25),
    ]
    motion = plan_motion(scene, arm, scene.home, moves, shelf=shelf, seed=0)
    return arm, moves, motion, X_at


def test_key_pose_ik_puts_the_gripper_at_the_pose(scene, shelf):
    X = top_down_pose([0.40, -0.28, 0.78], math.radians(30))
    result = scene.solve_ik("right", X, shelf=shelf, q_seed=scene.home, opening=0.05, state=SceneState())
    assert result.success, result.reason
    X_got = scene.gripper_pose("right", result.q)
    assert np.abs(X_got.translation() - X.translation()).max() <= 1.5e-3
    # Pointing down, fingers closing along the requested line (either way round).
    assert X_got.rotation().matrix()[2, 2] < -0.999
    assert abs(abs(X_got.rotation().matrix()[:, 1] @ X.rotation().matrix()[:, 1]) - 1) < 1e-3
    far = scene.solve_ik("left", top_down_pose([1.2, 0.2, 0.8], 0.0), shelf=shelf, q_seed=scene.home,
                         opening=0.05, state=SceneState())
    assert not far.success and "out of reach" in far.reason and far.failure == BEYOND_REACH
    assert result.failure == ""


def test_ik_rejects_a_solution_that_touches_a_perceived_object(scene, shelf):
    X = top_down_pose([0.40, -0.28, 0.78], 0.0)
    block = Obstacle("block", (0.40, -0.28, 0.80), (0.06, 0.06, 0.06), 0.0)
    result = scene.solve_ik("right", X, shelf=shelf, q_seed=scene.home, opening=0.05, state=SceneState((block,)))
    assert not result.success and "perceived object" in result.reason and result.failure == COLLIDES


def test_a_remembered_first_stage_answer_is_still_checked_against_the_scene(numerical, shelf, monkeypatch):
    scene = numerical
    solves = []
    solve_arm = scene._solve_arm

    def counted(*args, **kwargs):
        solves.append(kwargs["min_distance"])
        return solve_arm(*args, **kwargs)

    monkeypatch.setattr(scene, "_solve_arm", counted)
    X = top_down_pose([0.38, -0.30, 0.79], math.radians(10))
    free = scene.solve_ik("right", X, shelf=shelf, q_seed=scene.home, opening=0.05, state=SceneState())
    first = len(solves)
    again = scene.solve_ik("right", X, shelf=shelf, q_seed=scene.home, opening=0.05, state=SceneState())
    assert free.success and len(solves) == first == free.seeds_tried
    np.testing.assert_array_equal(again.q, free.q)
    # The other arm elsewhere: the same answer for the solving arm, the rest as asked.
    q_seed = scene.home.copy()
    q_seed[scene.arm_rows("left")[:7]] += 0.1
    moved = scene.solve_ik("right", X, shelf=shelf, q_seed=q_seed, opening=0.05, state=SceneState())
    rows = scene.arm_rows("right")[:7]
    np.testing.assert_array_equal(moved.q[rows], free.q[rows])
    np.testing.assert_array_equal(moved.q[scene.arm_rows("left")[:7]], q_seed[scene.arm_rows("left")[:7]])
    assert len(solves) == first
    # An object where the hand would be: the remembered posture collides now.
    block = Obstacle("block", (0.38, -0.30, 0.80), (0.06, 0.06, 0.06), 0.0)
    blocked = scene.solve_ik("right", X, shelf=shelf, q_seed=scene.home, opening=0.05, state=SceneState((block,)))
    assert not blocked.success and blocked.failure == COLLIDES


def test_no_repair_is_tried_for_a_hand_that_touches_an_object(numerical, shelf, monkeypatch):
    scene = numerical
    repairs = []
    solve = scene._solve

    def counted(arm, X, base, guess7, *, min_distance):
        repairs.extend([min_distance] if min_distance is not None else [])
        return solve(arm, X, base, guess7, min_distance=min_distance)

    monkeypatch.setattr(scene, "_solve", counted)
    # The fingers at the pose asked for are inside the block: no posture of the arm moves them.
    block = Obstacle("block", (0.40, -0.28, 0.80), (0.06, 0.06, 0.06), 0.0)
    touching = scene.solve_ik("right", top_down_pose([0.40, -0.28, 0.78], 0.0), shelf=shelf, q_seed=scene.home,
                              opening=0.05, state=SceneState((block,)))
    assert touching.failure == COLLIDES and "finger" in touching.reason and repairs == []
    # The arm against its own body may find a way round: the colliding solutions are repaired.
    body = scene.solve_ik("left", top_down_pose([0.05, 0.0, 0.78], 0.0), shelf=shelf, q_seed=scene.home,
                          opening=0.05, state=SceneState())
    assert body.failure == SELF_COLLISION and len(repairs) >= 1


def test_the_closed_form_answer_is_the_solution_nearest_the_robots_posture(scene, shelf):
    X = top_down_pose([0.38, -0.30, 0.79], math.radians(10))
    first = scene.solve_ik("right", X, shelf=shelf, q_seed=scene.home, opening=0.05, state=SceneState())
    assert first.success and first.seeds_tried == 1
    # From a posture that already holds the pose, that posture is the answer.
    again = scene.solve_ik("right", scene.gripper_pose("right", first.q), shelf=shelf, q_seed=first.q, opening=0.05,
                           state=SceneState())
    np.testing.assert_allclose(again.q, first.q, atol=1e-9)
    # A pose a centimetre lower, from there: a posture a small step away, not another branch.
    lower = top_down_pose([0.38, -0.30, 0.78], math.radians(10))
    near = scene.solve_ik("right", lower, shelf=shelf, q_seed=first.q, opening=0.05, state=SceneState(), restarts=0)
    assert near.success and np.abs(near.q - first.q).max() < 0.1


def test_a_remembered_closed_form_answer_is_still_checked_against_the_scene(scene, shelf, monkeypatch):
    solves = []
    solve = SphericalArm.solve

    def counted(self, *args, **kwargs):
        solves.append(1)
        return solve(self, *args, **kwargs)

    monkeypatch.setattr(SphericalArm, "solve", counted)
    X = top_down_pose([0.40, -0.26, 0.80], math.radians(20))
    free = scene.solve_ik("right", X, shelf=shelf, q_seed=scene.home, opening=0.05, state=SceneState())
    again = scene.solve_ik("right", X, shelf=shelf, q_seed=scene.home, opening=0.05, state=SceneState())
    assert free.success and len(solves) == 1
    np.testing.assert_array_equal(again.q, free.q)
    block = Obstacle("block", (0.40, -0.26, 0.81), (0.06, 0.06, 0.06), 0.0)
    blocked = scene.solve_ik("right", X, shelf=shelf, q_seed=scene.home, opening=0.05, state=SceneState((block,)))
    assert not blocked.success and blocked.failure == COLLIDES and len(solves) == 1


def test_the_closed_form_stops_at_a_hand_that_touches_an_object_and_tries_others_round_the_body(scene, shelf):
    # The fingers at the pose asked for are inside the block: no posture of the arm moves them.
    block = Obstacle("block", (0.40, -0.28, 0.80), (0.06, 0.06, 0.06), 0.0)
    touching = scene.solve_ik("right", top_down_pose([0.40, -0.28, 0.78], 0.0), shelf=shelf, q_seed=scene.home,
                              opening=0.05, state=SceneState((block,)))
    assert touching.failure == COLLIDES and "finger" in touching.reason and touching.seeds_tried == 1
    # The arm against its own body may find a way round: other solutions are tried, every
    # one unlike those before where a repair is wanted.
    X = top_down_pose([0.05, 0.0, 0.78], 0.0)
    body = scene.solve_ik("left", X, shelf=shelf, q_seed=scene.home, opening=0.05, state=SceneState(), repair=False)
    repaired = scene.solve_ik("left", X, shelf=shelf, q_seed=scene.home, opening=0.05, state=SceneState())
    assert body.failure == repaired.failure == SELF_COLLISION
    assert 1 < body.seeds_tried <= 3 + scene.params.ik_restarts <= repaired.seeds_tried


def test_ik_failures_say_what_stopped_them(scene, shelf):
    def left(p):
        return scene.solve_ik("left", top_down_pose(p, 0.0), shelf=shelf, q_seed=scene.home, opening=0.05,
                              state=SceneState())

    # Within the straight arm's reach of the left shoulder, but no posture gets there.
    unsolved = left([0.25, -0.30, 0.80])
    assert not unsolved.success and unsolved.failure == UNSOLVED and "no configuration" in unsolved.reason
    # In front of the torso, low: every posture that reaches it runs the arm into the body.
    body = left([0.05, 0.0, 0.78])
    assert not body.success and body.failure == SELF_COLLISION and "the robot itself" in body.reason


def test_timed_motion_respects_velocity_acceleration_and_jerk_limits(scene, approach):
    arm, moves, motion, _ = approach
    model = scene.model_limits(arm)
    path = motion.path
    assert np.all(np.abs(path.v) <= model.velocity + 1e-9)
    assert np.all(np.abs(path.a) <= model.acceleration + 1e-9)
    assert np.all(np.abs(path.jerk()) <= model.jerk * (1 + 1e-6))
    # Each move within its own share of the limits.
    for move in moves:
        limits = scene.limits(arm, move.share)
        inside = (path.t >= motion.starts[move.name]) & (path.t <= motion.ends[move.name])
        assert np.all(np.abs(path.v[inside]) <= limits.velocity + 1e-9), move.name
        assert np.all(np.abs(path.a[inside]) <= limits.acceleration + 1e-9), move.name
    # It starts at rest at home and ends at rest on the last goal.
    assert path.q[0] == pytest.approx(scene.home[scene.arm_rows(arm)][:7].tolist() + [0.02, 0.02])
    assert path.q[-1] == pytest.approx(moves[-1].goal) and np.allclose(path.v[-1], 0.0)


def test_descend_follows_a_straight_vertical_line(scene, approach):
    arm, _, motion, X_at = approach
    inside = motion.path.t >= motion.starts["descend"]
    rows = scene.arm_rows(arm)
    q = scene.home.copy()
    drift = []
    for q9 in motion.path.q[inside][::10]:
        q[rows] = q9
        p = scene.gripper_pose(arm, q).translation()
        drift.append(np.hypot(*(p[:2] - X_at.translation()[:2])))
    assert max(drift) < 0.008


def test_dense_check_catches_a_trajectory_made_to_collide(scene, approach):
    arm, moves, motion, _ = approach
    batch = scene.arm_batch_validity(arm, scene.home)
    scene.set_state(SceneState(), arm)
    assert first_collision_batch(motion.path.q, batch, step=0.01) is None
    # Put a box where the gripper is half way through the approach.
    k = int(np.searchsorted(motion.path.t, 0.5 * (motion.starts["approach"] + motion.ends["approach"])))
    q = scene.home.copy()
    q[scene.arm_rows(arm)] = motion.path.q[k]
    p = scene.gripper_pose(arm, q).translation()
    box = SceneState((Obstacle("in the way", tuple(p), (0.05, 0.05, 0.05), 0.0),))
    scene.set_state(box, arm)
    hit = first_collision_batch(motion.path.q, batch, step=0.01)
    assert hit is not None and hit <= k
    # Skipping close samples between the path's corners finds it too.
    corners = np.searchsorted(motion.path.t, motion.path.waypoint_times - 1e-9)
    thinned = first_collision_batch(motion.path.q, batch, step=0.01, corners=corners)
    assert thinned is not None and abs(thinned - hit) <= 0.01 / 0.005 * 20
    # Planning with the box in the scene goes around it or says why not; never through it.
    blocked = [Move(m.name, m.goal, box, m.share, plan=m.plan) for m in moves[:2]]
    try:
        around = plan_motion(scene, arm, scene.home, blocked, shelf=ShelfPose.default(scene.scenario), seed=1)
    except PlanningError as err:
        assert err.stage.split(":")[0] in ("path", "check")
    else:
        scene.set_state(box, arm)
        assert first_collision_batch(around.path.q, batch, step=0.01) is None
    # A straight move through the box is refused.
    with pytest.raises(PlanningError, match="path:through"):
        plan_motion(scene, arm, scene.home, [moves[0], Move("through", moves[1].goal, box, 0.8)],
                    shelf=ShelfPose.default(scene.scenario), seed=2)
    scene.set_state(SceneState(), arm)


def test_a_held_object_moves_with_the_hand_in_the_checker(scene, approach):
    arm, _, motion, _ = approach
    q = scene.home.copy()
    q[scene.arm_rows(arm)] = motion.path.q[-1]  # gripper 2.5 cm above the table
    scene.set_state(SceneState(), arm)
    assert scene.is_free(q)
    # A 6 cm tall box hanging below G reaches into the table.
    tall = HeldObject((0.05, 0.04, 0.06), RigidTransform([0.0, 0.0, 0.03]))
    scene.set_state(SceneState(held=tall), arm)
    assert not scene.is_free(q)
    scene.set_state(SceneState(), arm)
    assert scene.is_free(q)


def test_a_line_down_that_strays_must_clear_the_object_it_approaches(scene, shelf):
    # A line down to a grasp is checked without the object grasped (the fingers close
    # around it); where the hand leaves the line, though, it must clear it.
    arm = "right"
    X_pre = top_down_pose([0.36, -0.30, 0.85], math.radians(25))
    X_at = top_down_pose([0.36, -0.30, 0.775], math.radians(25))
    X_side = top_down_pose([0.26, -0.30, 0.85], math.radians(25))
    pre = scene.solve_ik(arm, X_pre, shelf=shelf, q_seed=scene.home, opening=0.06, state=SceneState())
    at = scene.solve_ik(arm, X_at, shelf=shelf, q_seed=pre.q, opening=0.06, state=SceneState())
    side = scene.solve_ik(arm, X_side, shelf=shelf, q_seed=pre.q, opening=0.06, state=SceneState())
    assert pre.success and at.success and side.success
    straight = np.array([_row(scene, arm, q, 0.06) for q in (pre.q, at.q)])
    # Out 10 cm to the side at the pre-grasp's height, back, and down.
    looping = np.array([_row(scene, arm, q, 0.06) for q in (pre.q, side.q, pre.q, at.q)])
    # The object under the grasp, its box (with the estimate's margins) reaching into the
    # open fingers there.
    under = Obstacle("grasped", (0.36, -0.30, 0.765), (0.03, 0.08, 0.03), math.radians(25))
    scene.set_state(SceneState((under,)), arm)
    assert not scene.is_free(at.q)
    aside = Obstacle("grasped", (0.26, -0.30, 0.84), (0.08, 0.08, 0.03), 0.0)
    check = dict(state=SceneState(), target=under)
    assert strays_into(scene, arm, scene.home, straight, X_pre, X_at, **check) is None
    # The detour, in free space: allowed.
    assert strays_into(scene, arm, scene.home, looping, X_pre, X_at, **check) is None
    # The same detour through the object: refused, with how far it strayed.
    reason = strays_into(scene, arm, scene.home, looping, X_pre, X_at, state=SceneState(), target=aside)
    assert reason is not None and "strays" in reason and "meets the object it approaches" in reason
    scene.set_state(SceneState(), arm)
