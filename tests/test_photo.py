"""Reading photos and finding the sample: orientation, FOV geometry, rectification, colour."""

import math

import cv2
import numpy as np
import pytest
import torch
from image_files import write_image

from ltcrender import CaptureSetup
from reconstruct import photo
from reconstruct.camera import PinholeCamera, sample_in_image
from svbrdf_base.errors import InputError


def test_crop_homography_maps_the_square_to_the_box_in_map_orientation():
    quad = photo.sample_quad(photo.homography_from_crop((10, 20, 110, 70)))
    np.testing.assert_allclose(quad, [[10, 20], [110, 20], [110, 70], [10, 70]])


def test_fov_homography_is_the_cameras_projection_of_the_sample():
    setup = CaptureSetup(l=2.0, h=1.5, delta=0.3)
    fov = math.radians(75)
    quad = photo.sample_quad(photo.homography_from_fov(900, 600, setup, fov))
    np.testing.assert_allclose(quad, sample_in_image(setup, PinholeCamera.looking_down(setup, 900, 600, fov)))


def test_rectify_recovers_a_texture_warped_by_a_tilted_camera():
    setup = CaptureSetup()
    rng = np.random.default_rng(0)
    texture = cv2.resize(rng.uniform(0, 1, (16, 16, 3)).astype(np.float32), (64, 64), interpolation=cv2.INTER_CUBIC)
    cam = PinholeCamera.looking_down(setup, 700, 500, math.radians(70), yaw=0.3, tilt=(0.1, -0.05))
    h_norm = cam.plane_homography() @ np.diag([setup.s, setup.s, 1.0])
    # Forward-warp the texture into a photo: texture pixel centre (j + 0.5, i + 0.5) is normalised
    # (-1/2 + (j + 1/2)/64, 1/2 - (i + 1/2)/64); cv2 uses integer centres on both sides.
    tex_to_norm = np.array([[1 / 64, 0, -0.5 + 0.5 / 64], [0, -1 / 64, 0.5 - 0.5 / 64], [0, 0, 1]])
    shift = np.array([[1, 0, -0.5], [0, 1, -0.5], [0, 0, 1]])
    image = cv2.warpPerspective(texture, shift @ h_norm @ tex_to_norm, (700, 500), flags=cv2.INTER_CUBIC)
    rect = photo.rectify(image, h_norm, 64).numpy().transpose(1, 2, 0)
    inner = (slice(4, -4), slice(4, -4))
    assert np.abs(rect[inner] - texture[inner]).mean() < 0.02
    assert np.corrcoef(rect[inner].ravel(), texture[inner].ravel())[0, 1] > 0.98
    # The same photo rectified as if the camera were untilted is visibly wrong.
    wrong = photo.rectify(image, photo.homography_from_fov(700, 500, setup, math.radians(70)), 64).numpy()
    assert np.abs(wrong.transpose(1, 2, 0)[inner] - texture[inner]).mean() > 0.05


def test_rectify_area_filters_a_large_crop():
    # A one-pixel checkerboard averages to its mean rather than aliasing into stripes.
    board = (np.indices((512, 512)).sum(0) % 2).astype(np.float32)
    image = np.repeat(board[..., None], 3, 2)
    rect = photo.rectify(image, photo.homography_from_crop((0, 0, 512, 512)), 32)
    assert torch.allclose(rect, torch.full_like(rect, 0.5), atol=0.02)


def test_check_inside_refuses_a_sample_outside_the_photo():
    quad = photo.sample_quad(photo.homography_from_crop((100, 10, 300, 210)))
    photo.check_inside(quad, 400, 300, "--crop")
    with pytest.raises(InputError, match="outside the 250x300 photo"):
        photo.check_inside(quad, 250, 300, "--crop")
    with pytest.raises(InputError, match="only"):
        photo.check_inside(photo.sample_quad(photo.homography_from_crop((0, 0, 3, 3))), 10, 10, "--crop")


def test_read_photo_decodes_srgb_and_reads_the_exif_fov(tmp_path):
    pixels = np.full((30, 40, 3), 188, np.uint8)  # sRGB 188/255 is linear 0.5 (to 3 digits)
    path = tmp_path / "p.jpg"
    write_image(path, pixels, {"Exif:FocalLengthIn35mmFilm": 36})
    result = photo.read_photo(path)
    assert result.linear.shape == (30, 40, 3)
    assert result.linear.mean() == pytest.approx(0.5, abs=0.01)
    expected = 2 * math.atan(43.2666 * 40 / 50 / 2 / 36)
    assert result.fov_x == pytest.approx(expected, rel=1e-4)
    assert "35 mm" in result.fov_source


