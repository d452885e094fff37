"""The simulated world: one Drake diagram with the humanoid, the furniture, the objects,
the overhead RGB-D camera and a replaceable joint-command source.

`build_world(scenario)` is the one factory. The `World` it returns is the handle that
teachers, perception and execution use: apply a layout, render the camera (and a
background frame of the fixtures alone), read the objects' true poses, command the arms
and simulate until the objects rest.

The shelf is a rigid body on a planar joint (x, y, yaw) above the table top, so that a
layout moves it without rebuilding the diagram; the joint is locked while simulating.
Objects are free bodies; objects that a layout leaves out are hidden far below the floor.
"""

import copy
import dataclasses
import math
from pathlib import Path

import numpy as np
import numpy.typing as npt
from pydrake.common.schema import Transform
from pydrake.common.value import AbstractValue
from pydrake.geometry import (
    Box,
    CollisionFilterDeclaration,
    Cylinder,
    GeometrySet,
    MakeRenderEngineVtk,
    Meshcat,
    MeshcatVisualizer,
    MeshcatVisualizerParams,
    ProximityProperties,
    RenderEngineVtkParams,
    Role,
    RoleAssign,
    SceneGraph,
)
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import (
    AddModel,
    AddWeld,
    ModelDirective,
    ModelDirectives,
    Parser,
    ProcessModelDirectives,
)
from pydrake.multibody.plant import AddMultibodyPlant, CoulombFriction, MultibodyPlant
from pydrake.multibody.math import SpatialVelocity
from pydrake.multibody.tree import FixedOffsetFrame, Frame, ModelInstanceIndex, PlanarJoint, RigidBody
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, Context, Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.sensors import RgbdSensor
from pydrake.trajectories import Trajectory

from executor.world.layout import Layout
from executor.world.scenario import MODELS_PACKAGE_XML, Scenario, ScenarioError
from executor.world.tasks import ObjectTruth, ShelfPose
from perception.camera import CameraModel

FloatArray = npt.NDArray[np.float64]

# Joint names of one arm (prefixed by the arm's name, e.g. "left_elbow"), shoulder to wrist.
ARM_JOINTS = ("shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow", "wrist_yaw", "wrist_pitch", "wrist_roll")
# Joint names of one gripper's fingers; each finger's position is its pad's distance from
# the gripper's centre plane, so the opening is their sum (0 to 0.10 m).
FINGER_JOINTS = ("finger_1_joint", "finger_2_joint")
# Objects below this height are hidden (not part of the scene).
HIDDEN_BELOW_Z = -1.0
# The name of the finger pads' collision geometries in the robot's model.
PAD_GEOMETRY = "pad"


@dataclasses.dataclass(frozen=True)
class SceneModels:
    """The model instances of one scene, as added to a plant by `add_scene_models`."""

    robot: ModelInstanceIndex
    floor: ModelInstanceIndex
    table: ModelInstanceIndex
    shelf: ModelInstanceIndex
    shelf_joint: PlanarJoint
    objects: dict[str, ModelInstanceIndex]


def model_url(file: str) -> str:
    """A model directive's URL for a scenario file entry (package:// or an absolute path)."""
    return file if "://" in file else Path(file).resolve().as_uri()


