"""The brute-force reference renderer of Eq. 1 and the point-light baseline (ltcrender/exact.py).

Checked against: an independent numpy integration (BRDF from ltcrender.validation), the analytic
form factor of a parallel rectangle, a hand computation of one point-lit pixel, the kernel's own
one-sample-at-a-time form through brdf_cos, linearity in the pattern and its convergence in the
supersampling; plus the input checks.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from ltcrender.exact import (
    auto_supersample,
    compose_exact_parts,
    render_exact,
    render_exact_adaptive,
    render_exact_parts,
    render_exact_scalar,
    render_point_light,
)
from ltcrender.geometry import CaptureSetup
from ltcrender.validation import ALPHA_MIN, ggx_spec_cos

SETUPS = {
    "default": CaptureSetup(),
    "perturbed": CaptureSetup(l=1.2, h=0.8, delta=0.15, light_shift=(0.1, -0.05), light_tilt=(0.2, -0.3),
                              intensity=1.7),
}


def random_svbrdf(batch: int, height: int, width: int, seed: int, max_tilt: float = 0.6,
                  roughness: tuple[float, float] = (0.0, 1.0)) -> torch.Tensor:
    """[B, 10, H, W] float64: random tilted unit normals and random albedos and roughness."""
    rng = np.random.default_rng(seed)
    n = np.concatenate([rng.normal(0, max_tilt, (batch, 2, height, width)), np.ones((batch, 1, height, width))], 1)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    kd = rng.uniform(0, 1, (batch, 3, height, width))
    r = rng.uniform(*roughness, (batch, 1, height, width))
    ks = rng.uniform(0, 1, (batch, 3, height, width))
    return torch.from_numpy(np.concatenate([n, kd, r, ks], 1))


def flat_svbrdf(height: int, width: int, kd: float, ks: float, r: float) -> torch.Tensor:
    s = torch.zeros(1, 10, height, width, dtype=torch.float64)
    s[:, 2] = 1
    s[:, 3:6] = kd
    s[:, 6] = r
    s[:, 7:10] = ks
    return s


def numpy_exact(svbrdf: torch.Tensor, pattern: torch.Tensor, setup: CaptureSetup, ss: int) -> np.ndarray:
    """Eq. 1 summed over the same screen samples, in numpy float64, sharing no code with the kernel."""
    maps = svbrdf.numpy().astype(np.float64)
    pat = pattern.numpy().astype(np.float64)
    batch, _, height, width = maps.shape
    _, hp, wp = pat.shape
    corners = setup.light_corners()
    c0, e1, e2 = corners[0], corners[1] - corners[0], corners[3] - corners[0]
    n_light = setup.light_normal()
    u = (np.arange(wp * ss) + 0.5) / (wp * ss)
    w = (np.arange(hp * ss) + 0.5) / (hp * ss)
    samples = (c0 + w[:, None, None] * e2 + u[None, :, None] * e1).reshape(-1, 3)  # [I, J] row-major
    radiance = setup.intensity * np.repeat(np.repeat(pat, ss, axis=1), ss, axis=2).reshape(3, -1)
    d_area = np.linalg.norm(np.cross(e1, e2)) / (hp * wp * ss * ss)
    points = setup.surface_points(height, width)
    camera = setup.camera_position()
    out = np.zeros((batch, 3, height, width))
    for b in range(batch):
        for i in range(height):
            for j in range(width):
                x = points[i, j]
                n = maps[b, 0:3, i, j]
                kd, r, ks = maps[b, 3:6, i, j], maps[b, 6, i, j], maps[b, 7:10, i, j]
                d = samples - x
                dist = np.linalg.norm(d, axis=1)
                l = d / dist[:, None]
                cos_light = np.maximum(-(l @ n_light), 0)
                v = (camera - x) / np.linalg.norm(camera - x)
                # local frame with the normal along +z
                a = np.array([1.0, 0, 0]) if abs(n[0]) < 0.9 else np.array([0, 1.0, 0])
                t = np.cross(a, n)
                t /= np.linalg.norm(t)
                frame = np.stack([t, np.cross(n, t), n])
                v_loc, l_loc = frame @ v, l @ frame.T
                alpha = max(r * r, ALPHA_MIN)
                lit = (l_loc[:, 2] > 0) & (v_loc[2] > 0)
                geometry = cos_light / dist**2 * d_area
                for c in range(3):
                    f_cos = ggx_spec_cos(v_loc, l_loc, alpha, f0=ks[c]) + np.where(lit, kd[c] / np.pi * l_loc[:, 2], 0)
                    out[b, c, i, j] = np.sum(f_cos * radiance[c] * geometry)
    return out


def rel_err(a, b) -> float:
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


# ------------------------------------------------------------------------------ against numpy
@pytest.mark.parametrize("setup_name", list(SETUPS))
@pytest.mark.parametrize("ss", [1, 3])
def test_matches_numpy_integration_double(setup_name, ss):
    setup = SETUPS[setup_name]
    svbrdf = random_svbrdf(2, 4, 5, seed=ss)
    svbrdf[0, 6, 0, 0] = 0.0  # alpha clamped to ALPHA_MIN
    pattern = torch.from_numpy(np.random.default_rng(7).uniform(0, 1, (3, 8, 6)))
    ours = render_exact(svbrdf, pattern, setup, supersample=ss, precision="double")
    ref = numpy_exact(svbrdf, pattern, setup, ss)
    assert ours.shape == (2, 3, 4, 5) and ours.dtype == torch.float64
    assert np.mean(ref > 0) > 0.9  # nearly every pixel lit (a few face away from the camera)
    assert np.all(np.abs(ours.numpy() - ref) <= 1e-6 * ref)  # relative 1e-6, and black where ref is


def test_float_matches_double():
    svbrdf = random_svbrdf(1, 4, 4, seed=3).float()
    pattern = torch.rand(3, 16, 16, generator=torch.Generator().manual_seed(0))
    f = render_exact(svbrdf, pattern, supersample=2)
    d = render_exact(svbrdf, pattern, supersample=2, precision="double")
    assert f.dtype == torch.float32
    assert rel_err(f, d) < 1e-4


def test_vector_kernel_equals_brdf_cos_form():
    """The kernel's vector form (BRDF taken apart, sums reordered) equals one brdf_cos per sample."""
    setup = SETUPS["perturbed"]
    svbrdf = random_svbrdf(1, 3, 5, seed=11, max_tilt=1.5)  # strongly tilted: samples below the horizon
    pattern = torch.from_numpy(np.random.default_rng(2).uniform(0, 1, (3, 5, 7)))
    for ss in (1, 2, 3):
        vec = render_exact(svbrdf, pattern, setup, supersample=ss, precision="double")
        scalar = render_exact_scalar(svbrdf, pattern, setup, supersample=ss, precision="double")
        assert rel_err(vec, scalar) < 1e-12


