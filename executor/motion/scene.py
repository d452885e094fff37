"""Arm motion for pick-and-place: the planning scene, key poses, paths and their timing.

`PlanningScene` is one planning copy of a scenario's robot and fixtures, built once per
world: Drake's `SceneGraphCollisionChecker` over it (the shelf on its planar joint, moved
by its joint positions), the perceived objects added as boxes on the world body, and a
held object added as a box on the gripper's frame, so that it moves with the hand and
inherits the hand's collision filters (it never collides with its own fingers). Key poses
are top-down gripper poses (`executor.motion.ik.top_down_pose`) solved by `PlanningScene.solve_ik` and checked
against the perceived objects too.

Key poses are solved in two stages: first without collision constraints from several seeds
(about a millisecond each, and quick to fail when the pose is out of reach), each solution
checked against the whole scene; only when every solution collides is the IK solved again
with Drake's minimum-distance constraint, from the colliding solutions.

`plan_motion` turns a sequence of `Move`s (a path to plan, or a straight edge, each with
its collision scene and speed) into one timed trajectory of one arm's 7 joints and 2
fingers: OMPL's RRTConnect + simplification per move (executor.motion.planning), ruckig
rest-to-rest per edge with phase synchronisation (executor.motion.timing), then a dense re-check
of every timed sample against the move's own scene. Every failure raises `PlanningError`
with the stage ("path:transit", "check:lower", ...).
"""

import dataclasses
import math
from collections.abc import Callable, Sequence

import numpy as np
import numpy.typing as npt
from pydrake.geometry import Box
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.planning import RobotDiagramBuilder, SceneGraphCollisionChecker

from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.solvers import SnoptSolver, SolverOptions

from executor.motion.ik import IkResult
from executor.motion.planning import (
    PlannerParams,
    PlanningError,
    densify,
    edge_is_free,
    first_collision_batch,
    plan_path,
)
from executor.motion.timing import JointLimits, TimedPath, TimingError, time_path
from executor.world.models import ARM_JOINTS, FINGER_JOINTS, add_scene_models, exclude_shelf_table_collisions
from executor.world.scenario import Scenario
from executor.world.tasks import ShelfPose

FloatArray = npt.NDArray[np.float64]

# Names of the checker's groups of added shapes.
OBSTACLES = "obstacles"
HELD = "held"


@dataclasses.dataclass(frozen=True)
class Obstacle:
    """A perceived object as a box standing on its support.

    Attributes:
        name: who it is (a belief id).
        center: (x, y, z) of the box's centre in W (m).
        size: extent along its own x, y and z (m).
        yaw: rotation of its x axis about z_W (rad).
    """

    name: str
    center: tuple[float, float, float]
    size: tuple[float, float, float]
    yaw: float

    def X_WB(self) -> RigidTransform:
        return RigidTransform(RotationMatrix.MakeZRotation(self.yaw), np.asarray(self.center, dtype=np.float64))


@dataclasses.dataclass(frozen=True)
class HeldObject:
    """An object in the hand, for planning: a box of `size` at pose X_GO in the gripper frame."""

    size: tuple[float, float, float]
    X_GO: RigidTransform


@dataclasses.dataclass(frozen=True)
class SceneState:
    """What the checker holds for one move: the obstacles (perceived objects) and the
    object in the hand, if any."""

    obstacles: tuple[Obstacle, ...] = ()
    held: HeldObject | None = None


