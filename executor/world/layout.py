"""Seeded random layouts of the tabletop: where the shelf stands and where each object rests.

A layout puts the shelf somewhere in its region of the table (it is transportable) and
each object at rest on the table top or the shelf top: footprints inside their surface,
apart from each other, off the shelf's footprint (table objects) and off its marker (shelf
objects). With a task, it guarantees at least one qualifying object at the task's source
that does not yet satisfy it, and puts about `satisfied_share` of the qualifying objects in
the target region already, as a person would find the table between demonstrations.

Two of the scenario's injected faults (`Scenario.faults`) act here: `knocked_over` objects
lie on their side, and `fill_target` packs a task's target region with every object but
the one left to do, so that no free spot remains (checked with `room_in_region`, the
ground truth the executor's place failures are graded with).

numpy only (no pydrake), so that teachers and tests draw layouts in microseconds.
"""

import dataclasses
import math
import types
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from executor.world.footprints import (
    Footprint,
    Support,
    convex_distance,
    inscribed_radius,
    outline_inside_at,
    polygon_inside,
    where_it_fits,
)
from executor.world.tasks import (
    ObjectTruth,
    Region,
    ShelfPose,
    marker_polygon,
    qualifies,
    rectangle,
    region,
    satisfies,
    shelf_polygon,
    table_polygon,
    true_region,
)

if TYPE_CHECKING:
    from executor.world.scenario import KindSpec, Scenario

FloatArray = npt.NDArray[np.float64]

SUPPORTS = ("table", "shelf")
# Packing a target region (`faults.fill_target`): the step of the grid of spots tried (m),
# the gap left between the footprints (m), and the gap kept from the shelf's marker (m),
# which the robot needs to see.
FILL_STEP = 0.005
FILL_GAP = 0.008
FILL_MARKER_GAP = 0.015
# Layouts tried before a region that cannot be filled is reported (at most `restarts`).
FILL_TRIES = 8
# The rotation of a knocked-over object: 90 degrees about its frame's x axis (exact).
_KNOCKED_OVER = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


class LayoutError(RuntimeError):
    """No layout meets the constraints (too many objects for the free space, say)."""


@dataclasses.dataclass(frozen=True, eq=False)
class Layout:
    """A scene's arrangement.

    Attributes:
        shelf: the shelf's pose.
        poses: each placed object's pose X_WO (4 x 4, read-only) by name; objects of the
            scenario that are not named here are hidden when the layout is applied.
        supports: "table" or "shelf" by object name: what each object rests on.
    """

    shelf: ShelfPose
    poses: Mapping[str, FloatArray]
    supports: Mapping[str, str]

    def __post_init__(self) -> None:
        frozen = {}
        for name, X in self.poses.items():
            arr = np.array(X, dtype=np.float64).reshape(4, 4)
            arr.setflags(write=False)
            frozen[name] = arr
        object.__setattr__(self, "poses", types.MappingProxyType(frozen))
        object.__setattr__(self, "supports", types.MappingProxyType(dict(self.supports)))
        if set(self.supports) != set(frozen):
            raise ValueError("a layout needs a support for every placed object and no other")

    @property
    def names(self) -> list[str]:
        return list(self.poses)

    def truths(self, scenario: "Scenario") -> list[ObjectTruth]:
        """The placed objects as ObjectTruth (name, kind, colour, X_WO)."""
        out = []
        for name, X in self.poses.items():
            spec = scenario.object(name)
            out.append(ObjectTruth(name, spec.kind, spec.colour, X))
        return out

    def to_json(self) -> dict[str, Any]:
        return {
            "shelf": self.shelf.to_json(),
            "objects": {
                name: {"support": self.supports[name], "X_WO": X.tolist()} for name, X in self.poses.items()
            },
        }

    @classmethod
    def from_json(cls, data: Any) -> "Layout":
        objects = data["objects"]
        return cls(
            shelf=ShelfPose.from_json(data["shelf"]),
            poses={name: np.asarray(o["X_WO"], dtype=np.float64) for name, o in objects.items()},
            supports={name: str(o["support"]) for name, o in objects.items()},
        )


