"""kernels/brdf.h against independent numpy formulas, a white furnace and the VNDF sampler's density.

* The BRDF (world directions, every masking option) and the specular lobe in the local frame
  against ``ltcrender.validation.ggx_spec_cos`` plus a Lambert and Schlick term written here,
  in double (1e-9 relative) and float (1e-4 relative, roughness >= 0.3: for narrower lobes the
  float32 rounding of cos(h) alone moves D by more than that near its peak).
* The terms: D against its normalisation (integral of D cos = 1), G1 against the projected-area
  identity (integral of G1(v) <v.h> D = n.v), closed forms at alpha = 1.
* White furnace: the fitter's directional albedo ``norm`` (``fitting._Kernels.moments``)
  is <= 1 for every cell of a 32 x 32 grid and equals an independent quadrature in half-vector
  space (deterministic GGX-CDF grid, numpy formula), also the shipped table's ``norm``.
* The VNDF sampler: ``l`` is the reflection of ``v`` about the sampled ``h``, a chi-square test
  of the histogram of ``l`` against the integral of the numpy density over each bin, and
  ``E[g(l) / pdf(l)] = integral g`` (pbrt-v4 sampling_test style).
"""

from __future__ import annotations

import math

import kernel_probes as kp
import numpy as np
import pytest

from ltcrender import fitting, validation
from ltcrender.kernel_interface import COS_THETA_V_MIN
from ltcrender.tables import LTCTable

MASKINGS = list(fitting.MASKINGS)
ALPHA_MIN = validation.ALPHA_MIN


# ------------------------------------------------------------------ independent numpy formulas
def np_D(alpha, cos_h):
    a2 = alpha * alpha
    return a2 / (np.pi * (cos_h**2 * (a2 - 1) + 1) ** 2)


def np_lambda(alpha, c):
    c = np.maximum(np.abs(c), 1e-4)
    return 0.5 * (np.sqrt(1 + alpha**2 * (1 - c * c) / (c * c)) - 1)


def np_smith_G1(alpha, c):
    return 1 / (1 + np_lambda(alpha, c))


def np_vndf_pdf(v, l, alpha):
    """Density of l = reflect(v, h), h ~ visible normals: G1(v) D(h) / (4 n.v), below the horizon
    too (the sampler produces such l); 0 where h would face away from the normal."""
    h = v + l
    h = h / np.linalg.norm(h, axis=-1, keepdims=True)
    pdf = np_smith_G1(alpha, v[..., 2]) * np_D(alpha, h[..., 2]) / (4 * v[..., 2])
    return np.where((h[..., 2] > 0) & (v[..., 2] > 0), pdf, 0.0)


def np_brdf_cos(n, v, l, kd, ks, alpha, masking):
    """kd / pi n.l + F spec_cos, with ggx_spec_cos evaluated in a frame where n is +z."""
    frame = np.stack([_tangent(n), np.cross(n, _tangent(n)), n], axis=-2)  # rows: t, b, n
    v_loc = np.einsum("kij,kj->ki", frame, v)
    l_loc = np.einsum("kij,kj->ki", frame, l)
    spec = validation.ggx_spec_cos(v_loc, l_loc, alpha, masking)
    h = v + l
    h /= np.linalg.norm(h, axis=-1, keepdims=True)
    v_dot_h = np.sum(v * h, axis=-1)
    F = ks + (1 - ks) * ((1 - np.clip(v_dot_h, 0, 1)) ** 5)[:, None]
    cos_l = np.sum(n * l, axis=-1)
    cos_v = np.sum(n * v, axis=-1)
    value = kd / np.pi * cos_l[:, None] + F * spec[:, None]
    return np.where(((cos_l > 0) & (cos_v > 0))[:, None], value, 0.0)


def _tangent(n):
    a = np.where(np.abs(n[:, :1]) < 0.9, np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]]))
    t = np.cross(a, n)
    return t / np.linalg.norm(t, axis=-1, keepdims=True)


def unit(x):
    return x / np.linalg.norm(x, axis=-1, keepdims=True)


