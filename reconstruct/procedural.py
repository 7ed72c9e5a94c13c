"""Procedural SVBRDF materials for training and for a fixed, held-out test set.

``generate(seed, size)`` returns a ``[10, size, size]`` float32 tensor in the channel layout of
CONVENTIONS section 2 (``reconstruct.encoding``): unit normal (+z up, tangent space = world
x, y, z), diffuse albedo (linear RGB), roughness (perceptual, ``alpha = r^2``) and specular
albedo (linear RGB, Schlick F0).

A material is built in three steps, all drawn from one ``numpy.random.Generator`` seeded by
``seed`` (never the global RNG state), so a seed always gives bitwise the same maps:

1. a *structure* of one kind (noise, brushed, tiles, bricks, wood, scratches, pebbles, bumps,
   woven, leather, flakes): a height field, a ``tone`` field in [0, 1] that drives the colour
   (grout, tile-to-tile variation, wood rings, threads, creases), optionally a region ``mask``
   (grout, gaps, weft threads, flakes, scratches) and per-pixel facet tilts (flakes);
2. one or two base *layers* (dielectric or metal, a colour pair, a roughness level and its
   spatial variation), mixed through a mask from the structure, a thresholded noise, the
   cavities of the height field or scratches exposing the layer beneath;
3. normals from the height field at a random bump strength (from nearly flat to steep),
   plus scratch grooves and flake tilts.

Draws whose length depends on the map size come from child generators (``_fork``), so a seed
gives the same recipe (kind, colours, roughness, bump strength, mixture) at every size; only the
noise realisations change with the size.

Height fields are in units of the sample width (the map spans width 1), so the slope of a height
field ``h`` is ``dh/dx`` per sample width. Image row 0 is the ``+y`` edge and column 0 the ``-x``
edge, hence ``x`` grows with the column and ``y`` *decreases* with the row
(:func:`height_to_normal`).

Seeds: training uses ``train_seed(index)`` in ``[0, TRAIN_SEED_LIMIT)``; the held-out test set
is ``test_seeds(count)``, the first ``count`` seeds from ``TEST_SEED_START`` upwards, a range no
training index maps to.
"""

from __future__ import annotations

import colorsys
import functools
import math
from collections.abc import Iterator, Sequence

import cv2
import numpy as np
import torch

from .encoding import srgb_to_linear

# --- seeds -----------------------------------------------------------------------------------
TRAIN_SEED_LIMIT = 1_000_000_000  # training seeds are [0, TRAIN_SEED_LIMIT)
TEST_SEED_START = 1_000_000_000  # held-out test seeds are [TEST_SEED_START, ...)
TEST_SEED_COUNT_MAX = 1_000_000

# --- value ranges ----------------------------------------------------------------------------
ROUGHNESS_MIN = 0.05  # near mirror; below this GGX with alpha = r^2 is numerically a delta
ROUGHNESS_MAX = 1.0
GLOSSY_ROUGHNESS_MAX = 0.15  # the "near mirror" band, drawn often enough to be learned
MATTE_ROUGHNESS_MIN = 0.85  # the "fully rough" band
DIELECTRIC_F0_MIN = 0.02  # common dielectrics: water 0.02, plastics/glass 0.04, gems up to 0.08
DIELECTRIC_F0_MAX = 0.08
METAL_F0_MIN = 0.5  # mean F0 of a metal is at least this (titanium/chromium/iron ~0.5-0.56)
METAL_F0_MAX = 1.0
METAL_DIFFUSE_MAX = 0.03  # metals have (almost) no diffuse term
METAL_PROBABILITY = 0.3  # chance for a layer to be metallic when the structure has no preference
# Diffuse colours are drawn in sRGB (perceptual) HSV: value between these bounds keeps albedos in
# the range of real materials (about 0.01 .. 0.85 linear), away from black holes and pure white.
DIFFUSE_VALUE_MIN = 0.1
DIFFUSE_VALUE_MAX = 0.93
# Bump strength: RMS slope (dh/dx per sample width) of the main height field.
FLAT_PROBABILITY = 0.1  # nearly flat materials (polished, printed, painted)
FLAT_SLOPE_MAX = 0.02
SLOPE_MIN = 0.04
SLOPE_MAX = 1.0
MAX_SLOPE = 4.0  # per-pixel cap (~76 degrees) so sparse features cannot produce grazing normals
MIX_NOISE_PROBABILITY = 0.3  # second layer through a thresholded noise
MIX_CAVITY_PROBABILITY = 0.1  # second layer (dirt, oxide) in the cavities of the height field
MIX_SCRATCH_PROBABILITY = 0.1  # scratches through a coat exposing the layer beneath
STRUCTURE_MASK_PROBABILITY = 0.8  # use the structure's own mask (grout, threads...) when it has one
SCRATCH_OVERLAY_PROBABILITY = 0.2  # extra scratches on top of any structure

# Linear F0 of common metals (Hoffman, "Physics and Math of Shading", RTR 4th ed. table 9.2).
METAL_F0_PRESETS = (
    (1.000, 0.782, 0.344),  # gold
    (0.955, 0.638, 0.538),  # copper
    (0.972, 0.960, 0.915),  # silver
    (0.913, 0.922, 0.924),  # aluminium
    (0.562, 0.565, 0.578),  # iron / steel
    (0.549, 0.556, 0.554),  # chromium
    (0.660, 0.609, 0.526),  # nickel
    (0.673, 0.637, 0.585),  # platinum
    (0.664, 0.824, 0.850),  # zinc
    (0.910, 0.780, 0.420),  # brass
)

Array = np.ndarray


# --- seeds -----------------------------------------------------------------------------------
def train_seed(index: int) -> int:
    """The seed of training material ``index`` (identity on ``[0, TRAIN_SEED_LIMIT)``)."""
    index = int(index)
    if not 0 <= index < TRAIN_SEED_LIMIT:
        raise ValueError(f"train index {index} outside [0, {TRAIN_SEED_LIMIT})")
    return index


def test_seeds(count: int) -> list[int]:
    """The fixed held-out test seeds: ``TEST_SEED_START, TEST_SEED_START + 1, ...``.

    No ``train_seed`` index ever maps into this range, so test materials are never trained on.
    """
    count = int(count)
    if not 0 <= count <= TEST_SEED_COUNT_MAX:
        raise ValueError(f"test seed count {count} outside [0, {TEST_SEED_COUNT_MAX}]")
    return [TEST_SEED_START + k for k in range(count)]


