"""Calibration of the overhead camera to the table: the image-to-table homography.

The calibration of record is a homography `H_WI` from image pixels (u, v) to points
(x, y) of the table plane in the world (robot) frame W, fitted with OpenCV from
correspondences between known table points and their pixels (paper §III: "localized in
robot world coordinates using a fixed homography from the image plane to the table
plane"). Points above the table are seen through the same pixel as the point of the
table behind them along the camera ray, so the homography alone places them too far from
the camera's nadir. Two more numbers correct that:

- the camera centre p_WC: a point at height h above the table whose pixel maps to the
  table point p_H lies at p_WC + (p_H - p_WC) * (H - h) / H, with H the camera's height
  above the table;
- the inverse depth of the table plane, 1 / z_table(u, v) = a u + b v + c (exact for a
  pinhole camera and a plane): a pixel of depth z sees a point at height
  h = H * (1 - z / z_table(u, v)).

`ShelfSpec` holds what is known of the shelf (its height, size and where its marker sits
on it), which perception needs to turn the marker's pose into the shelf's pose and to
tell the shelf from what stands on it or beside it; `TableSpec` the table top's outline,
which tells an object on the table from whatever else rises above the table's plane in
view (the robot's torso, the room). Both are the fixtures' known dimensions, measured
once, not seen per scene. The whole calibration round-trips through JSON.

numpy and OpenCV only.
"""

import dataclasses
import math
import os
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from perception.camera import CameraModel
from perception.files import (
    DataFormatError,
    check_keys,
    check_number,
    check_vector,
    read_json,
    write_json_atomic,
)

FloatArray = npt.NDArray[np.float64]

CALIBRATION_FORMAT = "grounded-goals.calibration"
CALIBRATION_VERSION = 1


