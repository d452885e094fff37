"""Drake's kinematic trajectory optimisation on the planning scene, for comparison only.

The product plans paths with OMPL's RRTConnect (executor.motion.planning, docs/design.md §8). `make bench`
compares it on the same queries with `KinematicTrajectoryOptimization` (KTO): a B-spline
of the checker plant's positions with the moving arm's joints free and everything else
(the other arm, the fingers, the shelf's planar joint) held by equal bounds, position and
velocity bounds, a duration and a path-length cost, rest at both ends, and Drake's
`MinimumDistanceLowerBoundConstraint` built on the scene's collision checker (so the
perceived objects and a held object count) at evenly spaced path parameters. It starts
from the straight line between the ends and is solved by SNOPT.

KTO is local and checks collisions only at its samples; `path_clearance` measures what
the result really keeps, on a dense check of the path.
"""

import dataclasses
import time

import numpy as np
import numpy.typing as npt
from pydrake.math import BsplineBasis, KnotVectorType
from pydrake.multibody.inverse_kinematics import MinimumDistanceLowerBoundConstraint
from pydrake.planning import KinematicTrajectoryOptimization, RobotCollisionType
from pydrake.solvers import SnoptSolver, SolverOptions
from pydrake.trajectories import BsplineTrajectory

from executor.motion.planning import densify
from executor.motion.scene import PlanningScene

FloatArray = npt.NDArray[np.float64]


@dataclasses.dataclass(frozen=True)
class KtoParams:
    """Parameters of the trajectory optimisation.

    Attributes:
        control_points: B-spline control points (cubic B-spline).
        min_distance: lower bound (m) on the checker's padded signed distance at each
            sample, so the geometric clearance asked for is this plus the checker's padding.
        samples: path parameters in (0, 1) at which the distance constraint is imposed.
        influence: distance (m) above `min_distance` within which pairs of geometries
            count in the constraint.
        max_duration: longest duration (s) the optimiser may choose.
        iterations: SNOPT's major iterations limit (SNOPT's "Time limit" option is not
            honoured by the bundled SNOPT: a solve with a 1 s limit ran for 437 s).
    """

    control_points: int = 12
    min_distance: float = 0.005
    samples: int = 40
    influence: float = 0.02
    max_duration: float = 10.0
    iterations: int = 300

    def __post_init__(self) -> None:
        if self.control_points < 4:
            raise ValueError(f"control_points={self.control_points!r} must be >= 4 (a cubic B-spline)")
        if self.samples < 1:
            raise ValueError(f"samples={self.samples!r} must be >= 1")
        if not self.influence > 0:
            raise ValueError(f"influence={self.influence!r} must be > 0")


@dataclasses.dataclass(frozen=True, eq=False)
class KtoResult:
    """The outcome of one optimisation.

    Attributes:
        success: whether SNOPT reported success (every constraint met at its samples).
        path: the optimised path of the arm's 9 rows sampled at most `step` apart per
            joint, shape (k, 9), from start to goal; None when the solve failed.
        duration: the trajectory's duration (s) under the velocity bounds (nan on failure).
        solve_s: wall seconds of building and solving the program.
        solver_status: the solution result and SNOPT's exit code, for people.
    """

    success: bool
    path: FloatArray | None
    duration: float
    solve_s: float
    solver_status: str


