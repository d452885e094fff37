"""Reachability: top-down grasps over the task regions solve by IK for at least one arm."""

import math

import numpy as np
import pytest

from executor.motion.ik import GraspIk, top_down_pose
from executor.world.scenario import load_scenario
from executor.world.tasks import ShelfPose, region

# Grasp yaws tried at each point, in order; the gripper is symmetric (x and x + 180 deg).
YAWS = (0.0, math.pi / 2, math.pi / 4, -math.pi / 4)
# Grid points keep the distance from the table's edge and the shelf that the centre of the
# smallest object keeps in a layout.
INSET = 0.03
# The gripper frame G sits 2 cm above the support surface (a flat object's grasp height).
GRASP_HEIGHT = 0.02


@pytest.fixture(scope="module")
def scenario():
    return load_scenario()


@pytest.fixture(scope="module")
def ik(scenario):
    return GraspIk(scenario, random_restarts=2)


def grid_points(scenario, shelf: ShelfPose, step: float = 0.05) -> list[np.ndarray]:
    points = []
    for name in ("table_left", "table_right"):
        area = region(name, scenario, shelf)
        lo, hi = area.bounds()
        xs = np.arange(lo[0] + INSET, hi[0] - INSET + 1e-9, step)
        ys = np.arange(lo[1] + INSET, hi[1] - INSET + 1e-9, step)
        P = np.array([[x, y] for x in xs for y in ys])
        P = P[np.asarray(area.signed_distance(P)) >= INSET]
        points += [np.r_[p, scenario.table.top_z + GRASP_HEIGHT] for p in P]
    hx, hy = 0.5 * np.asarray(scenario.shelf.size) - INSET
    S = np.array([[x, y] for x in np.linspace(-hx, hx, 4) for y in np.linspace(-hy, hy, 5)])
    points += [np.r_[p, scenario.shelf_z() + GRASP_HEIGHT] for p in shelf.to_world(S)]
    return points


@pytest.mark.parametrize("shelf_index", [0, 1])
def test_top_down_grasps_reach_95_percent_of_the_task_regions(scenario, ik, shelf_index):
    shelves = [ShelfPose.default(scenario), ShelfPose(0.36, 0.05, math.radians(20.0))]
    shelf = shelves[shelf_index]
    points = grid_points(scenario, shelf)
    reached, missed = 0, []
    for p in points:
        if any(ik.solve_any_arm(top_down_pose(p, yaw), shelf_pose=shelf).success for yaw in YAWS):
            reached += 1
        else:
            missed.append(np.round(p, 3).tolist())
    rate = reached / len(points)
    print(f"shelf {shelf}: {reached}/{len(points)} = {rate:.1%} reached; missed {missed}")
    assert len(points) > 60
    assert rate >= 0.95


def test_ik_solution_puts_the_gripper_at_the_pose(scenario, ik):
    X_WG = top_down_pose([0.40, -0.30, 0.77], math.radians(30))
    result = ik.solve("right", X_WG)
    assert result.success, result.reason
    plant, context = ik.plant, ik.plant.GetMyContextFromRoot(ik.context)
    X = plant.GetFrameByName("right_tool").CalcPoseInWorld(context)
    assert np.abs(X.translation() - X_WG.translation()).max() <= 0.002 + 1e-6
    z_G = X.rotation().matrix()[:, 2]
    assert np.degrees(np.arccos(np.clip(-z_G[2], -1, 1))) < 1.5
    # The fingers close along y_G, which is along the requested line (either way round).
    y_G, y_wanted = X.rotation().matrix()[:, 1], X_WG.rotation().matrix()[:, 1]
    assert abs(abs(y_G @ y_wanted) - 1) < 1e-3
    assert result.q.shape == (18,)


def test_ik_failure_says_why(scenario, ik):
    far = ik.solve("left", top_down_pose([1.2, 0.2, 0.77], 0.0))
    assert not far.success and far.q is None and "out of reach" in far.reason
    inside_shelf = ik.solve("left", top_down_pose([0.34, 0.0, 0.80], 0.0))
    assert not inside_shelf.success and "clearance" in inside_shelf.reason


