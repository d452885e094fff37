"""The overhead-camera pipeline: images in, a world state of base percepts out.

    perceiver = Perceiver(calibration, background_rgb, background_depth)
    state = perceiver.perceive(rgb, depth, time=t, concepts=library)

Per frame (paper §III, DESIGN §3): background subtraction against the fixtures-alone
frame, blobs split where objects touch (`perception.segmentation`), the seven base
percepts of each blob on the table plane (`perception.features`), the shelf's pose from
its marker (in `WorldState.landmarks["shelf"]`), then the grounded percepts of a concept
library evaluated on top. What went wrong and could not be fixed is said in
`WorldState.issues`; bad inputs raise `PerceptionInputError` naming the problem and the fix.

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
from perception.percepts import BASE_PERCEPTS, PerceptSet
from perception.segmentation import (
    Blob,
    MarkerPixels,
    SegmentationParams,
    colour_foreground,
    depth_foreground,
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
        segmentation: background subtraction and blob splitting.
        features: metric features.
        min_object_area_m2: footprints smaller than this are specks, not objects (m^2).
        max_object_area_m2: a footprint larger than this is more than one object (the
            largest object of the set, a book, is ~0.011 m^2) and is flagged merged (m^2).
        marker_search_margin_px: the marker is searched for within this distance of
            where the background frame shows it (px).
        marker_area_tolerance: the marker is seen whole when its area is within this
            fraction of the shelf spec's; otherwise it is partly covered.
        shelf_moved_m: a marker found this far from its place in the background frame
            means the shelf moved since that frame (m).
        hidden_share: a blob whose surroundings are nearer the camera than its top along
            at least this share of its outline is partly hidden (say, by the shelf's edge).
        max_object_top_m: regions whose top (from depth) is higher than this above the
            table are no object resting there (the robot's arm, a held object) and are
            left out, with an issue (m).
    """

    segmentation: SegmentationParams = SegmentationParams()
    features: FeatureParams = FeatureParams()
    min_object_area_m2: float = 1.5e-4
    max_object_area_m2: float = 0.016
    marker_search_margin_px: int = 40
    marker_area_tolerance: float = 0.35
    shelf_moved_m: float = 0.01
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


@dataclasses.dataclass(frozen=True)
class _ShelfSighting:
    pose: tuple[float, float, float]
    marker: MarkerPose
    bbox: tuple[int, int, int, int]
    whole: bool


