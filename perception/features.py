"""Features of one blob: the seven base percepts, in metric units on the table plane.

A blob's pixels are placed on the table plane in metres: each pixel goes through the
calibration's homography to the table point behind it, then is pulled towards the
camera's nadir by its height above the table (from depth, or the surface it rests on:
table or shelf top). The top face and the visible walls of an object land on its
footprint, so the footprint is rasterised orthographically on a metric grid and the
shape features are computed there, free of perspective:

- `width`, `height`: minor and major axis of the best-fitting ellipse (the ellipse with
  the footprint's second moments);
- `corners`, `area`: vertex count and area of the simplified polygon (cv2.approxPolyN
  around the convex hull, within an area tolerance; cv2.approxPolyDP for the non-convex
  outline of touching objects);
- `hue`: normalised k-bin hue histogram over the blob's image pixels (saturated ones);
- `location`: the footprint's centroid (x, y) in the robot frame;
- `shelf_location`: that centroid in the shelf's frame.

Execution also needs the pixel centroid, the major axis' angle and the top height.

numpy and OpenCV only.
"""

import dataclasses
import math
import weakref

import cv2
import numpy as np
import numpy.typing as npt

from perception.calibration import Calibration
from perception.segmentation import Blob, MarkerPixels

FloatArray = npt.NDArray[np.float64]


@dataclasses.dataclass(frozen=True)
class FeatureParams:
    """How the metric features are computed.

    Attributes:
        cell_m: side of a cell of the metric footprint grid (m); well under a pixel.
        polygon_area_tolerance: a convex footprint's polygon has the fewest vertices whose
            area exceeds the footprint's convex hull by at most this fraction
            (cv2.approxPolyN). A distance tolerance (Douglas-Peucker) does poorly on thin
            footprints: a marker's polygon, 18 mm wide, varied by 8 cm^2 in area from pose
            to pose, as its vertices landed anywhere on the staircase of its pixel outline.
        polygon_epsilon: a non-convex footprint's (touching objects) polygon is simplified
            by cv2.approxPolyDP with this tolerance, as a fraction of its perimeter.
        convex_solidity: footprints whose area is at least this fraction of their convex
            hull's count as convex.
        saturation_min: pixels less saturated than this are left out of the hue
            histogram, their hue being noise (0-255).
        value_min: ... and pixels darker than this (0-255).
        top_percentile: the top height is this percentile of the blob's pixel heights.
    """

    cell_m: float = 0.0005
    polygon_area_tolerance: float = 0.06
    polygon_epsilon: float = 0.02
    convex_solidity: float = 0.8
    saturation_min: int = 60
    value_min: int = 40
    top_percentile: float = 95.0

    def __post_init__(self) -> None:
        if not 0 < self.cell_m < 0.05:
            raise ValueError(f"cell_m={self.cell_m!r} must lie in (0, 0.05) m")
        if not 0 < self.polygon_epsilon < 0.5:
            raise ValueError(f"polygon_epsilon={self.polygon_epsilon!r} must lie in (0, 0.5)")
        if not 0 < self.polygon_area_tolerance < 1:
            raise ValueError(f"polygon_area_tolerance={self.polygon_area_tolerance!r} must lie in (0, 1)")
        if not 0 < self.convex_solidity <= 1:
            raise ValueError(f"convex_solidity={self.convex_solidity!r} must lie in (0, 1]")
        if not 0 < self.top_percentile <= 100:
            raise ValueError(f"top_percentile={self.top_percentile!r} must lie in (0, 100]")


@dataclasses.dataclass(frozen=True, eq=False)
class BlobFeatures:
    """The base-percept values and grasp information of one blob.

    Attributes:
        width: minor axis of the footprint's best-fitting ellipse (m).
        height: major axis (m).
        corners: vertex count of the simplified footprint polygon.
        area: area of that polygon (m^2).
        hue: ndarray of shape (k,), the normalised hue histogram.
        location: ndarray of shape (2,), footprint centroid (x, y) in W (m).
        shelf_location: ndarray of shape (2,), that centroid in the shelf frame, or None
            when the shelf was not found.
        centroid_px: (u, v) centroid of the blob in the image (px).
        axis_angle: angle of the footprint's major axis in W, in (-pi/2, pi/2] (rad).
        top_height: height of the object's top above the table (m), or None without depth.
        support_height: height above the table of the surface it rests on (m).
    """

    width: float
    height: float
    corners: int
    area: float
    hue: FloatArray
    location: FloatArray
    shelf_location: FloatArray | None
    centroid_px: tuple[float, float]
    axis_angle: float
    top_height: float | None
    support_height: float


