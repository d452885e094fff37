"""The fixtures the camera knows, and what rises above them: the object mask.

No frame of the scene's fixtures is taken (no real robot has one: it would need every
object lifted off the table and put back). What the robot knows instead is geometry,
measured once for the session (docs/design.md §3 and docs/perception.md): the calibration gives
every pixel's height above the table plane from its depth and the point of the table
plane it sees; the table top's outline and the shelf's box (its size and height, its
pose from the marker in the frame) say which of those points are fixtures.

A pixel shows an object when the point it sees

- rises more than `rise_m` above the table plane (or above the empty table's surface,
  when a capture of the empty table was taken at calibration),
- lies over the table top (grown by `table_margin_m`): the robot's torso and the room
  around the table rise above the table's plane too, but not over it,
- and lies outside the shelf's box grown by `shelf_margin_m` sideways and `rise_m`
  upwards: the shelf top and its walls, wherever the overhead camera sees them in
  perspective, lie inside it (the margin absorbs the marker's pose error, a millimetre
  or so); an object on the shelf rises above its top, and an object beside the shelf
  stands outside its sides.

Shadows and shading change colours, not depths, so they cannot make or break an object
here. Without depth, the mask falls back on colour (`colour_object_mask`).

numpy and OpenCV only.
"""

import dataclasses
import math
import weakref

import cv2
import numpy as np
import numpy.typing as npt

from perception.calibration import Calibration, ShelfSpec, TableSpec, shelf_to_world
from perception.features import PixelGeometry

BoolImage = npt.NDArray[np.bool_]

# The table's depth bounds per live Calibration and (rise_m, table_margin_m): a frame-sized
# computation, and a scene set-up makes a perceiver.
_TABLE_BOUNDS: "weakref.WeakKeyDictionary[Calibration, dict[tuple[float, float], tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]]]]" = (
    weakref.WeakKeyDictionary()
)


@dataclasses.dataclass(frozen=True)
class FixtureParams:
    """How objects are told from the fixtures.

    Attributes:
        rise_m: a point counts as an object when it is higher than this above the surface
            under it (m); the flattest objects (a lying marker, a tea bag) are ~2 cm tall.
        shelf_margin_m: the shelf's box is grown by this on every side (m), for the error
            of its pose from the marker.
        table_margin_m: points up to this far beyond the table top's outline still count
            as over the table (m), for the error of a point's place from a noisy depth.
    """

    rise_m: float = 0.006
    shelf_margin_m: float = 0.003
    table_margin_m: float = 0.003

    def __post_init__(self) -> None:
        for name in ("rise_m", "shelf_margin_m", "table_margin_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name}={value!r} must be a finite length >= 0 (m)")
        if self.rise_m <= 0.0:
            raise ValueError(f"rise_m={self.rise_m!r} must be > 0 (m): the table itself would be an object")


