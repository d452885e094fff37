"""Features of one blob: the seven base percepts, in metric units on the table plane.

A blob's pixels are placed on the table plane in metres: each pixel goes through the
calibration's homography to the table point behind it, then is pulled towards the
camera's nadir by its height above the table (from depth, or the surface it rests on:
table or shelf top). The top face and the visible walls of an object land on its
footprint, so the footprint is rasterised orthographically on a metric grid and the
shape features are computed there, free of perspective:

- `width`, `height`: minor and major axis of the best-fitting ellipse (the ellipse with
  the footprint's second moments);
- `corners`, `area`: vertex count and area of the simplified polygon (cv2.approxPolyDP);
- `hue`: normalised k-bin hue histogram over the blob's image pixels (saturated ones);
- `location`: the footprint's centroid (x, y) in the robot frame;
- `shelf_location`: that centroid in the shelf's frame.

Execution also needs the pixel centroid, the major axis' angle and the top height.

numpy and OpenCV only.
"""

import dataclasses
import math

import cv2
import numpy as np
import numpy.typing as npt

from perception.calibration import Calibration, world_to_shelf
from perception.segmentation import Blob, MarkerPixels

FloatArray = npt.NDArray[np.float64]


@dataclasses.dataclass(frozen=True)
class FeatureParams:
    """How the metric features are computed.

    Attributes:
        cell_m: side of a cell of the metric footprint grid (m); well under a pixel.
        polygon_epsilon: tolerance of the polygon simplification, as a fraction of the
            footprint contour's perimeter.
        saturation_min: pixels less saturated than this are left out of the hue
            histogram, their hue being noise (0-255).
        value_min: ... and pixels darker than this (0-255).
        top_percentile: the top height is this percentile of the blob's pixel heights.
    """

    cell_m: float = 0.0005
    polygon_epsilon: float = 0.02
    saturation_min: int = 60
    value_min: int = 40
    top_percentile: float = 95.0

    def __post_init__(self) -> None:
        if not 0 < self.cell_m < 0.05:
            raise ValueError(f"cell_m={self.cell_m!r} must lie in (0, 0.05) m")
        if not 0 < self.polygon_epsilon < 0.5:
            raise ValueError(f"polygon_epsilon={self.polygon_epsilon!r} must lie in (0, 0.5)")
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


def pixel_heights(
    calibration: Calibration,
    rows: npt.NDArray[np.intp],
    cols: npt.NDArray[np.intp],
    depth: npt.NDArray[np.floating],
    table_depth: npt.NDArray[np.float32],
) -> FloatArray:
    """Heights above the table (m) of the points seen at the given pixels, from depth;
    NaN where the depth is not valid (not finite or not positive)."""
    z = depth[rows, cols].astype(np.float64)
    h = calibration.camera_height * (1.0 - z / table_depth[rows, cols])
    h[~(np.isfinite(z) & (z > 0))] = np.nan
    return h


def metric_points(
    calibration: Calibration,
    rows: npt.NDArray[np.intp],
    cols: npt.NDArray[np.intp],
    heights: FloatArray,
) -> FloatArray:
    """(x, y) in W of the points seen at the given pixels, at the given heights; (n, 2)."""
    uv = np.column_stack([cols, rows]).astype(np.float64)
    return calibration.correct_for_height(calibration.table_point(uv), heights)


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
    origin = np.floor(points.min(axis=0) / cell) * cell - pad * cell
    index = np.rint((points - origin) / cell).astype(np.intp)
    shape = (int(index[:, 1].max()) + pad + 1, int(index[:, 0].max()) + pad + 1)
    mask = np.zeros(shape, np.uint8)
    mask[index[:, 1], index[:, 0]] = 1
    close = 2 * gap - 1
    mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, np.ones((close, close), np.uint8))
    # A filled cell already reaches half a cell beyond its point.
    grow = int(round(0.5 * spacing / cell - 0.5))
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


def shape_features(mask: npt.NDArray[np.uint8], origin: FloatArray, cell: float, epsilon: float) -> ShapeFeatures | None:
    """Ellipse, simplified polygon, centroid and major axis of a footprint grid.

    Args:
        mask: uint8 0/1 grid from `footprint_mask` (rows along y, columns along x).
        origin: (x, y) of cell (0, 0)'s centre (m).
        cell: grid cell side (m).
        epsilon: polygon simplification tolerance as a fraction of the perimeter.

    Returns:
        The features, or None when the footprint is too small to fit an ellipse.
    """
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return None
    contour = max(contours, key=cv2.contourArea)
    if len(contour) < 3:
        return None
    polygon = cv2.approxPolyDP(contour, epsilon * cv2.arcLength(contour, True), True)
    moments = cv2.moments(mask, binaryImage=True)
    if moments["m00"] <= 0:
        return None
    cx, cy = moments["m10"] / moments["m00"], moments["m01"] / moments["m00"]
    # The best-fitting ellipse is the one with the region's second moments: a filled
    # ellipse of axis 2a has variance a^2 / 4 along it, so each axis is 4 sqrt(lambda).
    # (cv2.fitEllipse on the contour stretches thin shapes: 1.45x the length of a marker,
    # varying by a centimetre with its pose.)
    mu20, mu02, mu11 = (moments[k] / moments["m00"] for k in ("mu20", "mu02", "mu11"))
    spread = math.hypot(0.5 * (mu20 - mu02), mu11)
    lambda_major = 0.5 * (mu20 + mu02) + spread
    lambda_minor = max(0.5 * (mu20 + mu02) - spread, 0.0)
    # The grid's columns are x and its rows y of W, so the angle is in the world frame.
    angle = 0.5 * math.atan2(2.0 * mu11, mu20 - mu02)
    if angle <= -math.pi / 2:
        angle += math.pi
    return ShapeFeatures(
        width=4.0 * math.sqrt(lambda_minor) * cell,
        height=4.0 * math.sqrt(lambda_major) * cell,
        corners=int(len(polygon)),
        area=float(cv2.contourArea(polygon)) * cell * cell,
        centroid=origin + np.array([cx, cy]) * cell,
        axis_angle=float(angle),
        contour=origin + contour.reshape(-1, 2).astype(np.float64) * cell,
    )


