"""From a rectified crop to an SVBRDF: resampling, a single pass or overlapping tiles.

The input is a rectified linear-radiance crop ``[1, 3, N, N]`` in the orientation of
CONVENTIONS section 2 (row 0 the sample's ``+y`` edge, column 0 its ``-x`` edge), as the
front half of ``svbrdf-run`` produces it from a photograph.

Resolution
    :func:`predict_maps` resamples the crop to the output size: the model's training size
    (``model.info['size']``) by default, or ``size`` when that asks for more. Shrinking is
    area-filtered (``cv2.INTER_AREA``: every output pixel the mean of the input area it
    covers, fractional pixels weighted), so a 1000-pixel crop of fine texture does not
    alias; growing a smaller crop is bilinear. Resampling linear radiance by averaging is
    what a lower-resolution camera would have recorded.

Tiling (``size`` larger than the training size)
    The network runs on tiles of the training size that overlap by about a quarter of a
    tile (:func:`tile_starts`: the fewest tiles with at least that overlap, spread evenly,
    the first and last flush with the image edges). Each tile is given the position
    channels of *its pixels in the whole sample* (a window of ``position_grid(size,
    size)``), not a fresh grid, because the network uses them to know where the screen's
    mirror highlight falls. The tiles' outputs are blended with separable weights
    (:func:`blend_weights`): along each axis, inside an overlap of ``o`` pixels, the later
    tile's weight rises as ``sin^2(pi/2 (t + 1/2) / o)`` and the earlier one's falls as
    ``cos^2`` of the same, so the weights of all tiles add up to exactly 1 at every pixel
    and the result moves smoothly from one tile to the next (slope at most
    ``pi / (2 o)`` of the tiles' disagreement per pixel, no seam). Outside overlaps a
    tile's weight is 1. Normals are renormalised after blending; albedos and roughness,
    convex combinations of values in [0, 1], stay in it.

    Limits: a tile sees a quarter (or less) of the sample at the pixel density of the
    whole sample at training size, so texture appears larger to the network than in
    training, and the network's global channel attention sees only its tile. Tiling
    recovers detail the 128-pixel pass cannot hold, but it is not the resolution the
    model was trained at.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import cv2
import numpy as np
import torch

from svbrdf_base.errors import InputError

from .encoding import NORMAL
from .network import position_grid

__all__ = [
    "DEFAULT_OVERLAP_FRACTION",
    "resample_area",
    "tile_starts",
    "blend_weights",
    "Tile",
    "tile_layout",
    "TileBlend",
    "predict_tiled",
    "predict_maps",
    "training_size",
]

DEFAULT_OVERLAP_FRACTION = 0.25

# A tile function maps (image tile [1, 3, t, t], positions [2, t, t]) to maps [1, C, t, t].
TileFunction = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]


def resample_area(image: torch.Tensor, height: int, width: int | None = None) -> torch.Tensor:
    """Resample ``[B, C, H, W]`` to ``[B, C, height, width]``: area-filtered when shrinking
    (``cv2.INTER_AREA``), bilinear when growing; the same size is returned unchanged."""
    width = height if width is None else width
    if image.dim() != 4:
        raise ValueError(f"image: expected [B, C, H, W], got shape {tuple(image.shape)}")
    b, c, h, w = image.shape
    if (h, w) == (height, width):
        return image
    shrink = height <= h and width <= w
    interp = cv2.INTER_AREA if shrink else cv2.INTER_LINEAR
    src = image.detach().to("cpu", torch.float32).numpy()
    out = np.empty((b, c, height, width), np.float32)
    for i in range(b):
        for k in range(c):  # one channel at a time: cv2.resize handles at most 4 channels at once
            out[i, k] = cv2.resize(src[i, k], (width, height), interpolation=interp)
    return torch.from_numpy(out).to(image.dtype)


def tile_starts(size: int, tile: int, overlap: int) -> list[int]:
    """Start offsets of tiles of ``tile`` pixels covering ``[0, size)`` with at least
    ``overlap`` pixels shared between neighbours, spread evenly (first 0, last ``size - tile``)."""
    if tile <= 0 or size <= 0:
        raise ValueError(f"tile and size must be positive, got tile {tile}, size {size}")
    if size <= tile:
        return [0]
    if not 0 <= overlap < tile:
        raise ValueError(f"overlap: must be in [0, {tile}), got {overlap}")
    count = math.ceil((size - overlap) / (tile - overlap))
    return [round(k * (size - tile) / (count - 1)) for k in range(count)]


def blend_weights(starts: list[int], tile: int) -> list[np.ndarray]:
    """One axis's blending weights, one ``[tile]`` array per tile start (see the module doc).

    Summed over the tiles at their offsets they give exactly 1 at every pixel, provided no
    pixel lies in more than two tiles (true when neighbours overlap by less than half a tile).
    """
    weights = []
    for k, start in enumerate(starts):
        w = np.ones(tile, np.float64)
        if k > 0:  # rising edge over the overlap with the previous tile
            o = starts[k - 1] + tile - start
            if o > 0:
                w[:o] = np.sin(0.5 * np.pi * (np.arange(o) + 0.5) / o) ** 2
        if k + 1 < len(starts):  # falling edge over the overlap with the next tile
            o = start + tile - starts[k + 1]
            if o > 0:
                w[tile - o:] *= np.cos(0.5 * np.pi * (np.arange(o) + 0.5) / o) ** 2
        weights.append(w)
    return weights


class Tile(NamedTuple):
    """One tile of :func:`tile_layout`: its window ``[top, top + size) x [left, left + size)``
    and its blending weights ``[size, size]`` (float64)."""

    top: int
    left: int
    size: int
    weight: torch.Tensor

    @property
    def window(self) -> tuple[slice, slice]:
        """The (rows, columns) slices of the tile in the image."""
        return slice(self.top, self.top + self.size), slice(self.left, self.left + self.size)


def tile_layout(size: int, tile: int, overlap: int | None = None) -> list[Tile]:
    """The tiles of an ``size x size`` image as :func:`predict_tiled` runs them, in its order (row
    by row): ``tile x tile`` windows overlapping by ``overlap`` pixels (default
    :data:`DEFAULT_OVERLAP_FRACTION` of a tile), with separable weights that add up to 1 at every
    pixel. An image no larger than ``tile`` is one tile of weight 1."""
    if size <= tile:
        return [Tile(0, 0, size, torch.ones(size, size, dtype=torch.float64))]
    overlap = round(DEFAULT_OVERLAP_FRACTION * tile) if overlap is None else overlap
    starts = tile_starts(size, tile, overlap)
    weights = blend_weights(starts, tile)
    return [Tile(top, left, tile, torch.from_numpy(np.outer(wy, wx)))
            for top, wy in zip(starts, weights, strict=True) for left, wx in zip(starts, weights, strict=True)]


class TileBlend:
    """The blend of per-tile outputs ``[B, C, t, t]`` over an ``size x size`` image with the tiles'
    weights (:func:`tile_layout`), accumulated in float64: :meth:`add` each tile's output,
    :meth:`result` the blend (no renormalisation of normals)."""

    def __init__(self, size: int) -> None:
        self.size = size
        self.out: torch.Tensor | None = None
        self.total = torch.zeros(size, size, dtype=torch.float64)

    def add(self, tile: Tile, maps: torch.Tensor) -> None:
        window = tile.window
        if self.out is None:
            self.out = torch.zeros(maps.shape[0], maps.shape[1], self.size, self.size, dtype=torch.float64)
        self.out[..., window[0], window[1]] += maps.double() * tile.weight
        self.total[window] += tile.weight

    def result(self, dtype: torch.dtype) -> torch.Tensor:
        assert self.out is not None, "TileBlend.result: no tile added"
        # The weights are a partition of unity already; dividing removes the rounding residue.
        return (self.out / self.total).to(dtype)


def predict_tiled(predict: TileFunction, image: torch.Tensor, tile: int, overlap: int | None = None,
                  progress: Callable[[int, int], None] | None = None) -> torch.Tensor:
    """Run ``predict`` on overlapping ``tile x tile`` windows of ``image [1, 3, S, S]`` and blend.

    ``predict(image_tile [1, 3, t, t], positions [2, t, t]) -> [1, C, t, t]`` gets the window
    of ``position_grid(S, S)`` under its tile. Returns the blended ``[1, C, S, S]`` (no
    renormalisation: :func:`predict_maps` does that for normals). An image no larger than
    ``tile`` is one call with the full grid. ``progress(done, total)`` is called after each tile.
    """
    if image.dim() != 4 or image.shape[0] != 1 or image.shape[2] != image.shape[3]:
        raise ValueError(f"image: expected a square [1, 3, S, S], got shape {tuple(image.shape)}")
    size = image.shape[-1]
    grid = position_grid(size, size, dtype=image.dtype)
    if size <= tile:
        out = predict(image, grid)
        if progress:
            progress(1, 1)
        return out
    layout = tile_layout(size, tile, overlap)
    blend = TileBlend(size)
    for done, t in enumerate(layout, 1):
        window = t.window
        blend.add(t, predict(image[..., window[0], window[1]], grid[:, window[0], window[1]]))
        if progress:
            progress(done, len(layout))
    return blend.result(image.dtype)


def training_size(model) -> int:
    """The map size the model was trained at (``model.info['size']``, 128 if unrecorded)."""
    return int(getattr(model, "info", {}).get("size", 128))


def _check_crop(image: torch.Tensor) -> torch.Tensor:
    if not isinstance(image, torch.Tensor) or image.dim() != 4 or image.shape[:2] != (1, 3):
        shape = tuple(image.shape) if isinstance(image, torch.Tensor) else type(image).__name__
        raise InputError(f"crop: expected a tensor [1, 3, N, N], got {shape}")
    if image.shape[2] != image.shape[3]:
        raise InputError(f"crop: expected a square crop, got {image.shape[3]}x{image.shape[2]}")
    if not torch.isfinite(image).all():
        raise InputError("crop: contains NaN or infinite values")
    return image.detach().to("cpu", torch.float32)


@torch.no_grad()
def predict_maps(model, image: torch.Tensor, size: int | None = None, *, overlap: int | None = None,
                 progress: Callable[[int, int], None] | None = None) -> torch.Tensor:
    """SVBRDF ``[1, 10, size, size]`` of a rectified linear-radiance crop ``image [1, 3, N, N]``.

    ``size`` None (or at most the training size ``T = model.info['size']``) gives one pass
    at ``T``; a larger ``size`` tiles the crop, resampled to ``size``, with ``T x T`` tiles
    overlapping by ``overlap`` pixels (default ``T / 4``; see the module doc).
    ``progress(tiles_done, tiles_total)`` is called after each network pass.
    """
    image = _check_crop(image)
    t = training_size(model)
    size = t if size is None else int(size)
    if size <= 0:
        raise InputError(f"size: must be positive, got {size}")
    size = max(size, t)
    net = model.net

    def run(tile_image: torch.Tensor, positions: torch.Tensor) -> torch.Tensor:
        return net(tile_image, positions=positions)

    maps = predict_tiled(run, resample_area(image, size), t, overlap, progress)
    normal = maps[:, NORMAL]
    maps[:, NORMAL] = normal / normal.norm(dim=1, keepdim=True).clamp_min(1e-8)
    return maps.contiguous()
