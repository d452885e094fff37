"""The tasks' true predicates: which objects a task is about and where they must end.

These are the ground truth that simulated teachers follow and that executions are judged
against. Regions are polygons on the table plane in the world frame W (x, y), possibly with
holes (e.g. the right half of the table top minus the shelf's footprint), each with the
height of the surface an object must rest on.

numpy only: no pydrake, so that teachers and verdicts can use it anywhere.
"""

import dataclasses
import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:
    from executor.world.scenario import KindSpec, Scenario, TaskSpec

FloatArray = npt.NDArray[np.float64]

# How far an object's bottom may be from the region's surface and still rest on it (m).
RESTING_TOLERANCE = 0.015


@dataclasses.dataclass(frozen=True)
class ShelfPose:
    """The shelf's pose on the table: its frame S's origin (x, y) in W and its yaw (rad)."""

    x: float
    y: float
    yaw: float

    def R_WS(self) -> FloatArray:
        """The 2 x 2 rotation of S in W (about z)."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return np.array([[c, -s], [s, c]])

    def to_world(self, p_S: npt.ArrayLike) -> FloatArray:
        """Points (n, 2) or (2,) in S's xy to W's xy."""
        p = np.asarray(p_S, dtype=np.float64)
        return p @ self.R_WS().T + np.array([self.x, self.y])

    def to_shelf(self, p_W: npt.ArrayLike) -> FloatArray:
        """Points (n, 2) or (2,) in W's xy to S's xy."""
        p = np.asarray(p_W, dtype=np.float64)
        return (p - np.array([self.x, self.y])) @ self.R_WS()

    def X_WS(self, top_z: float) -> FloatArray:
        """The 4 x 4 pose of S in W, with S's origin at height `top_z`."""
        X = np.eye(4)
        X[:2, :2] = self.R_WS()
        X[:3, 3] = [self.x, self.y, top_z]
        return X

    def to_json(self) -> dict[str, float]:
        return {"x": self.x, "y": self.y, "yaw": self.yaw}

    @classmethod
    def from_json(cls, data: Any) -> "ShelfPose":
        return cls(float(data["x"]), float(data["y"]), float(data["yaw"]))

    @classmethod
    def default(cls, scenario: "Scenario") -> "ShelfPose":
        """The pose written in the scenario (`shelf.default_pose`, yaw in degrees)."""
        x, y, yaw_deg = scenario.shelf.default_pose
        return cls(float(x), float(y), math.radians(yaw_deg))


@dataclasses.dataclass(frozen=True)
class ObjectTruth:
    """An object's identity and its true pose X_WO (4 x 4), as the simulator knows it."""

    name: str
    kind: str
    colour: str
    X_WO: FloatArray

    def __post_init__(self) -> None:
        X = np.array(self.X_WO, dtype=np.float64).reshape(4, 4)
        X.setflags(write=False)
        object.__setattr__(self, "X_WO", X)

    @property
    def p_WO(self) -> FloatArray:
        return self.X_WO[:3, 3].copy()


class _HasKindAndColour(Protocol):
    kind: str
    colour: str


def rectangle(center: npt.ArrayLike, size: npt.ArrayLike, yaw: float = 0.0) -> FloatArray:
    """The corners (4, 2), counter-clockwise, of a rectangle of `size` (along its x, y)
    centred at `center` and turned by `yaw` about z."""
    hx, hy = 0.5 * np.asarray(size, dtype=np.float64)
    corners = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
    c, s = math.cos(yaw), math.sin(yaw)
    return corners @ np.array([[c, -s], [s, c]]).T + np.asarray(center, dtype=np.float64)


