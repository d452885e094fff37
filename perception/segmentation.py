"""Segmentation of an object mask into blobs, and the shelf marker.

The object mask comes from depth (`perception.fixtures`: what rises above the table or
the shelf top), or without depth from colour. Morphology removes specks, holes are
filled, and every connected component becomes a blob.

Objects that touch form one component. Such a blob is split where the evidence allows:
by colour (two hue modes: objects of different colours) and by shape (two deep
convexity defects facing each other: the neck where two convex objects meet). A blob
that still looks like several objects is returned flagged as merged, with the reason;
it is never silently averaged into one object.

numpy and OpenCV only.
"""

import dataclasses

import cv2
import numpy as np
import numpy.typing as npt

UInt8Image = npt.NDArray[np.uint8]


@dataclasses.dataclass(frozen=True)
class SegmentationParams:
    """Thresholds of blob clean-up and splitting, and the marker's colour.

    Attributes:
        colour_threshold: without depth, a pixel over the table is an object where some
            RGB channel differs from the empty table's by more than this (0-255).
        open_px: side of the square opening that removes specks (px, odd; 1 = none).
        min_area_px: components (and split parts) smaller than this are dropped (px).
        saturation_min: pixels less saturated than this carry no hue (0-255).
        value_min: pixels darker than this carry no hue (0-255).
        hue_mode_min_fraction: a hue mode must hold this fraction of a blob's hued pixels
            to count as a second object's colour.
        hue_mode_separation: two hue peaks closer than this (OpenCV hue units, 0-180) are
            one colour.
        defect_min_px: convexity defects at least this deep (px) mark where two objects
            meet; a single object's silhouette is convex up to pixel steps.
        max_splits: how many times one component may be cut.
        marker_hue: (lo, hi) OpenCV hue range of the shelf's marker (0-180).
        marker_saturation_min: the marker is strongly saturated (0-255).
        marker_value_min: ... and bright (0-255).
    """

    colour_threshold: int = 30
    open_px: int = 3
    min_area_px: int = 60
    saturation_min: int = 60
    value_min: int = 40
    hue_mode_min_fraction: float = 0.12
    hue_mode_separation: float = 6.0
    defect_min_px: float = 4.0
    max_splits: int = 4
    marker_hue: tuple[int, int] = (152, 173)
    marker_saturation_min: int = 120
    marker_value_min: int = 90

    def __post_init__(self) -> None:
        if not 0 <= self.colour_threshold <= 255:
            raise ValueError(f"colour_threshold={self.colour_threshold!r} must lie in [0, 255]")
        if self.open_px < 1 or self.open_px % 2 == 0:
            raise ValueError(f"open_px={self.open_px!r} must be an odd number >= 1")
        if self.min_area_px < 1:
            raise ValueError(f"min_area_px={self.min_area_px!r} must be >= 1")
        lo, hi = self.marker_hue
        if not 0 <= lo < hi <= 180:
            raise ValueError(f"marker_hue={self.marker_hue!r} must be (lo, hi) with 0 <= lo < hi <= 180")


@dataclasses.dataclass(frozen=True, eq=False)
class Blob:
    """One segmented region of the image, meant to be one object.

    Attributes:
        x0: column of the region's bounding box in the image (px).
        y0: row of the region's bounding box (px).
        mask: ndarray of shape (h, w), bool: the region within its bounding box.
        merged: the region looks like several touching objects that could not be split.
        reason: why it is flagged merged, for people ("" when not merged).
        split: the region was cut out of a larger component.
        notches: how many deep concave notches its outline has (0 for a convex object;
            one alone is also what an object partly hidden behind another looks like).
    """

    x0: int
    y0: int
    mask: npt.NDArray[np.bool_]
    merged: bool = False
    reason: str = ""
    split: bool = False
    notches: int = 0

    @property
    def area_px(self) -> int:
        return int(np.count_nonzero(self.mask))

    @property
    def bbox(self) -> tuple[int, int, int, int]:
        """(x0, y0, width, height) in the image (px)."""
        return (self.x0, self.y0, self.mask.shape[1], self.mask.shape[0])

    def pixels(self) -> tuple[npt.NDArray[np.intp], npt.NDArray[np.intp]]:
        """(rows, columns) of the region's pixels in the full image."""
        rows, cols = np.nonzero(self.mask)
        return rows + self.y0, cols + self.x0

    def touches_border(self, image_size: tuple[int, int]) -> bool:
        """Whether the region reaches the image border (the object may extend beyond)."""
        width, height = image_size
        x0, y0, w, h = self.bbox
        return x0 <= 0 or y0 <= 0 or x0 + w >= width or y0 + h >= height


