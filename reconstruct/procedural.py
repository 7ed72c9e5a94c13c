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

These are the *classic* families, the v1 generator. ``generate(seed, size, families="v2")`` widens
it with what artist-made SVBRDFs have and v1 lacks (``FAMILIES``, mixed by ``FAMILY_MIXES``):

- ``partial_metal``: a base colour under metalness ``m`` strictly inside (0, 1), constant or varying
  between two levels, ``diffuse = base (1 - m)``, ``specular = lerp(0.04, base, m)``
  (:func:`metalness_albedos`), over the classic structures;
- ``coated``: a coloured diffuse under a grey or tinted specular coating, k_s in [0.02, 0.6], over
  the classic structures;
- ``smooth``: slow variation only, colour and roughness gradients below ``SMOOTH_FMAX`` cycles per
  sample width and gentle bumps, under any layer model;
- ``mix``: two distinct materials (any layer models) through a mask from a structure or from noise,
  with a sharp or a smooth boundary.

``v2`` draws ``classic`` 40 % of the time and each new family 15 %; a ``classic`` draw is the v1
material of the same seed, bitwise (the family is drawn from its own stream, :func:`draw_family`),
so the held-out seeds of ``test_seeds`` give the same classic materials under both versions and a
benchmark can report the two side by side, per family (``generate_with_info``'s ``"family"``).
The default stays ``"v1"`` so that every existing figure and the shipped model's training data
keep their materials; training should ask for ``"v2"``.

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
from collections.abc import Iterator, Mapping, Sequence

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

# --- families: generator versions --------------------------------------------------------------
# "classic" is the v1 generator (the eleven structures with dielectric and metal layers); the others
# add what artist-made SVBRDFs have and it lacks (issue 15, item 3).
FAMILIES = ("classic", "partial_metal", "coated", "smooth", "mix")
FAMILY_MIXES = {
    "v1": {"classic": 1.0},
    # The sharp structures keep the largest share; the four new families split the rest evenly.
    "v2": {"classic": 0.4, "partial_metal": 0.15, "coated": 0.15, "smooth": 0.15, "mix": 0.15},
}
# v1 stays the default so that held-out figures, the shipped model's training data and every
# caller that names no mix keep their materials bitwise; training should ask for "v2".
DEFAULT_FAMILIES = "v1"
FAMILY_STREAM = 0x7632  # second word of the family draw's seed sequence [seed, FAMILY_STREAM]
METALNESS_DIELECTRIC_F0 = 0.04  # the metalness workflow's F0 at m = 0
METALNESS_MIN = 0.05  # partial metalness stays strictly inside (0, 1): the ends are classic layers
METALNESS_MAX = 0.95
METALNESS_SPAN_MIN = 0.2  # a spatially varying metalness spans at least this much
METALNESS_CONSTANT_PROBABILITY = 0.4  # else m varies between two levels over the map
COAT_F0_MIN = 0.02  # grey or tinted coatings, from a dielectric's F0 to a glossy coat's
COAT_F0_MAX = 0.6
COAT_TINT_PROBABILITY = 0.4
COLOURED_SATURATION_MIN = 0.25  # sRGB HSV saturation of the "coloured" palette
SMOOTH_FMAX = 3.0  # cycles per sample width: the smooth family's colour and roughness fields
SMOOTH_SLOPE_MAX = 0.15  # RMS slope of the smooth family's gentle bumps
SMOOTH_FINISHES = {"dielectric": 0.3, "coated": 0.35, "partial_metal": 0.25, "metal": 0.1}
MIX_FINISHES = {"dielectric": 0.3, "coated": 0.3, "partial_metal": 0.25, "metal": 0.15}
MIX_COVERAGE = 0.25  # each of the two materials covers at least this share of the map
MIX_CONTRAST_MIN = 0.15  # the two materials differ by this much in some albedo channel or roughness
MIX_REDRAWS = 20
MIX_EDGE_MAX = 0.12  # a smooth boundary's half-width, in quantiles of the mask's pattern
MIX_TIE_NOISE = 0.05  # breaks the plateaus of a structure's tone (tiles, studs) before thresholding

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
    elif style == "coloured":  # clearly coloured (paints, plastics, dyed coats), never grey
        h, s, v = rng.uniform(0, 1), rng.uniform(COLOURED_SATURATION_MIN, 0.9), rng.uniform(0.2, DIFFUSE_VALUE_MAX)
        c0 = _hsv(h, s, v)
        c1 = _hsv(h + rng.normal(0, 0.03), s * rng.uniform(0.8, 1.1), v * rng.uniform(0.6, 1.1))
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


def _colour_map(layer: dict, tone: Array, cavity: Array) -> Array:
    """[3, H, W]: the layer's colour pair blended by ``tone``, darkened in the cavities."""
    diffuse = layer["c0"][:, None, None] + (layer["c1"] - layer["c0"])[:, None, None] * tone[None]
    return diffuse * (1.0 - layer["ao"] * cavity)[None]


def _roughness_map(layer: dict, tone: Array, rnoise: Array, cavity: Array) -> Array:
    """[H, W]: the layer's roughness level varied by its own noise and the tone (worn/dirty parts
    are rougher or smoother). Zero-mean variation so the drawn level stays the map's typical value."""
    vary = rnoise + 0.5 * (tone - tone.mean()) + 0.5 * (cavity - cavity.mean())
    rough = layer["rough"] + layer["rough_var"] * vary
    return np.clip(rough, ROUGHNESS_MIN, ROUGHNESS_MAX)


def _layer_maps(layer: dict, tone: Array, rnoise: Array, cavity: Array) -> tuple[Array, Array, Array]:
    """Diffuse [3,H,W], roughness [H,W], specular [3,H,W] of one layer over the whole map."""
    t = tone[None]
    diffuse = _colour_map(layer, tone, cavity)
    rough = _roughness_map(layer, tone, rnoise, cavity)
    spec = layer["f0"][:, None, None]
    if layer["metal"]:  # metals: the specular colour carries the texture, slightly
        spec = spec * (1.0 - 0.25 * layer["tone_noise"] * (1.0 - t))
    spec = np.broadcast_to(spec, diffuse.shape)
    return diffuse, rough, spec


# --- shared steps of every family --------------------------------------------------------------
def _shared_noise(rng: np.random.Generator, size: int) -> tuple[Array, Array]:
    """Colour and roughness noise shared by a material's layers: low-frequency blotches plus grain."""
    tone_noise = _fbm(rng, size, rng.uniform(2.0, 3.5), 1.0, rng.uniform(8.0, max(8.0, size / 2)))
    rnoise = _fbm(rng, size, rng.uniform(1.5, 3.5), 1.0, rng.uniform(6.0, max(6.0, size / 2)))
    return tone_noise, rnoise


def _cavity(height: Array) -> tuple[Array, Array]:
    """The standardised height and its cavities (0 on the upper half, up to 1 two deviations down)."""
    hn = _standardise(height)
    return hn, np.clip(-hn, 0.0, 2.0) * 0.5


def _draw_slope(rng: np.random.Generator) -> float:
    """RMS slope of the main height field: sometimes nearly flat, else from gentle to steep."""
    if rng.random() < FLAT_PROBABILITY:
        return rng.uniform(0.0, FLAT_SLOPE_MAX)
    return _log_uniform(rng, SLOPE_MIN, SLOPE_MAX)


def _normal_map(
    rng: np.random.Generator,
    size: int,
    height: Array,
    slope: float,
    scratches: Array | None,
    tilt: Array | None,
    overlay: bool = True,
) -> tuple[Array, Array | None]:
    """Normals ``[3, H, W]`` of ``height`` scaled to RMS ``slope``, plus scratch grooves (the
    structure's, or with ``overlay`` sometimes drawn on top) and facet tilts; slopes capped at
    ``MAX_SLOPE``. Returns the normals and the scratch field used (or None)."""
    sx, sy = _slopes(height)
    scale = np.float32(slope / max(_rms(sx, sy), 1e-12))
    sx, sy = sx * scale, sy * scale
    if overlay and scratches is None and rng.random() < SCRATCH_OVERLAY_PROBABILITY:
        scratches = _scratch_field(rng, size, int(rng.integers(10, 150)))
    if scratches is not None:
        depth = np.float32(_log_uniform(rng, 0.3, 2.0) / size)  # ~ slope 0.3..2 across a groove
        gx, gy = _slopes(-depth * scratches)
        sx, sy = sx + gx, sy + gy
    if tilt is not None:
        sx, sy = sx + tilt[0], sy + tilt[1]
    mag = np.sqrt(sx * sx + sy * sy)
    cap = np.minimum(1.0, MAX_SLOPE / np.maximum(mag, 1e-12)).astype(np.float32)
    return _normals_from_slopes(sx * cap, sy * cap), scratches


def _assemble(normal: Array, diffuse: Array, rough: Array, spec: Array) -> torch.Tensor:
    out = np.concatenate([
        normal,
        np.clip(diffuse, 0.0, 1.0),
        np.clip(rough, ROUGHNESS_MIN, ROUGHNESS_MAX)[None],
        np.clip(spec, 0.0, 1.0),
    ]).astype(np.float32)
    return torch.from_numpy(np.ascontiguousarray(out))


def _draw_structure(rng: np.random.Generator, size: int) -> tuple[str, dict]:
    kind = KINDS[int(rng.choice(len(KINDS), p=_KIND_P))]
    return kind, _STRUCTURES[kind][0](rng, size)


# --- the classic families (generator v1) -----------------------------------------------------
def _classic(seed: int, size: int) -> tuple[torch.Tensor, dict]:
    """The v1 generator: one of the eleven structures, one or two layers (dielectric or metal)."""
    rng = np.random.default_rng(seed)
    kind, st = _draw_structure(rng, size)
    height = st["height"].astype(np.float32)
    tone = st["tone"].astype(np.float32)
    rough_range = st.get("rough_range", (ROUGHNESS_MIN, ROUGHNESS_MAX))
    tone_noise, rnoise = _shared_noise(rng, size)
    hn, cavity = _cavity(height)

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

    slope = _draw_slope(rng) * st.get("slope_scale", 1.0)
    normal, scratches = _normal_map(rng, size, height, slope, scratches, st.get("tilt"))
    info = {
        "seed": seed,
        "family": "classic",
        "kind": kind,
        "variant": st.get("variant", kind),
        "mixture": mixture,
        "metal_a": layer_a["metal"],
        "metal_b": None if layer_b is None else layer_b["metal"],
        "slope": float(slope),
        "scratches": scratches is not None,
    }
    return _assemble(normal, diffuse, rough, spec), info


# --- the widened families (generator v2) -----------------------------------------------------
def metalness_albedos(base: Array, metalness: Array | float) -> tuple[Array, Array]:
    """The metalness workflow of artist data: ``diffuse = base (1 - m)`` and
    ``specular = lerp(METALNESS_DIELECTRIC_F0, base, m)``, for ``base [3, H, W]`` (linear RGB)
    and ``m`` a number or ``[H, W]`` in [0, 1]."""
    m = np.asarray(metalness, np.float32)
    m = m[None] if m.ndim == 2 else m
    base = np.asarray(base, np.float32)
    return base * (1.0 - m), METALNESS_DIELECTRIC_F0 + (base - METALNESS_DIELECTRIC_F0) * m


def _smooth_field(rng: np.random.Generator, size: int) -> Array:
    """A slowly varying field in [0, 1]: a linear ramp in a random direction plus noise below
    ``SMOOTH_FMAX`` cycles per sample width."""
    a, _ = _rotated(size, rng.uniform(0.0, 2.0 * math.pi))
    ramp = rng.uniform(0.0, 1.0)
    noise = _fbm(rng, size, rng.uniform(3.0, 4.5), 1.0, rng.uniform(1.0, SMOOTH_FMAX))
    return _unit(ramp * _standardise(a) + (1.0 - ramp) * noise)


def _sample_coat(rng: np.random.Generator, palette: str, rough_range) -> dict:
    """A coloured diffuse under a grey or tinted specular coating, k_s in [COAT_F0_MIN, COAT_F0_MAX]
    (varnish, lacquer, glazes, satin and glossy paints, coated plastics)."""
    c0, c1 = _palette(rng, palette)
    tinted = bool(rng.random() < COAT_TINT_PROBABILITY)
    if tinted:  # tinted clear coats, pearlescent and candy paints
        # The level keeps a margin to the bounds so that clipping leaves the tint visible.
        level = _log_uniform(rng, COAT_F0_MIN * 1.5, COAT_F0_MAX / 1.5)
        tint = np.asarray(_hsv(rng.uniform(0, 1), rng.uniform(0.15, 0.6), 1.0), np.float32)
        f0 = np.clip(level * tint / tint.mean(), COAT_F0_MIN, COAT_F0_MAX)
    else:
        f0 = np.full(3, _log_uniform(rng, COAT_F0_MIN, COAT_F0_MAX), np.float32)
    return {
        "model": "coated",
        "metal": False,
        "tinted": tinted,
        "f0": f0.astype(np.float32),
        "f0_var": 0.0 if rng.random() < 0.6 else rng.uniform(0.1, 0.5),  # wear of the coat
        "c0": np.asarray(c0, np.float32),
        "c1": np.asarray(c1, np.float32),
        "rough": _sample_roughness(rng, *rough_range),
        "rough_var": 0.0 if rng.random() < 0.3 else _log_uniform(rng, 0.03, 0.3),
        "ao": rng.uniform(0.0, 0.6),
        "tone_noise": rng.uniform(0.0, 0.4),
    }


def _sample_partial_metal(rng: np.random.Generator, palette: str, rough_range) -> dict:
    """A base colour under metalness ``m`` strictly inside (0, 1): a constant per material or a
    field between two levels (worn metal, metallic paint, dusty or oxidised metal)."""
    if rng.random() < 0.5:  # a metal's colour as base (tarnished towards darker)
        c0 = _metal_f0(rng)
        c1 = (c0 * rng.uniform(0.5, 1.0)).astype(np.float32)
    else:
        c0, c1 = _palette(rng, palette)
    if rng.random() < METALNESS_CONSTANT_PROBABILITY:
        lo = hi = rng.uniform(0.1, 0.9)
    else:
        lo = rng.uniform(METALNESS_MIN, METALNESS_MAX - METALNESS_SPAN_MIN)
        hi = rng.uniform(lo + METALNESS_SPAN_MIN, METALNESS_MAX)
    return {
        "model": "partial_metal",
        "metal": False,
        "metalness": (float(lo), float(hi)),
        "c0": np.asarray(c0, np.float32),
        "c1": np.asarray(c1, np.float32),
        "rough": _sample_roughness(rng, *rough_range),
        "rough_var": 0.0 if rng.random() < 0.3 else _log_uniform(rng, 0.03, 0.3),
        "ao": rng.uniform(0.0, 0.6),
        "tone_noise": rng.uniform(0.0, 0.4),
    }


def _sample_finish(rng: np.random.Generator, model: str, palette: str, rough_range) -> dict:
    """One layer of a widened material: ``dielectric`` or ``metal`` (the classic layers),
    ``coated`` or ``partial_metal``."""
    if model == "coated":
        return _sample_coat(rng, palette, rough_range)
    if model == "partial_metal":
        return _sample_partial_metal(rng, palette, rough_range)
    layer = _sample_layer(rng, 1.0 if model == "metal" else 0.0, palette, rough_range)
    return {**layer, "model": model}


def _finish_maps(
    layer: dict, tone: Array, rnoise: Array, cavity: Array, field: Array
) -> tuple[Array, Array, Array, Array | None]:
    """Diffuse, roughness, specular and (for ``partial_metal``, else None) metalness of one layer;
    ``field`` in [0, 1] places the metalness between its two levels and wears a coat."""
    if layer["model"] in ("dielectric", "metal"):
        return (*_layer_maps(layer, tone, rnoise, cavity), None)
    rough = _roughness_map(layer, tone, rnoise, cavity)
    colour = _colour_map(layer, tone, cavity)
    if layer["model"] == "coated":
        f0 = layer["f0"][:, None, None] * (1.0 - layer["f0_var"] * field)[None]
        return colour, rough, np.clip(f0, COAT_F0_MIN, COAT_F0_MAX), None
    lo, hi = layer["metalness"]
    metalness = (lo + (hi - lo) * field).astype(np.float32)
    diffuse, spec = metalness_albedos(colour, metalness)
    return diffuse, rough, spec, metalness


def _nominal(layer: dict) -> Array:
    """A layer's typical (diffuse RGB, roughness, specular RGB), to tell two layers apart."""
    colour = 0.5 * (layer["c0"] + layer["c1"])
    if layer["model"] == "partial_metal":
        diffuse, spec = metalness_albedos(colour[:, None, None], 0.5 * sum(layer["metalness"]))
        diffuse, spec = diffuse[:, 0, 0], spec[:, 0, 0]
    else:
        diffuse, spec = colour, layer["f0"]
    return np.concatenate([diffuse, [layer["rough"]], spec]).astype(np.float32)


def _pick(rng: np.random.Generator, weights: dict[str, float]) -> str:
    names = tuple(weights)
    p = np.array([weights[n] for n in names], np.float64)
    return names[int(rng.choice(len(names), p=p / p.sum()))]


def _structured(rng: np.random.Generator, size: int, seed: int, family: str) -> tuple[torch.Tensor, dict, dict]:
    """``coated`` or ``partial_metal``: the new layer models over the classic structures (their
    relief, tone, scratches and facet tilts; their layer hints other than palette and roughness
    range are not used). One layer, no second one: mixes are the ``mix`` family's."""
    kind, st = _draw_structure(rng, size)
    height = st["height"].astype(np.float32)
    tone = st["tone"].astype(np.float32)
    rough_range = st.get("rough_range", (ROUGHNESS_MIN, ROUGHNESS_MAX))
    tone_noise, rnoise = _shared_noise(rng, size)
    _, cavity = _cavity(height)
    palette = st.get("palette", "any")
    palette = palette if palette in ("wood", "leather", "brick") else "coloured"
    layer = _sample_finish(rng, family, palette, rough_range)
    tone_a = np.clip(tone + layer["tone_noise"] * 0.25 * tone_noise, 0.0, 1.0)
    source = _pick(rng, {"tone": 1.0, "smooth": 1.0, "blotches": 1.0})  # what varies m or the coat
    if source == "smooth":
        field = _smooth_field(rng, size)
    elif source == "blotches":
        field = _unit(tone_noise)
    else:
        field = tone_a
    diffuse, rough, spec, metalness = _finish_maps(layer, tone_a, rnoise, cavity, field)
    slope = _draw_slope(rng) * st.get("slope_scale", 1.0)
    normal, scratches = _normal_map(rng, size, height, slope, st.get("scratches"), st.get("tilt"))
    info = {
        "seed": seed,
        "family": family,
        "kind": kind,
        "variant": st.get("variant", kind),
        "mixture": None,
        "finish_a": layer["model"],
        "finish_b": None,
        "field": source,
        "slope": float(slope),
        "scratches": scratches is not None,
    }
    return _assemble(normal, diffuse, rough, spec), info, {"metalness": metalness, "layer": layer}


def _smooth(rng: np.random.Generator, size: int, seed: int) -> tuple[torch.Tensor, dict, dict]:
    """Slow variation only: colour and roughness gradients below ``SMOOTH_FMAX`` cycles per width
    and gentle bumps (RMS slope at most ``SMOOTH_SLOPE_MAX``), under any of the layer models."""
    model = _pick(rng, SMOOTH_FINISHES)
    layer = _sample_finish(rng, model, "any" if model in ("dielectric", "metal") else "coloured",
                           (ROUGHNESS_MIN, ROUGHNESS_MAX))
    tone = _smooth_field(rng, size)
    rnoise = 2.0 * _smooth_field(rng, size) - 1.0
    field = _smooth_field(rng, size)
    height = _fbm(rng, size, rng.uniform(3.0, 4.5), 1.0, rng.uniform(1.0, 2.0 * SMOOTH_FMAX))
    # No cavities (the colour follows the tone alone) and no scratches or tilts.
    diffuse, rough, spec, metalness = _finish_maps(layer, tone, rnoise, np.zeros_like(tone), field)
    flat = rng.random() < FLAT_PROBABILITY
    slope = rng.uniform(0.0, FLAT_SLOPE_MAX) if flat else _log_uniform(rng, 0.005, SMOOTH_SLOPE_MAX)
    normal, _ = _normal_map(rng, size, height, slope, None, None, overlay=False)
    info = {
        "seed": seed,
        "family": "smooth",
        "kind": "smooth",
        "variant": model,
        "mixture": None,
        "finish_a": model,
        "finish_b": None,
        "field": "smooth",
        "slope": float(slope),
        "scratches": False,
    }
    return _assemble(normal, diffuse, rough, spec), info, {"metalness": metalness, "layer": layer}


def _mix(rng: np.random.Generator, size: int, seed: int) -> tuple[torch.Tensor, dict, dict]:
    """Two distinct materials (any layer models) through a mask from a structure's tone (sharp
    boundaries) or from low-frequency noise (sharp or smooth ones), each material covering about
    ``MIX_COVERAGE`` of the map or more."""
    source = _pick(rng, {"noise": 0.5, "structure": 0.5})
    if source == "structure":
        kind, st = _draw_structure(rng, size)
        height = st["height"].astype(np.float32)
        tone = st["tone"].astype(np.float32)
        pattern = _unit(tone) + MIX_TIE_NOISE * _fbm(rng, size, 3.0, 1.0, 8.0)
        variant = st.get("variant", kind)
    else:
        kind = variant = "noise"
        st = {}
        pattern = _fbm(rng, size, rng.uniform(2.0, 3.5), 1.0, rng.uniform(3.0, 16.0))
        relief = _fbm(rng, size, rng.uniform(2.0, 3.5), 1.0, rng.uniform(4.0, max(4.0, size / 4)))
        height = None  # the step at the boundary is added once the mask is known
        tone = None  # the colour follows the blotches
    tone_noise, rnoise = _shared_noise(rng, size)
    coverage = rng.uniform(MIX_COVERAGE, 1.0 - MIX_COVERAGE)  # of layer b
    # A structure's edges are sharp whatever the threshold; noise boundaries may be either.
    sharp = source == "structure" or bool(rng.random() < 0.4)
    edge = rng.uniform(0.002, 0.01) if sharp else rng.uniform(0.05, MIX_EDGE_MAX)  # in quantiles of the pattern
    # Threshold at quantiles so each region keeps its share whatever the pattern's distribution.
    q = np.quantile(pattern, [max(0.0, 1.0 - coverage - edge), min(1.0, 1.0 - coverage + edge)])
    lo, hi = float(q[0]), float(q[1])
    mask = _smoothstep(lo, hi + 1e-6, pattern) if hi > lo else (pattern > lo).astype(np.float32)
    if height is None:
        step = rng.uniform(0.2, 2.0) * (1.0 if rng.random() < 0.7 else -1.0)  # b a layer on top, or inlaid
        height = (relief + step * mask).astype(np.float32)
    _, cavity = _cavity(height)
    layer_a = _sample_finish(rng, _pick(rng, MIX_FINISHES), "any", (ROUGHNESS_MIN, ROUGHNESS_MAX))
    for _ in range(MIX_REDRAWS):  # the second material must differ visibly from the first
        layer_b = _sample_finish(rng, _pick(rng, MIX_FINISHES), "any", (ROUGHNESS_MIN, ROUGHNESS_MAX))
        if np.abs(_nominal(layer_a) - _nominal(layer_b)).max() >= MIX_CONTRAST_MIN:
            break
    else:  # still alike: push b's roughness to the far end
        layer_b["rough"] = GLOSSY_ROUGHNESS_MAX if layer_a["rough"] > 0.5 else MATTE_ROUGHNESS_MIN
    field = _smooth_field(rng, size)
    tone = _unit(tone_noise) if tone is None else tone
    maps = []
    for layer in (layer_a, layer_b):
        t = np.clip(tone + layer["tone_noise"] * 0.25 * tone_noise, 0.0, 1.0)
        maps.append(_finish_maps(layer, t, rnoise, cavity, field))
    (d_a, r_a, s_a, m_a), (d_b, r_b, s_b, m_b) = maps
    diffuse = d_a + (d_b - d_a) * mask[None]
    rough = r_a + (r_b - r_a) * mask
    spec = s_a + (s_b - s_a) * mask[None]
    slope = _draw_slope(rng) * st.get("slope_scale", 1.0)
    normal, scratches = _normal_map(rng, size, height, slope, st.get("scratches"), st.get("tilt"))
    info = {
        "seed": seed,
        "family": "mix",
        "kind": kind,
        "variant": variant,
        "mixture": "sharp" if sharp else "smooth",
        "finish_a": layer_a["model"],
        "finish_b": layer_b["model"],
        "field": source,
        "slope": float(slope),
        "scratches": scratches is not None,
    }
    fields = {"mask": mask, "metalness": None, "metalness_b": None, "layer": layer_a, "layer_b": layer_b}
    fields["metalness"], fields["metalness_b"] = m_a, m_b
    return _assemble(normal, diffuse, rough, spec), info, fields


# --- family mixes and the generator ----------------------------------------------------------
_FAMILY_BUILDERS = {
    "partial_metal": lambda rng, size, seed: _structured(rng, size, seed, "partial_metal"),
    "coated": lambda rng, size, seed: _structured(rng, size, seed, "coated"),
    "smooth": _smooth,
    "mix": _mix,
}


def family_mix(families: str | Mapping[str, float]) -> dict[str, float]:
    """The proportions of each family in ``FAMILIES`` order (summing to 1) for a named generator
    version (``"v1"``, ``"v2"``, see ``FAMILY_MIXES``) or a mapping of family names to weights."""
    if isinstance(families, str):
        if families not in FAMILY_MIXES:
            raise ValueError(f"families {families!r}: expected one of {sorted(FAMILY_MIXES)} or a mapping")
        families = FAMILY_MIXES[families]
    unknown = set(families) - set(FAMILIES)
    if unknown:
        raise ValueError(f"families: unknown {sorted(unknown)}; expected some of {list(FAMILIES)}")
    weights = [float(families.get(name, 0.0)) for name in FAMILIES]
    if not all(math.isfinite(w) and w >= 0.0 for w in weights) or sum(weights) <= 0.0:
        raise ValueError(f"families: weights must be finite, non-negative and not all zero, got {dict(families)}")
    total = sum(weights)
    return {name: w / total for name, w in zip(FAMILIES, weights, strict=True)}


def draw_family(seed: int, families: str | Mapping[str, float] = DEFAULT_FAMILIES) -> str:
    """The family of material ``seed`` under ``families``, without generating it.

    Drawn from its own stream (``[seed, FAMILY_STREAM]``) so that a ``classic`` draw is the v1
    material of the same seed, bitwise, whichever mix picked it.
    """
    mix = family_mix(families)
    if mix["classic"] == 1.0:
        return "classic"
    return _pick(np.random.default_rng([int(seed), FAMILY_STREAM]), mix)


def _generate(seed: int, size: int, families: str | Mapping[str, float]) -> tuple[torch.Tensor, dict, dict]:
    """The material, its description and (new families) the fields behind it, for the tests."""
    seed = int(seed)
    size = int(size)
    if size < 8:
        raise ValueError(f"size {size} too small (at least 8)")
    if seed < 0:
        raise ValueError(f"seed {seed} is negative")
    family = draw_family(seed, families)
    if family == "classic":
        return (*_classic(seed, size), {})
    rng = np.random.default_rng([seed, FAMILY_STREAM])
    _pick(rng, family_mix(families))  # the family draw, repeated to continue the same stream
    return _FAMILY_BUILDERS[family](rng, size, seed)


def generate_with_info(
    seed: int, size: int, families: str | Mapping[str, float] = DEFAULT_FAMILIES
) -> tuple[torch.Tensor, dict]:
    """:func:`generate` and a dict describing what was drawn (family, structure kind, variant,
    mixture, layers, bump slope), for tests, per-family statistics and debugging. The dict depends
    on the seed and ``families`` only, not on the size."""
    out, info, _ = _generate(seed, size, families)
    return out, info


def generate(seed: int, size: int, families: str | Mapping[str, float] = DEFAULT_FAMILIES) -> torch.Tensor:
    """The procedural material of ``seed`` as a ``[10, size, size]`` float32 SVBRDF tensor.

    Deterministic: the same ``(seed, size, families)`` gives bitwise the same tensor. ``families``
    is a generator version (``"v1"``, the default: the classic families; ``"v2"``: widened) or a
    mapping of ``FAMILIES`` to weights. Training uses ``train_seed(i)``, evaluation ``test_seeds(n)``.
    """
    return _generate(seed, size, families)[0]


def generate_batch(
    seeds: Sequence[int], size: int, families: str | Mapping[str, float] = DEFAULT_FAMILIES
) -> torch.Tensor:
    """``[B, 10, size, size]``: :func:`generate` for each seed."""
    seeds = list(seeds)
    if not seeds:
        return torch.empty((0, 10, int(size), int(size)), dtype=torch.float32)
    return torch.stack([generate(s, size, families) for s in seeds])


class ProceduralDataset(torch.utils.data.IterableDataset):
    """Training materials ``generate(train_seed(seed_offset + i), size, families)`` for
    ``i = 0, 1, ...``.

    ``length=None`` iterates forever. Indexing (``dataset[i]``) gives the same material as
    iteration, so a material depends only on its index. With several DataLoader workers the
    indices are split between them (worker ``w`` of ``W`` takes ``w, w + W, ...``), so each
    material appears once per pass.
    """

    def __init__(
        self,
        size: int,
        length: int | None = None,
        seed_offset: int = 0,
        families: str | Mapping[str, float] = DEFAULT_FAMILIES,
    ) -> None:
        super().__init__()
        if length is not None and length < 0:
            raise ValueError(f"length {length} is negative")
        if not 0 <= seed_offset < TRAIN_SEED_LIMIT:
            raise ValueError(f"seed_offset {seed_offset} outside [0, {TRAIN_SEED_LIMIT})")
        family_mix(families)  # refuse a bad mix here, not in a worker
        self.size = int(size)
        self.length = None if length is None else int(length)
        self.seed_offset = int(seed_offset)
        self.families = families

    def __len__(self) -> int:
        if self.length is None:
            raise TypeError("ProceduralDataset(length=None) is infinite and has no len()")
        return self.length

    def __getitem__(self, index: int) -> torch.Tensor:
        if self.length is not None and not 0 <= index < self.length:
            raise IndexError(f"index {index} outside [0, {self.length})")
        return generate(train_seed(self.seed_offset + int(index)), self.size, self.families)

    def __iter__(self) -> Iterator[torch.Tensor]:
        info = torch.utils.data.get_worker_info()
        index, step = (0, 1) if info is None else (info.id, info.num_workers)
        while self.length is None or index < self.length:
            yield self[index]
            index += step