def random_brdf_inputs(count, seed, r_min=0.0):
    """Random normals, directions around them (some below either horizon, none within 1e-3 of
    it: there the kernel and ggx_spec_cos clamp cosines slightly differently), colours, alpha."""
    rng = np.random.default_rng(seed)
    n = unit(rng.normal(size=(count, 3)))
    v = unit(rng.normal(size=(count, 3)) + 1.2 * n)
    l = unit(rng.normal(size=(count, 3)) + 1.2 * n)
    # a third of the lights near the mirror direction, where the lobe peaks
    mirror = 2 * np.sum(n * v, axis=-1, keepdims=True) * n - v
    near = rng.random(count) < 0.33
    l[near] = unit(mirror[near] + 0.1 * rng.normal(size=(near.sum(), 3)))
    keep = (np.abs(np.sum(n * v, -1)) > 1e-3) & (np.abs(np.sum(n * l, -1)) > 1e-3)
    r = rng.uniform(r_min, 1.0, count)
    alpha = np.maximum(r * r, ALPHA_MIN)
    kd, ks = rng.random((count, 3)), rng.random((count, 3))
    return n[keep], v[keep], l[keep], kd[keep], ks[keep], alpha[keep]


# ------------------------------------------------------------------ the BRDF against numpy
@pytest.mark.parametrize("masking", MASKINGS)
def test_brdf_cos_matches_numpy_double(masking):
    n, v, l, kd, ks, alpha = random_brdf_inputs(4000, seed=1)
    ref = np_brdf_cos(n, v, l, kd, ks, alpha, masking)
    got = kp.brdf_cos(n, v, l, kd, ks, alpha, "double", masking)
    assert (ref == 0).any() and (ref > 0).any()  # both sides of the horizons are exercised
    np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-14 * ref.max())


@pytest.mark.parametrize("masking", MASKINGS)
def test_brdf_cos_matches_numpy_float(masking):
    n, v, l, kd, ks, alpha = random_brdf_inputs(4000, seed=2, r_min=0.3)
    # the reference sees the same float32-rounded inputs
    n, v, l, kd, ks, alpha = (a.astype(np.float32).astype(np.float64) for a in (n, v, l, kd, ks, alpha))
    ref = np_brdf_cos(unit(n), unit(v), unit(l), kd, ks, alpha, masking)
    got = kp.brdf_cos(n, v, l, kd, ks, alpha, "float", masking)
    # 1e-4 away from grazing; with both directions grazing on opposite sides (v.l near -1, h
    # near n) the float32 rounding of 1 + v.l (the kernel's |v + l|^2 / 2) costs up to ~5e-4
    oblique = (np.sum(n * v, -1) > 0.1) & (np.sum(n * l, -1) > 0.1)
    np.testing.assert_allclose(got[oblique], ref[oblique], rtol=1e-4, atol=1e-6 * ref.max())
    np.testing.assert_allclose(got, ref, rtol=2e-3, atol=1e-6 * ref.max())


@pytest.mark.parametrize("masking", MASKINGS)
def test_spec_local_and_pdf_match_numpy(masking):
    rng = np.random.default_rng(3)
    k = 3000
    theta_v = np.arccos(rng.uniform(0.01, 1, k))
    v = np.stack([np.sin(theta_v), np.zeros(k), np.cos(theta_v)], -1)
    l = unit(rng.normal(size=(k, 3)) + np.array([0, 0, 0.5]))
    l = l[np.abs(l[:, 2]) > 1e-3]
    v = v[: len(l)]
    alpha = np.maximum(rng.uniform(0, 1, len(l)) ** 2, ALPHA_MIN)
    spec, pdf = kp.spec_local(v, l, alpha, "double", masking)
    np.testing.assert_allclose(spec, validation.ggx_spec_cos(v, l, alpha, masking), rtol=1e-9, atol=1e-300)
    # the sampling density always uses Smith's G1, whatever the masking term
    np.testing.assert_allclose(pdf, np_vndf_pdf(v, l, alpha), rtol=1e-9, atol=1e-300)
    below = (l[:, 2] < 0) & ((v + l)[:, 2] > 0)
    assert below.any() and (spec[l[:, 2] < 0] == 0).all() and (pdf[below] > 0).all()


