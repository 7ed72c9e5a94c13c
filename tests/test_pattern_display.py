"""Tests of reconstruct.pattern_display and svbrdf-pattern: orientation, letterbox, HTML, the command."""

from __future__ import annotations

import base64
import re
import subprocess
import sys

import cv2
import numpy as np
import pytest
import torch

from cli.svbrdf_pattern import main
from ltcrender import CaptureSetup
from ltcrender.exact import render_exact
from reconstruct.encoding import linear_to_srgb
from reconstruct.imageio import read_image
from reconstruct.model import ReconstructionModel
from reconstruct.network import SVBRDFNet
from reconstruct.pattern_display import capture_plan, display_frame, display_image, html_page, layout, png_size

P = 8  # pattern texels per side


def marked_pattern(i: int, j: int) -> torch.Tensor:
    pattern = torch.zeros(3, P, P)
    pattern[:, i, j] = 1.0
    return pattern


def brightest_centroid(image: np.ndarray) -> tuple[float, float]:
    lum = image.astype(np.float64).sum(axis=2)
    rows, cols = np.nonzero(lum >= lum.max() - 1e-9)
    return float(rows.mean()), float(cols.mean())


def pattern_coords_from_world(setup: CaptureSetup, point: np.ndarray) -> tuple[float, float]:
    """Continuous (row, col) texel coordinates of a world point on the screen, from the screen's
    corners in pattern order (ltcrender.geometry: (row 0, col 0), (row 0, col W), ..., (row H, col 0))."""
    c = setup.light_corners()
    e1, e2 = c[1] - c[0], c[3] - c[0]
    d = point - c[0]
    return float(d @ e2 / (e2 @ e2) * P - 0.5), float(d @ e1 / (e1 @ e1) * P - 0.5)


@pytest.mark.parametrize("width,height,align", [(48, 64, "centre"), (64, 48, "centre"), (64, 48, "camera"),
                                                (40, 40, "centre")])
@pytest.mark.parametrize("texel", [(1, 6), (6, 2)])
def test_a_marked_texel_lands_where_the_geometry_says(width, height, align, texel):
    setup = CaptureSetup()
    image = display_image(marked_pattern(*texel), width, height, align)
    a, b = brightest_centroid(image)
    origin, right, down = display_frame(setup, width, height, align)
    world = origin + b * right + a * down
    # CONVENTIONS section 4: row 0 at the screen's +y edge, column 0 at its -x edge, seen from above.
    x0 = setup.camera_x + setup.delta
    i, j = texel
    expected = np.array([x0 + (j + 0.5) / P * setup.l, setup.l / 2 - (i + 0.5) / P * setup.l, setup.h])
    np.testing.assert_allclose(world, expected, atol=0.02 * setup.l / P)
    np.testing.assert_allclose(pattern_coords_from_world(setup, world), texel, atol=0.05)


