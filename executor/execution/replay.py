"""The replay: the whole execution recorded in Drake's Meshcat, exported as one HTML file.

The world's MeshcatVisualizer (illustration role) publishes the scene as it is simulated;
`ReplayRecorder` records those frames and adds what the execution knows:

- the target concepts' regions, translucent over the table or shelf: each location model
  of hE is a box in its PCA space (|v'_i| < tau_i), drawn as a thin box where it lies
  (blue; its "clearly" core, r <= 0.75, darker), the shelf-frame model through the
  perceived shelf pose (purple), and the task's true region (green);
- the chosen placement targets: a red disc and pin at each;
- each object's verdicts: a label (a textured quad, which Meshcat's static HTML carries
  as an embedded PNG) above the object with its learned and true verdict, margin and
  distance, and a sphere coloured by the true verdict.

`StaticHtml()` inlines three.js, meshcat.js, every object and the animation, so the file
opens offline in a browser.
"""

import math
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt
from pydrake.geometry import Box, Cylinder, Mesh, Meshcat, Rgba, Sphere
from pydrake.math import RigidTransform, RotationMatrix

from executor.world.footprints import from_frame
from executor.world.scenario import Scenario, TaskSpec
from executor.world.tasks import ShelfPose, true_region
from learning.goal import TaskGoal

FloatArray = npt.NDArray[np.float64]

# Where the replay's own drawings live in Meshcat's scene tree.
ROOT = "/execution"
# The viewpoint: in front of and to the right of the robot, looking at the table.
CAMERA_IN_WORLD = np.array([1.05, -0.62, 1.32])
CAMERA_TARGET = np.array([0.30, 0.0, 0.80])
# Colours by verdict (RGB 0-1).
VERDICT_RGB = {
    "clearly": (0.10, 0.70, 0.20),
    "barely": (0.65, 0.80, 0.10),
    "almost": (0.95, 0.55, 0.05),
    "failed": (0.85, 0.10, 0.10),
}


def pca_box(mean: npt.ArrayLike, components: npt.ArrayLike, half: npt.ArrayLike) -> tuple[FloatArray, FloatArray, float]:
    """A 2-D PCA box (|v'_i| < half_i) as (centre, size along e_0 and e_1, yaw of e_0)."""
    e0 = np.asarray(components, dtype=np.float64)[0]
    return np.asarray(mean, dtype=np.float64), 2.0 * np.asarray(half, dtype=np.float64), math.atan2(e0[1], e0[0])


