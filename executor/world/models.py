"""The scene's models in a plant: the robot, the furniture (the shelf on its planar joint)
and the objects, added from the scenario's model files and checked against its sizes.

The simulation (`executor.world.diagram`) and the planning copies of the scene
(`executor.motion.scene`) add the same models with `add_scene_models`.
"""

import dataclasses
import math
from pathlib import Path

import numpy as np
import numpy.typing as npt
from pydrake.common.schema import Transform
from pydrake.geometry import (
    Box,
    CollisionFilterDeclaration,
    Cylinder,
    GeometrySet,
    ProximityProperties,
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
from pydrake.multibody.plant import CoulombFriction, MultibodyPlant
from pydrake.multibody.tree import FixedOffsetFrame, ModelInstanceIndex, PlanarJoint, RigidBody

from executor.world.scenario import MODELS_PACKAGE_XML, Scenario
from executor.world.typed_yaml import ScenarioError

FloatArray = npt.NDArray[np.float64]

# Joint names of one arm (prefixed by the arm's name, e.g. "left_elbow"), shoulder to wrist.
ARM_JOINTS = ("shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow", "wrist_yaw", "wrist_pitch", "wrist_roll")
# Joint names of one gripper's fingers; each finger's position is its pad's distance from
# the gripper's centre plane, so the opening is their sum (0 to 0.10 m).
FINGER_JOINTS = ("finger_1_joint", "finger_2_joint")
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