def test_batch_items_are_independent():
    svbrdf = random_svbrdf(3, 4, 4, seed=5).float()
    pattern = torch.rand(3, 8, 8, generator=torch.Generator().manual_seed(1))
    whole = render_exact(svbrdf, pattern, supersample=1)
    for b in range(3):
        assert torch.equal(render_exact(svbrdf[b : b + 1], pattern, supersample=1)[0], whole[b])
    assert not torch.allclose(whole[0], whole[1])


# ------------------------------------------------------------------------------ form factor
def corner_form_factor(x: float, y: float, h: float) -> float:
    """Form factor from a point to the rectangle [0, x] x [0, y] at height h above it (odd in x, y)."""
    ax, ay = math.hypot(x, h), math.hypot(y, h)
    return (x / ax * math.atan(y / ax) + y / ay * math.atan(x / ay)) / (2 * math.pi)


def rectangle_form_factor(px: float, py: float, x0: float, x1: float, y0: float, y1: float, h: float) -> float:
    """Point (px, py, 0) facing +z to the rectangle [x0, x1] x [y0, y1] in the plane z = h."""
    f = corner_form_factor
    return (f(x1 - px, y1 - py, h) - f(x0 - px, y1 - py, h) - f(x1 - px, y0 - py, h)
            + f(x0 - px, y0 - py, h))