def is_test_seed(seed: int) -> bool:
    """Whether ``seed`` belongs to the held-out test range."""
    return TEST_SEED_START <= int(seed) < TEST_SEED_START + TEST_SEED_COUNT_MAX


# --- small helpers ---------------------------------------------------------------------------
@functools.lru_cache(maxsize=16)
def _coords(size: int) -> tuple[Array, Array]:
    """Pixel-centre coordinates in sample widths, centred: ``x`` grows with the column,
    ``r`` with the row (i.e. ``r = -y``); pattern code only needs a consistent frame."""
    t = ((np.arange(size, dtype=np.float32) + 0.5) / size - 0.5).astype(np.float32)
    x = np.broadcast_to(t[None, :], (size, size))
    r = np.broadcast_to(t[:, None], (size, size))
    return x, r


def _rotated(size: int, angle: float) -> tuple[Array, Array]:
    x, r = _coords(size)
    c, s = np.float32(math.cos(angle)), np.float32(math.sin(angle))
    return c * x + s * r, -s * x + c * r


@functools.lru_cache(maxsize=16)
def _frequencies(n: int) -> tuple[Array, Array]:
    """FFT frequency grids (cycles per tile) for an ``n x n`` real FFT."""
    fy = (np.fft.fftfreq(n) * n).astype(np.float32)[:, None]
    fx = (np.fft.rfftfreq(n) * n).astype(np.float32)[None, :]
    fx.flags.writeable = False  # shared through the cache
    fy.flags.writeable = False
    return fx, fy


def _standardise(a: Array) -> Array:
    a = a - a.mean()
    std = float(a.std())
    return (a / std if std > 1e-12 else a).astype(np.float32)


def _unit(a: Array) -> Array:
    """Affinely map to [0, 1] (min to 0, max to 1)."""
    lo, hi = float(a.min()), float(a.max())
    return ((a - lo) / (hi - lo) if hi - lo > 1e-12 else np.zeros_like(a)).astype(np.float32)


def _smoothstep(e0: float, e1: float, a: Array) -> Array:
    t = np.clip((a - e0) / (e1 - e0), 0.0, 1.0)
    return (t * t * (3.0 - 2.0 * t)).astype(np.float32)


def _log_uniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))


def _fork(rng: np.random.Generator) -> np.random.Generator:
    """A child generator for a draw whose length depends on the map size: the parent advances by
    one value whatever the size, so a seed gives the same recipe (kind, colours, roughness,
    bump strength, mixture) at every size."""
    return np.random.default_rng(int(rng.integers(0, 2**63 - 1)))


def _fbm(
    rng: np.random.Generator,
    size: int,
    beta: float = 2.5,
    fmin: float = 1.0,
    fmax: float | None = None,
    stretch: float = 1.0,
    angle: float = 0.0,
) -> Array:
    """Standardised Gaussian noise with power spectrum ``f^-beta`` between ``fmin`` and ``fmax``
    cycles per sample width (spectral synthesis: filtered white noise, periodic).

    ``stretch > 1`` squeezes the spectrum across ``angle`` so features elongate along it
    (brushing, wood fibres). Band-limited noise is synthesised at a reduced resolution and
    upsampled, which keeps low-frequency fields cheap.
    """
    fmax = size / 2 if fmax is None else min(fmax, size / 2)
    n = size
    while n > 32 and n // 2 >= 4 * fmax:  # the filter is ~0 beyond 2 fmax
        n //= 2
    fx, fy = _frequencies(n)
    if stretch != 1.0:
        c, s = math.cos(angle), math.sin(angle)
        along = fx * c + fy * s
        across = -fx * s + fy * c
        f = np.sqrt((along * stretch) ** 2 + across**2)
    else:
        f = np.sqrt(fx * fx + fy * fy)
    filt = np.maximum(f, fmin) ** (-beta / 2.0) * np.exp(-((f / fmax) ** 2))
    filt[0, 0] = 0.0
    white = _fork(rng).standard_normal((n, n), dtype=np.float32)
    out = np.fft.irfft2(np.fft.rfft2(white) * filt.astype(np.float32), s=(n, n))
    if n != size:
        out = cv2.resize(out, (size, size), interpolation=cv2.INTER_CUBIC)
    return _standardise(out)


def _value_noise(rng: np.random.Generator, size: int, cells: int, octaves: int, gain: float) -> Array:
    """Classic value noise: random lattice values, bicubic interpolation, summed octaves."""
    rng = _fork(rng)
    out = np.zeros((size, size), np.float32)
    amp = 1.0
    for _ in range(octaves):  # a handful of octaves, each a whole-image operation
        grid = rng.random((cells + 1, cells + 1), dtype=np.float32)
        out += amp * cv2.resize(grid, (size, size), interpolation=cv2.INTER_CUBIC)
        amp *= gain
        cells = min(cells * 2, size)
    return _standardise(out)


def _worley(rng: np.random.Generator, u: Array, v: Array, cells: int, jitter: float = 1.0):
    """Cellular (Worley) noise on a jittered grid of ``cells x cells`` feature points that wraps
    every ``cells`` units; ``u, v`` are in cell units. Returns the distances to the nearest and
    second-nearest feature points and the flat index of the nearest one's cell."""
    pts = (_fork(rng).random((2, cells * cells), dtype=np.float32) - 0.5) * jitter + 0.5
    iu = np.floor(u)
    iv = np.floor(v)
    fu = (u - iu).astype(np.float32)
    fv = (v - iv).astype(np.float32)
    iu = iu.astype(np.int32)
    iv = iv.astype(np.int32)
    f1 = np.full(u.shape, np.inf, np.float32)
    f2 = np.full(u.shape, np.inf, np.float32)
    idx = np.zeros(u.shape, np.int32)
    for dv in (-1, 0, 1):  # 3 x 3 neighbouring cells, each a whole-image operation
        cv_ = ((iv + dv) % cells) * cells
        for du in (-1, 0, 1):
            flat = cv_ + (iu + du) % cells
            px = np.take(pts[0], flat) + (du - fu)
            py = np.take(pts[1], flat) + (dv - fv)
            d = px * px + py * py
            closer = d < f1
            f2 = np.where(closer, f1, np.minimum(f2, d))
            idx = np.where(closer, flat, idx)
            f1 = np.where(closer, d, f1)
    return np.sqrt(f1), np.sqrt(f2), idx


