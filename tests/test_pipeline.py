"""svbrdf-run's pipeline: geometry from the user's lengths, the camera recovered from a homography."""

import math

import numpy as np
import pytest

from ltcrender import CaptureSetup
from reconstruct.camera import PinholeCamera
from reconstruct.pipeline import RunOptions, camera_from_homography, capture_setup


class _Model:
    setup = CaptureSetup()


@pytest.mark.parametrize("yaw,tilt", [(0.0, (0.0, 0.0)), (0.5, (0.12, -0.08)), (3.0, (-0.1, 0.2))])
def test_camera_position_is_recovered_from_the_sample_homography(yaw, tilt):
    setup = CaptureSetup(l=2.0, h=1.7, delta=0.2)
    camera = PinholeCamera.looking_down(setup, 1200, 900, math.radians(65), yaw=yaw, tilt=tilt)
    homography = camera.plane_homography() @ np.diag([setup.s, setup.s, 1.0])
    found = camera_from_homography(homography * -3.7, 1200, 900, math.radians(65))  # any scale, any sign
    np.testing.assert_allclose(found * setup.s, setup.camera_position(), atol=1e-9)


def test_capture_setup_scales_the_models_geometry_to_the_users_screen():
    setup = capture_setup(_Model(), RunOptions(screen=20.0))
    assert (setup.l, setup.h, setup.delta, setup.s) == pytest.approx((20.0, 20.0, 2.0, 10.0))
    assert setup.same_geometry(CaptureSetup())
    other = capture_setup(_Model(), RunOptions(screen=20.0, distance=30.0))
    assert not other.same_geometry(CaptureSetup())


def test_paper_mean_reads_the_frames_white_paper_only():
    from reconstruct.markers import INK_ALBEDO, PAPER_ALBEDO, FrameLayout, frame_albedo
    from reconstruct.pipeline import paper_mean

    layout = FrameLayout()
    ppu = 200.0
    albedo = frame_albedo(layout, ppu)
    o = layout.outer_half
    # Normalised (x, y) -> pixel of this image: column 0 at x = -o, row 0 at y = +o.
    homography = np.array([[ppu, 0.0, o * ppu], [0.0, -ppu, o * ppu], [0.0, 0.0, 1.0]])
    tint = np.array([1.0, 0.8, 0.5], np.float32)
    image = albedo[..., :3] * tint + (1 - albedo[..., 3:]) * 0.3  # grey table in the opening
    np.testing.assert_allclose(paper_mean(image, homography), PAPER_ALBEDO * tint, rtol=1e-5)
    assert INK_ALBEDO < PAPER_ALBEDO
