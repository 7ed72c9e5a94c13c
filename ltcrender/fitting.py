"""Fitting LTC tables for the Cook-Torrance specular lobe (``ltc-fit``).

The loop follows the reference fitter of Heitz et al. 2016 (``fitLTC``): cells are visited
from rough to smooth, each started from its rougher neighbour, and fitted by Nelder-Mead on
the MIS estimate of ``integral |f cos - norm D_ltc|^p``. Three differences: the LTC has four
free parameters (the lobe's tilt ``phi`` is fitted instead of fixed to the average
direction); the default objective is the L1 distance (``p = 1``) rather than the reference's
cube (``p = 3``); and all view angles of one roughness row are fitted at once, the error
integrals of every candidate evaluated together in OpenCL (``kernels/ltc_fit.cl``).

Why L1: a table is used for integrals over polygons, and for any polygon ``P``
``|integral_P f cos - norm integral_P D_ltc| <= integral |f cos - norm D_ltc|``, so the L1 distance
bounds the error of every light at once; the cube weights the lobe's peak and lets its tails go.
On the 400 quad lights of ``benchmarks/bench_ltc_fit.py`` it lowers the F = 1 error from 1.67 %
RMS / 2.12 % median (``p = 3``) to 1.19 % / 1.84 % (``p = 2``: 1.50 % / 2.03 %).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from . import runtime
from .kernel_interface import ALPHA_MIN, LTC_STRIDE

MASKINGS = {"height-correlated": 0, "uncorrelated": 1, "schlick-ggx": 2}
BRDF_NAME = "cook-torrance-ggx-schlick"
PARAMS = 4  # phi, log m11, log m22, m13
# Nelder-Mead coefficients (reflection, expansion, contraction, shrink): the standard ones.
NM_REFLECT, NM_EXPAND, NM_CONTRACT, NM_SHRINK = 1.0, 2.0, 0.5, 0.5
# Initial simplex size: the reference's 0.05, larger for the first (unwarmed) row.
NM_STEP, NM_STEP_FIRST_ROW = 0.05, 0.2
FIT_TOLERANCE = 1e-4  # relative spread of the simplex's errors at convergence
MAX_ITERATIONS = 200
ROW_STRIDE = 8  # see row_schedule
MOMENT_SAMPLES = 64  # per axis, for norm, fresnel and the average direction
VECTOR_WIDTH = 8  # samples per work-item in the error kernels  # per axis, for norm, fresnel and the average direction


@dataclass(frozen=True)
class FitOptions:
    size: int = 64
    samples: int = 32  # per axis, for the fit's error integral (the reference's 32 x 32)
    masking: str = "height-correlated"
    precision: str = "float"
    error_power: int = 1  # p of the objective integral |f cos - norm D_ltc|^p (module docstring)
    # "tilted": 4 free parameters (the lobe's tilt phi is fitted); "reference": phi fixed to the
    # lobe's average direction as in Heitz et al.'s fitLTC (3 free parameters), for comparison.
    parametrization: str = "tilted"
    # F0 of a Schlick-weighted second term in the objective (0: the F = 1 lobe only).
    fresnel_f0: float = 0.0
    # Weight of that second term against the F = 1 term (used only when fresnel_f0 > 0).
    fresnel_weight: float = 1.0

    def __post_init__(self) -> None:
        if self.size < 2:
            raise ValueError(f"size: must be at least 2, got {self.size}")
        if self.samples < 4 or self.samples % 4:
            raise ValueError(f"samples: must be a multiple of 4 (at least 4), got {self.samples}")
        if self.masking not in MASKINGS:
            raise ValueError(f"masking: expected one of {', '.join(MASKINGS)}, got {self.masking!r}")
        if self.parametrization not in ("tilted", "reference"):
            raise ValueError(f"parametrization: expected 'tilted' or 'reference', got {self.parametrization!r}")
        if not (0.0 <= self.fresnel_weight <= 1000.0):
            raise ValueError(f"fresnel_weight: expected a value in [0, 1000], got {self.fresnel_weight}")
        if self.error_power not in (1, 2, 3):
            raise ValueError(f"error_power: expected 1, 2 or 3, got {self.error_power}")


@dataclass
class FitResult:
    """Per-cell arrays indexed ``[roughness index, sqrt(1 - cos theta_v) index]`` (corners)."""

    options: FitOptions
    params: np.ndarray  # [N, N, 4]
    m_inv: np.ndarray  # [N, N, 3, 3], normalised so that m_inv[1, 1] = 1
    norm: np.ndarray  # [N, N]
    fresnel: np.ndarray  # [N, N]
    lobe_error: np.ndarray  # [N, N] relative L1 distance between lobe and LTC
    iterations: np.ndarray  # [N, N] Nelder-Mead iterations
    seconds: float


def grid_axis(size: int) -> np.ndarray:
    """Cell-corner sample positions on [0, 1] used by both axes."""
    return np.linspace(0.0, 1.0, size)


def m_inv_from_params(params: np.ndarray) -> np.ndarray:
    """``M^-1`` ([..., 3, 3]) of parameters ``(phi, log m11, log m22, m13)``, scaled to m_inv[1,1] = 1."""
    phi, m11, m22, m13 = params[..., 0], np.exp(params[..., 1]), np.exp(params[..., 2]), params[..., 3]
    c, s = np.cos(phi), np.sin(phi)
    out = np.zeros(params.shape[:-1] + (3, 3))
    # m22 * A^-1 R^T (see ltc_matrices in kernels/ltc_fit.cl); m22 normalises the middle entry.
    out[..., 0, 0] = m22 * (c - m13 * s) / m11
    out[..., 0, 2] = m22 * (-s - m13 * c) / m11
    out[..., 1, 1] = 1.0
    out[..., 2, 0] = m22 * s
    out[..., 2, 2] = m22 * c
    return out


def pack_ltc(params: np.ndarray) -> np.ndarray:
    """Candidates ``[k, 4]`` -> the kernels' packed ``[k, LTC_STRIDE]``: M, M^-1 entries and det(M^-1).

    ``M = Ry(phi) A``, ``A = [[m11, 0, m13], [0, m22, 0], [0, 0, 1]]`` (see kernels/ltc_fit.cl).
    """
    phi, m11, m22, m13 = params[:, 0], np.exp(params[:, 1]), np.exp(params[:, 2]), params[:, 3]
    c, s = np.cos(phi), np.sin(phi)
    packed = np.stack(
        [c * m11, c * m13 + s, m22, -s * m11, -s * m13 + c,
         (c - m13 * s) / m11, (-s - m13 * c) / m11, 1 / m22, s, c, 1 / (m11 * m22)],
        axis=1,
    )
    assert packed.shape[1] == LTC_STRIDE
    return packed


def _pad_rows(a: np.ndarray, rows: int) -> np.ndarray:
    """``a`` with its first row repeated up to ``rows`` rows (work-group padding)."""
    return np.concatenate([a, np.repeat(a[:1], rows - len(a), axis=0)]) if rows > len(a) else a


class _Kernels:
    """The fit's OpenCL kernels with the cell grid and the fixed samples resident on the device."""

    @runtime.submitted
    def __init__(self, opts: FitOptions, cell_r: np.ndarray, cell_u: np.ndarray) -> None:
        import pyopencl as cl

        defines = (("MASKING", str(MASKINGS[opts.masking])), ("ERROR_POWER", str(opts.error_power)),
                   ("BRDF_VECTOR_WIDTH", str(VECTOR_WIDTH)),
                   ("FIT_F0_PERMILLE", str(int(round(opts.fresnel_f0 * 1000)))),
                   ("FIT_FRESNEL_WEIGHT_PERMILLE", str(int(round(opts.fresnel_weight * 1000)))))
        program = runtime.get_program("ltc_fit.cl", opts.precision, defines)
        self.kernels = {name: cl.Kernel(program, name) for name in
                        ("brdf_samples", "cosine_samples", "lobe_moments", "fit_error", "lobe_l1_error")}
        self.queue = runtime.get_runtime().queue
        self.real = runtime.real_dtype(opts.precision)
        self.samples = opts.samples
        self.n_cells = len(cell_r)
        padded_cells = runtime.padded(self.n_cells)
        self.cell_r = runtime.to_device(_pad_rows(cell_r, padded_cells).astype(self.real))
        self.cell_u = runtime.to_device(_pad_rows(cell_u, padded_cells).astype(self.real))
        n2 = opts.samples**2
        self.cos_samples = runtime.empty_device(n2 * 4 * self.real.itemsize)
        self._launch("cosine_samples", n2, np.int32(opts.samples), self.cos_samples)
        self.brdf_total = padded_cells * n2
        self.brdf_samples = runtime.empty_device(self.brdf_total * 6 * self.real.itemsize)
        self._launch("brdf_samples", self.brdf_total, self.cell_r, self.cell_u,
                     np.int32(opts.samples), self.brdf_samples)
        self.blocks = n2 // VECTOR_WIDTH  # work-items per candidate
        self.cell_norm = None
        # Candidate buffers sized for the largest batch (a whole initial simplex of every cell).
        self.max_candidates = runtime.padded(self.n_cells * (PARAMS + 1))
        self.ltc_buf = runtime.empty_device(self.max_candidates * LTC_STRIDE * self.real.itemsize)
        self.cell_buf = runtime.empty_device(self.max_candidates * 4)
        self.out_buf = runtime.empty_device(self.max_candidates * self.blocks * self.real.itemsize)

    def _launch(self, name: str, global_size: int, *args) -> None:
        self.kernels[name](self.queue, (global_size,), (min(runtime.LOCAL_SIZE, global_size),), *args)

    @runtime.submitted
    def moments(self, samples: int) -> np.ndarray:
        """[cells, 4]: norm, fresnel, average direction (x, z) of each cell's lobe."""
        cells = runtime.padded(self.n_cells)
        out = np.empty((cells * samples, 4), self.real)
        buf = runtime.empty_device(out.nbytes)
        self._launch("lobe_moments", cells * samples, self.cell_r, self.cell_u, np.int32(samples), buf)
        runtime.from_device(buf, out)
        moments = out.astype(np.float64).reshape(cells, samples, 4).sum(axis=1)[: self.n_cells]
        self.cell_norm = runtime.to_device(_pad_rows(moments[:, 0], cells).astype(self.real))
        self.cell_fresnel = runtime.to_device(_pad_rows(moments[:, 1], cells).astype(self.real))
        return moments

    @runtime.submitted
    def error(self, params: np.ndarray, cells: np.ndarray) -> np.ndarray:
        """Fit error of each candidate ``params[k]`` for cell ``cells[k]``."""
        import pyopencl as cl

        k = len(cells)
        unit = runtime.LOCAL_SIZE // math.gcd(self.blocks, runtime.LOCAL_SIZE)  # rows per whole group
        rows = -(-k // unit) * unit
        if k > self.max_candidates:  # larger than the buffers: in parts
            parts = range(0, k, self.max_candidates)
            return np.concatenate([self.error(params[i:i + self.max_candidates],
                                              cells[i:i + self.max_candidates]) for i in parts])
        ltc = _pad_rows(pack_ltc(params), rows).astype(self.real)
        cand = _pad_rows(np.asarray(cells, np.int32), rows)
        cl.enqueue_copy(self.queue, self.ltc_buf, ltc)
        cl.enqueue_copy(self.queue, self.cell_buf, cand)
        self._launch("fit_error", rows * self.blocks, self.ltc_buf, self.cell_buf, self.cell_r,
                     self.cell_u, self.cell_norm, self.cell_fresnel, np.int32(self.samples), self.cos_samples,
                     self.brdf_samples, np.int32(self.brdf_total), self.out_buf)
        out = np.empty(rows * self.blocks, self.real)
        cl.enqueue_copy(self.queue, out, self.out_buf)
        err = out.reshape(rows, self.blocks)[:k].sum(axis=1, dtype=np.float64) / self.samples**2
        return np.where(np.isfinite(err), err, np.inf)

    @runtime.submitted
    def lobe_error(self, params: np.ndarray) -> np.ndarray:
        cells = runtime.padded(self.n_cells)  # a multiple of the local size: so is cells * blocks
        out = np.empty(cells * self.blocks, self.real)
        buf = runtime.empty_device(out.nbytes)
        ltc = runtime.to_device(_pad_rows(pack_ltc(params), cells).astype(self.real))
        self._launch("lobe_l1_error", cells * self.blocks, ltc, self.cell_r, self.cell_u, self.cell_norm,
                     np.int32(self.samples), self.cos_samples, self.brdf_samples,
                     np.int32(self.brdf_total), buf)
        runtime.from_device(buf, out)
        return out.reshape(cells, self.blocks)[: self.n_cells].sum(axis=1, dtype=np.float64) / self.samples**2


def nelder_mead(
    error: Callable[[np.ndarray, np.ndarray], np.ndarray],
    x0: np.ndarray,
    cells: np.ndarray,
    step: float,
    max_iterations: int = MAX_ITERATIONS,
    tolerance: float = FIT_TOLERANCE,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Minimise ``error`` independently for each row of ``x0`` ([n, d]), all rows batched.

    ``error(points [m, d], cells [m]) -> [m]`` evaluates many candidates at once, so each
    Nelder-Mead phase (reflect; expand or contract; shrink) costs one call for all rows.
    Returns the best points, their errors and the iteration counts.
    """
    n, d = x0.shape
    simplex = np.repeat(x0[:, None, :], d + 1, axis=1)
    simplex[:, 1:, :] += step * np.eye(d)[None]
    values = error(simplex.reshape(-1, d), np.repeat(cells, d + 1)).reshape(n, d + 1)
    iterations = np.zeros(n, np.int64)
    active = np.arange(n)
    for _ in range(max_iterations):
        order = np.argsort(values[active], axis=1)
        simplex[active] = np.take_along_axis(simplex[active], order[:, :, None], axis=1)
        values[active] = np.take_along_axis(values[active], order, axis=1)
        best, second_worst, worst = values[active, 0], values[active, -2], values[active, -1]
        done = worst - best <= tolerance * np.abs(best) + 1e-30
        active = active[~done]
        if len(active) == 0:
            break
        best, second_worst, worst = best[~done], second_worst[~done], worst[~done]
        iterations[active] += 1
        s = simplex[active]
        centroid = s[:, :-1].mean(axis=1)
        x_worst = s[:, -1]
        x_r = centroid + NM_REFLECT * (centroid - x_worst)
        f_r = error(x_r, cells[active])
        expand = f_r < best
        contract = f_r >= second_worst
        outside = contract & (f_r < worst)
        x_2 = np.where(
            expand[:, None], centroid + NM_EXPAND * (x_r - centroid),
            np.where(outside[:, None], centroid + NM_CONTRACT * (x_r - centroid),
                     centroid + NM_CONTRACT * (x_worst - centroid)),
        )
        need = expand | contract
        f_2 = np.full(len(active), np.inf)
        if need.any():
            f_2[need] = error(x_2[need], cells[active][need])
        new_x, new_f = x_r.copy(), f_r.copy()
        take_2 = (expand & (f_2 < f_r)) | (outside & (f_2 <= f_r)) | (contract & ~outside & (f_2 < worst))
        new_x[take_2], new_f[take_2] = x_2[take_2], f_2[take_2]
        shrink = contract & ~take_2
        replace = ~shrink
        rows = active[replace]
        simplex[rows, -1] = new_x[replace]
        values[rows, -1] = new_f[replace]
        if shrink.any():
            rows = active[shrink]
            s = simplex[rows]
            s[:, 1:] = s[:, :1] + NM_SHRINK * (s[:, 1:] - s[:, :1])
            simplex[rows] = s
            values[rows, 1:] = error(s[:, 1:].reshape(-1, d), np.repeat(cells[rows], d)).reshape(-1, d)
    best_index = np.argmin(values, axis=1)
    best_x = simplex[np.arange(n), best_index]
    return best_x, values[np.arange(n), best_index], iterations


def row_schedule(n: int, stride: int = ROW_STRIDE) -> list[tuple[np.ndarray, np.ndarray | None]]:
    """The order in which roughness rows are fitted: ``[(rows, rows they start from), ...]``.

    Every ``stride``-th row from the roughest down, one after the other (each started from the
    previous one), then the rows in between, all chains at once, each from its rougher
    neighbour. Warm starts stay one step apart, as in the reference's loop, while each batch
    holds many rows: fewer, larger kernel launches.
    """
    coarse = list(range(n - 1, -1, -stride))
    schedule: list[tuple[np.ndarray, np.ndarray | None]] = [(np.array([coarse[0]]), None)]
    schedule += [(np.array([b]), np.array([a])) for a, b in zip(coarse, coarse[1:], strict=False)]
    for k in range(1, stride):
        rows = np.array([c - k for c in coarse if c - k >= 0])
        if len(rows):
            schedule.append((rows, rows + 1))
    return schedule


def fit(opts: FitOptions, progress: Callable[[int, int], None] | None = None) -> FitResult:
    """Fit the table described by ``opts``; ``progress(rows_done, rows)`` is called per row."""
    start = time.perf_counter()
    n = opts.size
    axis = grid_axis(n)
    cell_r = np.repeat(axis, n)  # cell c = ir * n + iu
    cell_u = np.tile(axis, n)
    kernels = _Kernels(opts, cell_r, cell_u)
    moments = kernels.moments(MOMENT_SAMPLES).reshape(n, n, 4)

    isotropic = np.zeros(n * n, bool)
    isotropic[::n] = True  # u = 0: view along the normal, the lobe is rotationally symmetric

    average_tilt = np.arctan2(moments[..., 2], moments[..., 3]).reshape(-1)
    fixed_tilt = opts.parametrization == "reference"

    def constrain(points: np.ndarray, cells: np.ndarray) -> np.ndarray:
        points = points.copy()
        if fixed_tilt:
            points[:, 0] = average_tilt[cells]
        iso = isotropic[cells]  # tie the isotropic cells to (0, log m, log m, 0)
        points[iso, 0] = 0.0
        points[iso, 2] = points[iso, 1]
        points[iso, 3] = 0.0
        return points

    def error(points: np.ndarray, cells: np.ndarray) -> np.ndarray:
        return kernels.error(constrain(points, cells), cells)

    alpha = np.maximum(axis**2, ALPHA_MIN)
    params = np.zeros((n, n, PARAMS))
    iterations = np.zeros((n, n), np.int64)
    done = 0
    for rows, sources in row_schedule(n):
        cells = (rows[:, None] * n + np.arange(n)[None, :]).reshape(-1)
        if sources is None:  # roughest row: a cosine lobe tilted along the average direction
            x0 = np.zeros((n, PARAMS))
            x0[:, 0] = average_tilt[cells]
            step = NM_STEP_FIRST_ROW
        else:  # the rougher neighbour, its lobe narrowed as alpha: M scales as alpha near the peak
            x0 = params[sources].copy()
            x0[..., 1:3] += np.log(alpha[rows] / alpha[sources])[:, None, None]
            x0 = x0.reshape(-1, PARAMS)
            step = NM_STEP
        best, _, its = nelder_mead(error, x0, cells, step)
        params[rows] = constrain(best, cells).reshape(len(rows), n, PARAMS)
        iterations[rows] = its.reshape(len(rows), n)
        done += len(rows)
        if progress:
            progress(done, n)
    lobe_error = kernels.lobe_error(params.reshape(-1, PARAMS)).reshape(n, n)
    return FitResult(
        options=opts,
        params=params,
        m_inv=m_inv_from_params(params),
        norm=moments[..., 0],
        fresnel=moments[..., 1],
        lobe_error=lobe_error,
        iterations=iterations,
        seconds=time.perf_counter() - start,
    )