def footprint(kind: "KindSpec", center: npt.ArrayLike, yaw: float) -> FloatArray:
    """The object's outline on its support (k, 2) in W: a rectangle, or a 16-gon around an
    upright cylinder (circumscribed, so it covers the circle)."""
    if kind.shape == "cylinder_z":
        n = 16
        radius = 0.5 * max(kind.size[0], kind.size[1]) / math.cos(math.pi / n)
        angles = yaw + (np.arange(n) + 0.5) * 2 * math.pi / n
        return np.asarray(center, dtype=np.float64) + radius * np.column_stack([np.cos(angles), np.sin(angles)])
    return rectangle(center, kind.size[:2], yaw)


@dataclasses.dataclass(frozen=True)
class _Resting:
    """The outline of an object as it rests (duck-types KindSpec for `footprint`): shape,
    and extent along the footprint's x and y and the vertical."""

    shape: str
    size: list[float]


def resting_kind(scenario: "Scenario", name: str) -> "KindSpec | _Resting":
    """The object's kind as layouts put it down: its kind, or, when the scenario's faults
    knock it over, a box of its footprint on its side (x: its x extent, y: its z extent)
    and its y extent as its height."""
    kind = scenario.kinds[scenario.object(name).kind]
    if name not in scenario.faults.knocked_over:
        return kind
    return _Resting("box", [kind.size[0], kind.size[2], kind.size[1]])


def resting_footprint(kind: "KindSpec", X_WO: npt.ArrayLike) -> tuple[float, float, float]:
    """The footprint (length, width, yaw) of an object resting at X_WO in any face-down
    orientation: the extents along its two most horizontal axes (the first of them at
    `yaw`); an upright cylinder's disc as the square around it."""
    X = np.asarray(X_WO, dtype=np.float64)
    up = int(np.argmax(np.abs(X[2, :3])))
    i, j = (k for k in range(3) if k != up)
    axis = {"cylinder_z": 2, "cylinder_x": 0}.get(kind.shape)
    if up == axis:
        diameter = kind.size[(axis + 1) % 3]
        length, width = diameter, diameter
    else:
        length, width = kind.size[i], kind.size[j]
    return float(length), float(width), math.atan2(X[1, i], X[0, i])


def room_in_region(
    scenario: "Scenario",
    shelf: ShelfPose,
    truths: list[ObjectTruth],
    name: str,
    task: Any,
    *,
    clearance: float = 0.005,
) -> bool:
    """Ground truth: whether the task's target region has a spot for the object `name` at
    all, given where everything truly is (its footprint as it rests, the other objects'
    footprints, `clearance` from them, the support's edge and the shelf's base). False
    means the region is full, whatever a placement strategy tries.

    The spots tried: a 1 cm grid over the region, six yaws each.
    """
    area = true_region(task, scenario, shelf)
    by_name = {t.name: t for t in truths}
    kind = scenario.kinds[scenario.object(name).kind]
    if name in by_name:
        length, width, _ = resting_footprint(kind, by_name[name].X_WO)
        size = [length, width]
    else:
        size = kind.size[:2] if kind.shape != "cylinder_z" else [kind.size[0], kind.size[0]]
    on_shelf = task.target == "shelf_top"
    if on_shelf:
        support = Footprint(shelf.x, shelf.y, *scenario.shelf.size, shelf.yaw)
    else:
        support = Footprint(*scenario.table.center_xy, *scenario.table.size)
    obstacles = []
    for truth in truths:
        if truth.name == name or abs(truth.X_WO[2, 3] - area.surface_z) > 0.1:
            continue
        obstacles.append(Footprint(truth.X_WO[0, 3], truth.X_WO[1, 3],
                                   *resting_footprint(scenario.kinds[truth.kind], truth.X_WO)))
    if not on_shelf:
        obstacles.append(Footprint(shelf.x, shelf.y, *scenario.shelf.size, shelf.yaw))
    lo, hi = area.bounds()
    grid = np.array([[x, y] for x in np.arange(lo[0], hi[0], 0.01) for y in np.arange(lo[1], hi[1], 0.01)])
    grid = grid[np.asarray(area.signed_distance(grid)) > 0].reshape(-1, 2)
    _, supported, free = where_it_fits(grid, Footprint(0.0, 0.0, *size), [Support("support", support, 0.0)],
                                       obstacles, turns=tuple(k * math.pi / 6 for k in range(6)),
                                       clearance=clearance, edge_margin=clearance)
    return bool(np.any(supported & free))


