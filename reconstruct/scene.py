"""Simulated capture photos: the table, the printed marker frame and the sample as the camera sees them.

:func:`simulate_photo` renders a whole capture scene on the table plane ``z = 0`` with the exact
renderer (``ltcrender.exact.render_exact``, Eq. 1 over every screen texel, view vectors to
``setup.camera_position()``), lit by the screen showing ``pattern``:

* the **table**: a procedural wood (or, with ``table_seed=None``, a plain dark matte surface),
  rough (``r >= 0.55``, ``k_s = 0.04``), covering the camera's whole footprint;
* optionally the **paper frame** (:mod:`reconstruct.markers`): diffuse white paper (albedo 0.8)
  with black markers (0.03), roughness 0.8, specular 0.04, lying around the sample;
* the **sample** in its square ``|x|, |y| <= s/2``.

Speed and sampling (the documented choices):

* The table and frame are rendered on one world-aligned *canvas* whose texels are no larger than
  the smallest footprint of a photo pixel (so the canvas is at least as dense as the photo
  everywhere), under the pattern area-downsampled to at most ``surround_pattern`` (32) texels a
  side: their GGX lobes (``alpha >= 0.3``) are far wider than a 1/32 screen texel seen from the
  table, so the coarse pattern changes their radiance by well under a percent.
* The sample is rendered at its map resolution ``N`` (one radiance value per map texel, as in
  training) under the full pattern, or at ``sample_px`` with the maps bilinearly upsampled. The
  photo then shows no detail finer than the maps; where the sample covers fewer photo pixels than
  ``N`` it is first area-reduced, so it never aliases.
* Both are warped into the photo through ``camera.plane_homography()`` (``cv2.warpPerspective``,
  inverse map, bilinear) at ``supersample`` x the photo's resolution, composited there with the
  sample's exact square as the mask, and box-filtered down: the sample's edges are anti-aliased
  and the canvas is sampled at twice the photo's density.

Values: the photo is ``exposure x`` linear radiance, so the screen's white (radiance
``setup.intensity``, 1) maps to 1.0 at ``exposure = 1`` (``reconstruct.photo`` reads photos in
those units). Sensor noise (:class:`SensorNoise`) is shot noise (Poisson in photo-electrons,
``electrons_at_white`` of them for a value of 1) plus Gaussian read noise, seeded; noisy values
may dip slightly below 0 in the dark (:func:`write_photo` clips to [0, 1]).

``svbrdf-simulate`` (cli/simulate_photo.py) is the command that simulates a photo of a procedural
material under a model's pattern (the bundled example is made by ``scripts/make_example.sh``).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np
import OpenImageIO as oiio
import torch

from ltcrender.exact import render_exact
from ltcrender.geometry import CaptureSetup

from .camera import PinholeCamera, focal_35mm_equivalent
from .encoding import linear_to_srgb
from .imageio import write_pixels
from .markers import FrameLayout, frame_albedo

__all__ = ["SensorNoise", "table_material", "simulate_photo", "write_photo", "PAPER_ROUGHNESS", "PAPER_SPECULAR"]

PAPER_ROUGHNESS = 0.8
PAPER_SPECULAR = 0.04
TABLE_SPECULAR = 0.04
PLAIN_TABLE_ALBEDO = 0.04
PLAIN_TABLE_ROUGHNESS = 0.9
SURROUND_PATTERN = 32
MAX_CANVAS_TEXELS = 24_000_000
# Wood tones (sRGB) of the procedural table.
_WOOD_SRGB = ((0.55, 0.38, 0.24), (0.45, 0.30, 0.18), (0.62, 0.47, 0.32), (0.36, 0.25, 0.16))
# The table's noise lattices cover |x|, |y| <= this (world units); points beyond repeat the edge.
_LATTICE_EXTENT = 8.0


@dataclass(frozen=True)
class SensorNoise:
    """Shot noise of ``electrons_at_white`` photo-electrons for a value of 1, and Gaussian read
    noise of standard deviation ``read_sigma`` (linear units)."""

    electrons_at_white: float = 10000.0  # a small sensor's full well at base ISO
    read_sigma: float = 0.0005


# ------------------------------------------------------------------------------------ table
def _value_noise(rng: np.random.Generator, x: np.ndarray, y: np.ndarray, cell: float) -> np.ndarray:
    """Smooth noise in [-1, 1]-ish at world points: a random lattice of ``cell`` spacing, bicubic."""
    n = int(math.ceil(2 * _LATTICE_EXTENT / cell)) + 4
    lattice = rng.uniform(-1.0, 1.0, (n, n)).astype(np.float32)
    map_x = ((x + _LATTICE_EXTENT) / cell + 1.5).astype(np.float32)
    map_y = ((y + _LATTICE_EXTENT) / cell + 1.5).astype(np.float32)
    return cv2.remap(lattice, map_x, map_y, cv2.INTER_CUBIC, borderMode=cv2.BORDER_REPLICATE)


def table_material(seed: int | None, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``[10, H, W]`` float32 SVBRDF of the table at world points ``x, y`` (each ``[H, W]``).

    ``seed`` an int: a procedural wood (planks with grain lines along a random direction, a random
    tone, roughness 0.55-0.8, flat normals); ``None``: a plain dark matte surface (albedo 0.04,
    roughness 0.9). Defined in world coordinates, so any footprint shows the same table.
    """
    x = np.asarray(x, np.float64)
    y = np.asarray(y, np.float64)
    out = np.zeros((10,) + x.shape, np.float32)
    out[2] = 1.0
    if seed is None:
        out[3:6] = PLAIN_TABLE_ALBEDO
        out[6] = PLAIN_TABLE_ROUGHNESS
        out[7:10] = TABLE_SPECULAR * 0.5
        return out
    rng = np.random.default_rng([int(seed), 0x7AB1E])
    theta = rng.uniform(0, math.pi)
    along = x * math.cos(theta) + y * math.sin(theta)
    across = -x * math.sin(theta) + y * math.cos(theta)
    plank_width = rng.uniform(0.18, 0.3)
    warp = 0.04 * _value_noise(rng, x, y, 0.35) + 0.002 * _value_noise(rng, x, y, 0.12)
    plank = np.floor(across / plank_width)
    # Each plank its own tone and grain offset; a dark groove between planks.
    tones = rng.uniform(0.8, 1.15, 64)
    offsets = rng.uniform(0, 1, 64)
    index = np.mod(plank, 64).astype(np.int64)
    period = rng.uniform(0.012, 0.025)
    phase = (across + warp) / period + offsets[index]
    grain = np.abs(np.sin(math.pi * phase)) ** 6  # thin dark late-wood lines
    fine = _value_noise(rng, along * 0.15, across * 3.0, 0.02)  # streaks along the grain
    groove = np.exp(-(((across / plank_width - plank) * plank_width) / 0.002) ** 2)
    base = np.array(_WOOD_SRGB[int(rng.integers(len(_WOOD_SRGB)))]) ** 2.2
    shade = tones[index] * (1.0 - 0.35 * grain) * (1.0 + 0.08 * fine) * (1.0 - 0.6 * groove)
    out[3:6] = np.clip(base[:, None, None] * shade[None], 0.0, 1.0)
    out[6] = np.clip(rng.uniform(0.55, 0.7) + 0.1 * grain + 0.05 * fine, 0.55, 0.8)
    out[7:10] = TABLE_SPECULAR
    return out


