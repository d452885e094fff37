"""The scenario: everything that defines one simulated tabletop world, as typed YAML.

A scenario file names the models (robot, furniture, objects), where the furniture stands,
the overhead camera, the physics settings, the tasks T1-T5 of the paper with their true
predicates, and how random layouts are drawn. It is loaded with Drake's typed YAML loader
(`yaml_load_typed`) into the `Scenario` dataclass below, after a check of its keys that
names the file and the exact key of any mistake (with the closest valid key).

Everything numeric is in SI units (metres, radians unless a field says degrees) and in the
world frame W, which is the robot frame (see executor/__init__.py).

This module has no `from __future__ import annotations`: `yaml_load_typed` reads the field
types from `dataclasses.fields`, which that import would turn into strings.
"""

import copy
import dataclasses as dc
import difflib
import math
import os
from pathlib import Path
from typing import Any

import yaml
from pydrake.common.yaml import yaml_load_typed
from pydrake.multibody.plant import MultibodyPlantConfig
from pydrake.systems.sensors import CameraConfig

from executor import PROJECT_ROOT
from executor.world.typed_yaml import ScenarioError, check_document, yaml_error

# Where the repository keeps its models and scenarios.
MODELS_PACKAGE_XML = PROJECT_ROOT / "models" / "package.xml"
SCENARIOS_DIR = PROJECT_ROOT / "scenarios"
DEFAULT_SCENARIO = SCENARIOS_DIR / "default.scenario.yaml"

# The names that enum-like fields accept.
KIND_SHAPES = ("box", "cylinder_x", "cylinder_z")
SOURCES = ("table", "shelf")
REGIONS = ("shelf_top", "table_left", "table_right", "table")
CONTACT_MODELS = ("hydroelastic_with_fallback", "hydroelastic", "point")
CONTACT_APPROXIMATIONS = ("lagged", "sap", "similar")


@dc.dataclass(kw_only=True)
class RobotSpec:
    """The humanoid."""

    # The robot's model file (package://grounded_goals/... or a path relative to the scenario).
    file: str = "package://grounded_goals/humanoid/humanoid.sdf"
    # The model's frame that is welded to the world, and where (x, y, z in W, metres).
    base_frame: str = "torso"
    base_xyz: list[float] = dc.field(default_factory=lambda: [0.0, 0.0, 0.0])
    # The home configuration by joint name (rad or m); joints not named are at 0.
    home: dict[str, float] = dc.field(default_factory=dict)
    # The arms, each the prefix of its joint and frame names ("left" -> left_elbow, left_tool).
    arms: list[str] = dc.field(default_factory=lambda: ["left", "right"])


@dc.dataclass(kw_only=True)
class TableSpec:
    """The table, welded to the world. Its top is an axis-aligned rectangle in W."""

    # The table's model file; its model frame is the centre of the top surface.
    file: str = "package://grounded_goals/furniture/table.sdf"
    # Centre of the top surface in W (x, y), metres.
    center_xy: list[float] = dc.field(default_factory=lambda: [0.34, 0.0])
    # Height of the top surface above the floor (m).
    top_z: float = 0.75
    # Extent of the top along W's x (depth) and y (width), metres; must match the model.
    size: list[float] = dc.field(default_factory=lambda: [0.38, 0.90])


