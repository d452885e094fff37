"""Seeded random layouts of the tabletop: where the shelf stands and where each object rests.

A layout puts the shelf somewhere in its region of the table (it is transportable) and
each object at rest on the table top or the shelf top: footprints inside their surface,
apart from each other, off the shelf's footprint (table objects) and off its marker (shelf
objects). With a task, it guarantees at least one qualifying object at the task's source
that does not yet satisfy it, and puts about `satisfied_share` of the qualifying objects in
the target region already, as a person would find the table between demonstrations.

numpy only (no pydrake), so that teachers and tests draw layouts in microseconds.
"""

import dataclasses
import math
import types
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from executor.tasks import (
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
)

if TYPE_CHECKING:
    from executor.scenario import KindSpec, Scenario

FloatArray = npt.NDArray[np.float64]

SUPPORTS = ("table", "shelf")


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


def convex_distance(A: FloatArray, B: FloatArray) -> float:
    """Distance between two convex polygons; 0 when they overlap."""
    if _overlap(A, B):
        return 0.0
    return min(_points_to_polygon_edges(A, B), _points_to_polygon_edges(B, A))


def _overlap(A: FloatArray, B: FloatArray) -> bool:
    # Separating-axis test over both polygons' edge normals.
    for poly in (A, B):
        edges = np.roll(poly, -1, axis=0) - poly
        normals = np.column_stack([-edges[:, 1], edges[:, 0]])
        pa, pb = A @ normals.T, B @ normals.T
        if np.any((pa.max(axis=0) < pb.min(axis=0)) | (pb.max(axis=0) < pa.min(axis=0))):
            return False
    return True


def _points_to_polygon_edges(points: FloatArray, poly: FloatArray) -> float:
    A, B = poly, np.roll(poly, -1, axis=0)
    AB = B - A
    AP = points[:, None, :] - A[None]
    t = np.clip(np.einsum("nkd,kd->nk", AP, AB) / np.einsum("kd,kd->k", AB, AB), 0.0, 1.0)
    return float(np.linalg.norm(points[:, None, :] - (A[None] + t[..., None] * AB[None]), axis=2).min())


def polygon_inside(inner: FloatArray, outer: FloatArray, margin: float) -> bool:
    """Whether every vertex of `inner` lies at least `margin` inside convex `outer` (CCW)."""
    edges = np.roll(outer, -1, axis=0) - outer
    normals = np.column_stack([edges[:, 1], -edges[:, 0]])  # outward for CCW
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    offsets = np.einsum("kd,kd->k", normals, outer)
    return bool(np.all(inner @ normals.T <= offsets - margin))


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
    scenario: "Scenario", goals: list[_Goal], shelf: ShelfPose, rng: np.random.Generator
) -> dict[str, FloatArray] | None:
    lay = scenario.layout
    table = table_polygon(scenario)
    shelf_outline = shelf_polygon(scenario, shelf)
    marker = marker_polygon(scenario, shelf)
    shelf_area = region("shelf_top", scenario, shelf)
    footprints: list[FloatArray] = []
    # Centre and circumscribed radius of each placed footprint, for a cheap first test.
    circles: list[tuple[FloatArray, float]] = []
    poses: dict[str, FloatArray] = {}
    for goal in goals:
        kind = scenario.kinds[scenario.object(goal.name).kind]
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
                        X = np.eye(4)
                        c, s = math.cos(yaw), math.sin(yaw)
                        X[:2, :2] = [[c, -s], [s, c]]
                        X[:3, 3] = [center[0], center[1], surface + 0.5 * kind.size[2]]
                        poses[goal.name] = X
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
) -> bool:
    """Whether an object's footprint at (center, yaw) fits its support and the others."""
    lay = scenario.layout
    outline = footprint(kind, center, yaw)
    if support == "shelf":
        if not polygon_inside(outline, shelf_outline, lay.shelf_margin):
            return False
        if convex_distance(outline, marker) < lay.shelf_margin:
            return False
    else:
        if not polygon_inside(outline, table, lay.table_margin):
            return False
        if convex_distance(outline, shelf_outline) < lay.shelf_clearance:
            return False
    radius = float(np.linalg.norm(outline - center, axis=1).max())
    return not any(
        np.linalg.norm(center - c) < r + radius + lay.object_clearance
        and convex_distance(outline, other) < lay.object_clearance
        for other, (c, r) in zip(footprints, circles)
    )


def _check_task_guarantee(layout: Layout, scenario: "Scenario", spec: Any, task: str | None) -> None:
    """Internal invariant: some qualifying object is at the source and not yet satisfied."""
    for truth in layout.truths(scenario):
        if qualifies(truth, spec) and not satisfies(truth, spec, scenario, layout.shelf):
            if layout.supports[truth.name] == ("shelf" if spec.source == "shelf" else "table"):
                return
    raise AssertionError(f"layout for {task} lacks an unsatisfied qualifying object at its source")
