"""The online renderer's gradient with respect to the maps (kernels/ltc_render.cl
ltc_render_maps_backward, through ``ltcrender.render``), in float64: against
``torch.autograd.gradcheck`` per map, against the torch oracle's autograd
(``ltcrender.torch_ltc.render_torch``), against central finite differences; and its contracts:
deterministic, the pattern's gradient unchanged when the maps also require grad, unlit pixels
without gradient, finite at normal incidence, the diffuse-gradient truncation acting on the
pattern only. The inputs are smooth (a smooth pattern, moderate tilts) so that no fetch choice,
texel boundary or table cell edge lies within a finite difference's step: the renderer is
piecewise smooth, and its gradient is that of the piece (kernels/ltc_adjoint_terms.h).
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from test_ltc_render import OTHER_GEOMETRY, PERTURBED, grazing_material, make_pattern

from ltcrender import CaptureSetup, render
from ltcrender.ltc import LTCOptions
from ltcrender.torch_ltc import render_torch
from reconstruct.procedural import generate_batch

MAPS = {"normal": slice(0, 3), "diffuse": slice(3, 6), "roughness": slice(6, 7), "specular": slice(7, 10)}
SETUPS = {"default": CaptureSetup(), "perturbed": PERTURBED, "other": OTHER_GEOMETRY}
ORACLE_TOL = 1e-9  # float64; the target is 1e-4
ORACLE_TOL_FLOAT = 1e-3
FD_TOL = 1e-3


def smooth_maps(seed: int, b: int, h: int, w: int, max_tilt_deg: float = 35.0, dtype=torch.float64) -> torch.Tensor:
    """[b, 10, h, w] procedural albedos, normals tilted up to max_tilt_deg in random directions,
    roughness in [0.15, 0.9]: every map varies from pixel to pixel."""
    g = np.random.default_rng(seed)
    size = max(h, w, 8)  # the generator's smallest
    maps = generate_batch([seed + k for k in range(b)], size)[:, :, :h, :w].double().numpy().copy()
    tilt = np.radians(max_tilt_deg) * np.sqrt(g.random((b, h, w)))
    phi = 2 * np.pi * g.random((b, h, w))
    maps[:, 0] = np.sin(tilt) * np.cos(phi)
    maps[:, 1] = np.sin(tilt) * np.sin(phi)
    maps[:, 2] = np.cos(tilt)
    maps[:, 6] = 0.15 + 0.75 * g.random((b, h, w))
    maps[:, 3:6] = np.clip(maps[:, 3:6], 0.05, 0.95)
    maps[:, 7:10] = 0.02 + 0.9 * g.random((b, 3, h, w))
    return torch.from_numpy(maps).to(dtype)


def smooth_pattern(hp: int, wp: int, dtype=torch.float64) -> torch.Tensor:
    """A smooth RGB pattern with structure in both directions."""
    y, x = torch.meshgrid((torch.arange(hp, dtype=torch.float64) + 0.5) / hp,
                          (torch.arange(wp, dtype=torch.float64) + 0.5) / wp, indexing="ij")
    p = torch.stack([0.5 + 0.4 * torch.sin(3 * x + 1) * torch.cos(2 * y), 0.2 + 0.7 * x * y,
                     0.5 + 0.3 * torch.cos(4 * y - 2 * x)])
    return p.to(dtype).contiguous()


def rel_err(a: torch.Tensor, b: torch.Tensor) -> float:
    return float((a - b).abs().max() / b.abs().max().clamp_min(1e-300))


def maps_grad(renderer, svbrdf, pattern, setup, opts, weights) -> tuple[torch.Tensor, torch.Tensor]:
    s = svbrdf.clone().requires_grad_(True)
    image = renderer(s, pattern, setup, options=opts)
    (grad,) = torch.autograd.grad((image * weights).sum(), s)
    return image.detach(), grad


def opencl(s, p, setup, options):
    return render(s, p, setup, options=options)


def oracle(s, p, setup, options):
    return render_torch(s, p, setup, options=options)


# ------------------------------------------------------------------------------ gradcheck

@pytest.mark.parametrize("fetch", ["peak", "paper", "original"])
@pytest.mark.parametrize("name", list(MAPS))
def test_gradcheck_each_map(name, fetch):
    """torch.autograd.gradcheck of the OpenCL op with respect to one map at a time (the others
    fixed): 3 x 4 pixels (one full block of the backward's 8 lanes and a partial one)."""
    svbrdf = smooth_maps(1, 1, 3, 4)
    pattern = smooth_pattern(6, 7)
    opts = LTCOptions(fetch=fetch, precision="double")
    sl = MAPS[name]
    part = svbrdf[:, sl].clone().requires_grad_(True)

    def f(x):
        return render(torch.cat([svbrdf[:, :sl.start], x, svbrdf[:, sl.stop:]], 1), pattern, options=opts)

    assert torch.autograd.gradcheck(f, (part,), eps=1e-6, atol=1e-8, rtol=1e-5)


# ------------------------------------------------------------------------------ against the oracle

ORACLE_CASES = (
    [("peak", "default", 35.0), ("paper", "default", 35.0), ("original", "default", 35.0)]
    + [(fetch, setup, 35.0) for fetch in ("peak", "paper") for setup in ("perturbed", "other")]
    # strong tilts: specular and diffuse quads clipped by the horizon, pixels facing away
    + [(fetch, "default", 80.0) for fetch in ("peak", "paper", "original")]
)


@pytest.mark.parametrize("fetch, setup, tilt", ORACLE_CASES, ids=["-".join(map(str, c)) for c in ORACLE_CASES])
def test_matches_oracle_autograd(fetch, setup, tilt):
    """Every map's gradient equals the torch oracle's autograd to rounding (12 x 11 pixels, two
    images: not a multiple of the lanes), on a random pattern of 33 x 40 texels (the fetch
    derivatives cross texel boundaries between pixels). An even number of rows: the default
    geometry is symmetric in y, so an odd image's middle row puts the "original" diffuse fetch
    (the foot point, whatever the normal) at v = 1/2 exactly, a texel centre of the odd-sized
    levels: a kink of the bilinear filter, where either one-sided derivative is right and
    rounding picks one."""
    svbrdf = smooth_maps(7, 2, 12, 11, max_tilt_deg=tilt)
    pattern = make_pattern("texel", 33, 40, seed=3, dtype=torch.float64)
    opts = LTCOptions(fetch=fetch, precision="double")
    w = torch.randn(2, 3, 12, 11, generator=torch.Generator().manual_seed(4), dtype=torch.float64)
    image, grad = maps_grad(opencl, svbrdf, pattern, SETUPS[setup], opts, w)
    ref_image, ref_grad = maps_grad(oracle, svbrdf, pattern, SETUPS[setup], opts, w)
    assert grad.shape == svbrdf.shape and grad.dtype == torch.float64
    assert rel_err(image, ref_image) <= 1e-9
    for name, sl in MAPS.items():
        assert ref_grad[:, sl].abs().max() > 0, name
        assert rel_err(grad[:, sl], ref_grad[:, sl]) <= ORACLE_TOL, name


def test_oracle_cases_exercise_clipping_and_fetch_clamps():
    """The 80-degree cases of test_matches_oracle_autograd are not vacuous: some pixels face
    away, some quads are clipped by the horizon, and some fetches are clamped to the light's edge
    or corner (u or v exactly 0 or 1)."""
    from ltcrender import ltc
    from ltcrender.render import default_table

    svbrdf = smooth_maps(7, 2, 12, 11, max_tilt_deg=80.0)
    pattern = make_pattern("texel", 33, 40, seed=3, dtype=torch.float64)
    opts = LTCOptions(precision="double")
    setup = CaptureSetup()
    _, state = ltc.forward(svbrdf.numpy(), pattern.numpy(), setup, default_table(), opts)
    plane = state.plane
    records = np.empty((ltc.RECORD_STRIDE, state.batch, state.plane_pad))
    from ltcrender import runtime

    runtime.from_device(state.records, records)
    records = records[:, :, :plane]
    lit = records[6:12].sum(0) != 0
    assert (~lit).any() and lit.mean() > 0.5
    uv = records[[0, 1, 3, 4]][:, lit]
    assert ((uv == 0) | (uv == 1)).any(0).mean() > 0.05
    # horizon clipping: a corner of the light below some lit pixel's tangent plane
    pts = torch.from_numpy(setup.surface_points(12, 11)).reshape(-1, 3)
    corners = torch.from_numpy(setup.light_corners())
    n = svbrdf[:, 0:3].permute(0, 2, 3, 1).reshape(2, -1, 3)
    below = (((corners[None, None] - pts[None, :, None]) * n[:, :, None]).sum(-1) < 0).any(-1)
    assert (below.numpy().reshape(2, -1) & lit).sum() >= 10


def test_float_build_matches_oracle():
    svbrdf = smooth_maps(9, 2, 16, 16, dtype=torch.float32)
    pattern = make_pattern("texel", 40, 40, seed=5)
    opts = LTCOptions()
    w = torch.randn(2, 3, 16, 16, generator=torch.Generator().manual_seed(5))
    _, grad = maps_grad(opencl, svbrdf, pattern, PERTURBED, opts, w)
    _, ref = maps_grad(oracle, svbrdf, pattern, PERTURBED, opts, w)
    assert grad.dtype == torch.float32
    for name, sl in MAPS.items():
        assert rel_err(grad[:, sl], ref[:, sl]) <= ORACLE_TOL_FLOAT, name


# ------------------------------------------------------------------------------ finite differences

@pytest.mark.parametrize("fetch, setup", [("peak", "default"), ("paper", "perturbed"), ("original", "other")])
def test_gradient_equals_central_differences(fetch, setup):
    """<grad, d> against (L(x + h d) - L(x - h d)) / 2h for a random direction d of each map
    (h = 1e-6), L a random linear functional of the image."""
    s = SETUPS[setup]
    svbrdf = smooth_maps(11, 1, 8, 8)
    pattern = smooth_pattern(24, 24)
    opts = LTCOptions(fetch=fetch, precision="double")
    g = torch.Generator().manual_seed(12)
    w = torch.randn(1, 3, 8, 8, generator=g, dtype=torch.float64)
    _, grad = maps_grad(opencl, svbrdf, pattern, s, opts, w)

    def loss(x):
        return float((render(x, pattern, s, options=opts) * w).sum())

    h = 1e-6
    for name, sl in MAPS.items():
        d = torch.zeros_like(svbrdf)
        d[:, sl] = 2 * torch.rand(d[:, sl].shape, generator=g, dtype=torch.float64) - 1
        fd = (loss(svbrdf + h * d) - loss(svbrdf - h * d)) / (2 * h)
        an = float((grad * d).sum())
        assert abs(fd) > 1e-6, name
        assert abs(an - fd) <= FD_TOL * abs(fd), (name, an, fd)


# ------------------------------------------------------------------------------ contracts

def test_backward_is_deterministic():
    """Several blocks and images, float build: two backward passes are bitwise equal."""
    svbrdf = smooth_maps(2, 3, 24, 20, dtype=torch.float32)
    pattern = make_pattern("texel", 32, 32)
    w = torch.randn(3, 3, 24, 20, generator=torch.Generator().manual_seed(3))
    _, g1 = maps_grad(opencl, svbrdf, pattern, PERTURBED, LTCOptions(), w)
    _, g2 = maps_grad(opencl, svbrdf, pattern, PERTURBED, LTCOptions(), w)
    assert torch.equal(g1, g2) and g1.abs().max() > 0


@pytest.mark.parametrize("precision", ["float", "double"])
def test_pattern_gradient_unchanged_when_maps_require_grad(precision):
    """The maps' gradient is an addition: the image and the pattern's gradient are bitwise those
    of a render whose maps are data, and the maps' gradient does not depend on whether the pattern
    requires grad."""
    dtype = torch.float64 if precision == "double" else torch.float32
    svbrdf = smooth_maps(4, 2, 12, 12, dtype=dtype)
    pattern = make_pattern("texel", 20, 16, dtype=dtype)
    opts = LTCOptions(precision=precision, diffuse_gradient=True)
    w = torch.randn(2, 3, 12, 12, generator=torch.Generator().manual_seed(8), dtype=dtype)

    def run(maps_grad: bool, pattern_grad: bool):
        s = svbrdf.clone().requires_grad_(maps_grad)
        p = pattern.clone().requires_grad_(pattern_grad)
        image = render(s, p, options=opts)
        (image * w).sum().backward()
        return image.detach(), p.grad, s.grad

    image0, gp0, _ = run(False, True)
    image1, gp1, gs1 = run(True, True)
    image2, gp2, gs2 = run(True, False)
    assert torch.equal(image0, image1) and torch.equal(image0, image2)
    assert torch.equal(gp0, gp1) and gp0.abs().max() > 0
    assert gp2 is None
    assert torch.equal(gs1, gs2) and gs1.abs().max() > 0


def test_diffuse_gradient_truncation_leaves_the_maps_gradient_alone():
    """LTCOptions.diffuse_gradient truncates the diffuse term's gradient to the pattern (the
    paper's training choice); the maps' gradient keeps the diffuse term either way."""
    svbrdf = smooth_maps(5, 1, 10, 10)
    pattern = make_pattern("texel", 12, 12, dtype=torch.float64)
    w = torch.randn(1, 3, 10, 10, generator=torch.Generator().manual_seed(2), dtype=torch.float64)
    _, off = maps_grad(opencl, svbrdf, pattern, CaptureSetup(), LTCOptions(precision="double"), w)
    _, on = maps_grad(opencl, svbrdf, pattern, CaptureSetup(),
                      LTCOptions(precision="double", diffuse_gradient=True), w)
    assert torch.equal(off, on)
    assert off[:, 3:6].abs().min() > 0  # the diffuse albedo's gradient is there


def test_unlit_pixels_have_no_gradient():
    """Texels that face away from the camera render black whatever their maps: zero gradient
    there, nonzero elsewhere."""
    svbrdf = grazing_material().double()
    pattern = make_pattern("texel", 8, 8, dtype=torch.float64)
    w = torch.ones(1, 3, 12, 12, dtype=torch.float64)
    _, grad = maps_grad(opencl, svbrdf, pattern, CaptureSetup(), LTCOptions(precision="double"), w)
    setup = CaptureSetup()
    v = torch.from_numpy(setup.camera_position() - setup.surface_points(12, 12))
    back = (svbrdf[0, 0:3].permute(1, 2, 0) * v).sum(-1) <= 0
    assert back.any() and (~back).any()
    assert (grad[0][:, back] == 0).all()
    assert (grad[0][3:6][:, ~back].abs().sum(0) > 0).all()


@pytest.mark.parametrize("precision", ["float", "double"])
def test_normal_incidence_is_finite(precision):
    """Normals equal to the view direction: d sqrt(1 - cos) / d cos is unbounded there (clamped at
    sqrt(1 - cos) >= LTC_U_MIN, kernels/ltc_table.h) and the view frame v - n (n . v) vanishes
    (its fallback): the gradient stays finite, and nearly so a hair away from normal incidence."""
    dtype = torch.float64 if precision == "double" else torch.float32
    setup = CaptureSetup()
    h = w = 6
    v = setup.camera_position() - setup.surface_points(h, w)
    v = v / np.linalg.norm(v, axis=-1, keepdims=True)
    svbrdf = smooth_maps(6, 1, h, w, dtype=torch.float64)
    svbrdf[0, 0:3] = torch.from_numpy(v).permute(2, 0, 1)
    # half the pixels 1e-4 rad away from normal incidence
    svbrdf[0, 0, :3] += 1e-4
    svbrdf[0, 0:3] /= svbrdf[0, 0:3].norm(dim=0, keepdim=True)
    pattern = smooth_pattern(16, 16, dtype)
    weights = torch.ones(1, 3, h, w, dtype=dtype)
    _, grad = maps_grad(opencl, svbrdf.to(dtype), pattern, setup, LTCOptions(precision=precision), weights)
    assert torch.isfinite(grad).all()
    assert grad[:, 6].abs().max() > 0


def test_exact_method_refuses_maps_that_require_grad():
    svbrdf = smooth_maps(1, 1, 4, 4, dtype=torch.float32).requires_grad_(True)
    with pytest.raises(ValueError, match="svbrdf"):
        render(svbrdf, smooth_pattern(4, 4, torch.float32), method="exact")


def test_no_grad_render_of_maps_that_require_grad():
    """Under torch.no_grad the maps' requires_grad changes nothing."""
    svbrdf = smooth_maps(3, 1, 8, 8, dtype=torch.float32)
    pattern = smooth_pattern(8, 8, torch.float32)
    with torch.no_grad():
        a = render(svbrdf.clone().requires_grad_(True), pattern)
    assert not a.requires_grad
    assert torch.equal(a, render(svbrdf, pattern))


def test_tilt_gradient_points_towards_the_brighter_screen_region():
    """The cue that ties a tilt to the image: a glossy flat sample under a pattern that is bright
    on the screen's +y half and dark on its -y half, the edge across the screen's middle. For the
    pixels whose mirror direction meets the screen near that edge (the middle rows: the geometry
    is symmetric in y), tilting the normal towards +y moves the lobe onto the bright half: the
    gradient with respect to n_y is positive there and comes through the fetch position (under a
    constant pattern of the same mean it is over 10 times smaller)."""
    hp = wp = 32
    pattern = torch.zeros(3, hp, wp, dtype=torch.float64)
    y = (torch.arange(hp, dtype=torch.float64) + 0.5) / hp
    pattern[:] = (0.1 + 0.8 * torch.sigmoid((0.5 - y) * 12))[None, :, None]  # row 0 is the +y edge
    svbrdf = smooth_maps(1, 1, 4, 4)
    svbrdf[:, 0:3] = torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64)[None, :, None, None]
    svbrdf[:, 3:6] = 0.0
    svbrdf[:, 6] = 0.25
    svbrdf[:, 7:10] = 0.9
    opts = LTCOptions(precision="double")
    w = torch.ones(1, 3, 4, 4, dtype=torch.float64)
    _, grad = maps_grad(opencl, svbrdf, pattern, CaptureSetup(), opts, w)
    middle = grad[0, 1, 1:3]
    assert (middle > 0).all()
    _, grad_flat = maps_grad(opencl, svbrdf, torch.full_like(pattern, float(pattern.mean())), CaptureSetup(),
                             opts, w)
    assert middle.min() > 10 * grad_flat[0, 1, 1:3].abs().max()