def plan_kto(
    scene: PlanningScene,
    arm: str,
    q_base: npt.ArrayLike,
    q_start: npt.ArrayLike,
    q_goal: npt.ArrayLike,
    *,
    velocity: npt.ArrayLike,
    params: KtoParams = KtoParams(),
    step: float = 0.01,
) -> KtoResult:
    """Optimise a trajectory of `arm`'s 7 joints from `q_start` to `q_goal` in the scene's
    current state (obstacles, held object), the fingers held at `q_start`'s.

    Args:
        scene: the planning scene, its state set for the move (`PlanningScene.set_state`).
        arm: the arm that moves.
        q_base: the robot's positions (18, ordered as command_names): where the rest of
            the robot stays.
        q_start, q_goal: the arm's 9 rows (7 joints, 2 fingers) at the ends.
        velocity: the 7 joints' velocity limits (rad/s).
        params: optimisation parameters.
        step: joint step of the returned path's samples.
    """
    t0 = time.perf_counter()
    plant = scene.plant
    rows = scene.arm_rows(arm)
    index = np.array(
        [plant.GetJointByName(scene.command_names[r], scene.models.robot).position_start() for r in rows],
        dtype=np.int64,
    )
    a9, b9 = np.asarray(q_start, dtype=np.float64), np.asarray(q_goal, dtype=np.float64)
    base = np.asarray(q_base, dtype=np.float64).copy()
    base[rows] = a9
    q_a = scene.full_configuration(base)
    q_b = q_a.copy()
    q_b[index[:7]] = b9[:7]
    n = len(q_a)
    moving = np.zeros(n, dtype=bool)
    moving[index[:7]] = True
    lower = np.where(moving, plant.GetPositionLowerLimits(), q_a)
    upper = np.where(moving, plant.GetPositionUpperLimits(), q_a)
    v_max = np.zeros(n)
    v_max[index[:7]] = np.asarray(velocity, dtype=np.float64)[:7]

    trajopt = KinematicTrajectoryOptimization(n, params.control_points, spline_order=4)
    prog = trajopt.get_mutable_prog()
    trajopt.AddDurationCost(1.0)
    trajopt.AddPathLengthCost(1.0)
    trajopt.AddPositionBounds(lower, upper)
    trajopt.AddVelocityBounds(-v_max, v_max)
    trajopt.AddDurationConstraint(0.05, params.max_duration)
    trajopt.AddPathPositionConstraint(q_a, q_a, 0.0)
    trajopt.AddPathPositionConstraint(q_b, q_b, 1.0)
    trajopt.AddPathVelocityConstraint(np.zeros(n), np.zeros(n), 0.0)
    trajopt.AddPathVelocityConstraint(np.zeros(n), np.zeros(n), 1.0)
    # The straight line, at a duration the velocity bounds allow.
    guess_duration = float(np.max(np.abs(q_b - q_a)[moving] / v_max[moving])) * 1.5 + 0.1
    control = np.linspace(q_a, q_b, params.control_points).T
    basis = BsplineBasis(4, params.control_points, KnotVectorType.kClampedUniform, 0.0, guess_duration)
    trajopt.SetInitialGuess(BsplineTrajectory(basis, [control[:, [k]] for k in range(params.control_points)]))
    context = scene.checker.MakeStandaloneModelContext()
    constraint = MinimumDistanceLowerBoundConstraint(scene.checker, params.min_distance, context, None,
                                                     params.influence)
    for s in np.linspace(0.0, 1.0, params.samples + 2)[1:-1]:
        trajopt.AddPathPositionConstraint(constraint, float(s))
    solver = SnoptSolver()
    options = SolverOptions()
    options.SetOption(solver.solver_id(), "Major iterations limit", params.iterations)
    result = solver.Solve(prog, None, options)
    status = f"{result.get_solution_result().name} (SNOPT info {result.get_solver_details().info})"
    if not result.is_success():
        return KtoResult(False, None, float("nan"), time.perf_counter() - t0, status)
    trajectory = trajopt.ReconstructTrajectory(result)
    times = np.linspace(trajectory.start_time(), trajectory.end_time(), 400)
    Q = np.array([trajectory.value(t)[:, 0] for t in times])[:, index]
    Q[:, 7:] = a9[7:]
    Q[0], Q[-1] = a9, np.concatenate([b9[:7], a9[7:]])
    path, _ = densify(Q, step=step)
    return KtoResult(True, path, float(trajectory.end_time() - trajectory.start_time()), time.perf_counter() - t0,
                     status)


def path_clearance(
    scene: PlanningScene, arm: str, q_base: npt.ArrayLike, path: npt.ArrayLike, *, step: float = 0.01,
    influence: float = 0.1,
) -> float:
    """The least geometric distance (m) between the moving arm (with a held object) and
    anything it may collide with, along a path of `arm`'s 9 rows checked at points at
    most `step` apart per joint; negative for penetration.

    Pairs that do not involve the arm's bodies (the other arm and the torso, say) do not
    move and are left out. The checker's padding is added back to its padded distances.
    `influence` when nothing comes closer than it.
    """
    points, _ = densify(np.asarray(path, dtype=np.float64), step=step)
    rows = scene.arm_rows(arm)
    plant = scene.plant
    joints = [plant.GetJointByName(scene.command_names[r], scene.models.robot).index() for r in rows]
    moving = {int(b) for b in plant.GetBodiesKinematicallyAffectedBy(joints)}
    env_padding = scene.checker.MaybeGetUniformRobotEnvironmentPadding()
    self_padding = scene.checker.MaybeGetUniformRobotRobotPadding()
    if env_padding is None or self_padding is None:
        raise ValueError("path_clearance needs the checker's paddings to be uniform")
    q = np.asarray(q_base, dtype=np.float64).copy()
    least = influence
    for point in points:
        q[rows] = point
        clearance = scene.checker.CalcRobotClearance(scene.full_configuration(q), influence)
        for distance, robot, other, kind in zip(clearance.distances(), clearance.robot_indices(),
                                                clearance.other_indices(), clearance.collision_types()):
            if int(robot) not in moving and int(other) not in moving:
                continue
            padding = self_padding if kind == RobotCollisionType.kSelfCollision else env_padding
            least = min(least, float(distance) + padding)
    return least


__all__ = ["KtoParams", "KtoResult", "path_clearance", "plan_kto"]
