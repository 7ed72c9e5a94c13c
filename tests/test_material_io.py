"""Tests for reconstruct.material_io: the material folder file contract and its round trips."""

from __future__ import annotations

import os

import numpy as np
import OpenImageIO as oiio
import pytest
import torch

from reconstruct.imageio import read_exr, read_image, write_exr, write_png
from reconstruct.material_io import EXR_CHANNELS, LAYOUT_ATTRIBUTE, load_material, save_material
from svbrdf_base.errors import InputError

H, W = 12, 20  # not square: catches transposed maps


def _svbrdf(seed: int = 0, h: int = H, w: int = W) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    normal = torch.randn(3, h, w, generator=g)
    normal[2] = normal[2].abs() + 0.3
    normal = normal / normal.norm(dim=0, keepdim=True)
    diffuse = torch.rand(3, h, w, generator=g)
    roughness = torch.rand(1, h, w, generator=g)
    specular = torch.rand(3, h, w, generator=g)
    sv = torch.cat([normal, diffuse, roughness, specular]).float()
    sv[3:, 0, 0] = 0.0
    sv[3:, 0, 1] = 1.0
    return sv


def _spec(path):
    inp = oiio.ImageInput.open(str(path))
    spec = inp.spec()
    inp.close()
    return spec


def test_save_writes_the_file_contract(tmp_path):
    folder = tmp_path / "mat" / "nested"
    written = save_material(folder, _svbrdf(), bits=16)
    names = ["normal.png", "diffuse.png", "roughness.png", "specular.png", "maps.exr"]
    assert sorted(os.listdir(folder)) == sorted(names)  # no temporary files left
    assert [os.path.basename(p) for p in written] == names
    for name, channels in [("normal.png", 3), ("diffuse.png", 3), ("roughness.png", 1), ("specular.png", 3)]:
        spec = _spec(folder / name)
        assert (spec.width, spec.height, spec.nchannels) == (W, H, channels), name
        assert spec.format == oiio.UINT16, name
    channels, meta = read_exr(folder / "maps.exr")
    assert set(channels) == set(EXR_CHANNELS)
    assert len(EXR_CHANNELS) == 10 and EXR_CHANNELS[6] == "roughness.Y"
    assert "roughness" in meta[LAYOUT_ATTRIBUTE]


def test_png_encodings_are_as_documented(tmp_path):
    sv = _svbrdf(1)
    save_material(tmp_path, sv, bits=16)
    normal = read_image(tmp_path / "normal.png")
    np.testing.assert_allclose(normal, (sv[0:3].permute(1, 2, 0).numpy() * 0.5 + 0.5), atol=1e-4)
    rough = read_image(tmp_path / "roughness.png")
    np.testing.assert_allclose(rough[..., 0], sv[6].numpy(), atol=1e-4)  # linear, no sRGB curve
    diffuse_lin = read_image(tmp_path / "diffuse.png", linearize=True)
    np.testing.assert_allclose(diffuse_lin, sv[3:6].permute(1, 2, 0).numpy(), atol=1e-4)
    diffuse_raw = read_image(tmp_path / "diffuse.png")
    assert np.abs(diffuse_raw - sv[3:6].permute(1, 2, 0).numpy()).max() > 0.05  # stored sRGB-encoded


def test_exr_round_trip_is_bit_exact(tmp_path):
    sv = _svbrdf(2)
    sv[6, 3, 4] = 1e-30  # tiny and odd values survive too
    sv[0, 1, 1] = -0.0
    save_material(tmp_path, sv)
    for source in ("exr", "auto"):
        back = load_material(tmp_path, source=source)
        assert back.dtype == torch.float32 and back.shape == (10, H, W)
        assert torch.equal(back, sv), source
        assert back.numpy().tobytes() == sv.numpy().tobytes()
    channels, _ = read_exr(tmp_path / "maps.exr")
    assert np.array_equal(channels["specular.G"], sv[8].numpy())
    assert np.array_equal(channels["normal.Z"], sv[2].numpy())


def test_png_round_trip_16_bit(tmp_path):
    sv = _svbrdf(3)
    save_material(tmp_path, sv, bits=16)
    back = load_material(tmp_path, source="png")
    assert back.dtype == torch.float32 and back.shape == (10, H, W)
    assert (back[0:3] - sv[0:3]).abs().max() < 1e-3
    assert (back[0:3].norm(dim=0) - 1).abs().max() < 1e-5
    # sRGB decoding amplifies the 1/65535 step by at most ~2.3 near 1
    assert (back[3:6] - sv[3:6]).abs().max() < 2.5 * 0.5 / 65535 + 1e-6
    assert (back[6] - sv[6]).abs().max() <= 0.5 / 65535 + 1e-6
    assert (back[7:10] - sv[7:10]).abs().max() < 2.5 * 0.5 / 65535 + 1e-6
    assert not torch.equal(back, sv)  # it really came from the PNGs


def test_png_round_trip_8_bit(tmp_path):
    sv = _svbrdf(4)
    save_material(tmp_path, sv, bits=8)
    assert _spec(tmp_path / "diffuse.png").format == oiio.UINT8
    back = load_material(tmp_path, source="png")
    assert (back[0:3] - sv[0:3]).abs().max() < 1e-2
    assert (back[3:6] - sv[3:6]).abs().max() < 2.5 * 0.5 / 255
    assert (back[6] - sv[6]).abs().max() <= 0.5 / 255 + 1e-6
    assert (back[3:6] - sv[3:6]).abs().max() > 0.5 / 65535  # coarser than 16-bit


