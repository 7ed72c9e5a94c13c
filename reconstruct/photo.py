"""From a photograph of a capture to the rectified input the network was trained on.

A photo is read with OpenImageIO (JPEG, PNG, TIFF, EXR, HDR; 8-bit, 16-bit or float; EXIF
orientation applied); integer formats are taken as sRGB and decoded to linear, float formats as
linear already. The sample is then found in one of three ways, each giving the homography ``H``
with ``(u, v, 1) ~ H (x, y, 1)`` from *normalised sample coordinates* ``(x, y)`` (the sample
square is ``[-1/2, 1/2]^2``, ``x`` along world ``+x``, ``y`` along world ``+y``) to photo pixels
(``reconstruct.camera``'s convention: pixel ``(row i, col j)`` spans ``[j, j+1] x [i, i+1]``):

* :func:`homography_from_fov`: the camera stands where the capture geometry puts it, looks
  straight down, and has the given horizontal field of view; the sample is the mirror-configuration
  square of Eq. 8 (``CaptureSetup.fov_range``), projected by the pinhole.
* ``reconstruct.markers.detect_frame``: a printed ArUco frame around the sample.
* :func:`homography_from_crop`: a pixel rectangle given by hand (the camera assumed straight
  above, the rectangle's top edge at the sample's ``+y`` side).

:func:`rectify` resamples the sample square into an ``N x N`` image in the CONVENTIONS map
orientation (row 0 the ``+y`` edge, column 0 the ``-x`` edge), area-filtered so that a
many-megapixel photo does not alias.

Exposure (the documented choice): the network was trained on linear radiance with the screen's
white at radiance ``setup.intensity`` (1). A photo's linear values are taken to be in those units
times ``exposure`` (default 1: expose so that the screen's white would just reach the top of the
range, as the bundled example and :mod:`reconstruct.scene` do), and are divided by it.
``exposure="auto"`` instead matches the crop's mean to the mean radiance of the held-out
procedural materials rendered under the model's pattern: robust to an unknown exposure, but a
uniformly darker material then comes out with brighter albedo. White balance scales each channel so
a reference region (a grey card, or the frame's white paper) takes the colour a neutral surface has
*under the pattern* there (:func:`lit_neutral_colour`: the screen's light is coloured, and that
colour is part of what the network reads), keeping the region's luminance: it corrects the
camera's colour only, never the exposure.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import cv2
import numpy as np
import torch

from ltcrender.geometry import CaptureSetup
from svbrdf_base.errors import InputError

from .camera import PinholeCamera, fov_from_35mm_equivalent, fov_from_focal_length
from .imageio import read_camera_metadata, read_image

# Texels per side of the pattern that lights a white-balance reference (lit_neutral_colour).
NEUTRAL_PATTERN_TEXELS = 32
# Rec. 709 luminance weights (linear RGB).
LUMINANCE = np.array([0.2126, 0.7152, 0.0722])
# Rectify at most this many pixels per side before the area-filtered reduction (bounds memory).
RECTIFY_MAX_SIDE = 4096
# The sample's corners may lie this far (fraction of the image size) outside the photo and still
# be accepted: border pixels are replicated. Beyond it the geometry is wrong.
OUTSIDE_TOLERANCE = 0.002
# Maps of N x N texels need a sample that covers at least (N / MAX_UPSCALE)^2 photo pixels: beyond
# that the network sees an interpolated blur, not the material.
MAX_UPSCALE = 4
# A sample whose brightest percent of pixels stays below this radiance (the screen's white is 1)
# is black: the darkest of 48 held-out materials under the shipped pattern has its 99th
# percentile at 0.027, 27 times higher.
DARK_LIMIT = 1e-3


@dataclass
class Photo:
    """A photo decoded to linear RGB: ``linear`` ``[H, W, 3]`` float32, and its field of view
    (radians, horizontal, as displayed) when EXIF gave one."""

    path: str
    linear: np.ndarray
    fov_x: float | None
    fov_source: str

    @property
    def width(self) -> int:
        return int(self.linear.shape[1])

    @property
    def height(self) -> int:
        return int(self.linear.shape[0])


def _exif_fov(meta: dict[str, float]) -> tuple[float | None, str]:
    # The sensor's width, where given, is exact; EXIF rounds the 35 mm equivalent to whole mm.
    if "focal_mm" in meta and "sensor_width_mm" in meta:
        return fov_from_focal_length(meta["focal_mm"], meta["sensor_width_mm"]), \
            f"EXIF focal length {meta['focal_mm']:g} mm on a {meta['sensor_width_mm']:.3g} mm wide sensor"
    if "focal_35mm" in meta:
        return fov_from_35mm_equivalent(meta["focal_35mm"], int(meta["width"]), int(meta["height"])), \
            f"EXIF 35 mm equivalent focal length {meta['focal_35mm']:g} mm"
    return None, "none"


def read_photo(path: str | os.PathLike) -> Photo:
    """Read a colour photo as linear RGB (module docstring); InputError names the file otherwise."""
    name = os.fspath(path)
    pixels = read_image(name, linearize=True)
    channels = pixels.shape[2]
    if channels in (1, 2):
        raise InputError(f"{name}: a one-channel (grey) image; a colour photo of the capture is needed")
    if channels > 4:
        raise InputError(f"{name}: {channels} channels; expected an RGB or RGBA photo")
    linear = np.ascontiguousarray(pixels[..., :3])
    if not np.all(np.isfinite(linear)):
        raise InputError(f"{name}: contains NaN or infinite pixel values")
    np.maximum(linear, 0.0, out=linear)  # negative float pixels carry no light
    fov, source = _exif_fov(read_camera_metadata(name))
    return Photo(name, linear, fov, source)


# ------------------------------------------------------------------------------------ finding
def _normalised_to_world(setup: CaptureSetup) -> np.ndarray:
    return np.diag([setup.s, setup.s, 1.0])


def homography_from_fov(width: int, height: int, setup: CaptureSetup, fov_x: float) -> np.ndarray:
    """``H`` (module docstring) of the mirror-configuration sample seen by the setup's camera."""
    camera = PinholeCamera.looking_down(setup, width, height, fov_x)
    return camera.plane_homography() @ _normalised_to_world(setup)


