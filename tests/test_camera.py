"""The photographing camera: projection against independent formulas and round trips."""

import math

import numpy as np
import pytest

from ltcrender import CaptureSetup
from reconstruct.camera import (
    PinholeCamera,
    focal_35mm_equivalent,
    fov_from_35mm_equivalent,
    fov_from_focal_length,
    sample_corners,
    sample_in_image,
)

FOV = math.radians(70.0)


def test_looking_down_puts_the_nadir_at_the_centre_and_keeps_map_orientation():
    setup = CaptureSetup()
    cam = PinholeCamera.looking_down(setup, 800, 600, FOV)
    nadir = np.array([setup.camera_x, 0.0, 0.0])
    np.testing.assert_allclose(cam.project(nadir), [400.0, 300.0], atol=1e-9)
    corners = sample_in_image(setup, cam)
    # (-x, +y) corner top-left, (+x, -y) bottom-right: the photo shows the maps' orientation.
    assert corners[0, 0] < corners[1, 0] and corners[0, 1] < corners[3, 1]
    np.testing.assert_allclose(corners[0, 1], corners[1, 1])
    # The sample lies right of centre: the camera is on the screen's -x side.
    assert corners[:, 0].min() > 400.0


def test_sample_angles_match_the_fov_range_of_eq8():
    setup = CaptureSetup(l=1.3, h=0.9, delta=0.07)
    cam = PinholeCamera.looking_down(setup, 1000, 750, FOV)
    corners = sample_in_image(setup, cam)
    f = cam.focal_px
    (h0, h1), (v0, v1) = setup.fov_range()
    angle_u = np.arctan((corners[:, 0] - 500.0) / f)
    angle_v = np.arctan((375.0 - corners[:, 1]) / f)  # image up = world +y
    np.testing.assert_allclose([angle_u.min(), angle_u.max()], [h0, h1], atol=1e-12)
    np.testing.assert_allclose([angle_v.min(), angle_v.max()], [v0, v1], atol=1e-12)


@pytest.mark.parametrize("yaw,tilt", [(0.0, (0.0, 0.0)), (0.4, (0.1, -0.15)), (-2.0, (-0.2, 0.05))])
def test_plane_homography_agrees_with_projection_and_unprojects(yaw, tilt):
    setup = CaptureSetup()
    cam = PinholeCamera.looking_down(setup, 640, 480, FOV, yaw=yaw, tilt=tilt)
    rng = np.random.default_rng(1)
    xy = rng.uniform(-0.3, 0.3, (50, 2))
    points = np.concatenate([xy, np.zeros((50, 1))], 1)
    hom = np.concatenate([xy, np.ones((50, 1))], 1) @ cam.plane_homography().T
    np.testing.assert_allclose(hom[:, :2] / hom[:, 2:], cam.project(points), atol=1e-9)
    np.testing.assert_allclose(cam.unproject_to_plane(cam.project(points)), points, atol=1e-12)


def test_yaw_about_the_optical_axis_rotates_the_image_about_its_centre():
    setup = CaptureSetup()
    base = PinholeCamera.looking_down(setup, 600, 600, FOV)
    turned = PinholeCamera.looking_down(setup, 600, 600, FOV, yaw=math.pi / 2)
    p = sample_corners(setup)
    a, b = base.project(p) - 300.0, turned.project(p) - 300.0
    np.testing.assert_allclose(np.linalg.norm(a, axis=1), np.linalg.norm(b, axis=1), atol=1e-9)
    cos = np.sum(a * b, 1) / np.linalg.norm(a, axis=1) ** 2
    np.testing.assert_allclose(cos, 0.0, atol=1e-9)


def test_points_behind_the_camera_are_refused():
    cam = PinholeCamera.looking_down(CaptureSetup(), 100, 100, FOV)
    with pytest.raises(ValueError, match="behind"):
        cam.project(np.array([0.0, 0.0, 2.0]))


def test_fov_formulas():
    # A 3:2 image is the 35 mm frame's shape: equivalent focal f sees 2 atan(18 / f) across.
    for f in (13.0, 26.0, 50.0):
        assert fov_from_35mm_equivalent(f, 3000, 2000) == pytest.approx(2 * math.atan(18.0 / f), rel=1e-12)
        fov = fov_from_35mm_equivalent(f, 4000, 3000)
        assert focal_35mm_equivalent(fov, 4000, 3000) == pytest.approx(f, rel=1e-12)
    assert fov_from_focal_length(4.0, 8.0) == pytest.approx(math.pi / 2)
    with pytest.raises(ValueError):
        fov_from_focal_length(0.0, 5.0)


def test_bad_cameras_are_refused():
    with pytest.raises(ValueError, match="rotation"):
        PinholeCamera((0, 0, 1), np.diag([1.0, 1.0, -1.0]), 10, 10, FOV)
    with pytest.raises(ValueError, match="fov_x"):
        PinholeCamera((0, 0, 1), np.eye(3), 10, 10, math.pi)
