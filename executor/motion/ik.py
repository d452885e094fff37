"""Key-pose inverse kinematics for top-down grasps with either arm.

`GraspIk` builds a planning copy of the scene once (robot, floor, table and the shelf on its
planar joint; no objects) and solves, per query, Drake's InverseKinematics for one arm's
gripper frame G: a position, a top-down orientation (z_G pointing down) with the fingers
closing along a given horizontal direction, a minimum distance between the robot and the
fixtures (and itself), from several seeds (the given one, home, a reaching posture, then
seeded random restarts). The parallel-jaw gripper is symmetric, so by default a grasp and
the same grasp turned by 180 degrees about z_G are equally good.

Top-down grasp convention: `top_down_rotation(yaw)` = RotZ(yaw) * RotX(pi): z_G = -z_W, x_G
is the horizontal direction at angle `yaw`, and the fingers close along y_G, i.e.
perpendicular to x_G. To grasp across a blob whose major axis is at angle a, use yaw = a.
"""

import dataclasses
import math

import numpy as np
import numpy.typing as npt
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.planning import RobotDiagramBuilder
from pydrake.solvers import Solve
from pydrake.systems.framework import Context

from executor.world.scenario import Scenario
from executor.world.tasks import ShelfPose
from executor.world.models import ARM_JOINTS, FINGER_JOINTS, add_scene_models, exclude_shelf_table_collisions

FloatArray = npt.NDArray[np.float64]


def top_down_rotation(yaw: float) -> RotationMatrix:
    """R_WG of a top-down grasp: approach straight down, x_G at angle `yaw` about z_W."""
    return RotationMatrix.MakeZRotation(yaw) @ RotationMatrix.MakeXRotation(math.pi)


def top_down_pose(p_WG: npt.ArrayLike, yaw: float) -> RigidTransform:
    """X_WG of a top-down grasp at position `p_WG` (see `top_down_rotation`)."""
    return RigidTransform(top_down_rotation(yaw), np.asarray(p_WG, dtype=np.float64))


# Why an IK query failed (`IkResult.failure`): the wrist cannot get that far from the
# shoulder; no initial guess converged to the pose; every configuration found that meets
# it collides with an obstacle or fixture; or with the robot's own body.
BEYOND_REACH, UNSOLVED, COLLIDES, SELF_COLLISION = "beyond_reach", "unsolved", "collides", "self_collision"


@dataclasses.dataclass(frozen=True)
class IkResult:
    """The outcome of one IK query.

    Attributes:
        success: whether a configuration meets every constraint.
        arm: the arm solved for.
        q: the robot's positions (ordered as `GraspIk.command_names`, i.e. as
            `World.command_names`) when successful, else None.
        reason: why it failed, in words (empty on success).
        seeds_tried: how many initial guesses were solved from (numerical IK), or how many
            solutions were checked against the scene (closed form).
        failure: why it failed, as one of BEYOND_REACH, UNSOLVED, COLLIDES and
            SELF_COLLISION (empty on success).
    """

    success: bool
    arm: str
    q: FloatArray | None
    reason: str = ""
    seeds_tried: int = 0
    failure: str = ""