@dc.dataclass(kw_only=True)
class ShelfSpec:
    """The transportable shelf: a raised platform on the table, with a coloured marker."""

    # The shelf's model file; its model frame S is the centre of the top surface.
    file: str = "package://grounded_goals/furniture/shelf.sdf"
    # Extent of the top along S's x (depth) and y (width), metres; must match the model.
    size: list[float] = dc.field(default_factory=lambda: [0.20, 0.30])
    # Height of the top surface above the table top (m).
    height: float = 0.12
    # Centre (x, y) of the marker strip in S, and its extent along S's x and y (m).
    marker_center: list[float] = dc.field(default_factory=lambda: [0.085, 0.0])
    marker_size: list[float] = dc.field(default_factory=lambda: [0.02, 0.08])
    # Colour name of the marker (see `colours`).
    marker_colour: str = "magenta"
    # The region where layouts put the shelf: ranges of S's origin x and y in W (m) and of
    # its yaw about z (degrees).
    x_range: list[float] = dc.field(default_factory=lambda: [0.32, 0.36])
    y_range: list[float] = dc.field(default_factory=lambda: [-0.05, 0.05])
    yaw_range_deg: list[float] = dc.field(default_factory=lambda: [-20.0, 20.0])
    # The shelf's pose in the scene as built, before any layout: x, y (m), yaw (degrees).
    default_pose: list[float] = dc.field(default_factory=lambda: [0.34, 0.0, 0.0])


@dc.dataclass(kw_only=True)
class KindSpec:
    """The geometry of one kind of object, which layouts and the true predicates use."""

    # "box", "cylinder_x" (a cylinder lying along O's x) or "cylinder_z" (upright).
    shape: str = "box"
    # Extent of the object along its frame O's x, y, z when resting (m); O is at the centre.
    size: list[float] = dc.field(default_factory=lambda: [0.05, 0.05, 0.05])


@dc.dataclass(kw_only=True)
class ObjectSpec:
    """One object of the scene."""

    # Its unique name (the model instance's name in the plant).
    name: str = ""
    # Its kind (a key of `kinds`) and colour (a key of `colours`).
    kind: str = ""
    colour: str = ""
    # Its model file, whose one link is called "body" with O as its frame.
    file: str = ""


@dc.dataclass(kw_only=True)
class TaskSpec:
    """One task of the paper with its true predicate."""

    # What a person is told.
    description: str = ""
    # The kinds and colours that qualify; an empty list means any.
    kinds: list[str] = dc.field(default_factory=list)
    colours: list[str] = dc.field(default_factory=list)
    # Where the task's objects start: "table" or "shelf".
    source: str = "table"
    # The target region: "shelf_top", "table_left" (y > 0), "table_right" (y < 0) or
    # "table" (the whole top); table regions exclude the shelf's footprint.
    target: str = "shelf_top"
    # The tasks taught before this one whose grounded concepts it is learned with (the
    # paper: T3-T5 with those of T1 and T2); empty: continuous models only.
    transfer_from: list[str] = dc.field(default_factory=list)


@dc.dataclass(kw_only=True)
class LayoutSpec:
    """How random layouts are drawn."""

    # Share of the objects that are not constrained by a task and start on the shelf.
    shelf_share: float = 0.2
    # Gap between the footprints of two objects (m).
    object_clearance: float = 0.02
    # Gap between an object's footprint and the table's edge (m).
    table_margin: float = 0.02
    # Gap between an object's footprint and the shelf top's edge, or the marker (m).
    shelf_margin: float = 0.005
    # Gap between a table object's footprint and the shelf's footprint (m).
    shelf_clearance: float = 0.02
    # How far inside a target region an object "already satisfying" a task is put (m).
    region_margin: float = 0.02
    # Attempts per object, and whole-layout restarts, before giving up.
    attempts_per_object: int = 300
    restarts: int = 50


