"""Linear radiance to display values: one exposure shared by the pictures that are compared, then
clip and sRGB (the pictures of ``svbrdf-run``, reconstruct.outputs)."""

from __future__ import annotations

import numpy as np
import torch

from svbrdf_base.errors import InputError

from .encoding import linear_to_srgb

__all__ = ["EXPOSURE_PERCENTILE", "as_chw", "shared_exposure", "tone_map"]

EXPOSURE_PERCENTILE = 99.0


def as_chw(image: torch.Tensor | np.ndarray, name: str) -> np.ndarray:
    """A linear RGB image as float32 ``[3, H, W]`` from a ``[1, 3, H, W]``/``[3, H, W]`` tensor or an
    ``[H, W, C]`` numpy array (grey repeated, alpha dropped)."""
    if isinstance(image, torch.Tensor):
        a = image.detach().to("cpu", torch.float32).numpy()
        if a.ndim == 4 and a.shape[0] == 1:
            a = a[0]
    else:
        a = np.asarray(image, dtype=np.float32)  # arrays are [H, W, C] as image files hold them
        if a.ndim == 2:
            a = a[..., None]
        if a.ndim == 3 and a.shape[2] in (1, 2, 3, 4):
            a = np.transpose(np.repeat(a[..., :1], 3, 2) if a.shape[2] < 3 else a[..., :3], (2, 0, 1))
    if a.ndim != 3 or a.shape[0] != 3 or 0 in a.shape:
        raise InputError(f"{name}: expected an RGB image [3, H, W] or [H, W, 3], got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{name}: contains NaN or infinite values")
    return a


def shared_exposure(image: torch.Tensor | np.ndarray, percentile: float = EXPOSURE_PERCENTILE) -> float:
    """The scale that maps ``image``'s ``percentile`` of the brightest channel to 1."""
    peak = float(np.percentile(np.max(as_chw(image, "image"), axis=0), percentile))
    return 1.0 / peak if peak > 1e-12 else 1.0


def tone_map(image: torch.Tensor | np.ndarray, exposure: float) -> np.ndarray:
    """Linear ``[3, H, W]`` (or ``[H, W, 3]``) -> display ``[H, W, 3]`` in [0, 1]: scale, clip, sRGB."""
    a = np.transpose(as_chw(image, "image"), (1, 2, 0)) * float(exposure)
    return linear_to_srgb(torch.from_numpy(np.ascontiguousarray(a))).numpy()