class Perceiver:
    """Turns overhead RGB(-D) frames of one scene set-up into world states.

    Args:
        calibration: the camera's calibration to the table (and the shelf's geometry).
        background_rgb: ndarray of shape (H, W, 3), uint8: the fixtures alone (table and
            shelf, no objects), taken when the scene was set up.
        background_depth: ndarray of shape (H, W), float (m): its depth, or None.
        percepts: the base percepts to compute (a subset of `COMPUTED_PERCEPTS`; the hue
            histogram has the `hue` percept's dimension).
        params: the pipeline's parameters.

    Raises:
        PerceptionInputError: a background frame that is missing, of the wrong shape or
            type, or black.
    """

    def __init__(
        self,
        calibration: Calibration,
        background_rgb: npt.NDArray[np.uint8],
        background_depth: npt.NDArray[np.floating] | None = None,
        *,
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
        if background_rgb is None:
            raise PerceptionInputError(
                "background_rgb is None: background subtraction needs a frame of the fixtures alone "
                "(table and shelf, objects hidden), rendered or taken when the scene is set up"
            )
        self.calibration = calibration
        self.percepts = percepts
        self.params = params
        self.background_rgb = _check_rgb(background_rgb, calibration.image_size, what="background_rgb")
        if not self.background_rgb.any():
            raise PerceptionInputError(
                "background_rgb is all black: the camera saw nothing when the background was taken "
                "(lights off, renderer not ready?); take it again"
            )
        self.background_depth = (
            None
            if background_depth is None
            else _check_depth(background_depth, calibration.image_size, what="background_depth")
        )
        self._geometry = PixelGeometry.from_calibration(calibration)
        self._support = self._support_heights()
        background_hsv = cv2.cvtColor(self.background_rgb, cv2.COLOR_RGB2HSV)
        self._background_shelf = self._sight_shelf(background_hsv, self.background_depth, roi=None)

    @property
    def background_shelf_pose(self) -> tuple[float, float, float] | None:
        """The shelf's pose (x, y, yaw) as the background frame shows it, or None."""
        return None if self._background_shelf is None else self._background_shelf.pose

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
        hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
        shelf = self._locate_shelf(hsv, depth, issues)
        shelf_pose = None if shelf is None else shelf.pose

        seg = self.params.segmentation
        with_depth = depth is not None and self.background_depth is not None
        foreground = colour_foreground(rgb, self.background_rgb, params=seg)
        if with_depth:
            foreground |= depth_foreground(depth, self.background_depth, params=seg)
        blobs = segment(foreground, hsv, params=seg)

        beliefs: list[Belief] = []
        for blob in blobs:
            belief = self._belief(blob, hsv, depth, shelf_pose, f"b{len(beliefs)}", issues)
            if belief is not None:
                beliefs.append(belief)
        if not beliefs and not blobs:
            difference = int(cv2.absdiff(rgb, self.background_rgb).max())
            if difference == 0:
                issues.append("the frame equals the background frame: no objects in view")
        state = WorldState(
            tuple(beliefs),
            time=time,
            issues=tuple(issues),
            landmarks={} if shelf_pose is None else {"shelf": shelf_pose},
        )
        concepts = list(concepts)
        return state.with_grounded(concepts) if concepts else state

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
            background_depth=self.background_depth if depth is not None else None,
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
        # Nearer than the top by the depth threshold, at the blob's centre (the camera
        # looks straight down: depth varies little across one object).
        geometry = self._geometry
        top_depth = float(geometry.table_depth[y0 + h // 2, x0 + w // 2]) * (
            1.0 - (top_height + self.params.segmentation.depth_threshold_m) / geometry.camera_height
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

    def _support_heights(self) -> npt.NDArray[np.float32] | None:
        """Height above the table of the fixture surface each pixel sees (table or shelf
        top), from the background depth; None without it."""
        if self.background_depth is None:
            return None
        h = self._geometry.height_image(self.background_depth)
        return np.where(np.isfinite(h), h, 0.0).astype(np.float32)

    def _support_height(self, blob: Blob, shelf_pose: tuple[float, float, float] | None) -> float:
        """Height of the surface an object rests on, seen at the centre of its blob: from
        the background depth, else the shelf top when that point is on the shelf, else
        the table."""
        x0, y0, w, h = blob.bbox
        u, v = x0 + w // 2, y0 + h // 2
        if self._support is not None:
            return float(self._support[v, u])
        shelf = self.calibration.shelf
        if shelf is None or shelf_pose is None:
            return 0.0
        uv = np.array([float(u), float(v)])
        p_W = self.calibration.correct_for_height(self.calibration.table_point(uv), shelf.top_height)
        x, y, yaw = shelf_pose
        c, s = math.cos(yaw), math.sin(yaw)
        dx, dy = p_W[0] - x, p_W[1] - y
        on_top = abs(c * dx + s * dy) <= shelf.size[0] / 2 and abs(-s * dx + c * dy) <= shelf.size[1] / 2
        return shelf.top_height if on_top else 0.0

    def _sight_shelf(
        self,
        hsv: npt.NDArray[np.uint8],
        depth: npt.NDArray[np.floating] | None,
        *,
        roi: tuple[int, int, int, int] | None,
    ) -> _ShelfSighting | None:
        """The shelf's pose from its marker in one frame, or None without marker or shelf."""
        spec = self.calibration.shelf
        if spec is None:
            return None
        pixels = find_marker(hsv, roi=roi, params=self.params.segmentation)
        if pixels is None:
            return None
        pose = marker_pose(pixels, self._geometry, top_height=spec.top_height, depth=depth)
        ratio = pose.area / spec.marker_area()
        whole = abs(ratio - 1.0) <= self.params.marker_area_tolerance and not pixels.touches_border
        return _ShelfSighting(
            pose=spec.shelf_pose_from_marker(pose.p_WM, pose.axis_angle),
            marker=pose,
            bbox=_bbox(pixels),
            whole=whole,
        )

    def _locate_shelf(
        self, hsv: npt.NDArray[np.uint8], depth: npt.NDArray[np.floating] | None, issues: list[str]
    ) -> _ShelfSighting | None:
        """The shelf in this frame; its marker may be partly covered by an object on the
        shelf, and then the background frame's sighting stands in."""
        if self.calibration.shelf is None:
            return None
        background = self._background_shelf
        roi = None
        if background is not None:
            m = self.params.marker_search_margin_px
            x0, y0, w, h = background.bbox
            roi = (x0 - m, y0 - m, w + 2 * m, h + 2 * m)
        current = self._sight_shelf(hsv, depth, roi=roi)
        if current is not None and current.whole:
            if background is not None:
                moved = math.hypot(current.pose[0] - background.pose[0], current.pose[1] - background.pose[1])
                if moved > self.params.shelf_moved_m:
                    issues.append(
                        f"the shelf moved {moved * 100:.1f} cm since the background frame: "
                        "take a new background frame, objects near the shelf may be mis-segmented"
                    )
            return current
        if background is not None:
            return background
        if current is not None:
            issues.append(
                "the shelf marker is only partly visible and the background frame does not show it: "
                "the shelf's pose (and every shelf_location) may be off"
            )
            return current
        issues.append("shelf marker not found: no shelf pose, shelf_location left out of every belief")
        return None


def _has_valid_depth(depth: npt.NDArray[np.float32]) -> bool:
    """Whether a depth image has valid (finite, positive) pixels; a sparse grid of them
    decides, a whole-frame test costing a tenth of the frame budget."""
    sample = depth[::4, ::4]
    return bool(np.any((sample > 0) & (sample < np.inf))) or bool(np.any((depth > 0) & (depth < np.inf)))


def _bbox(pixels: MarkerPixels) -> tuple[int, int, int, int]:
    x0, y0 = int(pixels.cols.min()), int(pixels.rows.min())
    return x0, y0, int(pixels.cols.max()) - x0 + 1, int(pixels.rows.max()) - y0 + 1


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