@dc.dataclass(kw_only=True)
class FaultSpec:
    """Faults injected on purpose, to check that each has a defined outcome. The defaults
    inject none: a scenario without a `faults:` section behaves exactly as before (no
    random draws are added, no property of the world changes).

    The camera's faults apply to every frame the robot captures of a scene (what
    perception reads, `executor.world.camera.Camera`); their random draws come from
    their own generator, seeded by the run's seed, so that layouts and every other choice
    stay those of the seed. The ground truth (poses, grading) is never perturbed.
    """

    # Standard deviation of Gaussian noise added to each colour channel of every captured
    # frame (intensity levels, 0-255).
    pixel_noise: float = 0.0
    # The same for each depth value (m).
    depth_noise: float = 0.0
    # Probability that a captured frame of the scene is lost (each capture independently).
    # The executor captures again, a few times (`ExecutionParams.capture_attempts`), then
    # fails at "perceive" (or "verify"); a recorded demonstration whose W(tS) or W(tE) is
    # lost is dropped with the reason.
    dropped_frame_rate: float = 0.0
    # Frames lost whatever the rate, by their number in the camera's order, from 1: an
    # execution's captures in turn (the first perception first, the verification last),
    # or a demonstration's (1: W(tS), 2: W(tE)).
    dropped_frames: list[int] = dc.field(default_factory=list)
    # Factor on the friction coefficients (static and dynamic) of the robot's finger pads,
    # in [0, 1]. The fingers squeeze hard (about 10 N each), so grasps of the light objects
    # slip only when the pads' friction is nearly gone: 0.05 still holds a tea bag, 0 holds
    # nothing. The executor notices a slip (the fingers close past the object), backs off
    # and tries a new grasp, up to `ExecutionParams.max_attempts`, then fails at "grasp".
    finger_friction_scale: float = 1.0
    # Layouts drawn for a task (`sample_layout`) pack its target region with the other
    # objects (every object but the one left to do), so that no free spot for it is left:
    # the executor fails at "place", the report's room_in_true_region is false. A region
    # the scenario has too few objects to fill is refused (LayoutError).
    fill_target: bool = False
    # Objects that lie on their side in every layout drawn: a box stands on a long edge
    # (turned 90 degrees about its x axis), an upright cylinder (pill bottle) lies along
    # its footprint's y. Markers already lie and cannot be knocked over.
    knocked_over: list[str] = dc.field(default_factory=list)


@dc.dataclass(kw_only=True)
class Scenario:
    """The YAML format of one tabletop world."""

    # Another scenario file (relative to this one) that this file amends: its keys are read
    # first, then this file's; mappings merge key by key, lists are replaced.
    base: str = ""
    # A name and a sentence for people.
    name: str = "default"
    description: str = ""
    # Physics: MultibodyPlant + SceneGraph settings (docs/design.md §8).
    plant_config: MultibodyPlantConfig = dc.field(
        default_factory=lambda: MultibodyPlantConfig(
            time_step=0.002,
            contact_model="hydroelastic_with_fallback",
            discrete_contact_approximation="lagged",
        )
    )
    # The floor model (welded with its top at z = 0).
    floor_file: str = "package://grounded_goals/furniture/floor.sdf"
    robot: RobotSpec = dc.field(default_factory=RobotSpec)
    table: TableSpec = dc.field(default_factory=TableSpec)
    shelf: ShelfSpec = dc.field(default_factory=ShelfSpec)
    # The overhead RGB-D camera: intrinsics (width, height, focal) and pose X_PB in W.
    camera: CameraConfig = dc.field(default_factory=CameraConfig)
    # Colour names and their displayed RGB (0-1), the hues of the objects and marker.
    colours: dict[str, list[float]] = dc.field(default_factory=dict)
    # The kinds of object and their geometry.
    kinds: dict[str, KindSpec] = dc.field(default_factory=dict)
    # The objects of the scene.
    objects: list[ObjectSpec] = dc.field(default_factory=list)
    # The tasks by name (T1-T5 of the paper).
    tasks: dict[str, TaskSpec] = dc.field(default_factory=dict)
    layout: LayoutSpec = dc.field(default_factory=LayoutSpec)
    # Faults injected on purpose (none by default).
    faults: FaultSpec = dc.field(default_factory=FaultSpec)
    # Where the file was read from (set by the loader, not written in YAML).
    source_path: str = ""

    def object(self, name: str) -> ObjectSpec:
        """The object called `name`."""
        for spec in self.objects:
            if spec.name == name:
                return spec
        raise KeyError(f"no object {name!r} in scenario {self.name!r}; objects: {[o.name for o in self.objects]}")

    def task(self, name: str) -> TaskSpec:
        """The task called `name`."""
        try:
            return self.tasks[name]
        except KeyError:
            raise KeyError(f"no task {name!r} in scenario {self.name!r}; tasks: {sorted(self.tasks)}") from None

    def shelf_z(self) -> float:
        """Height of the shelf's top surface above the floor (m)."""
        return self.table.top_z + self.shelf.height


