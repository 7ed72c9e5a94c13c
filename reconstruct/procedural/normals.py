"""Height fields to normal maps (CONVENTIONS section 2), the bump strength and the scratch and
facet detail added on top."""

from __future__ import annotations

import numpy as np
import torch

from .noise import log_uniform, scratch_field
from .params import (
    FLAT_PROBABILITY,
    FLAT_SLOPE_MAX,
    MAX_SLOPE,
    SCRATCH_OVERLAY_PROBABILITY,
    SLOPE_MAX,
    SLOPE_MIN,
    Array,
)


def slopes(height: Array) -> tuple[Array, Array]:
    """``(dh/dx, dh/dy)`` per sample width for a height field in sample widths.

    ``x`` grows with the column; ``y`` decreases with the row (row 0 is the ``+y`` edge), so the
    row derivative changes sign.
    """
    h, w = height.shape
    d_row, d_col = np.gradient(height.astype(np.float32))
    return (d_col * w).astype(np.float32), (-d_row * h).astype(np.float32)


def normals_from_slopes(sx: Array, sy: Array) -> Array:
    """Unit normals ``(-dh/dx, -dh/dy, 1) / norm`` as ``[3, H, W]`` float32."""
    inv = 1.0 / np.sqrt(sx * sx + sy * sy + 1.0)
    return np.stack([-sx * inv, -sy * inv, inv]).astype(np.float32)


def rms(sx: Array, sy: Array) -> float:
    return float(np.sqrt(np.mean(sx * sx + sy * sy)))


def height_to_normal(height: Array | torch.Tensor, strength: float = 1.0) -> torch.Tensor:
    """Unit normal map ``[3, H, W]`` of a height field ``[H, W]`` (in sample widths, the map
    spanning width 1, scaled by ``strength``): proportional to ``(-dh/dx, -dh/dy, 1)`` with
    ``x`` increasing with the column and ``y`` decreasing with the row (CONVENTIONS section 2)."""
    h = height.detach().cpu().numpy() if isinstance(height, torch.Tensor) else np.asarray(height)
    if h.ndim != 2:
        raise ValueError(f"height: expected [H, W], got shape {h.shape}")
    sx, sy = slopes(h.astype(np.float32) * np.float32(strength))
    return torch.from_numpy(normals_from_slopes(sx, sy))


def draw_slope(rng: np.random.Generator) -> float:
    """RMS slope of the main height field: sometimes nearly flat, else from gentle to steep."""
    if rng.random() < FLAT_PROBABILITY:
        return rng.uniform(0.0, FLAT_SLOPE_MAX)
    return log_uniform(rng, SLOPE_MIN, SLOPE_MAX)


def normal_map(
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
    sx, sy = slopes(height)
    scale = np.float32(slope / max(rms(sx, sy), 1e-12))
    sx, sy = sx * scale, sy * scale
    if overlay and scratches is None and rng.random() < SCRATCH_OVERLAY_PROBABILITY:
        scratches = scratch_field(rng, size, int(rng.integers(10, 150)))
    if scratches is not None:
        depth = np.float32(log_uniform(rng, 0.3, 2.0) / size)  # ~ slope 0.3..2 across a groove
        gx, gy = slopes(-depth * scratches)
        sx, sy = sx + gx, sy + gy
    if tilt is not None:
        sx, sy = sx + tilt[0], sy + tilt[1]
    mag = np.sqrt(sx * sx + sy * sy)
    cap = np.minimum(1.0, MAX_SLOPE / np.maximum(mag, 1e-12)).astype(np.float32)
    return normals_from_slopes(sx * cap, sy * cap), scratches