def sample_shelf_pose(scenario: "Scenario", rng: np.random.Generator) -> ShelfPose:
    """A shelf pose drawn uniformly from the scenario's shelf region."""
    s = scenario.shelf
    return ShelfPose(
        float(rng.uniform(*s.x_range)),
        float(rng.uniform(*s.y_range)),
        math.radians(float(rng.uniform(*s.yaw_range_deg))),
    )


@dataclasses.dataclass
class _Goal:
    """Where one object is to be put: its support and the region its centre must be in."""

    name: str
    support: str
    area: Region | None
    margin: float


def sample_layout(
    scenario: "Scenario",
    rng: np.random.Generator,
    *,
    task: str | None = None,
    satisfied_share: float = 0.3,
    objects: list[str] | None = None,
    shelf_pose: ShelfPose | None = None,
) -> Layout:
    """Draw a random layout.

    Args:
        scenario: the world.
        rng: the random generator (seed it for a reproducible layout).
        task: a task name (e.g. "T2"); None draws a layout without task constraints.
        satisfied_share: with a task, the share of its qualifying objects placed in the
            target region already (rounded; at least one qualifying object never is).
        objects: names of the objects to place (default: all of the scenario's).
        shelf_pose: a fixed shelf pose (default: drawn from the shelf's region).

    Returns:
        The layout.

    Raises:
        ValueError: an unknown task or object, or no object qualifies for the task.
        LayoutError: no arrangement was found within the scenario's attempt limits.
    """
    if not 0.0 <= satisfied_share <= 1.0:
        raise ValueError(f"satisfied_share={satisfied_share!r} must be in [0, 1]")
    names = [o.name for o in scenario.objects] if objects is None else list(objects)
    known = {o.name for o in scenario.objects}
    unknown = [n for n in names if n not in known]
    if unknown:
        raise ValueError(f"unknown objects {unknown}; the scenario's objects are {sorted(known)}")
    if len(set(names)) != len(names):
        raise ValueError(f"objects={names!r} names an object twice")
    spec = None
    if task is not None:
        try:
            spec = scenario.tasks[task]
        except KeyError:
            raise ValueError(f"unknown task {task!r}; tasks: {sorted(scenario.tasks)}") from None
        if not any(qualifies(scenario.object(n), spec) for n in names):
            raise ValueError(f"no object among {names} qualifies for {task} ({spec.description})")

    lay = scenario.layout
    if spec is not None and scenario.faults.fill_target:
        return _filled_layout(scenario, names, spec, task, rng, shelf_pose)
    for _ in range(lay.restarts):
        shelf = shelf_pose if shelf_pose is not None else sample_shelf_pose(scenario, rng)
        goals = _assign(scenario, names, spec, satisfied_share, shelf, rng)
        placed = _place(scenario, goals, shelf, rng)
        if placed is not None:
            layout = Layout(shelf, {g.name: placed[g.name] for g in goals if g.name in placed},
                            {g.name: g.support for g in goals})
            # Reorder to the scenario's order of objects, for stable output.
            layout = Layout(shelf, {n: layout.poses[n] for n in names}, {n: layout.supports[n] for n in names})
            if spec is not None:
                _check_task_guarantee(layout, scenario, spec, task)
            return layout
    raise LayoutError(
        f"no layout of {len(names)} objects found in {lay.restarts} restarts "
        f"({lay.attempts_per_object} attempts per object); place fewer objects or loosen layout margins"
    )


