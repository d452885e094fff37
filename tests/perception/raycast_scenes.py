"""Small exact scenes for perception tests: a numpy ray caster of boxes and cylinders.

An overhead pinhole camera (perception.camera.CameraModel) looks at a table top (a
rectangle, with the floor 0.75 m below around it, optionally tilted), an optional shelf
platform with a magenta marker strip, and objects: boxes (tea bags, books), upright
cylinders (pill bottles) and cylinders lying down (markers); a box beside the table
stands in for the robot's torso. Every pixel's
ray is intersected exactly with every shape, so colour and depth agree to the pixel and
perspective (tall objects seen from the side, the raised shelf) is as a real camera has
it. Colours are given as OpenCV hues; faces are shaded by their tilt, which changes value,
not hue. Not a test module: the tests import it.
"""

import dataclasses
import functools
import math

import cv2
import numpy as np

from perception.calibration import Calibration, ShelfSpec, TableSpec
from perception.camera import CameraModel

TABLE_Z = 0.75
TABLE_RGB = (190, 182, 165)
FLOOR_RGB = (110, 110, 110)
TABLE = TableSpec(centre=(0.34, 0.0), size=(0.50, 0.90))
SHELF_RGB = (215, 215, 210)
MARKER_HUE = 163
HUES = {"red": 5.6, "orange": 16.9, "yellow": 28.1, "green": 61.9, "blue": 106.9, "purple": 140.6}
SHELF = ShelfSpec(
    top_height=0.12, size=(0.20, 0.30), marker_offset=(0.07, 0.0), marker_yaw=math.pi / 2, marker_size=(0.08, 0.03)
)


def overhead_camera(width: int = 640, height: int = 480, *, fov_y: float = math.radians(45.0), centre=(0.5, 0.0)) -> CameraModel:
    """A camera 1.0 m above the table looking straight down, x_C = -y_W, y_C = -x_W."""
    R_WC = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    X_WC = np.eye(4)
    X_WC[:3, :3] = R_WC
    X_WC[:3, 3] = [centre[0], centre[1], TABLE_Z + 1.0]
    return CameraModel.from_fov(width, height, fov_y, X_WC)


def calibration_of(
    camera: CameraModel, *, shelf: ShelfSpec | None = SHELF, table: TableSpec | None = TABLE
) -> Calibration:
    return Calibration.from_camera(camera, TABLE_Z, shelf=shelf, table=table)


def rgb_of_hue(hue: float, saturation: int = 220, value: int = 210) -> np.ndarray:
    hsv = np.array([[[int(round(hue)), saturation, value]]], np.uint8)
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)[0, 0].astype(np.float64)


@dataclasses.dataclass
class Box:
    """A box standing on its base: centre (x, y) of the footprint, size (lx, ly, lz)."""

    x: float
    y: float
    size: tuple[float, float, float]
    yaw: float = 0.0
    hue: float = HUES["green"]
    base: float = 0.0  # height of its base above the table
    rgb: tuple[float, float, float] | None = None


@dataclasses.dataclass
class Upright:
    """An upright cylinder: centre (x, y), radius, height."""

    x: float
    y: float
    radius: float
    length: float
    hue: float = HUES["orange"]
    base: float = 0.0


@dataclasses.dataclass
class Lying:
    """A cylinder lying on the table, its axis at angle yaw in the table plane."""

    x: float
    y: float
    radius: float
    length: float
    yaw: float = 0.0
    hue: float = HUES["blue"]
    base: float = 0.0


@dataclasses.dataclass
class Shelf:
    """The shelf platform at pose (x, y, yaw), with its marker."""

    x: float
    y: float
    yaw: float = 0.0
    spec: ShelfSpec = SHELF


@functools.lru_cache(maxsize=4)
def _rays(camera: CameraModel) -> tuple[np.ndarray, np.ndarray]:
    u, v = np.meshgrid(np.arange(camera.width, dtype=np.float64), np.arange(camera.height, dtype=np.float64))
    pix = np.stack([u.ravel(), v.ravel(), np.ones(u.size)], axis=1)
    rays_C = pix @ np.linalg.inv(camera.K).T  # z_C = 1: t along the ray is the depth
    return camera.p_WC, rays_C @ camera.X_WC[:3, :3].T