def test_the_viewer_from_below_has_world_minus_x_on_the_right():
    setup = CaptureSetup()
    _, right, down = display_frame(setup, 40, 40)
    np.testing.assert_allclose(right / np.linalg.norm(right), [-1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(down / np.linalg.norm(down), [0, -1, 0], atol=1e-12)
    # So the displayed picture is the pattern mirrored left-right, rows unchanged.
    g = torch.Generator().manual_seed(0)
    pattern = torch.rand(3, 40, 40, generator=g)
    shown = display_image(pattern, 40, 40)
    codes = np.rint(linear_to_srgb(pattern).permute(1, 2, 0).numpy() * 255)
    np.testing.assert_array_equal(shown, codes[:, ::-1])


def test_the_camera_is_beside_the_displays_right_edge_at_gap_delta():
    setup = CaptureSetup(l=2.0, h=1.5, delta=0.3)
    for width, height, align in ((48, 64, "centre"), (64, 48, "camera")):
        origin, right, down = display_frame(setup, width, height, align)
        rel = setup.camera_position() - origin
        col = rel @ right / (right @ right)
        row = rel @ down / (down @ down)
        box = layout(width, height, align)
        lit_right_edge = box.left + box.side - 0.5  # column coordinate of the lit square's right edge
        assert col > width - 0.5  # beyond the display's right edge
        pitch = np.linalg.norm(right)
        assert (col - lit_right_edge) * pitch == pytest.approx(setup.delta, rel=1e-9)
        assert row == pytest.approx(height / 2 - 0.5, abs=1e-9)  # level with the lit square's middle


def test_the_mirror_highlight_of_a_marked_texel_is_where_the_display_pixel_reflects():
    """Through the renderer: a mirror-like sample shows the marked texel at the point where the
    display pixel carrying it is reflected towards the camera."""
    setup = CaptureSetup()
    n = 32
    svbrdf = torch.zeros(1, 10, n, n)
    svbrdf[:, 2] = 1.0
    svbrdf[:, 6] = 0.12  # glossy
    svbrdf[:, 7:10] = 1.0
    for texel in ((1, 6), (5, 1)):
        pattern = marked_pattern(*texel)
        render = render_exact(svbrdf, pattern, setup)[0].sum(0).numpy()
        hi, hj = np.unravel_index(np.argmax(render), render.shape)
        a, b = brightest_centroid(display_image(pattern, 48, 64))
        origin, right, down = display_frame(setup, 48, 64)
        world = origin + b * right + a * down
        mirror = 0.5 * (setup.camera_position() + world)  # camera and pixel at the same height
        j = (mirror[0] / setup.s + 0.5) * n - 0.5  # CONVENTIONS section 2, inverted
        i = (0.5 - mirror[1] / setup.s) * n - 0.5
        assert abs(hi - i) <= 1.0 and abs(hj - j) <= 1.0, (texel, (hi, hj), (i, j))


def test_letterbox_and_encoding():
    pattern = torch.full((3, 16, 16), 0.5)
    image = display_image(pattern, 30, 20)
    assert image.shape == (20, 30, 3) and image.dtype == np.uint8
    box = layout(30, 20)
    assert (box.side, box.left, box.top) == (20, 5, 0)
    assert (image[:, :5] == 0).all() and (image[:, 25:] == 0).all()  # black bars
    code = round(float(linear_to_srgb(torch.tensor(0.5))) * 255)
    assert (image[:, 5:25] == code).all()  # sRGB codes: a display emits radiance ~ pattern
    camera = display_image(pattern, 30, 20, align="camera")
    assert (camera[:, :10] == 0).all() and (camera[:, 10:] == code).all()


def test_html_page_embeds_the_png_and_fetches_nothing():
    png = cv2.imencode(".png", np.zeros((7, 5, 3), np.uint8))[1].tobytes()
    assert png_size(png) == (5, 7)
    page = html_page(png)
    uris = re.findall(r'src="([^"]*)"', page)
    assert len(uris) == 1 and uris[0].startswith("data:image/png;base64,")
    assert base64.b64decode(uris[0].split(",", 1)[1]) == png
    assert "http://" not in page and "https://" not in page and "<link" not in page
    assert "default-src 'none'" in page and "background: #000" in page and "requestFullscreen" in page
    assert "PLANNED_W = 5, PLANNED_H = 7" in page and "screen.orientation" in page and "object-fit" not in page
    with pytest.raises(ValueError, match="PNG"):
        html_page(b"\x89PNG\r\n\x1a\nnot really")


# ----------------------------------------------------------------------------- the page in a browser
GREEN = (50, 150, 100)  # x, y and side in device pixels of a green square on the test picture


def marked_picture(width: int, height: int) -> bytes:
    """Black with a one-pixel white border and a green square: its extents in a screenshot give
    the drawn size and scale."""
    image = np.zeros((height, width, 3), np.uint8)
    image[[0, -1], :] = image[:, [0, -1]] = 255
    x, y, side = GREEN
    image[y:y + side, x:x + side] = (0, 255, 0)  # BGR
    return cv2.imencode(".png", image)[1].tobytes()


def extents(mask: np.ndarray) -> tuple[int, int, int, int] | None:
    """(x0, y0, width, height) of the True pixels."""
    rows, cols = np.nonzero(mask)
    if not len(rows):
        return None
    return int(cols.min()), int(rows.min()), int(cols.max() - cols.min() + 1), int(rows.max() - rows.min() + 1)


@pytest.fixture(scope="module")
def browser():
    from chromium import Chromium

    instance = Chromium.start()
    if instance is None:
        pytest.skip("no Chromium installed (apt-get install chromium)")
    with instance:
        yield instance


# planned picture (device pixels), screen (CSS pixels), devicePixelRatio, viewport (CSS pixels), problem
BROWSER_CASES = {
    "full-screen": ((600, 800), (600, 800), 1.0, (600, 800), None),
    "full-screen-dpr2": ((1000, 1400), (500, 700), 2.0, (500, 700), None),
    "full-screen-dpr1.5": ((900, 1200), (600, 800), 1.5, (600, 800), None),
    "browser-bar": ((600, 800), (600, 800), 1.0, (600, 744), "Not full screen"),
    "browser-bar-dpr2": ((1000, 1400), (500, 700), 2.0, (500, 650), "Not full screen"),
    "turned": ((600, 800), (800, 600), 1.0, (800, 600), "Wrong orientation"),
    "other-screen": ((600, 800), (768, 1024), 1.0, (768, 1024), "made for a 600 x 800 pixel screen"),
    "other-screen-density": ((600, 800), (600, 800), 2.0, (600, 800), "this screen has 1200 x 1600"),
}


@pytest.mark.slow
@pytest.mark.parametrize("case", list(BROWSER_CASES))
def test_the_page_shows_the_pattern_pixel_for_pixel_and_says_when_it_cannot(browser, tmp_path, case):
    (width, height), screen, dpr, (vw, vh), problem = BROWSER_CASES[case]
    page = tmp_path / "page.html"
    page.write_text(html_page(marked_picture(width, height)))
    browser.emulate(vw, vh, dpr, screen)
    browser.load(page.as_uri())
    state = browser.evaluate("patternLayout()")
    shot_png = browser.screenshot()  # as the user sees it, message and all
    (tmp_path / f"{case}.png").write_bytes(shot_png)
    with_message = cv2.imdecode(np.frombuffer(shot_png, np.uint8), cv2.IMREAD_COLOR).astype(int)
    browser.evaluate("document.getElementById('problem').hidden = true")  # the picture alone
    picture_png = browser.screenshot()
    (tmp_path / f"{case}-picture.png").write_bytes(picture_png)
    shot = cv2.imdecode(np.frombuffer(picture_png, np.uint8), cv2.IMREAD_COLOR).astype(int)
    device_w, device_h = round(vw * dpr), round(vh * dpr)
    assert shot.shape[:2] == with_message.shape[:2] == (device_h, device_w)
    # Whatever the window, the picture is drawn at its planned size in device pixels, centred.
    assert state["drawn"] == [width, height] and state["viewport"] == [device_w, device_h]
    left, top = round((device_w - width) / 2), round((device_h - height) / 2)
    assert state["origin"] == [left, top]
    x, y, side = GREEN
    green = (shot[..., 1] > 200) & (shot[..., 0] < 60) & (shot[..., 2] < 60)
    assert extents(green) == (left + x, top + y, side, side)  # not scaled: 100 device pixels wide
    red_box = (with_message[..., 2] > 150) & (with_message[..., 1] < 40) & (with_message[..., 0] < 40)
    if problem is None:
        assert state["ok"] and state["problem"] == "" and not red_box.any()
        assert (with_message == shot).all()
        white = (shot > 200).all(axis=2)
        assert extents(white) == (0, 0, width, height)  # the border fills the screen exactly
        assert white[0].all() and white[-1].all() and white[:, 0].all() and white[:, -1].all()
    else:
        assert not state["ok"] and problem in state["problem"], state
        assert red_box.sum() > 0.02 * device_w * device_h  # the message is on screen


def test_the_page_follows_a_window_that_changes(browser, tmp_path):
    page = tmp_path / "page.html"
    page.write_text(html_page(marked_picture(600, 800)))
    browser.emulate(600, 800, 1.0, (600, 800))
    browser.load(page.as_uri())
    assert browser.evaluate("patternLayout().ok") is True
    browser.emulate(600, 744, 1.0, (600, 800))  # the browser's bar comes back
    state = browser.evaluate("patternLayout()")
    assert not state["ok"] and state["drawn"] == [600, 800] and "Not full screen" in state["problem"]


def test_capture_plan_numbers():
    plan = capture_plan(CaptureSetup(), 1536, 2048, screen_cm=15.0)
    assert plan.layout.side == 1536 and plan.camera_bar == 0
    assert (plan.h, plan.delta, plan.s) == (1.0, 0.1, 0.5)
    assert plan.sample_offset == pytest.approx(0.25 - 0.05)  # halfway between lens and square centre
    assert plan.cm(1.0) == pytest.approx(15.0)
    landscape = capture_plan(CaptureSetup(), 2048, 1536, screen_cm=20.0)
    assert landscape.camera_bar == pytest.approx(256 / 1536) and landscape.cm(1.0) == pytest.approx(15.0)


# ----------------------------------------------------------------------------- the command
@pytest.fixture(scope="module")
def model_file(tmp_path_factory):
    torch.manual_seed(0)
    net = SVBRDFNet(width=4, enc_blocks=[1], middle_blocks=1, dec_blocks=[1])
    model = ReconstructionModel(net, marked_pattern(1, 6), CaptureSetup(), {"size": 16})
    path = tmp_path_factory.mktemp("model") / "model.pt"
    model.save(path)
    return path


def test_command_writes_png_and_html_and_prints_the_plan(tmp_path, model_file, capsys):
    out = tmp_path / "shown"
    rc = main(["--model", str(model_file), "--screen-px", "48x64", "--screen-cm", "9.6", "--out", str(out)])
    assert rc == 0
    text = capsys.readouterr().out
    png = read_image(str(out) + ".png")
    assert png.shape == (64, 48, 3)
    page = (tmp_path / "shown.html").read_text()
    assert base64.b64decode(re.search(r"base64,([^\"]+)", page).group(1)) == (tmp_path / "shown.png").read_bytes()
    assert "MIRRORED LEFT-RIGHT" in text and "RIGHT edge" in text
    assert "9.6 cm" in text and "h = 1.000 L" in text and "delta = 0.100 L" in text and "s = 0.500 L" in text
    assert "warning" not in text  # portrait: no bar on the camera side
    assert sorted(p.name for p in tmp_path.iterdir()) == ["shown.html", "shown.png"]  # no staging left
    a, b = brightest_centroid(png)
    assert b < 48 / 2  # the marked texel, column 6 of 8 (+x side), is on the display's LEFT half


def test_command_warns_about_a_bar_on_the_camera_side(tmp_path, model_file, capsys):
    assert main(["--model", str(model_file), "--screen-px", "64x48", "--out", str(tmp_path / "p")]) == 0
    assert "warning" in capsys.readouterr().out


@pytest.mark.parametrize("args,message", [
    (["--screen-px", "64"], "WIDTHxHEIGHT"),
    (["--screen-px", "0x10"], "pixel counts"),
    ([], "--screen-px"),
    (["--screen-px", "8x8", "--screen-cm", "-3"], "positive"),
    (["--screen-px", "8x8", "--out", "/nonexistent-folder/x"], "does not exist"),
    (["--screen-px", "8x8", "--out", "/dev/null/x"], "/dev/null is a file, not a folder"),
    (["--screen-px", "8x8", "--model", "/nonexistent-model.pt"], "no such file"),
])
def test_bad_arguments_exit_2_with_one_line(tmp_path, args, message, capsys):
    if "--out" not in args:
        args = [*args, "--out", str(tmp_path / "x")]
    try:
        rc = main(args)
    except SystemExit as exc:  # argparse errors exit from the parser
        rc = exc.code
    assert rc == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and message in lines[0] and "Traceback" not in err
    assert not list(tmp_path.iterdir())


def test_help_has_an_example():
    proc = subprocess.run([sys.executable, "-m", "cli.svbrdf_pattern", "--help"], capture_output=True, text=True)
    assert proc.returncode == 0 and "example:" in proc.stdout and "MIRRORED" in proc.stdout