def _scratch_field(rng: np.random.Generator, size: int, count: int) -> Array:
    """Random antialiased line segments (depth in [0, 1]), mostly along one direction when the
    surface was wiped or brushed, otherwise isotropic."""
    img = np.zeros((size, size), np.uint8)
    base = rng.uniform(0.0, math.pi)
    spread = rng.choice([0.15, 0.5, math.pi])
    angles = base + rng.normal(0.0, spread, count)
    lengths = size * np.exp(rng.uniform(math.log(0.03), math.log(0.6), count))
    centres = rng.random((count, 2)) * size
    half = 0.5 * lengths[:, None] * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    shift = 4  # cv2 fixed-point sub-pixel bits
    p0 = np.round((centres - half) * (1 << shift)).astype(np.int64)
    p1 = np.round((centres + half) * (1 << shift)).astype(np.int64)
    depth = rng.uniform(80, 255, count).astype(np.int64)
    thick = np.where(rng.random(count) < 0.15, 2, 1)
    for k in range(count):  # one C call per segment (not per pixel)
        cv2.line(img, (int(p0[k, 0]), int(p0[k, 1])), (int(p1[k, 0]), int(p1[k, 1])),
                 int(depth[k]), int(thick[k]), cv2.LINE_AA, shift)
    return img.astype(np.float32) / 255.0


def _slopes(height: Array) -> tuple[Array, Array]:
    """``(dh/dx, dh/dy)`` per sample width for a height field in sample widths.

    ``x`` grows with the column; ``y`` decreases with the row (row 0 is the ``+y`` edge), so the
    row derivative changes sign.
    """
    h, w = height.shape
    d_row, d_col = np.gradient(height.astype(np.float32))
    return (d_col * w).astype(np.float32), (-d_row * h).astype(np.float32)


def _normals_from_slopes(sx: Array, sy: Array) -> Array:
    """Unit normals ``(-dh/dx, -dh/dy, 1) / norm`` as ``[3, H, W]`` float32."""
    inv = 1.0 / np.sqrt(sx * sx + sy * sy + 1.0)
    return np.stack([-sx * inv, -sy * inv, inv]).astype(np.float32)


def _rms(sx: Array, sy: Array) -> float:
    return float(np.sqrt(np.mean(sx * sx + sy * sy)))


def height_to_normal(height: Array | torch.Tensor, strength: float = 1.0) -> torch.Tensor:
    """Unit normal map ``[3, H, W]`` of a height field ``[H, W]`` (in sample widths, the map
    spanning width 1, scaled by ``strength``): proportional to ``(-dh/dx, -dh/dy, 1)`` with
    ``x`` increasing with the column and ``y`` decreasing with the row (CONVENTIONS section 2)."""
    h = height.detach().cpu().numpy() if isinstance(height, torch.Tensor) else np.asarray(height)
    if h.ndim != 2:
        raise ValueError(f"height: expected [H, W], got shape {h.shape}")
    sx, sy = _slopes(h.astype(np.float32) * np.float32(strength))
    return torch.from_numpy(_normals_from_slopes(sx, sy))


# --- structures --------------------------------------------------------------------------------
# Each returns a dict: "height" [H, W] (any scale; the bump strength is set later) and "tone"
# [H, W] in [0, 1]; optionally "mask" [H, W] in [0, 1] (region of the second layer) with its
# "mask_name" and "mask_always" (always use it), "tilt" (2, H, W) extra slopes, "scratches"
# [H, W] grooves, "slope_scale" (relief of the main height field) and hints for the layers:
# "metal_prob", "metal_prob_b", "palette", "palette_b", "rough_range", "variant".
def _noise_structure(rng: np.random.Generator, size: int) -> dict:
    variant = str(rng.choice(["fbm", "ridged", "turbulence", "value", "terraced", "cellular"]))
    beta = rng.uniform(1.8, 3.6)
    fmin = rng.uniform(1.0, 6.0)
    fmax = rng.uniform(size / 10, size / 2)
    if variant == "value":
        h = _value_noise(rng, size, int(rng.integers(3, 10)), int(rng.integers(2, 5)), rng.uniform(0.35, 0.6))
    else:
        h = _fbm(rng, size, beta, fmin, fmax)
    if variant == "ridged":  # sharp crests, like eroded stone or plaster
        h = -np.abs(h)
    elif variant == "turbulence":  # sharp valleys, like crumpled or billowy surfaces
        h = np.abs(h)
    elif variant == "terraced":  # layered stone: quantised levels with soft risers
        levels = rng.uniform(3, 10)
        q = h * levels / 4
        h = np.floor(q) + _smoothstep(0.8, 1.0, q - np.floor(q))
    elif variant == "cellular":  # plaster/stucco: large cells with detail
        cells = int(rng.integers(3, 12))
        u, v = _coords(size)
        f1, _, _ = _worley(rng, (u + 0.5) * cells, (v + 0.5) * cells, cells)
        h = -f1 + 0.2 * h
    tone = _unit(h)
    return {"height": h, "tone": tone, "variant": variant}


def _brushed_structure(rng: np.random.Generator, size: int) -> dict:
    """Brushed / rolled surfaces: noise elongated along one direction."""
    angle = float(rng.choice([0.0, math.pi / 2, rng.uniform(0.0, math.pi)]))
    stretch = rng.uniform(8.0, 60.0)
    h = _fbm(rng, size, rng.uniform(1.5, 2.5), 2.0, size / 2, stretch=stretch, angle=angle)
    h = h + 0.3 * _fbm(rng, size, 3.0, 1.0, 16.0)
    return {
        "height": h,
        "tone": _unit(h),
        "metal_prob": 0.75,
        "rough_range": (ROUGHNESS_MIN, 0.6),
        "variant": "brushed",
    }