@dataclasses.dataclass(frozen=True)
class ShelfSpec:
    """The known geometry of the transportable shelf and of its marker.

    The shelf frame S has its origin at the centre of the shelf top, x along the shelf's
    depth and y along its width; its yaw is about the world's z axis.

    Attributes:
        top_height: height of the shelf top above the table plane (m).
        size: (depth along x_S, width along y_S) of the shelf top (m).
        marker_offset: (x, y) of the marker strip's centre in S (m).
        marker_yaw: angle of the marker's long axis in S (rad), e.g. pi/2 for a strip
            along the shelf's width.
        marker_size: (length, width) of the marker strip (m).
        nominal_yaw: the shelf yaw its layouts vary about (rad); a strip's axis is only
            known up to 180 degrees, and the yaw nearer to this one is chosen.
    """

    top_height: float = 0.12
    size: tuple[float, float] = (0.20, 0.30)
    marker_offset: tuple[float, float] = (0.07, 0.0)
    marker_yaw: float = math.pi / 2
    marker_size: tuple[float, float] = (0.08, 0.03)
    nominal_yaw: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.top_height) and self.top_height >= 0.0):
            raise ValueError(f"shelf top_height={self.top_height!r} must be a finite height >= 0 (m)")
        for name in ("size", "marker_size"):
            value = tuple(float(v) for v in getattr(self, name))
            if len(value) != 2 or not all(math.isfinite(v) and v > 0 for v in value):
                raise ValueError(f"shelf {name}={getattr(self, name)!r} must be two positive lengths (m)")
            object.__setattr__(self, name, value)
        offset = tuple(float(v) for v in self.marker_offset)
        if len(offset) != 2 or not all(math.isfinite(v) for v in offset):
            raise ValueError(f"shelf marker_offset={self.marker_offset!r} must be a finite (x, y) in S (m)")
        object.__setattr__(self, "marker_offset", offset)
        for name in ("marker_yaw", "nominal_yaw"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"shelf {name}={getattr(self, name)!r} must be a finite angle (rad)")

    def marker_area(self) -> float:
        return self.marker_size[0] * self.marker_size[1]

    def shelf_pose_from_marker(self, p_WM: npt.ArrayLike, marker_axis_W: float) -> tuple[float, float, float]:
        """The shelf's pose (x, y, yaw) from the marker's centre and long-axis angle in W.

        Args:
            p_WM: (x, y) of the marker's centre on the table plane, world frame.
            marker_axis_W: angle of the marker's long axis in W (rad); either direction.

        Returns:
            (x, y, yaw) of the shelf frame S in W, yaw wrapped to (-pi, pi].
        """
        yaw = marker_axis_W - self.marker_yaw
        # The strip's axis has two directions; the layout's yaw range is far narrower than
        # 180 degrees about the nominal yaw, so the nearer branch is the shelf's.
        if abs(_wrap(yaw - self.nominal_yaw)) > math.pi / 2:
            yaw += math.pi
        yaw = _wrap(yaw)
        c, s = math.cos(yaw), math.sin(yaw)
        ox, oy = self.marker_offset
        p = np.asarray(p_WM, dtype=np.float64).reshape(2)
        return (float(p[0] - (c * ox - s * oy)), float(p[1] - (s * ox + c * oy)), yaw)

    def to_json(self) -> dict[str, Any]:
        return {
            "top_height": self.top_height,
            "size": list(self.size),
            "marker_offset": list(self.marker_offset),
            "marker_yaw": self.marker_yaw,
            "marker_size": list(self.marker_size),
            "nominal_yaw": self.nominal_yaw,
        }

    @classmethod
    def from_json(cls, data: Any, *, where: str = "shelf") -> "ShelfSpec":
        keys = ("top_height", "size", "marker_offset", "marker_yaw", "marker_size", "nominal_yaw")
        check_keys(data, where, required=keys)
        try:
            return cls(
                top_height=check_number(data["top_height"], f"{where}.top_height", lo=0.0),
                size=tuple(check_vector(data["size"], f"{where}.size", dim=2).tolist()),
                marker_offset=tuple(check_vector(data["marker_offset"], f"{where}.marker_offset", dim=2).tolist()),
                marker_yaw=check_number(data["marker_yaw"], f"{where}.marker_yaw"),
                marker_size=tuple(check_vector(data["marker_size"], f"{where}.marker_size", dim=2).tolist()),
                nominal_yaw=check_number(data["nominal_yaw"], f"{where}.nominal_yaw"),
            )
        except ValueError as err:
            if isinstance(err, DataFormatError):
                raise
            raise DataFormatError(where, str(err)) from None


@dataclasses.dataclass(frozen=True)
class TableSpec:
    """The known outline of the table top (a rectangle in the table plane).

    Attributes:
        centre: (x, y) of the top's centre in W (m).
        size: (extent along x_T, extent along y_T) of the top (m).
        yaw: angle of the top's x_T axis in W (rad).
    """

    centre: tuple[float, float] = (0.0, 0.0)
    size: tuple[float, float] = (1.0, 1.0)
    yaw: float = 0.0

    def __post_init__(self) -> None:
        centre = tuple(float(v) for v in self.centre)
        if len(centre) != 2 or not all(math.isfinite(v) for v in centre):
            raise ValueError(f"table centre={self.centre!r} must be a finite (x, y) in W (m)")
        size = tuple(float(v) for v in self.size)
        if len(size) != 2 or not all(math.isfinite(v) and v > 0 for v in size):
            raise ValueError(f"table size={self.size!r} must be two positive lengths (m)")
        if not math.isfinite(self.yaw):
            raise ValueError(f"table yaw={self.yaw!r} must be a finite angle (rad)")
        object.__setattr__(self, "centre", centre)
        object.__setattr__(self, "size", size)
        object.__setattr__(self, "yaw", float(self.yaw))

    def contains(self, x: npt.ArrayLike, y: npt.ArrayLike, *, margin: float = 0.0) -> npt.NDArray[np.bool_]:
        """Whether points (x, y) in W lie on the top, grown by `margin` (m) on every side."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        dx = np.asarray(x) - self.centre[0]
        dy = np.asarray(y) - self.centre[1]
        return (np.abs(c * dx + s * dy) <= 0.5 * self.size[0] + margin) & (
            np.abs(-s * dx + c * dy) <= 0.5 * self.size[1] + margin
        )

    def corners(self) -> FloatArray:
        """The top's four corners (4, 2) in W, counter-clockwise."""
        return shelf_to_world((*self.centre, self.yaw), _rectangle(self.size))

    def to_json(self) -> dict[str, Any]:
        return {"centre": list(self.centre), "size": list(self.size), "yaw": self.yaw}

    @classmethod
    def from_json(cls, data: Any, *, where: str = "table") -> "TableSpec":
        check_keys(data, where, required=("centre", "size", "yaw"))
        try:
            return cls(
                centre=tuple(check_vector(data["centre"], f"{where}.centre", dim=2).tolist()),
                size=tuple(check_vector(data["size"], f"{where}.size", dim=2).tolist()),
                yaw=check_number(data["yaw"], f"{where}.yaw"),
            )
        except ValueError as err:
            if isinstance(err, DataFormatError):
                raise
            raise DataFormatError(where, str(err)) from None


