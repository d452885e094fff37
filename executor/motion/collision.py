"""The collision scene of planning: one planning copy of a scenario's robot and fixtures.

`CollisionScene` is built once per world: Drake's `SceneGraphCollisionChecker` over the
robot, floor, table and shelf (the shelf on its planar joint, moved by its joint
positions), the perceived objects added as boxes on the world body, and a held object
added as a box on a body of its own that rides on the gripper's frame (on a prismatic
joint, see `CollisionScene.set_state`), with the palm's collision filters (it never
collides with its own fingers). `SceneState` is what one move's checks hold: the
obstacles and the object in the hand.
"""

import dataclasses
import functools
import math
from collections.abc import Callable, Sequence

import numpy as np
import numpy.typing as npt
from pydrake.geometry import Box
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex, PrismaticJoint, SpatialInertia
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

# How far along its tool's z axis (m) a hand that holds nothing parks its held-object
# body: out of everything's reach (the floor is 6 m across, the arms under a metre long).
PARKED = 100.0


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
        robot: the robot body, in words ("the object in the left hand" for a held object).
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


@dataclasses.dataclass(frozen=True, eq=False)
class Boxes:
    """Oriented boxes in W: centres (n, 3), rotations R_WB (n, 3, 3), half widths (n, 3)."""

    center: FloatArray
    rotation: FloatArray
    half: FloatArray

    @classmethod
    def of(cls, obstacles: Sequence[Obstacle]) -> "Boxes":
        """The obstacles' boxes."""
        yaw = np.array([o.yaw for o in obstacles], dtype=np.float64)
        R = np.zeros((len(obstacles), 3, 3))
        R[:, 0, 0], R[:, 0, 1], R[:, 1, 0], R[:, 1, 1] = np.cos(yaw), -np.sin(yaw), np.sin(yaw), np.cos(yaw)
        R[:, 2, 2] = 1.0
        return cls(np.array([o.center for o in obstacles], dtype=np.float64).reshape(-1, 3), R,
                   0.5 * np.array([o.size for o in obstacles], dtype=np.float64).reshape(-1, 3))

    def __len__(self) -> int:
        return len(self.center)

    def near(self, other: "Boxes", margin: float) -> bool:
        """Whether any of these boxes, grown by `margin` on every side, overlaps any of
        `other`'s (then some two may be within `margin`; else every two are farther apart).

        Pairs whose world-axis-aligned bounds overlap get the separating-axis test of two
        oriented boxes (the 3 face normals of each and their 9 cross products).
        """
        if len(self) == 0 or len(other) == 0:
            return False
        low, high = self.bounds(margin)
        low_b, high_b = other.bounds(0.0)
        # Only the boxes within the bounds of all the others can meet one of them.
        close = np.flatnonzero(np.all((low < high_b.max(axis=0)) & (low_b.min(axis=0) < high), axis=1))
        n, k = np.nonzero(np.all((low[close, None] < high_b[None]) & (low_b[None] < high[close, None]), axis=2))
        n = close[n]
        if len(n) == 0:
            return False
        hA, hB = self.half[n] + margin, other.half[k]
        RA, RB = self.rotation[n], other.rotation[k]
        C = np.einsum("pji,pjl->pil", RA, RB)  # C[i, l] = a_i . b_l
        A = np.abs(C) + 1e-9  # parallel edges give a zero cross product
        t = np.einsum("pji,pj->pi", RA, other.center[k] - self.center[n])
        apart = np.any(np.abs(t) > hA + np.einsum("pil,pl->pi", A, hB), axis=1)
        apart |= np.any(np.abs(np.einsum("pi,pil->pl", t, C)) > np.einsum("pi,pil->pl", hA, A) + hB, axis=1)
        for i in range(3):
            i1, i2 = (i + 1) % 3, (i + 2) % 3
            for j in range(3):
                j1, j2 = (j + 1) % 3, (j + 2) % 3
                ra = hA[:, i1] * A[:, i2, j] + hA[:, i2] * A[:, i1, j]
                rb = hB[:, j1] * A[:, i, j2] + hB[:, j2] * A[:, i, j1]
                apart |= np.abs(t[:, i2] * C[:, i1, j] - t[:, i1] * C[:, i2, j]) > ra + rb
        return not bool(apart.all())

    def bounds(self, margin: float) -> tuple[FloatArray, FloatArray]:
        """The world-axis-aligned bounds of each box grown by `margin` on every side: lower
        and upper corners."""
        extent = self._extent[0] + margin * self._extent[1]
        return self.center - extent, self.center + extent

    @functools.cached_property
    def _extent(self) -> tuple[FloatArray, FloatArray]:
        # |R| h and |R| 1: a box's half extent along W's axes is |R| (h + margin).
        absolute = np.abs(self.rotation)
        return np.einsum("nij,nj->ni", absolute, self.half), absolute.sum(axis=2)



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
        held_joints = {arm: _add_held_body(builder.plant(), self.models.robot, arm) for arm in scenario.robot.arms}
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
        self._held_bodies = {arm: self.plant.GetBodyByName(f"{arm}_held", robot) for arm in held_joints}
        self._held_starts = {arm: self.plant.GetJointByName(f"{arm}_held", robot).position_start()
                             for arm in held_joints}
        self._filter_held_as_palm()
        self.command_names = [
            self.plant.get_joint_actuator(i).joint().name() for i in self.plant.GetJointActuatorIndices(robot)
        ]
        self._q_index = np.array(
            [self.plant.GetJointByName(n, robot).position_start() for n in self.command_names], dtype=np.int64
        )
        self._shelf_start = self.models.shelf_joint.position_start()
        self._q_full = self.checker.GetZeroConfiguration()
        for start in self._held_starts.values():
            self._q_full[start] = PARKED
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
        # The robot's collision geometry, for `robot_boxes` (built on first use).
        self._geometry: tuple[list, npt.NDArray[np.int64], FloatArray, FloatArray] | None = None
        self._shelf_boxes: tuple[bytes, Boxes] | None = None
        # The box on each hand's held-object body, parked or not.
        self._held_shapes: dict[str, HeldObject] = {}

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

        Adding a shape to the checker costs milliseconds, so a state change only changes
        what differs: each obstacle is a group of its own, and a hand that holds nothing
        keeps its last held object's box, parked `PARKED` m away on its prismatic joint
        (the IK of a grasp and of a placement alternate between holding and not, some
        twenty times a pick-and-place).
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
        for hand, body in self._held_bodies.items():
            held = state.held if hand == arm else None
            if held is not None and self._held_shapes.get(hand) != held:
                group = f"{HELD}:{hand}"
                self.checker.RemoveAllAddedCollisionShapes(group)
                # The body's frame is the tool frame G while its joint is at 0.
                self.checker.AddCollisionShapeToBody(group, body, Box(*held.size), held.X_GO)
                self._held_shapes[hand] = held
            self._q_full[self._held_starts[hand]] = PARKED if held is None else 0.0
        self._held = (arm, state.held) if state.held is not None else None

    def _filter_held_as_palm(self) -> None:
        """Filter each held-object body's collisions as its palm's are (its own fingers, the
        wrist), and against the other hands' held-object bodies."""
        checker, robot = self.checker, self.models.robot
        bodies = [self.plant.get_body(i) for i in self.plant.GetBodyIndices(robot)]
        bodies += [self.plant.get_body(i) for m in range(self.plant.num_model_instances()) if m != int(robot)
                   for i in self.plant.GetBodyIndices(ModelInstanceIndex(m))]
        helds = {b.index() for b in self._held_bodies.values()}
        for arm, held in self._held_bodies.items():
            palm = self.plant.GetBodyByName(f"{arm}_palm", robot)
            for body in bodies:
                if body.index() == held.index():
                    continue
                if (body.index() == palm.index() or body.index() in helds
                        or checker.IsCollisionFilteredBetween(palm, body)):
                    checker.SetCollisionFilteredBetween(held, body, True)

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
        if body.endswith("_held"):
            robot = f"the object in the {body.removesuffix('_held')} hand"
        if other_body.name().endswith("_held"):
            other = f"the object in the {other_body.name().removesuffix('_held')} hand"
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

    # --- Bounds of what the robot sweeps (to tell what a remembered check still holds for).

    def robot_boxes(self, Q: npt.ArrayLike) -> "Boxes":
        """The bounding box of each of the robot's collision geometries at each of robot
        positions `Q` (m, 18, ordered as command_names); a body that the positions that
        change do not move, once."""
        Q = np.asarray(Q, dtype=np.float64)
        bodies, b_of, X_BO, half = self._robot_geometry()
        changing = [self.plant.GetJointByName(self.command_names[r], self.models.robot).index()
                    for r in np.flatnonzero(np.ptp(Q, axis=0) > 0)]
        affected = {int(i) for i in self.plant.GetBodiesKinematicallyAffectedBy(changing)} if changing else set()
        moving = np.array([int(b.index()) in affected for b in bodies], dtype=bool)
        R_WB = np.empty((len(Q), len(bodies), 3, 3))
        p_WB = np.empty((len(Q), len(bodies), 3))
        for i, q in enumerate(Q):
            self.plant.SetPositions(self._fk_context, self.full_configuration(q))
            for j, body in enumerate(bodies):
                if i == 0 or moving[j]:
                    X = body.EvalPoseInWorld(self._fk_context)
                    R_WB[i, j] = X.rotation().matrix()
                    p_WB[i, j] = X.translation()
        # Per geometry: every configuration where its body moves, else the first only.
        g_moving = moving[b_of]
        rows = [(0, g) for g in np.flatnonzero(~g_moving)]
        rows += [(i, g) for i in range(len(Q)) for g in np.flatnonzero(g_moving)]
        i, g = (np.array(x, dtype=np.int64) for x in zip(*rows))
        R = R_WB[i, b_of[g]] @ X_BO[g, :3, :3]
        p = p_WB[i, b_of[g]] + np.einsum("nij,nj->ni", R_WB[i, b_of[g]], X_BO[g, :3, 3])
        return Boxes(p, R, half[g])

    def shelf_boxes(self) -> "Boxes":
        """The shelf's collision geometries (boxes) where it stands (`set_shelf`)."""
        pose = self._q_full[self._shelf_start : self._shelf_start + 3].tobytes()
        if self._shelf_boxes is not None and self._shelf_boxes[0] == pose:
            return self._shelf_boxes[1]
        context = self._fk_context
        self.plant.SetPositions(context, self._q_full)
        centers, rotations, halves = [], [], []
        inspector = self.checker.model().scene_graph().model_inspector()
        for i in self.plant.GetBodyIndices(self.models.shelf):
            body = self.plant.get_body(i)
            X_WB = body.EvalPoseInWorld(context)
            for gid in self.plant.GetCollisionGeometriesForBody(body):
                obb = inspector.GetObbInGeometryFrame(gid)
                X = X_WB @ inspector.GetPoseInFrame(gid) @ obb.pose()
                centers.append(X.translation())
                rotations.append(X.rotation().matrix())
                halves.append(obb.half_width())
        boxes = Boxes(np.array(centers).reshape(-1, 3), np.array(rotations).reshape(-1, 3, 3),
                      np.array(halves).reshape(-1, 3))
        self._shelf_boxes = (pose, boxes)
        return boxes

    def _robot_geometry(self) -> tuple[list, npt.NDArray[np.int64], FloatArray, FloatArray]:
        """The robot's bodies with collision geometry, and for each geometry its body's
        index among them, its bounding box's pose in the body (4x4) and half widths."""
        if self._geometry is None:
            inspector = self.checker.model().scene_graph().model_inspector()
            bodies, b_of, X_BO, half = [], [], [], []
            for i in self.plant.GetBodyIndices(self.models.robot):
                body = self.plant.get_body(i)
                geometries = self.plant.GetCollisionGeometriesForBody(body)
                for gid in geometries:
                    obb = inspector.GetObbInGeometryFrame(gid)
                    b_of.append(len(bodies))
                    X_BO.append((inspector.GetPoseInFrame(gid) @ obb.pose()).GetAsMatrix4())
                    half.append(obb.half_width())
                if len(geometries):
                    bodies.append(body)
            self._geometry = (bodies, np.array(b_of, dtype=np.int64), np.array(X_BO), np.array(half))
        return self._geometry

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


def _add_held_body(plant: MultibodyPlant, robot: ModelInstanceIndex, arm: str) -> PrismaticJoint:
    """A body for the object in `arm`'s hand, on a prismatic joint along its tool frame's z
    axis: at 0 its frame is the tool frame; at `PARKED` it is out of the way."""
    body = plant.AddRigidBody(f"{arm}_held", robot, SpatialInertia.SolidBoxWithMass(0.01, 0.01, 0.01, 0.01))
    G = plant.GetFrameByName(f"{arm}_tool", robot)
    return plant.AddJoint(PrismaticJoint(f"{arm}_held", G, body.body_frame(), [0.0, 0.0, 1.0], 0.0, PARKED))
