"""The LTC fit (ltcrender/fitting.py, kernels/ltc_fit.cl) and the shipped table.

* Host algebra: ``pack_ltc``'s M and M^-1 are inverses, ``m_inv_from_params`` is M^-1 scaled to
  m_inv[1, 1] = 1, the batched Nelder-Mead finds the minimum of known functions, and the row
  schedule fits every row once, each after the row it starts from.
* A 16 x 16 fit (about 2 s): finite matrices of the documented form, m_inv[1, 1] = 1, isotropic
  cells at normal view, norm in (0, 1], fresnel in [0, norm]; the quad-light test of
  ltcrender.validation (brute-force integrals of the BRDF over random quads vs
  norm E(M^-1 P)) on 60 lights: measured F = 1 relative RMS 1.9 %, median 2.5 %; Schlick
  F0 = 0.04 RMS 11.3 %, median 6.0 %; bounds 3 %, 3.5 %, 16 %, 7 %. The same fit with the
  reference's cubic objective: F = 1 RMS 3.1 %, so the default L1 objective must beat it.
* The per-cell ``lobe_error`` against a quadrature of |f cos - norm D_ltc| over the sphere.
* ``parametrization="reference"`` keeps the tilt at the lobe's average direction.
* The shipped table: 64 x 64, fitted by ``ltc-fit``, and on 200 lights: measured F = 1 RMS
  1.35 %, median 2.1 %; Schlick RMS 8.2 %, median 6.0 %; bounds 1.46 % (the issue's figure for
  Heitz et al.'s fitLTC), 3 %, 10 %, 7 %.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ltcrender import fitting, validation
from ltcrender.kernel_interface import COS_THETA_V_MIN
from ltcrender.tables import LTCTable

BRUTE_FORCE_SAMPLES = 192  # per axis: 2.5e-4 relative RMS against 1024 x 1024


@pytest.fixture(scope="module")
def fit16():
    result = fitting.fit(fitting.FitOptions(size=16))
    table = LTCTable(result.m_inv, result.norm, result.fresnel, result.lobe_error, "height-correlated")
    return result, table


def references(cases, f0):
    return np.array([validation.brute_force_quad_integral(c, "height-correlated", f0, BRUTE_FORCE_SAMPLES)
                     for c in cases])


# ------------------------------------------------------------------ host algebra
def test_pack_ltc_matrices_are_inverses():
    rng = np.random.default_rng(0)
    params = np.column_stack([rng.uniform(-1.2, 1.2, 50), rng.uniform(-4, 1, 50), rng.uniform(-4, 1, 50),
                              rng.uniform(-2, 2, 50)])
    packed = fitting.pack_ltc(params)
    for p, k in zip(params, packed, strict=True):
        m = np.array([[k[0], 0, k[1]], [0, k[2], 0], [k[3], 0, k[4]]])
        mi = np.array([[k[5], 0, k[6]], [0, k[7], 0], [k[8], 0, k[9]]])
        np.testing.assert_allclose(m @ mi, np.eye(3), atol=1e-10)
        assert abs(k[10] - np.linalg.det(mi)) < 1e-9 * abs(k[10])
        # M = Ry(phi) [[m11, 0, m13], [0, m22, 0], [0, 0, 1]]
        c, s = math.cos(p[0]), math.sin(p[0])
        a = np.array([[math.exp(p[1]), 0, p[3]], [0, math.exp(p[2]), 0], [0, 0, 1]])
        np.testing.assert_allclose(m, np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]) @ a, atol=1e-12)
    scaled = fitting.m_inv_from_params(params)
    for mi_scaled, k in zip(scaled, packed, strict=True):
        mi = np.array([[k[5], 0, k[6]], [0, k[7], 0], [k[8], 0, k[9]]])
        np.testing.assert_allclose(mi_scaled, mi / mi[1, 1], rtol=1e-12, atol=1e-12)


def test_nelder_mead_batched_finds_known_minima():
    """Several independent quadratics (and a Rosenbrock valley) minimised in one batch."""
    targets = np.array([[0.3, -1.0, 2.0, 0.5], [-2.0, 0.0, 0.1, 1.5], [1.0, 1.0, 1.0, 1.0]])
    scales = np.array([1.0, 10.0, 0.3, 3.0])

    def error(points, cells):
        x = points - targets[cells]
        value = np.sum(scales * x * x, axis=1)
        rosen = cells == 2  # a curved valley for the third problem
        value[rosen] = (100 * (points[rosen, 1] - points[rosen, 0] ** 2) ** 2 + (1 - points[rosen, 0]) ** 2
                        + np.sum((points[rosen, 2:] - 1) ** 2, axis=1))
        return value

    cells = np.arange(3)
    best, values, iterations = fitting.nelder_mead(error, np.zeros((3, 4)), cells, step=0.5, max_iterations=2000,
                                                   tolerance=1e-12)
    np.testing.assert_allclose(best, targets, atol=2e-3)
    assert (values < 1e-6).all() and (iterations > 10).all()


@pytest.mark.parametrize("n", [2, 3, 8, 16, 17, 64])
def test_row_schedule_fits_every_row_once_after_its_source(n):
    schedule = fitting.row_schedule(n)
    done: set[int] = set()
    assert schedule[0][1] is None and list(schedule[0][0]) == [n - 1]  # the roughest row starts cold
    for rows, sources in schedule:
        if sources is not None:
            assert set(sources.tolist()) <= done  # started from already fitted rows
            assert (np.abs(sources - rows) >= 1).all() and (sources > rows).all()  # from rougher rows
        assert not (set(rows.tolist()) & done)
        done |= set(rows.tolist())
    assert done == set(range(n))


# ------------------------------------------------------------------ a small fit
def test_fit16_matrices_are_well_formed(fit16):
    result, _ = fit16
    m = result.m_inv
    assert m.shape == (16, 16, 3, 3)
    assert np.isfinite(m).all() and np.isfinite(result.params).all()
    assert (m[..., 1, 1] == 1).all()
    for i, j in [(0, 1), (1, 0), (1, 2), (2, 1)]:
        assert (m[..., i, j] == 0).all()
    assert (np.abs(np.linalg.det(m)) > 0).all()
    # normal view: the lobe is isotropic, M^-1 = diag(1, 1, m22)
    np.testing.assert_allclose(m[:, 0, 0, 0], 1, atol=1e-12)
    np.testing.assert_allclose(m[:, 0, 0, 2], 0, atol=1e-12)
    np.testing.assert_allclose(m[:, 0, 2, 0], 0, atol=1e-12)
    # at normal view M = diag(m, m, 1) with m ~ the lobe's width: M^-1 / M^-1[1, 1] has m at [2, 2],
    # growing with roughness from about alpha_min to about 1
    m22 = m[:, 0, 2, 2]
    assert (np.diff(m22) > 0).all()
    assert m22[0] < 0.01 and 0.8 < m22[-1] < 1.5
    assert np.isfinite(result.lobe_error).all() and (result.lobe_error >= 0).all()
    assert (result.iterations > 0).any() and result.seconds > 0


def test_fit16_norm_and_fresnel(fit16):
    result, _ = fit16
    assert (result.norm > 0).all() and (result.norm <= 1 + 1e-6).all()
    assert (result.fresnel >= 0).all() and (result.fresnel <= result.norm).all()
    # Schlick's weight grows towards grazing: the fresnel share rises with the view angle
    share = result.fresnel / result.norm
    assert (share[:, -2] > share[:, 0]).all()


def test_fit16_quad_light_accuracy(fit16):
    _, table = fit16
    cases = validation.random_quad_cases(60, seed=0)
    f1 = validation.accuracy(table, cases, references(cases, None))
    schlick = validation.accuracy(table, cases, references(cases, 0.04), 0.04)
    assert f1.relative_rms < 0.03 and f1.median_relative < 0.035, f1
    assert schlick.relative_rms < 0.16 and schlick.median_relative < 0.07, schlick


def test_fit16_l1_objective_beats_the_cubic_one(fit16):
    """The L1 distance bounds every polygon integral's error; the reference's cube does not."""
    _, table = fit16
    cubic = fitting.fit(fitting.FitOptions(size=16, error_power=3))
    cubic_table = LTCTable(cubic.m_inv, cubic.norm, cubic.fresnel, cubic.lobe_error, "height-correlated")
    cases = validation.random_quad_cases(60, seed=0)
    ref = references(cases, None)
    l1, cube = validation.accuracy(table, cases, ref), validation.accuracy(cubic_table, cases, ref)
    assert l1.relative_rms < 0.8 * cube.relative_rms, (l1, cube)
    assert fit16[0].lobe_error.mean() < cubic.lobe_error.mean()


def test_fit16_beats_a_cosine_lobe(fit16):
    """The fitted LTCs are far better than the fit's starting point, a cosine lobe tilted along
    the lobe's average direction, on the same quad lights (guards against a fit that does
    nothing)."""
    result, table = fit16
    axis = fitting.grid_axis(16)
    kernels = fitting._Kernels(fitting.FitOptions(size=16), np.repeat(axis, 16), np.tile(axis, 16))
    moments = kernels.moments(fitting.MOMENT_SAMPLES).reshape(16, 16, 4)
    start = np.zeros((16, 16, 4))
    start[..., 0] = np.arctan2(moments[..., 2], moments[..., 3])
    naive = LTCTable(fitting.m_inv_from_params(start), result.norm, result.fresnel, result.lobe_error)
    cases = validation.random_quad_cases(40, seed=3)
    ref = references(cases, None)
    fitted, cosine = validation.accuracy(table, cases, ref), validation.accuracy(naive, cases, ref)
    assert fitted.relative_rms < 0.3 * cosine.relative_rms, (fitted, cosine)


# ------------------------------------------------------------------ the fit's lobe error
def sphere_grid(n=768):
    """Midpoints over the whole sphere, uniform in (cos theta, phi) with phi on half the circle
    (the lobes are symmetric in y); weight 4 pi / count."""
    mu = -1 + (np.arange(2 * n) + 0.5) / n
    phi = (np.arange(n) + 0.5) / n * np.pi
    s = np.sqrt(1 - mu**2)
    return np.stack(np.broadcast_arrays(s[:, None] * np.cos(phi), s[:, None] * np.sin(phi), mu[:, None]), -1)


def ltc_density_sphere(m_inv, w):
    wo = w @ m_inv.T
    length = np.linalg.norm(wo, axis=-1)
    return np.where(wo[..., 2] > 0, wo[..., 2] / length / np.pi * abs(np.linalg.det(m_inv)) / length**3, 0.0)


LOBE_CELLS = [(15, 0), (15, 10), (12, 10), (9, 5), (9, 10), (6, 5), (6, 13)]


def lobe_l1(result, i, j, w):
    r, u = fitting.grid_axis(16)[i], fitting.grid_axis(16)[j]
    cos_t = max(1 - u * u, COS_THETA_V_MIN)
    v = np.array([math.sqrt(1 - cos_t**2), 0, cos_t])
    alpha = max(r * r, validation.ALPHA_MIN)
    f = validation.ggx_spec_cos(v, w, alpha)
    d = result.norm[i, j] * ltc_density_sphere(result.m_inv[i, j], w)
    return v, alpha, 4 * np.pi * np.mean(np.abs(f - d)) / result.norm[i, j]


def test_lobe_error_equals_l1_distance(fit16):
    """``lobe_error`` (the kernels' MIS estimate, with the VNDF sampler's true density below the
    horizon) equals the relative L1 distance integrated on a dense sphere grid."""
    result, _ = fit16
    w = sphere_grid()
    for i, j in LOBE_CELLS:
        _, _, l1 = lobe_l1(result, i, j, w)
        assert abs(result.lobe_error[i, j] - l1) < 0.08 * l1 + 0.003, (i, j, result.lobe_error[i, j], l1)


def test_fresnel_weight_trades_the_f1_lobe_for_the_schlick_one():
    """Weight 0 drops the Schlick term (the F = 1 fit exactly); a larger weight fits the F = 1 lobe
    less closely (its relative L1 distance grows), in the mean over the cells."""
    def fit(**kw):
        return fitting.fit(fitting.FitOptions(size=8, samples=16, **kw))

    f1 = fit()
    zero = fit(fresnel_f0=0.04, fresnel_weight=0.0)
    assert np.array_equal(zero.params, f1.params)
    errors = [fit(fresnel_f0=0.04, fresnel_weight=w).lobe_error.mean() for w in (0.25, 1.0)]
    assert f1.lobe_error.mean() < errors[0] < errors[1], (f1.lobe_error.mean(), errors)
    with pytest.raises(ValueError, match="fresnel_weight"):
        fitting.FitOptions(fresnel_weight=-1.0)


def test_reference_parametrization_keeps_the_average_tilt():
    n = 8
    result = fitting.fit(fitting.FitOptions(size=n, parametrization="reference"))
    axis = fitting.grid_axis(n)
    kernels = fitting._Kernels(fitting.FitOptions(size=n), np.repeat(axis, n), np.tile(axis, n))
    moments = kernels.moments(fitting.MOMENT_SAMPLES).reshape(n, n, 4)
    tilt = np.arctan2(moments[..., 2], moments[..., 3])
    tilt[:, 0] = 0  # the isotropic column
    np.testing.assert_allclose(result.params[..., 0], tilt, atol=1e-6)
    assert np.isfinite(result.m_inv).all() and (result.m_inv[..., 1, 1] == 1).all()


# ------------------------------------------------------------------ the shipped table
def test_shipped_table_metadata():
    table = LTCTable.load()
    assert table.size == 64 and table.m_inv.shape == (64, 64, 3, 3)
    meta = table.metadata
    assert meta["ltc_command"].startswith("ltc-fit ")
    assert meta["ltc_masking"] == "height-correlated" == table.masking
    assert meta["ltc_size"] == "64" and meta["ltc_brdf"] == "cook-torrance-ggx-schlick"
    assert float(meta["ltc_fit_error_mean"]) == pytest.approx(float(np.mean(table.fit_error)), rel=1e-5)
    assert np.isfinite(table.m_inv).all() and (table.m_inv[..., 1, 1] == 1).all()
    assert (table.norm > 0).all() and (table.norm <= 1 + 1e-6).all()
    assert (table.fresnel >= 0).all() and (table.fresnel <= table.norm).all()


def test_shipped_table_quad_light_accuracy():
    table = LTCTable.load()
    cases = validation.random_quad_cases(200, seed=0)
    f1 = validation.accuracy(table, cases, references(cases, None))
    schlick = validation.accuracy(table, cases, references(cases, 0.04), 0.04)
    assert f1.relative_rms < 0.0146 and f1.median_relative < 0.03, f1
    assert schlick.relative_rms < 0.10 and schlick.median_relative < 0.07, schlick