def _hit_box(o, d, centre, half, yaw):
    c, s = math.cos(yaw), math.sin(yaw)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    ol = (o - centre) @ R
    dl = d @ R
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (-half - ol) / dl
        t2 = (half - ol) / dl
    tmin = np.nanmax(np.minimum(t1, t2), axis=1)
    tmax = np.nanmin(np.maximum(t1, t2), axis=1)
    hit = (tmax >= tmin) & (tmin > 0)
    t = np.where(hit, tmin, np.inf)
    axis = np.argmax(np.minimum(t1, t2), axis=1)
    normal_l = np.zeros_like(d)
    normal_l[np.arange(len(d)), axis] = 1.0
    normal = normal_l @ R.T
    return t, normal


def _hit_cylinder_z(o, d, centre, radius, half_length):
    ox, oy = o[0] - centre[0], o[1] - centre[1]
    a = d[:, 0] ** 2 + d[:, 1] ** 2
    b = 2 * (ox * d[:, 0] + oy * d[:, 1])
    cc = ox**2 + oy**2 - radius**2
    disc = b**2 - 4 * a * cc
    with np.errstate(invalid="ignore", divide="ignore"):
        t_side = (-b - np.sqrt(disc)) / (2 * a)
    z_side = o[2] + t_side * d[:, 2]
    side_ok = (disc >= 0) & (np.abs(z_side - centre[2]) <= half_length) & (t_side > 0)
    t_top = (centre[2] + half_length - o[2]) / d[:, 2]
    px, py = ox + t_top * d[:, 0], oy + t_top * d[:, 1]
    top_ok = (px**2 + py**2 <= radius**2) & (t_top > 0)
    t = np.full(len(d), np.inf)
    t[side_ok] = t_side[side_ok]
    better = top_ok & (t_top < t)
    t[better] = t_top[better]
    normal = np.zeros_like(d)
    normal[:, 2] = 1.0
    side = side_ok & ~better
    hx, hy = ox + t * d[:, 0], oy + t * d[:, 1]
    normal[side] = np.column_stack([hx[side], hy[side], np.zeros(side.sum())]) / radius
    return t, normal


def _hit_cylinder_lying(o, d, centre, radius, half_length, yaw):
    # In the cylinder's frame its axis is x; a rotation by yaw about z maps it to W.
    c, s = math.cos(yaw), math.sin(yaw)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    ol = (o - centre) @ R
    dl = d @ R
    a = dl[:, 1] ** 2 + dl[:, 2] ** 2
    b = 2 * (ol[1] * dl[:, 1] + ol[2] * dl[:, 2])
    cc = ol[1] ** 2 + ol[2] ** 2 - radius**2
    disc = b**2 - 4 * a * cc
    with np.errstate(invalid="ignore", divide="ignore"):
        t_side = (-b - np.sqrt(disc)) / (2 * a)
        x_side = ol[0] + t_side * dl[:, 0]
        side_ok = (disc >= 0) & (np.abs(x_side) <= half_length) & (t_side > 0)
        t = np.where(side_ok, t_side, np.inf)
        normal_l = np.zeros_like(d)
        normal_l[:, 1] = ol[1] + t * dl[:, 1]
        normal_l[:, 2] = ol[2] + t * dl[:, 2]
        normal_l /= radius
        for sign in (-1.0, 1.0):
            t_cap = (sign * half_length - ol[0]) / dl[:, 0]
            py, pz = ol[1] + t_cap * dl[:, 1], ol[2] + t_cap * dl[:, 2]
            cap_ok = (py**2 + pz**2 <= radius**2) & (t_cap > 0) & (t_cap < t)
            t = np.where(cap_ok, t_cap, t)
            normal_l[cap_ok] = [sign, 0.0, 0.0]
    normal_l[~np.isfinite(t)] = 0.0
    return t, normal_l @ R.T


