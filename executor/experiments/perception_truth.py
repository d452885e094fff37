"""The ground truth perception is measured against: each object's exact outline on the
table plane and its silhouette, how much of it the camera sees (`visible_shares`), and
layouts with contacts added (`with_contacts`: objects pushed against the shelf's side or
together, as a teacher's or the robot's placement may leave them).
"""

import dataclasses
import itertools
import math

import cv2
import numpy as np
import numpy.typing as npt
from pydrake.systems.framework import Context

from executor.world.diagram import World
from executor.world.layout import Layout, convex_distance, polygon_inside
from executor.world.scenario import KindSpec, Scenario
from executor.world.tasks import shelf_polygon, table_polygon
from perception.camera import CameraModel

FloatArray = npt.NDArray[np.float64]


# An object this share visible counts as whole: a pixel or two of its outline may round
# either way.
FULLY_VISIBLE_SHARE = 0.99


def footprint_polygon(kind: KindSpec, X_WO: npt.ArrayLike, *, sides: int = 64) -> FloatArray:
    """The exact outline (k, 2) on the table plane of an object resting on a face: a
    rectangle for boxes and lying cylinders, a disc (as a `sides`-gon) for upright ones.
    An object knocked over (its frame's z axis not the most vertical) rests on another
    face: the rectangle of its two horizontal axes, or the disc of a cylinder on its end."""
    X = np.asarray(X_WO, dtype=np.float64)
    centre = X[:2, 3]
    up = int(np.argmax(np.abs(X[2, :3])))
    if up != 2:
        axis = {"cylinder_z": 2, "cylinder_x": 0}.get(kind.shape)
        if up == axis:
            diameter = kind.size[(axis + 1) % 3]
            angles = np.arange(sides) * 2.0 * math.pi / sides
            return centre + 0.5 * diameter * np.column_stack([np.cos(angles), np.sin(angles)])
        i, j = (k for k in range(3) if k != up)
        hi, hj = 0.5 * kind.size[i] * X[:2, i], 0.5 * kind.size[j] * X[:2, j]
        return centre + np.array([-hi - hj, hi - hj, hi + hj, -hi + hj])
    if kind.shape == "cylinder_z":
        angles = np.arange(sides) * 2.0 * math.pi / sides
        return centre + 0.5 * kind.size[0] * np.column_stack([np.cos(angles), np.sin(angles)])
    hx, hy = 0.5 * kind.size[0], 0.5 * kind.size[1]
    corners = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
    return centre + corners @ X[:2, :2].T


def silhouette_points(kind: KindSpec, X_WO: npt.ArrayLike, *, sides: int = 32) -> FloatArray:
    """Points (n, 3) in W whose projections' convex hull is the object's silhouette."""
    X = np.asarray(X_WO, dtype=np.float64)
    hx, hy, hz = 0.5 * np.asarray(kind.size, dtype=np.float64)
    if kind.shape == "box":
        local = np.array(list(itertools.product((-hx, hx), (-hy, hy), (-hz, hz))))
    else:
        angles = np.arange(sides) * 2.0 * math.pi / sides
        c, s = np.cos(angles), np.sin(angles)
        if kind.shape == "cylinder_z":
            ring = np.column_stack([hx * c, hy * s])
            local = np.vstack([np.column_stack([ring, np.full(sides, z)]) for z in (-hz, hz)])
        else:
            ring = np.column_stack([hy * c, hz * s])
            local = np.vstack([np.column_stack([np.full(sides, x), ring]) for x in (-hx, hx)])
    return local @ X[:3, :3].T + X[:3, 3]


@dataclasses.dataclass(frozen=True)
class Visibility:
    """How much of an object the camera sees.

    Attributes:
        share: the share of its silhouette that shows the object itself (1 when nothing
            hides it; less behind the shelf's edge, another object, or the image border).
        in_view: some of its silhouette lies inside the image.
    """

    share: float
    in_view: bool


