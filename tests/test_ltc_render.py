"""The OpenCL LTC renderer (kernels/ltc_render.cl through ltcrender.render) against the torch
oracle (ltcrender.torch_ltc.render_torch), against analytic results, and against its own
algebra: it is linear in the pattern, so its gradient must be the exact adjoint and central
differences must be exact; two backward passes must agree bitwise; and the diffuse-gradient
truncation of the paper must cut exactly the diffuse term. Bad inputs raise ValueError naming
the argument and the problem.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from ltcrender import CaptureSetup, render
from ltcrender.ltc import LTCOptions
from ltcrender.torch_ltc import render_torch
from reconstruct.procedural import generate, generate_batch

FORWARD_TOL = 1e-4  # max abs error / max abs value, float build
BACKWARD_TOL = 1e-3
PERTURBED = CaptureSetup(light_shift=(0.05, -0.03), light_tilt=(0.05, -0.08), intensity=1.3)
OTHER_GEOMETRY = CaptureSetup(l=1.5, h=0.7, delta=0.25)


# ------------------------------------------------------------------------------ inputs

def make_pattern(kind: str, hp: int, wp: int, seed: int = 0, dtype=torch.float32) -> torch.Tensor:
    """Test patterns [3, Hp, Wp] in [0, 1]."""
    g = np.random.default_rng(seed)
    y, x = np.meshgrid((np.arange(hp) + 0.5) / hp, (np.arange(wp) + 0.5) / wp, indexing="ij")
    if kind == "constant":
        p = np.broadcast_to(np.array([0.6, 0.3, 0.9])[:, None, None], (3, hp, wp))
    elif kind == "gradient":  # smooth RGB gradient
        p = np.stack([x, 1 - y, 0.5 * (x + y)])
    elif kind == "step":  # a vertical step edge, at a different column per channel
        p = np.stack([np.where(x < f, 1.0, 0.1) for f in (0.5, 0.3, 0.7)])
    elif kind == "blocky":  # random blocks of about a quarter of the screen's side
        bh, bw = max(1, hp // 4), max(1, wp // 4)
        blocks = g.random((3, -(-hp // bh), -(-wp // bw)))
        p = np.kron(blocks, np.ones((1, bh, bw)))[:, :hp, :wp]
    elif kind == "texel":  # random per texel
        p = g.random((3, hp, wp))
    else:
        raise AssertionError(kind)
    return torch.from_numpy(np.ascontiguousarray(p)).to(dtype)


def flat_material(b: int, size: int, kd=(0.5, 0.5, 0.5), r=0.3, ks=(0.04, 0.04, 0.04), normal=(0.0, 0.0, 1.0),
                  dtype=torch.float32) -> torch.Tensor:
    n = torch.tensor(normal, dtype=torch.float64)
    n = n / n.norm()
    values = torch.cat([n, torch.tensor(kd, dtype=torch.float64), torch.tensor([r], dtype=torch.float64),
                        torch.tensor(ks, dtype=torch.float64)])
    return values[None, :, None, None].expand(b, 10, size, size).contiguous().to(dtype)


def grazing_material(size: int = 12) -> torch.Tensor:
    """A mirror-like metal whose right half leans away from the camera (normal 80 degrees towards
    +x): some of its texels face away from the view direction and must render black."""
    m = flat_material(1, size, kd=(0.02, 0.02, 0.02), r=0.08, ks=(0.9, 0.7, 0.5))
    theta = math.radians(80)
    m[0, 0, :, size // 2:] = math.sin(theta)
    m[0, 2, :, size // 2:] = math.cos(theta)
    return m


def materials(name: str) -> torch.Tensor:
    if name == "procedural":
        return generate_batch([11, 23, 1_000_000_005], 16)
    if name == "grazing":
        return grazing_material()
    if name == "small":
        return generate_batch([3], 8)
    if name == "odd":  # 13 x 11 pixels: not a multiple of the forward kernel's lanes (16 or 8)
        return generate_batch([4, 9], 13)[:, :, :, :11].contiguous()
    raise AssertionError(name)


def rel_err(a: torch.Tensor, b: torch.Tensor) -> float:
    return float((a - b).abs().max() / b.abs().max().clamp_min(1e-30))


def opencl_and_grad(svbrdf, pattern, setup, opts, weights):
    p = pattern.clone().requires_grad_(True)
    image = render(svbrdf, p, setup, options=opts)
    (grad,) = torch.autograd.grad((image * weights).sum(), p)
    return image.detach(), grad


def oracle_and_grad(svbrdf, pattern, setup, opts, weights):
    p = pattern.clone().requires_grad_(True)
    image = render_torch(svbrdf, p, setup, options=opts)
    (grad,) = torch.autograd.grad((image * weights).sum(), p)
    return image.detach(), grad


# ------------------------------------------------------------------------------ against the oracle

CASES = (
    # (materials, pattern kind, pattern size, fetch, diffuse_gradient, setup)
    [("procedural", kind, (16, 24), fetch, False, "default")
     for kind in ("constant", "gradient", "step", "blocky", "texel") for fetch in ("paper", "original", "peak")]
    + [("procedural", "blocky", (16, 24), fetch, True, "default") for fetch in ("paper", "original")]
    + [("procedural", "texel", size, "paper", dg, "default") for size, dg in (((7, 5), False), ((33, 17), True),
                                                                            ((1, 1), False), ((2, 3), True))]
    + [("procedural", "texel", (9, 13), fetch, dg, setup) for fetch in ("paper", "original")
       for setup, dg in (("perturbed", False), ("perturbed", True), ("other", False))]
    + [("grazing", kind, (12, 12), fetch, True, "default") for kind in ("gradient", "texel")
       for fetch in ("paper", "original")]
    # wide enough for the SIMD blocks of the pyramid kernels (away from the levels' borders)
    + [("odd", "texel", (20, 24), fetch, True, "perturbed") for fetch in ("paper", "original")]
    + [("procedural", "texel", (40, 72), "paper", True, "default"),
       ("procedural", "gradient", (72, 41), "original", False, "perturbed")]
)
SETUPS = {"default": CaptureSetup(), "perturbed": PERTURBED, "other": OTHER_GEOMETRY}


@pytest.mark.parametrize("mats, kind, psize, fetch, dg, setup", CASES,
                         ids=["-".join(map(str, c)).replace(" ", "") for c in CASES])
def test_forward_and_backward_match_oracle(mats, kind, psize, fetch, dg, setup):
    svbrdf = materials(mats)
    pattern = make_pattern(kind, *psize, seed=len(kind))
    opts = LTCOptions(fetch=fetch, diffuse_gradient=dg)
    weights = torch.randn(svbrdf.shape[0], 3, *svbrdf.shape[2:], generator=torch.Generator().manual_seed(7))
    image, grad = opencl_and_grad(svbrdf, pattern, SETUPS[setup], opts, weights)
    ref_image, ref_grad = oracle_and_grad(svbrdf, pattern, SETUPS[setup], opts, weights)
    assert image.shape == (svbrdf.shape[0], 3, *svbrdf.shape[2:]) and image.dtype == torch.float32
    assert torch.isfinite(image).all() and (image >= 0).all()
    assert ref_image.abs().max() > 1e-3  # a lit image, not a vacuous comparison
    assert rel_err(image, ref_image) <= FORWARD_TOL
    assert grad.shape == pattern.shape and grad.dtype == torch.float32
    assert ref_grad.abs().max() > 0
    assert rel_err(grad, ref_grad) <= BACKWARD_TOL


@pytest.mark.parametrize("fetch", ["paper", "peak"])
def test_specular_and_diffuse_lod_scales_act_on_their_own_fetch(fetch):
    svbrdf = materials("procedural")
    pattern = make_pattern("texel", 32, 32, seed=3)
    weights = torch.randn(svbrdf.shape[0], 3, *svbrdf.shape[2:], generator=torch.Generator().manual_seed(5))
    split = LTCOptions(fetch=fetch, lod_scale=0.6, lod_scale_diffuse=1.1, diffuse_gradient=True)
    image, grad = opencl_and_grad(svbrdf, pattern, CaptureSetup(), split, weights)
    ref_image, ref_grad = oracle_and_grad(svbrdf, pattern, CaptureSetup(), split, weights)
    assert rel_err(image, ref_image) <= FORWARD_TOL and rel_err(grad, ref_grad) <= BACKWARD_TOL
    # without a diffuse albedo the diffuse scale changes nothing, and the specular scale does
    no_diffuse = svbrdf.clone()
    no_diffuse[:, 3:6] = 0
    base = render(no_diffuse, pattern, options=LTCOptions(fetch=fetch, lod_scale=0.6, lod_scale_diffuse=0.6))
    assert torch.equal(render(no_diffuse, pattern, options=split), base)
    assert rel_err(render(no_diffuse, pattern, options=LTCOptions(fetch=fetch, lod_scale=1.1)), base) > 1e-3
    # with the specular term switched off by Delta, the other way round
    dark = dict(fetch=fetch, delta_b=-1e3)
    def dark_render(spec: float, diffuse: float) -> torch.Tensor:
        return render(svbrdf, pattern, options=LTCOptions(**dark, lod_scale=spec, lod_scale_diffuse=diffuse))

    base = dark_render(0.6, 0.6)
    assert torch.equal(dark_render(1.1, 0.6), base)
    assert rel_err(dark_render(0.6, 1.1), base) > 1e-3


@pytest.mark.parametrize("fetch", ["paper", "peak"])
def test_specular_lod_scale_is_linear_in_the_roughness(fetch):
    pattern = make_pattern("texel", 32, 32, seed=4)
    weights = torch.randn(2, 3, 12, 12, generator=torch.Generator().manual_seed(6))
    svbrdf = materials("procedural")[:2, :, :12, :12].contiguous()
    ramp = LTCOptions(fetch=fetch, lod_scale=1.3, lod_scale_rough=0.5, diffuse_gradient=True)
    image, grad = opencl_and_grad(svbrdf, pattern, CaptureSetup(), ramp, weights)
    ref_image, ref_grad = oracle_and_grad(svbrdf, pattern, CaptureSetup(), ramp, weights)
    assert rel_err(image, ref_image) <= FORWARD_TOL and rel_err(grad, ref_grad) <= BACKWARD_TOL
    # the end points: roughness 0 uses lod_scale only, roughness 1 lod_scale_rough only, and a
    # roughness between them the scale interpolated linearly
    no_diffuse = svbrdf.clone()
    no_diffuse[:, 3:6] = 0
    for r, same in ((0.0, dict(lod_scale=1.3, lod_scale_rough=0.2)), (1.0, dict(lod_scale=0.5, lod_scale_rough=0.5)),
                    (0.25, dict(lod_scale=1.1, lod_scale_rough=1.1))):
        at_r = no_diffuse.clone()
        at_r[:, 6] = r
        expected = render(at_r, pattern, options=LTCOptions(fetch=fetch, **same))
        assert rel_err(render(at_r, pattern, options=ramp), expected) <= FORWARD_TOL
    at_r[:, 6] = 0.6
    assert rel_err(render(at_r, pattern, options=ramp),
                   render(at_r, pattern, options=LTCOptions(fetch=fetch, lod_scale=1.3, lod_scale_rough=1.3))) > 1e-3


def test_back_facing_texels_are_black():
    svbrdf = grazing_material()
    setup = CaptureSetup()
    image = render(svbrdf, make_pattern("texel", 8, 8), setup)
    pts = torch.from_numpy(setup.surface_points(*svbrdf.shape[2:]))
    v = torch.from_numpy(setup.camera_position()) - pts
    cos_v = (svbrdf[0, 0:3].permute(1, 2, 0).double() * v).sum(-1)
    back = cos_v <= 0
    assert back.any() and (~back).any()
    assert (image[0][:, back] == 0).all()
    assert (image[0][:, ~back].sum(0) > 0).all()


@pytest.mark.parametrize("fetch", ["paper", "original", "peak"])
@pytest.mark.parametrize("setup", ["default", "perturbed"])
def test_double_build_matches_oracle_tightly(fetch, setup):
    svbrdf = materials("procedural").double()
    pattern = make_pattern("texel", 9, 13, dtype=torch.float64)
    opts = LTCOptions(fetch=fetch, diffuse_gradient=True, precision="double")
    weights = torch.randn(3, 3, 16, 16, generator=torch.Generator().manual_seed(8), dtype=torch.float64)
    image, grad = opencl_and_grad(svbrdf, pattern, SETUPS[setup], opts, weights)
    ref_image, ref_grad = oracle_and_grad(svbrdf, pattern, SETUPS[setup], opts, weights)
    assert image.dtype == torch.float64 and grad.dtype == torch.float64
    assert rel_err(image, ref_image) <= 1e-9
    assert rel_err(grad, ref_grad) <= 1e-9


@pytest.mark.parametrize("hw", [(48, 80), (37, 101)])
def test_double_build_matches_oracle_tightly_wide_pattern(hw):
    """Patterns whose levels are wide enough for the SIMD blocks of pyramid_down and
    pyramid_adjoint_parts, mixed with the one-at-a-time borders: equal to the oracle to rounding;
    maps of 13 x 11 pixels (not a multiple of the 8 lanes of the forward kernel)."""
    svbrdf = generate_batch([11, 23], 13)[:, :, :, :11].double().contiguous()
    pattern = make_pattern("texel", *hw, dtype=torch.float64)
    opts = LTCOptions(diffuse_gradient=True, precision="double")
    weights = torch.randn(2, 3, 13, 11, generator=torch.Generator().manual_seed(12), dtype=torch.float64)
    image, grad = opencl_and_grad(svbrdf, pattern, PERTURBED, opts, weights)
    ref_image, ref_grad = oracle_and_grad(svbrdf, pattern, PERTURBED, opts, weights)
    assert rel_err(image, ref_image) <= 1e-9
    assert rel_err(grad, ref_grad) <= 1e-9


# ------------------------------------------------------------------------------ linearity and gradients

def tiny_maps() -> torch.Tensor:
    """1 x 10 x 4 x 4 maps (a procedural material, every other texel)."""
    return generate(5, 8)[None, :, ::2, ::2].double().contiguous()


DOUBLE = LTCOptions(precision="double", diffuse_gradient=True)


@pytest.mark.parametrize("fetch", ["paper", "original", "peak"])
def test_gradcheck_double(fetch):
    svbrdf = tiny_maps()
    opts = LTCOptions(fetch=fetch, precision="double", diffuse_gradient=True)
    g = torch.Generator().manual_seed(9)
    pattern = (0.1 + 0.8 * torch.rand(3, 4, 4, generator=g, dtype=torch.float64)).requires_grad_(True)
    assert torch.autograd.gradcheck(lambda p: render(svbrdf, p, options=opts), (pattern,), eps=1e-6, atol=1e-9,
                                    rtol=1e-7)


@pytest.mark.parametrize("opts", [DOUBLE, LTCOptions(precision="double", fetch="original"),
                                  LTCOptions(precision="double", diffuse_gradient=False)])
@pytest.mark.parametrize("setup", ["default", "perturbed"])
def test_render_is_linear_in_pattern(opts, setup):
    svbrdf = materials("procedural").double()
    p1 = make_pattern("texel", 9, 13, seed=1, dtype=torch.float64)
    p2 = make_pattern("blocky", 9, 13, seed=2, dtype=torch.float64)
    a, b = 0.3, 0.55
    lhs = render(svbrdf, a * p1 + b * p2, SETUPS[setup], options=opts)
    rhs = a * render(svbrdf, p1, SETUPS[setup], options=opts) + b * render(svbrdf, p2, SETUPS[setup], options=opts)
    assert rel_err(lhs, rhs) <= 1e-13
    assert render(svbrdf, torch.zeros_like(p1), SETUPS[setup], options=opts).abs().max() == 0


@pytest.mark.parametrize("opts", [DOUBLE, LTCOptions(precision="double", fetch="original", diffuse_gradient=True)])
@pytest.mark.parametrize("setup", ["default", "perturbed", "other"])
def test_gradient_equals_central_differences(opts, setup):
    """For a random linear functional L(image) = <w, image>: L(render(p)) is linear in p, so
    (L(p + e d) - L(p - e d)) / 2e is exact for any e, and must equal <grad, d>; with d a basis
    vector this is every gradient entry, with d = q the adjoint identity <R^T w, q> = <w, R q>."""
    s = SETUPS[setup]
    svbrdf = materials("procedural").double()
    g = torch.Generator().manual_seed(10)
    pattern = 0.2 + 0.6 * torch.rand(3, 6, 7, generator=g, dtype=torch.float64)
    w = torch.randn(3, 3, 16, 16, generator=g, dtype=torch.float64)
    _, grad = opencl_and_grad(svbrdf, pattern, s, opts, w)

    def loss(p):
        return float((render(svbrdf, p, s, options=opts) * w).sum())

    e = 0.1
    for _ in range(3):
        d = 2 * torch.rand(pattern.shape, generator=g, dtype=torch.float64) - 1
        fd = (loss(pattern + e * d) - loss(pattern - e * d)) / (2 * e)
        assert float((grad * d).sum()) == pytest.approx(fd, rel=1e-11, abs=1e-13)
    # every entry of a corner of the pattern, one basis vector at a time
    for idx in [(0, 0, 0), (1, 2, 3), (2, 5, 6), (0, 3, 0)]:
        d = torch.zeros_like(pattern)
        d[idx] = 1
        fd = (loss(pattern + e * d) - loss(pattern - e * d)) / (2 * e)
        assert float(grad[idx]) == pytest.approx(fd, rel=1e-10, abs=1e-13)


def test_backward_is_deterministic():
    svbrdf = generate_batch([1, 2, 3, 4], 24)  # several parts in the fetch backward
    pattern = make_pattern("texel", 20, 28)
    w = torch.randn(4, 3, 24, 24, generator=torch.Generator().manual_seed(11))
    opts = LTCOptions(diffuse_gradient=True)
    image1, grad1 = opencl_and_grad(svbrdf, pattern, PERTURBED, opts, w)
    image2, grad2 = opencl_and_grad(svbrdf, pattern, PERTURBED, opts, w)
    assert torch.equal(image1, image2)
    assert torch.equal(grad1, grad2)
    assert grad1.abs().max() > 0


# ------------------------------------------------------------------------------ diffuse-gradient truncation

@pytest.mark.parametrize("precision", ["float", "double"])
def test_diffuse_gradient_truncation(precision):
    """The paper keeps the diffuse term in the image but not in the gradient. The diffuse albedo
    then cannot change the pattern gradient (bitwise), while with diffuse_gradient=True it does,
    by exactly the diffuse term's gradient (the oracle's)."""
    dtype = torch.float64 if precision == "double" else torch.float32
    pattern = make_pattern("texel", 10, 12, dtype=dtype)
    w = torch.rand(2, 3, 12, 12, generator=torch.Generator().manual_seed(12), dtype=dtype)
    dark = flat_material(2, 12, kd=(0.0, 0.0, 0.0), r=0.4, ks=(0.3, 0.5, 0.7), dtype=dtype)
    bright = flat_material(2, 12, kd=(1.0, 0.8, 0.6), r=0.4, ks=(0.3, 0.5, 0.7), dtype=dtype)
    off = LTCOptions(diffuse_gradient=False, precision=precision)
    on = LTCOptions(diffuse_gradient=True, precision=precision)
    img_dark, g_dark = opencl_and_grad(dark, pattern, CaptureSetup(), off, w)
    img_bright, g_bright = opencl_and_grad(bright, pattern, CaptureSetup(), off, w)
    assert (img_bright - img_dark).min() > 0  # the diffuse term is rendered
    assert torch.equal(g_dark, g_bright)  # but not differentiated
    _, g_bright_on = opencl_and_grad(bright, pattern, CaptureSetup(), on, w)
    _, g_dark_on = opencl_and_grad(dark, pattern, CaptureSetup(), on, w)
    diff = g_bright_on - g_dark_on
    assert diff.min() >= 0 and diff.max() > 0  # non-negative weights: the diffuse gradient adds
    _, ref_bright = oracle_and_grad(bright, pattern, CaptureSetup(), on, w)
    _, ref_dark = oracle_and_grad(dark, pattern, CaptureSetup(), on, w)
    assert rel_err(diff, ref_bright - ref_dark) <= BACKWARD_TOL


@pytest.mark.parametrize("precision", ["float", "double"])
def test_purely_diffuse_material_gets_no_gradient_when_truncated(precision):
    """A purely diffuse render: k_s = 0 still leaves Schlick's grazing Fresnel term (1 - k_s) fresnel
    in Eq. 1, so the specular lobe is also switched off through Eq. 6 (delta_b very negative:
    Delta = 0). Then diffuse_gradient=False gives exactly zero gradient, True does not."""
    dtype = torch.float64 if precision == "double" else torch.float32
    svbrdf = generate_batch([2, 7], 12).to(dtype)
    svbrdf[:, 7:10] = 0  # k_s = 0
    pattern = make_pattern("texel", 8, 8, dtype=dtype)
    w = torch.rand(2, 3, 12, 12, generator=torch.Generator().manual_seed(13), dtype=dtype)
    off = LTCOptions(diffuse_gradient=False, delta_b=-1e3, precision=precision)
    on = LTCOptions(diffuse_gradient=True, delta_b=-1e3, precision=precision)
    image, g_off = opencl_and_grad(svbrdf, pattern, CaptureSetup(), off, w)
    assert image.min() >= 0 and image.max() > 1e-3
    assert (g_off == 0).all()
    _, g_on = opencl_and_grad(svbrdf, pattern, CaptureSetup(), on, w)
    assert g_on.min() >= 0 and g_on.max() > 0
    _, ref = oracle_and_grad(svbrdf, pattern, CaptureSetup(), on, w)
    assert rel_err(g_on, ref) <= BACKWARD_TOL
    # and the fresnel term really is there without the Delta switch: ks = 0 is not "no specular"
    _, g_fresnel = opencl_and_grad(svbrdf, pattern, CaptureSetup(), LTCOptions(precision=precision), w)
    assert g_fresnel.abs().max() > 0


# ------------------------------------------------------------------------------ analytic: a parallel rectangle

def corner_form_factor(a, b, c):
    """Form factor from a differential area to a parallel rectangle [0, a] x [0, b] at distance c,
    the area's normal through the rectangle's corner (signed: odd in a and in b)."""
    x, y = a / c, b / c
    sx, sy = np.sqrt(1 + x * x), np.sqrt(1 + y * y)
    return (x / sx * np.arctan(y / sx) + y / sy * np.arctan(x / sy)) / (2 * np.pi)


def rectangle_form_factor(points: np.ndarray, x0, x1, y0, y1, c) -> np.ndarray:
    """Form factor from points of z = 0 (normal +z) to the rectangle [x0, x1] x [y0, y1] at z = c,
    by superposition of the four corner rectangles."""
    px, py = points[..., 0], points[..., 1]
    return (corner_form_factor(x1 - px, y1 - py, c) - corner_form_factor(x0 - px, y1 - py, c)
            - corner_form_factor(x1 - px, y0 - py, c) + corner_form_factor(x0 - px, y0 - py, c))


def quadrature_form_factor(point: np.ndarray, corners: np.ndarray, n: int = 400) -> float:
    """The same by midpoint quadrature over a (possibly tilted) one-sided screen:
    integral of cos(theta_p) cos(theta_l) / (pi r^2) dA, the screen emitting along its normal."""
    e1, e2 = corners[1] - corners[0], corners[3] - corners[0]
    t = (np.arange(n) + 0.5) / n
    q = corners[0] + t[:, None, None] * e1 + t[None, :, None] * e2
    normal = np.cross(e1, e2)
    area = np.linalg.norm(normal)
    normal = normal / area  # points down, towards the sample (corners counter-clockwise from below)
    r = q - point
    d2 = (r * r).sum(-1)
    cos_p = np.clip(r[..., 2], 0, None) / np.sqrt(d2)
    cos_l = np.clip(-(r @ normal), 0, None) / np.sqrt(d2)
    return float((cos_p * cos_l / (np.pi * d2)).sum() * area / n**2)


def test_form_factor_reference_is_right():
    """The closed form above against quadrature, and its limits (a quarter of the hemisphere
    under an infinite quarter plane; symmetry)."""
    setup = CaptureSetup()
    x0, x1, y0, y1 = setup.light_corners()[[0, 1], 0].tolist() + setup.light_corners()[[2, 1], 1].tolist()
    for p in setup.surface_points(3, 3).reshape(-1, 3):
        f = rectangle_form_factor(p, x0, x1, y0, y1, setup.h)
        assert f == pytest.approx(quadrature_form_factor(p, setup.light_corners()), rel=1e-5)
    assert corner_form_factor(1e9, 1e9, 1.0) == pytest.approx(0.25, abs=1e-8)
    assert corner_form_factor(-0.3, 0.7, 1.0) == pytest.approx(-corner_form_factor(0.3, 0.7, 1.0))


def diffuse_part(setup, pattern_value, precision, size=8, normal=(0.0, 0.0, 1.0)):
    """The Lambertian term of the render: render(k_d = 1) - render(k_d = 0) (the render is affine in
    k_d, and the specular term, including Schlick's grazing Fresnel, does not depend on it)."""
    dtype = torch.float64 if precision == "double" else torch.float32
    pattern = torch.full((3, 5, 7), pattern_value, dtype=dtype)
    opts = LTCOptions(precision=precision)
    white = flat_material(1, size, kd=(1.0, 1.0, 1.0), r=0.5, ks=(0.0, 0.0, 0.0), normal=normal, dtype=dtype)
    black = flat_material(1, size, kd=(0.0, 0.0, 0.0), r=0.5, ks=(0.0, 0.0, 0.0), normal=normal, dtype=dtype)
    return (render(white, pattern, setup, options=opts) - render(black, pattern, setup, options=opts)).double()


@pytest.mark.parametrize("precision, tol", [("float", 1e-5), ("double", 1e-11)])
@pytest.mark.parametrize("setup", [CaptureSetup(), CaptureSetup(light_shift=(0.1, -0.07), intensity=1.3),
                                   CaptureSetup(l=1.5, h=0.7, delta=0.25)], ids=["default", "shifted", "other"])
def test_white_lambertian_equals_rectangle_form_factor(setup, precision, tol):
    """A flat white Lambertian sample (normal +z) under a constant screen c: radiance
    = intensity * c * (form factor of the parallel rectangle), whatever the view direction."""
    c = 0.8
    image = diffuse_part(setup, c, precision)
    corners = setup.light_corners()
    x0, x1 = corners[:, 0].min(), corners[:, 0].max()
    y0, y1 = corners[:, 1].min(), corners[:, 1].max()
    pts = setup.surface_points(8, 8)
    expected = setup.intensity * c * rectangle_form_factor(pts, x0, x1, y0, y1, setup.h)
    for ch in range(3):
        np.testing.assert_allclose(image[0, ch].numpy(), expected, rtol=0, atol=tol)


def test_white_lambertian_under_tilted_screen_equals_quadrature():
    setup = CaptureSetup(light_tilt=(0.05, -0.08), light_shift=(0.02, 0.0))
    image = diffuse_part(setup, 1.0, "double", size=4)
    pts = setup.surface_points(4, 4)
    for i, j in [(0, 0), (1, 2), (3, 3), (2, 0)]:
        assert float(image[0, 1, i, j]) == pytest.approx(quadrature_form_factor(pts[i, j], setup.light_corners()),
                                                         rel=2e-5)


# ------------------------------------------------------------------------------ bad inputs

def good_maps() -> torch.Tensor:
    return materials("small")


def good_pattern() -> torch.Tensor:
    return make_pattern("texel", 4, 4)


def _with(tensor: torch.Tensor, index, value) -> torch.Tensor:
    t = tensor.clone()
    t[index] = value
    return t


BAD_INPUTS = [
    ("svbrdf channels", lambda: (good_maps()[:, :9], good_pattern()), r"svbrdf.*shape.*\[1, 9, 8, 8\]"),
    ("svbrdf 3-d", lambda: (good_maps()[0], good_pattern()), r"svbrdf.*shape"),
    ("pattern channels", lambda: (good_maps(), make_pattern("texel", 4, 4).repeat(2, 1, 1)[:4]),
     r"pattern.*shape.*\[4, 4, 4\]"),
    ("pattern 2-d", lambda: (good_maps(), good_pattern()[0]), r"pattern.*shape"),
    ("NaN in maps", lambda: (_with(good_maps(), (0, 4, 2, 3), math.nan), good_pattern()), r"svbrdf.*NaN"),
    ("inf in maps", lambda: (_with(good_maps(), (0, 6, 0, 0), math.inf), good_pattern()), r"svbrdf.*infinite"),
    ("NaN in pattern", lambda: (good_maps(), _with(good_pattern(), (1, 2, 2), math.nan)), r"pattern.*NaN"),
    ("zero normals", lambda: (_with(good_maps(), (0, slice(0, 3), 1, 1), 0.0), good_pattern()),
     r"svbrdf.*normal.*unit length"),
    ("long normals", lambda: (_with(good_maps(), (0, 2, 1, 1), 2.0), good_pattern()), r"svbrdf.*unit length"),
    ("albedo above 1", lambda: (_with(good_maps(), (0, 8, 0, 0), 1.5), good_pattern()), r"svbrdf.*\[0, 1\]"),
    ("pattern above 1", lambda: (good_maps(), _with(good_pattern(), (0, 0, 0), 1.01)), r"pattern.*\[0, 1\]"),
    ("pattern below 0", lambda: (good_maps(), _with(good_pattern(), (2, 3, 3), -0.2)), r"pattern.*\[0, 1\]"),
    ("svbrdf numpy", lambda: (good_maps().numpy(), good_pattern()), r"svbrdf.*torch\.Tensor.*ndarray"),
    ("pattern list", lambda: (good_maps(), good_pattern().tolist()), r"pattern.*torch\.Tensor.*list"),
    ("svbrdf empty", lambda: (torch.zeros(0, 10, 8, 8), good_pattern()), r"svbrdf.*empty"),
    ("pattern empty", lambda: (good_maps(), torch.zeros(3, 0, 4)), r"pattern.*(empty|shape)"),
    ("pattern integer", lambda: (good_maps(), torch.ones(3, 4, 4, dtype=torch.int64)), r"pattern.*floating"),
]


@pytest.mark.parametrize("name, make, message", BAD_INPUTS, ids=[b[0] for b in BAD_INPUTS])
def test_bad_inputs_raise(name, make, message):
    svbrdf, pattern = make()
    with pytest.raises(ValueError, match=message):
        render(svbrdf, pattern)


def test_bad_method_and_options_raise():
    with pytest.raises(ValueError, match=r"method.*'ltcx'"):
        render(good_maps(), good_pattern(), method="ltcx")
    with pytest.raises(ValueError, match=r"fetch.*'nearest'"):
        LTCOptions(fetch="nearest")
    with pytest.raises(ValueError, match=r"precision.*'half'"):
        LTCOptions(precision="half")
    with pytest.raises(ValueError, match="lod_scale"):
        LTCOptions(lod_scale=0.0)
    with pytest.raises(ValueError, match="lod_scale_diffuse"):
        LTCOptions(lod_scale_diffuse=-1.0)
    with pytest.raises(ValueError, match="lod_scale_rough"):
        LTCOptions(lod_scale_rough=0.0)


def test_good_inputs_render_and_keep_inputs():
    """The reference for the bad-input table: the same inputs, unspoilt, render without error, and
    render() leaves its inputs unchanged."""
    svbrdf, pattern = good_maps(), good_pattern()
    before = (svbrdf.clone(), pattern.clone())
    image = render(svbrdf, pattern)
    assert image.shape == (1, 3, 8, 8) and torch.isfinite(image).all() and image.max() > 0
    assert torch.equal(svbrdf, before[0]) and torch.equal(pattern, before[1])


def test_weight_peak_is_the_maximum_of_the_fetch_weight_on_its_plane():
    """The closed-form peak of Eq. 4's weight against a dense search over each plane."""
    from ltcrender.torch_ltc import weight_peak

    g = torch.Generator().manual_seed(21)
    normal = torch.nn.functional.normalize(torch.randn(64, 3, generator=g, dtype=torch.float64), dim=-1)
    normal[:, 2] = normal[:, 2].abs() + 0.05  # planes the +z half-space meets
    normal = torch.nn.functional.normalize(normal, dim=-1)
    offset = 0.2 + 2 * torch.rand(64, generator=g, dtype=torch.float64)
    peak = weight_peak(normal, offset)
    assert torch.allclose((peak * normal).sum(-1), offset, atol=1e-12)  # on the plane

    def weight(p):
        d2 = (p * p).sum(-1)
        return p[..., 2].clamp_min(0) * (normal[:, None] * p).sum(-1).abs() / (d2 * d2)

    # a polar grid around the foot point, out to 20 plane distances
    a = torch.nn.functional.normalize(torch.cross(normal, torch.randn(64, 3, generator=g, dtype=torch.float64),
                                                  dim=-1), dim=-1)
    b = torch.cross(normal, a, dim=-1)
    radius = offset[:, None, None] * torch.linspace(0, 20, 801, dtype=torch.float64)[None, :, None]
    angle = torch.linspace(0, 2 * math.pi, 721, dtype=torch.float64)[None, None, :]
    grid = (normal * offset[:, None])[:, None, None] + (radius * angle.cos())[..., None] * a[:, None, None] \
        + (radius * angle.sin())[..., None] * b[:, None, None]
    best = weight(grid.reshape(64, -1, 3)).amax(dim=1)
    at_peak = weight(peak[:, None])[:, 0]
    assert torch.all(at_peak >= best * (1 - 1e-9))
    assert torch.all(at_peak <= best * (1 + 2e-3))  # and the grid comes close to it
