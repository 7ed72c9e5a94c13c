"""Fields the structures and families are made of: coordinates, spectral (fBm), value and cellular
noise, scratches and slow ramps; all drawn from a given generator, never the global one."""

from __future__ import annotations

import functools
import math

import cv2
import numpy as np

from .params import SMOOTH_FMAX, Array


@functools.lru_cache(maxsize=16)
def coords(size: int) -> tuple[Array, Array]:
    """Pixel-centre coordinates in sample widths, centred: ``x`` grows with the column,
    ``r`` with the row (i.e. ``r = -y``); pattern code only needs a consistent frame."""
    t = ((np.arange(size, dtype=np.float32) + 0.5) / size - 0.5).astype(np.float32)
    x = np.broadcast_to(t[None, :], (size, size))
    r = np.broadcast_to(t[:, None], (size, size))
    return x, r


def rotated(size: int, angle: float) -> tuple[Array, Array]:
    x, r = coords(size)
    c, s = np.float32(math.cos(angle)), np.float32(math.sin(angle))
    return c * x + s * r, -s * x + c * r


@functools.lru_cache(maxsize=16)
def frequencies(n: int) -> tuple[Array, Array]:
    """FFT frequency grids (cycles per tile) for an ``n x n`` real FFT."""
    fy = (np.fft.fftfreq(n) * n).astype(np.float32)[:, None]
    fx = (np.fft.rfftfreq(n) * n).astype(np.float32)[None, :]
    fx.flags.writeable = False  # shared through the cache
    fy.flags.writeable = False
    return fx, fy


def standardise(a: Array) -> Array:
    a = a - a.mean()
    std = float(a.std())
    return (a / std if std > 1e-12 else a).astype(np.float32)


def unit(a: Array) -> Array:
    """Affinely map to [0, 1] (min to 0, max to 1)."""
    lo, hi = float(a.min()), float(a.max())
    return ((a - lo) / (hi - lo) if hi - lo > 1e-12 else np.zeros_like(a)).astype(np.float32)


def smoothstep(e0: float, e1: float, a: Array) -> Array:
    t = np.clip((a - e0) / (e1 - e0), 0.0, 1.0)
    return (t * t * (3.0 - 2.0 * t)).astype(np.float32)


def log_uniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))


def fork(rng: np.random.Generator) -> np.random.Generator:
    """A child generator for a draw whose length depends on the map size: the parent advances by
    one value whatever the size, so a seed gives the same recipe (kind, colours, roughness,
    bump strength, mixture) at every size."""
    return np.random.default_rng(int(rng.integers(0, 2**63 - 1)))


def fbm(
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
    fx, fy = frequencies(n)
    if stretch != 1.0:
        c, s = math.cos(angle), math.sin(angle)
        along = fx * c + fy * s
        across = -fx * s + fy * c
        f = np.sqrt((along * stretch) ** 2 + across**2)
    else:
        f = np.sqrt(fx * fx + fy * fy)
    filt = np.maximum(f, fmin) ** (-beta / 2.0) * np.exp(-((f / fmax) ** 2))
    filt[0, 0] = 0.0
    white = fork(rng).standard_normal((n, n), dtype=np.float32)
    out = np.fft.irfft2(np.fft.rfft2(white) * filt.astype(np.float32), s=(n, n))
    if n != size:
        out = cv2.resize(out, (size, size), interpolation=cv2.INTER_CUBIC)
    return standardise(out)


def value_noise(rng: np.random.Generator, size: int, cells: int, octaves: int, gain: float) -> Array:
    """Classic value noise: random lattice values, bicubic interpolation, summed octaves."""
    rng = fork(rng)
    out = np.zeros((size, size), np.float32)
    amp = 1.0
    for _ in range(octaves):  # a handful of octaves, each a whole-image operation
        grid = rng.random((cells + 1, cells + 1), dtype=np.float32)
        out += amp * cv2.resize(grid, (size, size), interpolation=cv2.INTER_CUBIC)
        amp *= gain
        cells = min(cells * 2, size)
    return standardise(out)


def worley(rng: np.random.Generator, u: Array, v: Array, cells: int, jitter: float = 1.0):
    """Cellular (Worley) noise on a jittered grid of ``cells x cells`` feature points that wraps
    every ``cells`` units; ``u, v`` are in cell units. Returns the distances to the nearest and
    second-nearest feature points and the flat index of the nearest one's cell."""
    pts = (fork(rng).random((2, cells * cells), dtype=np.float32) - 0.5) * jitter + 0.5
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


def scratch_field(rng: np.random.Generator, size: int, count: int) -> Array:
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


def smooth_field(rng: np.random.Generator, size: int) -> Array:
    """A slowly varying field in [0, 1]: a linear ramp in a random direction plus noise below
    ``SMOOTH_FMAX`` cycles per sample width."""
    a, _ = rotated(size, rng.uniform(0.0, 2.0 * math.pi))
    ramp = rng.uniform(0.0, 1.0)
    noise = fbm(rng, size, rng.uniform(3.0, 4.5), 1.0, rng.uniform(1.0, SMOOTH_FMAX))
    return unit(ramp * standardise(a) + (1.0 - ramp) * noise)