def visible_shares(
    world: World,
    context: Context,
    camera: CameraModel,
    labels: npt.NDArray[np.int32],
    depth: npt.NDArray[np.float32],
) -> dict[str, Visibility]:
    """Each placed object's visibility, from the label image (metrics only).

    The silhouette is the exact outline of the object's projection, shrunk by a pixel so
    that rounding at its edge counts neither way. Its pixels that show the object are
    seen; those that show something nearer the camera than the object's top (the shelf's
    edge, a taller neighbour in perspective) or lie outside the image are hidden. Pixels
    showing something behind it (a pixel's slack at the outline) count neither way.
    """
    out = {}
    height, width = labels.shape
    for name, X in world.object_poses(context).items():
        kind = world.scenario.kinds[world.scenario.object(name).kind]
        points = silhouette_points(kind, X.GetAsMatrix4())
        uv = camera.project(points)
        hull = cv2.convexHull(np.rint(uv * 16.0).astype(np.int32).reshape(-1, 1, 2))
        x0, y0 = (int(v) - 2 for v in np.floor(uv.min(axis=0)))
        x1, y1 = (int(v) + 3 for v in np.ceil(uv.max(axis=0)))
        full = np.zeros((y1 - y0, x1 - x0), np.uint8)
        cv2.fillConvexPoly(full, hull - np.array([x0, y0], np.int32) * 16, 1, lineType=cv2.LINE_8, shift=4)
        full = cv2.erode(full, np.ones((3, 3), np.uint8)) > 0
        total = int(np.count_nonzero(full))
        cx0, cy0, cx1, cy1 = max(x0, 0), max(y0, 0), min(x1, width), min(y1, height)
        if total == 0 or cx0 >= cx1 or cy0 >= cy1:
            out[name] = Visibility(0.0, False)
            continue
        inside = full[cy0 - y0 : cy1 - y0, cx0 - x0 : cx1 - x0]
        own = labels[cy0:cy1, cx0:cx1] == world.object_label(name)
        top = points[np.argmax(points[:, 2])]
        nearer = depth[cy0:cy1, cx0:cx1] < camera.depth_of(top) - 0.002
        seen = int(np.count_nonzero(inside & own))
        hidden = int(np.count_nonzero(inside & ~own & nearer)) + total - int(np.count_nonzero(inside))
        in_view = bool(np.count_nonzero(inside))
        out[name] = Visibility(seen / max(seen + hidden, 1), in_view)
    return out


# Contacts added to the report's layouts: the share of scenes with a table object pushed
# against the shelf's side, and with two table objects pushed together (a seeded layout
# keeps every object clear of the others and of the shelf; a teacher's or the robot's
# placement may not).
CONTACT_SHARE = 0.5


# The gap left at a contact (m): touching, without the footprints overlapping.
CONTACT_GAP_M = 0.0005


def with_contacts(
    scenario: Scenario, layout: Layout, rng: np.random.Generator, *, share: float = CONTACT_SHARE
) -> tuple[Layout, dict[str, str]]:
    """The layout with, in `share` of the calls each, one table object slid against the
    shelf's side and one slid against another table object, each in a straight line
    until it touches, where it fits (on the table, clear of the rest).

    Returns:
        (layout, contacts): the new layout and, by object name, what it touches
        ("shelf" or the other object's name; both objects of a pair are named).
    """
    poses = {name: np.array(X, dtype=np.float64) for name, X in layout.poses.items()}
    on_table = [n for n in poses if layout.supports[n] == "table"]
    outline = {n: footprint_polygon(scenario.kinds[scenario.object(n).kind], poses[n], sides=16) for n in poses}
    shelf = shelf_polygon(scenario, layout.shelf)
    table = table_polygon(scenario)
    contacts: dict[str, str] = {}
    for target in ("shelf", "object"):
        if rng.uniform() >= share or len(on_table) < 2:
            continue
        for name in rng.permutation(on_table):
            name = str(name)
            if name in contacts:
                continue
            if target == "shelf":
                other, towards = "shelf", shelf
            else:
                free = [n for n in on_table if n != name and n not in contacts]
                if not free:
                    break
                other = str(rng.choice(free))
                towards = outline[other]
            moved = _slide_until_touching(outline[name], towards)
            if moved is None:
                continue
            shift, polygon = moved
            rest = [outline[n] for n in poses if n not in (name, other)] + ([] if other == "shelf" else [shelf])
            if not polygon_inside(polygon, table, 0.0) or any(convex_distance(polygon, p) < CONTACT_GAP_M for p in rest):
                continue
            poses[name][:2, 3] += shift
            outline[name] = polygon
            contacts[name] = other
            if other != "shelf":
                contacts[other] = name
            break
    new = Layout(layout.shelf, poses, dict(layout.supports))
    return new, contacts


def _slide_until_touching(polygon: FloatArray, target: FloatArray) -> tuple[FloatArray, FloatArray] | None:
    """Slide a convex polygon towards a convex target's centre until the gap between them
    is `CONTACT_GAP_M`: (shift, moved polygon), or None when they already overlap."""
    start = convex_distance(polygon, target)
    if start <= CONTACT_GAP_M:
        return None
    direction = target.mean(axis=0) - polygon.mean(axis=0)
    direction /= np.linalg.norm(direction)
    # Past the target's centre they overlap.
    lo, hi = 0.0, float(np.linalg.norm(target.mean(axis=0) - polygon.mean(axis=0)))
    # The gap shrinks as the polygon approaches along the line of the centres until they
    # meet: bisect for the gap.
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if convex_distance(polygon + mid * direction, target) > CONTACT_GAP_M:
            lo = mid
        else:
            hi = mid
    shift = lo * direction
    return shift, polygon + shift
