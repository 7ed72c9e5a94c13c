"""Independent checks of LTC tables: brute-force quad-light integrals against ``norm E(M^-1 P)``.

Everything here is numpy float64 and shares no code with the kernels: the BRDF formula, the
horizon clipping and the polygon integral are written again, from the formulas, so that a
mistake in ``kernels/`` cannot hide in its own reference. Used by the tests and by
``benchmarks/bench_ltc_fit.py``.

Test cases (:func:`random_quad_cases`): roughness uniform in [0.15, 1], view angle uniform in
[0, 80] degrees, a square light at unit distance whose centre lies near the mirror direction
(half of the cases) or anywhere above the horizon, of random size and orientation, possibly
partly below the horizon. Figures (:func:`accuracy`): relative RMS error
``sqrt(mean((ltc - ref)^2)) / sqrt(mean(ref^2))`` and the median of ``|ltc - ref| / ref``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .kernel_interface import ALPHA_MIN

MASKINGS = ("height-correlated", "uncorrelated", "schlick-ggx")


def ggx_spec_cos(v: np.ndarray, l: np.ndarray, alpha, masking: str = "height-correlated", f0=None):
    """``D G F / (4 n.v)`` (the specular lobe times n.l), F = 1 when ``f0`` is None; normal +z."""
    cos_v, cos_l = v[..., 2], l[..., 2]
    h = v + l
    h = h / np.linalg.norm(h, axis=-1, keepdims=True)
    cos_h = h[..., 2]
    a2 = alpha * alpha
    D = a2 / (np.pi * (cos_h**2 * (a2 - 1) + 1) ** 2)

    def lam(c):
        c = np.maximum(np.abs(c), 1e-4)
        return 0.5 * (np.sqrt(1 + a2 * (1 - c * c) / (c * c)) - 1)

    if masking == "height-correlated":
        G = 1 / (1 + lam(cos_v) + lam(cos_l))
    elif masking == "uncorrelated":
        G = 1 / ((1 + lam(cos_v)) * (1 + lam(cos_l)))
    elif masking == "schlick-ggx":
        k = alpha / 2
        G = cos_v / (cos_v * (1 - k) + k) * cos_l / (cos_l * (1 - k) + k)
    else:
        raise ValueError(f"masking: unknown {masking!r}")
    F = 1.0
    if f0 is not None:
        v_dot_h = np.clip(np.sum(v * h, axis=-1), 0, 1)
        F = f0 + (1 - f0) * (1 - v_dot_h) ** 5
    value = D * G * F / (4 * np.maximum(cos_v, 1e-4))
    return np.where((cos_l > 0) & (cos_v > 0), value, 0.0)


def clip_polygon_to_horizon(poly: np.ndarray) -> np.ndarray:
    """Vertices ``[n, 3]`` of a convex polygon -> its part with z >= 0 (possibly empty)."""
    out = []
    n = len(poly)
    for i in range(n):
        a, b = poly[i], poly[(i + 1) % n]
        if a[2] >= 0:
            out.append(a)
        if (a[2] >= 0) != (b[2] >= 0):
            t = a[2] / (a[2] - b[2])
            p = a + t * (b - a)
            p[2] = 0.0
            out.append(p)
    return np.array(out).reshape(-1, 3)


def polygon_cosine_integral(poly: np.ndarray) -> float:
    """Lambert's formula: (1 / 2 pi) sum over edges of the angle times the edge normal's z.

    Counter-clockwise seen from the origin is positive; normalised so that the hemisphere is 1.
    Expects a polygon already clipped to the horizon.
    """
    if len(poly) < 3:
        return 0.0
    u = poly / np.linalg.norm(poly, axis=1, keepdims=True)
    total = 0.0
    for i in range(len(u)):
        a, b = u[i], u[(i + 1) % len(u)]
        angle = np.arccos(np.clip(np.dot(a, b), -1, 1))
        n = np.cross(b, a)
        norm = np.linalg.norm(n)
        if norm > 0:
            total += angle * n[2] / norm
    return total / (2 * np.pi)


@dataclass
class QuadCase:
    roughness: float
    cos_theta: float
    corners: np.ndarray  # [4, 3], counter-clockwise seen from the origin, local frame

    @property
    def view(self) -> np.ndarray:
        return np.array([np.sqrt(1 - self.cos_theta**2), 0.0, self.cos_theta])


def _orthonormal(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    a = np.array([1.0, 0, 0]) if abs(d[0]) < 0.9 else np.array([0, 1.0, 0])
    e1 = np.cross(d, a)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(d, e1)


def random_quad_cases(count: int, seed: int = 0) -> list[QuadCase]:
    """The test lights described in the module docstring."""
    rng = np.random.default_rng(seed)
    cases = []
    while len(cases) < count:
        r = rng.uniform(0.15, 1.0)
        theta = np.radians(rng.uniform(0.0, 80.0))
        v = np.array([np.sin(theta), 0, np.cos(theta)])
        if len(cases) % 2 == 0:  # near the mirror direction, within about two lobe widths
            mirror = np.array([-v[0], 0, v[2]])
            e1, e2 = _orthonormal(mirror)
            spread = 2.0 * max(r * r, 0.05)
            d = mirror + rng.normal(0, spread) * e1 + rng.normal(0, spread) * e2
        else:  # anywhere above the horizon
            d = rng.normal(size=3)
            d[2] = abs(d[2])
        d /= np.linalg.norm(d)
        if d[2] < 0.02:
            continue
        half = rng.uniform(0.05, 0.6)  # half side at unit distance
        tilt = rng.uniform(0, np.radians(40))  # the light's normal away from facing the point
        spin = rng.uniform(0, 2 * np.pi)
        e1, e2 = _orthonormal(d)
        normal = -(np.cos(tilt) * d + np.sin(tilt) * (np.cos(spin) * e1 + np.sin(spin) * e2))
        t1, t2 = _orthonormal(normal)
        offsets = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * half
        corners = d + offsets[:, :1] * t1 + offsets[:, 1:] * t2
        if polygon_cosine_integral(clip_polygon_to_horizon(corners)) < 0:
            corners = corners[::-1].copy()
        if polygon_cosine_integral(clip_polygon_to_horizon(corners)) <= 1e-6:
            continue  # entirely below the horizon
        cases.append(QuadCase(r, float(np.cos(theta)), corners))
    return cases


def brute_force_quad_integral(case: QuadCase, masking: str = "height-correlated", f0=None,
                              samples: int = 256, seed: int = 1) -> float:
    """``integral over the quad of f_spec cos`` by stratified jittered area sampling."""
    rng = np.random.default_rng(seed)
    p0, p1, _, p3 = case.corners
    e1, e2 = p1 - p0, p3 - p0
    area_normal = np.cross(e1, e2)
    area = np.linalg.norm(area_normal)
    n_light = area_normal / area
    g = (np.arange(samples)[:, None] + rng.random((samples, samples))) / samples
    h = (np.arange(samples)[None, :] + rng.random((samples, samples))) / samples
    p = p0 + g[..., None] * e1 + h[..., None] * e2
    dist = np.linalg.norm(p, axis=-1)
    w = p / dist[..., None]
    cos_light = np.abs(np.sum(w * n_light, axis=-1))
    alpha = max(case.roughness**2, ALPHA_MIN)
    f = ggx_spec_cos(case.view, w, alpha, masking, f0)
    return float(np.mean(f * cos_light / dist**2) * area)


def ltc_quad_integral(table, case: QuadCase, f0=None) -> float:
    """The table's approximation: ``norm E(M^-1 P)``, or ``(f0 norm + (1 - f0) fresnel) E``."""
    m_inv, norm, fresnel = table.lookup(case.roughness, case.cos_theta)
    poly = clip_polygon_to_horizon(case.corners @ np.asarray(m_inv, np.float64).T)
    e = max(polygon_cosine_integral(poly), 0.0)
    scale = float(norm) if f0 is None else float(f0 * norm + (1 - f0) * fresnel)
    return scale * e


@dataclass
class Accuracy:
    relative_rms: float
    median_relative: float
    count: int


def accuracy(table, cases: list[QuadCase], references: np.ndarray, f0=None) -> Accuracy:
    """Compare the table with precomputed brute-force ``references`` of the same cases."""
    approx = np.array([ltc_quad_integral(table, c, f0) for c in cases])
    ref = np.asarray(references, np.float64)
    rms = np.sqrt(np.mean((approx - ref) ** 2)) / np.sqrt(np.mean(ref**2))
    median = np.median(np.abs(approx - ref) / np.maximum(ref, 1e-12))
    return Accuracy(float(rms), float(median), len(cases))


def ltc_density(m_inv: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Density of the LTC with inverse matrix ``m_inv`` at unit directions ``w [..., 3]``."""
    wo = w @ np.asarray(m_inv, np.float64).T
    length = np.linalg.norm(wo, axis=-1)
    cos_o = wo[..., 2] / length
    return np.where(cos_o > 0, cos_o / np.pi * abs(np.linalg.det(m_inv)) / length**3, 0.0)