def add_scene_models(plant: MultibodyPlant, scenario: Scenario, *, objects: bool = True) -> SceneModels:
    """Add the robot, floor, table, shelf (on its planar joint) and, optionally, the objects
    to an unfinalised plant; the robot, floor and table are welded to the world."""
    parser = Parser(plant)
    # Our models refer to each other as package://grounded_goals/...
    parser.package_map().AddPackageXml(str(MODELS_PACKAGE_XML))
    table_x, table_y = scenario.table.center_xy
    directives = [
        ModelDirective(add_model=AddModel(name="humanoid", file=model_url(scenario.robot.file))),
        ModelDirective(
            add_weld=AddWeld(
                parent="world",
                child=f"humanoid::{scenario.robot.base_frame}",
                X_PC=Transform(translation=np.asarray(scenario.robot.base_xyz, dtype=float)),
            )
        ),
        ModelDirective(add_model=AddModel(name="floor", file=model_url(scenario.floor_file))),
        ModelDirective(add_weld=AddWeld(parent="world", child="floor::floor")),
        ModelDirective(add_model=AddModel(name="table", file=model_url(scenario.table.file))),
        ModelDirective(
            add_weld=AddWeld(
                parent="world",
                child="table::table_top",
                X_PC=Transform(translation=np.array([table_x, table_y, scenario.table.top_z])),
            )
        ),
        ModelDirective(add_model=AddModel(name="shelf", file=model_url(scenario.shelf.file))),
    ]
    if objects:
        directives += [ModelDirective(add_model=AddModel(name=o.name, file=model_url(o.file))) for o in scenario.objects]
    added = {info.model_name: info.model_instance for info in ProcessModelDirectives(ModelDirectives(directives=directives), parser)}
    # The shelf slides and turns on the table top: a planar joint at the shelf top's height.
    shelf_instance = added["shelf"]
    F = plant.AddFrame(
        FixedOffsetFrame("shelf_plane", plant.world_frame(), RigidTransform([0.0, 0.0, scenario.shelf_z()]))
    )
    shelf_joint = plant.AddJoint(
        PlanarJoint("shelf_planar", F, plant.GetBodyByName("shelf", shelf_instance).body_frame(), np.full(3, 50.0))
    )
    x, y, yaw_deg = scenario.shelf.default_pose
    shelf_joint.set_default_translation([x, y])
    shelf_joint.set_default_rotation(math.radians(yaw_deg))
    return SceneModels(
        robot=added["humanoid"],
        floor=added["floor"],
        table=added["table"],
        shelf=shelf_instance,
        shelf_joint=shelf_joint,
        objects={o.name: added[o.name] for o in scenario.objects} if objects else {},
    )


def scale_finger_friction(plant: MultibodyPlant, scene_graph: SceneGraph, robot: ModelInstanceIndex,
                          scale: float) -> int:
    """Multiply the friction coefficients (static and dynamic) of the robot's finger pads
    by `scale`, in the scene graph's model (before any context is made); the pads' other
    proximity properties stay. Returns how many pads were changed."""
    inspector = scene_graph.model_inspector()
    changed = 0
    for body_index in plant.GetBodyIndices(robot):
        for gid in plant.GetCollisionGeometriesForBody(plant.get_body(body_index)):
            if inspector.GetName(gid).rsplit("::", 1)[-1] != PAD_GEOMETRY:
                continue
            properties = ProximityProperties(inspector.GetProximityProperties(gid))
            friction = properties.GetProperty("material", "coulomb_friction")
            properties.UpdateProperty("material", "coulomb_friction", CoulombFriction(
                scale * friction.static_friction(), scale * friction.dynamic_friction()))
            scene_graph.AssignRole(plant.get_source_id(), gid, properties, RoleAssign.kReplace)
            changed += 1
    return changed


def exclude_shelf_table_collisions(plant: MultibodyPlant, scene_graph: SceneGraph, models: SceneModels) -> None:
    """The shelf rests on the table by its joint, not by contact: filter that pair."""
    shelf_ids = plant.GetCollisionGeometriesForBody(plant.GetBodyByName("shelf", models.shelf))
    table_ids = plant.GetCollisionGeometriesForBody(plant.GetBodyByName("table_top", models.table))
    scene_graph.collision_filter_manager().Apply(
        CollisionFilterDeclaration().ExcludeBetween(GeometrySet(shelf_ids), GeometrySet(table_ids))
    )


@dataclasses.dataclass
class _Command:
    """What a JointCommandSource outputs: a hold position, and optionally a trajectory."""

    q_hold: FloatArray
    trajectory: Trajectory | None = None
    derivative: Trajectory | None = None
    rows: npt.NDArray[np.int64] | None = None