def test_corner_form_factor_limits():
    # an infinite plane fills the hemisphere: the form factor is 1
    assert rectangle_form_factor(0, 0, -1e6, 1e6, -1e6, 1e6, 1.0) == pytest.approx(1.0, abs=1e-5)
    # a small patch straight above: dA cos cos / (pi d^2)
    eps = 1e-3
    assert rectangle_form_factor(0, 0, -eps, eps, -eps, eps, 2.0) == pytest.approx(4 * eps * eps / (4 * math.pi),
                                                                                  rel=1e-5)


@pytest.mark.parametrize("precision", ["float", "double"])
def test_lambertian_under_constant_screen_is_the_form_factor(precision):
    setup = CaptureSetup(intensity=2.0)
    ones = torch.ones(3, 16, 16, dtype=torch.float64)
    white = render_exact(flat_svbrdf(4, 4, kd=1.0, ks=0.0, r=0.5), ones, setup, supersample=4, precision=precision)
    fresnel_only = render_exact(flat_svbrdf(4, 4, kd=0.0, ks=0.0, r=0.5), ones, setup, supersample=4,
                                precision=precision)
    diffuse = (white - fresnel_only).double().numpy()  # ks = 0 still reflects Schlick's (1 - v.h)^5
    corners = setup.light_corners()
    x0, x1 = corners[:, 0].min(), corners[:, 0].max()
    y0, y1 = corners[:, 1].min(), corners[:, 1].max()
    points = setup.surface_points(4, 4)
    for i in range(4):
        for j in range(4):
            ff = rectangle_form_factor(points[i, j, 0], points[i, j, 1], x0, x1, y0, y1, setup.h)
            # radiance out = kd / pi * E, E = pi L FF  ->  kd L FF, L = intensity * 1
            expected = 1.0 * setup.intensity * ff
            assert np.allclose(diffuse[0, :, i, j], expected, rtol=1e-3), (i, j, diffuse[0, :, i, j], expected)
    assert np.all(fresnel_only.numpy() > 0) and np.all(fresnel_only.numpy() < 0.1 * white.numpy())


# ------------------------------------------------------------------------------ convergence
CONVERGENCE_TOLERANCE = 2e-3  # relative change of the brightest pixel between SS = 4 and SS = 8


def test_supersampling_converges_for_glossy_material():
    svbrdf = flat_svbrdf(6, 6, kd=0.1, ks=0.9, r=0.1)
    pattern = torch.rand(3, 64, 64, generator=torch.Generator().manual_seed(3))
    renders = {ss: render_exact(svbrdf, pattern, supersample=ss, precision="double").numpy() for ss in (1, 4, 8)}
    assert rel_err(renders[4], renders[8]) < CONVERGENCE_TOLERANCE
    # and SS = 1 is visibly worse at this pattern resolution: the test can tell converged from not
    assert rel_err(renders[1], renders[8]) > rel_err(renders[4], renders[8])


