"""The simulated world: one Drake diagram with the humanoid, the furniture, the objects,
the overhead RGB-D camera and a replaceable joint-command source.

`build_world(scenario)` is the one factory. The `World` it returns is the handle that
teachers, perception and execution use: apply a layout, render the camera, read the
objects' true poses, command the arms and simulate until the objects rest. It renders
only the scene as it is: perception gets no frame that shows the scene with knowledge the
robot lacks (objects hidden, the shelf where the simulator knows it stands).

The shelf is a rigid body on a planar joint (x, y, yaw) above the table top, so that a
layout moves it without rebuilding the diagram; the joint is locked while simulating.
Objects are free bodies; objects that a layout leaves out are hidden far below the floor.
"""

import copy
import dataclasses
import math

import numpy as np
import numpy.typing as npt
from pydrake.geometry import (
    MakeRenderEngineVtk,
    Meshcat,
    MeshcatVisualizer,
    MeshcatVisualizerParams,
    RenderEngineVtkParams,
    Role,
    SceneGraph,
)
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant
from pydrake.multibody.math import SpatialVelocity
from pydrake.multibody.tree import Frame, ModelInstanceIndex, RigidBody
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Context, Diagram, DiagramBuilder
from pydrake.systems.sensors import RgbdSensor
from pydrake.trajectories import Trajectory

from executor.world.control import JointCommandSource
from executor.world.layout import Layout
from executor.world.models import (
    ARM_JOINTS,
    FINGER_JOINTS,
    PAD_GEOMETRY,
    SceneModels,
    add_scene_models,
    check_models,
    exclude_shelf_table_collisions,
    scale_finger_friction,
)
from executor.world.scenario import Scenario
from executor.world.tasks import ObjectTruth, ShelfPose
from executor.world.typed_yaml import ScenarioError
from perception.camera import CameraModel

FloatArray = npt.NDArray[np.float64]

# Objects below this height are hidden (not part of the scene).
HIDDEN_BELOW_Z = -1.0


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