def load_scenario(path: str | os.PathLike | None = None, *, overrides: str | None = None) -> Scenario:
    """Load, check and validate a scenario file.

    Args:
        path: the YAML file; None loads scenarios/default.scenario.yaml.
        overrides: optional YAML text applied on top of the file (e.g. "plant_config:
            {time_step: 0.005}"), checked the same way.

    Returns:
        The scenario, with relative model paths resolved against the file's folder.

    Raises:
        ScenarioError: the file is missing or malformed, has an unknown or misspelt key, a
            value of the wrong type, or fails `validate`; the message names the file and key.
    """
    file = Path(DEFAULT_SCENARIO if path is None else path)
    if not file.is_file():
        problem = "no such scenario file" if not file.exists() else "expected a file, found a folder"
        raise ScenarioError("file", problem, path=file)
    scenario = _load_file(file, chain=())
    if overrides:
        check_document(overrides, where=f"{file} (overrides)", schema=Scenario)
        scenario = _load_typed(overrides, f"{file} (overrides)", defaults=scenario)
    scenario.source_path = str(file)
    _resolve_files(scenario, file.parent)
    validate(scenario, where=file)
    return scenario


def _load_file(file: Path, *, chain: tuple[Path, ...]) -> Scenario:
    """Load one file, on top of its `base` file if it names one."""
    if file.resolve() in chain:
        raise ScenarioError("base", f"the scenarios' bases form a cycle: {' -> '.join(map(str, chain + (file,)))}",
                            path=file)
    text = file.read_text(encoding="utf-8")
    document = check_document(text, where=file, schema=Scenario)
    defaults = Scenario()
    base = document.get("base") if isinstance(document, dict) else None
    if base:
        base_file = (file.parent / str(base)).resolve()
        if not base_file.is_file():
            raise ScenarioError("base", f"no such scenario file {base!r} (relative to this file)", path=file)
        defaults = _load_file(base_file, chain=chain + (file.resolve(),))
        _resolve_files(defaults, base_file.parent)
    scenario = _load_typed(text, file, defaults=defaults)
    scenario.base = ""
    return scenario


def scenario_to_yaml(scenario: Scenario) -> str:
    """The whole scenario as YAML text (e.g. to send it to another process: the Drake
    structs inside it cannot be pickled)."""
    from pydrake.common.yaml import yaml_dump_typed

    return yaml_dump_typed(scenario)


def scenario_from_yaml(text: str) -> Scenario:
    """The scenario written by `scenario_to_yaml` (already resolved and validated)."""
    return yaml_load_typed(schema=Scenario, data=text, defaults=Scenario())