def test_auto_supersample_rule():
    pattern_shape = (3, 256, 256)
    assert auto_supersample(flat_svbrdf(8, 8, 0.5, 0.5, 0.2), pattern_shape) == 1
    assert auto_supersample(flat_svbrdf(8, 8, 0.5, 0.5, 0.1), pattern_shape) == 2
    assert auto_supersample(flat_svbrdf(8, 8, 0.5, 0.5, 0.05), pattern_shape) == 5
    assert auto_supersample(flat_svbrdf(8, 8, 0.5, 0.5, 0.0), pattern_shape) == 5  # alpha clamped
    assert auto_supersample(flat_svbrdf(8, 8, 0.5, 0.5, 0.1), (3, 8, 8)) == 8  # capped
    # the rule: ceil(3 theta / alpha), theta = texel / distance = (1/8) / 1, alpha = 0.09 -> ceil(4.17) = 5
    svbrdf = flat_svbrdf(4, 4, 0.5, 0.5, 0.3)
    pattern = torch.rand(3, 8, 8, generator=torch.Generator().manual_seed(4))
    assert auto_supersample(svbrdf, pattern.shape) == 5
    auto = render_exact(svbrdf, pattern, precision="double")
    assert torch.equal(auto, render_exact(svbrdf, pattern, supersample=5, precision="double"))
    assert not torch.equal(auto, render_exact(svbrdf, pattern, supersample=4, precision="double"))
    # a closer screen (h = 0.5) doubles theta
    assert auto_supersample(flat_svbrdf(8, 8, 0.5, 0.5, 0.1), pattern_shape, CaptureSetup(h=0.5)) == 3


# ------------------------------------------------------------------------------ point light
def hand_point_pixel(n, kd, ks, r, x, camera, light, intensity):
    """brdf * cos * I / d^2 written out from CONVENTIONS section 3 (scalar Python)."""
    def unit(a):
        length = math.sqrt(sum(c * c for c in a))
        return [c / length for c in a]

    def dot(a, b):
        return sum(p * q for p, q in zip(a, b, strict=True))

    v = unit([c - p for c, p in zip(camera, x, strict=True)])
    d = [c - p for c, p in zip(light, x, strict=True)]
    dist2 = dot(d, d)
    l = unit(d)
    h = unit([a + b for a, b in zip(v, l, strict=True)])
    alpha = max(r * r, ALPHA_MIN)
    nh, nv, nl, vh = dot(n, h), dot(n, v), dot(n, l), dot(v, h)
    D = alpha**2 / (math.pi * (nh * nh * (alpha**2 - 1) + 1) ** 2)

    def lam(c):
        return (math.sqrt(1 + alpha**2 * (1 - c * c) / (c * c)) - 1) / 2

    G = 1 / (1 + lam(nv) + lam(nl))
    out = []
    for c in range(3):
        F = ks[c] + (1 - ks[c]) * (1 - vh) ** 5
        f = kd[c] / math.pi + D * G * F / (4 * nl * nv)
        out.append(f * nl * intensity / dist2)
    return out


@pytest.mark.parametrize("precision,tol", [("float", 1e-5), ("double", 1e-12)])
def test_point_light_matches_hand_computation(precision, tol):
    setup = CaptureSetup()
    svbrdf = flat_svbrdf(4, 4, kd=0.0, ks=0.0, r=0.3)
    n = np.array([0.2, -0.1, 1.0])
    n /= np.linalg.norm(n)
    i, j = 1, 2
    svbrdf[0, 0:3, i, j] = torch.from_numpy(n)
    svbrdf[0, 3:6, i, j] = torch.tensor([0.6, 0.3, 0.1], dtype=torch.float64)
    svbrdf[0, 6, i, j] = 0.35
    svbrdf[0, 7:10, i, j] = torch.tensor([0.04, 0.5, 0.9], dtype=torch.float64)
    light = (0.3, 0.1, 0.9)
    out = render_point_light(svbrdf, light, intensity=2.5, setup=setup, precision=precision)
    assert out.dtype == (torch.float32 if precision == "float" else torch.float64)
    x = setup.surface_points(4, 4)[i, j]
    expected = hand_point_pixel(n.tolist(), [0.6, 0.3, 0.1], [0.04, 0.5, 0.9], 0.35, x.tolist(),
                                setup.camera_position().tolist(), light, 2.5)
    assert np.allclose(out[0, :, i, j].double().numpy(), expected, rtol=tol, atol=0)
    # the other (black, ks = 0) pixels only show Schlick's grazing term
    assert out[0, :, 0, 0].abs().max() < 0.1 * max(expected)


