"""The overhead-camera pipeline: images in, a world state of base percepts out.

    perceiver = Perceiver(calibration)
    state = perceiver.perceive(rgb, depth, time=t, concepts=library)

The pipeline works from what a camera gives (docs/design.md §3 and docs/perception.md): the scene's
colour and depth frames, and a calibration taken once for the session (the homography,
the table plane, the table top's outline and the shelf's known box and marker), with,
optionally, frames of the empty table (no shelf, no objects). Per frame: the shelf's pose
from its marker; the objects as what rises above the surface under it, the table or the
shelf top (`perception.fixtures`); blobs split where objects touch, by colour and shape
(`perception.segmentation`); the seven base percepts of each blob on the table plane
(`perception.features`); then the grounded percepts of a concept library evaluated on
top. What went wrong and could not be fixed is said in `WorldState.issues`; bad inputs
raise `PerceptionInputError` naming the problem and the fix.

numpy and OpenCV only.
"""

import dataclasses
import math
from collections.abc import Iterable

import cv2
import numpy as np
import numpy.typing as npt

from perception.calibration import Calibration
from perception.features import (
    BlobFeatures,
    FeatureParams,
    MarkerPose,
    PixelGeometry,
    blob_features,
    marker_pose,
)
from perception.fixtures import FixtureParams, Fixtures, colour_object_mask
from perception.percepts import BASE_PERCEPTS, PerceptSet
from perception.segmentation import (
    Blob,
    MarkerPixels,
    SegmentationParams,
    colour_foreground,
    find_marker,
    segment,
)
from perception.state import Belief, GroundedPercept, WorldState

# The percepts this pipeline computes; a percept set may hold any of them.
COMPUTED_PERCEPTS = ("width", "height", "corners", "area", "hue", "location", "shelf_location")


class PerceptionInputError(ValueError):
    """An image (or other input) perception cannot use; the message says how to fix it."""


@dataclasses.dataclass(frozen=True)
class PerceptionParams:
    """Parameters of the whole pipeline.

    Attributes:
        segmentation: blob clean-up and splitting, the marker's colour.
        fixtures: how objects are told from the table and the shelf.
        features: metric features.
        min_object_area_m2: footprints smaller than this are specks, not objects (m^2).
        max_object_area_m2: a footprint larger than this is more than one object (the
            largest object of the set, a book, is ~0.011 m^2) and is flagged merged (m^2).
        marker_area_tolerance: the marker is seen whole when its area is within this
            fraction of the shelf spec's ...
        marker_size_tolerance_m: ... and its length and width within this of the spec's
            (m); otherwise it is partly covered, and its centre and axis are not the
            marker's.
        marker_memory_m: a partly covered marker whose centre lies within the marker
            last seen whole (grown by this, m) shows the shelf where it was then.
        hidden_share: a blob whose surroundings are nearer the camera than its top along
            at least this share of its outline is partly hidden (say, by the shelf's edge).
        max_object_top_m: regions whose top (from depth) is higher than this above the
            table are no object resting there (the robot's arm, a held object) and are
            left out, with an issue (m).
    """

    segmentation: SegmentationParams = SegmentationParams()
    fixtures: FixtureParams = FixtureParams()
    features: FeatureParams = FeatureParams()
    min_object_area_m2: float = 1.5e-4
    max_object_area_m2: float = 0.016
    marker_area_tolerance: float = 0.15
    marker_size_tolerance_m: float = 0.003
    marker_memory_m: float = 0.005
    hidden_share: float = 0.05
    max_object_top_m: float = 0.35

    def __post_init__(self) -> None:
        if not 0 <= self.min_object_area_m2 < self.max_object_area_m2:
            raise ValueError(
                f"need 0 <= min_object_area_m2 < max_object_area_m2, got {self.min_object_area_m2!r} "
                f"and {self.max_object_area_m2!r}"
            )
        if not 0 < self.marker_area_tolerance < 1:
            raise ValueError(f"marker_area_tolerance={self.marker_area_tolerance!r} must lie in (0, 1)")
        if not (math.isfinite(self.marker_memory_m) and self.marker_memory_m >= 0):
            raise ValueError(f"marker_memory_m={self.marker_memory_m!r} must be a finite length >= 0 (m)")


