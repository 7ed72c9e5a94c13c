"""CaptureSetup: the capture geometry of CONVENTIONS section 1 (the paper's Fig. 4, Eq. 8) and the
perturbations of its Fig. 5.

Everything is checked against the conventions' formulas or against a second, independent
construction (mirror reflection of camera rays, projection of the sample's corners into the
camera), never against stored output.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ltcrender import CaptureSetup

GEOMETRIES = [
    {},  # the defaults: l = 1, h = 1, delta = 0.1, s = l/2
    {"l": 2.0, "h": 1.5, "delta": 0.3},
    {"l": 0.7, "h": 0.4, "delta": 0.0},
]


def screen_rectangle(setup: CaptureSetup) -> tuple[float, float, float, float]:
    """(x0, x1, y0, y1) of the untilted screen from CONVENTIONS section 1 (not from the class)."""
    xc = -(setup.delta / 2 + setup.l / 4)
    return xc + setup.delta, xc + setup.delta + setup.l, -setup.l / 2, setup.l / 2


def mirror_hit(setup: CaptureSetup, points: np.ndarray) -> np.ndarray:
    """Where the camera's view ray to each point, reflected about +z at that point, meets the
    plane z = h (the screen's plane)."""
    cam = setup.camera_position()
    d = points - cam
    r = d * np.array([1.0, 1.0, -1.0])  # mirror about the sample's normal +z
    t = (setup.h - points[..., 2]) / r[..., 2]
    return points + t[..., None] * r


def on_screen(setup: CaptureSetup, hits: np.ndarray, tol: float = 1e-12) -> np.ndarray:
    x0, x1, y0, y1 = screen_rectangle(setup)
    x, y = hits[..., 0], hits[..., 1]
    return (x >= x0 - tol) & (x <= x1 + tol) & (y >= y0 - tol) & (y <= y1 + tol)


def polygon_normal(corners: np.ndarray) -> np.ndarray:
    """Unit normal of a planar quad by Newell's method (sum of consecutive cross products)."""
    n = sum(np.cross(corners[i], corners[(i + 1) % 4]) for i in range(4))
    return n / np.linalg.norm(n)


# ------------------------------------------------------------------------------ defaults

def test_defaults_and_attributes():
    setup = CaptureSetup()
    assert (setup.l, setup.h, setup.delta) == (1.0, 1.0, 0.1)
    assert setup.s == 0.5  # s=None resolves to l/2, a number
    assert setup.light_shift == (0.0, 0.0) and setup.light_tilt == (0.0, 0.0)
    assert setup.intensity == 1.0
    custom = CaptureSetup(l=2.0, h=3.0, delta=0.2, s=None, light_shift=(0.1, -0.2), light_tilt=(0.03, 0.04),
                          intensity=1.5)
    assert (custom.l, custom.h, custom.delta, custom.s) == (2.0, 3.0, 0.2, 1.0)
    assert custom.light_shift == (0.1, -0.2) and custom.light_tilt == (0.03, 0.04)
    assert custom.intensity == 1.5
    assert CaptureSetup(l=2.0, s=0.3).s == 0.3  # an explicit s is kept
    assert isinstance(custom.s, float)


@pytest.mark.parametrize("kw", GEOMETRIES)
def test_camera_position(kw):
    setup = CaptureSetup(**kw)
    np.testing.assert_allclose(setup.camera_position(), [-(setup.delta / 2 + setup.l / 4), 0.0, setup.h],
                               rtol=0, atol=1e-15)
    assert setup.camera_position().shape == (3,)


@pytest.mark.parametrize("kw", GEOMETRIES)
def test_light_corners_untilted(kw):
    setup = CaptureSetup(**kw)
    c = setup.light_corners()
    assert c.shape == (4, 3)
    x0, x1, y0, y1 = screen_rectangle(setup)
    # pattern order: (row 0, col 0) = (-x, +y), (row 0, col W) = (+x, +y), then (+x, -y), (-x, -y)
    expected = np.array([[x0, y1, setup.h], [x1, y1, setup.h], [x1, y0, setup.h], [x0, y0, setup.h]])
    np.testing.assert_allclose(c, expected, rtol=0, atol=1e-14)


@pytest.mark.parametrize("kw", GEOMETRIES + [{"light_tilt": (0.2, -0.3), "light_shift": (0.1, 0.05)}])
def test_light_corners_counter_clockwise_seen_from_sample(kw):
    """Seen from below (the sample), the corners run counter-clockwise: the cross product of
    consecutive edges points down, towards the sample, and the winding is the same at every
    corner (a convex quad)."""
    c = CaptureSetup(**kw).light_corners()
    for i in range(4):
        e0 = c[(i + 1) % 4] - c[i]
        e1 = c[(i + 2) % 4] - c[(i + 1) % 4]
        cross = np.cross(e0, e1)
        assert cross[2] < 0, f"corner {i}: edge cross product {cross} does not point down"
    # and from every sample point the solid-angle orientation agrees: the triple product of the
    # corner directions seen from a sample point is negative for a counter-clockwise (seen from
    # below) polygon whose normal points towards that point
    for p in CaptureSetup(**kw).surface_points(3, 3).reshape(-1, 3):
        r = c - p
        assert np.dot(np.cross(r[0], r[1]), r[2]) < 0


@pytest.mark.parametrize("hw", [(1, 1), (3, 5), (4, 4), (7, 2)])
def test_surface_points(hw):
    h, w = hw
    setup = CaptureSetup(l=1.3, s=0.4)
    p = setup.surface_points(h, w)
    assert p.shape == (h, w, 3)
    for i in range(h):
        for j in range(w):  # CONVENTIONS section 2, written out per pixel
            x = (-0.5 + (j + 0.5) / w) * setup.s
            y = (0.5 - (i + 0.5) / h) * setup.s
            np.testing.assert_allclose(p[i, j], [x, y, 0.0], rtol=0, atol=1e-15)
    # row 0 is the +y edge, column 0 the -x edge; the pixel centres span the sample symmetrically
    assert p[0, 0, 1] >= p[-1, 0, 1] and p[0, 0, 0] <= p[0, -1, 0]
    np.testing.assert_allclose(p[..., :2].mean(axis=(0, 1)), 0.0, atol=1e-15)


# ------------------------------------------------------------------------------ mirror condition

@pytest.mark.parametrize("kw", GEOMETRIES)
def test_mirror_condition_holds_on_the_sample(kw):
    """Every point of the sample sees the screen in the mirror direction of the camera."""
    setup = CaptureSetup(**kw)
    s = setup.s
    t = np.linspace(-s / 2, s / 2, 41)  # includes the sample's edges and corners
    x, y = np.meshgrid(t, t)
    pts = np.stack([x, y, np.zeros_like(x)], -1)
    assert on_screen(setup, mirror_hit(setup, pts)).all()
    # the map texels too
    assert on_screen(setup, mirror_hit(setup, setup.surface_points(16, 16))).all()


@pytest.mark.parametrize("kw", GEOMETRIES)
def test_mirror_condition_fails_just_outside_the_sample(kw):
    """The sample of side l/2 is exactly the mirror image of the screen: points just beyond any of
    its four edges do not see the screen in the mirror direction."""
    setup = CaptureSetup(**kw)
    s, eps = setup.s, 1e-3 * setup.l
    t = np.linspace(-s / 2, s / 2, 21)
    rings = {
        "+x": np.stack([np.full_like(t, s / 2 + eps), t, 0 * t], -1),
        "-x": np.stack([np.full_like(t, -s / 2 - eps), t, 0 * t], -1),
        "+y": np.stack([t, np.full_like(t, s / 2 + eps), 0 * t], -1),
        "-y": np.stack([t, np.full_like(t, -s / 2 - eps), 0 * t], -1),
    }
    for side, pts in rings.items():
        assert not on_screen(setup, mirror_hit(setup, pts), tol=0).any(), side


def test_mirror_condition_fails_for_a_larger_sample():
    """A sample larger than l/2 (same screen and camera) is not entirely mirror-configured."""
    setup = CaptureSetup(s=0.6)
    assert not on_screen(setup, mirror_hit(setup, setup.surface_points(32, 32))).all()


# ------------------------------------------------------------------------------ Eq. 8

def corner_angles(setup: CaptureSetup) -> np.ndarray:
    """Angles (horizontal, vertical) from the camera's optical axis (-z) under which it sees the
    sample's four corners (pinhole looking straight down; x horizontal, y vertical)."""
    s, cam = setup.s, setup.camera_position()
    corners = np.array([[sx * s / 2, sy * s / 2, 0.0] for sx in (-1, 1) for sy in (-1, 1)])
    d = corners - cam
    return np.stack([np.arctan2(d[:, 0], -d[:, 2]), np.arctan2(d[:, 1], -d[:, 2])], -1)


@pytest.mark.parametrize("kw", GEOMETRIES)
def test_fov_range_horizontal_is_eq8(kw):
    setup = CaptureSetup(**kw)
    (h0, h1), _ = setup.fov_range()
    l, h, delta = setup.l, setup.h, setup.delta
    assert h0 == pytest.approx(math.atan(delta / (2 * h)), abs=1e-14)  # Eq. 8 as printed
    assert h1 == pytest.approx(math.atan((delta + l) / (2 * h)), abs=1e-14)
    a = corner_angles(setup)
    assert h0 == pytest.approx(a[:, 0].min(), abs=1e-14)
    assert h1 == pytest.approx(a[:, 0].max(), abs=1e-14)


@pytest.mark.parametrize("kw", GEOMETRIES)
def test_fov_range_vertical_is_arctan_l_over_4h(kw):
    setup = CaptureSetup(**kw)
    _, (v0, v1) = setup.fov_range()
    expected = math.atan(setup.l / (4 * setup.h))  # = arctan(s / 2h) with s = l/2
    assert v1 == pytest.approx(expected, abs=1e-14) and v0 == pytest.approx(-expected, abs=1e-14)
    a = corner_angles(setup)
    assert v0 == pytest.approx(a[:, 1].min(), abs=1e-14)
    assert v1 == pytest.approx(a[:, 1].max(), abs=1e-14)


def test_fov_range_other_sample_size():
    setup = CaptureSetup(l=1.0, h=0.8, delta=0.2, s=0.3)
    (h0, h1), (v0, v1) = setup.fov_range()
    a = corner_angles(setup)
    np.testing.assert_allclose([h0, h1, v0, v1], [a[:, 0].min(), a[:, 0].max(), a[:, 1].min(), a[:, 1].max()],
                               rtol=0, atol=1e-14)


def camera_ray_hit(setup: CaptureSetup, horizontal: float, vertical: float) -> np.ndarray:
    """The point of the sample plane z = 0 the camera sees at these angles from its axis."""
    cam = setup.camera_position()
    d = np.array([math.tan(horizontal), math.tan(vertical), -1.0])
    return cam + setup.h * d


@pytest.mark.parametrize("kw", GEOMETRIES)
def test_printed_vertical_bound_is_not_mirror_configured(kw):
    """Eq. 8 prints f_v in (-arctan(l/2h), arctan(l/2h)); a direction at 0.9 of that bound lands on
    the sample plane outside the l/2 sample, where the mirror ray misses the screen. The bound
    arctan(l/4h) is the right one: 0.9 of it is inside and mirror-configured."""
    setup = CaptureSetup(**kw)
    (h0, h1), (_, v1) = setup.fov_range()
    mid = (h0 + h1) / 2
    printed = math.atan(setup.l / (2 * setup.h))
    p = camera_ray_hit(setup, mid, 0.9 * printed)
    assert abs(p[1]) > setup.s / 2  # outside the sample
    assert not on_screen(setup, mirror_hit(setup, p[None]))[0]  # and not mirror-configured
    q = camera_ray_hit(setup, mid, 0.9 * v1)
    assert abs(q[0]) <= setup.s / 2 and abs(q[1]) <= setup.s / 2
    assert on_screen(setup, mirror_hit(setup, q[None]))[0]


# ------------------------------------------------------------------------------ perturbations

@pytest.mark.parametrize("shift", [(0.05, -0.03), (-0.2, 0.1), (0.0, 0.4)])
@pytest.mark.parametrize("tilt", [(0.0, 0.0), (0.1, -0.2)])
def test_light_shift_translates_the_corners(shift, tilt):
    base = CaptureSetup(light_tilt=tilt).light_corners()
    moved = CaptureSetup(light_shift=shift, light_tilt=tilt).light_corners()
    np.testing.assert_allclose(moved - base, np.tile([shift[0], shift[1], 0.0], (4, 1)), rtol=0, atol=1e-14)


@pytest.mark.parametrize("tilt", [(0.1, 0.0), (0.0, -0.15), (0.05, -0.08), (-0.4, 0.3)])
def test_light_tilt_rotates_about_the_screen_centre(tilt):
    flat = CaptureSetup(l=1.2)
    tilted = CaptureSetup(l=1.2, light_tilt=tilt)
    c0, c = flat.light_corners(), tilted.light_corners()
    # centre fixed
    np.testing.assert_allclose(c.mean(0), c0.mean(0), rtol=0, atol=1e-14)
    # a rigid motion: edge lengths l, diagonals l sqrt 2, right angles
    for i in range(4):
        e = c[(i + 1) % 4] - c[i]
        assert np.linalg.norm(e) == pytest.approx(1.2, abs=1e-14)
        assert np.dot(e, c[(i + 2) % 4] - c[(i + 1) % 4]) == pytest.approx(0.0, abs=1e-14)
    assert np.linalg.norm(c[2] - c[0]) == pytest.approx(1.2 * math.sqrt(2), abs=1e-14)
    # the normal is tilted away from -z by the two angles: cos = cos(tx) cos(ty), whichever order
    n = polygon_normal(c)  # Newell normal of the corners (points to the sample: they run CCW from below)
    assert n[2] < 0
    assert -n[2] == pytest.approx(math.cos(tilt[0]) * math.cos(tilt[1]), abs=1e-14)
    np.testing.assert_allclose(n, tilted.light_normal(), rtol=0, atol=1e-14)


@pytest.mark.parametrize("angle", [0.1, -0.25])
def test_single_axis_tilts(angle):
    """Right-handed rotations: about x, the screen's +y edge rises by (l/2) sin(angle) and the x
    edges keep their direction; about y, the +x edge drops by (l/2) sin(angle)."""
    l, h = 1.0, 1.0
    cx = CaptureSetup(light_tilt=(angle, 0.0))
    c = cx.light_corners()
    np.testing.assert_allclose(c[1] - c[0], [l, 0, 0], atol=1e-14)  # the +y edge keeps its direction
    np.testing.assert_allclose(c[[0, 1], 2], h + l / 2 * math.sin(angle), atol=1e-14)
    np.testing.assert_allclose(c[[2, 3], 2], h - l / 2 * math.sin(angle), atol=1e-14)
    np.testing.assert_allclose(polygon_normal(c), [0, math.sin(angle), -math.cos(angle)], atol=1e-14)
    cy = CaptureSetup(light_tilt=(0.0, angle))
    c = cy.light_corners()
    np.testing.assert_allclose(c[2] - c[1], [0, -l, 0], atol=1e-14)
    np.testing.assert_allclose(c[[1, 2], 2], h - l / 2 * math.sin(angle), atol=1e-14)
    np.testing.assert_allclose(c[[0, 3], 2], h + l / 2 * math.sin(angle), atol=1e-14)
    np.testing.assert_allclose(polygon_normal(c), [-math.sin(angle), 0, -math.cos(angle)], atol=1e-14)


def rodrigues(axis: np.ndarray, angle: float) -> np.ndarray:
    """Right-handed rotation matrix about a unit axis (Rodrigues' formula)."""
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k


@pytest.mark.parametrize("tilt", [(0.05, -0.08), (0.3, 0.4), (-0.2, 0.25)])
def test_light_tilt_order(tilt):
    """The order of the two tilts (CONVENTIONS section 7 leaves it open; ltcrender.geometry
    documents it): first about the screen's x axis, then about the (fixed) y axis through the
    centre. The other order differs at second order in the angles, which this resolves."""
    setup = CaptureSetup(light_tilt=tilt)
    flat = CaptureSetup().light_corners()
    centre = flat.mean(0)
    r = rodrigues(np.array([0.0, 1.0, 0.0]), tilt[1]) @ rodrigues(np.array([1.0, 0.0, 0.0]), tilt[0])
    np.testing.assert_allclose(setup.light_corners(), centre + (flat - centre) @ r.T, rtol=0, atol=1e-14)
    other = rodrigues(np.array([1.0, 0.0, 0.0]), tilt[0]) @ rodrigues(np.array([0.0, 1.0, 0.0]), tilt[1])
    assert np.abs(setup.light_corners() - (centre + (flat - centre) @ other.T)).max() > 1e-4


def test_intensity_and_perturbations_leave_camera_and_sample_alone():
    a = CaptureSetup()
    b = CaptureSetup(light_shift=(0.1, 0.2), light_tilt=(0.1, 0.1), intensity=2.0)
    np.testing.assert_array_equal(a.camera_position(), b.camera_position())
    np.testing.assert_array_equal(a.surface_points(4, 4), b.surface_points(4, 4))
    np.testing.assert_array_equal(CaptureSetup(intensity=3.0).light_corners(), a.light_corners())


# ------------------------------------------------------------------------------ invalid values

@pytest.mark.parametrize("kw, name", [
    ({"l": 0.0}, "l"), ({"l": -1.0}, "l"), ({"l": math.nan}, "l"), ({"h": 0.0}, "h"), ({"h": math.inf}, "h"),
    ({"s": 0.0}, "s"), ({"s": -0.2}, "s"), ({"intensity": 0.0}, "intensity"), ({"intensity": -1.0}, "intensity"),
    ({"delta": -0.01}, "delta"), ({"delta": math.nan}, "delta"),
    ({"light_shift": (0.1, 0.2, 0.3)}, "light_shift"), ({"light_tilt": (0.1,)}, "light_tilt"),
    ({"light_shift": (math.nan, 0.0)}, "light_shift"), ({"light_tilt": (0.0, math.inf)}, "light_tilt"),
    ({"light_tilt": (math.pi / 2, 0.0)}, "light_tilt"), ({"light_tilt": (0.0, -2.0)}, "light_tilt"),
])
def test_invalid_values_raise(kw, name):
    with pytest.raises(ValueError, match=name):
        CaptureSetup(**kw)