@dataclasses.dataclass(frozen=True)
class MotionParams:
    """Parameters of motion planning and timing.

    Attributes:
        planner: the path planner's parameters (RRTConnect time, simplification, edge step).
        padding: extra distance (m) the checker keeps between the robot (and the held
            object) and everything else; below the IK's minimum distance so that IK
            solutions pass it.
        ik_min_distance: minimum distance (m) of the IK key poses from the fixtures.
        ik_restarts: random IK restarts after the fixed seeds.
        jerk_per_acceleration: each joint's jerk limit is this times its acceleration
            limit (1/s); the model declares velocity and acceleration limits only.
        transit_speed: share of the model's limits used for free-space moves (velocity;
            acceleration by its square, jerk by its cube).
        contact_speed: share used near contact (descend, lift, lower, retreat).
        finger_speed: share of the fingers' limits when they open or close.
        dense_step: joint step (rad or m) of the dense re-check of timed trajectories.
        replans: how often a planned move is planned again when its timed path fails the
            dense re-check.
        sample_dt: sampling step of the timed trajectory (s).
        straight_tolerance: how far (m) the gripper may stray from the straight line of an
            approach or retreat before the edge is split by an IK midpoint.
    """

    planner: PlannerParams = PlannerParams(time_limit=1.0, edge_step=0.02, range=0.5)
    padding: float = 0.003
    ik_min_distance: float = 0.005
    ik_restarts: int = 6
    jerk_per_acceleration: float = 10.0
    transit_speed: float = 0.8
    contact_speed: float = 0.25
    finger_speed: float = 0.5
    dense_step: float = 0.01
    replans: int = 2
    sample_dt: float = 0.005
    straight_tolerance: float = 0.004

    def __post_init__(self) -> None:
        for name in ("transit_speed", "contact_speed", "finger_speed"):
            value = getattr(self, name)
            if not 0.0 < value <= 1.0:
                raise ValueError(f"{name}={value!r} must be in (0, 1] (a share of the model's limits)")
        if not 0.0 <= self.padding < self.ik_min_distance:
            raise ValueError(
                f"padding={self.padding!r} must be >= 0 and below ik_min_distance={self.ik_min_distance!r}, "
                "or IK solutions would fail the collision check"
            )