class JointCommandSource(LeafSystem):
    """The desired state [q; v] of the robot's PD actuators, from a replaceable trajectory.

    The command vector has one entry per actuated joint in the order of `names` (for the
    humanoid: the left arm's 7 joints, its 2 fingers, then the same for the right arm). The
    trajectory lives in a context parameter, so it can be replaced between (or during) runs
    without rebuilding the diagram. Before its start time the trajectory's first value is
    held, after its end its last; without a trajectory the hold position is output with
    zero velocity.
    """

    def __init__(self, names: list[str], q_hold: npt.ArrayLike) -> None:
        super().__init__()
        self.names = list(names)
        q0 = np.asarray(q_hold, dtype=np.float64).copy()
        if q0.shape != (len(self.names),):
            raise ValueError(f"q_hold has shape {q0.shape}, expected ({len(self.names)},)")
        self._command_index = self.DeclareAbstractParameter(AbstractValue.Make(_Command(q_hold=q0)))
        self.DeclareVectorOutputPort("desired_state", 2 * len(self.names), self._calc_desired_state)

    def set_trajectory(self, context: Context, trajectory: Trajectory, *, rows: npt.ArrayLike | None = None) -> None:
        """Follow `trajectory` (times are simulation times).

        Args:
            context: the root (diagram) context.
            trajectory: a Drake trajectory (e.g. PiecewisePolynomial) with one row per
                commanded joint in `rows`.
            rows: indices into `names` that the trajectory's rows command (default: all);
                the other joints keep the current hold position.
        """
        rows_ = np.arange(len(self.names)) if rows is None else np.asarray(rows, dtype=np.int64)
        if trajectory.rows() != len(rows_) or trajectory.cols() != 1:
            raise ValueError(
                f"the trajectory has {trajectory.rows()} x {trajectory.cols()} values, expected {len(rows_)} x 1"
            )
        current = self._command(context)
        command = _Command(current.q_hold.copy(), trajectory, trajectory.MakeDerivative(), rows_)
        # The joints that the trajectory commands hold its last value once it ends.
        command.q_hold[rows_] = trajectory.value(trajectory.end_time()).ravel()
        self._set_command(context, command)

    def hold(self, context: Context, q: npt.ArrayLike) -> None:
        """Drop any trajectory and hold the positions `q` (one per name)."""
        q_ = np.asarray(q, dtype=np.float64).copy()
        if q_.shape != (len(self.names),):
            raise ValueError(f"q has shape {q_.shape}, expected ({len(self.names)},)")
        self._set_command(context, _Command(q_hold=q_))

    def desired_state(self, context: Context) -> FloatArray:
        """The current output [q; v] (root context)."""
        return self.get_output_port(0).Eval(self.GetMyContextFromRoot(context)).copy()

    def _command(self, root_context: Context) -> _Command:
        return self.GetMyContextFromRoot(root_context).get_abstract_parameter(self._command_index).get_value()

    def _set_command(self, root_context: Context, command: _Command) -> None:
        own = self.GetMyMutableContextFromRoot(root_context)
        own.get_mutable_abstract_parameter(self._command_index).set_value(command)

    def _calc_desired_state(self, context: Context, output: BasicVector) -> None:
        command: _Command = context.get_abstract_parameter(self._command_index).get_value()
        q = command.q_hold.copy()
        v = np.zeros_like(q)
        if command.trajectory is not None:
            traj = command.trajectory
            t = context.get_time()
            t_clamped = min(max(t, traj.start_time()), traj.end_time())
            q[command.rows] = traj.value(t_clamped).ravel()
            if traj.start_time() <= t <= traj.end_time():
                v[command.rows] = command.derivative.value(t).ravel()
        output.SetFromVector(np.concatenate([q, v]))