def _tile_structure(rng: np.random.Generator, size: int, brick: bool) -> dict:
    """Tiles or bricks with grout: random counts, row offsets, grout width, bevel, per-tile tilt,
    height and colour."""
    if brick:
        rows = int(rng.integers(3, 15))
        aspect = rng.uniform(1.8, 4.0)
        cols = max(1, round(rows / aspect))
        offsets = (np.arange(rows) % 2) * 0.5 if rng.random() < 0.7 else rng.random(rows)
    else:
        rows = int(rng.integers(2, 10))
        cols = rows * int(rng.choice([1, 1, 2]))
        if rng.random() < 0.5:
            rows, cols = cols, rows
        offsets = np.zeros(rows) if rng.random() < 0.85 else (np.arange(rows) % 2) * 0.5
    angle = 0.0 if rng.random() < 0.5 else math.pi / 2
    if rng.random() < 0.15:
        angle = float(rng.choice([math.pi / 4, rng.uniform(0.0, math.pi)]))
    a, b = _rotated(size, angle)
    a = a + 0.5
    b = (b + 0.5) * rows
    row = np.floor(b).astype(np.int32)
    fb = b - row
    aa = a * cols + offsets.astype(np.float32)[row % rows]
    col = np.floor(aa).astype(np.int32)
    fa = aa - col
    # Distance to the nearest tile edge, in sample widths.
    d = np.minimum(np.minimum(fa, 1 - fa) / cols, np.minimum(fb, 1 - fb) / rows)
    grout = rng.uniform(0.002, 0.02) if rng.random() < 0.85 else 0.0006
    bevel = rng.uniform(0.002, 0.03)
    profile = np.clip((d - grout) / bevel, 0.0, 1.0)
    profile = profile * (2.0 - profile)  # rounded bevel
    # Per-tile random values via a hashed table (prime sizes so rotated layouts do not repeat).
    table = rng.random((4, 37, 41), dtype=np.float32)
    tid = (row % 37) * 41 + (col % 41)
    t_val, t_h, t_sa, t_sb = (np.take(table[k], tid) for k in range(4))
    depth = rng.uniform(0.004, 0.02)
    tilt = rng.uniform(0.0, 0.06)
    height = depth * profile + profile * (
        tilt * ((t_sa - 0.5) * (fa - 0.5) / cols + (t_sb - 0.5) * (fb - 0.5) / rows)
        + 0.2 * depth * (t_h - 0.5)
    )
    grout_mask = np.clip((grout - d) * size + 0.5, 0.0, 1.0).astype(np.float32)
    variation = rng.uniform(0.1, 0.8)  # how much tiles differ in colour
    tone = np.clip(0.5 + variation * (t_val - 0.5), 0.0, 1.0)
    return {
        "height": height.astype(np.float32),
        "tone": tone.astype(np.float32),
        "mask": grout_mask,
        "mask_name": "grout",
        "palette": "brick" if brick and rng.random() < 0.6 else "any",
        "palette_b": "grout",
        "metal_prob_b": 0.0,
        "variant": "bricks" if brick else "tiles",
    }


def _wood_structure(rng: np.random.Generator, size: int) -> dict:
    """Wood grain: growth rings of a log cut by a plane, distorted by noise, optionally planks."""
    angle = rng.uniform(0.0, math.pi) if rng.random() < 0.3 else float(rng.choice([0.0, math.pi / 2]))
    a, b = _rotated(size, angle)
    planks = int(rng.integers(2, 9)) if rng.random() < 0.5 else 0
    mask = None
    if planks:
        bb = (b + 0.5) * planks
        prow = np.floor(bb).astype(np.int32)
        length = rng.uniform(0.4, 1.5)
        joints = rng.random(planks + 2).astype(np.float32)
        along = (a + 0.5) / length + joints[prow % (planks + 2)]
        pcol = np.floor(along).astype(np.int32)
        gap = rng.uniform(0.001, 0.006)
        d = np.minimum(
            np.minimum(bb - prow, 1 - (bb - prow)) / planks,
            np.minimum(along - pcol, 1 - (along - pcol)) * length,
        )
        mask = np.clip((gap - d) * size + 0.5, 0.0, 1.0).astype(np.float32)
        table = rng.random((2, 29, 31), dtype=np.float32)
        pid = (prow % 29) * 31 + pcol % 31
        b0 = (np.take(table[0], pid) - 0.5) * 2.0
        phase = np.take(table[1], pid)
    else:
        b0 = rng.uniform(-1.0, 1.0)
        phase = 0.0
    z0 = rng.uniform(0.02, 0.8)
    tilt = rng.uniform(-0.5, 0.5)
    distort = _fbm(rng, size, 3.0, 1.0, 12.0, stretch=6.0, angle=angle)
    r = np.sqrt((b - b0) ** 2 + (z0 + tilt * a) ** 2) + rng.uniform(0.005, 0.04) * distort
    freq = rng.uniform(8.0, 45.0)
    ph = r * freq + phase * 7.0
    ph = ph - np.floor(ph)
    sharp = rng.uniform(0.5, 0.85)
    late = _smoothstep(sharp, 0.97, ph) * (1.0 - _smoothstep(0.97, 1.0, ph))
    fibres = _fbm(rng, size, 2.0, 4.0, size / 2, stretch=30.0, angle=angle)
    height = -0.6 * late + 0.25 * fibres
    if mask is not None:
        height = height * (1.0 - mask) - 2.0 * mask
    tone = np.clip(0.75 * late + 0.12 * fibres + 0.1, 0.0, 1.0)
    out = {
        "height": height.astype(np.float32),
        "tone": tone.astype(np.float32),
        "palette": "wood" if rng.random() < 0.85 else "any",
        "metal_prob": 0.02,
        "variant": "planks" if planks else "wood",
    }
    if mask is not None:
        out.update(mask=mask, mask_name="plank gaps", palette_b="dark", metal_prob_b=0.0)
    return out


def _scratch_structure(rng: np.random.Generator, size: int) -> dict:
    """A mildly noisy base covered with many scratches."""
    base = _fbm(rng, size, rng.uniform(2.0, 3.5), 1.0, size / 4)
    count = int(rng.integers(40, 400))
    scratches = _scratch_field(rng, size, count)
    return {
        "height": 0.01 * base,
        "tone": _unit(base),
        "scratches": scratches,
        "mask": np.clip(scratches * 1.5, 0.0, 1.0),
        "mask_name": "scratches",
        "slope_scale": 0.3,  # the scratches, not the base, carry the relief
        "metal_prob": 0.5,
        "variant": "scratches",
    }