def validate(scenario: Scenario, *, where: str | os.PathLike = "scenario") -> None:
    """Check enum-like strings, numeric ranges and cross-references.

    Raises:
        ScenarioError: naming the first offending key.
    """

    def fail(key: str, problem: str) -> None:
        raise ScenarioError(key, problem, path=where)

    def positive(key: str, values: list[float], n: int) -> None:
        if len(values) != n or not all(_finite(v) and v > 0 for v in values):
            fail(key, f"expected {n} positive numbers, got {values!r}")

    def interval(key: str, values: list[float]) -> None:
        if len(values) != 2 or not all(_finite(v) for v in values) or values[0] > values[1]:
            fail(key, f"expected [low, high] with low <= high, got {values!r}")

    pc = scenario.plant_config
    if not (_finite(pc.time_step) and 0 < pc.time_step <= 0.02):
        fail("plant_config.time_step", f"must be in (0, 0.02] s (a discrete plant), got {pc.time_step!r}")
    _one_of(fail, "plant_config.contact_model", pc.contact_model, CONTACT_MODELS)
    if pc.discrete_contact_approximation == "tamsi":
        fail("plant_config.discrete_contact_approximation", "tamsi ignores the PD actuators' gains; use lagged or sap")
    _one_of(fail, "plant_config.discrete_contact_approximation", pc.discrete_contact_approximation,
            CONTACT_APPROXIMATIONS)
    if len(scenario.robot.base_xyz) != 3:
        fail("robot.base_xyz", f"expected [x, y, z], got {scenario.robot.base_xyz!r}")
    if not scenario.robot.arms:
        fail("robot.arms", "expected at least one arm")
    if len(scenario.table.center_xy) != 2:
        fail("table.center_xy", f"expected [x, y], got {scenario.table.center_xy!r}")
    positive("table.size", scenario.table.size, 2)
    if not (_finite(scenario.table.top_z) and scenario.table.top_z > 0):
        fail("table.top_z", f"must be a height above the floor (> 0), got {scenario.table.top_z!r}")
    shelf = scenario.shelf
    positive("shelf.size", shelf.size, 2)
    positive("shelf.marker_size", shelf.marker_size, 2)
    if not (_finite(shelf.height) and shelf.height > 0):
        fail("shelf.height", f"must be > 0, got {shelf.height!r}")
    if len(shelf.marker_center) != 2:
        fail("shelf.marker_center", f"expected [x, y], got {shelf.marker_center!r}")
    for key in ("x_range", "y_range", "yaw_range_deg"):
        interval(f"shelf.{key}", getattr(shelf, key))
    if len(shelf.default_pose) != 3:
        fail("shelf.default_pose", f"expected [x, y, yaw_deg], got {shelf.default_pose!r}")
    cam = scenario.camera
    if cam.width < 1 or cam.height < 1:
        fail("camera", f"width and height must be positive, got {cam.width} x {cam.height}")
    for name, rgb in scenario.colours.items():
        if len(rgb) != 3 or not all(_finite(v) and 0 <= v <= 1 for v in rgb):
            fail(f"colours.{name}", f"expected [r, g, b] in [0, 1], got {rgb!r}")
    _one_of(fail, "shelf.marker_colour", shelf.marker_colour, tuple(scenario.colours))
    for name, kind in scenario.kinds.items():
        _one_of(fail, f"kinds.{name}.shape", kind.shape, KIND_SHAPES)
        positive(f"kinds.{name}.size", kind.size, 3)
    names = set()
    for i, obj in enumerate(scenario.objects):
        key = f"objects[{i}]"
        if not obj.name:
            fail(f"{key}.name", "every object needs a name")
        if obj.name in names:
            fail(f"{key}.name", f"the name {obj.name!r} is used twice")
        names.add(obj.name)
        _one_of(fail, f"{key}.kind", obj.kind, tuple(scenario.kinds))
        _one_of(fail, f"{key}.colour", obj.colour, tuple(scenario.colours))
        if not obj.file:
            fail(f"{key}.file", "every object needs a model file")
        if not obj.file.startswith("package://") and not Path(obj.file).is_file():
            fail(f"{key}.file", f"no such model file {obj.file!r}")
    for name, task in scenario.tasks.items():
        for kind in task.kinds:
            _one_of(fail, f"tasks.{name}.kinds", kind, tuple(scenario.kinds))
        for colour in task.colours:
            _one_of(fail, f"tasks.{name}.colours", colour, tuple(scenario.colours))
        _one_of(fail, f"tasks.{name}.source", task.source, SOURCES)
        _one_of(fail, f"tasks.{name}.target", task.target, REGIONS)
        for source in task.transfer_from:
            _one_of(fail, f"tasks.{name}.transfer_from", source, tuple(t for t in scenario.tasks if t != name))
            if scenario.tasks[source].transfer_from:
                fail(f"tasks.{name}.transfer_from", f"{source!r} is itself learned with transferred concepts "
                     f"({scenario.tasks[source].transfer_from}); name tasks learned with continuous models only")
    lay = scenario.layout
    if not 0 <= lay.shelf_share <= 1:
        fail("layout.shelf_share", f"must be in [0, 1], got {lay.shelf_share!r}")
    for key in ("object_clearance", "table_margin", "shelf_margin", "shelf_clearance", "region_margin"):
        value = getattr(lay, key)
        if not (_finite(value) and 0 <= value < 0.2):
            fail(f"layout.{key}", f"must be in [0, 0.2) m, got {value!r}")
    for key in ("attempts_per_object", "restarts"):
        if getattr(lay, key) < 1:
            fail(f"layout.{key}", f"must be >= 1, got {getattr(lay, key)!r}")
    faults = scenario.faults
    if not (_finite(faults.pixel_noise) and 0 <= faults.pixel_noise <= 255):
        fail("faults.pixel_noise", f"must be in [0, 255] intensity levels, got {faults.pixel_noise!r}")
    if not (_finite(faults.depth_noise) and 0 <= faults.depth_noise <= 1):
        fail("faults.depth_noise", f"must be in [0, 1] m, got {faults.depth_noise!r}")
    if not (_finite(faults.dropped_frame_rate) and 0 <= faults.dropped_frame_rate <= 1):
        fail("faults.dropped_frame_rate", f"must be a probability in [0, 1], got {faults.dropped_frame_rate!r}")
    for i, number in enumerate(faults.dropped_frames):
        if number < 1 or number in faults.dropped_frames[:i]:
            fail(f"faults.dropped_frames[{i}]", f"expected distinct frame numbers >= 1, got {number!r}")
    if not (_finite(faults.finger_friction_scale) and 0 <= faults.finger_friction_scale <= 1):
        fail("faults.finger_friction_scale", f"must be in [0, 1] (1: the models' friction), got "
             f"{faults.finger_friction_scale!r}")
    for i, name in enumerate(faults.knocked_over):
        key = f"faults.knocked_over[{i}]"
        _one_of(fail, key, name, tuple(o.name for o in scenario.objects))
        if name in faults.knocked_over[:i]:
            fail(key, f"the object {name!r} is named twice")
        kind = scenario.object(name).kind
        if scenario.kinds[kind].shape == "cylinder_x":
            fail(key, f"{name!r} is a {kind} (shape cylinder_x), which already lies on its side; boxes and "
                 "upright cylinders can be knocked over")