def _filled_layout(
    scenario: "Scenario",
    names: list[str],
    spec: Any,
    task: str,
    rng: np.random.Generator,
    shelf_pose: ShelfPose | None,
) -> Layout:
    """A layout for `task` whose target region is full (`faults.fill_target`): one
    qualifying object at the source, left to do; the others packed into the target region
    (from a corner, row by row, `FILL_GAP` apart), the rest of them wherever they fit.

    Raises:
        LayoutError: every try left a free spot in the region for the object to do.
    """
    lay = scenario.layout
    qualifying = [n for n in names if qualifies(scenario.object(n), spec)]
    source = "shelf" if spec.source == "shelf" else "table"
    away = {"table_left": "table_right", "table_right": "table_left"}.get(spec.target, "table")
    target = region(spec.target, scenario, shelf_pose or ShelfPose.default(scenario))
    tries = min(lay.restarts, FILL_TRIES)
    for _ in range(tries):
        shelf = shelf_pose if shelf_pose is not None else sample_shelf_pose(scenario, rng)
        target = region(spec.target, scenario, shelf)
        work = qualifying[int(rng.integers(len(qualifying)))]
        area = region("shelf_top" if source == "shelf" else away, scenario, shelf)
        poses = _place(scenario, [_Goal(work, source, area, lay.region_margin)], shelf, rng)
        if poses is None:
            continue
        fillers = sorted((n for n in names if n != work),
                         key=lambda n: -float(np.prod(resting_kind(scenario, n).size[:2])))
        poses.update(_pack(scenario, fillers, target, _support_of(spec.target), shelf, rng, poses))
        rest = [n for n in fillers if n not in poses]
        goals = [_Goal(n, "shelf" if rng.uniform() < lay.shelf_share else "table", None, 0.0) for n in rest]
        more = _place(scenario, goals, shelf, rng, placed=poses)
        if more is None:
            continue
        supports = {n: _support_of(spec.target) for n in poses}
        supports[work] = source
        supports.update({g.name: g.support for g in goals})
        layout = Layout(shelf, {n: more[n] for n in names}, {n: supports[n] for n in names})
        if not room_in_region(scenario, shelf, layout.truths(scenario), work, spec):
            _check_task_guarantee(layout, scenario, spec, task)
            return layout
    raise LayoutError(
        f"fill_target: in {tries} tries, the {len(names) - 1} objects besides the one to do never filled "
        f"{spec.target} for {task}: a free spot for a {scenario.object(qualifying[0]).kind} was always left "
        f"(the region is {_area_text(target)}); fill a smaller region, or add objects"
    )


def _area_text(area: Region) -> str:
    lo, hi = area.bounds()
    return f"{(hi[0] - lo[0]) * 100:.0f} x {(hi[1] - lo[1]) * 100:.0f} cm across"


def _pack(
    scenario: "Scenario",
    names: list[str],
    area: Region,
    support: str,
    shelf: ShelfPose,
    rng: np.random.Generator,
    placed: dict[str, FloatArray],
) -> dict[str, FloatArray]:
    """Poses that pack as many of `names` (in order) as fit into `area` on `support`:
    each at the first spot of a grid scanned row by row from a corner of the region
    (chosen at random), squared with the region (the shelf's frame on the shelf top),
    `FILL_GAP` from the others and from `placed`."""
    lay = scenario.layout
    table = table_polygon(scenario)
    shelf_outline = shelf_polygon(scenario, shelf)
    marker = marker_polygon(scenario, shelf)
    frame_yaw = shelf.yaw if support == "shelf" else 0.0
    lo, hi = area.bounds()
    grid = np.array([[x, y] for x in np.arange(lo[0], hi[0] + 1e-9, FILL_STEP)
                     for y in np.arange(lo[1], hi[1] + 1e-9, FILL_STEP)])
    grid = grid[np.asarray(area.signed_distance(grid)) >= 0]
    c, s = math.cos(frame_yaw), math.sin(frame_yaw)
    local = grid @ np.array([[c, -s], [s, c]])
    sign = rng.choice([-1.0, 1.0], size=2)
    grid = grid[np.lexsort((sign[1] * local[:, 1], sign[0] * local[:, 0]))]
    yaws = [frame_yaw, frame_yaw + math.pi / 2][:: int(rng.choice([-1, 1]))]
    footprints, circles, inner = [], [], []

    def add(outline: FloatArray, centre: FloatArray) -> None:
        footprints.append(outline)
        circles.append((centre, float(np.linalg.norm(outline - centre, axis=1).max())))
        inner.append((centre, inscribed_radius(outline, centre)))

    for name, X in placed.items():
        add(footprint(resting_kind(scenario, name), X[:2, 3], math.atan2(X[1, 0], X[0, 0])), X[:2, 3])
    surface = scenario.shelf_z() if support == "shelf" else scenario.table.top_z
    outer = shelf_outline if support == "shelf" else table
    margin = lay.shelf_margin if support == "shelf" else lay.table_margin
    poses: dict[str, FloatArray] = {}
    for name in names:
        kind = resting_kind(scenario, name)
        spot = None
        for yaw_index, yaw in enumerate(yaws):
            shape = footprint(kind, np.zeros(2), yaw)
            # Necessary conditions first, for all spots at once: the footprint inside its
            # support, and no disc inside it overlapping a disc inside another footprint.
            ok = outline_inside_at(grid, shape, outer, margin)
            own = inscribed_radius(shape, np.zeros(2))
            for centre, radius in inner:
                ok &= np.hypot(*(grid - centre).T) >= own + radius
            for k in np.flatnonzero(ok):
                if spot is not None and k >= spot[0]:
                    break
                if _fits(scenario, kind, grid[k], yaw, support, table, shelf_outline, marker, footprints, circles,
                         clearance=FILL_GAP, marker_gap=FILL_MARKER_GAP):
                    # The first spot in scan order wins (the earlier yaw at the same spot).
                    if spot is None or k < spot[0] or (k == spot[0] and yaw_index < spot[2]):
                        spot = (k, yaw, yaw_index)
                    break
        if spot is None:
            continue
        p, yaw = grid[spot[0]], spot[1]
        poses[name] = _resting_pose(scenario, name, kind, p, yaw, surface)
        add(footprint(kind, p, yaw), p)
    return poses