def test_auto_falls_back_to_png(tmp_path):
    sv = _svbrdf(5)
    save_material(tmp_path, sv)
    os.remove(tmp_path / "maps.exr")
    back = load_material(tmp_path)  # auto
    assert (back - sv).abs().max() < 1e-3
    with pytest.raises(InputError, match="maps.exr: no such file"):
        load_material(tmp_path, source="exr")


def test_metadata_is_stored(tmp_path):
    save_material(tmp_path, _svbrdf(), metadata={"source": "photo.jpg", "model": "v1"})
    _, meta = read_exr(tmp_path / "maps.exr")
    assert meta["source"] == "photo.jpg" and meta["model"] == "v1" and LAYOUT_ATTRIBUTE in meta


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_nan_and_inf_rejected_before_writing(tmp_path, bad):
    sv = _svbrdf()
    sv[4, 2, 3] = bad
    folder = tmp_path / "out"
    with pytest.raises(InputError, match="svbrdf: .*NaN or infinite.*diffuse.G"):
        save_material(folder, sv)
    assert not folder.exists()


@pytest.mark.parametrize("shape", [(9, H, W), (1, 10, H, W), (10, 0, W), (10, H)])
def test_wrong_shape_rejected(tmp_path, shape):
    with pytest.raises(ValueError, match="svbrdf"):
        save_material(tmp_path / "out", torch.zeros(shape))
    assert not (tmp_path / "out").exists()


def test_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match="bits"):
        save_material(tmp_path / "a", _svbrdf(), bits=10)
    with pytest.raises(InputError, match="svbrdf"):
        save_material(tmp_path / "a", [[0.0]])
    save_material(tmp_path / "a", _svbrdf())
    with pytest.raises(ValueError, match="source"):
        load_material(tmp_path / "a", source="jpg")


def test_missing_or_non_folder(tmp_path):
    with pytest.raises(InputError, match="nowhere: no such material folder"):
        load_material(tmp_path / "nowhere")
    (tmp_path / "file").write_bytes(b"x")
    with pytest.raises(InputError, match="file: not a folder"):
        load_material(tmp_path / "file")
    with pytest.raises(InputError, match="exists and is not a folder"):
        save_material(tmp_path / "file", _svbrdf())


def test_missing_png_named(tmp_path):
    save_material(tmp_path, _svbrdf())
    os.remove(tmp_path / "specular.png")
    with pytest.raises(InputError, match="specular.png: no such file"):
        load_material(tmp_path, source="png")
    assert load_material(tmp_path).shape == (10, H, W)  # auto still reads the EXR


def test_inconsistent_sizes_named(tmp_path):
    save_material(tmp_path, _svbrdf())
    write_png(tmp_path / "roughness.png", np.zeros((H, W + 1, 1)), bits=16)
    with pytest.raises(InputError, match=r"roughness.png: size 21x12 differs from normal.png \(20x12\)"):
        load_material(tmp_path, source="png")


def test_wrong_channel_counts_named(tmp_path):
    save_material(tmp_path, _svbrdf())
    write_png(tmp_path / "normal.png", np.zeros((H, W, 1)), bits=16)
    with pytest.raises(InputError, match="normal.png: expected 3 channels"):
        load_material(tmp_path, source="png")
    save_material(tmp_path, _svbrdf())
    rgb = np.random.default_rng(0).random((H, W, 3))
    write_png(tmp_path / "roughness.png", rgb, bits=16)
    with pytest.raises(InputError, match="roughness.png: roughness must be a grey image"):
        load_material(tmp_path, source="png")


def test_roughness_as_three_equal_channels_accepted(tmp_path):
    sv = _svbrdf(6)
    save_material(tmp_path, sv)
    grey = read_image(tmp_path / "roughness.png")
    write_png(tmp_path / "roughness.png", np.repeat(grey, 3, axis=2), bits=16)
    assert _spec(tmp_path / "roughness.png").nchannels == 3
    back = load_material(tmp_path, source="png")
    assert (back[6] - sv[6]).abs().max() <= 0.5 / 65535 + 1e-6


def test_exr_missing_channel_or_nan_named(tmp_path):
    sv = _svbrdf()
    save_material(tmp_path, sv)
    channels, meta = read_exr(tmp_path / "maps.exr")
    del channels["roughness.Y"]
    write_exr(tmp_path / "maps.exr", channels, meta)
    with pytest.raises(InputError, match="maps.exr: missing channel.*roughness.Y"):
        load_material(tmp_path)
    channels["roughness.Y"] = sv[6].numpy().copy()
    channels["roughness.Y"][0, 0] = np.nan
    write_exr(tmp_path / "maps.exr", channels, meta)
    with pytest.raises(InputError, match="maps.exr: contains NaN"):
        load_material(tmp_path, source="exr")


def test_truncated_exr_named(tmp_path):
    save_material(tmp_path, _svbrdf(h=64, w=64))
    data = (tmp_path / "maps.exr").read_bytes()
    (tmp_path / "maps.exr").write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match="maps.exr: .*truncated or corrupt"):
        load_material(tmp_path)


def test_double_input_is_saved_as_float32(tmp_path):
    sv = _svbrdf(7).double()
    save_material(tmp_path, sv)
    back = load_material(tmp_path, source="exr")
    assert back.dtype == torch.float32
    assert torch.equal(back, sv.float())