def polygon_signed_distance(polygon: FloatArray, points: npt.ArrayLike) -> FloatArray:
    """Signed distance (positive inside, m) of points (n, 2) to a simple polygon (k, 2)."""
    P = np.atleast_2d(np.asarray(points, dtype=np.float64))
    A = polygon
    B = np.roll(polygon, -1, axis=0)
    AB = B - A  # (k, 2)
    AP = P[:, None, :] - A[None, :, :]  # (n, k, 2)
    t = np.clip(np.einsum("nkd,kd->nk", AP, AB) / np.einsum("kd,kd->k", AB, AB), 0.0, 1.0)
    nearest = A[None] + t[..., None] * AB[None]
    distance = np.linalg.norm(P[:, None, :] - nearest, axis=2).min(axis=1)
    # Even-odd rule for inside.
    ya, yb = A[:, 1][None], B[:, 1][None]
    crosses = (ya > P[:, 1:2]) != (yb > P[:, 1:2])
    with np.errstate(divide="ignore", invalid="ignore"):
        x_at = A[:, 0][None] + (P[:, 1:2] - ya) * (B[:, 0] - A[:, 0])[None] / (yb - ya)
    inside = (np.count_nonzero(crosses & (P[:, 0:1] < x_at), axis=1) % 2) == 1
    return np.where(inside, distance, -distance)


@dataclasses.dataclass(frozen=True, eq=False)
class Region:
    """An area of a support surface: the union of `include` polygons minus `exclude` ones.

    Attributes:
        name: e.g. "table_right".
        include: polygons (k, 2) in W's xy, counter-clockwise.
        exclude: polygons cut out of the included area (e.g. the shelf's footprint).
        surface_z: height in W of the surface an object in the region rests on (m).
    """

    name: str
    include: tuple[FloatArray, ...]
    exclude: tuple[FloatArray, ...] = ()
    surface_z: float = 0.0

    def signed_distance(self, p_xy: npt.ArrayLike) -> FloatArray | float:
        """Distance (m) of points (n, 2) or (2,) to the region's boundary: positive inside.

        Computed as min(max_i d_include_i, -max_j d_exclude_j): exact wherever the nearest
        boundary is one polygon's edge (everywhere except near corners where an included
        and an excluded polygon's edges meet, where it is a slight under-estimate).
        """
        P = np.atleast_2d(np.asarray(p_xy, dtype=np.float64))
        d = np.max([polygon_signed_distance(poly, P) for poly in self.include], axis=0)
        for poly in self.exclude:
            d = np.minimum(d, -polygon_signed_distance(poly, P))
        return float(d[0]) if np.ndim(p_xy) == 1 else d

    def contains(self, p_xy: npt.ArrayLike) -> bool | npt.NDArray[np.bool_]:
        """Whether points (n, 2) or (2,) lie in the region (boundary counts as outside)."""
        d = self.signed_distance(p_xy)
        return bool(d > 0) if np.ndim(p_xy) == 1 else np.asarray(d) > 0

    def bounds(self) -> tuple[FloatArray, FloatArray]:
        """The (min, max) corners of the included polygons' bounding box."""
        points = np.vstack(self.include)
        return points.min(axis=0), points.max(axis=0)


def table_polygon(scenario: "Scenario") -> FloatArray:
    """The table top's outline in W."""
    return rectangle(scenario.table.center_xy, scenario.table.size)


def shelf_polygon(scenario: "Scenario", shelf_pose: ShelfPose) -> FloatArray:
    """The shelf top's outline in W (which is also its footprint on the table)."""
    return rectangle([shelf_pose.x, shelf_pose.y], scenario.shelf.size, shelf_pose.yaw)


def marker_polygon(scenario: "Scenario", shelf_pose: ShelfPose) -> FloatArray:
    """The shelf marker's outline in W."""
    center_W = shelf_pose.to_world(scenario.shelf.marker_center)
    return rectangle(center_W, scenario.shelf.marker_size, shelf_pose.yaw)


def region(name: str, scenario: "Scenario", shelf_pose: ShelfPose) -> Region:
    """A named region of the scene: "shelf_top", "table_left", "table_right" or "table"."""
    if name == "shelf_top":
        return Region(name, (shelf_polygon(scenario, shelf_pose),), (), scenario.shelf_z())
    (cx, cy), (sx, sy) = scenario.table.center_xy, scenario.table.size
    x0, x1, y0, y1 = cx - sx / 2, cx + sx / 2, cy - sy / 2, cy + sy / 2
    # The halves split the table at y = 0 of W, the robot's mid-plane.
    halves = {
        "table": (y0, y1),
        "table_left": (max(y0, 0.0), y1),
        "table_right": (y0, min(y1, 0.0)),
    }
    if name not in halves:
        raise ValueError(f"unknown region {name!r}; regions: shelf_top, {', '.join(halves)}")
    lo, hi = halves[name]
    outline = np.array([[x0, lo], [x1, lo], [x1, hi], [x0, hi]])
    return Region(name, (outline,), (shelf_polygon(scenario, shelf_pose),), scenario.table.top_z)