def _pebble_structure(rng: np.random.Generator, size: int) -> dict:
    """Pebbles / cobblestones: rounded Voronoi cells separated by mortar."""
    cells = int(rng.integers(3, 14))
    u, v = _coords(size)
    warp = rng.uniform(0.0, 0.4)
    wu = _fbm(rng, size, 3.0, 1.0, 2.0 * cells)
    wv = _fbm(rng, size, 3.0, 1.0, 2.0 * cells)
    f1, f2, idx = _worley(rng, (u + 0.5) * cells + warp * wu, (v + 0.5) * cells + warp * wv, cells,
                          rng.uniform(0.6, 1.0))
    border = 0.5 * (f2 - f1)  # approximate distance to the cell border, in cells
    gap = rng.uniform(0.01, 0.12)
    roundness = rng.uniform(0.1, 0.4)
    dome = np.clip((border - gap) / roundness, 0.0, 1.0)
    dome = np.sqrt(1.0 - (1.0 - dome) ** 2)
    table = rng.random((2, cells * cells), dtype=np.float32)
    hscale = 0.6 + 0.4 * np.take(table[0], idx)
    detail = _fbm(rng, size, 2.5, 4.0, size / 3)
    height = dome * hscale / cells + 0.01 * detail * dome / cells
    mask = np.clip((gap - border) * size / cells + 0.5, 0.0, 1.0).astype(np.float32)
    tone = np.clip(0.5 + rng.uniform(0.2, 0.9) * (np.take(table[1], idx) - 0.5) + 0.1 * detail, 0, 1)
    return {
        "height": height.astype(np.float32),
        "tone": tone.astype(np.float32),
        "mask": mask,
        "mask_name": "mortar",
        "palette": "stone" if rng.random() < 0.6 else "any",
        "palette_b": "grout",
        "metal_prob": 0.05,
        "metal_prob_b": 0.0,
        "variant": "pebbles",
    }


def _bump_structure(rng: np.random.Generator, size: int) -> dict:
    """Bumps: random blobs (orange peel, bumps, dents), hammered dimples or a stud grid."""
    variant = str(rng.choice(["blobs", "hammered", "studs"]))
    if variant == "blobs":
        sigma = _log_uniform(rng, 0.004, 0.04) * size
        count = int(rng.uniform(0.2, 1.2) * (size / sigma) ** 2)
        img = np.zeros((size, size), np.float32)
        sign = 1 if rng.random() < 0.7 else -1  # bumps or dents
        child = _fork(rng)
        ri = child.integers(0, size, count)
        ci = child.integers(0, size, count)
        amp = child.uniform(0.5, 1.0, count).astype(np.float32) * sign
        np.add.at(img, (ri, ci), amp)
        h = cv2.GaussianBlur(img, (0, 0), sigma) * sigma
        tone = _unit(h)
    elif variant == "hammered":
        cells = int(rng.integers(5, 30))
        u, v = _coords(size)
        f1, _, _ = _worley(rng, (u + 0.5) * cells, (v + 0.5) * cells, cells, rng.uniform(0.6, 1.0))
        h = f1 * f1 / cells
        tone = _unit(h)
    else:
        cells = int(rng.integers(4, 20))
        u, v = _coords(size)
        uu = (u + 0.5) * cells
        vv = (v + 0.5) * cells
        if rng.random() < 0.5:  # staggered rows
            uu = uu + 0.5 * (np.floor(vv) % 2)
        fu = uu - np.floor(uu) - 0.5
        fv = vv - np.floor(vv) - 0.5
        radius = rng.uniform(0.2, 0.45)
        d = np.sqrt(fu * fu + fv * fv) / radius
        h = np.sqrt(np.clip(1.0 - d * d, 0.0, 1.0)) / cells
        tone = (d < 1.0).astype(np.float32) * 0.6 + 0.2
    return {"height": h.astype(np.float32), "tone": tone.astype(np.float32), "variant": variant}


