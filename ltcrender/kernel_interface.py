"""The one definition of every number the host and the OpenCL kernels must agree on.

Each constant here reaches the kernels as a ``-D`` define: :func:`runtime.get_program` passes
:func:`defines` to every build, and a kernel that uses one checks that it was given
(``#ifndef X`` / ``#error "X: passed by ltcrender/kernel_interface.py"``), so a kernel built
without it fails to build instead of falling back to a stale copy. The kernels hold no literal
copy of any of them.

The scene vector (one per render call, read by ``load_scene`` of ``kernels/ltc_render.cl``) is
indexed by name on both sides: :data:`SCENE_FIELDS` lists the fields in order with their sizes,
the host packs by name (:func:`pack_scene`) and the kernel reads ``p[SCENE_S]`` and so on.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

# The scene vector's fields, in order, with their sizes in reals: the light's four corners (world
# x, y, z each), the camera's position, the sample's side s, the light's intensity, Eq. 6's (a, b),
# the specular LOD scale at r = 0, Eq. 5's b_max, the diffuse LOD scale, the specular LOD scale
# at r = 1 (ltcrender/ltc.py LTCOptions).
SCENE_FIELDS: tuple[tuple[str, int], ...] = (
    ("corners", 12), ("camera", 3), ("s", 1), ("intensity", 1), ("delta_a", 1), ("delta_b", 1),
    ("lod_scale", 1), ("bias_max", 1), ("lod_scale_diffuse", 1), ("lod_scale_rough", 1),
)
# Offset of each field in the scene vector (kernel define SCENE_<NAME>), and its length.
SCENE_OFFSETS: dict[str, int] = {name: sum(size for _, size in SCENE_FIELDS[:i])
                                 for i, (name, _) in enumerate(SCENE_FIELDS)}
SCENE_STRIDE = sum(size for _, size in SCENE_FIELDS)

# kernels/ltc_render.cl's fetch strategies (the kernel argument fetch_mode; LTCOptions.fetch).
FETCHES: dict[str, int] = {"paper": 0, "original": 1, "peak": 2}
# The kernels pack an LTC table as [N * N, TABLE_STRIDE]: m_inv 00, 02, 20, 22, norm, fresnel
# (ltcrender/tables.py LTCTable.packed, kernels/ltc_table.h).
TABLE_STRIDE = 6
# Reals per pixel the forward records for the backward to the pattern: (u, v, lod) of the
# specular and diffuse fetches, then the RGB factors multiplying them.
RECORD_STRIDE = 12
# Reals per pixel of the fetch records where the maps' gradient is wanted: per fetch T[3],
# dT/du[3], dT/dv[3], dT/dlod[3], then each fetch's p5-or-corner choice.
FETCH_RECORD_STRIDE = 26
# Reals per LTC candidate of the fit (ltcrender/fitting.py pack_ltc, kernels/ltc_fit.cl): M 00, 02,
# 11, 20, 22, then M^-1 00, 02, 11, 20, 22, then det(M^-1).
LTC_STRIDE = 11
# The fit's view at a cell is kept this far above grazing (cos theta_v, kernels/ltc_fit.cl
# cell_view): the lobe at exactly 90 degrees is degenerate.
COS_THETA_V_MIN = 8e-4
# alpha = r^2 is clamped here (r = 0.05): below it the GGX lobe is narrower than any texel the
# renderers resolve, and the LTC table's fit does not go further.
ALPHA_MIN = 2.5e-3
# The pyramid's decimation filter (binomial 1 3 3 1 / 8, kernels/pyramid.h).
PYRAMID_TAPS = (0.125, 0.375, 0.375, 0.125)
# A corner replaces p5 (or an earlier corner) only if its weight is larger by this fraction: when
# p5 is clamped onto a corner the two weights tie, and rounding must not decide.
FETCH_TIE = 1e-5
# Floor of the peak fetch's denominator: a plane facing away from +z puts its peak at infinity.
PEAK_EPS = 1e-6


def _literal(value: float | int) -> str:
    # repr round-trips the double exactly; the kernels cast to real where they use it
    return repr(int(value)) if isinstance(value, int) else repr(float(value))


def defines() -> tuple[tuple[str, str], ...]:
    """``(name, value)`` of every define the kernels read from this module (each one checked by
    the kernels that use it; SCENE_STRIDE is the host's: the kernels only read fields)."""
    assert PYRAMID_TAPS == PYRAMID_TAPS[::-1], "the pyramid's filter is symmetric (kernels/pyramid.h)"
    out = [(f"SCENE_{name.upper()}", _literal(offset)) for name, offset in SCENE_OFFSETS.items()]
    out += [(f"FETCH_{name.upper()}", _literal(mode)) for name, mode in FETCHES.items()]
    plain = {"TABLE_STRIDE": TABLE_STRIDE, "RECORD_STRIDE": RECORD_STRIDE, "FETCH_RECORD_STRIDE": FETCH_RECORD_STRIDE,
             "LTC_STRIDE": LTC_STRIDE, "COS_THETA_V_MIN": COS_THETA_V_MIN,
             "ALPHA_MIN": ALPHA_MIN, "PYRAMID_TAP_OUTER": PYRAMID_TAPS[0], "PYRAMID_TAP_INNER": PYRAMID_TAPS[1],
             "FETCH_TIE": FETCH_TIE, "PEAK_EPS": PEAK_EPS}
    out += [(name, _literal(value)) for name, value in plain.items()]
    return tuple(out)


def pack_scene(values: Mapping[str, object]) -> np.ndarray:
    """The scene vector ``[SCENE_STRIDE]`` float64 from one value per field of :data:`SCENE_FIELDS`
    (arrays of the field's size, or numbers)."""
    if set(values) != set(SCENE_OFFSETS):
        raise ValueError(f"pack_scene: expected the fields {sorted(SCENE_OFFSETS)}, got {sorted(values)}")
    p = np.empty(SCENE_STRIDE)
    for name, size in SCENE_FIELDS:
        value = np.asarray(values[name], np.float64).reshape(-1)
        if value.size != size:
            raise ValueError(f"pack_scene: {name} has {value.size} values, expected {size}")
        p[SCENE_OFFSETS[name]:SCENE_OFFSETS[name] + size] = value
    return p


__all__ = ["ALPHA_MIN", "COS_THETA_V_MIN", "FETCHES", "FETCH_RECORD_STRIDE", "FETCH_TIE", "LTC_STRIDE", "PEAK_EPS",
           "PYRAMID_TAPS", "RECORD_STRIDE", "SCENE_FIELDS", "SCENE_OFFSETS", "SCENE_STRIDE", "TABLE_STRIDE", "defines",
           "pack_scene"]