def _assign(
    scenario: "Scenario",
    names: list[str],
    spec: Any,
    satisfied_share: float,
    shelf: ShelfPose,
    rng: np.random.Generator,
) -> list[_Goal]:
    """Decide each object's support and region, most constrained first."""
    lay = scenario.layout
    goals: list[_Goal] = []
    free = list(names)
    if spec is not None:
        qualifying = [n for n in names if qualifies(scenario.object(n), spec)]
        order = rng.permutation(len(qualifying))
        qualifying = [qualifying[i] for i in order]
        n_satisfied = min(int(round(satisfied_share * len(qualifying))), len(qualifying) - 1)
        target = region(spec.target, scenario, shelf)
        source = "shelf" if spec.source == "shelf" else "table"
        # Where a qualifying object that does not satisfy the task may lie, beyond its source.
        away = {"table_left": "table_right", "table_right": "table_left"}.get(spec.target, "table")
        for i, name in enumerate(qualifying):
            if i < n_satisfied:
                goals.append(_Goal(name, _support_of(spec.target), target, lay.region_margin))
            elif i == n_satisfied or source == "table":
                area_name = "shelf_top" if source == "shelf" else away
                goals.append(_Goal(name, source, region(area_name, scenario, shelf), lay.region_margin))
            else:
                # Further objects at a shelf source go there when they fit, else away.
                goals.append(_Goal(name, "shelf_or_table", region(away, scenario, shelf), lay.region_margin))
            free.remove(name)
        # The guaranteed unsatisfied object is placed first, so that it finds room.
        goals.insert(0, goals.pop(n_satisfied))
    for name in free:
        support = "shelf" if rng.uniform() < lay.shelf_share else "table"
        goals.append(_Goal(name, support, None, 0.0))
    # Larger footprints first (after the guaranteed one), for denser packing.
    head, tail = goals[:1] if spec is not None else [], goals[1:] if spec is not None else goals
    tail.sort(key=lambda g: -np.prod(scenario.kinds[scenario.object(g.name).kind].size[:2]))
    return head + tail


def _support_of(region_name: str) -> str:
    return "shelf" if region_name == "shelf_top" else "table"