def test_point_light_below_surface_is_black():
    svbrdf = random_svbrdf(1, 3, 3, seed=1, max_tilt=0.1)
    assert torch.all(render_point_light(svbrdf, (0.0, 0.0, -0.5)) == 0)
    assert torch.all(render_point_light(svbrdf, (0.0, 0.0, 0.5)) > 0)


# ------------------------------------------------------------------------------ linearity
def test_linear_in_the_pattern():
    svbrdf = random_svbrdf(1, 4, 4, seed=9)
    gen = torch.Generator().manual_seed(5)
    p1, p2 = torch.rand(3, 12, 10, generator=gen, dtype=torch.float64), torch.rand(3, 12, 10, generator=gen,
                                                                                  dtype=torch.float64)
    a, b = 0.3, 0.6

    def render(p):
        return render_exact(svbrdf, p, supersample=2, precision="double")

    combined = render(a * p1 + b * p2)
    assert rel_err(combined, a * render(p1) + b * render(p2)) < 1e-12
    assert rel_err(render(p1), render(p2)) > 1e-3  # the patterns do matter


def test_black_screen_and_back_facing_pixels_are_black():
    svbrdf = random_svbrdf(1, 3, 3, seed=2)
    assert torch.all(render_exact(svbrdf, torch.zeros(3, 4, 4), supersample=1) == 0)
    facing_away = svbrdf.clone()
    facing_away[:, 0:3] = torch.tensor([0.0, 0.0, -1.0], dtype=torch.float64)[None, :, None, None]
    assert torch.all(render_exact(facing_away, torch.ones(3, 4, 4), supersample=1) == 0)


# ------------------------------------------------------------------------------ bad inputs
def _good():
    return flat_svbrdf(2, 2, 0.5, 0.5, 0.5), torch.full((3, 4, 4), 0.5, dtype=torch.float64)


def _bad_case(kind):
    svbrdf, pattern = _good()
    kwargs = {}
    if kind == "channels":
        svbrdf = svbrdf[:, :9]
    elif kind == "svbrdf_dims":
        svbrdf = svbrdf[0]
    elif kind == "nan":
        svbrdf[0, 4, 1, 1] = float("nan")
    elif kind == "inf":
        svbrdf[0, 6, 0, 1] = float("inf")
    elif kind == "zero_normal":
        svbrdf[0, 0:3, 0, 0] = 0
    elif kind == "long_normal":
        svbrdf[0, 2, 1, 0] = 1.01
    elif kind == "albedo":
        svbrdf[0, 8, 0, 0] = 1.5
    elif kind == "pattern_high":
        pattern[1, 2, 3] = 1.2
    elif kind == "pattern_low":
        pattern[0, 0, 0] = -0.1
    elif kind == "pattern_nan":
        pattern[2, 1, 1] = float("nan")
    elif kind == "pattern_channels":
        pattern = pattern[:2]
    elif kind == "pattern_dims":
        pattern = pattern[0]
    elif kind == "supersample_zero":
        kwargs["supersample"] = 0
    elif kind == "supersample_negative":
        kwargs["supersample"] = -2
    elif kind == "supersample_float":
        kwargs["supersample"] = 2.5
    elif kind == "precision":
        kwargs["precision"] = "half"
    elif kind == "setup":
        kwargs["setup"] = "default"
    return svbrdf, pattern, kwargs


BAD = {
    "channels": ("svbrdf", "channels"),
    "svbrdf_dims": ("svbrdf", "dimensions"),
    "nan": ("svbrdf", "NaN"),
    "inf": ("svbrdf", "inf"),
    "zero_normal": ("svbrdf", "zero length"),
    "long_normal": ("svbrdf", "unit length"),
    "albedo": ("svbrdf", "specular albedo"),
    "pattern_high": ("pattern", r"\[0, 1\]"),
    "pattern_low": ("pattern", r"\[0, 1\]"),
    "pattern_nan": ("pattern", "NaN"),
    "pattern_channels": ("pattern", "shape"),
    "pattern_dims": ("pattern", "dimensions"),
    "supersample_zero": ("supersample", "positive"),
    "supersample_negative": ("supersample", "positive"),
    "supersample_float": ("supersample", "integer"),
    "precision": ("precision", "float"),
    "setup": ("setup", "CaptureSetup"),
}


