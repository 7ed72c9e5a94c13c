"""The capture geometry of the paper's Fig. 4 and the perturbations of its Fig. 5.

World frame (docs/conventions.md section 1): right-handed, z up. The sample is the square
``|x|, |y| <= s/2`` at ``z = 0``; the screen an ``l x l`` rectangle at ``z = h`` emitting
downwards; the camera a pinhole at height ``h`` on the screen's ``-x`` side, ``delta`` from its
near edge, looking down. With ``s = l/2`` and the sample centred on the origin, the camera is at
``x_c = -(delta/2 + l/4)`` and the screen spans ``x in [x_c + delta, x_c + delta + l]``,
``y in [-l/2, l/2]``: every sample point then sees the screen in the mirror direction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

DEFAULT_L, DEFAULT_H, DEFAULT_DELTA = 1.0, 1.0, 0.1


def _rotation_xy(tilt_x: float, tilt_y: float) -> np.ndarray:
    """Rotation by ``tilt_x`` about x, then ``tilt_y`` about y (radians)."""
    cx, sx, cy, sy = math.cos(tilt_x), math.sin(tilt_x), math.cos(tilt_y), math.sin(tilt_y)
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    return ry @ rx


@dataclass(frozen=True)
class CaptureSetup:
    """Screen, camera and sample of one capture (lengths in any unit: only ratios matter).

    ``light_shift`` moves the screen in its plane (x, y); ``light_tilt`` rotates it about its
    own x and y axes through its centre (radians); ``intensity`` scales its radiance.
    """

    l: float = DEFAULT_L
    h: float = DEFAULT_H
    delta: float = DEFAULT_DELTA
    s: float | None = None
    light_shift: tuple[float, float] = (0.0, 0.0)
    light_tilt: tuple[float, float] = (0.0, 0.0)
    intensity: float = 1.0

    def __post_init__(self) -> None:
        if self.s is None:
            object.__setattr__(self, "s", self.l / 2)
        object.__setattr__(self, "light_shift", tuple(float(x) for x in self.light_shift))
        object.__setattr__(self, "light_tilt", tuple(float(x) for x in self.light_tilt))
        for name in ("l", "h", "s", "intensity"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name}: must be a positive finite number, got {value}")
        if not (math.isfinite(self.delta) and self.delta >= 0):
            raise ValueError(f"delta: must be a finite number >= 0, got {self.delta}")
        if len(self.light_shift) != 2 or len(self.light_tilt) != 2:
            raise ValueError("light_shift and light_tilt: expected two numbers each (x, y)")
        if not all(map(math.isfinite, self.light_shift + self.light_tilt)):
            raise ValueError("light_shift and light_tilt: must be finite")
        if max(abs(t) for t in self.light_tilt) >= math.pi / 2:
            raise ValueError(f"light_tilt: must stay below 90 degrees, got {self.light_tilt}")

    # ------------------------------------------------------------------ geometry
    @property
    def camera_x(self) -> float:
        return -(self.delta / 2 + self.l / 4)

    def camera_position(self) -> np.ndarray:
        """(3,) the pinhole."""
        return np.array([self.camera_x, 0.0, self.h])

    def light_center(self) -> np.ndarray:
        x0 = self.camera_x + self.delta + self.l / 2
        return np.array([x0 + self.light_shift[0], self.light_shift[1], self.h])

    def light_rotation(self) -> np.ndarray:
        return _rotation_xy(*self.light_tilt)

    def light_normal(self) -> np.ndarray:
        """(3,) the emitting direction (downwards when untilted)."""
        return self.light_rotation() @ np.array([0.0, 0.0, -1.0])

    def light_corners(self) -> np.ndarray:
        """(4, 3) the screen's corners, counter-clockwise seen from the sample.

        In pattern order: (row 0, col 0), (row 0, col W), (row H, col W), (row H, col 0), i.e.
        the (-x, +y), (+x, +y), (+x, -y), (-x, -y) corners of the untilted screen.
        """
        half = self.l / 2
        local = np.array([[-half, half, 0], [half, half, 0], [half, -half, 0], [-half, -half, 0]])
        return self.light_center() + local @ self.light_rotation().T

    def surface_points(self, height: int, width: int) -> np.ndarray:
        """(H, W, 3) the world point of each map texel (docs/conventions.md section 2)."""
        j = (np.arange(width) + 0.5) / width
        i = (np.arange(height) + 0.5) / height
        x = (-0.5 + j)[None, :] * self.s
        y = (0.5 - i)[:, None] * self.s
        return np.stack(np.broadcast_arrays(x, y, np.zeros((height, width))), -1).astype(np.float64)

    def fov_range(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """The camera's angular range (radians, from its optical axis) that sees the sample.

        Horizontal: ``(arctan(delta / 2h), arctan((delta + l) / 2h))`` as the paper's Eq. 8
        prints it (for ``s = l/2``; in general ``arctan((-s/2 - x_c)/h)`` to
        ``arctan((s/2 - x_c)/h)``). Vertical: ``+-arctan(s / 2h)`` = ``+-arctan(l / 4h)`` for
        ``s = l/2``: the printed ``arctan(l / 2h)`` would fit a sample as tall as the whole
        screen, which the mirror condition does not allow (see tests/test_geometry.py).
        """
        xc = self.camera_x
        horizontal = (math.atan((-self.s / 2 - xc) / self.h), math.atan((self.s / 2 - xc) / self.h))
        half_v = math.atan(self.s / (2 * self.h))
        return horizontal, (-half_v, half_v)

    def key(self) -> tuple:
        """The values that define the capture (for checking a model against its setup)."""
        return (self.l, self.h, self.delta, self.s, self.light_shift, self.light_tilt, self.intensity)

    def to_dict(self) -> dict:
        return {"l": self.l, "h": self.h, "delta": self.delta, "s": self.s,
                "light_shift": list(self.light_shift), "light_tilt": list(self.light_tilt),
                "intensity": self.intensity}

    @classmethod
    def from_dict(cls, d: dict) -> CaptureSetup:
        return cls(l=float(d["l"]), h=float(d["h"]), delta=float(d["delta"]), s=float(d["s"]),
                   light_shift=tuple(d.get("light_shift", (0, 0))), light_tilt=tuple(d.get("light_tilt", (0, 0))),
                   intensity=float(d.get("intensity", 1.0)))

    def same_geometry(self, other: CaptureSetup, rel_tol: float = 1e-6) -> bool:
        """Whether two setups have the same shape (ratios of l, h, delta, s; shift and tilt)."""
        a = np.array([self.h / self.l, self.delta / self.l, self.s / self.l,
                      self.light_shift[0] / self.l, self.light_shift[1] / self.l, *self.light_tilt])
        b = np.array([other.h / other.l, other.delta / other.l, other.s / other.l,
                      other.light_shift[0] / other.l, other.light_shift[1] / other.l, *other.light_tilt])
        return bool(np.allclose(a, b, rtol=rel_tol, atol=rel_tol))