@dataclasses.dataclass(frozen=True, eq=False)
class PixelGeometry:
    """The calibration unrolled per pixel, so a frame's blobs need no homography algebra.

    Attributes:
        table_x: ndarray of shape (H, W), float32: x in W of the table point each pixel
            sees (through the homography H_WI).
        table_y: ndarray of shape (H, W), float32: its y.
        table_depth: ndarray of shape (H, W), float32: the table plane's depth per pixel.
        p_WC: (x, y) of the camera centre in W.
        camera_height: the camera's height above the table (m).
        pixel_size: one pixel's footprint on the table plane (m).
    """

    table_x: npt.NDArray[np.float32]
    table_y: npt.NDArray[np.float32]
    table_depth: npt.NDArray[np.float32]
    p_WC: tuple[float, float]
    camera_height: float
    pixel_size: float

    @classmethod
    def from_calibration(cls, calibration: Calibration) -> "PixelGeometry":
        """The unrolled calibration, computed once per calibration object (a frame-sized
        grid of homography points costs some 20 ms; a scene set-up builds a perceiver)."""
        cached = _PIXEL_GEOMETRY.get(calibration)
        if cached is None:
            cached = _PIXEL_GEOMETRY[calibration] = cls._compute(calibration)
        return cached

    @classmethod
    def _compute(cls, calibration: Calibration) -> "PixelGeometry":
        width, height = calibration.image_size
        u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
        p = calibration.table_point(np.column_stack([u.ravel(), v.ravel()]))
        maps = [
            p[:, 0].reshape(height, width).astype(np.float32),
            p[:, 1].reshape(height, width).astype(np.float32),
            calibration.table_depth_image(),
        ]
        # Shared by every perceiver of the calibration: read-only.
        for array in maps:
            array.setflags(write=False)
        return cls(
            table_x=maps[0],
            table_y=maps[1],
            table_depth=maps[2],
            p_WC=(float(calibration.p_WC[0]), float(calibration.p_WC[1])),
            camera_height=calibration.camera_height,
            pixel_size=calibration.pixel_size(),
        )

    def height_image(self, depth: npt.NDArray[np.float32]) -> npt.NDArray[np.float32]:
        """Height above the table (m) of what each pixel sees, from a depth image; NaN
        where the depth is not valid (not finite or not positive)."""
        h = self.camera_height * (1.0 - cv2.divide(depth, self.table_depth))
        h[~((depth > 0) & (depth < np.inf))] = np.nan
        return h

    def heights(self, depth: npt.NDArray[np.floating], flat: npt.NDArray[np.intp]) -> FloatArray:
        """Heights above the table (m) of the points seen at some pixels, given by their
        flat indices (row * width + column), from a depth image; NaN where the depth is
        not valid."""
        z = np.take(depth.reshape(-1), flat).astype(np.float64)
        h = self.camera_height * (1.0 - z / np.take(self.table_depth.reshape(-1), flat))
        h[~((z > 0) & (z < np.inf))] = np.nan
        return h

    def points(self, flat: npt.NDArray[np.intp], heights: npt.ArrayLike) -> FloatArray:
        """(x, y) in W (n, 2) of the points seen at some pixels (flat indices), at their
        heights above the table: the table point behind each, pulled towards the camera's
        nadir by (H - h) / H."""
        scale = 1.0 - np.asarray(heights, dtype=np.float64) / self.camera_height
        cx, cy = self.p_WC
        out = np.empty((len(flat), 2))
        out[:, 0] = cx + (np.take(self.table_x.reshape(-1), flat) - cx) * scale
        out[:, 1] = cy + (np.take(self.table_y.reshape(-1), flat) - cy) * scale
        return out


# PixelGeometry per live Calibration (calibrations compare by identity).
_PIXEL_GEOMETRY: "weakref.WeakKeyDictionary[Calibration, PixelGeometry]" = weakref.WeakKeyDictionary()