def test_read_photo_takes_exif_orientation_into_the_fov(tmp_path):
    path = tmp_path / "r.jpg"
    write_image(path, np.zeros((30, 40, 3), np.uint8),
           {"Orientation": 6, "Exif:FocalLength": 4.0, "Exif:FocalPlaneXResolution": 1000.0,
            "Exif:FocalPlaneYResolution": 500.0, "Exif:FocalPlaneResolutionUnit": 4})
    result = photo.read_photo(path)
    assert result.linear.shape == (40, 30, 3)  # displayed upright
    # Displayed width is the stored height: 30 px at 500 px/mm = 0.06 mm of sensor.
    assert result.fov_x == pytest.approx(2 * math.atan(0.06 / 8.0), rel=1e-6)


def test_read_photo_refuses_grey_images_and_keeps_linear_exr(tmp_path):
    grey = tmp_path / "g.png"
    write_image(grey, np.zeros((8, 8, 1), np.uint8))
    with pytest.raises(InputError, match="one-channel"):
        photo.read_photo(grey)
    exr = tmp_path / "l.exr"
    write_image(exr, np.full((8, 8, 3), 2.5, np.float32))
    result = photo.read_photo(exr)
    assert np.allclose(result.linear, 2.5) and result.fov_x is None


def test_white_balance_neutralises_and_keeps_luminance():
    ref = np.array([0.3, 0.2, 0.1])
    gains = photo.white_balance_gains(ref)
    balanced = ref * gains
    assert np.ptp(balanced) < 1e-12
    assert photo.LUMINANCE @ balanced == pytest.approx(photo.LUMINANCE @ ref)


def test_exposure_scale():
    crop = torch.full((3, 4, 4), 0.2)
    assert photo.exposure_scale(crop, 2.0, None) == 0.5
    assert photo.exposure_scale(crop, "auto", 0.05) == pytest.approx(0.25)
    with pytest.raises(InputError):
        photo.exposure_scale(crop, -1.0, None)


def test_lit_neutral_colour_is_the_irradiance_of_a_uniform_screen():
    # A white Lambertian surface under a uniform screen of colour c has radiance c * E, E the
    # screen's clamped-cosine polygon integral seen from the point (Lambert's formula).
    from ltcrender.validation import polygon_cosine_integral

    setup = CaptureSetup()
    colour = torch.tensor([0.9, 0.5, 0.2])
    pattern = colour[:, None, None].expand(3, 64, 64).contiguous()
    points = np.array([[0.0, 0.0], [0.4, -0.3]])
    for p in points:
        got = photo.lit_neutral_colour(p[None], pattern, setup)
        world = np.array([p[0] * setup.s, p[1] * setup.s, 0.0])
        expected = float(abs(polygon_cosine_integral(setup.light_corners() - world)))
        np.testing.assert_allclose(got, colour.numpy() * expected, rtol=2e-3)


def test_white_balance_undoes_a_camera_tint_but_keeps_the_lights_colour():
    expected = np.array([0.30, 0.25, 0.05])  # a neutral card under a yellow pattern
    tint = np.array([1.3, 1.0, 0.6])
    observed = 0.8 * expected * tint
    gains = photo.white_balance_gains(observed, expected)
    balanced = observed * gains
    np.testing.assert_allclose(balanced / balanced.sum(), expected / expected.sum(), rtol=1e-12)
    assert photo.LUMINANCE @ balanced == pytest.approx(photo.LUMINANCE @ observed)


def test_box_points_unproject_a_pixel_box_through_the_homography():
    h = photo.homography_from_crop((100, 50, 300, 250))
    pts = photo.box_points(h, (100, 50, 300, 250), count=4)
    assert pts.min() > -0.5 and pts.max() < 0.5
    np.testing.assert_allclose(pts.mean(0), [0.0, 0.0], atol=1e-12)


def test_resolution_and_darkness_checks_apply_to_any_sample():
    quad = photo.sample_quad(photo.homography_from_crop((0, 0, 32, 32)))
    photo.check_resolution(quad, 128, "--crop")  # 4x upscaling: accepted
    with pytest.raises(InputError, match="31 x 31 pixels.*at least 32 x 32"):
        photo.check_resolution(photo.sample_quad(photo.homography_from_crop((0, 0, 31, 31))), 128, "--crop")
    lit = torch.full((1, 3, 16, 16), 2 * photo.DARK_LIMIT)
    photo.check_lit(lit, "--crop")
    dark = lit / 4
    dark[..., :1, :2] = 1.0  # a few bright pixels (under 1 %) do not make a lit sample
    with pytest.raises(InputError, match="--crop is black"):
        photo.check_lit(dark, "--crop")