def homography_from_crop(box: tuple[float, float, float, float]) -> np.ndarray:
    """``H`` of a hand-given pixel rectangle ``(x0, y0, x1, y1)`` (columns x, rows y; exclusive ends)."""
    x0, y0, x1, y1 = (float(v) for v in box)
    # u = x0 + (x + 1/2)(x1 - x0), v = y0 + (1/2 - y)(y1 - y0)
    return np.array([[x1 - x0, 0.0, (x0 + x1) / 2], [0.0, -(y1 - y0), (y0 + y1) / 2], [0.0, 0.0, 1.0]])


def sample_quad(homography: np.ndarray) -> np.ndarray:
    """(4, 2) pixel corners of the sample square in map order ((-x,+y), (+x,+y), (+x,-y), (-x,-y))."""
    corners = np.array([[-0.5, 0.5, 1.0], [0.5, 0.5, 1.0], [0.5, -0.5, 1.0], [-0.5, -0.5, 1.0]])
    p = corners @ np.asarray(homography, np.float64).T
    if np.any(p[:, 2] <= 0):
        raise InputError("the sample's corners project behind the camera: the geometry is inconsistent")
    return p[:, :2] / p[:, 2:]


def check_inside(quad: np.ndarray, width: int, height: int, what: str) -> None:
    """InputError unless the sample quad lies inside the photo (up to OUTSIDE_TOLERANCE)."""
    tol_u, tol_v = OUTSIDE_TOLERANCE * width, OUTSIDE_TOLERANCE * height
    inside = ((quad[:, 0] >= -tol_u) & (quad[:, 0] <= width + tol_u)
              & (quad[:, 1] >= -tol_v) & (quad[:, 1] <= height + tol_v))
    if not inside.all():
        corners = ", ".join(f"({u:.0f}, {v:.0f})" for u, v in quad)
        raise InputError(f"the sample region from {what} falls outside the {width}x{height} photo "
                         f"(corners {corners})")
    area = quad_area(quad)
    if area < 16:
        raise InputError(f"the sample region from {what} covers only {area:.0f} pixels of the photo")