def fetch_choices(state) -> np.ndarray:
    """[2, B, H * W] whether each pixel's specular (0) and diffuse (1) fetch chose p5 (else a
    corner), from the forward's fetch records (kernels/ltc_render.cl FETCH_RECORD_STRIDE)."""
    from ltcrender import ltc, runtime

    lanes = ltc.LANES[state.opts.precision]
    real = runtime.real_dtype(state.opts.precision)
    records = np.empty(state.batch * state.plane_pad * ltc.FETCH_RECORD_STRIDE, real)
    runtime.from_device(state.fetch_records, records)
    records = records.reshape(-1, ltc.FETCH_RECORD_STRIDE, lanes)[:, 24:26]  # [blocks, 2, lanes]
    choice = records.transpose(1, 0, 2).reshape(2, state.batch, state.plane_pad)[:, :, :state.plane]
    return choice != 0


def test_fetch_argmax_switch_is_a_jump_the_gradient_holds_the_choice():
    """Where the fetch's argmax among p1..p5 switches (the paper's fetch, along a path of normals
    of one glossy pixel), the image jumps: the renderer is discontinuous there (p5's Eq. 5 bias
    widens the filter, a corner's fetch has none), and a central difference across the switch
    measures the jump over 2h, not a derivative. The gradient is that of the piece the input lies
    on: on each side, one-sided differences that stay on that side agree with it. (Most switches
    of this geometry move nothing: a corner wins only where the LOD is clamped at the coarsest
    level, the screen's mean; the largest jump on the path is used.)"""
    from ltcrender import ltc
    from ltcrender.render import default_table

    opts = LTCOptions(fetch="paper", precision="double")
    setup = CaptureSetup()
    pattern = make_pattern("blocky", 128, 128, seed=1, dtype=torch.float64)
    w = torch.tensor([1.0, 0.7, 0.4], dtype=torch.float64)[None, :, None, None]

    def maps(t: np.ndarray) -> torch.Tensor:
        """One 1 x 1 image per t (the same pixel), its normal tilted by t towards +x."""
        m = torch.zeros(len(t), 10, 1, 1, dtype=torch.float64)
        m[:, 0, 0, 0], m[:, 2, 0, 0] = torch.from_numpy(np.sin(t)), torch.from_numpy(np.cos(t))
        m[:, 3:6], m[:, 6], m[:, 7:10] = 0.2, 0.05, 0.5
        return m

    def choice(t: np.ndarray) -> np.ndarray:
        _, state = ltc.forward(maps(t).numpy(), pattern.numpy(), setup, default_table(), opts, maps_grad=True)
        return fetch_choices(state)[0, :, 0]  # the specular fetch of each image

    def loss(t: float) -> float:
        return float((render(maps(np.array([t])), pattern, setup, options=opts) * w).sum())

    def slope(t: float) -> float:  # d loss / dt through the maps' gradient, dn/dt exact
        m = maps(np.array([t])).requires_grad_(True)
        (g,) = torch.autograd.grad((render(m, pattern, setup, options=opts) * w).sum(), m)
        return float(g[0, 0, 0, 0] * np.cos(t) - g[0, 2, 0, 0] * np.sin(t))

    ts = np.linspace(0.6, 1.1, 201)
    c = choice(ts)
    switches = []
    for f in np.nonzero(c[1:] != c[:-1])[0]:
        lo, hi = ts[f], ts[f + 1]
        for _ in range(50):  # bisect the switch to rounding
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if choice(np.array([mid]))[0] == c[f] else (lo, mid)
        switches.append((abs(loss(hi) - loss(lo)), lo, hi))
    assert switches, "no argmax switch on the path"
    jump, lo, hi = max(switches)
    d, h = 1e-4, 1e-6
    # discontinuous: a step across ~1e-15 in t, many orders above the slope's share
    assert jump > 1e-5 * abs(loss(lo)) and jump > 1e6 * abs(slope(lo)) * max(hi - lo, 1e-12)
    central = (loss(hi + h) - loss(lo - h)) / (hi - lo + 2 * h)
    for side, t in ((-1, lo - d), (1, hi + d)):
        one_sided = (loss(t + side * h) - loss(t)) / (side * h)
        assert slope(t) == pytest.approx(one_sided, rel=1e-3, abs=1e-6)
        assert abs(central - slope(t)) > jump / (4 * h)  # the jump, not a derivative