def _finite(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _one_of(fail: Any, key: str, value: str, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        close = difflib.get_close_matches(str(value), allowed, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        fail(key, f"{value!r} is not one of {', '.join(allowed)}{hint}")


def _load_typed(text: str, where: str | os.PathLike, *, defaults: Scenario) -> Scenario:
    try:
        return yaml_load_typed(schema=Scenario, data=text, defaults=copy.deepcopy(defaults))
    except yaml.YAMLError as err:
        # E.g. a tag (!name) where the schema has no variant to choose.
        raise yaml_error(err, where) from None
    except (RuntimeError, ValueError, TypeError) as err:
        raise ScenarioError("document", f"cannot load the scenario: {err}", path=where) from None


def _resolve_files(scenario: Scenario, folder: Path) -> None:
    """Make model paths that are relative to the scenario file absolute."""

    def resolve(name: str) -> str:
        if not name or name.startswith("package://") or Path(name).is_absolute():
            return name
        return str((folder / name).resolve())

    scenario.floor_file = resolve(scenario.floor_file)
    scenario.robot.file = resolve(scenario.robot.file)
    scenario.table.file = resolve(scenario.table.file)
    scenario.shelf.file = resolve(scenario.shelf.file)
    for obj in scenario.objects:
        obj.file = resolve(obj.file)


__all__ = [
    "DEFAULT_SCENARIO",
    "MODELS_PACKAGE_XML",
    "FaultSpec",
    "KindSpec",
    "LayoutSpec",
    "ObjectSpec",
    "RobotSpec",
    "Scenario",
    "ShelfSpec",
    "TableSpec",
    "TaskSpec",
    "load_scenario",
    "scenario_from_yaml",
    "scenario_to_yaml",
    "validate",
]