def quad_area(quad: np.ndarray) -> float:
    """Area in pixels of a (4, 2) quad, from its diagonals."""
    d1, d2 = quad[2] - quad[0], quad[3] - quad[1]
    return float(0.5 * abs(d1[0] * d2[1] - d1[1] * d2[0]))


def check_resolution(quad: np.ndarray, size: int, what: str) -> None:
    """InputError unless the sample quad covers enough photo pixels for ``size x size`` maps
    (MAX_UPSCALE)."""
    side, need = math.sqrt(quad_area(quad)), size / MAX_UPSCALE
    if side < need:
        raise InputError(f"the sample region from {what} covers only about {side:.0f} x {side:.0f} pixels of the "
                         f"photo; {size} x {size} maps need at least {need:.0f} x {need:.0f}")


def check_lit(crop: torch.Tensor, what: str) -> None:
    """InputError if the rectified, exposed sample ``crop [..., 3, N, N]`` is black (DARK_LIMIT)."""
    brightest = crop.detach().amax(dim=-3).flatten().double().numpy()
    level = float(np.percentile(brightest, 99))
    if level < DARK_LIMIT:
        raise InputError(f"the sample region from {what} is black: 99 % of its pixels are below {level:.2g} of "
                         f"the screen's white (a lit sample reaches {DARK_LIMIT:g}); nothing to reconstruct: check "
                         "the exposure (--exposure) and that the screen shows the pattern")


# ------------------------------------------------------------------------------------ rectifying
def rectify(linear: np.ndarray, homography: np.ndarray, size: int) -> torch.Tensor:
    """The sample square resampled to ``[3, size, size]`` float32 in map orientation.

    The square is first warped (bilinear) at about the photo's own density along its longest side,
    then reduced by area averaging, so every photo pixel inside the sample contributes.
    """
    quad = sample_quad(homography)
    side = max(np.linalg.norm(quad[1] - quad[0]), np.linalg.norm(quad[2] - quad[1]),
               np.linalg.norm(quad[3] - quad[2]), np.linalg.norm(quad[0] - quad[3]))
    native = int(min(max(math.ceil(side), size), RECTIFY_MAX_SIDE))
    # cv2 pixel index k sits at continuous coordinate k + 0.5 in our convention (both directions).
    shift = np.array([[1.0, 0.0, -0.5], [0.0, 1.0, -0.5], [0.0, 0.0, 1.0]])
    out_to_norm = np.array([[1.0 / native, 0.0, -0.5 + 0.5 / native],
                            [0.0, -1.0 / native, 0.5 - 0.5 / native], [0.0, 0.0, 1.0]])
    out_to_photo = shift @ np.asarray(homography, np.float64) @ out_to_norm
    warped = cv2.warpPerspective(linear, out_to_photo, (native, native),
                                 flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_REPLICATE)
    if native != size:
        warped = cv2.resize(warped, (size, size), interpolation=cv2.INTER_AREA)
    return torch.from_numpy(np.ascontiguousarray(warped.transpose(2, 0, 1), dtype=np.float32))


# ------------------------------------------------------------------------------------ colour
def region_mean(linear: np.ndarray, box: tuple[float, float, float, float], what: str) -> np.ndarray:
    """Mean linear RGB of a pixel rectangle ``(x0, y0, x1, y1)`` of the photo."""
    height, width = linear.shape[:2]
    x0, y0, x1, y1 = (int(round(v)) for v in box)
    if not (0 <= x0 < x1 <= width and 0 <= y0 < y1 <= height):
        raise InputError(f"{what} {x0},{y0},{x1},{y1} lies outside the {width}x{height} photo or is empty")
    mean = linear[y0:y1, x0:x1].reshape(-1, 3).mean(0).astype(np.float64)
    if mean.min() <= 0:
        raise InputError(f"{what} {x0},{y0},{x1},{y1} is black in some channel; pick a lit grey or white region")
    return mean


