"""The closed-form IK of the humanoid's arms (executor.motion.arm_ik) against the plant's own
kinematics: every solution reaches the pose within the limits, and the posture a pose was
made from is among them."""

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from executor.motion.arm_ik import SphericalArm, _meeting_point
from executor.motion.ik import top_down_pose
from executor.motion.params import MotionParams
from executor.motion.scene import PlanningScene
from executor.world.models import ARM_JOINTS
from executor.world.scenario import load_scenario


@pytest.fixture(scope="module")
def scene():
    return PlanningScene(load_scenario(), seed=0)


def _arm(scene, arm, joints=ARM_JOINTS):
    return SphericalArm.from_plant(
        scene.plant, scene._zero_context, [scene.plant.GetJointByName(f"{arm}_{j}", scene.models.robot) for j in joints],
        scene.plant.GetFrameByName(f"{arm}_tool", scene.models.robot))


@pytest.mark.parametrize("arm", ["left", "right"])
def test_the_humanoids_arm_is_spherical_and_its_forward_kinematics_is_the_plants(scene, arm):
    kinematics = _arm(scene, arm)
    assert kinematics is not None
    np.testing.assert_allclose(kinematics.p_WS, scene.shoulder(arm), atol=1e-12)
    rng = np.random.default_rng(3)
    rows = scene.arm_rows(arm)[:7]
    for _ in range(10):
        q = scene.home.copy()
        q[rows] = rng.uniform(kinematics.lower, kinematics.upper)
        R, p = kinematics.forward(q[rows])
        X = scene.gripper_pose(arm, q)
        np.testing.assert_allclose(R[0], X.rotation().matrix(), atol=1e-9)
        np.testing.assert_allclose(p[0], X.translation(), atol=1e-9)


def test_a_chain_that_is_not_a_spherical_arm_is_refused(scene):
    # The elbow where the shoulder's yaw should be: not a serial chain in that order.
    swapped = ("shoulder_pitch", "shoulder_roll", "elbow", "shoulder_yaw", "wrist_yaw", "wrist_pitch", "wrist_roll")
    assert _arm(scene, "left", swapped) is None
    assert _arm(scene, "left", ARM_JOINTS[:6]) is None
    # Axes that do not meet: two parallel lines 5 cm apart and a third across them.
    axes = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    points = np.array([[0.0, 0.0, 0.0], [0.05, 0.0, 0.0], [0.0, 0.0, 0.0]])
    assert _meeting_point(axes, points) is None
    np.testing.assert_allclose(_meeting_point(axes[[0, 2]], points[[0, 2]]), [0.0, 0.0, 0.0], atol=1e-12)


@pytest.fixture(scope="module")
def left(scene):
    return _arm(scene, "left")


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(0.0, 1.0), min_size=7, max_size=7))
def test_every_solution_reaches_the_pose_within_the_limits_and_the_posture_it_came_from_is_one(left, shares):
    q = left.lower + np.asarray(shares) * (left.upper - left.lower)
    # Away from the singular postures, where a family of solutions has one posture's place:
    # the arm straight, the shoulder's roll at a quarter turn (pitch and yaw about one
    # line), the wrist straight (its yaw and roll about one line).
    assume(q[3] > 0.05 and abs(abs(q[1]) - math.pi / 2) > 0.05 and abs(q[5]) > 0.05)
    R, p = left.forward(q)
    solutions = left.solve(R[0], p[0], swivels=12, references=q)
    assert len(solutions) > 0
    assert np.all(solutions >= left.lower) and np.all(solutions <= left.upper)
    R_all, p_all = left.forward(solutions)
    np.testing.assert_allclose(R_all, np.broadcast_to(R[0], R_all.shape), atol=1e-6)
    np.testing.assert_allclose(p_all, np.broadcast_to(p[0], p_all.shape), atol=1e-6)
    # The reference's own swivel is solved exactly: its posture comes back.
    assert np.abs(solutions - q).max(axis=1).min() < 1e-6


def test_the_swivel_grid_swings_the_elbow_round_the_shoulder_to_wrist_line(left):
    X = top_down_pose([0.35, 0.25, 0.80], 0.3)
    solutions = left.solve(X.rotation().matrix(), X.translation(), swivels=36)
    # The elbow's position (after the shoulder's three joints) differs from solution to
    # solution by a turn about the line from the shoulder to the wrist centre, at a fixed
    # distance from it.
    elbows = []
    for q in solutions:
        R = np.eye(3)
        for i in range(3):
            R = R @ left._rot(i, q[i : i + 1])[0]
        elbows.append(left.p_WS + R @ (left.points[3] - left.p_WS))
    wrist = X.translation() + X.rotation().matrix() @ (left.R_WT0.T @ (left.p_WC - left.p_WT0))
    axis = (wrist - left.p_WS) / np.linalg.norm(wrist - left.p_WS)
    offsets = np.array(elbows) - left.p_WS
    radii = np.linalg.norm(offsets - np.outer(offsets @ axis, axis), axis=1)
    assert len(solutions) >= 8
    np.testing.assert_allclose(radii, radii[0], atol=1e-9)
    # More than a few distinct swivels are within the limits for a pose in front of the arm.
    assert len(np.unique(np.round(offsets, 4), axis=0)) >= 6


def test_a_pose_beyond_the_straight_arm_has_no_solution(left):
    X = top_down_pose([1.2, 0.2, 0.80], 0.0)
    assert left.solve(X.rotation().matrix(), X.translation(), swivels=36).shape == (0, 7)


def test_the_ik_method_is_validated():
    with pytest.raises(ValueError, match="ik='analytic'"):
        MotionParams(ik="analytic")
    with pytest.raises(ValueError, match="ik_swivels=0"):
        MotionParams(ik_swivels=0)
