"""The overhead camera as the robot reads it, and the perception pipeline set up for a session.

`make_perceiver(world)` is how the rest of the executor gets a perception pipeline: it
calibrates the overhead camera to the table (the homography of record, with the table
top's outline and the shelf's known box, `perception.calibration`) once for the session.
It takes no scene: the pipeline sees a scene only through the frames it is given, as a
real robot's camera would (no frame rendered with objects hidden or the shelf where the
simulator knows it stands). `empty_table_capture` takes the frames of the empty table a
person would take once at calibration. `Camera` adds the scenario's injected faults to the
world's frames; `match_beliefs` pairs what perception saw with the simulator's objects (for
grading and recording only, never for the robot's decisions).
"""

import dataclasses
import math

import cv2
import numpy as np
import numpy.typing as npt
from pydrake.systems.framework import Context
from scipy.optimize import linear_sum_assignment

from executor.world.diagram import World
from executor.world.scenario import Scenario
from executor.world.tasks import ShelfPose
from perception.calibration import Calibration, ShelfSpec, TableSpec
from perception.percepts import BASE_PERCEPTS, PerceptSet
from perception.pipeline import EmptyTable, Perceiver, PerceptionParams
from perception.segmentation import SegmentationParams
from perception.state import Belief

FloatArray = npt.NDArray[np.float64]


# A belief further than this from every object matches none (m).
MATCH_GATE_M = 0.05


# The hue window around the marker's colour in which the marker is searched (OpenCV units).
MARKER_HUE_HALF_WIDTH = 10


def shelf_spec(scenario: Scenario) -> ShelfSpec:
    """What perception knows of the scenario's shelf: its height, size and marker."""
    s = scenario.shelf
    along_x, along_y = s.marker_size
    lo, hi = (math.radians(v) for v in s.yaw_range_deg)
    return ShelfSpec(
        top_height=float(s.height),
        size=(float(s.size[0]), float(s.size[1])),
        marker_offset=(float(s.marker_center[0]), float(s.marker_center[1])),
        # The strip's long axis in S: y when it is longer along y.
        marker_yaw=math.pi / 2 if along_y >= along_x else 0.0,
        marker_size=(float(max(along_x, along_y)), float(min(along_x, along_y))),
        nominal_yaw=0.5 * (lo + hi),
    )


def table_spec(scenario: Scenario) -> TableSpec:
    """What perception knows of the scenario's table: its top's outline."""
    t = scenario.table
    return TableSpec(centre=(float(t.center_xy[0]), float(t.center_xy[1])), size=(float(t.size[0]), float(t.size[1])))


def opencv_hue(rgb: npt.ArrayLike) -> float:
    """OpenCV's hue (0-180) of an RGB colour given in [0, 1]."""
    pixel = np.clip(np.rint(np.asarray(rgb, dtype=np.float64) * 255.0), 0, 255).astype(np.uint8).reshape(1, 1, 3)
    return float(cv2.cvtColor(pixel, cv2.COLOR_RGB2HSV)[0, 0, 0])


def perception_params(scenario: Scenario) -> PerceptionParams:
    """Pipeline parameters for a scenario: the defaults, with the marker's hue window set
    around the scenario's marker colour."""
    hue = opencv_hue(scenario.colours[scenario.shelf.marker_colour])
    lo = max(0, int(math.floor(hue - MARKER_HUE_HALF_WIDTH)))
    hi = min(180, int(math.ceil(hue + MARKER_HUE_HALF_WIDTH)))
    return PerceptionParams(segmentation=SegmentationParams(marker_hue=(lo, hi)))


def calibrate(world: World) -> Calibration:
    """The overhead camera's calibration to the table plane, from the world's camera, with
    the fixtures' known dimensions (the table top, the shelf and its marker)."""
    return Calibration.from_camera(
        world.camera_model(),
        world.scenario.table.top_z,
        shelf=shelf_spec(world.scenario),
        table=table_spec(world.scenario),
    )


def make_perceiver(
    world: World,
    *,
    calibration: Calibration | None = None,
    percepts: PerceptSet = BASE_PERCEPTS,
    params: PerceptionParams | None = None,
) -> Perceiver:
    """A perception pipeline for the world's camera. It is given the session's
    calibration and nothing of any scene: every scene reaches it only as the frames the
    camera captures (`Camera.capture`, `World.render`).

    Args:
        world: the simulated world.
        calibration: the camera's calibration (default: `calibrate(world)`).
        percepts: the base percepts to compute.
        params: pipeline parameters (default: `perception_params(world.scenario)`).
    """
    return Perceiver(
        calibrate(world) if calibration is None else calibration,
        percepts=percepts,
        params=perception_params(world.scenario) if params is None else params,
    )