class PlanningScene:
    """A planning copy of the robot and fixtures with a collision checker and key-pose IK.

    Args:
        scenario: the world.
        params: motion parameters (checker padding, IK settings).
        seed: seed of the IK's random restarts (each query restarts it, so an answer does
            not depend on earlier queries).
    """

    def __init__(self, scenario: Scenario, *, params: MotionParams = MotionParams(), seed: int = 0) -> None:
        self.scenario = scenario
        self.params = params
        self.seed = seed
        builder = RobotDiagramBuilder(time_step=0.0)
        self.models = add_scene_models(builder.plant(), scenario, objects=False)
        builder.plant().Finalize()
        exclude_shelf_table_collisions(builder.plant(), builder.scene_graph(), self.models)
        self.checker = SceneGraphCollisionChecker(
            model=builder.Build(),
            robot_model_instances=[self.models.robot],
            edge_step_size=params.planner.edge_step,
            env_collision_padding=params.padding,
            self_collision_padding=0.0,
            implicit_context_parallelism=False,
        )
        self.plant = self.checker.plant()
        robot = self.models.robot
        self.command_names = [
            self.plant.get_joint_actuator(i).joint().name() for i in self.plant.GetJointActuatorIndices(robot)
        ]
        self._q_index = np.array(
            [self.plant.GetJointByName(n, robot).position_start() for n in self.command_names], dtype=np.int64
        )
        self._shelf_start = self.models.shelf_joint.position_start()
        self._q_full = self.checker.GetZeroConfiguration()
        self.set_shelf(ShelfPose.default(scenario))
        self._full_lower = self.plant.GetPositionLowerLimits()
        self._full_upper = self.plant.GetPositionUpperLimits()
        self.lower = self._full_lower[self._q_index]
        self.upper = self._full_upper[self._q_index]
        self.velocity = self.plant.GetVelocityUpperLimits()[self._q_index]
        self.acceleration = self.plant.GetAccelerationUpperLimits()[self._q_index]
        self.home = np.array([scenario.robot.home.get(n, 0.0) for n in self.command_names])
        # IK runs on the checker's model in a context of its own (its scene graph gives
        # the minimum-distance constraint the fixtures).
        self._ik_context = self.checker.MakeStandaloneModelContext()
        self._ik_plant_context = self._ik_context.plant_context()
        self._fk_context = self.plant.CreateDefaultContext()
        # The robot at its zero configuration, for fixed geometry (shoulders, reach).
        self._zero_context = self.plant.CreateDefaultContext()
        self._joint_origins: dict[str, FloatArray] = {}
        self._snopt = SnoptSolver()
        self._snopt_options = SolverOptions()
        # A failing solve should fail fast: these poses are either easy or out of reach.
        self._snopt_options.SetOption(self._snopt.solver_id(), "Major iterations limit", 80)
        self._obstacles: dict[str, Obstacle] = {}
        self._held: tuple[str, HeldObject] | None = None
        self.ready = {arm: self._ready_posture(arm) for arm in scenario.robot.arms}

    # --- Rows of the command vector.

    def arm_rows(self, arm: str) -> npt.NDArray[np.int64]:
        """Indices into `command_names` of the arm's 7 joints then its 2 fingers."""
        if arm not in self.scenario.robot.arms:
            raise ValueError(f"unknown arm {arm!r}; arms: {self.scenario.robot.arms}")
        names = [f"{arm}_{j}" for j in ARM_JOINTS] + [f"{arm}_{j}" for j in FINGER_JOINTS]
        return np.array([self.command_names.index(n) for n in names], dtype=np.int64)

    def model_limits(self, arm: str) -> JointLimits:
        """The model's velocity and acceleration limits of the arm's 9 rows, and the jerk
        limits derived from them (`MotionParams.jerk_per_acceleration`)."""
        rows = self.arm_rows(arm)
        acceleration = self.acceleration[rows]
        if not (np.all(np.isfinite(self.velocity[rows])) and np.all(np.isfinite(acceleration))):
            raise PlanningError("timing", f"the {arm} arm's model lacks velocity or acceleration limits "
                                "(<velocity> and <drake:acceleration> in each joint's <limit>)")
        return JointLimits(self.velocity[rows], acceleration, acceleration * self.params.jerk_per_acceleration)

    def limits(self, arm: str, share: float) -> JointLimits:
        """The limits a move at `share` of the model's speed is timed with: velocity times
        `share`, acceleration and jerk times sqrt(share) (slow moves stay brisk)."""
        root = math.sqrt(share)
        return self.model_limits(arm).shares(share, root, root)

    def shoulder(self, arm: str) -> FloatArray:
        """The arm's shoulder position in W (at the robot's zero configuration)."""
        return self._joint_origin(f"{arm}_shoulder_pitch").copy()

    # --- The collision scene.

    def set_shelf(self, shelf: ShelfPose) -> None:
        """Move the shelf (its planar joint's x, y, yaw) in the checker's configurations."""
        self._q_full[self._shelf_start : self._shelf_start + 3] = [shelf.x, shelf.y, shelf.yaw]

    def set_state(self, state: SceneState, arm: str) -> None:
        """Put `state`'s obstacles in the scene and its held object in `arm`'s hand.

        Each obstacle is a group of its own, so that moving from one state to the next
        (with or without the object being grasped, say) only changes what differs: adding
        a shape to the checker costs milliseconds.
        """
        wanted = {f"{OBSTACLES}:{o.name}": o for o in state.obstacles}
        if len(wanted) != len(state.obstacles):
            raise ValueError(f"obstacle names must be unique, got {[o.name for o in state.obstacles]}")
        world = self.plant.world_body()
        for group, obstacle in list(self._obstacles.items()):
            if wanted.get(group) != obstacle:
                self.checker.RemoveAllAddedCollisionShapes(group)
                del self._obstacles[group]
        for group, obstacle in wanted.items():
            if group not in self._obstacles:
                self.checker.AddCollisionShapeToBody(group, world, Box(*obstacle.size), obstacle.X_WB())
                self._obstacles[group] = obstacle
        held = (arm, state.held) if state.held is not None else None
        if held != self._held:
            self.checker.RemoveAllAddedCollisionShapes(HELD)
            if state.held is not None:
                G = self.plant.GetFrameByName(f"{arm}_tool", self.models.robot)
                self.checker.AddCollisionShapeToFrame(HELD, G, Box(*state.held.size), state.held.X_GO)
            self._held = held

    def full_configuration(self, q: npt.ArrayLike) -> FloatArray:
        """The checker's position vector for robot positions `q` (ordered as command_names)."""
        q_full = self._q_full.copy()
        q_full[self._q_index] = np.asarray(q, dtype=np.float64)
        return q_full

    def is_free(self, q: npt.ArrayLike) -> bool:
        """Whether robot positions `q` (all 18, ordered as command_names) are collision-free
        in the current scene state."""
        return bool(self.checker.CheckConfigCollisionFree(self.full_configuration(q)))

    def arm_validity(self, arm: str, q_base: npt.ArrayLike) -> Callable[[FloatArray], bool]:
        """Validity of `arm`'s 9 rows (7 joints, 2 fingers), the rest of the robot at `q_base`."""
        rows = self.arm_rows(arm)
        q_full = self.full_configuration(q_base)
        index = self._q_index[rows]
        checker = self.checker

        def valid(q9: FloatArray) -> bool:
            q_full[index] = q9
            return bool(checker.CheckConfigCollisionFree(q_full))

        return valid

    def collision_detail(self, q: npt.ArrayLike) -> str:
        """Which robot body comes closest to what at robot positions `q` (18), for messages;
        "the robot itself" when the nearest is another of the robot's bodies."""
        clearance = self.checker.CalcRobotClearance(self.full_configuration(q), 0.05)
        if clearance.size() == 0:
            return "nothing within 5 cm"
        k = int(np.argmin(clearance.distances()))
        robot = self.plant.get_body(clearance.robot_indices()[k]).name()
        other_body = self.plant.get_body(clearance.other_indices()[k])
        if other_body.index() == self.plant.world_body().index():
            other = "a perceived object"
        elif self.checker.IsPartOfRobot(other_body):
            other = f"the robot itself ({other_body.name()})"
        else:
            other = other_body.name()
        if robot.endswith("palm") and self._held is not None and other != robot:
            robot = f"{robot} (or the held object)"
        return f"{robot} is {clearance.distances()[k] * 1000:.0f} mm from {other}"

    def arm_batch_validity(self, arm: str, q_base: npt.ArrayLike) -> Callable[[FloatArray], npt.NDArray[np.bool_]]:
        """Validity of many configurations (k, 9) of `arm`'s rows at once (in parallel)."""
        rows = self.arm_rows(arm)
        q_full = self.full_configuration(q_base)
        index = self._q_index[rows]

        def valid(Q9: FloatArray) -> npt.NDArray[np.bool_]:
            Q = np.tile(q_full, (len(Q9), 1))
            Q[:, index] = Q9
            return np.asarray(self.checker.CheckConfigsCollisionFree(list(Q), parallelize=True), dtype=bool)

        return valid

    # --- Key poses.

    def solve_ik(
        self,
        arm: str,
        X_WG: RigidTransform,
        *,
        shelf: ShelfPose,
        q_seed: npt.ArrayLike,
        opening: float,
        state: SceneState,
        restarts: int | None = None,
        repair: bool = True,
    ) -> IkResult:
        """Robot positions that put `arm`'s gripper frame G at X_WG (top-down, the grasp
        turned by 180 degrees about z_G accepted) and are collision-free in `state`.

        Args:
            arm: the arm.
            X_WG: the gripper pose (`top_down_pose`).
            shelf: the perceived shelf pose.
            q_seed: the robot's positions (18): the first initial guess, and where the
                rest of the robot stays.
            opening: the fingers' opening (m, both together).
            state: the obstacles and held object the solution must clear.
            restarts: random initial guesses after the fixed ones (default
                `MotionParams.ik_restarts`); 0 for poses near a known solution.
            repair: when every solution collides, solve again with the minimum-distance
                constraint (slow; False when many alternative poses are being screened).

        Returns:
            The result; `q` has all 18 positions.
        """
        self.set_shelf(shelf)
        self.set_state(state, arm)
        rows = self.arm_rows(arm)
        base = np.asarray(q_seed, dtype=np.float64).copy()
        base[rows[7:]] = 0.5 * opening
        p_wrist = X_WG.translation() - X_WG.rotation().matrix()[:, 2] * self.tool_depth(arm)
        distance = float(np.linalg.norm(p_wrist - self._joint_origin(f"{arm}_shoulder_pitch")))
        if distance > self.reach(arm):
            return IkResult(False, arm, None, f"out of reach: the wrist would be {distance:.3f} m from the {arm} "
                            f"shoulder, the arm reaches {self.reach(arm):.3f} m", 0)
        rng = np.random.default_rng(self.seed)
        arm7 = rows[:7]
        seeds = [base[arm7]]
        for posture in (_REACHING_POSTURE, self.home[arm7]):
            seeds.append(np.asarray(posture, dtype=np.float64))
        for _ in range(self.params.ik_restarts if restarts is None else restarts):
            seeds.append(rng.uniform(self.lower[arm7], self.upper[arm7]))
        colliding = []
        for k, guess in enumerate(seeds, start=1):
            q = self._solve(arm, X_WG, base, guess, min_distance=None)
            if q is None:
                continue
            if self.is_free(q):
                return IkResult(True, arm, q, "", k)
            colliding.append(q)
            if len(colliding) >= 2:
                break
        for k, guess in enumerate(colliding if repair else (), start=len(seeds) + 1):
            q = self._solve(arm, X_WG, base, guess[arm7], min_distance=self.params.ik_min_distance)
            if q is not None and self.is_free(q):
                return IkResult(True, arm, q, "", k)
        if colliding:
            reason = (f"every configuration of the {arm} arm that reaches the pose collides "
                      f"({self.collision_detail(colliding[0])})")
        else:
            reason = f"no configuration of the {arm} arm reaches the pose (from {len(seeds)} initial guesses)"
        return IkResult(False, arm, None, reason, len(seeds) + len(colliding))

    def _solve(
        self, arm: str, X_WG: RigidTransform, base: FloatArray, guess7: FloatArray, *, min_distance: float | None
    ) -> FloatArray | None:
        rows = self.arm_rows(arm)[:7]
        free = self._q_index[rows]
        q_full = self.full_configuration(base)
        fixed = np.ones(len(q_full), dtype=bool)
        fixed[free] = False
        self.plant.SetPositions(self._ik_plant_context, q_full)
        ik = InverseKinematics(self.plant, self._ik_plant_context, with_joint_limits=True)
        q = ik.q()
        G = self.plant.GetFrameByName(f"{arm}_tool", self.models.robot)
        W = self.plant.world_frame()
        p = X_WG.translation()
        tol = 1e-3
        ik.AddPositionConstraint(G, np.zeros(3), W, p - tol, p + tol)
        R_WG = X_WG.rotation()
        # z_G along the approach; x_G perpendicular to the closing line (y_G along it,
        # either way round: the parallel-jaw hand is symmetric).
        ik.AddAngleBetweenVectorsConstraint(W, R_WG.col(2), G, [0, 0, 1], 0.0, 0.015)
        ik.AddAngleBetweenVectorsConstraint(W, R_WG.col(1), G, [1, 0, 0], math.pi / 2 - 0.015, math.pi / 2 + 0.015)
        if min_distance is not None:
            ik.AddMinimumDistanceLowerBoundConstraint(min_distance, min_distance + 0.03)
        prog = ik.get_mutable_prog()
        prog.AddBoundingBoxConstraint(q_full[fixed], q_full[fixed], q[fixed])
        prog.AddQuadraticErrorCost(0.01 * np.eye(7), guess7, q[free])
        initial = q_full.copy()
        initial[free] = np.clip(guess7, self._full_lower[free], self._full_upper[free])
        result = self._snopt.Solve(prog, initial, self._snopt_options)
        if not result.is_success():
            return None
        solution = result.GetSolution(q)
        return solution[self._q_index]

    def _ready_posture(self, arm: str) -> FloatArray | None:
        """A posture between home and the table (hand high over the table's near edge,
        pointing down): a via point that spares most approaches and returns a search."""
        side = 1.0 if self.shoulder(arm)[1] > 0 else -1.0
        X = RigidTransform(RotationMatrix.MakeXRotation(math.pi), [0.2, side * 0.24, self.scenario.table.top_z + 0.25])
        self.set_state(SceneState(), arm)
        result = self.solve_ik(arm, X, shelf=ShelfPose.default(self.scenario), q_seed=self.home, opening=0.04,
                               state=SceneState())
        return None if not result.success else result.q[self.arm_rows(arm)]

    def gripper_pose(self, arm: str, q: npt.ArrayLike) -> RigidTransform:
        """Forward kinematics of `arm`'s gripper frame at robot positions `q`."""
        self.plant.SetPositions(self._fk_context, self.full_configuration(q))
        return self.plant.GetFrameByName(f"{arm}_tool", self.models.robot).CalcPoseInWorld(self._fk_context)

    def _joint_origin(self, name: str) -> FloatArray:
        if name not in self._joint_origins:
            joint = self.plant.GetJointByName(name, self.models.robot)
            self._joint_origins[name] = joint.frame_on_child().CalcPoseInWorld(self._zero_context).translation()
        return self._joint_origins[name]

    def tool_depth(self, arm: str) -> float:
        """Distance (m) from the arm's wrist centre to its grasp point (the tool frame)."""
        G = self.plant.GetFrameByName(f"{arm}_tool", self.models.robot)
        p_G = G.CalcPoseInWorld(self._zero_context).translation()
        return float(np.linalg.norm(p_G - self._joint_origin(f"{arm}_wrist_pitch")))

    def reach(self, arm: str) -> float:
        """Distance (m) from the shoulder to the wrist centre with the arm straight."""
        p_S = self._joint_origin(f"{arm}_shoulder_pitch")
        p_E = self._joint_origin(f"{arm}_elbow")
        p_W = self._joint_origin(f"{arm}_wrist_pitch")
        return float(np.linalg.norm(p_E - p_S) + np.linalg.norm(p_W - p_E))