def footprint_mask(points: FloatArray, cell: float, spacing: float) -> tuple[npt.NDArray[np.uint8], FloatArray]:
    """Rasterise metric points on a grid: the footprint as a binary image.

    Each point stands for a pixel's patch of side `spacing`: the grid is filled at the
    points, the gaps between neighbouring points are closed, and the region is grown by
    half a patch so its outline lies on the pixels' outer edges, not their centres.

    Args:
        points: ndarray of shape (n, 2), (x, y) in W (m).
        cell: grid cell side (m).
        spacing: the points' spacing, one pixel's footprint (m).

    Returns:
        (mask, origin): the uint8 0/1 grid, rows along y and columns along x, and the
        (x, y) of cell (0, 0)'s centre.
    """
    gap = max(1, int(math.ceil(spacing / cell)))
    pad = gap + 2
    xs, ys = points[:, 0], points[:, 1]
    # Per column, not with min(axis=0): numpy's reduction across rows of an (n, 2) array
    # is several times slower.
    origin = np.array([math.floor(xs.min() / cell) - pad, math.floor(ys.min() / cell) - pad]) * cell
    columns = np.rint((xs - origin[0]) * (1.0 / cell)).astype(np.intp)
    rows = np.rint((ys - origin[1]) * (1.0 / cell)).astype(np.intp)
    mask = np.zeros((int(rows.max()) + pad + 1, int(columns.max()) + pad + 1), np.uint8)
    mask[rows, columns] = 1
    close = 2 * gap - 1
    mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, np.ones((close, close), np.uint8))
    # The outline is traced through the centres of the outermost cells, where the outermost
    # pixel centres fell: half a pixel inside the object's edge.
    grow = int(round(0.5 * spacing / cell))
    if grow > 0:
        mask = cv2.dilate(mask, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * grow + 1, 2 * grow + 1)))
    return mask, origin


@dataclasses.dataclass(frozen=True)
class ShapeFeatures:
    """Shape of a footprint on the table plane (metres, radians, world frame)."""

    width: float
    height: float
    corners: int
    area: float
    centroid: FloatArray
    axis_angle: float
    contour: FloatArray


def shape_features(
    mask: npt.NDArray[np.uint8], origin: FloatArray, cell: float, params: FeatureParams = FeatureParams()
) -> ShapeFeatures | None:
    """Ellipse, simplified polygon, centroid and major axis of a footprint grid.

    Args:
        mask: uint8 0/1 grid from `footprint_mask` (rows along y, columns along x).
        origin: (x, y) of cell (0, 0)'s centre (m).
        cell: grid cell side (m).
        params: the polygon simplification's tolerances.

    Returns:
        The features, or None when the footprint is too small to fit an ellipse.
    """
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    if not contours:
        return None
    contour = max(contours, key=cv2.contourArea)
    if len(contour) < 3:
        return None
    polygon = simplified_polygon(contour, params)
    # The region's moments from its outline (Green's theorem): a few hundred points
    # instead of every cell of the grid.
    moments = cv2.moments(contour)
    if abs(moments["m00"]) < 1.0:
        return None
    cx, cy = moments["m10"] / moments["m00"], moments["m01"] / moments["m00"]
    width, height, angle = ellipse_of_moments(moments)
    return ShapeFeatures(
        width=width * cell,
        height=height * cell,
        corners=int(len(polygon)),
        area=float(cv2.contourArea(polygon.astype(np.float32))) * cell * cell,
        centroid=origin + np.array([cx, cy]) * cell,
        axis_angle=angle,
        contour=origin + contour.reshape(-1, 2).astype(np.float64) * cell,
    )


def simplified_polygon(contour: npt.NDArray[np.int32], params: FeatureParams = FeatureParams()) -> npt.NDArray[np.int32]:
    """The simplified polygon (k, 1, 2) of a footprint's outline.

    A convex outline gets the polygon of fewest vertices around its convex hull whose
    added area stays within `params.polygon_area_tolerance` (cv2.approxPolyN): a box's
    footprint gives 4 corners in every pose, a disc 8. A non-convex one (objects that
    touch) is simplified with cv2.approxPolyDP.
    """
    hull = cv2.convexHull(contour)
    hull_area = cv2.contourArea(hull)
    if len(hull) >= 3 and hull_area > 0 and cv2.contourArea(contour) >= params.convex_solidity * hull_area:
        polygon = cv2.approxPolyN(hull, 3, epsilon_percentage=params.polygon_area_tolerance, ensure_convex=True)
        return polygon.reshape(-1, 1, 2)
    return cv2.approxPolyDP(contour, params.polygon_epsilon * cv2.arcLength(contour, True), True)


