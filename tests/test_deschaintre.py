"""Reader/writer of the Deschaintre et al. 2018 strip layout."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch

from reconstruct.deschaintre import DeschaintreDataset, load_strip, write_strip
from reconstruct.encoding import decode_svbrdf, encode_svbrdf, linear_to_srgb, srgb_to_linear
from reconstruct.procedural import generate
from svbrdf_base.errors import InputError


def _material(seed: int, size: int) -> tuple[torch.Tensor, torch.Tensor]:
    svbrdf = generate(seed, size)
    photo = torch.from_numpy(np.random.default_rng(seed).random((3, size, size), dtype=np.float32))
    return photo, svbrdf


def _quantise(x: torch.Tensor) -> torch.Tensor:
    return torch.round(x * 255.0) / 255.0


@pytest.mark.parametrize("seed", [0, 4, 11])
def test_round_trip_within_8bit_quantisation(tmp_path, seed):
    photo, svbrdf = _material(seed, 32)
    path = tmp_path / "m.png"
    write_strip(path, photo, svbrdf)
    assert [p.name for p in tmp_path.iterdir()] == ["m.png"]  # no temporary left behind
    raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    assert raw.shape == (32, 160, 3) and raw.dtype == np.uint8
    photo2, svbrdf2 = load_strip(path)
    assert photo2.shape == (3, 32, 32) and svbrdf2.shape == (10, 32, 32)
    assert photo2.dtype == torch.float32 and svbrdf2.dtype == torch.float32
    # Exactly what 8-bit quantisation of the encoding gives ...
    expected = decode_svbrdf(_quantise(encode_svbrdf(svbrdf)))
    assert torch.allclose(svbrdf2, expected, atol=1e-6)
    assert torch.allclose(photo2, srgb_to_linear(_quantise(linear_to_srgb(photo))), atol=1e-6)
    # ... hence within half a code of the original in the encoded domain (normals renormalised).
    diff = (encode_svbrdf(svbrdf2) - encode_svbrdf(svbrdf)).abs()
    assert diff[3:10].max() <= 0.5 / 255 + 1e-6
    assert diff[0:3].max() <= 1.5 / 255
    assert (linear_to_srgb(photo2) - linear_to_srgb(photo)).abs().max() <= 0.5 / 255 + 1e-6
    assert torch.allclose(svbrdf2[0:3].norm(dim=0), torch.ones(32, 32), atol=1e-5)


def test_channel_order_and_tile_order(tmp_path):
    size = 8
    photo = torch.zeros(3, size, size)
    photo[2] = 1.0  # blue photo
    svbrdf = torch.zeros(10, size, size)
    svbrdf[2] = 1.0  # flat normal
    svbrdf[3] = 1.0  # red diffuse
    svbrdf[6] = 0.25  # roughness
    svbrdf[8] = 1.0  # green specular
    path = tmp_path / "order.png"
    write_strip(path, photo, svbrdf)
    raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)  # BGR on disk
    assert raw[0, 0].tolist() == [255, 0, 0]  # photo: blue
    assert raw[0, size].tolist() == [255, 128, 128]  # normal (0, 0, 1) -> (128, 128, 255) RGB
    assert raw[0, 2 * size].tolist() == [0, 0, 255]  # diffuse: red
    assert raw[0, 3 * size].tolist() == [64, 64, 64]  # roughness 0.25 grey, linear
    assert raw[0, 4 * size].tolist() == [0, 255, 0]  # specular: green
    photo2, svbrdf2 = load_strip(path)
    assert photo2[:, 0, 0].tolist() == [0.0, 0.0, 1.0]
    assert torch.allclose(svbrdf2[:, 0, 0], torch.tensor(
        [0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 64 / 255, 0.0, 1.0, 0.0]), atol=1e-2)
    assert svbrdf2[6, 0, 0].item() == pytest.approx(64 / 255, abs=1e-6)


def test_sixteen_bit_and_grey_roughness_mean(tmp_path):
    size = 4
    strip = np.zeros((size, 5 * size, 3), np.uint16)
    strip[:, size:2 * size] = (32768, 32768, 65535)  # normal ~ +z (RGB order)
    strip[:, 3 * size:4 * size] = (65535, 0, 32768)  # roughness tile: channels averaged
    strip[:, 4 * size:] = 65535
    path = tmp_path / "deep.png"
    assert cv2.imwrite(str(path), cv2.cvtColor(strip, cv2.COLOR_RGB2BGR))
    photo, svbrdf = load_strip(path)
    assert photo.abs().max() == 0.0
    assert svbrdf[6].mean().item() == pytest.approx((65535 + 32768) / 3 / 65535, abs=1e-6)
    assert torch.allclose(svbrdf[7:10], torch.ones(3, size, size))
    assert svbrdf[2].min() > 0.9999


@pytest.mark.parametrize("shape", [(32, 150, 3), (32, 32, 3), (40, 160, 3)])
def test_wrong_size_raises_input_error(tmp_path, shape):
    path = tmp_path / "bad_size.png"
    cv2.imwrite(str(path), np.zeros(shape, np.uint8))
    with pytest.raises(InputError, match="bad_size.png") as err:
        load_strip(path)
    msg = str(err.value)
    assert "\n" not in msg and f"{shape[1]} x {shape[0]}" in msg
    assert isinstance(err.value, ValueError)


def test_unreadable_files_raise_input_error(tmp_path):
    junk = tmp_path / "junk.png"
    junk.write_text("not a png")
    with pytest.raises(InputError, match="junk.png"):
        load_strip(junk)
    with pytest.raises(InputError, match="missing.png"):
        load_strip(tmp_path / "missing.png")


def _folder(tmp_path, size, count=2):
    for k in range(count):
        write_strip(tmp_path / f"{k:03d}.png", *_material(k, size))
    return tmp_path


def _find_window(full: torch.Tensor, crop: torch.Tensor) -> list[tuple[int, int]]:
    """All offsets (top, left) where ``crop`` equals a window of ``full``."""
    f, c = full.numpy(), crop.numpy()
    n = f.shape[-1] - c.shape[-1] + 1
    first = np.all(f[:, :n, :n] == c[:, :1, :1], axis=0)  # candidates by the top-left pixel
    size = c.shape[-1]
    return [(int(t), int(l)) for t, l in np.argwhere(first)
            if np.array_equal(f[:, t:t + size, l:l + size], c)]


def test_dataset_train_crops_are_deterministic_windows(tmp_path):
    folder = _folder(tmp_path, 288)
    ds = DeschaintreDataset(folder, crop=256, train=True, seed=5)
    assert len(ds) == 2
    photo, svbrdf = ds[1]
    assert photo.shape == (3, 256, 256) and svbrdf.shape == (10, 256, 256)
    again = DeschaintreDataset(folder, crop=256, train=True, seed=5)[1]
    assert torch.equal(photo, again[0]) and torch.equal(svbrdf, again[1])
    full_photo, full_svbrdf = load_strip(folder / "001.png")
    windows = _find_window(full_photo, photo)
    assert len(windows) == 1
    t, l = windows[0]
    assert torch.equal(full_svbrdf[:, t:t + 256, l:l + 256], svbrdf)  # maps cropped with the photo


def test_dataset_crop_positions_vary_with_seed_and_index(tmp_path):
    folder = _folder(tmp_path, 24, count=3)
    fulls = [load_strip(folder / f"{k:03d}.png")[0] for k in range(3)]
    windows = set()
    for seed in range(4):
        ds = DeschaintreDataset(folder, crop=8, train=True, seed=seed)
        for k in range(3):
            found = _find_window(fulls[k], ds[k][0])
            assert len(found) == 1
            windows.add(found[0])
    assert len(windows) > 4  # 12 draws from 17 x 17 positions


def test_dataset_eval_centre_crop_and_test_size(tmp_path):
    folder = tmp_path / "train"
    folder.mkdir()
    _folder(folder, 288, count=1)
    photo, svbrdf = DeschaintreDataset(folder, crop=256, train=False)[0]
    full_photo, full_svbrdf = load_strip(folder / "000.png")
    assert torch.equal(photo, full_photo[:, 16:272, 16:272])
    assert torch.equal(svbrdf, full_svbrdf[:, 16:272, 16:272])
    test_folder = tmp_path / "test"
    test_folder.mkdir()
    _folder(test_folder, 256, count=1)
    for train in (True, False):
        photo, svbrdf = DeschaintreDataset(test_folder, crop=256, train=train)[0]
        full_photo, full_svbrdf = load_strip(test_folder / "000.png")
        assert torch.equal(photo, full_photo) and torch.equal(svbrdf, full_svbrdf)


def test_dataset_errors(tmp_path):
    with pytest.raises(InputError):
        DeschaintreDataset(tmp_path)  # no strips
    with pytest.raises(InputError):
        DeschaintreDataset(tmp_path / "nope")
    _folder(tmp_path, 64, count=1)
    with pytest.raises(InputError, match="000.png"):
        DeschaintreDataset(tmp_path, crop=256)[0]