# A posture with the hand above the table in front of the shoulder, pointing down (the
# arm's 7 joints, shoulder to wrist): a seed that solves most table-top poses.
_REACHING_POSTURE = (0.9, 0.2, 0.0, 1.3, 0.0, 0.6, 0.0)


@dataclasses.dataclass(frozen=True, eq=False)
class Move:
    """One step of a motion.

    Attributes:
        name: what it does ("approach", "descend", "close", "lift", "transit", ...).
        goal: the 9 rows (7 joints, 2 fingers) it ends at.
        state: the collision scene during the move.
        share: share of the model's limits it moves at.
        plan: True to plan a path (RRTConnect when the straight edge is not free); False
            for a straight edge (it is still checked).
        via: intermediate waypoints of a straight move (e.g. IK points on a vertical line);
            of a planned move, a polyline tried before searching.
        dwell: seconds to hold still at the end (e.g. for the fingers to settle).
        check: whether the move is collision-checked (False for the fingers closing on the
            object, which is in contact by design).
        check_opening: the fingers' opening (m) to collision-check with instead of the
            commanded one: fingers commanded inside a held object stop at its sides.
    """

    name: str
    goal: FloatArray
    state: SceneState
    share: float
    plan: bool = False
    via: tuple[FloatArray, ...] = ()
    dwell: float = 0.0
    check: bool = True
    check_opening: float | None = None