def colour_foreground(
    rgb: UInt8Image, reference_rgb: UInt8Image, *, params: SegmentationParams = SegmentationParams()
) -> npt.NDArray[np.bool_]:
    """Pixels where some colour channel differs from a reference frame's (the empty
    table's) by more than the colour threshold."""
    # Each channel thresholded, then "any channel" as a non-zero grey level (every channel
    # has a positive weight in the grey conversion): a tenth of the time of numpy's max
    # over the channel axis, which would take a large share of the frame's budget.
    _, over = cv2.threshold(cv2.absdiff(rgb, reference_rgb), params.colour_threshold, 255, cv2.THRESH_BINARY)
    return cv2.cvtColor(over, cv2.COLOR_RGB2GRAY) > 0


def segment(
    foreground: npt.NDArray[np.bool_],
    hsv: UInt8Image,
    *,
    params: SegmentationParams = SegmentationParams(),
) -> list[Blob]:
    """Blobs of a foreground mask: cleaned, hole-filled, touching objects split.

    Args:
        foreground: ndarray of shape (H, W), bool: the object mask
            (`perception.fixtures.Fixtures.object_mask`).
        hsv: ndarray of shape (H, W, 3), uint8, the frame in OpenCV's HSV (hue 0-180).
        params: thresholds.

    Returns:
        The blobs, in raster order of their bounding boxes.
    """
    mask = foreground.astype(np.uint8)
    if params.open_px > 1:
        kernel = np.ones((params.open_px, params.open_px), np.uint8)
        mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, kernel)
    # Outer contours give the components with their holes filled (specular spots, a
    # label on a box); on a whole frame this is far cheaper than labelling components.
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    blobs: list[Blob] = []
    for contour in contours:
        x0, y0, w, h = cv2.boundingRect(contour)
        if w * h < params.min_area_px:
            continue
        filled = np.zeros((h, w), np.uint8)
        cv2.drawContours(filled, [contour], -1, 1, thickness=cv2.FILLED, offset=(-x0, -y0))
        component = filled.astype(bool)
        if np.count_nonzero(component) < params.min_area_px:
            continue
        hsv_roi = hsv[y0 : y0 + h, x0 : x0 + w]
        local = contour - np.array([x0, y0], dtype=contour.dtype)
        for part, merged, reason, was_split, notches in _split(component, hsv_roi, params, local):
            flags = {"merged": merged, "reason": reason, "split": was_split, "notches": notches}
            # The component's own box is already tight; a part cut from it is cropped.
            blobs.append(Blob(x0, y0, part, **flags) if part is component else _crop(part, x0, y0, **flags))
    blobs.sort(key=lambda b: (b.y0, b.x0))
    return blobs


def _split(
    component: npt.NDArray[np.bool_],
    hsv_roi: UInt8Image,
    params: SegmentationParams,
    contour: npt.NDArray[np.int32] | None = None,
) -> list[tuple[npt.NDArray[np.bool_], bool, str, bool, int]]:
    """Parts of one component: (mask, merged, reason, was split, notches) for each.

    `contour` is the component's outline (in its box), when already known."""
    colour_parts = _split_by_hue(component, hsv_roi, params)
    was_split = len(colour_parts) > 1
    out = []
    for part in colour_parts:
        outline = contour if part is component else None
        for piece, merged, reason, notches in _split_by_shape(part, params, params.max_splits, outline):
            out.append((piece, merged, reason, was_split or piece is not part, notches))
    return out


def _hue_peaks(hist180: npt.NDArray[np.float64], params: SegmentationParams) -> list[float]:
    """Distinct hue modes (OpenCV units) of a 180-bin hue histogram, strongest first."""
    bins = 90
    hist = hist180.reshape(bins, 2).sum(axis=1)
    # Circular smoothing: a colour's pixels spread over neighbouring bins with shading.
    smooth = (np.roll(hist, 1) + 2 * hist + np.roll(hist, -1)) / 4.0
    total = smooth.sum()
    is_peak = (smooth >= np.roll(smooth, 1)) & (smooth > np.roll(smooth, -1))
    candidates = [i for i in np.flatnonzero(is_peak) if smooth[i] >= params.hue_mode_min_fraction * total / 3.0]
    candidates.sort(key=lambda i: -smooth[i])
    separation_bins = params.hue_mode_separation / 2.0
    peaks: list[int] = []
    for i in candidates:
        if all(_circular_distance(i, j, bins) >= separation_bins and _has_valley(smooth, i, j) for j in peaks):
            peaks.append(i)
    # A peak is a colour only if the pixels near it make up a real share of the blob.
    mass = []
    for i in peaks:
        near = [(i + k) % bins for k in range(-2, 3)]
        mass.append(hist[near].sum() / max(hist.sum(), 1.0))
    return [2.0 * i + 1.0 for i, m in zip(peaks, mass) if m >= params.hue_mode_min_fraction]