# ------------------------------------------------------------------------------ under oclgrind

OCLGRIND_BODY = '''
import json
import math

import numpy as np

from ltcrender import CaptureSetup, ltc, runtime
from ltcrender.render import default_table


def maps():
    """1 x 10 x 2 x 3: varied normals (one 80 degrees towards +x: it faces away from the camera;
    one steep enough to clip the light by the horizon), albedos and roughness; 6 pixels, a partly
    filled block of the backward's 8 lanes."""
    m = np.zeros((1, 10, 2, 3))
    t = math.radians(80)
    n = np.array([[0.1, -0.2, 1.0], [math.sin(t), 0.0, math.cos(t)], [-0.3, 0.1, 1.0], [0.0, 0.0, 1.0],
                  [-0.9, 0.3, 0.4], [0.2, 0.2, 1.0]])
    m[0, 0:3] = (n / np.linalg.norm(n, axis=1, keepdims=True)).T.reshape(3, 2, 3)
    m[0, 3:6] = np.linspace(0.1, 0.9, 18).reshape(3, 2, 3)
    m[0, 6] = [[0.05, 0.3, 0.45], [0.6, 1.0, 0.8]]
    m[0, 7:10] = np.linspace(0.02, 0.9, 18).reshape(3, 2, 3)
    return m


def run():
    out = {"device": runtime.get_runtime().description}
    setup = CaptureSetup(light_shift=(0.05, -0.03), light_tilt=(0.05, -0.08), intensity=1.3)
    table = default_table()
    svbrdf = maps()
    pattern = (np.arange(45).reshape(3, 3, 5) % 7) / 6.0
    for precision in ("float", "double"):
        for fetch in ltc.FETCHES:
            opts = ltc.LTCOptions(fetch=fetch, precision=precision)
            image, state = ltc.forward(svbrdf, pattern, setup, table, opts, maps_grad=True)
            weights = np.linspace(-1.0, 2.0, image.size).reshape(image.shape)
            grad = ltc.backward_maps(state, weights, svbrdf)
            key = f"{precision}-{fetch}"
            out["image-" + key] = image.astype(float).ravel().tolist()
            out["grad-" + key] = grad.astype(float).ravel().tolist()
    return out


if __name__ == "__main__":
    print("RESULT " + json.dumps(run()))
'''


