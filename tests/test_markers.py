"""The printable ArUco frame: exact rasterisation, PNG/PDF round trips, detection, one-line errors."""

import os
import re
import subprocess
import sys
import zlib

import numpy as np
import OpenImageIO as oiio
import pytest

from reconstruct.imageio import read_image
from reconstruct.markers import (
    FrameLayout,
    detect_frame,
    detect_markers,
    frame_albedo,
    frame_coverage,
    frame_pdf,
    frame_print_image,
    largest_sample_mm,
    write_frame,
)
from svbrdf_base.errors import InputError

CORNERS = np.array([[-0.5, 0.5], [0.5, 0.5], [0.5, -0.5], [-0.5, -0.5]])


def _apply(h: np.ndarray, xy: np.ndarray) -> np.ndarray:
    p = np.concatenate([xy, np.ones((len(xy), 1))], 1) @ h.T
    return p[:, :2] / p[:, 2:]


def test_layout_markers_lie_on_the_paper_around_the_opening_without_overlap():
    layout = FrameLayout()
    corners = layout.marker_corners()
    assert sorted(corners) == list(layout.ids) and len(layout.ids) == 12
    boxes = []
    for c in corners.values():
        lo, hi = c.min(0), c.max(0)
        assert np.all(hi <= layout.outer_half - layout.border + 1e-12)
        assert np.all(lo >= -layout.outer_half + layout.border - 1e-12)
        # Outside the opening (with the gap) on at least one axis.
        assert np.any(lo >= 0.5 + layout.gap - 1e-12) or np.any(hi <= -0.5 - layout.gap + 1e-12)
        # OpenCV's corner order: top-left (-x, +y), then clockwise in the image.
        np.testing.assert_allclose(c[0], [lo[0], hi[1]])
        np.testing.assert_allclose(c[2], [hi[0], lo[1]])
        boxes.append((lo, hi))
    for i, (lo_a, hi_a) in enumerate(boxes):
        for lo_b, hi_b in boxes[i + 1:]:
            assert np.any(lo_a >= hi_b) or np.any(lo_b >= hi_a)
    with pytest.raises(ValueError, match="do not fit"):
        FrameLayout(per_edge=6)