def ellipse_of_moments(moments: dict[str, float]) -> tuple[float, float, float]:
    """The best-fitting ellipse of a region from its moments (cv2.moments).

    It is the ellipse with the region's second moments: a filled ellipse of axis 2a has
    variance a^2 / 4 along it, so each axis is 4 sqrt(lambda) for the eigenvalues lambda
    of the region's covariance. (cv2.fitEllipse on the contour stretches thin shapes: it
    gives a marker 1.45 times its length, varying by a centimetre with its pose.)

    Returns:
        (minor axis, major axis, angle of the major axis from the x axis in (-pi/2, pi/2]),
        in the units of the moments' coordinates.
    """
    m00 = moments["m00"]
    mu20, mu02, mu11 = moments["mu20"] / m00, moments["mu02"] / m00, moments["mu11"] / m00
    spread = math.hypot(0.5 * (mu20 - mu02), mu11)
    lambda_major = 0.5 * (mu20 + mu02) + spread
    lambda_minor = max(0.5 * (mu20 + mu02) - spread, 0.0)
    angle = 0.5 * math.atan2(2.0 * mu11, mu20 - mu02)
    if angle <= -math.pi / 2:
        angle += math.pi
    return 4.0 * math.sqrt(lambda_minor), 4.0 * math.sqrt(lambda_major), float(angle)


def polygon_shape(polygon: npt.ArrayLike) -> ShapeFeatures:
    """The shape features of an exact footprint polygon (k, 2) in metres (on the table
    plane, world frame): what perfect perception would report, the ground truth of the
    accuracy figures. Its corners are the polygon's vertices."""
    P = np.asarray(polygon, dtype=np.float64).reshape(-1, 2)
    centre = P.mean(axis=0)
    # Moments about the vertices' mean, in millimetres: float32 keeps its precision there.
    local = ((P - centre) * 1000.0).astype(np.float32).reshape(-1, 1, 2)
    moments = cv2.moments(local)
    width, height, angle = ellipse_of_moments(moments)
    return ShapeFeatures(
        width=width / 1000.0,
        height=height / 1000.0,
        corners=len(P),
        area=abs(moments["m00"]) / 1e6,
        centroid=centre + np.array([moments["m10"], moments["m01"]]) / moments["m00"] / 1000.0,
        axis_angle=angle,
        contour=P,
    )


def hue_histogram(hsv_roi: npt.NDArray[np.uint8], mask: npt.NDArray[np.bool_], bins: int, *, saturation_min: int = 60, value_min: int = 40) -> FloatArray:
    """Normalised k-bin hue histogram of the masked pixels of an HSV image (hue 0-180).

    Pixels that are too grey or too dark have no meaningful hue and are left out; when
    nearly all are (a grey object) every masked pixel counts, so the histogram still sums
    to 1.

    Args:
        hsv_roi: ndarray of shape (h, w, 3), uint8, in OpenCV's HSV.
        mask: ndarray of shape (h, w), bool: the blob.
        bins: k.
        saturation_min: least saturation of a hued pixel (0-255).
        value_min: least value of a hued pixel (0-255).
    """
    blob = mask.astype(np.uint8)
    hued = cv2.inRange(hsv_roi, np.array([0, saturation_min, value_min], np.uint8), np.array([180, 255, 255], np.uint8))
    hued &= blob * 255
    count = cv2.countNonZero(hued)
    if count < 0.1 * cv2.countNonZero(blob):
        hued = blob * 255
        count = cv2.countNonZero(hued)
    if count == 0:
        return np.full(bins, 1.0 / bins)
    hist = cv2.calcHist([hsv_roi], [0], hued, [bins], [0, 180]).reshape(-1).astype(np.float64)
    return hist / hist.sum()


