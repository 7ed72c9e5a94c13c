"""Simulated capture photos: where the sample lands, what the pixels hold, the frame's detection and
rectification through it, sensor noise, JPEG EXIF and the command that makes the bundled example."""

import math
import os
import subprocess
import sys

import cv2
import numpy as np
import OpenImageIO as oiio
import pytest
import torch

from ltcrender import CaptureSetup
from ltcrender.exact import render_exact
from reconstruct import photo as photo_mod
from reconstruct.camera import PinholeCamera, fov_from_35mm_equivalent, fov_from_focal_length, sample_in_image
from reconstruct.imageio import read_image
from reconstruct.markers import FrameLayout, detect_frame
from reconstruct.scene import SensorNoise, _area_downsample, simulate_photo, table_material, write_photo

SETUP = CaptureSetup()
FOV = math.radians(70)
CORNERS = np.array([[-0.5, 0.5, 1.0], [0.5, 0.5, 1.0], [0.5, -0.5, 1.0], [-0.5, -0.5, 1.0]])


def _uniform(size: int, albedo: float, roughness: float = 0.9, specular: float = 0.0) -> torch.Tensor:
    maps = torch.zeros(10, size, size)
    maps[2] = 1.0
    maps[3:6] = albedo
    maps[6] = roughness
    maps[7:10] = specular
    return maps