@pytest.mark.parametrize("kind", list(BAD))
def test_bad_input_raises_value_error_naming_the_argument(kind):
    svbrdf, pattern, kwargs = _bad_case(kind)
    name, what = BAD[kind]
    with pytest.raises(ValueError, match=rf"^{name}: .*{what}"):
        render_exact(svbrdf, pattern, **kwargs)


@pytest.mark.parametrize("kwargs,name", [
    ({"light_position": (0.0, 1.0)}, "light_position"),
    ({"light_position": (0.0, float("nan"), 1.0)}, "light_position"),
    ({"light_position": (0.0, 0.0, 1.0), "intensity": -1.0}, "intensity"),
    ({"light_position": (0.0, 0.0, 1.0), "intensity": float("inf")}, "intensity"),
    ({"light_position": (0.0, 0.0, 1.0), "precision": "single"}, "precision"),
])
def test_point_light_bad_input(kwargs, name):
    svbrdf, _ = _good()
    with pytest.raises(ValueError, match=rf"^{name}: "):
        render_point_light(svbrdf, **kwargs)
    svbrdf[0, 0:3, 0, 0] = 0
    with pytest.raises(ValueError, match=r"^svbrdf: .*zero length"):
        render_point_light(svbrdf, (0.0, 0.0, 1.0))


def test_explicit_world_points_are_used_per_texel():
    # Flipping the maps and their world points together flips the image: each texel is shaded at
    # the point it is given, not at its place in the map grid.
    from reconstruct import procedural

    setup = CaptureSetup()
    maps = procedural.generate(5, 16)[None]
    pattern = torch.rand(3, 8, 8, generator=torch.Generator().manual_seed(0))
    points = setup.surface_points(16, 16)
    plain = render_exact(maps, pattern, setup, supersample=1)
    flipped = render_exact(maps.flip(-2), pattern, setup, supersample=1, points=points[::-1].copy())
    torch.testing.assert_close(flipped.flip(-2), plain, rtol=1e-5, atol=1e-7)
    assert not torch.allclose(render_exact(maps.flip(-2), pattern, setup, supersample=1).flip(-2), plain)
    with pytest.raises(ValueError, match="points"):
        render_exact(maps, pattern, setup, points=points[:8])


# ------------------------------------------------------------------------------ the albedo parts
@pytest.mark.parametrize("precision", ["double", "float"])
def test_parts_give_the_exact_render_of_any_albedos_over_the_same_normals_and_roughness(precision):
    setup = SETUPS["perturbed"]
    pattern = torch.rand(3, 6, 5, generator=torch.Generator().manual_seed(4), dtype=torch.float64)
    maps = random_svbrdf(2, 5, 6, seed=11)
    other = random_svbrdf(2, 5, 6, seed=12)  # albedos of other materials
    parts = render_exact_parts(maps, pattern, setup, supersample=2, precision=precision)
    assert parts.shape == (2, 9, 5, 6)
    tol = 1e-12 if precision == "double" else 2e-6
    # the maps' own albedos: render_exact's image
    own = compose_exact_parts(parts, maps[:, 3:6].to(parts.dtype), maps[:, 7:10].to(parts.dtype))
    assert rel_err(own, render_exact(maps, pattern, setup, supersample=2, precision=precision)) < tol
    # other albedos over the same normals and roughness: the direct render of those maps, and the
    # numpy integration that shares no code with the kernel
    recoloured = maps.clone()
    recoloured[:, 3:6], recoloured[:, 7:10] = other[:, 3:6], other[:, 7:10]
    composed = compose_exact_parts(parts, other[:, 3:6].to(parts.dtype), other[:, 7:10].to(parts.dtype))
    assert rel_err(composed, render_exact(recoloured, pattern, setup, supersample=2, precision=precision)) < tol
    if precision == "double":
        assert rel_err(composed, numpy_exact(recoloured, pattern, setup, 2)) < 1e-10
    # the parts are what they say: P_d the image of a white Lambertian with no specular lobe's
    # Fresnel share, P_b the image of black albedos
    black = maps.clone()
    black[:, 3:6], black[:, 7:10] = 0, 0
    assert rel_err(parts[:, 6:9], render_exact(black, pattern, setup, supersample=2, precision=precision)) < tol
    assert (parts[:, 0:3] >= 0).all() and (parts[:, 6:9] >= 0).all()