@pytest.mark.parametrize("precision", ["double", "float"])
def test_vector_terms_equal_scalar_terms(precision):
    """spec_cos_v / spec_pdf_v / schlick_weight_v (the fitter's SIMD path) == the scalar ones."""
    rng = np.random.default_rng(4)
    k = 1000
    v = unit(rng.normal(size=(k, 3)) + np.array([0, 0, 1.0]))
    v[:, 1] = np.abs(v[:, 1])
    l = unit(rng.normal(size=(k, 3)) + np.array([0, 0, 1.0]))
    alpha = np.maximum(rng.uniform(0, 1, k) ** 2, ALPHA_MIN)
    for masking in MASKINGS:
        spec, pdf = kp.spec_local(v, l, alpha, precision, masking)
        v_dot_l = np.sum(v * l, -1)
        v_dot_h = np.sqrt(np.maximum((1 + v_dot_l) / 2, 0))
        vec = kp.spec_vector(alpha, v[:, 2], l[:, 2], v_dot_l, v_dot_h, precision, masking)
        rtol = 1e-12 if precision == "double" else 1e-4  # float: a different instruction mix
        np.testing.assert_allclose(vec[0], spec, rtol=rtol, atol=1e-30)
        np.testing.assert_allclose(vec[1], pdf, rtol=rtol, atol=1e-30)
        np.testing.assert_allclose(vec[2], (1 - v_dot_h) ** 5, rtol=1e-4, atol=1e-6 if precision == "float" else 1e-13)


# ------------------------------------------------------------------ the terms
def theta_grid(alpha, n):
    """Midpoints theta_h and weights dtheta of tan theta = alpha tan t, t uniform on (0, pi/2):
    with it D(theta) dtheta/dt = (cos^2 t + alpha^2 sin^2 t) / (pi alpha) is smooth, so a plain
    midpoint rule integrates the peak of even the narrowest lobe."""
    t = (np.arange(n) + 0.5) / n * (np.pi / 2)
    theta = np.arctan(alpha * np.tan(t))
    dtheta = alpha / np.cos(t) ** 2 / (1 + (alpha * np.tan(t)) ** 2) * (np.pi / 2 / n)
    return theta, dtheta


@pytest.mark.parametrize("alpha", [ALPHA_MIN, 0.04, 0.25, 1.0])
def test_ggx_D_is_normalised(alpha):
    """integral of D(h) cos theta_h over the hemisphere = 1, with the kernel's D."""
    theta, dtheta = theta_grid(alpha, 4000)
    mu = np.cos(theta)
    d = kp.terms(np.full(len(mu), alpha), mu, mu, mu)["D"]
    np.testing.assert_allclose(d, np_D(alpha, mu), rtol=1e-10)
    integral = 2 * np.pi * np.sum(d * mu * np.sin(theta) * dtheta)
    assert abs(integral - 1) < 1e-6, integral


@pytest.mark.parametrize("alpha", [0.1, 0.5, 1.0])
@pytest.mark.parametrize("theta_v_deg", [0.0, 45.0, 80.0])
def test_smith_G1_projected_area(alpha, theta_v_deg):
    """integral over h of G1(v) max(0, v.h) D(h) = n.v (Heitz 2014, Eq. 19), D and G1 from the kernel."""
    cos_v = math.cos(math.radians(theta_v_deg))
    sin_v = math.sqrt(1 - cos_v**2)
    theta, dtheta = theta_grid(alpha, 2000)
    t = kp.terms(np.full(len(theta), alpha), np.cos(theta), np.full(len(theta), cos_v), np.full(len(theta), cos_v))
    g1 = t["G1"][0]
    np.testing.assert_allclose(g1, np_smith_G1(alpha, cos_v), rtol=1e-12)
    n_p = 2000
    phi = (np.arange(n_p) + 0.5) / n_p * 2 * np.pi
    v_dot_h = sin_v * np.sin(theta)[:, None] * np.cos(phi)[None] + cos_v * np.cos(theta)[:, None]
    per_theta = np.maximum(v_dot_h, 0).mean(axis=1) * 2 * np.pi  # integral over phi
    integral = g1 * np.sum(per_theta * t["D"] * np.sin(theta) * dtheta)
    assert abs(integral - cos_v) < 1e-5, (integral, cos_v)
    # and G1 is the only value that satisfies it: 1% off in G1 would fail
    assert abs(1.01 * integral - cos_v) > 5e-4 * cos_v + 1e-5