def _rectangle(size: tuple[float, float]) -> FloatArray:
    """Corners (4, 2) of a rectangle of `size` centred at the origin, counter-clockwise."""
    hx, hy = 0.5 * size[0], 0.5 * size[1]
    return np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])


def shelf_to_world(shelf_pose: tuple[float, float, float], p_S: npt.ArrayLike) -> FloatArray:
    """(x, y) in W of points (n, 2) (or (2,)) given in the shelf frame S."""
    x, y, yaw = shelf_pose
    c, s = math.cos(yaw), math.sin(yaw)
    P = np.atleast_2d(np.asarray(p_S, dtype=np.float64))
    out = np.column_stack([x + c * P[:, 0] - s * P[:, 1], y + s * P[:, 0] + c * P[:, 1]])
    return out[0] if np.ndim(p_S) == 1 else out


def world_to_shelf(shelf_pose: tuple[float, float, float], p_W: npt.ArrayLike) -> FloatArray:
    """(x, y) in the shelf frame S of table-plane points (n, 2) (or (2,)) given in W."""
    x, y, yaw = shelf_pose
    c, s = math.cos(yaw), math.sin(yaw)
    P = np.atleast_2d(np.asarray(p_W, dtype=np.float64))
    dx, dy = P[:, 0] - x, P[:, 1] - y
    out = np.column_stack([c * dx + s * dy, -s * dx + c * dy])
    return out[0] if np.ndim(p_W) == 1 else out


def _wrap(angle: float) -> float:
    """Angle wrapped to (-pi, pi]."""
    wrapped = math.remainder(angle, 2.0 * math.pi)
    return math.pi if wrapped == -math.pi else wrapped