@dataclasses.dataclass(frozen=True, eq=False)
class EmptyTable:
    """Frames of the empty table taken once at calibration: no shelf, no objects, the
    robot at home. Optional: without them the calibrated table plane stands in.

    Attributes:
        rgb: ndarray of shape (H, W, 3), uint8: its colour image.
        depth: ndarray of shape (H, W), float (m): its depth image, or None.
    """

    rgb: npt.NDArray[np.uint8]
    depth: npt.NDArray[np.floating] | None = None


@dataclasses.dataclass(frozen=True)
class _ShelfSighting:
    pose: tuple[float, float, float]
    marker: MarkerPose
    whole: bool


class Perceiver:
    """Turns overhead RGB(-D) frames into world states.

    It is given nothing of a scene but the scene's own frames: one perceiver may serve a
    whole session. It remembers only the shelf's marker as last seen whole, so that an
    object partly covering the marker later does not lose the shelf.

    Args:
        calibration: the camera's calibration to the table, with the table top's outline
            and the shelf's geometry (`Calibration.table`, `Calibration.shelf`).
        empty_table: frames of the empty table from the calibration (optional): its depth
            is then the surface objects rise above, and its colour, in a frame without
            depth, tells objects on the table from the table.
        percepts: the base percepts to compute (a subset of `COMPUTED_PERCEPTS`; the hue
            histogram has the `hue` percept's dimension).
        params: the pipeline's parameters.

    Raises:
        PerceptionInputError: a calibration or empty-table frame of the wrong type or
            shape, or a black empty-table frame.
    """

    def __init__(
        self,
        calibration: Calibration,
        *,
        empty_table: EmptyTable | None = None,
        percepts: PerceptSet = BASE_PERCEPTS,
        params: PerceptionParams = PerceptionParams(),
    ) -> None:
        if not isinstance(calibration, Calibration):
            raise PerceptionInputError(
                f"calibration must be a perception.calibration.Calibration, got {type(calibration).__name__}; "
                "build one with Calibration.from_camera(camera, table_z)"
            )
        unknown = [name for name in percepts if name not in COMPUTED_PERCEPTS]
        if unknown:
            raise PerceptionInputError(
                f"perception cannot compute percepts {unknown}; it computes {', '.join(COMPUTED_PERCEPTS)}"
            )
        if empty_table is not None and not isinstance(empty_table, EmptyTable):
            raise PerceptionInputError(
                f"empty_table must be a perception.pipeline.EmptyTable(rgb, depth), got {type(empty_table).__name__}"
            )
        self.calibration = calibration
        self.percepts = percepts
        self.params = params
        self.empty_rgb = None
        empty_depth = None
        if empty_table is not None:
            self.empty_rgb = _check_rgb(empty_table.rgb, calibration.image_size, what="empty_table.rgb")
            if not self.empty_rgb.any():
                raise PerceptionInputError(
                    "empty_table.rgb is all black: the camera saw nothing when the empty table was taken "
                    "(lights off, renderer not ready?); take it again"
                )
            if empty_table.depth is not None:
                empty_depth = _check_depth(empty_table.depth, calibration.image_size, what="empty_table.depth")
        self.fixtures = Fixtures(calibration, reference_depth=empty_depth, params=params.fixtures)
        self._geometry: PixelGeometry = self.fixtures.geometry
        self._marker_roi = self._marker_search_roi()
        # Rows of the image the table top (and what stands on it) may be seen in.
        self._rows = None if self._marker_roi is None else (
            max(0, self._marker_roi[1]), min(calibration.image_size[1], self._marker_roi[1] + self._marker_roi[3])
        )
        self._last_whole: _ShelfSighting | None = None

    @property
    def background(self) -> str:
        """What the pipeline was given besides the scene's frames: "empty_table_capture"
        (frames of the empty table from the calibration) or "none"."""
        return "none" if self.empty_rgb is None else "empty_table_capture"

    def perceive(
        self,
        rgb: npt.NDArray[np.uint8],
        depth: npt.NDArray[np.floating] | None = None,
        *,
        time: float = 0.0,
        concepts: Iterable[GroundedPercept] = (),
    ) -> WorldState:
        """The world state one frame shows.

        Args:
            rgb: ndarray of shape (H, W, 3), uint8, the colour image.
            depth: ndarray of shape (H, W), float, camera-frame z per pixel (m), or None.
            time: the frame's time stamp (s).
            concepts: grounded percepts to evaluate on every belief (e.g. a concept library).

        Returns:
            The beliefs with the base percepts (and grounded ones), the shelf's pose in
            `landmarks["shelf"]` when its marker was found, and the issues noticed.

        Raises:
            PerceptionInputError: an image of the wrong shape or type.
        """
        rgb = _check_rgb(rgb, self.calibration.image_size, what="rgb")
        if depth is not None:
            depth = _check_depth(depth, self.calibration.image_size, what="depth")
        issues: list[str] = []
        if cv2.countNonZero(rgb.reshape(rgb.shape[0], -1)) == 0:
            issues.append("the frame is all black (no light or no render): nothing perceived")
            return WorldState((), time=time, issues=tuple(issues))
        if depth is not None and not _has_valid_depth(depth):
            issues.append("the depth image has no valid pixel: perceived from colour alone")
            depth = None
        hsv = self._hsv(rgb)
        marker = find_marker(hsv, roi=self._marker_roi, params=self.params.segmentation)
        shelf = self._locate_shelf(marker, depth, issues)
        shelf_pose = None if shelf is None else shelf.pose
        if self.calibration.shelf is not None and shelf_pose is None and depth is not None:
            issues.append("without the shelf's pose its top may be taken for an object")
        if depth is not None:
            mask = self.fixtures.object_mask(depth, shelf_pose)
        else:
            mask = self._colour_mask(rgb, hsv, marker, shelf_pose)
        blobs = segment(mask, hsv, params=self.params.segmentation)

        beliefs: list[Belief] = []
        for blob in blobs:
            belief = self._belief(blob, hsv, depth, shelf_pose, f"b{len(beliefs)}", issues)
            if belief is not None:
                beliefs.append(belief)
        state = WorldState(
            tuple(beliefs),
            time=time,
            issues=tuple(issues),
            landmarks={} if shelf_pose is None else {"shelf": shelf_pose},
        )
        concepts = list(concepts)
        return state.with_grounded(concepts) if concepts else state

    def _hsv(self, rgb: npt.NDArray[np.uint8]) -> npt.NDArray[np.uint8]:
        """The frame in OpenCV's HSV, converted only in the rows where the table top and the
        shelf top may be seen, zero elsewhere: the conversion is a large share of a frame's
        time, and an object resting there has its foot in those rows, so its hue comes from
        them (zero pixels carry no hue) even when its top, tall and seen in perspective,
        lies beyond."""
        if self._rows is None:
            return cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
        r0, r1 = self._rows
        hsv = np.zeros_like(rgb)
        hsv[r0:r1] = cv2.cvtColor(rgb[r0:r1], cv2.COLOR_RGB2HSV)
        return hsv

    def _colour_mask(
        self,
        rgb: npt.NDArray[np.uint8],
        hsv: npt.NDArray[np.uint8],
        marker: MarkerPixels | None,
        shelf_pose: tuple[float, float, float] | None,
    ) -> npt.NDArray[np.bool_]:
        """Objects in a frame without depth: saturated pixels over the table (not the
        marker's), and with the empty table's colour, pixels unlike it off the shelf."""
        seg = self.params.segmentation
        exclude = None
        if marker is not None:
            exclude = np.zeros(hsv.shape[:2], np.uint8)
            exclude[marker.rows, marker.cols] = 1
            exclude = cv2.dilate(exclude, np.ones((5, 5), np.uint8)) > 0
        region = self.fixtures.table_region()
        mask = colour_object_mask(
            hsv, saturation_min=seg.saturation_min, value_min=seg.value_min, region=region, exclude=exclude
        )
        if self.empty_rgb is not None:
            unlike = colour_foreground(rgb, self.empty_rgb, params=seg)
            if shelf_pose is not None and self.calibration.shelf is not None:
                unlike &= ~self.fixtures.shelf_region(shelf_pose, grow_px=3)
            if region is not None:
                unlike &= region
            mask |= unlike
        return mask

    def _belief(
        self,
        blob: Blob,
        hsv: npt.NDArray[np.uint8],
        depth: npt.NDArray[np.float32] | None,
        shelf_pose: tuple[float, float, float] | None,
        belief_id: str,
        issues: list[str],
    ) -> Belief | None:
        features = blob_features(
            blob,
            geometry=self._geometry,
            hsv=hsv,
            hue_bins=self.percepts["hue"].dim if "hue" in self.percepts else 16,
            depth=depth,
            support_height=self._support_height(blob, shelf_pose),
            shelf_pose=shelf_pose,
            params=self.params.features,
        )
        if features is None or features.area < self.params.min_object_area_m2:
            return None
        where = f"belief {belief_id} at ({features.location[0]:.3f}, {features.location[1]:.3f})"
        if features.top_height is not None and features.top_height > self.params.max_object_top_m:
            issues.append(
                f"a region at ({features.location[0]:.3f}, {features.location[1]:.3f}) rises "
                f"{features.top_height:.2f} m above the table, higher than any object on it "
                f"({self.params.max_object_top_m:.2f} m): left out (the robot's arm, or an object in the air?)"
            )
            return None
        hidden = 0.0 if depth is None else self._hidden_share(blob, depth, features.top_height)
        if hidden >= self.params.hidden_share:
            issues.append(
                f"{where} is partly hidden behind something nearer the camera (the shelf?) along "
                f"{hidden:.0%} of its outline: its footprint and percepts are cut"
            )
        # One notch next to a nearer surface is the occluder's edge, not a second object.
        merged = blob.merged and not (hidden >= self.params.hidden_share and blob.notches <= 1)
        if merged:
            issues.append(f"{where} is probably several touching objects ({blob.reason}); its percepts are not one object's")
        elif features.area > self.params.max_object_area_m2:
            merged = True
            issues.append(
                f"{where} has a footprint of {features.area * 1e4:.0f} cm^2, more than any single object "
                f"({self.params.max_object_area_m2 * 1e4:.0f} cm^2): probably touching objects that could not be split"
            )
        if blob.touches_border(self.calibration.image_size):
            issues.append(f"{where} reaches the image border: part of it may be out of view")
        return Belief(
            id=belief_id,
            values=self._values(features),
            centroid_px=features.centroid_px,
            axis_angle=features.axis_angle,
            top_height=features.top_height,
            merged=merged,
        )

    def _hidden_share(self, blob: Blob, depth: npt.NDArray[np.float32], top_height: float | None) -> float:
        """The share of the pixels just outside a blob that are nearer the camera than the
        blob's own top: an occluder (such as the shelf's edge) hiding part of it."""
        if top_height is None:
            return 0.0
        height, width = depth.shape
        x0, y0, w, h = blob.bbox
        pad = 2
        ex0, ey0 = max(0, x0 - pad), max(0, y0 - pad)
        ex1, ey1 = min(width, x0 + w + pad), min(height, y0 + h + pad)
        window = depth[ey0:ey1, ex0:ex1]
        # Nearer than the top by the rise threshold, at the blob's centre (the camera
        # looks straight down: depth varies little across one object).
        geometry = self._geometry
        top_depth = float(geometry.table_depth[y0 + h // 2, x0 + w // 2]) * (
            1.0 - (top_height + self.params.fixtures.rise_m) / geometry.camera_height
        )
        if not float(window.min()) < top_depth:
            return 0.0
        inside = np.zeros(window.shape, np.uint8)
        inside[y0 - ey0 : y0 - ey0 + h, x0 - ex0 : x0 - ex0 + w] = blob.mask
        ring = cv2.dilate(inside, np.ones((2 * pad + 1, 2 * pad + 1), np.uint8)) > inside
        around = window[ring]
        return float(np.count_nonzero(around < top_depth) / max(around.size, 1))

    def _values(self, features: BlobFeatures) -> dict[str, npt.NDArray[np.float64]]:
        values = {
            "width": np.array([features.width]),
            "height": np.array([features.height]),
            "corners": np.array([float(features.corners)]),
            "area": np.array([features.area]),
            "hue": features.hue,
            "location": features.location,
        }
        if features.shelf_location is not None:
            values["shelf_location"] = features.shelf_location
        return {name: value for name, value in values.items() if name in self.percepts}

    def _support_height(self, blob: Blob, shelf_pose: tuple[float, float, float] | None) -> float:
        """Height of the surface an object rests on, for its pixels without a valid depth:
        the shelf top when the centre of its blob, seen at the shelf top's height, lies on
        the shelf's top, else the table."""
        shelf = self.calibration.shelf
        if shelf is None or shelf_pose is None:
            return 0.0
        x0, y0, w, h = blob.bbox
        g = self._geometry
        u, v = x0 + w // 2, y0 + h // 2
        # The centre pixel's point at the shelf top's height (scalars: this runs per blob).
        scale = 1.0 - shelf.top_height / g.camera_height
        px = g.p_WC[0] + (float(g.table_x[v, u]) - g.p_WC[0]) * scale
        py = g.p_WC[1] + (float(g.table_y[v, u]) - g.p_WC[1]) * scale
        x, y, yaw = shelf_pose
        c, s = math.cos(yaw), math.sin(yaw)
        dx, dy = px - x, py - y
        on_top = abs(c * dx + s * dy) <= shelf.size[0] / 2 and abs(-s * dx + c * dy) <= shelf.size[1] / 2
        return shelf.top_height if on_top else 0.0

    def _marker_search_roi(self) -> tuple[int, int, int, int] | None:
        """Where the marker may be seen: over the table top (at the table and at the shelf
        top's height), or the whole image without the table's outline."""
        table = self.calibration.table
        if table is None:
            return None
        top = 0.0 if self.calibration.shelf is None else self.calibration.shelf.top_height
        corners = table.corners()
        p_W = np.vstack(
            [np.column_stack([corners, np.full(4, self.calibration.table_z + h)]) for h in (0.0, top)]
        )
        uv = self.calibration.world_to_pixel(p_W)
        x0, y0 = np.floor(uv.min(axis=0)).astype(int) - 2
        x1, y1 = np.ceil(uv.max(axis=0)).astype(int) + 2
        return int(x0), int(y0), int(x1 - x0 + 1), int(y1 - y0 + 1)

    def _sight_shelf(self, pixels: MarkerPixels, depth: npt.NDArray[np.floating] | None) -> _ShelfSighting:
        """The shelf's pose from its marker's pixels in one frame."""
        spec = self.calibration.shelf
        assert spec is not None
        pose = marker_pose(pixels, self._geometry, top_height=spec.top_height, depth=depth)
        ratio = pose.area / spec.marker_area()
        tolerance = self.params.marker_size_tolerance_m
        whole = (
            abs(ratio - 1.0) <= self.params.marker_area_tolerance
            and abs(pose.length - spec.marker_size[0]) <= tolerance
            and abs(pose.width - spec.marker_size[1]) <= tolerance
            and not pixels.touches_border
        )
        return _ShelfSighting(pose=spec.shelf_pose_from_marker(pose.p_WM, pose.axis_angle), marker=pose, whole=whole)

    def _locate_shelf(
        self, marker: MarkerPixels | None, depth: npt.NDArray[np.floating] | None, issues: list[str]
    ) -> _ShelfSighting | None:
        """The shelf in this frame, from its marker. A marker partly covered (by an object
        on the shelf, or the robot's hand) gives no reliable pose of its own; when what
        shows of it lies where the marker was last seen whole, the shelf stands where it
        stood then."""
        spec = self.calibration.shelf
        if spec is None:
            return None
        if marker is None:
            issues.append("shelf marker not found: no shelf pose, shelf_location left out of every belief")
            return None
        current = self._sight_shelf(marker, depth)
        if current.whole:
            self._last_whole = current
            return current
        last = self._last_whole
        if last is not None and self._within(current.marker, last.marker):
            return last
        issues.append(
            "the shelf marker is only partly visible (covered, or at the image border): the shelf's pose "
            "(and every shelf_location) may be off"
        )
        return current

    def _within(self, partial: MarkerPose, whole: MarkerPose) -> bool:
        """Whether a partly seen marker's centre lies on the marker seen whole (grown by
        `marker_memory_m`), and it is no longer than that one: the same marker, unmoved."""
        c, s = math.cos(whole.axis_angle), math.sin(whole.axis_angle)
        d = partial.p_WM - whole.p_WM
        along, across = abs(c * d[0] + s * d[1]), abs(-s * d[0] + c * d[1])
        m = self.params.marker_memory_m
        return (
            along <= 0.5 * whole.length + m
            and across <= 0.5 * whole.width + m
            and partial.length <= whole.length + 2 * m
        )


def _has_valid_depth(depth: npt.NDArray[np.float32]) -> bool:
    """Whether a depth image has valid (finite, positive) pixels; a sparse grid of them
    decides, a whole-frame test costing a tenth of the frame budget."""
    sample = depth[::4, ::4]
    return bool(np.any((sample > 0) & (sample < np.inf))) or bool(np.any((depth > 0) & (depth < np.inf)))


def _check_rgb(image: object, size: tuple[int, int], *, what: str) -> npt.NDArray[np.uint8]:
    """The colour image as a C-contiguous (H, W, 3) uint8 array, or a clear error."""
    width, height = size
    if not isinstance(image, np.ndarray):
        raise PerceptionInputError(
            f"{what} must be a numpy array of shape ({height}, {width}, 3), got {type(image).__name__}"
        )
    if image.size == 0:
        raise PerceptionInputError(f"{what} is empty (shape {image.shape}); expected ({height}, {width}, 3)")
    if image.ndim == 3 and image.shape[2] == 4:
        raise PerceptionInputError(f"{what} has 4 channels (RGBA, shape {image.shape}); pass {what}[..., :3]")
    if image.ndim != 3 or image.shape[2] != 3:
        raise PerceptionInputError(
            f"{what} has shape {image.shape}; expected a colour image of shape ({height}, {width}, 3) "
            "(a grey image has no hue)"
        )
    if image.dtype != np.uint8:
        hint = ""
        if np.issubdtype(image.dtype, np.floating):
            hint = "; for values in [0, 1] pass (np.clip(image, 0, 1) * 255).astype(np.uint8)"
        raise PerceptionInputError(f"{what} has dtype {image.dtype}; expected uint8 RGB in 0-255{hint}")
    if image.shape[:2] != (height, width):
        raise PerceptionInputError(
            f"{what} is {image.shape[1]}x{image.shape[0]} px but the calibration is for {width}x{height} px images"
        )
    return np.ascontiguousarray(image)


def _check_depth(image: object, size: tuple[int, int], *, what: str) -> npt.NDArray[np.float32]:
    """The depth image as a C-contiguous (H, W) float32 array in metres, or a clear error."""
    width, height = size
    if not isinstance(image, np.ndarray):
        raise PerceptionInputError(f"{what} must be a numpy array of shape ({height}, {width}), got {type(image).__name__}")
    if image.size == 0:
        raise PerceptionInputError(f"{what} is empty (shape {image.shape}); expected ({height}, {width})")
    if image.ndim == 3 and image.shape[2] == 1:
        raise PerceptionInputError(f"{what} has shape {image.shape}; pass {what}[..., 0]")
    if image.ndim != 2:
        raise PerceptionInputError(f"{what} has shape {image.shape}; expected ({height}, {width}), metres per pixel")
    if not np.issubdtype(image.dtype, np.floating):
        hint = "; 16-bit depth is usually millimetres: pass depth_mm / 1000.0" if image.dtype == np.uint16 else ""
        raise PerceptionInputError(f"{what} has dtype {image.dtype}; expected float depth in metres{hint}")
    if image.shape != (height, width):
        raise PerceptionInputError(
            f"{what} is {image.shape[1]}x{image.shape[0]} px but the calibration is for {width}x{height} px images"
        )
    return np.ascontiguousarray(image, dtype=np.float32)