def test_terms_closed_forms():
    """alpha = 1: D = 1/pi everywhere and Smith G1 = 2c / (1 + c) = Schlick-GGX's G1 with k = 1/2."""
    c = np.linspace(0.05, 1, 50)
    for masking in MASKINGS:
        t = kp.terms(np.ones(50), c, c, np.ones(50), "double", masking)
        np.testing.assert_allclose(t["D"], 1 / np.pi, rtol=1e-12)
        np.testing.assert_allclose(t["lambda"], (1 / c - 1) / 2, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(t["G1"], 2 * c / (1 + c), rtol=1e-12)
        # with l along the normal: hc and uncorrelated G = G1(v); Schlick-GGX k = 1/2 gives the same
        np.testing.assert_allclose(t["G"], 2 * c / (1 + c), rtol=1e-12)
        np.testing.assert_allclose(t["schlick"], (1 - c) ** 5, rtol=1e-12, atol=1e-15)
    # height-correlated vs uncorrelated differ where both directions are oblique
    hc = kp.terms([0.5], [1.0], [0.3], [0.4], "double", "height-correlated")["G"]
    un = kp.terms([0.5], [1.0], [0.3], [0.4], "double", "uncorrelated")["G"]
    lv, ll = np_lambda(0.5, 0.3), np_lambda(0.5, 0.4)
    np.testing.assert_allclose(hc, 1 / (1 + lv + ll), rtol=1e-12)
    np.testing.assert_allclose(un, 1 / ((1 + lv) * (1 + ll)), rtol=1e-12)
    assert un[0] < hc[0]


# ------------------------------------------------------------------ white furnace
def albedo_quadrature(r, cos_t, masking, n=2048, f0=None):
    """(integral f cos, integral f cos l.x, integral f cos l.z) for F = 1 (or Schlick with
    ``f0``), by a midpoint grid in half-vector space: tan^2 theta_h = alpha^2 xi / (1 - xi)
    (the GGX CDF, so that the grid follows the lobe), dw_l = 4 (v.h) dw_h. Shares nothing with
    the kernels but the formula of ``validation.ggx_spec_cos``; its own error is below 2e-4
    (measured against 4096 x 2048 points). phi runs over half the circle: v is in the
    xz-plane, so the integrands are symmetric in phi."""
    alpha = max(r * r, ALPHA_MIN)
    v = np.array([math.sqrt(1 - cos_t**2), 0, cos_t])
    xi = (np.arange(n) + 0.5) / n
    phi = (np.arange(256) + 0.5) / 256 * np.pi
    tan_h = alpha * np.sqrt(xi / (1 - xi))
    ct = 1 / np.sqrt(1 + tan_h**2)
    st = tan_h * ct
    h = np.stack(np.broadcast_arrays(st[:, None] * np.cos(phi), st[:, None] * np.sin(phi), ct[:, None]), -1)
    vh = h @ v
    l = 2 * vh[..., None] * h - v
    f = validation.ggx_spec_cos(v, l, alpha, masking, f0)
    w = np.where(vh > 0, f * 4 * vh / (np_D(alpha, ct)[:, None] * ct[:, None]), 0.0)
    return np.array([w.mean(), (w * l[..., 0]).mean(), (w * l[..., 2]).mean()])


def spherical_quadrature(r, cos_t, masking, n=1024):
    """integral f cos over the hemisphere on a plain midpoint grid in (cos theta_l, phi_l): a
    check of albedo_quadrature itself for rough lobes."""
    alpha = max(r * r, ALPHA_MIN)
    v = np.array([math.sqrt(1 - cos_t**2), 0, cos_t])
    mu = (np.arange(n) + 0.5) / n
    phi = (np.arange(n // 2) + 0.5) / (n // 2) * np.pi
    s = np.sqrt(1 - mu**2)
    l = np.stack(np.broadcast_arrays(s[:, None] * np.cos(phi), s[:, None] * np.sin(phi), mu[:, None]), -1)
    return 2 * np.pi * validation.ggx_spec_cos(v, l, alpha, masking).mean()


# (roughness, view angle in degrees): smooth to rough, normal to grazing view
FURNACE_CELLS = [(0.0, 0.0), (0.05, 60.0), (0.2, 0.0), (0.2, 45.0), (0.3, 0.0), (0.5, 75.0), (1.0, 0.0), (1.0, 60.0),
                 (1.0, 85.0)]


def moments_of(cells, masking, samples, precision="double"):
    cell_r = np.array([c[0] for c in cells], float)
    cell_u = np.sqrt(1 - np.cos(np.radians([c[1] for c in cells])))
    kernels = fitting._Kernels(fitting.FitOptions(size=2, masking=masking, precision=precision), cell_r, cell_u)
    return kernels.moments(samples)


def test_albedo_quadrature_against_spherical_grid_and_closed_form():
    # r = 1, normal view: D = 1/pi, G = 2c / (1 + c): integral = int_0^1 c / (1 + c) dc = 1 - ln 2
    q = albedo_quadrature(1.0, 1.0, "height-correlated")
    assert abs(q[0] - (1 - math.log(2))) < 1e-6
    assert abs(q[2] - (math.log(2) - 0.5)) < 1e-6  # int_0^1 c^2 / (1 + c) dc
    for r, deg in [(1.0, 60.0), (0.6, 30.0), (0.6, 80.0)]:
        a = albedo_quadrature(r, math.cos(math.radians(deg)), "height-correlated")[0]
        b = spherical_quadrature(r, math.cos(math.radians(deg)), "height-correlated")
        assert abs(a - b) < 5e-4, (r, deg, a, b)


@pytest.mark.parametrize("masking", MASKINGS)
def test_white_furnace_norm_at_most_one(masking):
    """The specular lobe with F = 1 reflects at most what it receives, in every cell."""
    axis = fitting.grid_axis(32)
    kernels = fitting._Kernels(fitting.FitOptions(size=2, masking=masking, precision="double"),
                               np.repeat(axis, 32), np.tile(axis, 32))
    m = kernels.moments(fitting.MOMENT_SAMPLES)
    norm, fresnel = m[:, 0], m[:, 1]
    assert np.isfinite(m).all()
    assert norm.max() <= 1 + 1e-9, norm.max()
    assert norm.min() > 0.1  # even the roughest grazing cell keeps a good part
    assert (fresnel >= 0).all() and (fresnel <= norm).all()
    # energy is lost to masking only as the lobe gets rough: smooth cells near 1, r = 1 well below
    assert norm.reshape(32, 32)[1, :16].min() > 0.999
    assert norm.reshape(32, 32)[-1, :16].max() < 0.5


@pytest.mark.parametrize("masking", MASKINGS)
def test_white_furnace_norm_equals_quadrature(masking):
    """``moments``: norm, fresnel and average direction against the half-vector quadrature.

    With 512 samples per axis they agree to 6e-4 (mostly the quadrature's own error). With the
    fitter's 64 (MOMENT_SAMPLES) the midpoint grid of visible normals does not resolve the edge
    where reflections cross the horizon (the VNDF weight jumps to 0 there): norm is off by up to
    ~7e-3 around r = 0.2-0.3, so that is checked to 8e-3 only.
    """
    cells = FURNACE_CELLS if masking == "height-correlated" else [(0.2, 45.0), (0.5, 75.0), (1.0, 85.0)]
    fine = moments_of(cells, masking, 512)
    coarse = moments_of(cells, masking, fitting.MOMENT_SAMPLES)
    for i, (r, deg) in enumerate(cells):
        cos_t = math.cos(math.radians(deg))
        q = albedo_quadrature(r, cos_t, masking)
        q_fresnel = albedo_quadrature(r, cos_t, masking, f0=0.0)[0]  # F = (1 - v.h)^5
        expected = np.array([q[0], q_fresnel, q[1], q[2]])
        assert np.abs(fine[i] - expected).max() < 6e-4, (r, deg, fine[i], expected)
        assert np.abs(coarse[i] - expected).max() < 8e-3, (r, deg, coarse[i], expected)


def test_white_furnace_closed_form_and_masking_relations():
    """r = 1, normal view: norm = 1 - ln 2 for every masking (Lambda(v) = 0 and Schlick-GGX with
    k = 1/2 is Smith's G1 at alpha = 1); uncorrelated <= height-correlated elsewhere."""
    cells = [(1.0, 0.0), (0.7, 70.0), (0.4, 80.0)]
    m = {k: moments_of(cells, k, 256)[:, 0] for k in MASKINGS}
    for k in MASKINGS:
        assert abs(m[k][0] - (1 - math.log(2))) < 2e-5, (k, m[k][0])
    assert (m["uncorrelated"][1:] < m["height-correlated"][1:] - 1e-3).all()


def test_shipped_table_norm_and_fresnel_equal_quadrature():
    table = LTCTable.load()
    n = table.size
    for i, j in [(8, 0), (16, 30), (32, 50), (48, 20), (63, 56), (40, 63)]:
        r, u = i / (n - 1), j / (n - 1)
        cos_t = max(1 - u * u, COS_THETA_V_MIN)
        q = albedo_quadrature(r, cos_t, table.masking)
        q_fresnel = albedo_quadrature(r, cos_t, table.masking, f0=0.0)[0]
        # 8e-3: the fitter's 64 x 64 moment samples (see test_white_furnace_norm_equals_quadrature)
        assert abs(table.norm[i, j] - q[0]) < 8e-3, (i, j, table.norm[i, j], q[0])
        assert abs(table.fresnel[i, j] - q_fresnel) < 8e-3, (i, j, table.fresnel[i, j], q_fresnel)


# ------------------------------------------------------------------ the VNDF sampler
def view(deg):
    t = math.radians(deg)
    return np.array([math.sin(t), 0.0, math.cos(t)])


@pytest.mark.parametrize("precision", ["double", "float"])
def test_vndf_sample_reflects_about_a_visible_normal(precision):
    rng = np.random.default_rng(5)
    k = 20000
    theta = np.radians(rng.uniform(0, 89, k))
    v = np.stack([np.sin(theta), np.zeros(k), np.cos(theta)], -1)
    alpha = np.maximum(rng.uniform(0, 1, k) ** 2, ALPHA_MIN)
    u1, u2 = rng.random(k), rng.random(k)
    h, l = kp.vndf_sample(v, alpha, u1, u2, precision)
    tol = 1e-12 if precision == "double" else 2e-6
    np.testing.assert_allclose(np.linalg.norm(h, axis=-1), 1, atol=tol)
    np.testing.assert_allclose(np.linalg.norm(l, axis=-1), 1, atol=10 * tol)
    assert (h[:, 2] >= 0).all()
    assert (np.sum(v * h, -1) >= -tol).all()  # a visible normal faces the viewer
    np.testing.assert_allclose(l, 2 * np.sum(v * h, -1, keepdims=True) * h - v, atol=10 * tol)
    # the inverse: h = normalize(v + l) wherever l stays above the horizon
    up = l[:, 2] > 1e-3
    np.testing.assert_allclose(unit(v[up] + l[up]), h[up], atol=100 * tol)
    if precision == "float":
        hd, ld = kp.vndf_sample(v, alpha, u1, u2, "double")
        assert np.abs(ld - l).max() < 1e-3


@pytest.mark.parametrize("alpha,theta_v_deg", [(0.1, 30.0), (0.4, 0.0), (0.4, 60.0), (1.0, 80.0)])
def test_vndf_histogram_matches_pdf(alpha, theta_v_deg):
    """Chi-square of the histogram of 2^20 sampled l over (cos theta, phi) bins of the upper
    hemisphere against N times the integral of the numpy density over each bin."""
    rng = np.random.default_rng(6)
    k = 1 << 20
    v = view(theta_v_deg)
    _, l = kp.vndf_sample(np.tile(v, (k, 1)), np.full(k, alpha), rng.random(k), rng.random(k))
    n_mu, n_phi, sub = 40, 64, 8
    if alpha < 0.2:  # narrow lobe: bins around the mirror direction only (phi near pi, mu near cos)
        lo, hi = math.cos(math.radians(theta_v_deg + 25)), math.cos(math.radians(theta_v_deg - 25))
        mu_edges = np.linspace(lo, hi, n_mu + 1)
        phi_edges = np.linspace(np.pi - 0.8, np.pi + 0.8, n_phi + 1)
    else:
        mu_edges, phi_edges = np.linspace(0, 1, n_mu + 1), np.linspace(0, 2 * np.pi, n_phi + 1)
    phi_l = np.mod(np.arctan2(l[:, 1], l[:, 0]), 2 * np.pi)
    counts, _, _ = np.histogram2d(l[:, 2], phi_l, bins=[mu_edges, phi_edges])
    # expected: midpoint rule with sub x sub points per bin
    mu_f = np.linspace(mu_edges[0], mu_edges[-1], n_mu * sub + 1)
    phi_f = np.linspace(phi_edges[0], phi_edges[-1], n_phi * sub + 1)
    mu_c, phi_c = (mu_f[:-1] + mu_f[1:]) / 2, (phi_f[:-1] + phi_f[1:]) / 2
    s = np.sqrt(1 - mu_c**2)
    dirs = np.stack(np.broadcast_arrays(s[:, None] * np.cos(phi_c), s[:, None] * np.sin(phi_c), mu_c[:, None]), -1)
    pdf = np_vndf_pdf(np.broadcast_to(v, dirs.shape), dirs, alpha)
    cell = (mu_f[1] - mu_f[0]) * (phi_f[1] - phi_f[0])
    expected = (pdf * cell).reshape(n_mu, sub, n_phi, sub).sum(axis=(1, 3)) * k
    keep = expected > 20
    assert keep.sum() > 500
    chi2 = np.sum((counts[keep] - expected[keep]) ** 2 / expected[keep])
    dof = keep.sum()
    assert chi2 / dof < 1.25, (chi2, dof)
    if alpha >= 0.2:  # the whole hemisphere: the fraction of samples above the horizon agrees too
        assert abs(np.mean(l[:, 2] > 0) - expected.sum() / k) < 3e-3


@pytest.mark.parametrize("alpha,theta_v_deg", [(0.05, 40.0), (0.2, 70.0), (0.6, 20.0), (1.0, 60.0)])
def test_vndf_estimator_integrates_test_functions(alpha, theta_v_deg):
    """E[g(l) / pdf(l)] with pdf = the kernel's spec_pdf_local equals the integral of g, for
    g = max(0, l.m - c)^2 on a cap around the mirror direction m (integral 2 pi (1 - c)^3 / 3)
    and, for rough lobes, g = cos theta_l on the hemisphere (integral pi)."""
    rng = np.random.default_rng(7)
    k = 1 << 19
    v = view(theta_v_deg)
    vs = np.tile(v, (k, 1))
    _, l = kp.vndf_sample(vs, np.full(k, alpha), rng.random(k), rng.random(k))
    _, pdf = kp.spec_local(vs, l, np.full(k, alpha))
    m = np.array([-v[0], 0, v[2]])
    c = math.cos(min(3 * alpha + 0.05, math.radians(88 - theta_v_deg)))  # the cap stays above the horizon
    tests = [(np.maximum(l @ m - c, 0) ** 2, 2 * np.pi * (1 - c) ** 3 / 3)]
    if alpha >= 0.5:
        tests.append((np.maximum(l[:, 2], 0), np.pi))
    for g, exact in tests:
        w = np.where(pdf > 0, g / np.where(pdf > 0, pdf, 1), 0.0)
        assert ((g > 0) <= (pdf > 0)).all()  # the density covers the support of g
        estimate, sigma = w.mean(), w.std() / math.sqrt(k)
        assert abs(estimate - exact) < 5 * sigma + 1e-4 * exact, (estimate, exact, sigma)
        assert sigma < 0.02 * exact  # the check has power