@dataclasses.dataclass(frozen=True, eq=False)
class TimedMotion:
    """A timed trajectory of one arm's 9 rows, made of named moves.

    Attributes:
        arm: the arm.
        path: the samples, times from 0.
        moves: the move names, in order.
        ends: the time at which each move (including its dwell) ends, by name.
        starts: the time at which each move starts, by name.
        waypoints: each move's joint waypoints (k, 9), by name.
    """

    arm: str
    path: TimedPath
    moves: tuple[str, ...]
    starts: dict[str, float]
    ends: dict[str, float]
    waypoints: dict[str, FloatArray]

    @property
    def duration(self) -> float:
        return self.path.duration


def plan_motion(
    scene: PlanningScene,
    arm: str,
    q_start: npt.ArrayLike,
    moves: Sequence[Move],
    *,
    shelf: ShelfPose,
    seed: int,
) -> TimedMotion:
    """Plan, time and densely check a sequence of moves of one arm.

    Args:
        scene: the planning scene.
        arm: the arm that moves; the other stays at its positions in `q_start`.
        q_start: the robot's positions (18, ordered as command_names) at the start.
        moves: the moves, each starting where the previous ended.
        shelf: the perceived shelf pose.
        seed: seeds OMPL (each planned move gets seed + its index).

    Returns:
        The timed motion.

    Raises:
        PlanningError: stage "path:<move>" when no path is found, "timing:<move>" when
            ruckig rejects an edge, "check:<move>" when the dense check finds a collision.
    """
    rows = scene.arm_rows(arm)
    q_base = np.asarray(q_start, dtype=np.float64).copy()
    scene.set_shelf(shelf)
    current = q_base[rows].copy()
    times, qs, vs, accs = [np.array([0.0])], [current[None]], [np.zeros((1, 9))], [np.zeros((1, 9))]
    starts, ends, waypoints = {}, {}, {}
    corners: list[FloatArray] = [np.array([0.0])]
    clock = 0.0
    dt = scene.params.sample_dt
    for k, move in enumerate(moves):
        scene.set_state(move.state, arm)
        path, timed = _plan_and_time(scene, arm, q_base, current, move, seed=seed + k)
        starts[move.name] = clock
        waypoints[move.name] = path
        corners.append(clock + timed.waypoint_times)
        times.append(clock + timed.t[1:])
        qs.append(timed.q[1:])
        vs.append(timed.v[1:])
        accs.append(timed.a[1:])
        clock += timed.duration
        if move.dwell > 0:
            hold = np.arange(dt, move.dwell + 1e-9, dt)
            times.append(clock + hold)
            qs.append(np.tile(path[-1], (len(hold), 1)))
            vs.append(np.zeros((len(hold), 9)))
            accs.append(np.zeros((len(hold), 9)))
            clock += float(hold[-1]) if len(hold) else 0.0
        ends[move.name] = clock
        current = path[-1].copy()
    t = np.concatenate(times)
    q = np.vstack(qs)
    # Moves of zero length leave repeated times; keep the first sample of each time.
    keep = np.concatenate([[True], np.diff(t) > 1e-9])
    path = TimedPath(t=t[keep], q=q[keep], v=np.vstack(vs)[keep], a=np.vstack(accs)[keep],
                     waypoint_times=np.unique(np.concatenate(corners)))
    return TimedMotion(arm, path, tuple(m.name for m in moves), starts, ends, waypoints)


