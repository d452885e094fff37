"""The arms track commanded joint trajectories, and a gripper closed on each kind of
object holds it while the arm lifts it 10 cm (friction grasp, no welding)."""

import math

import numpy as np
import pytest
from pydrake.trajectories import PiecewisePolynomial

from executor.motion.ik import GraspIk, top_down_pose
from executor.world.diagram import build_world
from executor.world.layout import Layout
from executor.world.scenario import SCENARIOS_DIR, load_scenario
from executor.world.tasks import ShelfPose

SMALL = SCENARIOS_DIR / "test_small.scenario.yaml"
# Pads are 2.5 cm tall around G; keep their lower edge this far above the table.
PAD_HALF_HEIGHT = 0.0125
PAD_CLEARANCE = 0.006


@pytest.fixture(scope="module")
def scenario():
    return load_scenario(SMALL)


@pytest.fixture(scope="module")
def world(scenario):
    return build_world(scenario)


@pytest.fixture(scope="module")
def ik(scenario):
    return GraspIk(scenario, min_distance=0.003)


def smooth_path(waypoints: list[np.ndarray], durations: list[float], t0: float, dt: float = 0.01) -> PiecewisePolynomial:
    """Rest-to-rest quintic blends between waypoints, sampled into a cubic Hermite spline."""
    times, values, rates = [], [], []
    t = t0
    for a, b, T in zip(waypoints[:-1], waypoints[1:], durations):
        for tau in np.arange(0.0, 1.0, dt / T):
            s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
            ds = (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / T
            times.append(t + tau * T)
            values.append(a + s * (b - a))
            rates.append(ds * (b - a))
        t += T
    times.append(t)
    values.append(waypoints[-1])
    rates.append(np.zeros_like(waypoints[-1]))
    return PiecewisePolynomial.CubicHermite(np.array(times), np.array(values).T, np.array(rates).T)


def test_command_source_holds_home_without_a_trajectory(world):
    context = world.create_context()
    desired = world.command_source.desired_state(context)
    n = len(world.command_names)
    assert desired.shape == (2 * n,)
    np.testing.assert_allclose(desired[:n], world.home_positions())
    np.testing.assert_allclose(desired[n:], 0.0)


def test_arm_tracks_a_commanded_trajectory_within_0_01_rad(scenario):
    # The default 2 ms step: at 5 ms the one-step lag of the sampled command alone costs
    # about 0.005 rad at 1 rad/s.
    world = build_world(scenario, time_step=0.002)
    context = world.create_context()
    simulator = world.make_simulator(context)
    worst = {}
    for arm in world.arms:
        rows = world.command_rows(arm)
        home = world.home_positions()[rows]
        # A large motion in free space beside and behind the body, every joint moving.
        away = home + np.array([-0.5, 0.5, 0.6, 1.2, 0.8, -0.6, 0.9, 0.0, 0.0])
        t0 = context.get_time()
        trajectory = smooth_path([home, away, home], [1.2, 1.2], t0)
        world.set_trajectory(context, trajectory, arm=arm)
        errors = []
        arm_rows = rows[:7]
        while context.get_time() < trajectory.end_time() + 0.2:
            simulator.AdvanceTo(context.get_time() + 0.01)
            q = world.robot_positions(context)
            q_desired = trajectory.value(min(context.get_time(), trajectory.end_time())).ravel()[:7]
            errors.append(np.abs(q[arm_rows] - q_desired).max())
        worst[arm] = max(errors)
        # It got there and back: the motion really happened.
        assert np.abs(world.robot_positions(context)[arm_rows] - home[:7]).max() < 0.01
    print(f"max tracking error (rad): {worst}")
    assert all(e < 0.01 for e in worst.values()), worst


def _grasp_height(scenario, kind_name, X_WO) -> float:
    kind = scenario.kinds[kind_name]
    top = X_WO[2, 3] + 0.5 * kind.size[2]
    bottom = X_WO[2, 3] - 0.5 * kind.size[2]
    centre = 0.5 * (top + bottom)
    return max(centre, bottom + PAD_HALF_HEIGHT + PAD_CLEARANCE)


def _vertical_waypoints(ik, arm, p_start, p_end, yaw, q_seed, opening, shelf, n=5):
    qs, q = [], q_seed
    for s in np.linspace(0.0, 1.0, n):
        p = (1 - s) * np.asarray(p_start) + s * np.asarray(p_end)
        result = ik.solve(arm, top_down_pose(p, yaw), q_seed=q, opening=opening, shelf_pose=shelf)
        assert result.success, f"IK at {p}: {result.reason}"
        q = result.q
        qs.append(q)
    return qs


@pytest.mark.parametrize("name", ["teabag_green", "marker_blue", "pill_bottle_orange", "book_red"])
def test_gripper_holds_each_kind_of_object_when_lifting_it_10_cm(world, scenario, ik, name):
    arm = "right"
    spec = scenario.object(name)
    kind = scenario.kinds[spec.kind]
    shelf = ShelfPose.default(scenario)
    yaw = math.radians(20.0)
    X_WO = np.eye(4)
    X_WO[:2, :2] = [[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]]
    X_WO[:3, 3] = [0.36, -0.32, scenario.table.top_z + 0.5 * kind.size[2]]
    layout = Layout(shelf, {name: X_WO}, {name: "table"})
    context = world.create_context()
    world.apply_layout(context, layout)

    # Grasp across the object's y (its narrow side), so the grasp's x_G is along O's x.
    width = kind.size[1]
    opening = min(width + 0.03, 0.10)
    z_grasp = _grasp_height(scenario, spec.kind, X_WO)
    p_grasp = np.array([X_WO[0, 3], X_WO[1, 3], z_grasp])
    p_pre = p_grasp + [0.0, 0.0, 0.08]
    p_lift = p_grasp + [0.0, 0.0, 0.10]
    pre = ik.solve(arm, top_down_pose(p_pre, yaw), opening=opening, shelf_pose=shelf)
    assert pre.success, pre.reason
    down = _vertical_waypoints(ik, arm, p_pre, p_grasp, yaw, pre.q, opening, shelf)
    up = _vertical_waypoints(ik, arm, p_grasp, p_lift, yaw, down[-1], opening, shelf)

    rows = world.command_rows(arm)
    fingers = rows[7:]
    world.set_robot_positions(context, pre.q)
    simulator = world.make_simulator(context)
    # The arm's 7 joints then its 2 fingers, as World.set_trajectory(arm=...) expects.
    squeeze = 0.005
    closed = 0.5 * width - squeeze

    def row(q, finger):
        return np.concatenate([q[rows[:7]], [finger, finger]])

    open_ = 0.5 * opening
    waypoints = [row(q, open_) for q in down] + [row(down[-1], closed)] + [row(q, closed) for q in up[1:]]
    durations = [0.3] * (len(down) - 1) + [0.5] + [0.3] * (len(up) - 1)
    t0 = context.get_time() + 0.1
    trajectory = smooth_path(waypoints, durations, t0)
    world.set_trajectory(context, trajectory, arm=arm)
    G = world.gripper_frame(arm)
    plant_context = world.plant.GetMyContextFromRoot(context)

    t_closed = t0 + sum(durations[: len(down)]) + 0.05
    simulator.AdvanceTo(t_closed)
    X_GO_closed = G.CalcPoseInWorld(plant_context).inverse() @ world.object_poses(context)[name]
    simulator.AdvanceTo(trajectory.end_time() + 0.5)
    X_WO_end = world.object_poses(context)[name]
    X_GO_end = G.CalcPoseInWorld(plant_context).inverse() @ X_WO_end
    lifted = X_WO_end.translation()[2] - X_WO[2, 3]
    slip = np.linalg.norm(X_GO_end.translation() - X_GO_closed.translation())
    print(f"{name}: lifted {lifted * 1000:.1f} mm, slipped {slip * 1000:.1f} mm in the hand")
    assert lifted > 0.09, f"{name} rose only {lifted:.3f} m"
    assert slip < 0.01, f"{name} slipped {slip:.3f} m in the hand"
    # Ensure the fingers really closed on the object rather than fully shut beside it.
    q_fingers = world.robot_positions(context)[fingers]
    assert np.all(q_fingers > closed + 0.5 * squeeze), q_fingers