class ReplayRecorder:
    """Records an execution in Meshcat and exports it.

    Args:
        meshcat: the Meshcat the world's visualiser draws in (build_world(meshcat=...)).
        frames_per_second: the recording's frame rate.
    """

    def __init__(self, meshcat: Meshcat, *, frames_per_second: float = 30.0) -> None:
        self.meshcat = meshcat
        self.frames_per_second = frames_per_second
        self._labels = tempfile.TemporaryDirectory(prefix="grounded-replay-")
        self._targets = 0

    def start(self) -> None:
        """Start recording (before the simulator is initialised, to keep the first frame)."""
        self.meshcat.Delete(ROOT)
        self.meshcat.DeleteRecording()
        self.meshcat.SetCameraPose(CAMERA_IN_WORLD, CAMERA_TARGET)
        self.meshcat.StartRecording(frames_per_second=self.frames_per_second)

    def draw_goal(
        self,
        goal: TaskGoal,
        shelf: tuple[float, float, float] | None,
        scenario: Scenario,
        task: TaskSpec,
        true_shelf: ShelfPose,
    ) -> None:
        """Draw hE's location models (where the robot will place) and the true region."""
        shelf_z = scenario.table.top_z + scenario.shelf.height
        area = true_region(task, scenario, true_shelf)
        for k, polygon in enumerate(area.include):
            centre, size, yaw = _rectangle_of(polygon)
            self._flat_box(f"{ROOT}/regions/true_{k}", centre, size, yaw, area.surface_z + 0.0008,
                           Rgba(0.1, 0.75, 0.2, 0.22))
        for k, term in enumerate(goal.expectations):
            if term.percept not in ("location", "shelf_location") or term.model.n_features_in_ != 2 or term.is_general:
                continue
            model = term.model
            if term.percept == "shelf_location":
                if shelf is None:
                    continue
                centre = from_frame(shelf, model.mean_[None])[0]
                yaw_offset = shelf[2]
                colour = (0.55, 0.2, 0.85)
            else:
                centre = model.mean_
                yaw_offset = 0.0
                colour = (0.15, 0.35, 0.95)
            on_shelf = shelf is not None and _on_shelf(centre, shelf, scenario)
            z = (shelf_z if on_shelf else scenario.table.top_z) + 0.0016 + 0.0004 * k
            _, size, yaw = pca_box(model.mean_, model.components_, model.tau_)
            name = f"{ROOT}/regions/{term.percept}_{k}"
            self._flat_box(name, centre, size, yaw + yaw_offset, z, Rgba(*colour, 0.28))
            self._flat_box(f"{name}_clearly", centre, 0.75 * size, yaw + yaw_offset, z + 0.0003, Rgba(*colour, 0.32))

    def mark_target(self, object_id: str, target: Sequence[float], *, time: float, relay: bool = False,
                    aside: bool = False) -> None:
        """Mark a chosen placement target (x, y, z of the footprint centre on its support),
        shown from simulation time `time` on: red for the goal, orange for a relay spot,
        grey for a spot out of the way (an object the goal does not select, moved aside)."""
        x, y, z = (float(v) for v in target)
        self._targets += 1
        path = f"{ROOT}/targets/{object_id}_{self._targets}"
        self._show_from(path, time)
        colour = Rgba(0.95, 0.55, 0.05, 0.9) if relay else Rgba(0.9, 0.1, 0.1, 0.9)
        if aside:
            colour = Rgba(0.45, 0.45, 0.5, 0.9)
        self.meshcat.SetObject(f"{path}/disc", Cylinder(0.012, 0.002), colour)
        self.meshcat.SetTransform(f"{path}/disc", RigidTransform([x, y, z + 0.001]))
        self.meshcat.SetObject(f"{path}/pin", Cylinder(0.002, 0.12), colour)
        self.meshcat.SetTransform(f"{path}/pin", RigidTransform([x, y, z + 0.06]))

    def show_verdicts(self, results: Sequence[Any], beliefs: Mapping[str, Any], table_z: float, *, time: float) -> None:
        """Label each object with its verdicts, above where it ended (or its target), shown
        from simulation time `time` (the end) on."""
        folder = Path(self._labels.name)
        for k, result in enumerate(results):
            belief = beliefs.get(result.id)
            if belief is not None:
                x, y = (float(v) for v in belief.values["location"])
                top = table_z + float(belief.top_height or 0.02)
            elif result.target is not None:
                x, y, top = result.target
            else:
                continue
            lines = [
                f"{result.id} {result.truth or ''}".strip(),
                f"learned: {result.verdict_learned}" + ("" if result.margin is None else f"  r={result.margin:.2f}"),
                f"true: {result.verdict_true}"
                + ("" if result.signed_distance_m is None else f"  d={result.signed_distance_m * 100:+.1f}cm"),
            ]
            if result.stage != "done":
                lines.append(f"stage: {result.stage}")
            obj = _write_label(folder, f"label_{k}", lines, VERDICT_RGB[result.verdict_true])
            path = f"{ROOT}/verdicts/{result.id}"
            self._show_from(path, time)
            self.meshcat.SetObject(f"{path}/label", Mesh(str(obj)))
            p = np.array([x, y, top + 0.11])
            self.meshcat.SetTransform(f"{path}/label", RigidTransform(_facing_camera(p), p))
            self.meshcat.SetObject(f"{path}/ball", Sphere(0.012), Rgba(*VERDICT_RGB[result.verdict_true], 1.0))
            self.meshcat.SetTransform(f"{path}/ball", RigidTransform([x, y, top + 0.04]))

    def finish(self) -> str:
        """Stop recording and return the self-contained HTML of the replay."""
        self.meshcat.StopRecording()
        self.meshcat.PublishRecording()
        html = self.meshcat.StaticHtml()
        self._labels.cleanup()
        return html

    def _show_from(self, path: str, time: float) -> None:
        """Hide `path` in the recording until simulation time `time`."""
        recording = self.meshcat.get_mutable_recording()
        frame = recording.frame(max(0.0, time - recording.start_time()))
        recording.SetProperty(0, path, "visible", False)
        recording.SetProperty(frame, path, "visible", True)

    def _flat_box(self, path: str, centre: npt.ArrayLike, size: npt.ArrayLike, yaw: float, z: float, rgba: Rgba) -> None:
        c = np.asarray(centre, dtype=np.float64)
        self.meshcat.SetObject(path, Box(float(size[0]), float(size[1]), 0.0006), rgba)
        self.meshcat.SetTransform(path, RigidTransform(RotationMatrix.MakeZRotation(yaw), [c[0], c[1], z]))