@pytest.fixture(scope="module")
def edge_of_reach():
    """T1's scene of seed 5 and its red marker, which lies at (0.44, -0.35): the execution,
    the marker as perception saw it, the shelf and the robot's start."""
    from executor.execution.params import ExecutionParams
    from executor.execution.perceive import object_estimates, perceive, shelf_of, truth_names
    from executor.execution.state import open_execution
    from executor.experiments.evaluation import scene_layout
    from executor.motion.scene import PlanningScene
    from executor.world.diagram import build_world
    from tests.executor.goal_fixtures import ground_truth_goal_fixture

    scenario = load_scenario()
    world = build_world(scenario, time_step=0.005)
    goal = ground_truth_goal_fixture(world, "T1", seed=1)
    context = world.create_context()
    world.apply_layout(context, scene_layout(scenario, "T1", 5)[0])
    run = open_execution(world, context, goal, "T1", seed=5, params=ExecutionParams(),
                         scene=PlanningScene(scenario, seed=5), replay=None)
    state = perceive(run)
    shelf = shelf_of(run, state)
    names = {name: belief_id for belief_id, name in truth_names(run, state).items()}
    estimate = object_estimates(run, state, shelf)[names["marker_red"]]
    q_start = world.command_source.desired_state(context)[: len(run.q_home)]
    return run, estimate, shelf, q_start


def test_an_object_at_the_edge_of_reach_is_grasped_by_the_arm_that_reaches_it(edge_of_reach):
    """The right arm's posture found for the marker's pre-grasp has no way down to the
    grasp. The grasp pose is then searched on its own, and the pre-grasp from it: the right
    arm takes it."""
    from executor.execution.grasp import arm_options
    from executor.motion.grasping import grasp_candidates

    run, estimate, shelf, q_start = edge_of_reach
    assert estimate.p_W == pytest.approx((0.443, -0.348), abs=0.01)
    options = arm_options(run, estimate, grasp_candidates(estimate, run.params.grasp), shelf, q_start, (), set())
    assert "right" in {o.arm for o in options}


def test_the_wrist_roll_takes_up_a_top_down_poses_yaw(scenario):
    # Why an arm that reaches no pre-grasp at a position is not asked its other yaws there:
    # turning the last joint (over more than half a turn either way, and the hand is
    # symmetric) keeps the gripper frame's origin and its approach axis.
    from executor.motion.scene import PlanningScene

    scene = PlanningScene(scenario)
    rng = np.random.default_rng(0)
    for arm in scenario.robot.arms:
        rows = scene.arm_rows(arm)
        roll = rows[6]
        assert scene.upper[roll] - scene.lower[roll] > math.pi
        for _ in range(5):
            q = scene.home.copy()
            q[rows[:7]] = rng.uniform(scene.lower[rows[:7]], scene.upper[rows[:7]])
            turned = q.copy()
            turned[roll] = rng.uniform(scene.lower[roll], scene.upper[roll])
            X, X_turned = scene.gripper_pose(arm, q), scene.gripper_pose(arm, turned)
            assert np.allclose(X.translation(), X_turned.translation(), atol=1e-9)
            assert np.allclose(X.rotation().matrix()[:, 2], X_turned.rotation().matrix()[:, 2], atol=1e-9)


def test_an_arm_is_not_asked_again_where_it_reaches_no_pre_grasp(edge_of_reach, monkeypatch):
    # The marker is out of the left arm's reach: of its grasps (yaws at a few positions),
    # the left arm's pre-grasp is solved once per position, not once per grasp.
    from executor.execution.grasp import arm_options
    from executor.motion.grasping import grasp_candidates

    run, estimate, shelf, q_start = edge_of_reach
    grasps = grasp_candidates(estimate, run.params.grasp)
    pre_grasps = {tuple(np.round(g.pregrasp(run.params.grasp).translation(), 3)) for g in grasps}
    assert len(pre_grasps) < len(grasps)
    asked = []
    solve_ik = run.scene.solve_ik

    def counted(arm, X_WG, **kwargs):
        result = solve_ik(arm, X_WG, **kwargs)
        if arm == "left":
            asked.append((tuple(np.round(X_WG.translation(), 3)), result.failure))
        return result

    monkeypatch.setattr(run.scene, "solve_ik", counted)
    options = arm_options(run, estimate, grasps, shelf, q_start, (), set())
    assert "left" not in {o.arm for o in options}
    positions = [p for p, _ in asked]
    assert asked and all(failure in ("unsolved", "beyond_reach") for _, failure in asked)
    assert len(positions) == len(set(positions)) <= len(pre_grasps)