def _window(camera: CameraModel, centre, half_extent: float, height: float) -> np.ndarray:
    """Flat indices of the pixels whose rays may hit a shape inside the vertical box of
    half-width `half_extent` around `centre`, up to `height` above it."""
    corners = np.array(
        [[centre[0] + sx, centre[1] + sy, z] for sx in (-half_extent, half_extent) for sy in (-half_extent, half_extent)
         for z in (centre[2], centre[2] + height)]
    )
    uv = camera.project(corners)
    u0, v0 = np.maximum(np.floor(uv.min(axis=0)).astype(int) - 2, 0)
    u1, v1 = np.minimum(np.ceil(uv.max(axis=0)).astype(int) + 2, [camera.width - 1, camera.height - 1])
    u, v = np.meshgrid(np.arange(u0, u1 + 1), np.arange(v0, v1 + 1))
    return (v * camera.width + u).ravel()


def render(
    camera: CameraModel,
    objects=(),
    shelf: Shelf | None = None,
    *,
    noise: float = 0.0,
    depth_noise: float = 0.0,
    seed: int = 0,
    table: TableSpec = TABLE,
    tilt: float = 0.0,
):
    """(rgb, depth) of the scene: (H, W, 3) uint8 and (H, W) float32 camera-frame z (m).

    The table top is `table`'s rectangle, its surface z = TABLE_Z + tilt (x - x_table)
    (`tilt` a slope, m per m); beyond it the floor. Colour and depth noise are Gaussian,
    with standard deviations `noise` (0-255) and `depth_noise` (m)."""
    o, d_all = _rays(camera)
    cx = table.centre[0]
    # The (tilted) table plane, then the floor where its point lies off the top.
    best_t = (TABLE_Z + tilt * (o[0] - cx) - o[2]) / (d_all[:, 2] - tilt * d_all[:, 0])
    p = o + best_t[:, None] * d_all
    on_table = table.contains(p[:, 0], p[:, 1])
    best_t = np.where(on_table, best_t, (TABLE_Z - 0.75 - o[2]) / d_all[:, 2])
    colour = np.where(on_table[:, None], np.array(TABLE_RGB, np.float64), np.array(FLOOR_RGB, np.float64))
    light = np.array([0.2, 0.1, 1.0]) / np.linalg.norm([0.2, 0.1, 1.0])

    def paint(index, t, normal, rgb):
        closer = t < best_t[index]
        shade = 0.55 + 0.45 * np.abs(normal[closer] @ light)
        colour[index[closer]] = rgb[None, :] * shade[:, None]
        best_t[index[closer]] = t[closer]
        return index[closer]

    if shelf is not None:
        spec = shelf.spec
        h = spec.top_height
        index = _window(camera, (shelf.x, shelf.y, TABLE_Z), 0.5 * math.hypot(*spec.size), h)
        top = paint(
            index,
            *_hit_box(o, d_all[index], np.array([shelf.x, shelf.y, TABLE_Z + h / 2]), np.array([*spec.size, h]) / 2, shelf.yaw),
            np.array(SHELF_RGB, np.float64),
        )
        # The marker strip is painted on the shelf top (flat, so it changes no depth).
        p = o + best_t[top, None] * d_all[top]
        c, s = math.cos(shelf.yaw), math.sin(shelf.yaw)
        dx, dy = p[:, 0] - shelf.x, p[:, 1] - shelf.y
        xs, ys = c * dx + s * dy, -s * dx + c * dy
        ox, oy = spec.marker_offset
        cm, sm = math.cos(spec.marker_yaw), math.sin(spec.marker_yaw)
        mx, my = xs - ox, ys - oy
        along, across = cm * mx + sm * my, -sm * mx + cm * my
        on = (
            (np.abs(p[:, 2] - (TABLE_Z + h)) < 1e-6)
            & (np.abs(along) <= spec.marker_size[0] / 2)
            & (np.abs(across) <= spec.marker_size[1] / 2)
        )
        colour[top[on]] = rgb_of_hue(MARKER_HUE, 230, 235)
    for obj in objects:
        rgb = rgb_of_hue(obj.hue) if getattr(obj, "rgb", None) is None else np.array(obj.rgb, np.float64)
        base = TABLE_Z + obj.base
        if isinstance(obj, Box):
            reach = 0.5 * math.hypot(obj.size[0], obj.size[1])
            index = _window(camera, (obj.x, obj.y, base), reach, obj.size[2])
            centre = np.array([obj.x, obj.y, base + obj.size[2] / 2])
            paint(index, *_hit_box(o, d_all[index], centre, np.array(obj.size) / 2, obj.yaw), rgb)
        elif isinstance(obj, Upright):
            index = _window(camera, (obj.x, obj.y, base), obj.radius, obj.length)
            centre = np.array([obj.x, obj.y, base + obj.length / 2])
            paint(index, *_hit_cylinder_z(o, d_all[index], centre, obj.radius, obj.length / 2), rgb)
        elif isinstance(obj, Lying):
            index = _window(camera, (obj.x, obj.y, base), 0.5 * obj.length + obj.radius, 2 * obj.radius)
            centre = np.array([obj.x, obj.y, base + obj.radius])
            paint(index, *_hit_cylinder_lying(o, d_all[index], centre, obj.radius, obj.length / 2, obj.yaw), rgb)
        else:
            raise TypeError(f"unknown shape {obj!r}")
    rng = np.random.default_rng(seed)
    if noise > 0:
        colour = colour + rng.normal(0.0, noise, colour.shape)
    if depth_noise > 0:
        best_t = best_t + rng.normal(0.0, depth_noise, best_t.shape)
    rgb = np.clip(np.rint(colour), 0, 255).astype(np.uint8).reshape(camera.height, camera.width, 3)
    depth = best_t.astype(np.float32).reshape(camera.height, camera.width)
    return rgb, depth