def _paper_material(rgba: np.ndarray) -> np.ndarray:
    out = np.zeros((10,) + rgba.shape[:2], np.float32)
    out[2] = 1.0
    out[3:6] = np.moveaxis(rgba[..., :3], -1, 0)
    out[6] = PAPER_ROUGHNESS
    out[7:10] = PAPER_SPECULAR
    return out


# ------------------------------------------------------------------------------------ geometry
def _pixel_to_world(camera: PinholeCamera) -> np.ndarray:
    return np.linalg.inv(camera.plane_homography())


def _footprint(camera: PinholeCamera) -> tuple[np.ndarray, float]:
    """World (4, 2) points where the photo's corners meet the table, and the smallest world length
    of one photo pixel there (the canvas texel that keeps the canvas as dense as the photo)."""
    w, h = camera.width, camera.height
    corners = np.array([[0, 0], [w, 0], [w, h], [0, h], [w / 2, h / 2]], np.float64)
    k_inv = np.linalg.inv(camera.intrinsics())
    rays = np.concatenate([corners, np.ones((5, 1))], 1) @ k_inv.T @ np.asarray(camera.rotation).T
    # Every corner ray must go down to the table at a sane distance (no horizon in the photo).
    if np.any(rays[:, 2] >= -0.05 * np.linalg.norm(rays, axis=1)):
        raise ValueError("camera: part of the photo looks above the table's horizon; tilt the camera less")
    hinv = _pixel_to_world(camera)

    def world(p: np.ndarray) -> np.ndarray:
        q = np.concatenate([p, np.ones((len(p), 1))], 1) @ hinv.T
        return q[:, :2] / q[:, 2:]

    base = world(corners)
    smallest = math.inf
    for p, q in zip(corners, base, strict=True):
        jac = np.stack([world(p[None] + [[1.0, 0.0]])[0] - q, world(p[None] + [[0.0, 1.0]])[0] - q], 1)
        smallest = min(smallest, float(np.linalg.svd(jac, compute_uv=False).min()))
    return base[:4], smallest


