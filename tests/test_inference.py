"""Tests of reconstruct.inference: area resampling, tiling, blending and position channels."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from ltcrender import CaptureSetup
from reconstruct.encoding import DIFFUSE, NORMAL, ROUGHNESS, SPECULAR
from reconstruct.inference import (
    blend_weights,
    predict_maps,
    predict_tiled,
    resample_area,
    tile_starts,
)
from reconstruct.model import ReconstructionModel
from reconstruct.network import SVBRDFNet, position_grid
from svbrdf_base.errors import InputError

SMALL = {"width": 8, "enc_blocks": [1, 1], "middle_blocks": 1, "dec_blocks": [1, 1]}


def tiny_model(size: int = 32, seed: int = 0) -> ReconstructionModel:
    torch.manual_seed(seed)
    net = SVBRDFNet(**SMALL)
    # Random non-zero block scales, so every block (and the channel attention) matters.
    with torch.no_grad():
        for name, p in net.named_parameters():
            if name.endswith(("beta", "gamma")):
                p.normal_(0.0, 0.5)
    return ReconstructionModel(net, torch.full((3, 8, 8), 0.5), CaptureSetup(), {"size": size})


def crop(n: int, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return torch.rand(1, 3, n, n, generator=g) * 0.3


# ----------------------------------------------------------------------------- resampling
def test_area_resampling_does_not_alias_a_pixel_checkerboard():
    n = 1000
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    board = torch.from_numpy(((i + j) % 2).astype(np.float32)).expand(1, 3, n, n).contiguous()
    out = resample_area(board, 128)
    assert out.shape == (1, 3, 128, 128)
    # Every output pixel averages ~7.8 x 7.8 input pixels: close to the mean, 0.5.
    assert float((out - 0.5).abs().max()) < 0.02
    # Nearest-neighbour sampling would have given 0s and 1s.
    nearest = torch.nn.functional.interpolate(board, size=128, mode="nearest")
    assert float((nearest - 0.5).abs().min()) == 0.5


def test_area_resampling_keeps_the_mean_and_the_orientation():
    img = torch.zeros(1, 3, 300, 300)
    img[..., :100, :50] = 1.0  # a block at the +y, -x corner (row 0, column 0)
    out = resample_area(img, 60)
    assert math.isclose(float(out.mean()), float(img.mean()), rel_tol=1e-5)
    assert float(out[..., :19, :9].min()) > 0.99 and float(out[..., 21:, :].max()) < 1e-6


# ----------------------------------------------------------------------------- tiles and weights
@pytest.mark.parametrize("size,tile,overlap", [(128, 128, 32), (256, 128, 32), (300, 128, 32), (513, 64, 16)])
def test_tiles_cover_the_image_and_weights_sum_to_one(size, tile, overlap):
    starts = tile_starts(size, tile, overlap)
    assert starts[0] == 0 and starts[-1] == max(size - tile, 0)
    for a, b in zip(starts, starts[1:], strict=False):
        assert a + tile - b >= overlap  # at least the requested overlap
    total = np.zeros(max(size, tile))
    for s, w in zip(starts, blend_weights(starts, tile), strict=False):
        assert (w > 0).all() and (w <= 1).all()
        total[s:s + tile] += w
    np.testing.assert_allclose(total[:size], 1.0, atol=1e-12)


def test_blended_tiles_have_no_seam():
    """Tiles that disagree by a constant per tile blend into a smooth ramp: no jump at tile edges."""
    size, tile, overlap = 256, 64, 16
    starts = tile_starts(size, tile, overlap)
    calls = []

    def per_tile_constant(image, positions):
        calls.append(positions)
        value = float(len(calls) % 3)  # tiles disagree by up to 2
        return torch.full((1, 1, tile, tile), value)

    out = predict_tiled(per_tile_constant, torch.zeros(1, 3, size, size), tile, overlap)[0, 0].double()
    assert len(calls) == len(starts) ** 2
    min_overlap = min(a + tile - b for a, b in zip(starts, starts[1:], strict=False))
    # Steepest step of sin^2 over an overlap of o pixels: pi / (2 o) times the disagreement.
    bound = math.pi / (2 * min_overlap) * 2.0 + 1e-9
    assert float(out.diff(dim=0).abs().max()) <= bound
    assert float(out.diff(dim=1).abs().max()) <= bound
    # A hard stitch (each pixel from the last tile covering it) jumps by the full disagreement.
    hard = torch.zeros(size, size)
    for k, (top, left) in enumerate((t, s) for t in starts for s in starts):
        hard[top:top + tile, left:left + tile] = float((k + 1) % 3)
    hard_jump = float(hard.diff(dim=1).abs().max())
    assert hard_jump == 2.0 and bound < 0.1 * hard_jump


def test_each_tile_gets_its_positions_in_the_whole_sample():
    size, tile = 200, 64

    def echo_positions(image, positions):
        assert image.shape[-2:] == positions.shape[-2:] == (tile, tile)
        return positions[None]

    out = predict_tiled(echo_positions, torch.zeros(1, 3, size, size), tile)
    torch.testing.assert_close(out[0], position_grid(size, size), atol=1e-6, rtol=0)


# ----------------------------------------------------------------------------- predict_maps
def test_default_is_one_pass_at_the_training_size_from_a_large_crop():
    model = tiny_model(size=32)
    image = crop(100)
    maps = predict_maps(model, image)
    assert maps.shape == (1, 10, 32, 32)
    expected = model.predict(resample_area(image, 32))
    torch.testing.assert_close(maps, expected, atol=1e-6, rtol=1e-5)


def test_tiling_an_image_of_the_training_size_is_a_single_pass():
    model = tiny_model(size=32)
    image = crop(32)
    torch.testing.assert_close(predict_maps(model, image, size=32), model.predict(image), atol=1e-6, rtol=1e-5)
    # A size below the training size is raised to it.
    torch.testing.assert_close(predict_maps(model, image, size=16), model.predict(image), atol=1e-6, rtol=1e-5)


def test_tiled_prediction_is_a_valid_svbrdf_and_uses_whole_sample_positions():
    model = tiny_model(size=32)
    image = crop(96, seed=1)
    calls = []
    maps = predict_maps(model, image, size=96, progress=lambda done, total: calls.append((done, total)))
    assert calls == [(k, 16) for k in range(1, 17)]  # 4 x 4 tiles of 32 with >= 8 overlap
    assert maps.shape == (1, 10, 96, 96)
    assert torch.isfinite(maps).all()
    torch.testing.assert_close(maps[:, NORMAL].norm(dim=1), torch.ones(1, 96, 96), atol=1e-5, rtol=0)
    for sl in (DIFFUSE, ROUGHNESS, SPECULAR):
        assert float(maps[:, sl].min()) >= 0 and float(maps[:, sl].max()) <= 1
    # Where a pixel lies in one tile only, the result is that tile's network output with the
    # tile's window of the whole-sample grid (not a fresh 0..1 grid).
    grid = position_grid(96, 96)
    with torch.no_grad():
        first = model.net(image[..., :32, :32], positions=grid[:, :32, :32])
    torch.testing.assert_close(maps[..., :20, :20], first[..., :20, :20], atol=1e-5, rtol=1e-4)
    with torch.no_grad():
        fresh = model.net(image[..., :32, :32])
    assert float((fresh - first).abs().max()) > 1e-3  # the positions do matter to this network


def test_bad_crops_are_refused():
    model = tiny_model()
    with pytest.raises(InputError, match="square"):
        predict_maps(model, torch.zeros(1, 3, 40, 30))
    with pytest.raises(InputError, match="NaN"):
        predict_maps(model, torch.full((1, 3, 32, 32), float("nan")))
    with pytest.raises(InputError, match=r"\[1, 3, N, N\]"):
        predict_maps(model, torch.zeros(3, 32, 32))


def test_network_positions_argument_defaults_to_the_grid():
    model = tiny_model()
    image = crop(24)
    torch.testing.assert_close(model.net(image, positions=position_grid(24, 24)), model.net(image))
    with pytest.raises(ValueError, match="positions"):
        model.net(image, positions=position_grid(20, 24))
