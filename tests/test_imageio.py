"""Tests for reconstruct.imageio: PNG/EXR round trips, linearisation, orientation, bad files, atomicity."""

from __future__ import annotations

import os

import cv2
import numpy as np
import OpenImageIO as oiio
import pytest
import torch

from reconstruct import imageio
from reconstruct.encoding import linear_to_srgb, srgb_to_linear
from reconstruct.imageio import atomic_write, read_exr, read_image, write_exr, write_png
from svbrdf_base.errors import InputError


def _rng(seed: int = 0) -> np.random.Generator:
    return np.random.default_rng(seed)


def _write_oiio(path, pixels: np.ndarray, fmt, orientation: int | None = None, quality: int | None = None):
    h, w, c = pixels.shape
    spec = oiio.ImageSpec(w, h, c, fmt)
    if orientation is not None:
        spec.attribute("Orientation", orientation)
    if quality is not None:
        spec.attribute("Compression", f"jpeg:{quality}")
    out = oiio.ImageOutput.create(str(path))
    assert out is not None, oiio.geterror()
    assert out.open(str(path), spec), out.geterror()
    assert out.write_image(np.ascontiguousarray(pixels)), out.geterror()
    out.close()


def _listdir(folder) -> list[str]:
    return sorted(os.listdir(folder))


# --------------------------------------------------------------------------- PNG round trips


@pytest.mark.parametrize("bits", [8, 16])
@pytest.mark.parametrize("channels", [1, 3, 4])
def test_png_round_trip_within_quantisation(tmp_path, bits, channels):
    img = _rng(bits + channels).random((13, 17, channels), dtype=np.float32)
    img[0, 0] = 0.0
    img[0, 1] = 1.0
    path = tmp_path / "x.png"
    write_png(path, img, bits=bits)
    back = read_image(path)
    assert back.dtype == np.float32 and back.shape == img.shape
    quantum = 1.0 / ((1 << bits) - 1)
    err = np.abs(back - img).max()
    assert err <= 0.5 * quantum + 1e-6
    assert back[0, 0].max() == 0.0 and back[0, 1].min() == 1.0
    # the file really has the requested depth
    inp = oiio.ImageInput.open(str(path))
    assert inp.spec().format == (oiio.UINT8 if bits == 8 else oiio.UINT16)
    inp.close()
    assert _listdir(tmp_path) == ["x.png"]


def test_png_16_bit_is_finer_than_8_bit(tmp_path):
    img = np.linspace(0.0, 1.0, 1000, dtype=np.float32).reshape(10, 100, 1)
    write_png(tmp_path / "a.png", img, bits=16)
    err16 = np.abs(read_image(tmp_path / "a.png") - img).max()
    assert err16 < 0.5 / 255 / 10


def test_png_rgb_order_seen_by_another_reader(tmp_path):
    img = np.zeros((4, 5, 3), np.float32)
    img[..., 0] = 1.0  # pure red
    img[..., 2] = 0.25
    write_png(tmp_path / "red.png", img, bits=8)
    bgr = cv2.imread(str(tmp_path / "red.png"), cv2.IMREAD_UNCHANGED)
    assert bgr.shape == (4, 5, 3)
    assert (bgr[..., 2] == 255).all() and (bgr[..., 1] == 0).all() and (bgr[..., 0] == 64).all()


def test_png_rgba_alpha_not_premultiplied(tmp_path):
    img = np.zeros((3, 3, 4), np.float32)
    img[..., 0] = 0.8
    img[..., 3] = 0.25
    write_png(tmp_path / "a.png", img, bits=8)
    bgra = cv2.imread(str(tmp_path / "a.png"), cv2.IMREAD_UNCHANGED)
    assert bgra[0, 0, 2] == round(0.8 * 255) and bgra[0, 0, 3] == round(0.25 * 255)
    back = read_image(tmp_path / "a.png")
    assert abs(back[0, 0, 0] - 0.8) < 0.5 / 255 + 1e-6


def test_write_png_rejects_nan_and_bad_arguments(tmp_path):
    img = np.zeros((4, 4, 3), np.float32)
    img[1, 2, 0] = np.nan
    with pytest.raises(InputError, match="image"):
        write_png(tmp_path / "n.png", img)
    with pytest.raises(ValueError, match="bits"):
        write_png(tmp_path / "b.png", np.zeros((4, 4, 3)), bits=12)
    with pytest.raises(ValueError, match="image"):
        write_png(tmp_path / "s.png", np.zeros((4, 4, 5)))
    assert _listdir(tmp_path) == []