def true_region(task: "TaskSpec", scenario: "Scenario", shelf_pose: ShelfPose) -> Region:
    """The region where the task's objects must end."""
    return region(task.target, scenario, shelf_pose)


def source_region(task: "TaskSpec", scenario: "Scenario", shelf_pose: ShelfPose) -> Region:
    """The region where the task's objects start ("table" or "shelf")."""
    return region("shelf_top" if task.source == "shelf" else "table", scenario, shelf_pose)


def qualifies(obj: _HasKindAndColour, task: "TaskSpec") -> bool:
    """Whether an object's kind and colour fit the task (its criteria, ignoring location)."""
    return (not task.kinds or obj.kind in task.kinds) and (not task.colours or obj.colour in task.colours)


def bottom_z(X_WO: npt.ArrayLike, kind: "KindSpec") -> float:
    """Height of the lowest point of the object's bounding box, in any orientation."""
    X = np.asarray(X_WO, dtype=np.float64)
    half = 0.5 * np.asarray(kind.size, dtype=np.float64)
    return float(X[2, 3] - np.abs(X[2, :3]) @ half)


def rests_in(obj: ObjectTruth, area: Region, scenario: "Scenario") -> bool:
    """Whether the object's footprint centre is in the region and it rests on its surface."""
    kind = scenario.kinds[obj.kind]
    on_surface = abs(bottom_z(obj.X_WO, kind) - area.surface_z) < RESTING_TOLERANCE
    return on_surface and bool(area.contains(obj.X_WO[:2, 3]))


def location(obj: ObjectTruth, scenario: "Scenario", shelf_pose: ShelfPose) -> str:
    """Where the object is: "shelf" (on the shelf top), "table" (on the table top, off the
    shelf's footprint) or "elsewhere" (fallen, held, under the shelf, hidden)."""
    if rests_in(obj, region("shelf_top", scenario, shelf_pose), scenario):
        return "shelf"
    if rests_in(obj, region("table", scenario, shelf_pose), scenario):
        return "table"
    return "elsewhere"


def in_task(obj: ObjectTruth, task: "TaskSpec", scenario: "Scenario", shelf_pose: ShelfPose) -> bool:
    """The task's criteria: the object qualifies and lies at the task's source."""
    return qualifies(obj, task) and location(obj, scenario, shelf_pose) == task.source


def satisfies(obj: ObjectTruth, task: "TaskSpec", scenario: "Scenario", shelf_pose: ShelfPose) -> bool:
    """The task's expectation: the object rests in the task's target region."""
    return rests_in(obj, true_region(task, scenario, shelf_pose), scenario)


def target_signed_distance(
    obj: ObjectTruth, task: "TaskSpec", scenario: "Scenario", shelf_pose: ShelfPose
) -> float:
    """Signed distance (m, positive inside) of the object's footprint centre to the target
    region; -inf when it does not rest on the region's surface (e.g. on the wrong level)."""
    area = true_region(task, scenario, shelf_pose)
    if abs(bottom_z(obj.X_WO, scenario.kinds[obj.kind]) - area.surface_z) >= RESTING_TOLERANCE:
        return -math.inf
    return float(area.signed_distance(obj.X_WO[:2, 3]))


def truths(scenario: "Scenario", poses: dict[str, npt.ArrayLike]) -> list[ObjectTruth]:
    """ObjectTruth of each object named in `poses` (name -> X_WO, 4 x 4)."""
    return [
        ObjectTruth(name, scenario.object(name).kind, scenario.object(name).colour, np.asarray(X))
        for name, X in poses.items()
    ]


__all__: Sequence[str] = (
    "RESTING_TOLERANCE",
    "ObjectTruth",
    "Region",
    "ShelfPose",
    "bottom_z",
    "in_task",
    "location",
    "marker_polygon",
    "polygon_signed_distance",
    "qualifies",
    "rectangle",
    "region",
    "rests_in",
    "satisfies",
    "shelf_polygon",
    "source_region",
    "table_polygon",
    "target_signed_distance",
    "true_region",
    "truths",
)