def test_parts_refuse_mismatched_albedos():
    parts = torch.zeros(1, 9, 4, 4)
    with pytest.raises(ValueError, match="albedos"):
        compose_exact_parts(parts, torch.zeros(1, 3, 4, 4), torch.zeros(1, 3, 4, 5))
    with pytest.raises(ValueError, match="parts"):
        compose_exact_parts(torch.zeros(1, 3, 4, 4), torch.zeros(1, 3, 4, 4), torch.zeros(1, 3, 4, 4))


# ------------------------------------------------------------------------------ the adaptive form
def test_adaptive_render_matches_a_fine_reference_on_rough_texels_and_equals_the_fixed_rule_on_glossy_ones():
    setup = SETUPS["default"]
    pattern = torch.rand(3, 128, 128, generator=torch.Generator().manual_seed(5), dtype=torch.float64)
    maps = random_svbrdf(1, 6, 6, seed=21, roughness=(0.3, 1.0))
    fine = render_exact(maps, pattern, setup, supersample=3, precision="double")
    for level, tol in ((1, 2e-4), (3, 1e-3)):
        adaptive = render_exact_adaptive(maps, pattern, setup, supersample=1, precision="double", max_level=level)
        assert rel_err(adaptive, fine) < tol
    # blocks evaluated at their centres instead of each channel's centroid would be off by the
    # pattern's first moment inside them: a colour checker at the texel scale shows it
    checker = torch.zeros(3, 128, 128, dtype=torch.float64)
    checker[0, 0::2, 0::2] = 1
    checker[1, 1::2, 1::2] = 1
    checker[2, 0::2, 1::2] = 1
    fine = render_exact(maps, checker, setup, supersample=3, precision="double")
    assert rel_err(render_exact_adaptive(maps, checker, setup, supersample=1, precision="double"), fine) < 1e-3
    # glossy texels: the fixed rule's samples near the mirror direction, coarser blocks away from it,
    # against the fixed rule at the same supersampling everywhere
    glossy = random_svbrdf(1, 6, 6, seed=22, roughness=(0.0, 0.1))
    fixed = render_exact(glossy, pattern, setup, supersample=2, precision="double")
    assert rel_err(render_exact_adaptive(glossy, pattern, setup, supersample=2, precision="double"), fixed) < 1e-3
    # max_level 0: the fixed rule everywhere
    torch.testing.assert_close(render_exact_adaptive(maps, pattern, setup, supersample=2, precision="double",
                                                     max_level=0),
                               render_exact(maps, pattern, setup, supersample=2, precision="double"),
                               rtol=1e-12, atol=0)


def test_adaptive_parts_compose_to_the_adaptive_render():
    setup = SETUPS["perturbed"]
    pattern = torch.rand(3, 64, 64, generator=torch.Generator().manual_seed(6))
    maps = random_svbrdf(2, 5, 5, seed=23).float()
    parts = render_exact_adaptive(maps, pattern, setup, parts=True)
    assert parts.shape == (2, 9, 5, 5)
    image = render_exact_adaptive(maps, pattern, setup)
    assert rel_err(compose_exact_parts(parts, maps[:, 3:6], maps[:, 7:10]), image) < 2e-6
    with pytest.raises(ValueError, match="max_level"):
        render_exact_adaptive(maps, pattern, setup, max_level=-1)