def _checker(size: int, cells: int = 4) -> torch.Tensor:
    maps = _uniform(size, 0.0)
    i = torch.arange(size)
    board = ((i[:, None] * cells // size + i[None, :] * cells // size) % 2).float()
    maps[3:6] = (0.1 + 0.8 * board)[None]  # row 0 / column 0 at the (-x, +y) corner (map orientation)
    return maps


def _project(h: np.ndarray, xy1: np.ndarray) -> np.ndarray:
    p = xy1 @ h.T
    return p[:, :2] / p[:, 2:]


@pytest.mark.parametrize("yaw, tilt", [(0.0, (0.0, 0.0)), (0.35, (0.1, 0.08))])
def test_the_sample_lands_where_the_camera_model_puts_it(yaw, tilt):
    camera = PinholeCamera.looking_down(SETUP, 400, 300, FOV, yaw=yaw, tilt=tilt)
    photo = simulate_photo(_uniform(16, 0.9), torch.ones(3, 8, 8), SETUP, camera, table_seed=None, noise=None)
    grey = photo.mean(-1)
    inside = grey > 0.5 * (grey.max() + np.median(grey))  # bright sample on a dark plain table
    contours, _ = cv2.findContours(inside.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    contour = max(contours, key=cv2.contourArea)
    quad = cv2.approxPolyDP(contour, 0.02 * cv2.arcLength(contour, True), True).reshape(-1, 2) + 0.5
    assert len(quad) == 4
    expected = sample_in_image(SETUP, camera)
    for corner in expected:  # each true corner has a found one within 1 % of the width
        assert np.min(np.linalg.norm(quad - corner, axis=1)) < 0.01 * camera.width


def test_pixels_hold_the_exposed_radiance_of_the_point_they_see():
    camera = PinholeCamera.looking_down(SETUP, 200, 150, FOV)
    pattern = torch.ones(3, 8, 8) * torch.tensor([1.0, 0.7, 0.4])[:, None, None]
    maps = _uniform(8, 0.6, roughness=0.7, specular=0.04)
    photo = simulate_photo(maps, pattern, SETUP, camera, table_seed=None, noise=None, exposure=2.5)
    # Uniform sample and plain table: a pixel holds the radiance of the world point at its centre
    # (the table rendered under the reduced pattern equals the full one when the pattern is uniform).
    for pixel, on_sample in (((150.5, 75.5), True), ((20.5, 30.5), False)):
        world = camera.unproject_to_plane(np.array(pixel))
        if on_sample:
            svbrdf = maps[:, :1, :1]
        else:
            svbrdf = torch.from_numpy(table_material(None, world[None, None, 0], world[None, None, 1]))
        expected = render_exact(svbrdf[None], pattern, SETUP, points=world[None, None])[0, :, 0, 0].numpy()
        got = photo[int(pixel[1]), int(pixel[0])]
        np.testing.assert_allclose(got, 2.5 * expected, rtol=0.02)


def test_sensor_noise_is_seeded_and_has_the_stated_variance():
    camera = PinholeCamera.looking_down(SETUP, 160, 120, FOV)
    args = (_uniform(8, 0.8), torch.ones(3, 4, 4), SETUP, camera)
    clean = simulate_photo(*args, noise=None, exposure=4.0)
    noise = SensorNoise(electrons_at_white=500.0, read_sigma=0.01)
    a = simulate_photo(*args, noise=noise, seed=7, exposure=4.0)
    b = simulate_photo(*args, noise=noise, seed=7, exposure=4.0)
    np.testing.assert_array_equal(a, b)
    d = (a - clean).astype(np.float64)
    assert abs(d.mean()) < 3 * math.sqrt(d.var() / d.size)
    predicted = np.mean(np.clip(clean, 0, None) / 500.0 + 0.01**2)
    assert d.var() == pytest.approx(predicted, rel=0.05)


@pytest.mark.parametrize("yaw, tilt", [(0.0, (0.0, 0.0)), (0.5, (0.12, 0.15))])
def test_the_frame_is_detected_and_rectifies_the_sample(yaw, tilt):
    camera = PinholeCamera.looking_down(SETUP, 480, 360, FOV, yaw=yaw, tilt=tilt)
    maps = _checker(32)
    photo = simulate_photo(maps, torch.ones(3, 8, 8), SETUP, camera, frame=FrameLayout(), table_seed=1,
                           noise=SensorNoise(), seed=1)
    true_h = camera.plane_homography() @ np.diag([SETUP.s, SETUP.s, 1.0])
    for image in (photo, np.rint(np.clip(photo / photo.max(), 0, 1) ** (1 / 2.2) * 255).astype(np.uint8)):
        h = detect_frame(image)
        error = np.linalg.norm(_project(h, CORNERS) - _project(true_h, CORNERS), axis=1)
        assert error.max() < 0.005 * camera.width
    crop = photo_mod.rectify(photo, h, 32).mean(0).numpy()
    truth = maps[3].numpy()
    assert np.corrcoef(crop.ravel(), truth.ravel())[0, 1] > 0.9
    # The sample's own shading varies slowly, the checker's phase must be right: a flipped or
    # rotated crop would anti-correlate.
    assert np.corrcoef(crop.ravel(), truth[::-1].ravel())[0, 1] < -0.5


def test_camera_elsewhere_than_the_setups_is_refused():
    camera = PinholeCamera((0.0, 0.0, 1.0), np.diag([1.0, -1.0, -1.0]), 100, 80, FOV)
    with pytest.raises(ValueError, match="setup's camera position"):
        simulate_photo(_uniform(4, 0.5), torch.ones(3, 4, 4), SETUP, camera)


def test_jpeg_carries_the_field_of_view_and_says_it_is_simulated(tmp_path):
    width, height = 400, 300
    linear = np.random.default_rng(0).uniform(0, 1.2, (height, width, 3)).astype(np.float32)
    linear = cv2.GaussianBlur(linear, (0, 0), 3)
    path = tmp_path / "photo.jpg"
    write_photo(path, linear, FOV, quality=95, description="made by a test")
    assert sorted(os.listdir(tmp_path)) == ["photo.jpg"]
    spec = oiio.ImageInput.open(str(path)).spec()
    f35 = spec.get_int_attribute("Exif:FocalLengthIn35mmFilm", 0)
    assert f35 > 0
    assert fov_from_35mm_equivalent(f35, width, height) == pytest.approx(FOV, rel=0.01)
    unit_mm = {2: 25.4, 3: 10.0}[spec.get_int_attribute("Exif:FocalPlaneResolutionUnit")]
    sensor = width / spec.get_float_attribute("Exif:FocalPlaneXResolution") * unit_mm
    assert fov_from_focal_length(spec.get_float_attribute("Exif:FocalLength"), sensor) == pytest.approx(FOV, rel=1e-3)
    assert "simulated" in spec.get_string_attribute("Model") + spec.get_string_attribute("Software")
    assert spec.get_string_attribute("ImageDescription") == "made by a test"
    back = read_image(path, linearize=True)
    srgb = lambda x: np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.clip(x, 0.0031308, None) ** (1 / 2.4) - 0.055)  # noqa: E731
    assert np.abs(srgb(back) - srgb(np.clip(linear, 0, 1))).mean() < 2 / 255


def test_simulate_command_writes_a_photo_and_its_truth(tmp_path):
    out, truth = tmp_path / "photo.jpg", tmp_path / "truth"
    cmd = [sys.executable, "-m", "cli.simulate_photo", "--seed", "1000000003", "--out", str(out), "--width", "240",
           "--height", "180", "--size", "16", "--truth", str(truth)]
    result = subprocess.run(cmd, capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert sorted(os.listdir(truth)) == ["diffuse.png", "maps.exr", "normal.png", "roughness.png", "specular.png"]
    spec = oiio.ImageInput.open(str(out)).spec()
    assert (spec.width, spec.height) == (240, 180)
    assert "svbrdf-simulate --seed 1000000003" in spec.get_string_attribute("ImageDescription")
    bad = subprocess.run([sys.executable, "-m", "cli.simulate_photo", "--seed", "1", "--out", str(tmp_path / "x.gif")],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1


def test_table_is_defined_in_world_coordinates_and_the_reduced_pattern_is_accurate_for_it():
    # The same world points give the same table whatever grid they come from.
    x, y = np.meshgrid(np.linspace(-0.9, 0.3, 25), np.linspace(-0.4, 0.4, 17))
    wood = table_material(5, x, y)
    np.testing.assert_array_equal(table_material(5, x[3:9, 4:20], y[3:9, 4:20]), wood[:, 3:9, 4:20])
    assert wood[6].min() >= 0.55 and np.allclose(wood[2], 1.0)  # rough and flat
    # Lit by the pattern area-reduced to 32 x 32 (as simulate_photo does) instead of a sharp step:
    step = torch.zeros(3, 128, 128)
    step[:, :, 64:] = 1.0
    points = np.stack([x[::4, ::4], y[::4, ::4], np.zeros_like(x[::4, ::4])], -1)
    maps = torch.from_numpy(np.ascontiguousarray(wood[:, ::4, ::4]))[None]
    full = render_exact(maps, step, SETUP, points=points)
    reduced = render_exact(maps, _area_downsample(step, 32), SETUP, points=points)
    assert float(((reduced - full).abs() / full).max()) < 0.01