def _area_downsample(pattern: torch.Tensor, limit: int) -> torch.Tensor:
    _, hp, wp = pattern.shape
    if max(hp, wp) <= limit:
        return pattern
    scale = limit / max(hp, wp)
    size = (max(1, round(wp * scale)), max(1, round(hp * scale)))
    image = np.ascontiguousarray(pattern.detach().cpu().numpy().transpose(1, 2, 0), np.float32)
    small = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
    return torch.from_numpy(np.ascontiguousarray(np.clip(small, 0.0, 1.0).transpose(2, 0, 1)))


def _upsample_maps(svbrdf: torch.Tensor, size: int) -> torch.Tensor:
    maps = torch.nn.functional.interpolate(svbrdf[None].double(), size=(size, size), mode="bilinear",
                                           align_corners=False)[0]
    maps[0:3] = maps[0:3] / maps[0:3].norm(dim=0, keepdim=True).clamp_min(1e-8)
    maps[3:10] = maps[3:10].clamp(0.0, 1.0)
    return maps.float()


# cv2 pixel index k sits at continuous coordinate k + 0.5 in our convention.
_CV_TO_OURS = np.array([[1.0, 0.0, 0.5], [0.0, 1.0, 0.5], [0.0, 0.0, 1.0]])
_OURS_TO_CV = np.linalg.inv(_CV_TO_OURS)


def _grid_from_world(x0: float, y_top: float, texel_x: float, texel_y: float) -> np.ndarray:
    """World (x, y, 1) -> cv2 indices of a grid whose column 0 starts at x0, row 0 at y_top (going down)."""
    return _OURS_TO_CV @ np.array([[1 / texel_x, 0.0, -x0 / texel_x], [0.0, -1 / texel_y, y_top / texel_y],
                                   [0.0, 0.0, 1.0]])