def test_read_16_bit_png_written_by_cv2(tmp_path):
    codes = _rng(3).integers(0, 65536, size=(6, 7, 3), dtype=np.uint16)
    cv2.imwrite(str(tmp_path / "c.png"), codes[..., ::-1].copy())  # cv2 wants BGR
    back = read_image(tmp_path / "c.png")
    np.testing.assert_allclose(back, codes.astype(np.float64) / 65535.0, atol=1e-7, rtol=0)


# --------------------------------------------------------------------------- EXR


def test_exr_named_channels_and_metadata_round_trip_bit_exact(tmp_path):
    rng = _rng(1)
    base = rng.standard_normal((9, 11, 3)).astype(np.float32) * 1e3
    channels = {
        "normal.X": base[..., 0],  # non-contiguous view
        "zeta": rng.random((9, 11), dtype=np.float32),
        "alpha.Y": np.full((9, 11), np.float32(1e-38)),
        "B": np.array(base[..., 2].T.copy().T),  # Fortran-ordered
    }
    channels["zeta"][0, 0] = np.float32(np.pi)
    meta = {"comment": "hello, material", "reconstruct:version": "1.2.3", "unicode": "héllo"}
    path = tmp_path / "m.exr"
    write_exr(path, channels, meta)
    back, back_meta = read_exr(path)
    assert set(back) == set(channels)
    for key, value in channels.items():
        assert back[key].dtype == np.float32
        assert np.array_equal(back[key], value), key
        assert back[key].tobytes() == np.ascontiguousarray(value).tobytes()
    for key, value in meta.items():
        assert back_meta[key] == value
    assert "compression" not in back_meta and "channels" not in back_meta
    assert _listdir(tmp_path) == ["m.exr"]


def test_exr_write_argument_checks(tmp_path):
    a = np.zeros((4, 4), np.float32)
    with pytest.raises(ValueError, match="reserved"):
        write_exr(tmp_path / "a.exr", {"a": a}, {"compression": "none"})
    with pytest.raises(ValueError, match="string"):
        write_exr(tmp_path / "a.exr", {"a": a}, {"k": 3})
    with pytest.raises(ValueError, match="differs"):
        write_exr(tmp_path / "a.exr", {"a": a, "b": np.zeros((4, 5), np.float32)})
    with pytest.raises(ValueError, match="H, W"):
        write_exr(tmp_path / "a.exr", {"a": np.zeros((4, 4, 3), np.float32)})
    assert _listdir(tmp_path) == []


def test_read_image_reads_multichannel_exr(tmp_path):
    a = _rng(2).random((5, 6), dtype=np.float32)
    write_exr(tmp_path / "r.exr", {"R": a, "G": a * 2, "B": a * 3})
    img = read_image(tmp_path / "r.exr")
    assert img.shape == (5, 6, 3)
    assert np.array_equal(img[..., 0], a) and np.array_equal(img[..., 2], a * 3)


# --------------------------------------------------------------------------- linearize


def test_linearize_decodes_srgb_png_and_leaves_exr_untouched(tmp_path):
    lin = np.linspace(0.0, 1.0, 64, dtype=np.float32).reshape(8, 8, 1).repeat(3, axis=2)
    enc = linear_to_srgb(torch.from_numpy(lin)).numpy()
    write_png(tmp_path / "s.png", enc, bits=16)
    raw = read_image(tmp_path / "s.png")
    decoded = read_image(tmp_path / "s.png", linearize=True)
    np.testing.assert_allclose(decoded, lin, atol=3e-5, rtol=0)
    np.testing.assert_allclose(decoded, srgb_to_linear(torch.from_numpy(raw)).numpy(), atol=1e-6, rtol=0)
    assert np.abs(raw - lin).max() > 0.1  # the raw values really are encoded

    write_exr(tmp_path / "s.exr", {"R": enc[..., 0], "G": enc[..., 1], "B": enc[..., 2]})
    exr = read_image(tmp_path / "s.exr", linearize=True)
    assert np.array_equal(exr, enc)


