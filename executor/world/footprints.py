"""Shapes on the table plane: rectangles (an object's or a surface's footprint), convex
outlines, and where a footprint fits among others.

numpy only. `where_it_fits` is the one geometric test of a footprint at many spots and
turns at once: the layouts' check of a region's room (`executor.world.layout`) and the
executor's placement search (`executor.motion.placement`) both ask it.
"""

import dataclasses
import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
Pose2 = tuple[float, float, float]  # (x, y, yaw) on the table plane


def to_frame(pose: Pose2, p_W: npt.ArrayLike) -> FloatArray:
    """Points (n, 2) in W expressed in the frame whose pose in W is `pose`."""
    x, y, yaw = pose
    c, s = math.cos(yaw), math.sin(yaw)
    d = np.atleast_2d(np.asarray(p_W, dtype=np.float64)) - [x, y]
    return np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]])


def from_frame(pose: Pose2, p_F: npt.ArrayLike) -> FloatArray:
    """Points (n, 2) given in the frame `pose`, expressed in W."""
    x, y, yaw = pose
    c, s = math.cos(yaw), math.sin(yaw)
    P = np.atleast_2d(np.asarray(p_F, dtype=np.float64))
    return np.column_stack([x + c * P[:, 0] - s * P[:, 1], y + s * P[:, 0] + c * P[:, 1]])


@dataclasses.dataclass(frozen=True)
class Footprint:
    """A rectangle on the table plane: centre, side lengths (along its own x and y), yaw."""

    x: float
    y: float
    length: float
    width: float
    yaw: float = 0.0

    @property
    def pose(self) -> Pose2:
        return (self.x, self.y, self.yaw)

    def corners(self) -> FloatArray:
        hx, hy = self.length / 2, self.width / 2
        return from_frame(self.pose, [[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]])

    def contains_points(self, p_W: npt.ArrayLike, *, margin: float = 0.0) -> npt.NDArray[np.bool_]:
        """Which points lie inside, at least `margin` from the edges."""
        p = to_frame(self.pose, p_W)
        return (np.abs(p[:, 0]) <= self.length / 2 - margin) & (np.abs(p[:, 1]) <= self.width / 2 - margin)

    def inside(self, other: "Footprint", *, margin: float = 0.0) -> bool:
        """Whether this rectangle lies within `other`, at least `margin` from its edges."""
        return bool(np.all(other.contains_points(self.corners(), margin=margin)))

    def overlaps(self, other: "Footprint", *, clearance: float = 0.0) -> bool:
        """Whether the rectangles come closer than `clearance` (separating-axis test on
        the rectangles grown by clearance / 2 each)."""
        a, b = self.grown(clearance / 2), other.grown(clearance / 2)
        # Bounding circles of the grown rectangles first: most pairs are far apart.
        reach = 0.5 * (math.hypot(a.length, a.width) + math.hypot(b.length, b.width))
        if math.hypot(self.x - other.x, self.y - other.y) > reach:
            return False
        ca, cb = a.corners(), b.corners()
        for yaw in (a.yaw, a.yaw + math.pi / 2, b.yaw, b.yaw + math.pi / 2):
            axis = np.array([math.cos(yaw), math.sin(yaw)])
            pa, pb = ca @ axis, cb @ axis
            if pa.max() < pb.min() or pb.max() < pa.min():
                return False
        return True

    def grown(self, by: float) -> "Footprint":
        return dataclasses.replace(self, length=self.length + 2 * by, width=self.width + 2 * by)

    def moved(self, x: float, y: float, yaw: float | None = None) -> "Footprint":
        return dataclasses.replace(self, x=x, y=y, yaw=self.yaw if yaw is None else yaw)


@dataclasses.dataclass(frozen=True)
class Support:
    """A surface objects can rest on: its top rectangle and height (z in W)."""

    name: str
    top: Footprint
    z: float