def test_coverage_is_the_exact_area_on_an_unaligned_grid():
    layout = FrameLayout()
    texel = 0.0137
    n = 130
    paper, ink = frame_coverage(layout, n, n, -0.8123, 0.8051, texel)
    area = texel * texel
    assert paper.sum() * area == pytest.approx((2 * layout.outer_half) ** 2 - 1.0, rel=1e-9)
    cell = layout.marker_size / (layout.bits + 2)
    black = sum(layout.cells(i).sum() for i in layout.ids) * cell * cell
    assert ink.sum() * area == pytest.approx(black, rel=1e-9)
    assert np.all(ink <= paper + 1e-9)
    rgba = frame_albedo(layout, 1 / texel, region=(-0.8123, -0.8123 + n * texel, 0.8051 - n * texel, 0.8051))
    assert rgba.shape == (n, n, 4)
    np.testing.assert_allclose(rgba[..., 3], paper, atol=1e-6)
    assert rgba[..., 3][n // 2, n // 2] == 0.0  # the opening is transparent


def test_printed_png_is_written_atomically_and_detected_at_its_scale(tmp_path):
    layout = FrameLayout()
    path = tmp_path / "frame.png"
    write_frame(path, layout, sample_mm=30.0, dpi=200.0)
    assert sorted(os.listdir(tmp_path)) == ["frame.png"]  # no temporary file left behind
    image = read_image(path)
    spec = oiio.ImageInput.open(str(path)).spec()
    assert spec.get_float_attribute("XResolution") == pytest.approx(200.0, rel=1e-3)
    side = image.shape[1]
    assert side == round(2 * layout.outer_half * 30.0 / 25.4 * 200.0)
    h = detect_frame(np.rint(image * 255).astype(np.uint8), layout)
    ppu = side / (2 * layout.outer_half)  # pixels per sample width of the printed image
    expected = np.stack([(CORNERS[:, 0] + layout.outer_half) * ppu, (layout.outer_half - CORNERS[:, 1]) * ppu], 1)
    np.testing.assert_allclose(_apply(h, CORNERS), expected, atol=0.15)
    assert len(detect_markers(image, layout)) == layout.count


def _pdf_objects(data: bytes) -> dict[int, bytes]:
    """Check the xref table against the file and return the objects it points to."""
    assert data.startswith(b"%PDF-1.4\n")
    assert data.rstrip().endswith(b"%%EOF")
    start = int(re.search(rb"startxref\s+(\d+)\s+%%EOF", data).group(1))
    assert data[start:start + 4] == b"xref"
    head = re.match(rb"xref\s+0 (\d+)\s+", data[start:])
    count = int(head.group(1))
    entries = data[start + head.end(): start + head.end() + 20 * count]
    objects = {}
    for number in range(1, count):
        offset, _, kind = entries[20 * number: 20 * number + 18].split(b" ")
        assert kind == b"n"
        offset = int(offset)
        assert data[offset:].startswith(f"{number} 0 obj".encode())
        objects[number] = data[offset: data.index(b"endobj", offset)]
    trailer = data[data.rindex(b"trailer"): data.rindex(b"startxref")]
    assert f"/Size {count}".encode() in trailer and b"/Root 1 0 R" in trailer
    return objects


def test_pdf_parses_and_places_the_frame_at_true_size(tmp_path):
    layout = FrameLayout()
    path = tmp_path / "frame.pdf"
    write_frame(path, layout, sample_mm=100.0, dpi=150.0)
    assert sorted(os.listdir(tmp_path)) == ["frame.pdf"]
    data = path.read_bytes()
    objects = _pdf_objects(data)
    media = [float(v) for v in re.search(rb"/MediaBox \[([^\]]+)\]", objects[3]).group(1).split()]
    assert media[:2] == [0.0, 0.0]
    assert media[2:] == pytest.approx([595.276, 841.89], abs=1e-3)  # 148 mm fits on A4
    # The image is drawn at exactly 2 outer_half sample_mm millimetres.
    content = objects[5]
    a, b, c, d = (float(v) for v in re.search(rb"q ([\d.]+) ([\d.]+) ([\d.]+) ([\d.]+) [\d.]+ [\d.]+ cm /Im1 Do",
                                                content).groups())
    side_pt = 2 * layout.outer_half * 100.0 / 25.4 * 72
    assert (a, b, c, d) == pytest.approx((side_pt, 0.0, 0.0, side_pt), abs=1e-3)
    image_obj = objects[4]
    width = int(re.search(rb"/Width (\d+)", image_obj).group(1))
    length = int(re.search(rb"/Length (\d+)", image_obj).group(1))
    raw = image_obj[image_obj.index(b"stream\n") + 7:]
    pixels = np.frombuffer(zlib.decompress(raw[:length]), np.uint8).reshape(width, width)
    expected = np.rint(frame_print_image(layout, width / (2 * layout.outer_half)) * 255)
    np.testing.assert_array_equal(pixels, expected)
    h = detect_frame(pixels, layout)
    ppu = width / (2 * layout.outer_half)
    np.testing.assert_allclose(_apply(h, np.zeros((1, 2))), [[width / 2, width / 2]], atol=0.15)
    np.testing.assert_allclose(h[0, 0], ppu, rtol=2e-3)
    # A big sample gets a page of its own size.
    big = _pdf_objects(frame_pdf(layout, 300.0, dpi=50.0))
    media = [float(v) for v in re.search(rb"/MediaBox \[([^\]]+)\]", big[3]).group(1).split()]
    assert media[2] == pytest.approx(2 * layout.outer_half * 300 / 25.4 * 72 + 2 * 12 / 25.4 * 72, abs=1e-2)


@pytest.mark.parametrize("image", [np.zeros((300, 400, 3), np.uint8), np.full((300, 400, 3), 0.3, np.float32),
                                   np.random.default_rng(0).uniform(0, 1, (300, 400, 3)).astype(np.float32)])
def test_no_frame_in_the_image_is_a_one_line_input_error(image):
    with pytest.raises(InputError, match="marker frame not found: 0 of its 12 ArUco markers") as info:
        detect_frame(image)
    assert "\n" not in str(info.value)


def test_write_frame_refuses_other_extensions(tmp_path):
    with pytest.raises(InputError, match=r"\.pdf or \.png"):
        write_frame(tmp_path / "frame.jpg")


def test_svbrdf_frame_command(tmp_path, capsys):
    from cli.svbrdf_frame import main

    assert main(["--out", str(tmp_path / "f.pdf"), "--sample-mm", "80"]) == 0
    assert (tmp_path / "f.pdf").read_bytes().startswith(b"%PDF")
    assert main(["--out", str(tmp_path / "f.png"), "--sample-mm", "20", "--dpi", "100"]) == 0
    assert read_image(tmp_path / "f.png").shape[0] == round(2 * FrameLayout().outer_half * 20 / 25.4 * 100)
    capsys.readouterr()
    for bad in (["--out", str(tmp_path / "f.txt")], ["--out", str(tmp_path / "f.pdf"), "--sample-mm", "-1"],
                ["--out", str(tmp_path / "f.png"), "--dpi", "nan"], ["--out", str(tmp_path / "no" / "f.pdf")]):
        with pytest.raises(SystemExit) as info:
            main(bad)
        assert info.value.code == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith("svbrdf-frame: error:")
    # A sheet larger than A4 is written (on a page of its size) with a one-line warning naming the limit.
    assert main(["--out", str(tmp_path / "big.pdf"), "--sample-mm", "500", "--dpi", "40"]) == 0
    out, err = capsys.readouterr()
    assert "sheet 740.0 mm square" in out
    assert err.count("\n") == 1 and "warning" in err and "740 mm" in err and "A4" in err and "up to 125 mm" in err
    pdf = (tmp_path / "big.pdf").read_bytes()
    media = [float(v) for v in re.search(rb"/MediaBox \[0 0 ([\d.]+) ([\d.]+)\]", pdf).groups()]
    assert media[0] * 25.4 / 72 > 740
    largest = largest_sample_mm(FrameLayout())
    assert main(["--out", str(tmp_path / "a4.pdf"), "--sample-mm", f"{int(largest * 1000) / 1000}", "--dpi", "40"]) == 0
    assert capsys.readouterr().err == ""  # the largest that fits: A4, no warning
    assert b"/MediaBox [0 0 595.276 841.890]" in (tmp_path / "a4.pdf").read_bytes()
    assert main(["--out", str(tmp_path / "big.png"), "--sample-mm", "130", "--dpi", "20"]) == 0
    assert "so is the image" in capsys.readouterr().err
    # The real command line: --help with an example, exit 2 and one line for a bad argument.
    result = subprocess.run([sys.executable, "-m", "cli.svbrdf_frame", "--help"], capture_output=True, text=True)
    assert result.returncode == 0 and "example:" in result.stdout
    result = subprocess.run([sys.executable, "-m", "cli.svbrdf_frame", "--out", str(tmp_path / "f.pdf"),
                             "--sample-mm", "0"], capture_output=True, text=True)
    assert result.returncode == 2 and result.stderr.count("\n") == 1