def test_linearize_leaves_alpha_alone(tmp_path):
    img = np.full((2, 2, 4), 0.5, np.float32)
    write_png(tmp_path / "a.png", img, bits=16)
    back = read_image(tmp_path / "a.png", linearize=True)
    assert abs(back[0, 0, 0] - 0.214) < 1e-3  # sRGB 0.5 -> linear 0.214
    assert abs(back[0, 0, 3] - 0.5) < 1e-4


# --------------------------------------------------------------------------- EXIF orientation


def _quadrant_image(h: int = 32, w: int = 64) -> np.ndarray:
    """Four flat quadrants of distinct colours, so JPEG keeps them clean."""
    img = np.zeros((h, w, 3), np.uint8)
    img[: h // 2, : w // 2] = (250, 10, 10)
    img[: h // 2, w // 2 :] = (10, 250, 10)
    img[h // 2 :, : w // 2] = (10, 10, 250)
    img[h // 2 :, w // 2 :] = (250, 250, 250)
    return img


@pytest.mark.parametrize(("orientation", "k"), [(6, -1), (3, 2), (8, 1)])
def test_exif_orientation_is_applied(tmp_path, orientation, k):
    img = _quadrant_image()
    path = tmp_path / "rot.jpg"
    _write_oiio(path, img, oiio.UINT8, orientation=orientation, quality=98)
    inp = oiio.ImageInput.open(str(path))
    assert inp.spec().get_int_attribute("Orientation") == orientation  # the tag really is in the file
    inp.close()
    back = read_image(path)
    expected = np.rot90(img.astype(np.float32) / 255.0, k)
    assert back.shape == expected.shape
    assert np.abs(back - expected).mean() < 0.03
    if k != 2:
        wrong = np.rot90(img.astype(np.float32) / 255.0, -k)
        assert np.abs(back - wrong).mean() > 0.2


def test_no_orientation_tag_leaves_image(tmp_path):
    img = _quadrant_image()
    _write_oiio(tmp_path / "plain.jpg", img, oiio.UINT8, quality=98)
    back = read_image(tmp_path / "plain.jpg")
    assert back.shape == (32, 64, 3)
    assert np.abs(back - img / 255.0).mean() < 0.03


# --------------------------------------------------------------------------- bad files


def _noise_image(h: int = 96, w: int = 96) -> np.ndarray:
    return _rng(7).integers(0, 256, size=(h, w, 3), dtype=np.uint8)


@pytest.mark.parametrize("ext", ["png", "jpg", "tif", "exr"])
def test_truncated_image_raises_input_error_naming_file(tmp_path, capfd, ext):
    path = tmp_path / f"photo.{ext}"
    img = _noise_image()
    if ext == "exr":
        write_exr(path, {c: img[..., i].astype(np.float32) for i, c in enumerate("RGB")})
    else:
        _write_oiio(path, img, oiio.UINT8)
    assert read_image(path).shape == (96, 96, 3)  # intact file reads fine
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError) as info:
        read_image(path)
    msg = str(info.value)
    assert msg.startswith(str(path) + ":")
    assert "truncated or corrupt" in msg or "not a readable" in msg
    assert "\n" not in msg
    out, err = capfd.readouterr()
    assert out == "" and err == ""  # the libraries' own diagnostics are folded into the one line


def test_truncated_exr_read_exr_raises_input_error(tmp_path, capfd):
    path = tmp_path / "maps.exr"
    write_exr(path, {"a": _rng(4).random((64, 64), dtype=np.float32)})
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    capfd.readouterr()
    with pytest.raises(InputError, match="maps.exr: .*truncated or corrupt") as info:
        read_exr(path)
    assert "\n" not in str(info.value)
    out, err = capfd.readouterr()
    assert out == "" and err == ""
    print("still printing")  # the descriptors were restored
    assert capfd.readouterr().out == "still printing\n"


@pytest.mark.parametrize("reader", [read_image, read_exr])
def test_missing_directory_empty_and_garbage_raise_input_error(tmp_path, reader):
    missing = tmp_path / "missing.png"
    with pytest.raises(InputError, match="missing.png: no such file"):
        reader(missing)
    with pytest.raises(InputError, match="is a directory"):
        reader(tmp_path)
    empty = tmp_path / "empty.exr"
    empty.write_bytes(b"")
    with pytest.raises(InputError, match="empty.exr: empty file"):
        reader(empty)
    garbage = tmp_path / "garbage.png"
    garbage.write_bytes(_rng(5).integers(0, 256, 500, dtype=np.uint8).tobytes())
    with pytest.raises(InputError, match="garbage.png: ") as info:
        reader(garbage)
    assert "\n" not in str(info.value)


def test_png_is_not_an_exr(tmp_path):
    write_png(tmp_path / "x.png", np.zeros((3, 3, 3)))
    with pytest.raises(InputError, match="x.png: not a readable EXR"):
        read_exr(tmp_path / "x.png")


# --------------------------------------------------------------------------- atomic writes


def test_atomic_write_success_renames_and_leaves_no_temp(tmp_path):
    target = tmp_path / "table.bin"
    with atomic_write(target) as tmp:
        assert os.path.dirname(tmp) == str(tmp_path)
        assert tmp.endswith(".bin") and ".tmp-" in tmp
        assert not target.exists()
        with open(tmp, "wb") as f:
            f.write(b"complete")
    assert target.read_bytes() == b"complete"
    assert _listdir(tmp_path) == ["table.bin"]


def test_atomic_write_failure_leaves_nothing(tmp_path):
    target = tmp_path / "table.bin"
    with pytest.raises(RuntimeError, match="midway"):
        with atomic_write(target) as tmp:
            with open(tmp, "wb") as f:
                f.write(b"half")
            raise RuntimeError("midway")
    assert _listdir(tmp_path) == []


def test_atomic_write_failure_keeps_previous_file(tmp_path):
    target = tmp_path / "table.bin"
    target.write_bytes(b"old")
    with pytest.raises(KeyboardInterrupt):
        with atomic_write(target) as tmp:
            with open(tmp, "wb") as f:
                f.write(b"new but hal")
            raise KeyboardInterrupt
    assert target.read_bytes() == b"old"
    assert _listdir(tmp_path) == ["table.bin"]


def test_atomic_write_without_file_raises(tmp_path):
    with pytest.raises(FileNotFoundError):
        with atomic_write(tmp_path / "never.bin"):
            pass
    assert _listdir(tmp_path) == []


class _OiioProxy:
    """oiio, except that ImageOutput.create gives a writer that dies halfway through the pixels."""

    def __init__(self):
        self.ImageOutput = self
        self.temp_paths = []

    def __getattr__(self, name):
        return getattr(oiio, name)

    def create(self, path):
        proxy = self

        class Dying:
            def open(self, p, spec):
                proxy.temp_paths.append(p)
                self.path = p
                return True

            def write_image(self, pixels):
                with open(self.path, "wb") as f:
                    f.write(b"\x89PNG\r\n\x1a\n partial")
                raise RuntimeError("disk full midway")

            def close(self):
                return True

            def geterror(self):
                return ""

        return Dying()


def test_write_png_failure_midway_leaves_no_file(tmp_path, monkeypatch):
    proxy = _OiioProxy()
    monkeypatch.setattr(imageio, "oiio", proxy)
    with pytest.raises(RuntimeError, match="midway"):
        write_png(tmp_path / "normal.png", np.zeros((4, 4, 3)))
    assert len(proxy.temp_paths) == 1 and proxy.temp_paths[0] != str(tmp_path / "normal.png")
    assert _listdir(tmp_path) == []


def test_write_exr_failure_midway_leaves_no_file(tmp_path, monkeypatch):
    import OpenEXR

    seen = []

    class DyingFile:
        def __init__(self, header, channels):
            pass

        def __enter__(self):
            return self

        def __exit__(self, *args):
            return False

        def write(self, path):
            seen.append(path)
            with open(path, "wb") as f:
                f.write(b"v/1\x01 partial")
            raise OSError("killed midway")

    class ExrProxy:
        File = DyingFile

        def __getattr__(self, name):
            return getattr(OpenEXR, name)

    monkeypatch.setattr(imageio, "OpenEXR", ExrProxy())
    (tmp_path / "maps.exr").write_bytes(b"previous")
    with pytest.raises(OSError, match="midway"):
        write_exr(tmp_path / "maps.exr", {"a": np.zeros((2, 2), np.float32)})
    assert len(seen) == 1 and seen[0].endswith(".exr") and ".tmp-" in seen[0]
    assert _listdir(tmp_path) == ["maps.exr"]
    assert (tmp_path / "maps.exr").read_bytes() == b"previous"