def where_it_fits(
    P: FloatArray,
    footprint: Footprint,
    supports: Sequence[Support],
    obstacles: Sequence[Footprint],
    *,
    turns: Sequence[float],
    clearance: float,
    edge_margin: float,
    hand: tuple[float, float, float, float, float] | None = None,
    hand_clearance: float = 0.0,
    hand_obstacles: Sequence[Footprint] | None = None,
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.bool_], npt.NDArray[np.bool_]]:
    """Where `footprint`, centred at each of the points P (n, 2) and turned by each of
    `turns`, rests on a support and keeps clear of the obstacles.

    Args:
        P: the centres (n, 2) in W.
        footprint: the footprint (its centre is ignored; its yaw is turned by each turn).
        supports: surfaces, most specific first: a point rests on the first whose top
            contains it.
        obstacles: footprints to keep `clearance` from.
        turns: yaw offsets (t,) tried at each point.
        clearance: least gap to the obstacles (m).
        edge_margin: how far inside its support's edges the footprint must stay (m).
        hand: the open fingers' rectangle (x, y, length, width, yaw) in the footprint's
            frame: it must keep `hand_clearance` from the obstacles too.
        hand_clearance: least gap (m) between the fingers and the obstacles.
        hand_obstacles: what the fingers must keep clear of (default: `obstacles`).

    Returns:
        (support_of, supported, free): each point's support index (n,; -1 on none), and
        (n, t) masks of the footprint lying within its support and of it (and the hand)
        being clear of the obstacles.
    """
    yaws = footprint.yaw + np.asarray(turns, dtype=np.float64)
    support_of = np.full(len(P), -1)
    for k in range(len(supports) - 1, -1, -1):
        support_of[supports[k].top.contains_points(P)] = k
    half = np.array([footprint.length / 2, footprint.width / 2])
    supported = np.zeros((len(P), len(yaws)), dtype=bool)
    for k, sup in enumerate(supports):
        rows = support_of == k
        if rows.any():
            supported[rows] = _inside(P[rows], yaws, half, sup.top, edge_margin)
    free = np.ones_like(supported)
    # An obstacle farther from every point than the two rectangles' circumscribed circles
    # reach overlaps none of them at any turn: its test is skipped (the answer is the same).
    free &= ~_overlaps_any(P, yaws, half, _within_reach(P, obstacles, _radius(half, clearance), clearance), clearance)
    if hand is not None:
        hx, hy, h_length, h_width, h_yaw = hand
        h_half = np.array([h_length / 2, h_width / 2])
        # The fingers' centre turns with the object around each point, math.hypot(hx, hy) off it.
        near = _within_reach(P, obstacles if hand_obstacles is None else hand_obstacles,
                             math.hypot(hx, hy) + _radius(h_half, hand_clearance), hand_clearance)
        # The fingers' centre at each point and turn (n, t, 2), turned with the object.
        turned = np.array([[math.cos(yaw) * hx - math.sin(yaw) * hy, math.sin(yaw) * hx + math.cos(yaw) * hy]
                           for yaw in yaws.tolist()]).reshape(-1, 2)
        free &= ~_overlaps_any(P[:, None, :] + turned[None], yaws + h_yaw, h_half, near, hand_clearance)
    return support_of, supported, free


def _radius(half: FloatArray, clearance: float) -> float:
    """The circumscribed radius of a rectangle of half sides `half` grown by half the
    clearance on every side, as `_overlaps_any` grows it."""
    return math.hypot(half[0] + clearance / 2, half[1] + clearance / 2)


def _within_reach(P: FloatArray, obstacles: Sequence[Footprint], reach: float, clearance: float) -> list[Footprint]:
    """The obstacles whose circumscribed circle (grown as `_overlaps_any` grows it) comes
    within `reach` of some point of P, with a micrometre to spare against rounding."""
    if not len(P) or not len(obstacles):
        return []
    centres = np.array([[o.x, o.y] for o in obstacles])
    gaps = np.array([reach + _radius(np.array([o.length / 2, o.width / 2]), clearance) + 1e-6 for o in obstacles])
    nearest = np.min(np.hypot(P[None, :, 0] - centres[:, 0, None], P[None, :, 1] - centres[:, 1, None]), axis=1)
    return [o for o, d, gap in zip(obstacles, nearest, gaps) if d <= gap]