def blob_features(
    blob: Blob,
    *,
    geometry: PixelGeometry,
    hsv: npt.NDArray[np.uint8],
    hue_bins: int,
    depth: npt.NDArray[np.float32] | None,
    support_height: float,
    shelf_pose: tuple[float, float, float] | None,
    params: FeatureParams = FeatureParams(),
) -> BlobFeatures | None:
    """The base percepts and grasp information of one blob.

    Args:
        blob: the region.
        geometry: the calibration per pixel.
        hsv: ndarray of shape (H, W, 3), uint8, the frame in OpenCV's HSV.
        hue_bins: k, the hue histogram's bin count.
        depth: ndarray of shape (H, W), the depth image (m), or None without depth.
        support_height: height of the surface under the blob (table 0, shelf top), used
            for pixels without a valid depth.
        shelf_pose: (x, y, yaw) of the shelf in W, or None when it was not found.
        params: how to compute.

    Returns:
        The features, or None when the blob has too few usable pixels.
    """
    rows, cols = np.nonzero(blob.mask)
    centroid_px = (float(cols.mean()) + blob.x0, float(rows.mean()) + blob.y0)
    flat = (rows + blob.y0) * geometry.table_x.shape[1] + (cols + blob.x0)
    top_height = None
    if depth is None:
        heights: FloatArray | float = support_height
    else:
        heights = geometry.heights(depth, flat)
        known = np.isfinite(heights)
        if known.any():
            finite = heights[known]
            k = min(len(finite) - 1, int(params.top_percentile / 100.0 * (len(finite) - 1) + 0.5))
            top_height = float(np.partition(finite, k)[k])
        heights[~known] = support_height
    points = geometry.points(flat, heights)
    mean_height = float(np.mean(heights))
    spacing = geometry.pixel_size * (1.0 - mean_height / geometry.camera_height)
    mask, origin = footprint_mask(points, params.cell_m, spacing)
    shape = shape_features(mask, origin, params.cell_m, params)
    if shape is None:
        return None
    x0, y0, w, h = blob.bbox
    hue = hue_histogram(
        hsv[y0 : y0 + h, x0 : x0 + w],
        blob.mask,
        hue_bins,
        saturation_min=params.saturation_min,
        value_min=params.value_min,
    )
    shelf_location = None
    if shelf_pose is not None:
        sx, sy, yaw = shelf_pose
        dx, dy = shape.centroid[0] - sx, shape.centroid[1] - sy
        c, s = math.cos(yaw), math.sin(yaw)
        shelf_location = np.array([c * dx + s * dy, -s * dx + c * dy])
    return BlobFeatures(
        width=shape.width,
        height=shape.height,
        corners=shape.corners,
        area=shape.area,
        hue=hue,
        location=shape.centroid,
        shelf_location=shelf_location,
        centroid_px=centroid_px,
        axis_angle=shape.axis_angle,
        top_height=top_height,
        support_height=support_height,
    )


@dataclasses.dataclass(frozen=True)
class MarkerPose:
    """The shelf marker located on the table plane.

    Attributes:
        p_WM: ndarray of shape (2,), the marker's centre (x, y) in W (m).
        axis_angle: its long axis' angle in W, in (-pi/2, pi/2] (rad).
        length: its extent along the long axis (m).
        width: its extent across (m).
        area: its area (m^2).
    """

    p_WM: FloatArray
    axis_angle: float
    length: float
    width: float
    area: float


def marker_pose(
    marker: MarkerPixels,
    geometry: PixelGeometry,
    *,
    top_height: float,
    depth: npt.NDArray[np.floating] | None,
) -> MarkerPose:
    """Locate the marker strip on the table plane from its pixels.

    Args:
        marker: its pixels.
        geometry: the calibration per pixel.
        top_height: the shelf top's height above the table (m), for pixels without depth.
        depth: the frame's depth image, or None to place every pixel at `top_height`.
    """
    flat = marker.rows * geometry.table_x.shape[1] + marker.cols
    h = np.full(marker.area_px, top_height)
    if depth is not None:
        measured = geometry.heights(depth, flat)
        h = np.where(np.isfinite(measured), measured, top_height)
    points = geometry.points(flat, h)
    centre = points.mean(axis=0)
    cov = np.cov((points - centre).T)
    eigenvalues, eigenvectors = np.linalg.eigh(cov)
    major = eigenvectors[:, 1]
    angle = math.atan2(major[1], major[0])
    if angle > math.pi / 2:
        angle -= math.pi
    elif angle <= -math.pi / 2:
        angle += math.pi
    # A strip of length L sampled by pixel centres has variance (L^2 - pixel^2) / 12
    # along it: within a fraction of a pixel of L^2 / 12.
    pixel = geometry.pixel_size * (1.0 - float(np.mean(h)) / geometry.camera_height)
    length = math.sqrt(12.0 * max(eigenvalues[1], 0.0))
    width = math.sqrt(12.0 * max(eigenvalues[0], 0.0))
    return MarkerPose(p_WM=centre, axis_angle=angle, length=length, width=width, area=marker.area_px * pixel * pixel)