def _has_valley(smooth: npt.NDArray[np.float64], i: int, j: int) -> bool:
    """Whether the histogram dips between peaks i and j (on the shorter arc) below half
    the smaller peak: two colours, not one broad one."""
    bins = len(smooth)
    forward = (j - i) % bins
    step, length = (1, forward) if forward <= bins - forward else (-1, bins - forward)
    between = [smooth[(i + step * k) % bins] for k in range(1, length)]
    return bool(between) and min(between) < 0.5 * min(smooth[i], smooth[j])


def _circular_distance(a: float, b: float, period: float) -> float:
    d = abs(a - b) % period
    return min(d, period - d)


def _split_by_hue(
    component: npt.NDArray[np.bool_], hsv_roi: UInt8Image, params: SegmentationParams
) -> list[npt.NDArray[np.bool_]]:
    """The component cut into one part per distinct colour (itself when one colour)."""
    hued_u8 = cv2.inRange(
        hsv_roi,
        np.array([0, params.saturation_min, params.value_min], np.uint8),
        np.array([180, 255, 255], np.uint8),
    )
    hued_u8 &= component.astype(np.uint8) * 255
    count = cv2.countNonZero(hued_u8)
    if count < 2 * params.min_area_px:
        return [component]
    hist = cv2.calcHist([hsv_roi], [0], hued_u8, [180], [0, 180]).reshape(-1).astype(np.float64)
    # Nearly every blob is one colour: most of its hues within a few units of the mode.
    mode = int(np.argmax(hist))
    if hist[(mode + np.arange(-5, 6)) % 180].sum() >= (1.0 - params.hue_mode_min_fraction) * count:
        return [component]
    peaks = _hue_peaks(hist, params)
    if len(peaks) < 2:
        return [component]
    hued = hued_u8 > 0
    # Hued pixels go to the nearest colour; pixels without hue (dark edges, highlights)
    # to the part of the nearest hued pixel.
    hue = hsv_roi[:, :, 0].astype(np.float64)
    distance = np.stack([np.minimum(np.abs(hue - p), 180.0 - np.abs(hue - p)) for p in peaks])
    nearest = np.argmin(distance, axis=0)
    seeds = [hued & (nearest == k) for k in range(len(peaks))]
    reach = np.stack([cv2.distanceTransform((~s).astype(np.uint8), cv2.DIST_L2, 3) for s in seeds])
    owner = np.argmin(reach, axis=0)
    parts = []
    kernel = np.ones((3, 3), np.uint8)
    for k in range(len(peaks)):
        part = cv2.morphologyEx((component & (owner == k)).astype(np.uint8), cv2.MORPH_OPEN, kernel)
        count, labels, stats, _ = cv2.connectedComponentsWithStats(part, connectivity=8)
        for label in range(1, count):
            if stats[label, cv2.CC_STAT_AREA] >= params.min_area_px:
                parts.append(_fill_holes(labels == label))
    return parts if len(parts) > 1 else [component]


def _split_by_shape(
    mask: npt.NDArray[np.bool_],
    params: SegmentationParams,
    budget: int,
    contour: npt.NDArray[np.int32] | None = None,
) -> list[tuple[npt.NDArray[np.bool_], bool, str, int]]:
    """Cut a one-colour region at necks between convex objects: (mask, merged, reason,
    notches) for each part. `contour` is the region's outline, when already known."""
    if contour is None:
        contour = _largest_contour(mask)
    if contour is None or len(contour) < 5:
        return [(mask, False, "", 0)]
    hull = cv2.convexHull(contour, returnPoints=False)
    try:
        defects = cv2.convexityDefects(contour, hull)
    except cv2.error:
        # Self-touching contours (one-pixel bridges) have no defects OpenCV can compute.
        defects = None
    if defects is None:
        return [(mask, False, "", 0)]
    defects = defects.reshape(-1, 4)
    depths = defects[:, 3] / 256.0
    deep = np.flatnonzero(depths >= params.defect_min_px)
    if len(deep) == 0:
        return [(mask, False, "", 0)]
    points = contour.reshape(-1, 2)
    reason = f"{len(deep)} concave notch(es) up to {depths.max():.0f} px deep"
    if len(deep) < 2 or budget <= 0:
        return [(mask, True, reason + " that do not pair into a cut", len(deep))]
    # The cut joins the two notches nearest each other: the neck between two objects.
    best = None
    for a in range(len(deep)):
        for b in range(a + 1, len(deep)):
            pa, pb = points[defects[deep[a], 2]], points[defects[deep[b], 2]]
            length = float(np.hypot(*(pa - pb)))
            if best is None or length < best[0]:
                best = (length, pa, pb)
    _, pa, pb = best
    cut = mask.astype(np.uint8)
    cv2.line(cut, (int(pa[0]), int(pa[1])), (int(pb[0]), int(pb[1])), 0, thickness=2)
    count, labels, stats, _ = cv2.connectedComponentsWithStats(cut, connectivity=4)
    big = [label for label in range(1, count) if stats[label, cv2.CC_STAT_AREA] >= params.min_area_px]
    if len(big) < 2:
        return [(mask, True, reason + "; cutting between them left one part", len(deep))]
    # Pixels the cut removed go back to the nearer part, so no object loses an edge.
    reach = np.stack([cv2.distanceTransform((labels != label).astype(np.uint8), cv2.DIST_L2, 3) for label in big])
    owner = np.argmin(reach, axis=0)
    out = []
    for k in range(len(big)):
        piece = mask & (owner == k)
        out.extend(_split_by_shape(piece, params, budget - 1))
    return out