class Fixtures:
    """The known fixtures of one calibration, unrolled per pixel once.

    Every test of the object mask is an interval of depth per pixel: along a pixel's
    ray, depth falls linearly with height (z = z_table (1 - h / H)), so "over the table
    top and risen above the surface" and "inside the shelf's box" are each a range of
    depths, computed once (the table) or once per shelf pose (the shelf), and a frame's
    mask is two `cv2.inRange` calls.

    Args:
        calibration: the camera's calibration, with the table top's outline and the
            shelf's geometry when they are known.
        reference_depth: ndarray of shape (H, W), float (m): the depth of the empty table
            from a capture at calibration, or None to use the calibrated table plane.
            Where it has no valid value, the plane stands in.
        params: how objects are told from the fixtures.
    """

    def __init__(
        self,
        calibration: Calibration,
        *,
        reference_depth: npt.NDArray[np.float32] | None = None,
        params: FixtureParams = FixtureParams(),
    ) -> None:
        self.calibration = calibration
        self.params = params
        self.geometry = PixelGeometry.from_calibration(calibration)
        plane = self.geometry.table_depth
        if reference_depth is None:
            reference = plane
        else:
            valid = (reference_depth > 0) & (reference_depth < np.inf)
            reference = np.where(valid, reference_depth, plane).astype(np.float32)
        self.reference_depth = reference
        key = (params.rise_m, params.table_margin_m)
        cached = _TABLE_BOUNDS.get(calibration, {}).get(key) if reference_depth is None else None
        if cached is None:
            cached = self._table_bounds(reference)
            if reference_depth is None:
                _TABLE_BOUNDS.setdefault(calibration, {})[key] = cached
        self._lower, self._upper = cached
        self._shelf_cache: tuple[tuple[float, float, float], tuple[int, int, int, int], npt.NDArray[np.float32],
                                 npt.NDArray[np.float32]] | None = None
        width, height = calibration.image_size
        self._table_region = None if calibration.table is None else self._polygon_mask(
            calibration.table.corners(), 0.0, (height, width)
        )

    def _table_bounds(
        self, reference: npt.NDArray[np.float32]
    ) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]]:
        """Per pixel, the depths (lower, upper) of points risen above the reference surface
        and over the table top."""
        calibration, params, plane = self.calibration, self.params, self.geometry.table_depth
        H = self.geometry.camera_height
        # Risen: more than rise_m above the reference surface (a depth below this).
        rise = reference * (1.0 - params.rise_m / H)
        if calibration.table is None:
            lower, upper = np.full(plane.shape, 1e-6, np.float32), rise.astype(np.float32)
        else:
            table = calibration.table
            t_lo, t_hi = self._over_rectangle(table.centre, table.yaw, table.size, params.table_margin_m)
            # Over the table top between heights t_lo H and t_hi H: depths from the higher
            # one (nearer) to the lower one; a ray that never passes over it gets an empty range.
            lower = plane * (1.0 - np.minimum(t_hi, 1.0))
            upper = np.minimum(plane * (1.0 - np.maximum(t_lo, 0.0)), rise)
            empty = t_lo > t_hi
            lower[empty], upper[empty] = 1.0, 0.0
            lower, upper = np.maximum(lower, 1e-6).astype(np.float32), upper.astype(np.float32)
        # Shared by the perceivers of a calibration: read-only.
        lower.setflags(write=False)
        upper.setflags(write=False)
        return lower, upper

    @property
    def table(self) -> TableSpec | None:
        return self.calibration.table

    @property
    def shelf(self) -> ShelfSpec | None:
        return self.calibration.shelf

    def object_mask(
        self, depth: npt.NDArray[np.float32], shelf_pose: tuple[float, float, float] | None
    ) -> npt.NDArray[np.uint8]:
        """Pixels whose depth shows a point rising above the surface under it (see the
        module's description): the object mask (0 or 255), before any clean-up.

        Args:
            depth: ndarray of shape (H, W), float32, camera-frame z per pixel (m); pixels
                without a valid depth (NaN, inf, <= 0) are never objects.
            shelf_pose: (x, y, yaw) of the shelf in W, or None when the shelf was not found
                (then its top would be taken for one large object; the caller says so).
        """
        # inRange is false for NaN: pixels without depth drop out here.
        mask = cv2.inRange(depth, self._lower, self._upper)
        if self.shelf is not None and shelf_pose is not None:
            (x0, y0, x1, y1), near, far = self._shelf_box(shelf_pose)
            if x1 > x0 and y1 > y0:
                window = mask[y0:y1, x0:x1]
                inside = cv2.inRange(depth[y0:y1, x0:x1], near, far)
                mask[y0:y1, x0:x1] = cv2.bitwise_and(window, cv2.bitwise_not(inside))
        return mask

    def _shelf_box(
        self, pose: tuple[float, float, float]
    ) -> tuple[tuple[int, int, int, int], npt.NDArray[np.float32], npt.NDArray[np.float32]]:
        """The depths (near, far) at which each pixel's ray is inside the shelf's box
        grown by the margins, over the box's image window (x0, y0, x1, y1)."""
        cached = self._shelf_cache
        if cached is not None and _near_pose(cached[0], pose):
            return cached[1:]
        spec = self.shelf
        assert spec is not None
        p = self.params
        top = spec.top_height + p.rise_m
        # The box's image, grown by its margin in pixels (at its top, where they are
        # smallest) and two more for rounding.
        pixel = self.geometry.pixel_size * (1.0 - top / self.geometry.camera_height)
        region = self.shelf_region(pose, height=top, grow_px=int(math.ceil(p.shelf_margin_m / pixel)) + 2)
        rows, cols = np.nonzero(region.any(axis=1))[0], np.nonzero(region.any(axis=0))[0]
        if len(rows) == 0:
            box = (0, 0, 0, 0)
            near = far = np.zeros((0, 0), np.float32)
        else:
            box = (int(cols[0]), int(rows[0]), int(cols[-1]) + 1, int(rows[-1]) + 1)
            x0, y0, x1, y1 = box
            window = (slice(y0, y1), slice(x0, x1))
            t_lo, t_hi = self._over_rectangle(pose[:2], pose[2], spec.size, p.shelf_margin_m, window=window)
            t_hi = np.minimum(t_hi, top / self.geometry.camera_height)
            plane = self.geometry.table_depth[window]
            near = plane * (1.0 - t_hi)
            far = plane * (1.0 - np.maximum(t_lo, 0.0))
            empty = t_lo > t_hi
            near[empty], far[empty] = 1.0, 0.0
            near, far = near.astype(np.float32), far.astype(np.float32)
        self._shelf_cache = (pose, box, near, far)
        return box, near, far

    def _over_rectangle(
        self,
        centre: tuple[float, float],
        yaw: float,
        size: tuple[float, float],
        margin: float,
        *,
        window: tuple[slice, slice] = (slice(None), slice(None)),
    ) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]]:
        """The interval [t_lo, t_hi] of h / H over which each pixel's ray lies above a
        rectangle of the table plane (grown by `margin`): a point at height h seen at a
        pixel lies at p0 + (c - p0) h / H, p0 the table point behind it and c the
        camera's nadir, so each side of the rectangle bounds h / H linearly."""
        g = self.geometry
        c, s = math.cos(yaw), math.sin(yaw)
        # float32 holds table coordinates to well under a micrometre.
        dx = g.table_x[window] - np.float32(centre[0])
        dy = g.table_y[window] - np.float32(centre[1])
        nx, ny = g.p_WC[0] - centre[0], g.p_WC[1] - centre[1]
        c32, s32 = np.float32(c), np.float32(s)
        t_lo = np.full(dx.shape, -np.inf, np.float32)
        t_hi = np.full(dx.shape, np.inf, np.float32)
        for a0, ac, half in (
            (c32 * dx + s32 * dy, np.float32(c * nx + s * ny), np.float32(0.5 * size[0] + margin)),
            (-s32 * dx + c32 * dy, np.float32(-s * nx + c * ny), np.float32(0.5 * size[1] + margin)),
        ):
            d = ac - a0
            with np.errstate(divide="ignore", invalid="ignore"):
                t1 = (-half - a0) / d
                t2 = (half - a0) / d
            lo, hi = np.minimum(t1, t2), np.maximum(t1, t2)
            # A ray parallel to this side's axis is inside for every h, or for none.
            parallel = np.abs(d) < 1e-12
            inside = np.abs(a0) <= half
            lo[parallel] = np.where(inside[parallel], -np.inf, np.inf)
            hi[parallel] = np.where(inside[parallel], np.inf, -np.inf)
            t_lo = np.maximum(t_lo, lo)
            t_hi = np.minimum(t_hi, hi)
        return t_lo, t_hi

    def shelf_region(
        self, shelf_pose: tuple[float, float, float], *, height: float | None = None, grow_px: int = 0
    ) -> BoolImage:
        """Pixels that may see the shelf at `shelf_pose`: the image of its box (top and
        sides, in perspective; up to `height` above the table, default its top), grown by
        `grow_px`."""
        spec = self.shelf
        assert spec is not None
        width, height_px = self.calibration.image_size
        hx, hy = 0.5 * spec.size[0], 0.5 * spec.size[1]
        corners = shelf_to_world(shelf_pose, np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]]))
        top = spec.top_height if height is None else height
        # The box's image is the convex hull of its top's and its foot's corners.
        region = self._polygon_mask(np.vstack([corners, corners]), np.r_[np.zeros(4), np.full(4, top)],
                                    (height_px, width))
        if grow_px > 0:
            region = cv2.dilate(region.astype(np.uint8), np.ones((2 * grow_px + 1,) * 2, np.uint8)) > 0
        return region

    def table_region(self) -> BoolImage | None:
        """Pixels that see the table top (at the table plane), or None without its outline."""
        return self._table_region

    def _polygon_mask(
        self, corners: npt.NDArray[np.float64], height: float | npt.NDArray[np.float64], shape: tuple[int, int]
    ) -> BoolImage:
        """The image of the convex hull of points given by (x, y) and height above the table."""
        heights = np.broadcast_to(np.asarray(height, dtype=np.float64), (len(corners),))
        p_W = np.column_stack([corners, self.calibration.table_z + heights])
        uv = self.calibration.world_to_pixel(p_W)
        mask = np.zeros(shape, np.uint8)
        points = np.rint(uv * 16.0).astype(np.int32).reshape(-1, 1, 2)
        cv2.fillConvexPoly(mask, cv2.convexHull(points), 1, lineType=cv2.LINE_8, shift=4)
        return mask > 0