def _on_shelf(p: FloatArray, shelf: tuple[float, float, float], scenario: Scenario) -> bool:
    x, y, yaw = shelf
    c, s = math.cos(yaw), math.sin(yaw)
    dx, dy = p[0] - x, p[1] - y
    hx, hy = 0.5 * np.asarray(scenario.shelf.size)
    return abs(c * dx + s * dy) <= hx and abs(-s * dx + c * dy) <= hy


def _rectangle_of(polygon: FloatArray) -> tuple[FloatArray, FloatArray, float]:
    """Centre, size and yaw of a rectangle given by its corners (4, 2) in order."""
    a, b, _, d = polygon
    return polygon.mean(axis=0), np.array([np.linalg.norm(b - a), np.linalg.norm(d - a)]), math.atan2(*(b - a)[::-1])


def _facing_camera(p: FloatArray) -> RotationMatrix:
    """A label frame at p whose front (-y) faces the camera, x to the viewer's right, z up."""
    forward = np.array([p[0] - CAMERA_IN_WORLD[0], p[1] - CAMERA_IN_WORLD[1], 0.0])
    forward /= np.linalg.norm(forward)
    up = np.array([0.0, 0.0, 1.0])
    right = np.cross(forward, up)
    return RotationMatrix(np.column_stack([right, forward, up]))


def _write_label(folder: Path, name: str, lines: Sequence[str], rgb: Sequence[float]) -> Path:
    """A quad (0.2 m wide, in the frame's x-z plane, front towards -y) textured with text."""
    width_px, line_px = 512, 44
    height_px = line_px * len(lines) + 16
    image = np.full((height_px, width_px, 3), 255, np.uint8)
    bgr = tuple(int(255 * v) for v in reversed(rgb))
    cv2.rectangle(image, (0, 0), (width_px - 1, height_px - 1), bgr, 10)
    for i, text in enumerate(lines):
        cv2.putText(image, text, (16, 40 + i * line_px), cv2.FONT_HERSHEY_SIMPLEX, 1.0, (20, 20, 20), 2, cv2.LINE_AA)
    ok, png = cv2.imencode(".png", image)
    if not ok:
        raise RuntimeError("OpenCV could not encode a verdict label as PNG")
    (folder / f"{name}.png").write_bytes(png.tobytes())
    # Emissive as well as diffuse, so that the label reads the same in any light.
    (folder / f"{name}.mtl").write_text(
        f"newmtl {name}\nKa 1 1 1\nKd 1 1 1\nKe 1 1 1\nmap_Kd {name}.png\nmap_Ke {name}.png\n", encoding="utf-8"
    )
    w = 0.07
    h = w * height_px / width_px
    obj = (
        f"mtllib {name}.mtl\n"
        f"v {-w} 0 {-h}\nv {w} 0 {-h}\nv {w} 0 {h}\nv {-w} 0 {h}\n"
        "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 0 -1 0\n"
        f"usemtl {name}\nf 1/1/1 2/2/1 3/3/1\nf 1/1/1 3/3/1 4/4/1\n"
    )
    path = folder / f"{name}.obj"
    path.write_text(obj, encoding="utf-8")
    return path