def _largest_contour(mask: npt.NDArray[np.bool_]) -> npt.NDArray[np.int32] | None:
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return None
    return max(contours, key=cv2.contourArea)


def _fill_holes(mask: npt.NDArray[np.bool_]) -> npt.NDArray[np.bool_]:
    """The region with its interior holes filled (specular spots, labels on a box)."""
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    filled = np.zeros(mask.shape, np.uint8)
    cv2.drawContours(filled, contours, -1, 1, thickness=cv2.FILLED)
    return filled.astype(bool) | mask


def _crop(mask: npt.NDArray[np.bool_], x0: int, y0: int, **flags: object) -> Blob:
    rows = np.flatnonzero(mask.any(axis=1))
    cols = np.flatnonzero(mask.any(axis=0))
    r0, r1, c0, c1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
    return Blob(x0=x0 + int(c0), y0=y0 + int(r0), mask=mask[r0:r1, c0:c1].copy(), **flags)


@dataclasses.dataclass(frozen=True, eq=False)
class MarkerPixels:
    """The shelf marker's pixels in one image.

    Attributes:
        rows: ndarray of shape (n,), the pixels' rows.
        cols: ndarray of shape (n,), the pixels' columns.
        touches_border: the marker reaches the image border (it may be cut off).
    """

    rows: npt.NDArray[np.intp]
    cols: npt.NDArray[np.intp]
    touches_border: bool

    @property
    def area_px(self) -> int:
        return int(len(self.rows))


def find_marker(
    hsv: UInt8Image,
    *,
    roi: tuple[int, int, int, int] | None = None,
    params: SegmentationParams = SegmentationParams(),
) -> MarkerPixels | None:
    """The shelf marker: the largest strongly saturated region in the marker's hue range.

    Args:
        hsv: ndarray of shape (H, W, 3), uint8, the frame in OpenCV's HSV.
        roi: (x0, y0, width, height) to search in, or None for the whole image.
        params: the marker's colour range.

    Returns:
        The marker's pixels, or None when no region of at least `min_area_px` is found.
    """
    height, width = hsv.shape[:2]
    x0, y0, w, h = (0, 0, width, height) if roi is None else _clip_roi(roi, width, height)
    if w <= 0 or h <= 0:
        return None
    lo, hi = params.marker_hue
    window = hsv[y0 : y0 + h, x0 : x0 + w]
    mask = cv2.inRange(
        window,
        np.array([lo, params.marker_saturation_min, params.marker_value_min], np.uint8),
        np.array([hi, 255, 255], np.uint8),
    )
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    if not contours:
        return None
    contour = max(contours, key=cv2.contourArea)
    bx, by, bw, bh = cv2.boundingRect(contour)
    region = np.zeros((bh, bw), np.uint8)
    cv2.drawContours(region, [contour], -1, 1, thickness=cv2.FILLED, offset=(-bx, -by))
    rows, cols = np.nonzero(region & (mask[by : by + bh, bx : bx + bw] > 0))
    if len(rows) < params.min_area_px:
        return None
    touches = x0 + bx <= 0 or y0 + by <= 0 or x0 + bx + bw >= width or y0 + by + bh >= height
    return MarkerPixels(rows=rows + y0 + by, cols=cols + x0 + bx, touches_border=touches)


def _clip_roi(roi: tuple[int, int, int, int], width: int, height: int) -> tuple[int, int, int, int]:
    x0, y0, w, h = roi
    x1, y1 = min(width, x0 + w), min(height, y0 + h)
    x0, y0 = max(0, x0), max(0, y0)
    return x0, y0, x1 - x0, y1 - y0