class GraspIk:
    """Top-down key-pose IK on a planning copy of a scenario's robot and fixtures.

    Args:
        scenario: the world.
        min_distance: least distance (m) between any robot geometry and the fixtures or
            the robot's other links, at the solution.
        random_restarts: random initial guesses tried after the fixed ones.
        seed: seed of the random restarts (each query starts the same generator afresh,
            so a query's answer does not depend on earlier queries).
    """

    def __init__(self, scenario: Scenario, *, min_distance: float = 0.005, random_restarts: int = 8, seed: int = 0) -> None:
        self.scenario = scenario
        self.min_distance = min_distance
        self.random_restarts = random_restarts
        self.seed = seed
        builder = RobotDiagramBuilder(time_step=0.0)
        # Robot and fixtures only: objects are the execution's business (attach or weld them).
        self.models = add_scene_models(builder.plant(), scenario, objects=False)
        builder.plant().Finalize()
        exclude_shelf_table_collisions(builder.plant(), builder.scene_graph(), self.models)
        self.diagram = builder.Build()
        self.plant = self.diagram.plant()
        self._context = self.diagram.CreateDefaultContext()
        self._plant_context = self.plant.GetMyMutableContextFromRoot(self._context)
        robot = self.models.robot
        self.command_names = [
            self.plant.get_joint_actuator(i).joint().name() for i in self.plant.GetJointActuatorIndices(robot)
        ]
        self._q_index = np.array(
            [self.plant.GetJointByName(n, robot).position_start() for n in self.command_names], dtype=np.int64
        )
        self._lower = self.plant.GetPositionLowerLimits()
        self._upper = self.plant.GetPositionUpperLimits()
        self.home = np.array([scenario.robot.home.get(n, 0.0) for n in self.command_names])

    @property
    def context(self) -> Context:
        """The planning diagram's context (its plant holds the last query's solution)."""
        return self._context

    def arm_rows(self, arm: str, *, fingers: bool = False) -> npt.NDArray[np.int64]:
        """Indices into `command_names` of the arm's 7 joints (and its 2 fingers)."""
        if arm not in self.scenario.robot.arms:
            raise ValueError(f"unknown arm {arm!r}; arms: {self.scenario.robot.arms}")
        names = [f"{arm}_{j}" for j in ARM_JOINTS] + ([f"{arm}_{j}" for j in FINGER_JOINTS] if fingers else [])
        return np.array([self.command_names.index(n) for n in names], dtype=np.int64)

    def reach(self, arm: str) -> float:
        """Distance (m) from the shoulder to the wrist centre with the arm straight."""
        p_S = self._joint_origin(f"{arm}_shoulder_pitch")
        p_E = self._joint_origin(f"{arm}_elbow")
        p_W = self._joint_origin(f"{arm}_wrist_pitch")
        return float(np.linalg.norm(p_E - p_S) + np.linalg.norm(p_W - p_E))

    def solve(
        self,
        arm: str,
        X_WG: RigidTransform,
        *,
        shelf_pose: ShelfPose | None = None,
        q_seed: npt.ArrayLike | None = None,
        opening: float = 0.08,
        symmetric: bool = True,
        position_tolerance: float = 0.002,
        orientation_tolerance: float = 0.02,
    ) -> IkResult:
        """Find joint positions that put `arm`'s gripper frame G at X_WG.

        Args:
            arm: "left" or "right".
            X_WG: the desired gripper pose (e.g. `top_down_pose(p, yaw)`).
            shelf_pose: where the shelf stands (default: the scenario's default pose).
            q_seed: the robot's current positions (ordered as `command_names`): the first
                initial guess, and the fixed positions of the other arm (default: home).
            opening: the gripper opening (m) during the query, 0 to 0.10.
            symmetric: accept the grasp turned by 180 degrees about z_G.
            position_tolerance: allowed position error per axis (m).
            orientation_tolerance: allowed rotation error (rad).

        Returns:
            The result; on failure, `reason` says why.
        """
        rows = self.arm_rows(arm)
        finger_rows = self.arm_rows(arm, fingers=True)[7:]
        base = self.home.copy() if q_seed is None else np.asarray(q_seed, dtype=np.float64).copy()
        base[finger_rows] = 0.5 * opening
        shelf = shelf_pose if shelf_pose is not None else ShelfPose.default(self.scenario)
        q_full = self.plant.GetPositions(self._plant_context)
        q_full[self._q_index] = base
        shelf_start = self.models.shelf_joint.position_start()
        q_full[shelf_start : shelf_start + 3] = [shelf.x, shelf.y, shelf.yaw]
        fixed = np.ones(len(q_full), dtype=bool)
        fixed[self._q_index[rows]] = False

        p_target = X_WG.translation()
        p_wrist = p_target - X_WG.rotation().matrix()[:, 2] * self._tool_depth(arm)
        distance = float(np.linalg.norm(p_wrist - self._joint_origin(f"{arm}_shoulder_pitch")))
        if distance > self.reach(arm):
            return IkResult(False, arm, None, f"out of reach: the wrist would be {distance:.3f} m from the {arm} "
                            f"shoulder, the arm reaches {self.reach(arm):.3f} m", 0, BEYOND_REACH)

        rng = np.random.default_rng(self.seed)
        # The caller's configuration first (a nearby solution keeps motions short), then a
        # reaching posture, which solves most table-top queries, then home.
        seeds = [q_full.copy()] if q_seed is not None else []
        for posture in (self._reaching_posture(arm), self.home):
            s = q_full.copy()
            s[self._q_index[rows]] = posture[rows]
            seeds.append(s)
        for _ in range(self.random_restarts):
            s = q_full.copy()
            free = ~fixed
            s[free] = rng.uniform(self._lower[free], self._upper[free])
            seeds.append(s)
        for k, guess in enumerate(seeds, start=1):
            ik = InverseKinematics(self.plant, self._plant_context)
            q = ik.q()
            G = self.plant.GetFrameByName(f"{arm}_tool", self.models.robot)
            W = self.plant.world_frame()
            ik.AddPositionConstraint(G, np.zeros(3), W, p_target - position_tolerance, p_target + position_tolerance)
            R_WG = X_WG.rotation()
            if symmetric:
                # z_G along the desired approach; x_G perpendicular to the desired closing line
                # (so y_G is along it, either way round).
                ik.AddAngleBetweenVectorsConstraint(W, R_WG.col(2), G, [0, 0, 1], 0.0, orientation_tolerance)
                ik.AddAngleBetweenVectorsConstraint(
                    W, R_WG.col(1), G, [1, 0, 0], math.pi / 2 - orientation_tolerance, math.pi / 2 + orientation_tolerance
                )
            else:
                ik.AddOrientationConstraint(G, RotationMatrix(), W, R_WG, orientation_tolerance)
            ik.AddMinimumDistanceLowerBoundConstraint(self.min_distance, self.min_distance + 0.03)
            prog = ik.get_mutable_prog()
            prog.AddBoundingBoxConstraint(q_full[fixed], q_full[fixed], q[fixed])
            prog.AddQuadraticErrorCost(0.01 * np.eye(int((~fixed).sum())), guess[~fixed], q[~fixed])
            result = Solve(prog, guess)
            if result.is_success():
                solution = result.GetSolution(q)
                self.plant.SetPositions(self._plant_context, solution)
                return IkResult(True, arm, solution[self._q_index], "", k)
        return IkResult(
            False,
            arm,
            None,
            f"no configuration of the {arm} arm meets the pose (±{position_tolerance} m, "
            f"{orientation_tolerance} rad) with {self.min_distance} m clearance from the fixtures and body, "
            f"from {len(seeds)} initial guesses",
            len(seeds),
            UNSOLVED,
        )

    def solve_any_arm(self, X_WG: RigidTransform, **kwargs: object) -> IkResult:
        """Try the arm on the target's side first (left for y > 0), then the other."""
        y = X_WG.translation()[1]
        arms = sorted(self.scenario.robot.arms, key=lambda a: (a == "left") != (y > 0))
        result = None
        for arm in arms:
            result = self.solve(arm, X_WG, **kwargs)  # type: ignore[arg-type]
            if result.success:
                return result
        assert result is not None
        return result

    def _joint_origin(self, name: str) -> FloatArray:
        context = self.plant.CreateDefaultContext()
        joint = self.plant.GetJointByName(name, self.models.robot)
        return joint.frame_on_child().CalcPoseInWorld(context).translation()

    def _tool_depth(self, arm: str) -> float:
        context = self.plant.CreateDefaultContext()
        G = self.plant.GetFrameByName(f"{arm}_tool", self.models.robot)
        p_wrist = self._joint_origin(f"{arm}_wrist_pitch")
        return float(np.linalg.norm(G.CalcPoseInWorld(context).translation() - p_wrist))

    def _reaching_posture(self, arm: str) -> FloatArray:
        """A posture with the hand above the table in front of the shoulder, pointing down."""
        q = self.home.copy()
        names = [f"{arm}_{j}" for j in ARM_JOINTS]
        for name, value in zip(names, (0.9, 0.2, 0.0, 1.3, 0.0, 0.6, 0.0)):
            q[self.command_names.index(name)] = value
        return q