# Where the shelf is put for the empty-table capture: off the table, out of the camera's view.
SHELF_PUT_AWAY = ShelfPose(3.0, 3.0, 0.0)


def empty_table_capture(world: World) -> EmptyTable:
    """Frames of the empty table as a person would take them once at calibration: the
    shelf carried away, no objects, the robot at home. They show no scene: the same
    frames serve every scene of the session (`grounded perception-report --empty-table`)."""
    context = world.create_context()
    world.set_shelf_pose(context, SHELF_PUT_AWAY)
    rgb, depth = world.render(context)
    return EmptyTable(rgb, depth)


def match_beliefs(
    beliefs: tuple[Belief, ...], truths: dict[str, FloatArray], *, gate: float = MATCH_GATE_M
) -> dict[str, str]:
    """One-to-one matching of beliefs to objects by location (Hungarian, gated).

    Args:
        beliefs: the perceived beliefs (each with a `location`).
        truths: each object's true (x, y) in W.
        gate: beliefs further than this from an object never match it (m).

    Returns:
        belief id -> object name, for the matched pairs.
    """
    names = list(truths)
    if not beliefs or not names:
        return {}
    cost = np.array([[np.hypot(*(b.values["location"] - truths[n])) for n in names] for b in beliefs])
    rows, cols = linear_sum_assignment(np.where(cost <= gate, cost, 1e6))
    return {beliefs[r].id: names[c] for r, c in zip(rows, cols) if cost[r, c] <= gate}


@dataclasses.dataclass(frozen=True)
class CameraNoise:
    """Sensor noise for rendered frames: independent Gaussian noise per pixel.

    Attributes:
        rgb_sigma: standard deviation added to each colour channel (0-255 scale).
        depth_sigma: standard deviation added to each depth value (m).
    """

    rgb_sigma: float = 0.0
    depth_sigma: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rgb_sigma) and self.rgb_sigma >= 0):
            raise ValueError(f"rgb_sigma={self.rgb_sigma!r} must be a finite number >= 0 (0-255 scale)")
        if not (math.isfinite(self.depth_sigma) and self.depth_sigma >= 0):
            raise ValueError(f"depth_sigma={self.depth_sigma!r} must be a finite number >= 0 (m)")

    def apply(
        self, rgb: npt.NDArray[np.uint8], depth: npt.NDArray[np.float32], rng: np.random.Generator
    ) -> tuple[npt.NDArray[np.uint8], npt.NDArray[np.float32]]:
        """Noisy copies of a frame (the frame itself when there is no noise)."""
        if self.rgb_sigma > 0:
            rgb = np.clip(rgb + rng.normal(0.0, self.rgb_sigma, rgb.shape), 0, 255).round().astype(np.uint8)
        if self.depth_sigma > 0:
            depth = (depth + rng.normal(0.0, self.depth_sigma, depth.shape)).astype(np.float32)
        return rgb, depth


class Camera:
    """The overhead camera as the robot reads it: the world's rendered frames with the
    scenario's injected faults (`Scenario.faults`): Gaussian noise on colour and depth,
    and lost frames. Without faults its frames are the renderer's, unchanged, and it draws
    no random numbers.

    Args:
        world: the simulated world.
        rng: the generator of the faults' draws (seed it from the run's seed, apart from the
            generator of the run's other choices).

    Attributes:
        captured, lost: how many frames of the scene were captured, and how many of them lost.
    """

    def __init__(self, world: World, rng: np.random.Generator) -> None:
        faults = world.scenario.faults
        self.world = world
        self.noise = CameraNoise(faults.pixel_noise, faults.depth_noise)
        self.dropped_frame_rate = float(faults.dropped_frame_rate)
        self.dropped_frames = frozenset(faults.dropped_frames)
        self.rng = rng
        self.captured = 0
        self.lost = 0

    def capture(self, context: Context) -> tuple[npt.NDArray[np.uint8], npt.NDArray[np.float32]] | None:
        """A frame (colour, depth) of the scene in `context` (see `World.render`), or None
        when the frame is lost (at the fault's rate, or by its number)."""
        self.captured += 1
        # The rate's draw is made whether or not the number is dropped, so that numbered
        # drops do not change the other frames' faults.
        by_rate = self.dropped_frame_rate > 0 and self.rng.uniform() < self.dropped_frame_rate
        if by_rate or self.captured in self.dropped_frames:
            self.lost += 1
            return None
        return self.noise.apply(*self.world.render(context), self.rng)