# ------------------------------------------------------------------------------------ the photo
def simulate_photo(svbrdf: torch.Tensor, pattern: torch.Tensor, setup: CaptureSetup, camera: PinholeCamera, *,
                   frame: FrameLayout | None = None, table_seed: int | None = 0, exposure: float = 1.0,
                   noise: SensorNoise | None = SensorNoise(), seed: int = 0, surround_pattern: int = SURROUND_PATTERN,
                   supersample: int = 2, sample_px: int | None = None, sample_supersample: int | None = None,
                   progress: Callable[[str], None] | None = None) -> np.ndarray:
    """A photo of the capture scene (module docstring): float32 ``[H, W, 3]`` linear RGB.

    Args:
        svbrdf: ``[10, N, M]`` maps of the sample (CONVENTIONS section 2), covering the square
            ``|x|, |y| <= setup.s / 2``.
        pattern: ``[3, Hp, Wp]`` the screen's pattern, values in [0, 1].
        setup: the capture geometry (screen, sample size, intensity).
        camera: the photographing camera; its pinhole must be ``setup.camera_position()`` (the
            renderer's view vectors point there), its orientation and FOV are free.
        frame: the printed marker frame lying around the sample, or None.
        table_seed: the procedural table (:func:`table_material`; None for a plain dark one).
        exposure: photo = exposure x radiance.
        noise: sensor noise, or None for a noiseless photo; ``seed`` seeds it.
        surround_pattern: the table and frame are lit by the pattern area-reduced to at most this
            many texels a side.
        supersample: photo-resolution factor of the warp and composite (then box-filtered).
        sample_px: render the sample at this many texels a side (maps bilinearly upsampled)
            instead of its map resolution.
        sample_supersample: the exact renderer's sub-samples per screen texel axis for the sample
            (``None``: its automatic choice, up to 5 for the smoothest maps, which dominates the
            cost; 2 is about 6 x faster and still far below 8-bit quantisation for ``r >= 0.08``).
        progress: called with a short message before each rendering stage.
    """
    say = progress or (lambda message: None)
    svbrdf = torch.as_tensor(svbrdf).detach().cpu().float()
    if svbrdf.dim() != 3 or svbrdf.shape[0] != 10:
        raise ValueError(f"svbrdf: expected [10, N, M] maps, got shape {tuple(svbrdf.shape)}")
    pattern = torch.as_tensor(pattern).detach().cpu().float()
    if not np.allclose(camera.position, setup.camera_position(), atol=1e-9 * max(setup.l, setup.h)):
        raise ValueError(f"camera: its pinhole {camera.position} must be the setup's camera position "
                         f"{tuple(setup.camera_position())} (the renderer views from there)")
    if not (math.isfinite(exposure) and exposure > 0):
        raise ValueError(f"exposure: must be a positive number, got {exposure}")
    if supersample < 1:
        raise ValueError(f"supersample: must be a positive integer, got {supersample}")
    s = setup.s

    # --- the canvas: table and frame on a world grid at least as dense as the photo
    footprint, pixel_world = _footprint(camera)
    texel = pixel_world
    x0, y0 = footprint.min(0) - 2 * texel
    x1, y1 = footprint.max(0) + 2 * texel
    cw, ch = int(math.ceil((x1 - x0) / texel)), int(math.ceil((y1 - y0) / texel))
    if cw * ch > MAX_CANVAS_TEXELS:
        raise ValueError(f"camera: the table canvas would need {cw} x {ch} texels; tilt the camera less "
                         "or lower the photo's resolution")
    xs = x0 + (np.arange(cw) + 0.5) * texel
    ys = y1 - (np.arange(ch) + 0.5) * texel
    gx, gy = np.meshgrid(xs, ys)
    material = table_material(table_seed, gx, gy)
    if frame is not None:
        region = (x0 / s, (x0 + cw * texel) / s, (y1 - ch * texel) / s, y1 / s)
        rgba = frame_albedo(frame, s / texel, region)
        if rgba.shape[:2] != (ch, cw):  # rounding of the region's size: crop or pad to the canvas
            padded = np.zeros((ch, cw, 4), np.float32)
            hh, ww = min(ch, rgba.shape[0]), min(cw, rgba.shape[1])
            padded[:hh, :ww] = rgba[:hh, :ww]
            rgba = padded
        alpha = rgba[..., 3][None]
        material = alpha * _paper_material(rgba) + (1.0 - alpha) * material  # normals are flat in both
    small = _area_downsample(pattern, surround_pattern)
    points = np.stack([gx, gy, np.zeros_like(gx)], -1)
    say(f"rendering the table{' and frame' if frame is not None else ''}: {cw} x {ch} texels under a "
        f"{small.shape[2]} x {small.shape[1]} pattern")
    canvas = render_exact(torch.from_numpy(material)[None], small, setup, points=points)[0]
    canvas = np.ascontiguousarray(canvas.numpy().transpose(1, 2, 0), np.float32)
    del material, points, gx, gy

    # --- the sample at its map resolution (or sample_px) under the full pattern
    maps = svbrdf if sample_px is None else _upsample_maps(svbrdf, int(sample_px))
    say(f"rendering the sample: {maps.shape[2]} x {maps.shape[1]} texels under a "
        f"{pattern.shape[2]} x {pattern.shape[1]} pattern")
    sample = render_exact(maps[None], pattern, setup, supersample=sample_supersample)[0]
    sample = np.ascontiguousarray(sample.numpy().transpose(1, 2, 0), np.float32)
    corners_px = camera.project(np.array([[-s / 2, s / 2, 0], [s / 2, s / 2, 0], [s / 2, -s / 2, 0],
                                          [-s / 2, -s / 2, 0]]))
    side = max(np.linalg.norm(corners_px - np.roll(corners_px, 1, 0), axis=1)) * supersample
    if max(sample.shape[:2]) > side:  # more texels than photo samples: area-reduce first (no aliasing)
        n = max(1, int(math.ceil(side)))
        sample = cv2.resize(sample, (n, n), interpolation=cv2.INTER_AREA)

    # --- warp both into the photo at supersample x, composite with the square's exact mask
    k = supersample
    w, h = camera.width * k, camera.height * k
    sub_to_photo = np.array([[1.0 / k, 0.0, 0.5 / k], [0.0, 1.0 / k, 0.5 / k], [0.0, 0.0, 1.0]])
    sub_to_world = _pixel_to_world(camera) @ sub_to_photo  # cv2 index of a sub-pixel -> world (x, y, 1)
    to_canvas = _grid_from_world(x0, y1, texel, texel) @ sub_to_world
    flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
    photo = cv2.warpPerspective(canvas, to_canvas, (w, h), flags=flags, borderMode=cv2.BORDER_REPLICATE)
    sh, sw = sample.shape[:2]
    to_sample = _grid_from_world(-s / 2, s / 2, s / sw, s / sh) @ sub_to_world
    warped = cv2.warpPerspective(sample, to_sample, (w, h), flags=flags, borderMode=cv2.BORDER_REPLICATE)
    a = np.arange(w, dtype=np.float64)[None, :]
    b = np.arange(h, dtype=np.float64)[:, None]
    m = sub_to_world
    den = m[2, 0] * a + m[2, 1] * b + m[2, 2]
    wx = (m[0, 0] * a + m[0, 1] * b + m[0, 2]) / den
    wy = (m[1, 0] * a + m[1, 1] * b + m[1, 2]) / den
    inside = ((np.abs(wx) <= s / 2) & (np.abs(wy) <= s / 2)).astype(np.float32)[..., None]
    del wx, wy, den
    photo = photo * (1.0 - inside) + warped * inside
    if k > 1:
        photo = cv2.resize(photo, (camera.width, camera.height), interpolation=cv2.INTER_AREA)

    # --- exposure and sensor noise
    photo = photo.astype(np.float64) * exposure
    if noise is not None:
        rng = np.random.default_rng(seed)
        e = float(noise.electrons_at_white)
        photo = rng.poisson(np.clip(photo, 0.0, None) * e) / e + rng.normal(0.0, noise.read_sigma, photo.shape)
    return np.ascontiguousarray(photo, np.float32)


