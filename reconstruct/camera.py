"""The photographing camera: a pinhole over the table plane ``z = 0`` of the capture (Fig. 4).

Pixel coordinates are continuous ``(u, v)``: ``u`` along image columns (to the right), ``v``
along rows (downwards); pixel ``(row i, col j)`` covers ``[j, j + 1] x [i, i + 1]``, so its centre
is ``(j + 0.5, i + 0.5)``. The principal point is the image centre and pixels are square.

The camera frame is ``x`` = image right, ``y`` = image down, ``z`` = optical axis (forwards).
:meth:`PinholeCamera.looking_down` puts the pinhole where the capture geometry puts it and aims it
straight down with image right = world ``+x`` and image down = world ``-y``: the photo then shows
the sample in the orientation of its maps (CONVENTIONS section 2), off-centre to the right because
the camera sits on the screen's ``-x`` side. A real camera is never exactly there; ``yaw`` and
``tilt`` turn it about its own axes for tests and simulations.

For a plane, the pinhole projection is a homography (:meth:`PinholeCamera.plane_homography`): the
whole photo-to-map warp is one 3 x 3 matrix.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ltcrender.geometry import CaptureSetup

# 35 mm film's diagonal: the reference of EXIF's FocalLengthIn35mmFilm (CIPA DC-008).
FILM_35MM_DIAGONAL_MM = math.hypot(36.0, 24.0)
# Camera-to-world rotation of a camera looking straight down: image right = +x, image down = -y,
# optical axis = -z (columns are the camera's axes in world coordinates).
_LOOKING_DOWN = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])


def _rotation(axis: int, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    r = np.eye(3)
    r[i, i], r[i, j], r[j, i], r[j, j] = c, -s, s, c
    return r


@dataclass(frozen=True)
class PinholeCamera:
    """A pinhole camera: ``position`` (3,) world, ``rotation`` 3 x 3 camera-to-world, image size in
    pixels and ``fov_x`` the full horizontal field of view in radians."""

    position: tuple[float, float, float]
    rotation: tuple[tuple[float, float, float], ...]
    width: int
    height: int
    fov_x: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", tuple(float(x) for x in np.asarray(self.position).reshape(3)))
        r = np.asarray(self.rotation, np.float64).reshape(3, 3)
        if not np.allclose(r.T @ r, np.eye(3), atol=1e-9) or np.linalg.det(r) < 0:
            raise ValueError("rotation: expected a proper rotation matrix (orthonormal, det +1)")
        object.__setattr__(self, "rotation", tuple(tuple(float(x) for x in row) for row in r))
        if int(self.width) < 1 or int(self.height) < 1:
            raise ValueError(f"image size: expected positive width and height, got {self.width} x {self.height}")
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))
        if not (math.isfinite(self.fov_x) and 0 < self.fov_x < math.pi):
            raise ValueError(f"fov_x: expected an angle in (0, 180) degrees, got {math.degrees(self.fov_x):.6g}")

    @classmethod
    def looking_down(cls, setup: CaptureSetup, width: int, height: int, fov_x: float, yaw: float = 0.0,
                     tilt: tuple[float, float] = (0.0, 0.0)) -> PinholeCamera:
        """The camera of ``setup`` (at ``setup.camera_position()``) aimed straight down, then turned by
        ``tilt`` (radians about its own x and y axes) and ``yaw`` (about its optical axis)."""
        turn = _rotation(0, tilt[0]) @ _rotation(1, tilt[1]) @ _rotation(2, yaw)
        return cls(tuple(setup.camera_position()), _LOOKING_DOWN @ turn, width, height, fov_x)

    # ------------------------------------------------------------------ intrinsics
    @property
    def focal_px(self) -> float:
        """Focal length in pixels."""
        return self.width / 2 / math.tan(self.fov_x / 2)

    def intrinsics(self) -> np.ndarray:
        """3 x 3 ``K``: camera-frame direction to homogeneous pixel coordinates."""
        f = self.focal_px
        return np.array([[f, 0.0, self.width / 2], [0.0, f, self.height / 2], [0.0, 0.0, 1.0]])

    # ------------------------------------------------------------------ projection
    def project(self, points: np.ndarray) -> np.ndarray:
        """``[..., 3]`` world points -> ``[..., 2]`` pixel coordinates ``(u, v)``.

        Raises ValueError for a point on or behind the camera's image plane.
        """
        p = np.asarray(points, np.float64)
        local = (p - np.asarray(self.position)) @ np.asarray(self.rotation)  # R^T (p - c), row vectors
        if np.any(local[..., 2] <= 0):
            raise ValueError("project: a point lies behind the camera")
        f = self.focal_px
        return np.stack([f * local[..., 0] / local[..., 2] + self.width / 2,
                         f * local[..., 1] / local[..., 2] + self.height / 2], -1)

    def plane_homography(self) -> np.ndarray:
        """3 x 3 ``H`` with ``(u, v, 1) ~ H (x, y, 1)`` for world points ``(x, y, 0)`` of the table."""
        c = np.asarray(self.position)
        plane = np.array([[1.0, 0.0, -c[0]], [0.0, 1.0, -c[1]], [0.0, 0.0, -c[2]]])  # (x, y, 1) -> p - c
        return self.intrinsics() @ np.asarray(self.rotation).T @ plane

    def unproject_to_plane(self, pixels: np.ndarray) -> np.ndarray:
        """``[..., 2]`` pixel coordinates -> ``[..., 3]`` world points where their rays meet ``z = 0``."""
        uv1 = np.concatenate([np.asarray(pixels, np.float64), np.ones(np.shape(pixels)[:-1] + (1,))], -1)
        xyw = uv1 @ np.linalg.inv(self.plane_homography()).T
        xy = xyw[..., :2] / xyw[..., 2:3]
        return np.concatenate([xy, np.zeros(xy.shape[:-1] + (1,))], -1)


def sample_corners(setup: CaptureSetup) -> np.ndarray:
    """(4, 3) the sample square's corners in map order: (row 0, col 0), (row 0, col W), (row H, col W),
    (row H, col 0), i.e. world (-x, +y), (+x, +y), (+x, -y), (-x, -y)."""
    half = setup.s / 2
    return np.array([[-half, half, 0.0], [half, half, 0.0], [half, -half, 0.0], [-half, -half, 0.0]])


def sample_in_image(setup: CaptureSetup, camera: PinholeCamera) -> np.ndarray:
    """(4, 2) pixel coordinates of :func:`sample_corners` in the photo."""
    return camera.project(sample_corners(setup))


def fov_from_focal_length(focal_mm: float, sensor_width_mm: float) -> float:
    """Horizontal FOV (radians) from a focal length and the sensor's width along the image's width."""
    if not (focal_mm > 0 and sensor_width_mm > 0):
        raise ValueError(f"focal length and sensor width must be positive, got {focal_mm}, {sensor_width_mm}")
    return 2 * math.atan(sensor_width_mm / (2 * focal_mm))


def fov_from_35mm_equivalent(focal_35mm: float, width: int, height: int) -> float:
    """Horizontal FOV (radians) from EXIF's FocalLengthIn35mmFilm, which matches diagonals: the image's
    diagonal field of view equals that of a 36 x 24 mm frame behind that lens."""
    if not focal_35mm > 0:
        raise ValueError(f"35 mm equivalent focal length must be positive, got {focal_35mm}")
    sensor_width = FILM_35MM_DIAGONAL_MM * width / math.hypot(width, height)
    return fov_from_focal_length(focal_35mm, sensor_width)


def focal_35mm_equivalent(fov_x: float, width: int, height: int) -> float:
    """Inverse of :func:`fov_from_35mm_equivalent` (for writing EXIF)."""
    sensor_width = FILM_35MM_DIAGONAL_MM * width / math.hypot(width, height)
    return sensor_width / (2 * math.tan(fov_x / 2))