def _place(
    scenario: "Scenario",
    goals: list[_Goal],
    shelf: ShelfPose,
    rng: np.random.Generator,
    placed: dict[str, FloatArray] | None = None,
) -> dict[str, FloatArray] | None:
    """Poses for the goals' objects, clear of each other and of the objects `placed`
    already (name -> X_WO), or None when one does not fit."""
    lay = scenario.layout
    table = table_polygon(scenario)
    shelf_outline = shelf_polygon(scenario, shelf)
    marker = marker_polygon(scenario, shelf)
    shelf_area = region("shelf_top", scenario, shelf)
    footprints: list[FloatArray] = []
    # Centre and circumscribed radius of each placed footprint, for a cheap first test.
    circles: list[tuple[FloatArray, float]] = []
    poses: dict[str, FloatArray] = {}
    for name, X in (placed or {}).items():
        outline = footprint(resting_kind(scenario, name), X[:2, 3], math.atan2(X[1, 0], X[0, 0]))
        footprints.append(outline)
        circles.append((X[:2, 3], float(np.linalg.norm(outline - X[:2, 3], axis=1).max())))
        poses[name] = X
    for goal in goals:
        kind = resting_kind(scenario, goal.name)
        candidates = [goal.support]
        if goal.support == "shelf_or_table":
            candidates = ["shelf", "table"]
        done = False
        for support in candidates:
            area = goal.area if goal.support != "shelf_or_table" or support == "table" else shelf_area
            outline_area = shelf_outline if support == "shelf" else table
            lo, hi = area.bounds() if area is not None else (outline_area.min(0), outline_area.max(0))
            # Candidates are drawn in batches and screened by region at once (vectorised).
            batch = 64
            for _ in range(max(1, lay.attempts_per_object // batch)):
                centers = rng.uniform(lo, hi, size=(batch, 2))
                yaws = rng.uniform(-math.pi, math.pi, size=batch)
                if area is not None:
                    keep = np.asarray(area.signed_distance(centers)) >= goal.margin
                    centers, yaws = centers[keep], yaws[keep]
                for center, yaw in zip(centers, yaws):
                    if _fits(scenario, kind, center, float(yaw), support, table, shelf_outline, marker,
                             footprints, circles):
                        surface = scenario.shelf_z() if support == "shelf" else scenario.table.top_z
                        poses[goal.name] = _resting_pose(scenario, goal.name, kind, center, float(yaw), surface)
                        outline = footprint(kind, center, float(yaw))
                        footprints.append(outline)
                        circles.append((center, float(np.linalg.norm(outline - center, axis=1).max())))
                        goal.support = support
                        done = True
                        break
                if done:
                    break
            if done:
                break
        if not done:
            return None
    return poses


def _resting_pose(
    scenario: "Scenario", name: str, kind: Any, center: npt.ArrayLike, yaw: float, surface: float
) -> FloatArray:
    """X_WO of an object resting on `surface` (z) at (center, yaw), on its side when the
    scenario's faults knock it over (`kind` is its `resting_kind`)."""
    X = np.eye(4)
    c, s = math.cos(yaw), math.sin(yaw)
    X[:2, :2] = [[c, -s], [s, c]]
    if name in scenario.faults.knocked_over:
        X[:3, :3] = X[:3, :3] @ _KNOCKED_OVER
    X[:3, 3] = [center[0], center[1], surface + 0.5 * kind.size[2]]
    return X


def _fits(
    scenario: "Scenario",
    kind: "KindSpec",
    center: FloatArray,
    yaw: float,
    support: str,
    table: FloatArray,
    shelf_outline: FloatArray,
    marker: FloatArray,
    footprints: list[FloatArray],
    circles: list[tuple[FloatArray, float]],
    *,
    clearance: float | None = None,
    marker_gap: float | None = None,
) -> bool:
    """Whether an object's footprint at (center, yaw) fits its support and the others
    (`clearance` apart, default the layout's object clearance; `marker_gap` from the
    shelf's marker, default the shelf margin)."""
    lay = scenario.layout
    clearance = lay.object_clearance if clearance is None else clearance
    outline = footprint(kind, center, yaw)
    if support == "shelf":
        if not polygon_inside(outline, shelf_outline, lay.shelf_margin):
            return False
        if convex_distance(outline, marker) < (lay.shelf_margin if marker_gap is None else marker_gap):
            return False
    else:
        if not polygon_inside(outline, table, lay.table_margin):
            return False
        if convex_distance(outline, shelf_outline) < lay.shelf_clearance:
            return False
    radius = float(np.linalg.norm(outline - center, axis=1).max())
    return not any(
        np.linalg.norm(center - c) < r + radius + clearance
        and convex_distance(outline, other) < clearance
        for other, (c, r) in zip(footprints, circles)
    )


def _check_task_guarantee(layout: Layout, scenario: "Scenario", spec: Any, task: str | None) -> None:
    """Internal invariant: some qualifying object is at the source and not yet satisfied."""
    for truth in layout.truths(scenario):
        if qualifies(truth, spec) and not satisfies(truth, spec, scenario, layout.shelf):
            if layout.supports[truth.name] == ("shelf" if spec.source == "shelf" else "table"):
                return
    raise AssertionError(f"layout for {task} lacks an unsatisfied qualifying object at its source")