# The shelf box of a pose is reused for poses this close (m, rad): far below the box's
# margin, and a marker seen in noisy frames jitters by about this much.
_POSE_REUSE_M = 2.5e-4
_POSE_REUSE_RAD = 1e-3


def _near_pose(a: tuple[float, float, float], b: tuple[float, float, float]) -> bool:
    return (
        abs(a[0] - b[0]) <= _POSE_REUSE_M
        and abs(a[1] - b[1]) <= _POSE_REUSE_M
        and abs(math.remainder(a[2] - b[2], 2.0 * math.pi)) <= _POSE_REUSE_RAD
    )


def colour_object_mask(
    hsv: npt.NDArray[np.uint8],
    *,
    saturation_min: int,
    value_min: int,
    region: BoolImage | None = None,
    exclude: BoolImage | None = None,
) -> BoolImage:
    """Without depth: the pixels of saturated colour (the fixtures are pale), inside
    `region` (the table top) and outside `exclude` (the shelf's marker). A grey or white
    object is missed; the caller says that the frame had no depth."""
    hued = cv2.inRange(
        hsv, np.array([0, saturation_min, value_min], np.uint8), np.array([180, 255, 255], np.uint8)
    ) > 0
    if region is not None:
        hued &= region
    if exclude is not None:
        hued &= ~exclude
    return hued