@dataclasses.dataclass(frozen=True, eq=False)
class Calibration:
    """The overhead camera's calibration to the table plane.

    Attributes:
        image_size: (width, height) of the images it applies to (px).
        H_WI: ndarray of shape (3, 3), the homography from pixels (u, v, 1) to table-plane
            points (x, y, 1) in the world frame (the calibration of record).
        table_z: height of the table plane in W (m).
        p_WC: ndarray of shape (3,), the camera centre in W.
        inverse_depth_plane: ndarray of shape (3,), (a, b, c) with
            1 / z_table(u, v) = a u + b v + c, z_table the camera-frame depth of the table.
        reprojection_rms_m: RMS residual (m, on the table) of the homography over the
            correspondences it was fitted to; a quality figure.
        shelf: the shelf's known geometry, or None for a scene without a shelf.
        table: the table top's known outline, or None when unknown (then whatever rises
            above the table plane anywhere in view may be taken for an object).
    """

    image_size: tuple[int, int]
    H_WI: FloatArray
    table_z: float
    p_WC: FloatArray
    inverse_depth_plane: FloatArray
    reprojection_rms_m: float = 0.0
    shelf: ShelfSpec | None = None
    table: TableSpec | None = None

    def __post_init__(self) -> None:
        width, height = (int(v) for v in self.image_size)
        if width < 1 or height < 1:
            raise ValueError(f"image_size={self.image_size!r} must be a positive (width, height) in pixels")
        object.__setattr__(self, "image_size", (width, height))
        arrays = {
            "H_WI": (np.array(self.H_WI, dtype=np.float64), (3, 3)),
            "p_WC": (np.array(self.p_WC, dtype=np.float64).reshape(-1), (3,)),
            "inverse_depth_plane": (np.array(self.inverse_depth_plane, dtype=np.float64).reshape(-1), (3,)),
        }
        for name, (value, shape) in arrays.items():
            if value.shape != shape or not np.all(np.isfinite(value)):
                raise ValueError(f"{name} must be a finite array of shape {shape}, got {value.tolist()}")
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        if abs(np.linalg.det(self.H_WI)) < 1e-15:
            raise ValueError(f"H_WI={self.H_WI.tolist()} is singular; refit it from non-collinear points")
        if not math.isfinite(self.table_z):
            raise ValueError(f"table_z={self.table_z!r} must be a finite height (m)")
        if self.camera_height <= 0.0:
            raise ValueError(
                f"the camera centre p_WC={self.p_WC.tolist()} must lie above the table plane "
                f"z={self.table_z} (an overhead camera)"
            )
        H_IW = np.linalg.inv(self.H_WI)
        H_IW.setflags(write=False)
        object.__setattr__(self, "_H_IW", H_IW)

    @classmethod
    def from_camera(
        cls,
        camera: CameraModel,
        table_z: float,
        *,
        shelf: ShelfSpec | None = None,
        table: TableSpec | None = None,
        grid: int = 7,
        margin_px: float = 20.0,
        pixel_centre: float = 0.0,
    ) -> "Calibration":
        """Calibrate from a camera model: a grid of table points projected into the image.

        The correspondences stand in for the marks a person would measure on a real table;
        the homography is fitted to them with `cv2.findHomography`.

        Args:
            camera: the overhead camera (its pose must look down at the table).
            table_z: height of the table plane in W (m).
            shelf: the shelf's known geometry, if the scene has one.
            table: the table top's outline, if known.
            grid: points per image side in the correspondence grid (>= 2).
            margin_px: distance of the outermost grid points from the image border (px).
            pixel_centre: where the centre of pixel (0, 0) lies in the camera model's
                image coordinates: 0 when K follows OpenCV, 0.5 when it follows Drake's
                renderer (whose K puts the top-left pixel's centre at (0.5, 0.5)). The
                homography maps pixel indices, as images are indexed.
        """
        if grid < 2:
            raise ValueError(f"grid={grid!r} must be >= 2 (at least four correspondences)")
        # Pixels of a grid over the image, the table points they see, and back: projecting
        # table points is how a measured calibration target would give them.
        us = np.linspace(margin_px, camera.width - 1 - margin_px, grid)
        vs = np.linspace(margin_px, camera.height - 1 - margin_px, grid)
        uv_seed = np.array([(u, v) for v in vs for u in us])
        p_W = _table_points_of_pixels(camera, uv_seed, table_z)
        uv = camera.project(p_W) - pixel_centre
        depths = camera.depth_of(p_W)
        if np.any(depths <= 0.0):
            raise ValueError("the table plane is behind the camera for some pixels; check X_WC and table_z")
        return cls.from_correspondences(
            uv,
            p_W[:, :2],
            table_z=table_z,
            p_WC=camera.p_WC,
            depths=depths,
            image_size=(camera.width, camera.height),
            shelf=shelf,
            table=table,
        )

    @classmethod
    def from_correspondences(
        cls,
        uv: npt.ArrayLike,
        p_table: npt.ArrayLike,
        *,
        table_z: float,
        p_WC: npt.ArrayLike,
        depths: npt.ArrayLike,
        image_size: tuple[int, int],
        shelf: ShelfSpec | None = None,
        table: TableSpec | None = None,
    ) -> "Calibration":
        """Fit the calibration to measured correspondences.

        Args:
            uv: ndarray of shape (n, 2), pixels of known table points (n >= 4).
            p_table: ndarray of shape (n, 2), those points' (x, y) on the table plane in W.
            table_z: height of the table plane in W (m).
            p_WC: the camera centre in W (m).
            depths: ndarray of shape (n,), the depth image's values at those pixels (m).
            image_size: (width, height) of the images (px).
            shelf: the shelf's known geometry, if the scene has one.
            table: the table top's outline, if known.
        """
        UV = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        P = np.asarray(p_table, dtype=np.float64).reshape(-1, 2)
        z = np.asarray(depths, dtype=np.float64).reshape(-1)
        if not (len(UV) == len(P) == len(z)):
            raise ValueError(
                f"correspondences disagree in number: {len(UV)} pixels, {len(P)} table points, {len(z)} depths"
            )
        if len(UV) < 4:
            raise ValueError(f"a homography needs at least 4 correspondences, got {len(UV)}")
        if not (np.all(np.isfinite(UV)) and np.all(np.isfinite(P)) and np.all(np.isfinite(z)) and np.all(z > 0)):
            raise ValueError("correspondences must be finite and depths positive")
        for name, points in (("pixels", UV), ("table points", P)):
            spread = np.linalg.svd(points - points.mean(axis=0), compute_uv=False)
            if spread[1] <= 1e-9 * max(spread[0], 1e-300):
                raise ValueError(f"the {name} of the correspondences are collinear; spread them over the table")
        H_WI, _ = cv2.findHomography(UV.astype(np.float32), P.astype(np.float32), 0)
        if H_WI is None:
            raise ValueError("cv2.findHomography found no homography: are the table points collinear?")
        H_WI = H_WI / H_WI[2, 2]
        residual = _apply_homography(H_WI, UV) - P
        rms = float(np.sqrt(np.mean(np.sum(residual**2, axis=1))))
        # 1/z of a plane is affine in the pixel coordinates; least squares over the pixels.
        A = np.column_stack([UV, np.ones(len(UV))])
        plane, *_ = np.linalg.lstsq(A, 1.0 / z, rcond=None)
        return cls(
            image_size=image_size,
            H_WI=H_WI,
            table_z=float(table_z),
            p_WC=np.asarray(p_WC, dtype=np.float64),
            inverse_depth_plane=plane,
            reprojection_rms_m=rms,
            shelf=shelf,
            table=table,
        )

    @property
    def camera_height(self) -> float:
        """Height H of the camera centre above the table plane (m)."""
        return float(self.p_WC[2] - self.table_z)

    @property
    def H_IW(self) -> FloatArray:
        """The inverse homography, table-plane (x, y, 1) in W to pixels."""
        return self._H_IW  # type: ignore[attr-defined]

    def pixel_size(self, height: float = 0.0) -> float:
        """Side (m) of one pixel's footprint on a plane `height` above the table, at the
        image centre (an overhead camera's scale is nearly uniform)."""
        u0, v0 = (self.image_size[0] - 1) / 2.0, (self.image_size[1] - 1) / 2.0
        p = _apply_homography(self.H_WI, np.array([[u0, v0], [u0 + 1.0, v0], [u0, v0 + 1.0]]))
        a, b = p[1] - p[0], p[2] - p[0]
        side = math.sqrt(abs(a[0] * b[1] - a[1] * b[0]))
        return side * (self.camera_height - height) / self.camera_height

    def table_point(self, uv: npt.ArrayLike) -> FloatArray:
        """Table-plane (x, y) in W seen at pixels (n, 2) -> (n, 2) (or (2,) -> (2,))."""
        out = _apply_homography(self.H_WI, np.atleast_2d(np.asarray(uv, dtype=np.float64)))
        return out[0] if np.ndim(uv) == 1 else out

    def table_depth(self, uv: npt.ArrayLike) -> FloatArray:
        """The depth z_table the table plane would have at pixels (n, 2) -> (n,)."""
        UV = np.atleast_2d(np.asarray(uv, dtype=np.float64))
        a, b, c = self.inverse_depth_plane
        out = 1.0 / (a * UV[:, 0] + b * UV[:, 1] + c)
        return out[0] if np.ndim(uv) == 1 else out

    def table_depth_image(self) -> npt.NDArray[np.float32]:
        """The depth image of the bare table plane, shape (height, width)."""
        width, height = self.image_size
        a, b, c = self.inverse_depth_plane
        u = np.arange(width, dtype=np.float64)[None, :]
        v = np.arange(height, dtype=np.float64)[:, None]
        return (1.0 / (a * u + b * v + c)).astype(np.float32)

    def height_from_depth(self, uv: npt.ArrayLike, depth: npt.ArrayLike) -> FloatArray:
        """Height above the table (m) of the points seen at pixels (n, 2) with depths (n,)."""
        z = np.asarray(depth, dtype=np.float64).reshape(-1)
        out = self.camera_height * (1.0 - z / np.atleast_1d(self.table_depth(uv)))
        return out[0] if np.ndim(uv) == 1 else out

    def correct_for_height(self, p_table: npt.ArrayLike, height: npt.ArrayLike) -> FloatArray:
        """Where a point at `height` above the table really lies, given the table point
        p_H its pixel maps to: p_WC + (p_H - p_WC) (H - h) / H, in (x, y).

        Args:
            p_table: ndarray of shape (n, 2) (or (2,)), table-plane points from `table_point`.
            height: ndarray of shape (n,) (or a number), the points' heights above the table (m).
        """
        P = np.atleast_2d(np.asarray(p_table, dtype=np.float64))
        h = np.broadcast_to(np.asarray(height, dtype=np.float64).reshape(-1), (len(P),))
        scale = (self.camera_height - h) / self.camera_height
        out = self.p_WC[:2] + (P - self.p_WC[:2]) * scale[:, None]
        return out[0] if np.ndim(p_table) == 1 else out

    def pixel_to_world(self, uv: npt.ArrayLike, *, height: npt.ArrayLike = 0.0) -> FloatArray:
        """World points (n, 3) seen at pixels (n, 2) that lie `height` above the table."""
        UV = np.atleast_2d(np.asarray(uv, dtype=np.float64))
        h = np.broadcast_to(np.asarray(height, dtype=np.float64).reshape(-1), (len(UV),))
        xy = self.correct_for_height(self.table_point(UV), h)
        out = np.column_stack([xy, self.table_z + h])
        return out[0] if np.ndim(uv) == 1 else out

    def world_to_pixel(self, p_W: npt.ArrayLike) -> FloatArray:
        """Pixels (n, 2) of world points (n, 3) (or (3,) -> (2,)), through the homography."""
        P = np.atleast_2d(np.asarray(p_W, dtype=np.float64))
        h = P[:, 2] - self.table_z
        scale = self.camera_height / (self.camera_height - h)
        p_table = self.p_WC[:2] + (P[:, :2] - self.p_WC[:2]) * scale[:, None]
        out = _apply_homography(self.H_IW, p_table)
        return out[0] if np.ndim(p_W) == 1 else out

    def to_json(self) -> dict[str, Any]:
        return {
            "format": CALIBRATION_FORMAT,
            "version": CALIBRATION_VERSION,
            "image_size": list(self.image_size),
            "H_WI": self.H_WI.tolist(),
            "table_z": self.table_z,
            "p_WC": self.p_WC.tolist(),
            "inverse_depth_plane": self.inverse_depth_plane.tolist(),
            "reprojection_rms_m": self.reprojection_rms_m,
            "shelf": None if self.shelf is None else self.shelf.to_json(),
            "table": None if self.table is None else self.table.to_json(),
        }

    @classmethod
    def from_json(cls, data: Any, *, where: str = "calibration") -> "Calibration":
        check_keys(
            data,
            where,
            required=("format", "version", "image_size", "H_WI", "table_z", "p_WC", "inverse_depth_plane"),
            optional=("reprojection_rms_m", "shelf", "table"),
        )
        if data["format"] != CALIBRATION_FORMAT:
            raise DataFormatError(f"{where}.format", f"expected {CALIBRATION_FORMAT!r}, got {data['format']!r}")
        if data["version"] != CALIBRATION_VERSION:
            raise DataFormatError(
                f"{where}.version",
                f"this is version {data['version']!r}; this program reads version {CALIBRATION_VERSION}",
            )
        H = data["H_WI"]
        if not isinstance(H, list) or len(H) != 3:
            raise DataFormatError(f"{where}.H_WI", f"expected 3 rows of 3 numbers, got {H!r:.80}")
        H_WI = np.array([check_vector(r, f"{where}.H_WI[{i}]", dim=3) for i, r in enumerate(H)])
        size = check_vector(data["image_size"], f"{where}.image_size", dim=2)
        shelf = data.get("shelf")
        table = data.get("table")
        try:
            return cls(
                image_size=(int(size[0]), int(size[1])),
                H_WI=H_WI,
                table_z=check_number(data["table_z"], f"{where}.table_z"),
                p_WC=check_vector(data["p_WC"], f"{where}.p_WC", dim=3),
                inverse_depth_plane=check_vector(data["inverse_depth_plane"], f"{where}.inverse_depth_plane", dim=3),
                reprojection_rms_m=check_number(data.get("reprojection_rms_m", 0.0), f"{where}.reprojection_rms_m", lo=0.0),
                shelf=None if shelf is None else ShelfSpec.from_json(shelf, where=f"{where}.shelf"),
                table=None if table is None else TableSpec.from_json(table, where=f"{where}.table"),
            )
        except DataFormatError:
            raise
        except ValueError as err:
            raise DataFormatError(where, str(err)) from None

    def save(self, path: str | os.PathLike) -> Path:
        """Write the calibration atomically as JSON."""
        return write_json_atomic(path, self.to_json())

    @classmethod
    def load(cls, path: str | os.PathLike) -> "Calibration":
        """Read and validate a calibration file; errors name the file and the field."""
        data = read_json(path, what="calibration")
        try:
            return cls.from_json(data)
        except DataFormatError as err:
            raise err.with_path(path) from None


def _apply_homography(H: FloatArray, points: FloatArray) -> FloatArray:
    """H applied to points (n, 2) -> (n, 2)."""
    q = points @ H[:, :2].T + H[:, 2]
    return q[:, :2] / q[:, 2:3]


def _table_points_of_pixels(camera: CameraModel, uv: FloatArray, table_z: float) -> FloatArray:
    """Where the rays of pixels (n, 2) meet the plane z = table_z, (n, 3)."""
    rays_C = np.column_stack([uv, np.ones(len(uv))]) @ np.linalg.inv(camera.K).T
    rays_W = rays_C @ camera.X_WC[:3, :3].T
    p_WC = camera.p_WC
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (table_z - p_WC[2]) / rays_W[:, 2]
    if not np.all(np.isfinite(t)) or np.any(t <= 0):
        raise ValueError(
            f"some pixel rays of the camera at {p_WC.tolist()} never reach the table plane z={table_z}; "
            "the camera must look down at the table"
        )
    return p_WC + rays_W * t[:, None]