@pytest.mark.oclgrind
@pytest.mark.parametrize("flags", ["memcheck-api-races", "uninitialized"])
def test_maps_backward_clean_under_oclgrind(tmp_path, flags):
    """The forward with fetch records (ltc_render_for_maps) and ltc_render_maps_backward on tiny
    inputs under oclgrind's checkers (tests/test_ltc_render_oclgrind.py: the same runs, shim and
    report filter), equal to the PoCL results; the black texel's gradient is zero."""
    import shutil

    if shutil.which("oclgrind") is None:
        pytest.skip("oclgrind is not installed")
    import test_ltc_render_oclgrind as og

    proc, log = og.run_oclgrind(tmp_path, og.MEMCHECK_FLAGS if flags.startswith("memcheck") else og.UNINIT_FLAGS,
                                og.SHIM + OCLGRIND_BODY)
    found = og.reports(log, proc.stderr)
    assert not found, "oclgrind reported:\n\n" + "\n\n".join(found[:20])
    assert proc.returncode == 0, proc.stderr[-4000:]
    result = og.result_of(proc)
    ref_proc, _ = og.run_oclgrind(tmp_path, None, OCLGRIND_BODY)
    assert ref_proc.returncode == 0, ref_proc.stderr[-4000:]
    reference = og.result_of(ref_proc)
    assert "Oclgrind" in result["device"] and "Oclgrind" not in reference["device"]
    assert set(result) == set(reference)
    for key, values in reference.items():
        if key == "device":
            continue
        ours, ref = np.array(values), np.array(result[key])
        assert np.abs(ref).max() > 0, key
        tol = 1e-12 if "double" in key else 2e-5
        np.testing.assert_allclose(ours, ref, rtol=0, atol=tol * np.abs(ref).max(), err_msg=key)
        if key.startswith("grad-"):
            grad = ref.reshape(10, 2, 3)
            assert (grad[:, 0, 1] == 0).all() and (np.abs(grad[:, 1, 0]) > 0).any(), key