def rectangle(centre, size, yaw: float = 0.0) -> np.ndarray:
    """Corners (4, 2) of a rectangle of `size` (along its x, y) centred at `centre`, turned by yaw."""
    hx, hy = size[0] / 2.0, size[1] / 2.0
    corners = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
    c, s = math.cos(yaw), math.sin(yaw)
    return corners @ np.array([[c, -s], [s, c]]).T + np.asarray(centre, dtype=np.float64)


def draw_polygons(
    image: np.ndarray, calibration: Calibration, polygons, *, height: float = 0.0
) -> np.ndarray:
    """Paint flat polygons lying `height` above the table into an image, through the
    calibration's homography, with sub-pixel vertices. `polygons` holds (corners (k, 2) in
    W, rgb) pairs; returns the image (painted in place)."""
    for corners, rgb in polygons:
        p_W = np.column_stack([corners, np.full(len(corners), calibration.table_z + height)])
        uv = calibration.world_to_pixel(p_W)
        # Vertices in 1/16 px: cv2.fillPoly rounds integer coordinates otherwise.
        points = np.rint(uv * 16.0).astype(np.int32).reshape(-1, 1, 2)
        cv2.fillPoly(image, [points], tuple(int(v) for v in rgb), lineType=cv2.LINE_8, shift=4)
    return image


def drawn_background(calibration: Calibration, shelf: Shelf | None = None) -> np.ndarray:
    """A flat table (and the top of a shelf with its marker, seen from above) drawn with
    OpenCV: no perspective of walls, no depth."""
    width, height = calibration.image_size
    image = np.empty((height, width, 3), np.uint8)
    image[:] = TABLE_RGB
    if shelf is not None:
        spec = shelf.spec
        top = rectangle((shelf.x, shelf.y), spec.size, shelf.yaw)
        draw_polygons(image, calibration, [(top, SHELF_RGB)], height=spec.top_height)
        c, s = math.cos(shelf.yaw), math.sin(shelf.yaw)
        ox, oy = spec.marker_offset
        centre = (shelf.x + c * ox - s * oy, shelf.y + s * ox + c * oy)
        marker = rectangle(centre, spec.marker_size, shelf.yaw + spec.marker_yaw)
        draw_polygons(image, calibration, [(marker, rgb_of_hue(MARKER_HUE, 230, 235))], height=spec.top_height)
    return image