def hue_histogram(hsv_pixels: npt.NDArray[np.uint8], bins: int, *, saturation_min: int = 60, value_min: int = 40) -> FloatArray:
    """Normalised hue histogram of pixels (n, 3) in OpenCV HSV (hue 0-180), k bins.

    Pixels that are too grey or too dark have no meaningful hue and are left out; when
    nearly all are (a grey object) every pixel counts, so the histogram still sums to 1.
    """
    if len(hsv_pixels) == 0:
        return np.full(bins, 1.0 / bins)
    hued = (hsv_pixels[:, 1] >= saturation_min) & (hsv_pixels[:, 2] >= value_min)
    hues = hsv_pixels[hued, 0] if np.count_nonzero(hued) >= 0.1 * len(hsv_pixels) else hsv_pixels[:, 0]
    index = np.minimum(hues.astype(np.intp) * bins // 180, bins - 1)
    hist = np.bincount(index, minlength=bins).astype(np.float64)
    return hist / hist.sum()


def blob_features(
    blob: Blob,
    *,
    calibration: Calibration,
    hsv: npt.NDArray[np.uint8],
    hue_bins: int,
    heights: FloatArray | None,
    support_height: float,
    depth_valid: npt.NDArray[np.bool_] | None,
    shelf_pose: tuple[float, float, float] | None,
    params: FeatureParams = FeatureParams(),
) -> BlobFeatures | None:
    """The base percepts and grasp information of one blob.

    Args:
        blob: the region.
        calibration: the camera's calibration.
        hsv: ndarray of shape (H, W, 3), uint8, the frame in OpenCV's HSV.
        hue_bins: k, the hue histogram's bin count.
        heights: ndarray of shape (n,), the heights above the table of the blob's pixels
            (in `blob.pixels()` order) from depth, NaN where unknown; None without depth.
        support_height: height of the surface under the blob (table 0, shelf top), used
            for pixels without a height.
        depth_valid: ndarray of shape (n,), bool: pixels whose depth shows the object
            (nearer than the background) and may shape its footprint; None to use all.
        shelf_pose: (x, y, yaw) of the shelf in W, or None when it was not found.
        params: how to compute.

    Returns:
        The features, or None when the blob has too few usable pixels.
    """
    rows, cols = blob.pixels()
    if heights is None:
        point_heights = np.full(len(rows), support_height)
        top_height = None
    else:
        point_heights = np.where(np.isfinite(heights), heights, support_height)
        finite = heights[np.isfinite(heights)]
        top_height = float(np.percentile(finite, params.top_percentile)) if finite.size else None
    use = np.ones(len(rows), bool) if depth_valid is None else depth_valid
    # Too few pixels with object depth (a depth/colour mismatch): the colour decides.
    if np.count_nonzero(use) < 0.5 * len(rows):
        use = np.ones(len(rows), bool)
    points = metric_points(calibration, rows[use], cols[use], point_heights[use])
    spacing = calibration.pixel_size(float(np.median(point_heights[use])))
    mask, origin = footprint_mask(points, params.cell_m, spacing)
    shape = shape_features(mask, origin, params.cell_m, params.polygon_epsilon)
    if shape is None:
        return None
    hue = hue_histogram(hsv[rows, cols], hue_bins, saturation_min=params.saturation_min, value_min=params.value_min)
    return BlobFeatures(
        width=shape.width,
        height=shape.height,
        corners=shape.corners,
        area=shape.area,
        hue=hue,
        location=shape.centroid,
        shelf_location=None if shelf_pose is None else world_to_shelf(shelf_pose, shape.centroid),
        centroid_px=(float(cols.mean()), float(rows.mean())),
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
    calibration: Calibration,
    *,
    heights: FloatArray | None,
) -> MarkerPose:
    """Locate the marker strip on the table plane from its pixels.

    Args:
        marker: its pixels.
        calibration: the camera's calibration (its shelf spec gives the top's height).
        heights: ndarray of shape (n,), heights of its pixels from depth (NaN where
            unknown), or None to use the shelf spec's top height.
    """
    top = calibration.shelf.top_height if calibration.shelf is not None else 0.0
    h = np.full(marker.area_px, top) if heights is None else np.where(np.isfinite(heights), heights, top)
    points = metric_points(calibration, marker.rows, marker.cols, h)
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
    pixel = calibration.pixel_size(float(np.median(h)))
    length = math.sqrt(12.0 * max(eigenvalues[1], 0.0))
    width = math.sqrt(12.0 * max(eigenvalues[0], 0.0))
    return MarkerPose(p_WM=centre, axis_angle=angle, length=length, width=width, area=marker.area_px * pixel * pixel)
