"""The pinhole camera model of the overhead camera (numpy only).

The camera frame C follows the OpenCV (and Drake RgbdSensor) convention: +z along the
optical axis, +x to the image's right, +y down the image. `X_WC` is the camera's pose
in the world (robot) frame W as a 4 x 4 homogeneous matrix. Depth images hold each
pixel's z in C (metres), as Drake's depth cameras render it.
"""

import dataclasses
from typing import Any

import numpy as np
import numpy.typing as npt

from perception.files import DataFormatError, check_keys, check_number, check_vector

FloatArray = npt.NDArray[np.float64]


@dataclasses.dataclass(frozen=True, eq=False)
class CameraModel:
    """Intrinsics and pose of a pinhole camera.

    Attributes:
        width: image width (px).
        height: image height (px).
        K: ndarray of shape (3, 3), the intrinsic matrix [[fx, 0, cx], [0, fy, cy], [0, 0, 1]].
        X_WC: ndarray of shape (4, 4), the camera's pose in the world frame.
    """

    width: int
    height: int
    K: FloatArray
    X_WC: FloatArray

    def __post_init__(self) -> None:
        K = np.array(self.K, dtype=np.float64).reshape(3, 3)
        X = np.array(self.X_WC, dtype=np.float64).reshape(4, 4)
        if self.width < 1 or self.height < 1:
            raise ValueError(f"camera size {self.width}x{self.height} must be positive")
        if not np.allclose(X[:3, :3] @ X[:3, :3].T, np.eye(3), atol=1e-6):
            raise ValueError("X_WC's rotation block is not orthonormal")
        for name, value in (("K", K), ("X_WC", X)):
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    @classmethod
    def from_fov(cls, width: int, height: int, fov_y: float, X_WC: npt.ArrayLike) -> "CameraModel":
        """A camera with square pixels, principal point at the image centre and vertical
        field of view `fov_y` (radians), as Drake's CameraConfig defines it."""
        fy = height / (2.0 * np.tan(fov_y / 2.0))
        K = np.array([[fy, 0.0, width / 2.0 - 0.5], [0.0, fy, height / 2.0 - 0.5], [0.0, 0.0, 1.0]])
        return cls(width, height, K, np.asarray(X_WC, dtype=np.float64))

    @property
    def p_WC(self) -> FloatArray:
        """The camera centre in the world frame."""
        return self.X_WC[:3, 3].copy()

    def project(self, p_W: npt.ArrayLike) -> FloatArray:
        """Pixels (u, v) of world points; shape (n, 3) -> (n, 2) (or (3,) -> (2,))."""
        P = np.atleast_2d(np.asarray(p_W, dtype=np.float64))
        R_CW = self.X_WC[:3, :3].T
        p_C = (P - self.X_WC[:3, 3]) @ R_CW.T
        uvw = p_C @ self.K.T
        uv = uvw[:, :2] / uvw[:, 2:3]
        return uv[0] if np.ndim(p_W) == 1 else uv

    def depth_of(self, p_W: npt.ArrayLike) -> FloatArray:
        """z in the camera frame of world points (what the depth image holds there)."""
        P = np.atleast_2d(np.asarray(p_W, dtype=np.float64))
        z = (P - self.X_WC[:3, 3]) @ self.X_WC[:3, 2]
        return z[0] if np.ndim(p_W) == 1 else z

    def unproject(self, uv: npt.ArrayLike, depth: npt.ArrayLike) -> FloatArray:
        """World points of pixels (n, 2) at camera-frame depths z (n,) -> (n, 3)."""
        UV = np.atleast_2d(np.asarray(uv, dtype=np.float64))
        z = np.asarray(depth, dtype=np.float64).reshape(-1)
        rays = np.column_stack([UV, np.ones(len(UV))]) @ np.linalg.inv(self.K).T
        p_C = rays * z[:, None]
        p_W = p_C @ self.X_WC[:3, :3].T + self.X_WC[:3, 3]
        return p_W[0] if np.ndim(uv) == 1 else p_W

    def to_json(self) -> dict[str, Any]:
        return {"width": self.width, "height": self.height, "K": self.K.tolist(), "X_WC": self.X_WC.tolist()}

    @classmethod
    def from_json(cls, data: Any, *, where: str = "camera") -> "CameraModel":
        check_keys(data, where, required=("width", "height", "K", "X_WC"))
        K = np.array([check_vector(r, f"{where}.K[{i}]", dim=3) for i, r in enumerate(data["K"])])
        X = np.array([check_vector(r, f"{where}.X_WC[{i}]", dim=4) for i, r in enumerate(data["X_WC"])])
        if K.shape != (3, 3) or X.shape != (4, 4):
            raise DataFormatError(where, "K must be 3 x 3 and X_WC 4 x 4")
        try:
            return cls(
                int(check_number(data["width"], f"{where}.width", lo=1)),
                int(check_number(data["height"], f"{where}.height", lo=1)),
                K,
                X,
            )
        except ValueError as err:
            raise DataFormatError(where, str(err)) from None