def _woven_structure(rng: np.random.Generator, size: int) -> dict:
    """Woven cloth: warp and weft threads passing over and under (plain, twill or basket)."""
    n = int(rng.integers(8, 48))
    angle = 0.0 if rng.random() < 0.7 else float(rng.choice([math.pi / 4, rng.uniform(0.0, math.pi)]))
    a, b = _rotated(size, angle)
    a = (a + 0.5) * n
    b = (b + 0.5) * n
    ca = np.floor(a).astype(np.int32)
    cb = np.floor(b).astype(np.int32)
    fa = a - ca
    fb = b - cb
    variant = str(rng.choice(["plain", "twill", "basket"]))
    if variant == "plain":
        top = (ca + cb) % 2 == 0
    elif variant == "twill":
        period = int(rng.integers(3, 5))
        top = (ca - cb) % period < (period // 2)
    else:
        top = (ca // 2 + cb // 2) % 2 == 0
    width = rng.uniform(0.6, 0.95)
    cross_warp = np.sqrt(np.clip(1.0 - ((fa - 0.5) / (width / 2)) ** 2, 0.0, 1.0))
    cross_weft = np.sqrt(np.clip(1.0 - ((fb - 0.5) / (width / 2)) ** 2, 0.0, 1.0))
    # A thread arches up where it passes over the crossing thread.
    warp = cross_warp * (0.55 + 0.45 * np.sin(math.pi * fb))
    weft = cross_weft * (0.55 + 0.45 * np.sin(math.pi * fa))
    twist = rng.uniform(1.0, 4.0)  # yarn twist: fine diagonal ridges along each thread
    warp = warp * (0.9 + 0.1 * np.sin(2 * math.pi * (3 * fa + twist * fb)))
    weft = weft * (0.9 + 0.1 * np.sin(2 * math.pi * (3 * fb + twist * fa)))
    height = np.where(top, warp, weft) / n
    fuzz = _fbm(rng, size, 2.0, 8.0, size / 2)
    height = height + 0.04 / n * fuzz
    tone = np.clip(np.where(top, cross_warp, cross_weft) * 0.6 + 0.2 + 0.1 * fuzz, 0.0, 1.0)
    return {
        "height": height.astype(np.float32),
        "tone": tone.astype(np.float32),
        "mask": (~top).astype(np.float32),
        "mask_name": "weft",
        "palette": "any",
        "palette_b": "any",
        "metal_prob": 0.03,
        "metal_prob_b": 0.1,
        "rough_range": (0.4, ROUGHNESS_MAX),
        "variant": variant,
    }


def _leather_structure(rng: np.random.Generator, size: int) -> dict:
    """Leather / skin: creases along the borders of distorted Voronoi cells, wrinkles, pores."""
    cells = int(rng.integers(8, 45))
    u, v = _coords(size)
    warp = rng.uniform(0.2, 0.8)
    wu = _fbm(rng, size, 3.0, 1.0, 1.5 * cells)
    wv = _fbm(rng, size, 3.0, 1.0, 1.5 * cells)
    f1, f2, _ = _worley(rng, (u + 0.5) * cells + warp * wu, (v + 0.5) * cells + warp * wv, cells)
    width = rng.uniform(0.04, 0.2)
    crease = np.exp(-(f2 - f1) / width)
    wrinkles = _fbm(rng, size, 3.0, 1.0, 8.0)
    pores = _fbm(rng, size, 1.0, size / 8, size / 2)
    height = (-crease + 0.25 * np.tanh(f1)) / cells + 0.01 * wrinkles + 0.05 / cells * pores
    tone = np.clip(0.7 - 0.5 * crease + 0.08 * wrinkles, 0.0, 1.0)
    return {
        "height": height.astype(np.float32),
        "tone": tone.astype(np.float32),
        "palette": "leather" if rng.random() < 0.6 else "any",
        "metal_prob": 0.03,
        "variant": "leather",
    }


def _flake_structure(rng: np.random.Generator, size: int) -> dict:
    """Metallic flakes (car paint, glitter, mica): sparse small facets with random normals in a
    smooth or orange-peel base."""
    cells = max(8, int(size / rng.uniform(1.5, 6.0)))
    u, v = _coords(size)
    f1, _, idx = _worley(rng, (u + 0.5) * cells, (v + 0.5) * cells, cells)
    sigma = rng.uniform(0.15, 0.8)
    child = _fork(rng)  # cells, hence the table sizes, follow the map size
    table = child.random((3, cells * cells), dtype=np.float32)
    tilts = child.normal(0.0, sigma, (2, cells * cells)).astype(np.float32)
    density = rng.uniform(0.1, 0.8)
    radius = rng.uniform(0.3, 0.6)
    present = (np.take(table[0], idx) < density) & (f1 < radius)
    mask = present.astype(np.float32)
    tilt = np.stack([np.take(tilts[0], idx), np.take(tilts[1], idx)]) * mask
    base = _fbm(rng, size, 3.0, 2.0, 24.0)
    return {
        "height": 0.002 * base,
        "tone": _unit(base),
        "mask": mask,
        "mask_name": "flakes",
        "mask_always": True,  # the flakes are the material's point
        "slope_scale": 0.3,  # a smooth (orange-peel) coat around the flakes
        "tilt": tilt,
        "metal_prob": 0.15,
        "metal_prob_b": 1.0,
        "variant": "flakes",
    }


# Structure kinds and how often each is drawn.
_STRUCTURES = {
    "noise": (_noise_structure, 0.14),
    "brushed": (_brushed_structure, 0.06),
    "tiles": (lambda rng, size: _tile_structure(rng, size, brick=False), 0.1),
    "bricks": (lambda rng, size: _tile_structure(rng, size, brick=True), 0.09),
    "wood": (_wood_structure, 0.1),
    "scratches": (_scratch_structure, 0.07),
    "pebbles": (_pebble_structure, 0.08),
    "bumps": (_bump_structure, 0.08),
    "woven": (_woven_structure, 0.1),
    "leather": (_leather_structure, 0.1),
    "flakes": (_flake_structure, 0.08),
}
KINDS = tuple(_STRUCTURES)
_KIND_P = np.array([w for _, w in _STRUCTURES.values()])
_KIND_P = _KIND_P / _KIND_P.sum()


# --- layers (base materials) -------------------------------------------------------------------
def _to_linear(rgb_srgb: Sequence[float]) -> Array:
    return srgb_to_linear(torch.tensor(rgb_srgb, dtype=torch.float32)).numpy()


def _hsv(h: float, s: float, v: float) -> tuple[float, float, float]:
    return colorsys.hsv_to_rgb(h % 1.0, float(np.clip(s, 0, 1)), float(np.clip(v, 0, 1)))


def _palette(rng: np.random.Generator, style: str) -> tuple[Array, Array]:
    """Two related diffuse colours (linear RGB), drawn in sRGB HSV so the spread is perceptual."""
    if style == "wood":
        h, s, v = rng.uniform(0.02, 0.12), rng.uniform(0.35, 0.85), rng.uniform(0.3, 0.85)
        c0 = _hsv(h, s, v)
        c1 = _hsv(h + rng.normal(0, 0.01), s + 0.1, v * rng.uniform(0.35, 0.8))
    elif style == "brick":
        h, s, v = rng.uniform(-0.02, 0.08), rng.uniform(0.3, 0.8), rng.uniform(0.25, 0.75)
        c0 = _hsv(h, s, v)
        c1 = _hsv(h + rng.normal(0, 0.02), s * rng.uniform(0.7, 1.2), v * rng.uniform(0.6, 1.3))
    elif style == "leather":
        h, s, v = rng.uniform(-0.03, 0.1), rng.uniform(0.2, 0.8), rng.uniform(0.1, 0.6)
        c0 = _hsv(h, s, v)
        c1 = _hsv(h, s, v * rng.uniform(0.3, 0.7))
    elif style in ("grout", "stone"):
        h, s, v = rng.uniform(0, 1), rng.uniform(0.0, 0.2), rng.uniform(0.25, 0.85)
        c0 = _hsv(h, s, v)
        c1 = _hsv(h + rng.normal(0, 0.05), s, v * rng.uniform(0.5, 1.2))
    elif style == "dark":
        h, s, v = rng.uniform(0, 1), rng.uniform(0.0, 0.4), rng.uniform(0.05, 0.25)
        c0 = c1 = _hsv(h, s, v)
    else:
        h = rng.uniform(0, 1)
        s = 0.9 * rng.beta(1.2, 2.0)  # mostly muted colours, some saturated
        v = rng.uniform(DIFFUSE_VALUE_MIN, DIFFUSE_VALUE_MAX)
        c0 = _hsv(h, s, v)
        if rng.random() < 0.2:  # contrasting second colour (prints, patterns)
            v1 = rng.uniform(DIFFUSE_VALUE_MIN, DIFFUSE_VALUE_MAX)
            c1 = _hsv(rng.uniform(0, 1), 0.9 * rng.beta(1.2, 2.0), v1)
        else:
            c1 = _hsv(h + rng.normal(0, 0.04), s * rng.uniform(0.6, 1.3), v * rng.uniform(0.5, 1.2))
    lo, hi = DIFFUSE_VALUE_MIN * 0.5, DIFFUSE_VALUE_MAX
    c0 = np.clip(np.asarray(c0), 0.0, hi)
    c1 = np.clip(np.asarray(c1), 0.0, hi)
    if max(c0) < lo:
        c0 = c0 + lo - max(c0)
    return _to_linear(c0), _to_linear(np.maximum(c1, 0.0))


def _metal_f0(rng: np.random.Generator) -> Array:
    if rng.random() < 0.8:
        f0 = np.asarray(METAL_F0_PRESETS[int(rng.integers(len(METAL_F0_PRESETS)))])
        f0 = f0 * rng.uniform(0.92, 1.05) + rng.normal(0.0, 0.015, 3)
    else:  # tinted / anodised metal
        f0 = np.asarray(_hsv(rng.uniform(0, 1), rng.uniform(0.1, 0.5), rng.uniform(0.6, 1.0)))
    f0 = np.clip(f0, 0.0, METAL_F0_MAX)
    if f0.mean() < METAL_F0_MIN:
        f0 = np.clip(f0 * (METAL_F0_MIN / max(f0.mean(), 1e-3)) + 1e-3, 0.0, METAL_F0_MAX)
    return f0.astype(np.float32)


def _sample_roughness(rng: np.random.Generator, lo: float, hi: float) -> float:
    """Base roughness: the mirror-like and fully rough ends are drawn on purpose."""
    u = rng.random()
    if u < 0.2:
        r = rng.uniform(ROUGHNESS_MIN, GLOSSY_ROUGHNESS_MAX)
    elif u < 0.4:
        r = rng.uniform(MATTE_ROUGHNESS_MIN, ROUGHNESS_MAX)
    else:
        r = rng.uniform(GLOSSY_ROUGHNESS_MAX, MATTE_ROUGHNESS_MIN)
    return float(np.clip(r, lo, hi))


def _sample_layer(rng: np.random.Generator, metal_prob: float, palette: str, rough_range) -> dict:
    metal = bool(rng.random() < metal_prob)
    if metal:
        f0 = _metal_f0(rng)
        dark = rng.uniform(0.0, METAL_DIFFUSE_MAX) * rng.uniform(0.5, 1.0, 3)
        c0 = c1 = dark.astype(np.float32)
    else:
        f0 = np.full(3, rng.uniform(DIELECTRIC_F0_MIN, DIELECTRIC_F0_MAX), np.float32)
        c0, c1 = _palette(rng, palette)
    rough = _sample_roughness(rng, *rough_range)
    rough_var = 0.0 if rng.random() < 0.3 else _log_uniform(rng, 0.03, 0.3)
    return {
        "metal": metal,
        "f0": f0,
        "c0": np.asarray(c0, np.float32),
        "c1": np.asarray(c1, np.float32),
        "rough": rough,
        "rough_var": rough_var,
        "ao": rng.uniform(0.0, 0.6),  # cavity darkening
        "tone_noise": rng.uniform(0.0, 0.4),
    }


def _layer_maps(layer: dict, tone: Array, rnoise: Array, cavity: Array) -> tuple[Array, Array, Array]:
    """Diffuse [3,H,W], roughness [H,W], specular [3,H,W] of one layer over the whole map."""
    t = tone[None]
    diffuse = layer["c0"][:, None, None] + (layer["c1"] - layer["c0"])[:, None, None] * t
    diffuse = diffuse * (1.0 - layer["ao"] * cavity)[None]
    # Roughness follows its own noise and the tone (worn/dirty parts are rougher or smoother).
    # Zero-mean variation so the drawn base level stays the map's typical value.
    vary = rnoise + 0.5 * (tone - tone.mean()) + 0.5 * (cavity - cavity.mean())
    rough = layer["rough"] + layer["rough_var"] * vary
    rough = np.clip(rough, ROUGHNESS_MIN, ROUGHNESS_MAX)
    spec = layer["f0"][:, None, None]
    if layer["metal"]:  # metals: the specular colour carries the texture, slightly
        spec = spec * (1.0 - 0.25 * layer["tone_noise"] * (1.0 - t))
    spec = np.broadcast_to(spec, diffuse.shape)
    return diffuse, rough, spec


# --- the generator -----------------------------------------------------------------------------
def generate_with_info(seed: int, size: int) -> tuple[torch.Tensor, dict]:
    """:func:`generate` and a dict describing what was drawn (kind, variant, mixture, metals,
    bump slope), for tests, statistics and debugging."""
    seed = int(seed)
    size = int(size)
    if size < 8:
        raise ValueError(f"size {size} too small (at least 8)")
    if seed < 0:
        raise ValueError(f"seed {seed} is negative")
    rng = np.random.default_rng(seed)
    kind = KINDS[int(rng.choice(len(KINDS), p=_KIND_P))]
    st = _STRUCTURES[kind][0](rng, size)
    height = st["height"].astype(np.float32)
    tone = st["tone"].astype(np.float32)
    rough_range = st.get("rough_range", (ROUGHNESS_MIN, ROUGHNESS_MAX))

    # Colour and roughness noise shared by the layers: low-frequency blotches plus grain.
    tone_noise = _fbm(rng, size, rng.uniform(2.0, 3.5), 1.0, rng.uniform(8.0, max(8.0, size / 2)))
    rnoise = _fbm(rng, size, rng.uniform(1.5, 3.5), 1.0, rng.uniform(6.0, max(6.0, size / 2)))
    hn = _standardise(height)
    cavity = np.clip(-hn, 0.0, 2.0) * 0.5

    metal_prob = st.get("metal_prob", METAL_PROBABILITY)
    layer_a = _sample_layer(rng, metal_prob, st.get("palette", "any"), rough_range)
    tone_a = np.clip(tone + layer_a["tone_noise"] * 0.25 * tone_noise, 0.0, 1.0)
    diffuse, rough, spec = _layer_maps(layer_a, tone_a, rnoise, cavity)

    # Second layer through a mask.
    mask = None
    mixture = None
    scratches = st.get("scratches")
    u = rng.random()
    if "mask" in st and (st.get("mask_always") or rng.random() < STRUCTURE_MASK_PROBABILITY):
        mask, mixture = st["mask"], st["mask_name"]
    elif u < MIX_NOISE_PROBABILITY:
        n = _fbm(rng, size, rng.uniform(2.0, 3.5), 1.0, rng.uniform(6.0, 32.0))
        edge = _log_uniform(rng, 0.02, 0.8)
        thr = rng.uniform(-1.0, 1.0)
        mask, mixture = _smoothstep(thr - edge, thr + edge, n), "noise"
    elif u < MIX_NOISE_PROBABILITY + MIX_CAVITY_PROBABILITY:
        thr = rng.uniform(-1.5, 0.5)
        mask, mixture = _smoothstep(thr, thr + 0.5, -hn), "cavities"
    elif u < MIX_NOISE_PROBABILITY + MIX_CAVITY_PROBABILITY + MIX_SCRATCH_PROBABILITY:
        if scratches is None:
            scratches = _scratch_field(rng, size, int(rng.integers(20, 250)))
        mask, mixture = np.clip(scratches * 1.5, 0.0, 1.0), "scratches"
    layer_b = None
    if mask is not None:
        layer_b = _sample_layer(rng, st.get("metal_prob_b", METAL_PROBABILITY), st.get("palette_b", "any"),
                                (ROUGHNESS_MIN, ROUGHNESS_MAX))
        tone_b = np.clip(0.5 + 0.5 * (tone - 0.5) + layer_b["tone_noise"] * 0.25 * tone_noise, 0.0, 1.0)
        d_b, r_b, s_b = _layer_maps(layer_b, tone_b, rnoise, cavity)
        m = mask.astype(np.float32)
        diffuse = diffuse + (d_b - diffuse) * m[None]
        rough = rough + (r_b - rough) * m
        spec = spec + (s_b - spec) * m[None]

    # Normals: main height field at a random RMS slope, then scratches and facet tilts.
    if rng.random() < FLAT_PROBABILITY:
        slope = rng.uniform(0.0, FLAT_SLOPE_MAX)
    else:
        slope = _log_uniform(rng, SLOPE_MIN, SLOPE_MAX)
    slope *= st.get("slope_scale", 1.0)
    sx, sy = _slopes(height)
    scale = np.float32(slope / max(_rms(sx, sy), 1e-12))
    sx, sy = sx * scale, sy * scale
    if scratches is None and rng.random() < SCRATCH_OVERLAY_PROBABILITY:
        scratches = _scratch_field(rng, size, int(rng.integers(10, 150)))
    if scratches is not None:
        depth = np.float32(_log_uniform(rng, 0.3, 2.0) / size)  # ~ slope 0.3..2 across a groove
        gx, gy = _slopes(-depth * scratches)
        sx, sy = sx + gx, sy + gy
    if "tilt" in st:
        sx, sy = sx + st["tilt"][0], sy + st["tilt"][1]
    mag = np.sqrt(sx * sx + sy * sy)
    cap = np.minimum(1.0, MAX_SLOPE / np.maximum(mag, 1e-12)).astype(np.float32)
    normal = _normals_from_slopes(sx * cap, sy * cap)

    out = np.concatenate([
        normal,
        np.clip(diffuse, 0.0, 1.0),
        np.clip(rough, ROUGHNESS_MIN, ROUGHNESS_MAX)[None],
        np.clip(spec, 0.0, 1.0),
    ]).astype(np.float32)
    info = {
        "seed": seed,
        "kind": kind,
        "variant": st.get("variant", kind),
        "mixture": mixture,
        "metal_a": layer_a["metal"],
        "metal_b": None if layer_b is None else layer_b["metal"],
        "slope": float(slope),
        "scratches": scratches is not None,
    }
    return torch.from_numpy(np.ascontiguousarray(out)), info


def generate(seed: int, size: int) -> torch.Tensor:
    """The procedural material of ``seed`` as a ``[10, size, size]`` float32 SVBRDF tensor.

    Deterministic: the same ``(seed, size)`` gives bitwise the same tensor. Training uses
    ``train_seed(i)``, evaluation ``test_seeds(n)``.
    """
    return generate_with_info(seed, size)[0]


def generate_batch(seeds: Sequence[int], size: int) -> torch.Tensor:
    """``[B, 10, size, size]``: :func:`generate` for each seed."""
    seeds = list(seeds)
    if not seeds:
        return torch.empty((0, 10, int(size), int(size)), dtype=torch.float32)
    return torch.stack([generate(s, size) for s in seeds])


class ProceduralDataset(torch.utils.data.IterableDataset):
    """Training materials ``generate(train_seed(seed_offset + i), size)`` for ``i = 0, 1, ...``.

    ``length=None`` iterates forever. Indexing (``dataset[i]``) gives the same material as
    iteration, so a material depends only on its index. With several DataLoader workers the
    indices are split between them (worker ``w`` of ``W`` takes ``w, w + W, ...``), so each
    material appears once per pass.
    """

    def __init__(self, size: int, length: int | None = None, seed_offset: int = 0) -> None:
        super().__init__()
        if length is not None and length < 0:
            raise ValueError(f"length {length} is negative")
        if not 0 <= seed_offset < TRAIN_SEED_LIMIT:
            raise ValueError(f"seed_offset {seed_offset} outside [0, {TRAIN_SEED_LIMIT})")
        self.size = int(size)
        self.length = None if length is None else int(length)
        self.seed_offset = int(seed_offset)

    def __len__(self) -> int:
        if self.length is None:
            raise TypeError("ProceduralDataset(length=None) is infinite and has no len()")
        return self.length

    def __getitem__(self, index: int) -> torch.Tensor:
        if self.length is not None and not 0 <= index < self.length:
            raise IndexError(f"index {index} outside [0, {self.length})")
        return generate(train_seed(self.seed_offset + int(index)), self.size)

    def __iter__(self) -> Iterator[torch.Tensor]:
        info = torch.utils.data.get_worker_info()
        index, step = (0, 1) if info is None else (info.id, info.num_workers)
        while self.length is None or index < self.length:
            yield self[index]
            index += step
