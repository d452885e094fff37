"""The collision scene of planning: one planning copy of a scenario's robot and fixtures.

`CollisionScene` is built once per world: Drake's `SceneGraphCollisionChecker` over the
robot, floor, table and shelf (the shelf on its planar joint, moved by its joint
positions), the perceived objects added as boxes on the world body, and a held object
added as a box on the gripper's frame, so that it moves with the hand and inherits the
hand's collision filters (it never collides with its own fingers). `SceneState` is what
one move's checks hold: the obstacles and the object in the hand.
"""

import dataclasses
import math
from collections.abc import Callable

import numpy as np
import numpy.typing as npt
from pydrake.geometry import Box
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.planning import RobotDiagramBuilder, SceneGraphCollisionChecker

from executor.motion.params import MotionParams
from executor.motion.planning import PlanningError
from executor.motion.timing import JointLimits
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
class Contact:
    """The robot body nearest to something else, for messages and for telling apart what
    a configuration collides with.

    Attributes:
        body: the robot body's name in the model.
        robot: the robot body, in words (the palm "(or the held object)" while holding).
        other: what it is near, in words (a fixture's body, "a perceived object", "the
            robot itself (<body>)").
        itself: whether that is another of the robot's own bodies.
        distance: their signed distance (m; negative when they overlap).
    """

    body: str
    robot: str
    other: str
    itself: bool
    distance: float

    def __str__(self) -> str:
        return f"{self.robot} is {self.distance * 1000:.0f} mm from {self.other}"


def describe(contact: Contact | None) -> str:
    """A nearest contact in words (`CollisionScene.nearest_contact`)."""
    return "nothing within 5 cm" if contact is None else str(contact)


class CollisionScene:
    """A planning copy of the robot and fixtures with a collision checker: the perceived
    objects as boxes, a held object on the gripper, the shelf where it was seen.

    Args:
        scenario: the world.
        params: motion parameters (the checker's padding and edge step).
    """

    def __init__(self, scenario: Scenario, *, params: MotionParams = MotionParams()) -> None:
        self.scenario = scenario
        self.params = params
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
        self._fk_context = self.plant.CreateDefaultContext()
        # The robot at its zero configuration, for fixed geometry (shoulders, reach).
        self._zero_context = self.plant.CreateDefaultContext()
        self._joint_origins: dict[str, FloatArray] = {}
        self._obstacles: dict[str, Obstacle] = {}
        self._held: tuple[str, HeldObject] | None = None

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

    def nearest_contact(self, q: npt.ArrayLike) -> Contact | None:
        """The robot body that comes closest to anything at robot positions `q` (18), and
        what it comes close to; None when nothing is within 5 cm."""
        clearance = self.checker.CalcRobotClearance(self.full_configuration(q), 0.05)
        if clearance.size() == 0:
            return None
        k = int(np.argmin(clearance.distances()))
        body = robot = self.plant.get_body(clearance.robot_indices()[k]).name()
        other_body = self.plant.get_body(clearance.other_indices()[k])
        itself = self.checker.IsPartOfRobot(other_body)
        if other_body.index() == self.plant.world_body().index():
            other = "a perceived object"
        elif itself:
            other = f"the robot itself ({other_body.name()})"
        else:
            other = other_body.name()
        if robot.endswith("palm") and self._held is not None and other != robot:
            robot = f"{robot} (or the held object)"
        return Contact(body, robot, other, bool(itself), float(clearance.distances()[k]))

    def collision_detail(self, q: npt.ArrayLike) -> str:
        """Which robot body comes closest to what at robot positions `q` (18), for messages;
        "the robot itself" when the nearest is another of the robot's bodies."""
        return describe(self.nearest_contact(q))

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

    # --- Fixed geometry and forward kinematics.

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
