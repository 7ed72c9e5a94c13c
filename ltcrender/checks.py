"""The renderers' input checks: one SVBRDF validator and one pattern validator for every op.

Maps follow CONVENTIONS section 2 (``[B, 10, H, W]``: unit normal, diffuse albedo, roughness,
specular albedo) and patterns section 4 (``[3, Hp, Wp]`` in [0, 1]). The renderers take normals
as given (not renormalised), so their length must be 1 within :data:`NORMAL_TOLERANCE`.
Each check raises ``ValueError`` naming the argument and, for maps, the first offending pixel.
"""

from __future__ import annotations

import numpy as np
import torch

SVBRDF_CHANNELS = 10
NORMAL_TOLERANCE = 1e-3  # | |n| - 1 | allowed
ZERO_NORMAL = 1e-6  # a normal shorter than this has no direction at all
_RANGES = (("diffuse albedo", slice(3, 6)), ("roughness", slice(6, 7)), ("specular albedo", slice(7, 10)))


def as_numpy(value, name: str, ndim: int) -> np.ndarray:
    """``value`` (tensor or array-like) as a numpy array of its own float type, without a copy
    where it already is one."""
    if isinstance(value, torch.Tensor):
        if not value.dtype.is_floating_point:
            raise ValueError(f"{name}: expected a floating-point tensor, got {value.dtype}")
        array = value.detach().cpu().numpy()
    else:
        try:
            array = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{name}: expected a tensor of numbers ({exc})") from exc
    if array.ndim != ndim:
        raise ValueError(f"{name}: expected {ndim} dimensions, got shape {list(array.shape)}")
    if array.size == 0:
        raise ValueError(f"{name}: is empty ({list(array.shape)})")
    return array


def _surely_valid(a: np.ndarray) -> bool:
    """A fast pass of reductions that says True only where the full checks must pass: channels
    3:10 in [0, 1] and squared normal lengths well inside the tolerance (a margin of 1e-6 of it
    covers the rounding of the lengths). NaN propagates through the minima and maxima, and
    infinities leave the ranges, so both fail here too."""
    rest = a[:, 3:10]
    if not (rest.min() >= 0 and rest.max() <= 1):
        return False
    n = a[:, 0:3]
    sq = n[:, 0] * n[:, 0] + n[:, 1] * n[:, 1] + n[:, 2] * n[:, 2]
    tol = NORMAL_TOLERANCE * (1 - 1e-6)
    return bool((1 - tol) ** 2 <= sq.min() and sq.max() <= (1 + tol) ** 2)


def check_svbrdf(svbrdf, name: str = "svbrdf") -> None:
    """Raise ValueError unless ``svbrdf`` (a tensor or array ``[B, 10, H, W]``) is finite, has
    unit normals (within :data:`NORMAL_TOLERANCE`) and albedos and roughness in [0, 1]."""
    a = as_numpy(svbrdf, name, 4)
    if a.shape[1] != SVBRDF_CHANNELS:
        raise ValueError(f"{name}: expected {SVBRDF_CHANNELS} channels, shape [B, 10, H, W], got {list(a.shape)}")
    if _surely_valid(a):  # the common case, without the passes below
        return
    a = a.astype(np.float64)
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: contains NaN or infinite values ({int(np.sum(~np.isfinite(a)))} values)")
    length = np.sqrt(np.sum(a[:, 0:3] ** 2, axis=1))
    if np.any(length < ZERO_NORMAL):
        b, i, j = np.argwhere(length < ZERO_NORMAL)[0]
        raise ValueError(f"{name}: normals (channels 0:3) must have unit length; zero length at batch {b}, "
                         f"pixel ({i}, {j})")
    bad = np.abs(length - 1) > NORMAL_TOLERANCE
    if np.any(bad):
        b, i, j = np.argwhere(bad)[0]
        raise ValueError(f"{name}: normals (channels 0:3) must have unit length within {NORMAL_TOLERANCE}; "
                         f"|n| = {length[b, i, j]:.6g} at batch {b}, pixel ({i}, {j})")
    for what, sl in _RANGES:
        part = a[:, sl]
        if part.min() < 0 or part.max() > 1:
            raise ValueError(f"{name}: {what} must lie in [0, 1], got [{part.min():.6g}, {part.max():.6g}]")


def check_pattern(pattern, name: str = "pattern") -> None:
    """Raise ValueError unless ``pattern`` (a tensor or array ``[3, Hp, Wp]``) is finite and in [0, 1]."""
    p = as_numpy(pattern, name, 3)
    if p.shape[0] != 3:
        raise ValueError(f"{name}: expected shape [3, Hp, Wp], got {list(p.shape)}")
    if p.min() >= 0 and p.max() <= 1:  # also finite: NaN propagates to min and max
        return
    if not np.all(np.isfinite(p)):
        raise ValueError(f"{name}: contains NaN or infinite values")
    raise ValueError(f"{name}: values must lie in [0, 1], found {p.min():.6g} to {p.max():.6g}")


__all__ = ["check_svbrdf", "check_pattern", "NORMAL_TOLERANCE", "SVBRDF_CHANNELS"]