@dataclasses.dataclass(frozen=True)
class SettleResult:
    """The outcome of `World.settle`: whether every visible object came to rest, when
    (simulation time, s), and the largest object speed at the end (m/s)."""

    settled: bool
    time: float
    max_speed: float


class World:
    """The handle on a built world. Create it with `build_world`.

    Attributes:
        scenario: the scenario it was built from.
        diagram: the Drake diagram.
        plant, scene_graph: its MultibodyPlant and SceneGraph.
        sensor: the overhead RgbdSensor.
        command_source: the JointCommandSource feeding the robot's PD actuators.
        models: the model instances (robot, furniture, objects).
        meshcat: the Meshcat instance, when visualised.
    """

    def __init__(
        self,
        *,
        scenario: Scenario,
        diagram: Diagram,
        plant: MultibodyPlant,
        scene_graph: SceneGraph,
        sensor: RgbdSensor,
        command_source: JointCommandSource,
        models: SceneModels,
        meshcat: Meshcat | None,
    ) -> None:
        self.scenario = scenario
        self.diagram = diagram
        self.plant = plant
        self.scene_graph = scene_graph
        self.sensor = sensor
        self.command_source = command_source
        self.models = models
        self.meshcat = meshcat
        self._bodies = {name: plant.GetBodyByName("body", inst) for name, inst in models.objects.items()}
        self._scratch = self.create_context()

    # --- The robot.

    @property
    def robot(self) -> ModelInstanceIndex:
        return self.models.robot

    @property
    def arms(self) -> list[str]:
        return list(self.scenario.robot.arms)

    @property
    def command_names(self) -> list[str]:
        """The commanded joints, in the order of the command vector and of robot_positions."""
        return list(self.command_source.names)

    def arm_joint_names(self, arm: str) -> list[str]:
        """The 7 joints of `arm`, shoulder to wrist."""
        self._check_arm(arm)
        return [f"{arm}_{j}" for j in ARM_JOINTS]

    def finger_joint_names(self, arm: str) -> list[str]:
        self._check_arm(arm)
        return [f"{arm}_{j}" for j in FINGER_JOINTS]

    def command_rows(self, arm: str, *, fingers: bool = True) -> npt.NDArray[np.int64]:
        """Indices into the command vector of `arm`'s 7 joints (and then its 2 fingers)."""
        names = self.arm_joint_names(arm) + (self.finger_joint_names(arm) if fingers else [])
        return np.array([self.command_names.index(n) for n in names], dtype=np.int64)

    def position_indices(self, arm: str, *, fingers: bool = False) -> npt.NDArray[np.int64]:
        """Indices of `arm`'s joints (and fingers) in the plant's full position vector."""
        names = self.arm_joint_names(arm) + (self.finger_joint_names(arm) if fingers else [])
        return np.array([self.plant.GetJointByName(n, self.robot).position_start() for n in names], dtype=np.int64)

    def gripper_frame(self, arm: str) -> Frame:
        """The tool frame G of `arm`'s gripper: at the pads' centre, z_G along the approach
        (out of the fingers), the fingers closing along y_G."""
        self._check_arm(arm)
        return self.plant.GetFrameByName(f"{arm}_tool", self.robot)

    def home_positions(self) -> FloatArray:
        """The home configuration, ordered as `command_names`."""
        home = self.scenario.robot.home
        return np.array([home.get(n, 0.0) for n in self.command_names])

    def robot_positions(self, context: Context) -> FloatArray:
        """The robot's joint positions, ordered as `command_names`."""
        plant_context = self.plant.GetMyContextFromRoot(context)
        q = self.plant.GetPositions(plant_context)
        return np.array([q[self.plant.GetJointByName(n, self.robot).position_start()] for n in self.command_names])

    def set_robot_positions(self, context: Context, q: npt.ArrayLike, *, hold: bool = True) -> None:
        """Put the robot at `q` (ordered as `command_names`) at rest, and (by default) make
        the command source hold it there."""
        q_ = np.asarray(q, dtype=np.float64)
        plant_context = self.plant.GetMyMutableContextFromRoot(context)
        q_full = self.plant.GetPositions(plant_context)
        v_full = self.plant.GetVelocities(plant_context)
        for name, value in zip(self.command_names, q_):
            joint = self.plant.GetJointByName(name, self.robot)
            q_full[joint.position_start()] = value
            v_full[joint.velocity_start()] = 0.0
        self.plant.SetPositions(plant_context, q_full)
        self.plant.SetVelocities(plant_context, v_full)
        if hold:
            self.command_source.hold(context, q_)

    def set_trajectory(self, context: Context, trajectory: Trajectory, *, arm: str | None = None) -> None:
        """Command a joint trajectory: 18 rows (all of `command_names`) or, with `arm`, 9
        rows (that arm's 7 joints then its 2 fingers) while the rest holds still."""
        rows = None if arm is None else self.command_rows(arm)
        self.command_source.set_trajectory(context, trajectory, rows=rows)

    # --- The scene.

    @property
    def object_names(self) -> list[str]:
        return list(self._bodies)

    def object_body(self, name: str) -> RigidBody:
        try:
            return self._bodies[name]
        except KeyError:
            raise KeyError(f"no object {name!r}; objects: {self.object_names}") from None

    def create_context(self) -> Context:
        """A new root context: robot at home, shelf at its default pose (locked), every
        object hidden."""
        context = self.diagram.CreateDefaultContext()
        self.set_robot_positions(context, self.home_positions())
        self.hide_objects(context)
        self.set_shelf_pose(context, ShelfPose.default(self.scenario))
        return context

    def apply_layout(self, context: Context, layout: Layout) -> None:
        """Move the shelf and the objects to `layout` (at rest); hide the objects it omits."""
        self.set_shelf_pose(context, layout.shelf)
        plant_context = self.plant.GetMyMutableContextFromRoot(context)
        self.hide_objects(context, [n for n in self.object_names if n not in layout.poses])
        for name, X_WO in layout.poses.items():
            body = self.object_body(name)
            self.plant.SetFreeBodyPose(plant_context, body, RigidTransform(np.asarray(X_WO)))
            self.plant.SetFreeBodySpatialVelocity(plant_context, body, _zero_velocity())

    def hide_objects(self, context: Context, names: list[str] | None = None) -> None:
        """Move objects (default: all) far below the floor, apart, at rest."""
        plant_context = self.plant.GetMyMutableContextFromRoot(context)
        for name in self.object_names if names is None else names:
            i = self.object_names.index(name)
            X_WO = RigidTransform([50.0 + 2.0 * i, 50.0, -10.0])
            self.plant.SetFreeBodyPose(plant_context, self.object_body(name), X_WO)
            self.plant.SetFreeBodySpatialVelocity(plant_context, self.object_body(name), _zero_velocity())

    def shelf_pose(self, context: Context) -> ShelfPose:
        plant_context = self.plant.GetMyContextFromRoot(context)
        joint = self.models.shelf_joint
        x, y = joint.get_translation(plant_context)
        return ShelfPose(float(x), float(y), float(joint.get_rotation(plant_context)))

    def set_shelf_pose(self, context: Context, pose: ShelfPose) -> None:
        """Move the shelf (at rest) and lock its joint, so that it stays put in simulation."""
        plant_context = self.plant.GetMyMutableContextFromRoot(context)
        joint = self.models.shelf_joint
        joint.Unlock(plant_context)
        joint.set_translation(plant_context, [pose.x, pose.y])
        joint.set_rotation(plant_context, pose.yaw)
        joint.set_translational_velocity(plant_context, [0.0, 0.0])
        joint.set_angular_velocity(plant_context, 0.0)
        joint.Lock(plant_context)

    def object_poses(self, context: Context, *, include_hidden: bool = False) -> dict[str, RigidTransform]:
        """Ground truth: each object's pose X_WO (objects in the scene; hidden ones too if asked)."""
        plant_context = self.plant.GetMyContextFromRoot(context)
        poses = {name: self.plant.EvalBodyPoseInWorld(plant_context, body) for name, body in self._bodies.items()}
        if include_hidden:
            return poses
        return {name: X for name, X in poses.items() if X.translation()[2] > HIDDEN_BELOW_Z}

    def object_truths(self, context: Context) -> list[ObjectTruth]:
        """The visible objects as ObjectTruth (name, kind, colour, X_WO) for the predicates."""
        out = []
        for name, X in self.object_poses(context).items():
            spec = self.scenario.object(name)
            out.append(ObjectTruth(name, spec.kind, spec.colour, X.GetAsMatrix4()))
        return out

    def object_speeds(self, context: Context) -> dict[str, float]:
        """Each visible object's speed (m/s): linear speed plus angular speed times 5 cm."""
        plant_context = self.plant.GetMyContextFromRoot(context)
        out = {}
        for name in self.object_poses(context):
            V = self.plant.EvalBodySpatialVelocityInWorld(plant_context, self.object_body(name))
            out[name] = float(np.linalg.norm(V.translational()) + 0.05 * np.linalg.norm(V.rotational()))
        return out

    # --- The camera.

    def camera_model(self) -> CameraModel:
        """The overhead camera's intrinsics and pose, as the renderer uses them, in OpenCV's
        pixel convention (pixel (u, v)'s centre at (u, v)): Drake's intrinsics put the
        centre of pixel (0, 0) at (0.5, 0.5), so the principal point moves half a pixel."""
        color = self.sensor.default_color_render_camera()
        info = color.core().intrinsics()
        cx, cy = info.center_x() - 0.5, info.center_y() - 0.5
        K = np.array([[info.focal_x(), 0.0, cx], [0.0, info.focal_y(), cy], [0.0, 0.0, 1.0]])
        X_WC = self.sensor.default_X_PB() @ color.core().sensor_pose_in_camera_body()
        return CameraModel(info.width(), info.height(), K, X_WC.GetAsMatrix4())

    def render(self, context: Context) -> tuple[npt.NDArray[np.uint8], npt.NDArray[np.float32]]:
        """The overhead colour image (H, W, 3) uint8 RGB and depth (H, W) float32 (z in the
        camera frame, metres; inf where nothing is within the depth range)."""
        sensor_context = self.sensor.GetMyContextFromRoot(context)
        rgba = self.sensor.color_image_output_port().Eval(sensor_context)
        depth = self.sensor.depth_image_32F_output_port().Eval(sensor_context)
        return (
            np.array(rgba.data[:, :, :3], dtype=np.uint8, copy=True),
            np.array(depth.data[:, :, 0], dtype=np.float32, copy=True),
        )

    def render_labels(self, context: Context) -> npt.NDArray[np.int32]:
        """The label image (H, W): each pixel's body label (see `object_label`)."""
        sensor_context = self.sensor.GetMyContextFromRoot(context)
        return np.array(self.sensor.label_image_output_port().Eval(sensor_context).data[:, :, 0], dtype=np.int32)

    def object_label(self, name: str) -> int:
        """The label an object's pixels carry in `render_labels`."""
        return int(self.object_body(name).index())

    def render_background(self, context: Context, shelf_pose: ShelfPose | None = None) -> tuple[
        npt.NDArray[np.uint8], npt.NDArray[np.float32]
    ]:
        """The camera's view of the fixtures alone: the robot as in `context`, the shelf at
        `shelf_pose` (default: as in `context`), every object hidden. `context` is unchanged."""
        self.set_robot_positions(self._scratch, self.robot_positions(context), hold=False)
        self.set_shelf_pose(self._scratch, self.shelf_pose(context) if shelf_pose is None else shelf_pose)
        return self.render(self._scratch)

    # --- Simulation.

    def make_simulator(self, context: Context) -> Simulator:
        """A simulator of the diagram that owns (a reference to) `context`."""
        simulator = Simulator(self.diagram, context)
        simulator.Initialize()
        return simulator

    def settle(self, simulator: Simulator, *, max_time: float = 2.0, tol: float = 2e-3, step: float = 0.05) -> SettleResult:
        """Advance until every visible object moves slower than `tol` (m/s) at two checks
        `step` apart, or `max_time` seconds of simulation have passed."""
        context = simulator.get_mutable_context()
        start = context.get_time()
        calm = 0
        speed = math.inf
        while context.get_time() - start < max_time - 1e-9:
            simulator.AdvanceTo(min(context.get_time() + step, start + max_time))
            speeds = self.object_speeds(context)
            speed = max(speeds.values(), default=0.0)
            calm = calm + 1 if speed < tol else 0
            if calm >= 2:
                return SettleResult(True, context.get_time(), speed)
        return SettleResult(False, context.get_time(), speed)

    def _check_arm(self, arm: str) -> None:
        if arm not in self.arms:
            raise ValueError(f"unknown arm {arm!r}; arms: {self.arms}")