# ------------------------------------------------------------------------------------ writing
def write_photo(path: str | os.PathLike, linear: np.ndarray, fov_x: float, quality: int = 92,
                description: str | None = None) -> None:
    """Write a linear photo ``[H, W, 3]`` as an 8-bit sRGB JPEG with EXIF, atomically.

    Values are clipped to [0, 1] and sRGB-encoded. EXIF: ``FocalLengthIn35mmFilm`` (an integer, as
    EXIF stores it, from :func:`reconstruct.camera.focal_35mm_equivalent`), and, to give the exact
    field of view back, ``FocalLength`` with ``FocalPlaneX/YResolution`` of a sensor as wide as the
    35 mm equivalent's (crop factor 1); ``Make``/``Model``/``Software`` say the photo is simulated;
    ``description`` goes to ``ImageDescription``.
    """
    linear = np.asarray(linear, np.float32)
    if linear.ndim != 3 or linear.shape[2] != 3:
        raise ValueError(f"linear: expected an [H, W, 3] image, got shape {linear.shape}")
    if not 1 <= int(quality) <= 100:
        raise ValueError(f"quality: expected 1..100, got {quality}")
    height, width = linear.shape[:2]
    codes = np.rint(linear_to_srgb(torch.from_numpy(np.nan_to_num(linear))).numpy() * 255).astype(np.uint8)
    f35 = focal_35mm_equivalent(fov_x, width, height)
    sensor_mm = math.hypot(36.0, 24.0) * width / math.hypot(width, height)  # the 35 mm equivalent's width
    spec = oiio.ImageSpec(width, height, 3, oiio.UINT8)
    spec.attribute("Make", "planar-svbrdf")
    spec.attribute("Model", "simulated capture (reconstruct.scene)")
    spec.attribute("Software", "planar-svbrdf reconstruct.scene: simulated photo, exact renderer")
    if description:
        spec.attribute("ImageDescription", description)
    spec.attribute("Exif:FocalLengthIn35mmFilm", int(round(f35)))
    spec.attribute("Exif:FocalLength", float(f35))
    spec.attribute("Exif:FocalPlaneResolutionUnit", 3)  # centimetres
    spec.attribute("Exif:FocalPlaneXResolution", float(width / (sensor_mm / 10.0)))
    spec.attribute("Exif:FocalPlaneYResolution", float(width / (sensor_mm / 10.0)))
    spec.attribute("Compression", f"jpeg:{int(quality)}")
    target = os.fspath(path)
    write_pixels(target, codes, spec)