def white_balance_gains(reference_rgb: np.ndarray, expected_rgb: np.ndarray | None = None) -> np.ndarray:
    """Per-channel gains turning the observed ``reference_rgb`` into the colour ``expected_rgb`` a
    neutral surface has there (default grey), keeping the observed luminance."""
    reference_rgb = np.asarray(reference_rgb, np.float64)
    expected = np.ones(3) if expected_rgb is None else np.asarray(expected_rgb, np.float64)
    if expected.min() <= 0:
        raise InputError("the white-balance reference receives no light in some colour channel from the pattern")
    return expected / reference_rgb * float(LUMINANCE @ reference_rgb) / float(LUMINANCE @ expected)


def lit_neutral_colour(points: np.ndarray, pattern: torch.Tensor, setup: CaptureSetup) -> np.ndarray:
    """Mean linear RGB radiance of a white Lambertian surface at ``points`` (``(N, 2)`` normalised
    sample coordinates on the table) lit by the screen showing ``pattern``: the colour a grey card
    or white paper *should* have, since the pattern's colour is part of the capture's lighting and
    white balance must correct only the camera. The pattern is area-reduced to 32 x 32 texels
    (a diffuse surface's irradiance is smooth in it)."""
    from ltcrender.exact import render_exact

    pts = np.asarray(points, np.float64) * setup.s
    world = np.concatenate([pts, np.zeros((len(pts), 1))], 1)[None]  # [1, N, 3]
    maps = torch.zeros(1, 10, 1, len(pts), dtype=torch.float64)
    maps[:, 2] = 1.0  # normal +z
    maps[:, 3:6] = 1.0  # white diffuse
    maps[:, 6] = 1.0  # roughness (no specular: k_s = 0)
    reduced = pattern.detach().double()
    side = max(reduced.shape[-2:])
    if side > NEUTRAL_PATTERN_TEXELS:
        k = -(-side // NEUTRAL_PATTERN_TEXELS)
        reduced = torch.nn.functional.avg_pool2d(reduced[None], k, ceil_mode=True)[0]
    radiance = render_exact(maps, reduced.float(), setup, supersample=1, points=world)
    return radiance[0].double().mean(dim=(1, 2)).numpy()


def box_points(homography: np.ndarray, box: tuple[float, float, float, float], count: int = 16) -> np.ndarray:
    """(count^2, 2) normalised sample coordinates of a grid of points in a photo pixel rectangle."""
    x0, y0, x1, y1 = (float(v) for v in box)
    u, v = np.meshgrid(np.linspace(x0, x1, count + 2)[1:-1], np.linspace(y0, y1, count + 2)[1:-1])
    uv1 = np.stack([u.ravel(), v.ravel(), np.ones(u.size)], 1) @ np.linalg.inv(homography).T
    return uv1[:, :2] / uv1[:, 2:]


def exposure_scale(crop: torch.Tensor, exposure: float | str, reference_mean: float | None) -> float:
    """The factor that brings a rectified crop to the model's radiance units (module docstring)."""
    if exposure == "auto":
        if reference_mean is None:
            raise ValueError("exposure 'auto' needs the reference mean radiance")
        mean = float(crop.mean())
        if mean <= 0:
            raise InputError("the sample region is black: nothing to reconstruct")
        return reference_mean / mean
    value = float(exposure)
    if not (math.isfinite(value) and value > 0):
        raise InputError(f"exposure must be a positive number or 'auto', got {exposure!r}")
    return 1.0 / value


def reference_mean_radiance(pattern: torch.Tensor, setup: CaptureSetup, size: int, count: int = 8) -> float:
    """Mean radiance of the first ``count`` held-out procedural materials rendered (LTC) under
    ``pattern``: the level ``exposure="auto"`` brings a crop to."""
    import ltcrender

    from . import procedural

    maps = torch.stack([procedural.generate(seed, size) for seed in procedural.test_seeds(count)])
    return float(ltcrender.render(maps, pattern.detach(), setup).mean())