def _zero_velocity() -> SpatialVelocity:
    return SpatialVelocity(np.zeros(3), np.zeros(3))


def build_world(scenario: Scenario, *, meshcat: Meshcat | None = None, time_step: float | None = None) -> World:
    """Build the simulation diagram of a scenario.

    Args:
        scenario: the world to build.
        meshcat: when given, a MeshcatVisualizer shows the scene there.
        time_step: overrides `scenario.plant_config.time_step` (s), e.g. 0.005 for fast tests.

    Returns:
        The World handle.

    Raises:
        ScenarioError: the models do not match the scenario's geometry.
    """
    builder = DiagramBuilder()
    # MultibodyPlant and SceneGraph, configured as the scenario says (docs/design.md §8).
    plant_config = copy.deepcopy(scenario.plant_config)
    if time_step is not None:
        plant_config.time_step = time_step
    plant, scene_graph = AddMultibodyPlant(plant_config, builder)
    # The robot, the furniture and the objects.
    models = add_scene_models(plant, scenario)
    # Gravity compensation: the PD actuators need not hold the arms up.
    plant.set_gravity_enabled(models.robot, False)
    # The plant is complete.
    plant.Finalize()
    exclude_shelf_table_collisions(plant, scene_graph, models)
    check_models(plant, scene_graph, models, scenario)
    # An injected fault: slippery finger pads.
    if scenario.faults.finger_friction_scale != 1.0:
        if scale_finger_friction(plant, scene_graph, models.robot, scenario.faults.finger_friction_scale) == 0:
            raise ScenarioError("faults.finger_friction_scale", f"the robot model {scenario.robot.file} has no "
                                f"collision geometry named {PAD_GEOMETRY!r} to make slippery",
                                path=scenario.source_path or "scenario")
    # The overhead RGB-D camera, rendered headless by VTK.
    sensor = _add_camera(builder, scene_graph, scenario)
    # The joint commands, into the plant's PD actuators as desired states [q; v].
    names = [plant.get_joint_actuator(i).joint().name() for i in plant.GetJointActuatorIndices(models.robot)]
    home = np.array([scenario.robot.home.get(n, 0.0) for n in names])
    command_source = builder.AddNamedSystem("command_source", JointCommandSource(names, home))
    builder.Connect(command_source.get_output_port(0), plant.get_desired_state_input_port(models.robot))
    # Optional visualisation.
    if meshcat is not None:
        MeshcatVisualizer.AddToBuilder(
            builder, scene_graph, meshcat, MeshcatVisualizerParams(role=Role.kIllustration)
        )
    diagram = builder.Build()
    diagram.set_name("grounded_goals_world")
    return World(
        scenario=scenario,
        diagram=diagram,
        plant=plant,
        scene_graph=scene_graph,
        sensor=sensor,
        command_source=command_source,
        models=models,
        meshcat=meshcat,
    )