def _axes(yaws: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Unit x and y axes (..., 2) of rectangles turned by `yaws`."""
    c, s = np.cos(yaws), np.sin(yaws)
    return np.stack([c, s], axis=-1), np.stack([-s, c], axis=-1)


def _inside(P: FloatArray, yaws: FloatArray, half: FloatArray, top: Footprint, margin: float) -> npt.NDArray[np.bool_]:
    """(n, t): whether the rectangle of half sides `half` centred at each of P (n, 2) and
    turned to each of `yaws` (t,) lies within `top`, at least `margin` from its edges
    (the same test as `Footprint.inside`, for all at once)."""
    ex, ey = _axes(yaws)
    signs = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], dtype=np.float64)
    # Corners (n, t, 4, 2) in W, then in the top's frame.
    offsets = signs[None, :, 0, None] * half[0] * ex[:, None, :] + signs[None, :, 1, None] * half[1] * ey[:, None, :]
    corners = P[:, None, None, :] + offsets[None]
    tx, ty = _axes(np.array(top.yaw))
    d = corners - np.array([top.x, top.y])
    u, v = d @ tx, d @ ty
    return np.all((np.abs(u) <= top.length / 2 - margin) & (np.abs(v) <= top.width / 2 - margin), axis=-1)


def _overlaps_any(C: FloatArray, yaws: FloatArray, half: FloatArray, others: Sequence[Footprint],
                  clearance: float) -> npt.NDArray[np.bool_]:
    """(n, t): whether the rectangles of half sides `half` turned to each of `yaws` (t,) come
    closer than `clearance` to any of `others`, centred at each of C: (n, 2), the same centre
    at every turn (as in `_inside`), or (n, t, 2), a centre per turn. The separating-axis test
    of `Footprint.overlaps` for all centres, turns, obstacles and axes in one array pass (a
    pass per obstacle, turn or axis left numpy's call overhead dominating the placement
    search)."""
    n, t = len(C), len(yaws)
    if not others:
        return np.zeros((n, t), dtype=bool)
    grow = clearance / 2
    ha = half + grow
    hb = np.array([[o.length / 2 + grow, o.width / 2 + grow] for o in others])    # (m, 2)
    ax, ay = _axes(yaws)                                                           # (t, 2)
    bx, by = _axes(np.array([o.yaw for o in others]))                              # (m, 2)
    m = len(others)
    # The four candidate separating axes of every pair, (4, m, t, 2): the rectangle's two,
    # the obstacle's two.
    N = np.stack([np.broadcast_to(ax, (m, t, 2)), np.broadcast_to(ay, (m, t, 2)),
                  np.broadcast_to(bx[:, None, :], (m, t, 2)), np.broadcast_to(by[:, None, :], (m, t, 2))])
    ra = ha[0] * np.abs(np.sum(ax * N, axis=-1)) + ha[1] * np.abs(np.sum(ay * N, axis=-1))               # (4, m, t)
    rb = (hb[:, 0, None] * np.abs(np.sum(N * bx[:, None, :], axis=-1))
          + hb[:, 1, None] * np.abs(np.sum(N * by[:, None, :], axis=-1)))                                # (4, m, t)
    centres = C[:, None, :] if C.ndim == 2 else C                                  # (n, t or 1, 2)
    d = np.array([[o.x, o.y] for o in others])[:, None, None, :] - centres[None]   # (m, n, t or 1, 2)
    # The centres' offset along each axis: (4, m, n, t).
    along = d[None, ..., 0] * N[:, :, None, :, 0] + d[None, ..., 1] * N[:, :, None, :, 1]
    separated = np.any(np.abs(along) > (ra + rb)[:, :, None, :], axis=0)           # (m, n, t)
    return ~np.all(separated, axis=0)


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


def outline_inside_at(points: FloatArray, shape: FloatArray, outer: FloatArray,
                      margin: float) -> npt.NDArray[np.bool_]:
    """`polygon_inside` of the outline `shape` (about the origin) moved to each point."""
    edges = np.roll(outer, -1, axis=0) - outer
    normals = np.column_stack([edges[:, 1], -edges[:, 0]])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    offsets = np.einsum("kd,kd->k", normals, outer)
    reach = (shape @ normals.T).max(axis=0)  # how far the outline extends along each normal
    return np.all(points @ normals.T + reach <= offsets - margin, axis=1)


def inscribed_radius(outline: FloatArray, centre: FloatArray) -> float:
    """Radius of the largest disc about `centre` inside the convex `outline`."""
    return _points_to_polygon_edges(np.asarray(centre, dtype=np.float64)[None], outline)