def _plan_and_time(
    scene: PlanningScene, arm: str, q_base: FloatArray, current: FloatArray, move: Move, *, seed: int
) -> tuple[FloatArray, TimedPath]:
    """One move's path and timing, densely checked. A planned move tries its via polyline
    first, then searches; one whose timed path fails the dense check (a grazing contact
    between OMPL's edge checks) is searched again."""
    stage = move.name
    valid_as_commanded = scene.arm_validity(arm, q_base)
    batch_as_commanded = scene.arm_batch_validity(arm, q_base)
    if move.check_opening is None:
        valid, batch_valid = valid_as_commanded, batch_as_commanded
    else:
        fingers = np.full(2, 0.5 * move.check_opening)

        def valid(q9: FloatArray) -> bool:
            return valid_as_commanded(np.concatenate([q9[:7], fingers]))

        def batch_valid(Q9: FloatArray) -> npt.NDArray[np.bool_]:
            Q = np.array(Q9, dtype=np.float64)
            Q[:, 7:] = fingers
            return batch_as_commanded(Q)

    goal = np.asarray(move.goal, dtype=np.float64)
    step = scene.params.planner.edge_step
    if move.plan and not np.allclose(goal[7:], current[7:]):
        raise ValueError(f"move {move.name!r}: a planned move keeps the fingers still")
    polyline = np.vstack([current, *move.via, goal])
    polyline_free = not move.check or all(
        edge_is_free(a, b, valid, step=step / 2) for a, b in zip(polyline[:-1], polyline[1:])
    )
    if not move.plan and not polyline_free:
        raise PlanningError(f"path:{stage}", f"the straight move collides with the scene: "
                            f"{first_contact(scene, arm, q_base, polyline, valid)}")
    searches = 0
    while True:
        if polyline_free:
            path = polyline
        else:
            path = _search(scene, arm, valid, current, goal, seed=seed, stage=stage)
            searches += 1
        try:
            timed = time_path(path, scene.limits(arm, move.share), dt=scene.params.sample_dt)
        except TimingError as err:
            raise PlanningError(f"timing:{stage}", str(err)) from None
        if not move.check:
            return path, timed
        # The timed samples at the waypoints are where the motion turns; between them it
        # runs straight (phase synchronisation), which lets the check skip close samples.
        corners = np.searchsorted(timed.t, timed.waypoint_times - 1e-9)
        hit = first_collision_batch(timed.q, batch_valid, step=scene.params.dense_step,
                                    corners=np.clip(corners, 0, len(timed.t) - 1))
        if hit is None:
            return path, timed
        if not move.plan or searches > scene.params.replans:
            raise PlanningError(
                f"check:{stage}", f"the timed trajectory collides at {timed.t[hit]:.2f} s into the move"
                + (f" (after {searches} searches)" if searches else "")
            )
        polyline_free = False