def _add_camera(builder: DiagramBuilder, scene_graph: SceneGraph, scenario: Scenario) -> RgbdSensor:
    config = scenario.camera
    params = config.renderer_class
    if isinstance(params, str):
        params = RenderEngineVtkParams(backend="")
    if not isinstance(params, RenderEngineVtkParams):
        raise ScenarioError("camera.renderer_class", "only !RenderEngineVtkParams is supported",
                            path=scenario.source_path or "scenario")
    if not scene_graph.HasRenderer(config.renderer_name):
        scene_graph.AddRenderer(config.renderer_name, MakeRenderEngineVtk(params))
    color, depth = config.MakeCameras()
    sensor = builder.AddNamedSystem(
        f"{config.name}_camera",
        RgbdSensor(
            parent_id=scene_graph.world_frame_id(),
            X_PB=config.X_PB.GetDeterministicValue(),
            color_camera=color,
            depth_camera=depth,
        ),
    )
    builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
    return sensor


def _body_extent(
    plant: MultibodyPlant, scene_graph: SceneGraph, body: RigidBody
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The bounding box of a body's collision geometries in its frame: extent, low and
    high corners."""
    inspector = scene_graph.model_inspector()
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    for gid in plant.GetCollisionGeometriesForBody(body):
        shape = inspector.GetShape(gid)
        X_BG = inspector.GetPoseInFrame(gid)
        if isinstance(shape, Box):
            half = 0.5 * np.array([shape.width(), shape.depth(), shape.height()])
        elif isinstance(shape, Cylinder):
            half = np.array([shape.radius(), shape.radius(), 0.5 * shape.length()])
        else:
            continue
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
        p = corners @ X_BG.rotation().matrix().T + X_BG.translation()
        lo, hi = np.minimum(lo, p.min(0)), np.maximum(hi, p.max(0))
    return hi - lo, lo, hi


def check_models(plant: MultibodyPlant, scene_graph: SceneGraph, models: SceneModels, scenario: Scenario) -> None:
    """Check that the models' geometry matches the sizes the scenario states (the layouts and
    the true predicates use the scenario's numbers)."""
    where = scenario.source_path or "scenario"
    tol = 1e-3
    size, _, hi = _body_extent(plant, scene_graph, plant.GetBodyByName("table_top", models.table))
    if np.any(np.abs(size[:2] - scenario.table.size) > tol) or abs(hi[2]) > tol:
        raise ScenarioError("table.size", f"the table model's top is {size[:2].round(3).tolist()} m with its "
                            f"top at z = {hi[2]:.3f} in its frame; the scenario says {scenario.table.size}", path=where)
    size, lo, hi = _body_extent(plant, scene_graph, plant.GetBodyByName("shelf", models.shelf))
    if np.any(np.abs(size[:2] - scenario.shelf.size) > tol) or abs(hi[2]) > tol or abs(-lo[2] - scenario.shelf.height) > tol:
        raise ScenarioError("shelf", f"the shelf model is {size.round(3).tolist()} m (top at {hi[2]:.3f}); the "
                            f"scenario says size {scenario.shelf.size}, height {scenario.shelf.height}", path=where)
    for i, obj in enumerate(scenario.objects):
        size, _, _ = _body_extent(plant, scene_graph, plant.GetBodyByName("body", models.objects[obj.name]))
        expected = np.asarray(scenario.kinds[obj.kind].size)
        if np.any(np.abs(size - expected) > tol):
            raise ScenarioError(f"objects[{i}]", f"{obj.file} is {size.round(4).tolist()} m, but kind "
                                f"{obj.kind!r} says {expected.tolist()}", path=where)
