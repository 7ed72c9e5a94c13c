"""Random crops of whole renders for training (issue 15 item 6; ``crop`` in the training config).

A training step renders its materials whole, at ``size``, under the pattern (the capture a user
makes), then trains the network on one ``crop x crop`` window of each: the network's cost falls by
``(size / crop)^2`` while every pixel keeps the light it gets at its place in the whole sample.
Each crop is given the positions of its pixels in the whole render (the slice of
``position_grid(size, size)``), as a tile is at inference, so the network still knows where each
pixel lies relative to the screen. The windows are a pure function of ``(seed, step, rank)``, so a
resumed run draws the same ones. At test the network runs on the whole sample with its channel
attention pooled over crop-sized boxes (``SVBRDFNet(attention_window=crop)``, TLC).
"""

from __future__ import annotations

import numpy as np
import torch

from .network import position_grid

CROP_STREAM = 13  # the windows' own random stream, apart from the noise's and the critic's


def crop_windows(seed: int, step: int, rank: int, count: int, size: int, crop: int) -> np.ndarray:
    """``[count, 2]`` int: the top-left (row, column) of each sample's window, uniform over the
    ``(size - crop + 1)^2`` placements."""
    if not 0 < crop <= size:
        raise ValueError(f"crop {crop} must be in (0, size {size}]")
    rng = np.random.default_rng((seed, step, rank, CROP_STREAM))
    return rng.integers(0, size - crop + 1, size=(count, 2))


def take_crops(x: torch.Tensor, windows: np.ndarray, crop: int) -> torch.Tensor:
    """``x [B, C, H, W]`` -> ``[B, C, crop, crop]``: sample ``b``'s window at ``windows[b]``."""
    if len(windows) != len(x):
        raise ValueError(f"{len(windows)} windows for a batch of {len(x)}")
    return torch.stack([x[b, :, r:r + crop, c:c + crop] for b, (r, c) in enumerate(windows.tolist())])


def crop_positions(windows: np.ndarray, size: int, crop: int) -> torch.Tensor:
    """``[B, 2, crop, crop]``: the whole render's position channels over each window."""
    grid = position_grid(size, size)[None].expand(len(windows), -1, -1, -1)
    return take_crops(grid, windows, crop)