def first_contact(
    scene: PlanningScene, arm: str, q_base: FloatArray, polyline: FloatArray, valid: Callable[[FloatArray], bool]
) -> str:
    """What the first colliding configuration along a polyline touches."""
    points, _ = densify(polyline, step=scene.params.planner.edge_step / 2)
    q = np.asarray(q_base, dtype=np.float64).copy()
    for point in points:
        if not valid(point):
            q[scene.arm_rows(arm)] = point
            return scene.collision_detail(q)
    return "between its checked points"


def _search(
    scene: PlanningScene, arm: str, valid: Callable[[FloatArray], bool], current: FloatArray, goal: FloatArray, *,
    seed: int, stage: str,
) -> FloatArray:
    """A collision-free path of the arm's 7 joints (RRTConnect), the fingers held still."""
    rows = scene.arm_rows(arm)
    fingers = current[7:]

    def valid7(q7: FloatArray) -> bool:
        return valid(np.concatenate([q7, fingers]))

    path7 = plan_path(current[:7], goal[:7], valid7, scene.lower[rows[:7]], scene.upper[rows[:7]], seed=seed,
                      params=scene.params.planner, stage=f"path:{stage}")
    return np.column_stack([path7, np.tile(fingers, (len(path7), 1))])


def straight_line_via(
    scene: PlanningScene,
    arm: str,
    q_from: FloatArray,
    q_to: FloatArray,
    X_from: RigidTransform,
    X_to: RigidTransform,
    *,
    shelf: ShelfPose,
    opening: float,
    state: SceneState,
    depth: int = 3,
) -> list[FloatArray]:
    """Intermediate robot configurations that keep the gripper near the straight line
    X_from -> X_to when moving in joint space from q_from to q_to (both 18-vectors).

    The joint-space edge is split at IK midpoints until the gripper strays less than
    `params.straight_tolerance` from the line at each edge's middle.

    Raises:
        PlanningError: stage "ik:line" when a midpoint has no IK solution.
    """
    tolerance = scene.params.straight_tolerance
    p_from, p_to = X_from.translation(), X_to.translation()

    x_line = X_from.rotation().matrix()[:, 0]

    def off_line(q: FloatArray) -> float:
        X = scene.gripper_pose(arm, q)
        p = X.translation()
        d = p_to - p_from
        s = float(np.clip((p - p_from) @ d / max(d @ d, 1e-12), 0.0, 1.0))
        # A turn of the hand about its approach axis sweeps the fingers sideways: 1 rad
        # counts as 5 cm (the fingers' reach from G), modulo the hand's half-turn symmetry.
        turn = math.acos(min(1.0, abs(float(X.rotation().matrix()[:, 0] @ x_line))))
        return max(float(np.linalg.norm(p - (p_from + s * d))), 0.05 * turn)

    def split(qa: FloatArray, qb: FloatArray, Xa: RigidTransform, Xb: RigidTransform, level: int) -> list[FloatArray]:
        if level >= depth or off_line(0.5 * (qa + qb)) <= tolerance:
            return []
        p_mid = 0.5 * (Xa.translation() + Xb.translation())
        X_mid = RigidTransform(Xa.rotation(), p_mid)
        result = scene.solve_ik(arm, X_mid, shelf=shelf, q_seed=0.5 * (qa + qb), opening=opening, state=state,
                                restarts=0)
        if not result.success:
            raise PlanningError("ik:line", f"no IK solution on the straight line at {np.round(p_mid, 3).tolist()}: "
                                f"{result.reason}")
        q_mid = result.q
        return split(qa, q_mid, Xa, X_mid, level + 1) + [q_mid] + split(q_mid, qb, X_mid, Xb, level + 1)

    return split(np.asarray(q_from, dtype=np.float64), np.asarray(q_to, dtype=np.float64), X_from, X_to, 0)


def joint_distance(a: npt.ArrayLike, b: npt.ArrayLike) -> float:
    """Length (rad) of the straight joint-space edge a -> b, the motion-length measure."""
    return float(np.linalg.norm(np.asarray(b, dtype=np.float64) - np.asarray(a, dtype=np.float64)))


__all__ = [
    "HeldObject",
    "MotionParams",
    "Move",
    "Obstacle",
    "PlanningScene",
    "SceneState",
    "TimedMotion",
    "joint_distance",
    "plan_motion",
    "straight_line_via",
]
