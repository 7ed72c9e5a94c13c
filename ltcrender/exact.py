"""Brute-force reference renderer of Eq. 1 and the point-light baseline (``kernels/exact_render.cl``).

:func:`render_exact` integrates Eq. 1 over the whole screen: every pattern texel is a small planar
emitter, sampled at the centres of an ``SS x SS`` grid of sub-cells (stratified and
deterministic, so a render is exactly repeatable)::

    pixel = sum_p brdf_cos(n, v, l) * intensity * pattern(p) * cos_light / d^2 * dA

with ``d = |p - x|``, ``l = (p - x) / d``, ``cos_light = dot(light_normal, -l)`` (one-sided: zero
when <= 0), ``dA`` the texel area divided by ``SS^2``, ``v = normalize(camera - x)``, ``x`` the
texel's world point and ``n`` the map's (shading) normal. Pattern texel ``(i, j)`` of a
``[3, Hp, Wp]`` pattern covers ``corner0 + ((j + a) / Wp) e1 + ((i + b) / Hp) e2``,
``a, b in [0, 1]``, ``e1 = corner1 - corner0``, ``e2 = corner3 - corner0`` (the corners of
:meth:`CaptureSetup.light_corners`). The BRDF is ``kernels/brdf.h``'s (CONVENTIONS section 3).

:func:`render_exact_parts` gives the same render taken apart in the albedos, for exact images of
other albedos over the same normals and roughness (:func:`compose_exact_parts`).

:func:`render_point_light` is the paper's point-light baseline: ``pixel = brdf_cos * I / d^2``.

Automatic supersampling (``supersample=None``): a screen texel of edge ``t`` seen from the
sample spans at most ``theta = t / d_min`` radians, ``d_min`` the smallest distance from a map
texel to the screen's plane. The GGX lobe is about ``alpha`` wide (``alpha = max(r_min^2,
2.5e-3)``, ``r_min`` the smallest roughness in the maps), and the sub-sample spacing
``theta / SS`` is kept below a third of it: ``SS = ceil(3 theta / alpha)``, clamped to ``[1, 8]``.
With the default setup and a 256 x 256 pattern (``theta = 1/256``) this gives SS = 1 for
``r >= 0.11``, 2 for ``0.077 <= r < 0.11``, 3, 4 and at most 5 for ``r < 0.054`` (alpha's clamp).
Measured on a glossy material (ks = 0.9) under a random 256 x 256 pattern, the brightest pixel's
relative change from that SS to SS = 16 is 3e-5 (r = 0.2, SS = 1), 2e-4 (r = 0.1, SS = 2) and
3.5e-3 (r = 0.05, SS = 5); the error falls as 1 / SS^2 (midpoint rule), so pass a larger
``supersample`` where a tighter reference is needed.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import torch

from . import runtime
from .checks import as_numpy, check_pattern, check_svbrdf
from .geometry import CaptureSetup
from .kernel_interface import ALPHA_MIN

AUTO_SUPERSAMPLE_MAX = 8
AUTO_SPACING_FRACTION = 1.0 / 3.0  # sub-sample spacing / lobe width
SUPERSAMPLE_MAX = 64
VECTOR_WIDTH = 8  # screen samples per vector in render_exact (BRDF_VECTOR_WIDTH)
_KERNEL_FILE = "exact_render.cl"


# ---------------------------------------------------------------------------------- input checks
def _as_array(name: str, value, ndim: int) -> np.ndarray:
    """``value`` as a finite float64 array of ``ndim`` dimensions, else ValueError naming it."""
    array = np.asarray(as_numpy(value, name, ndim), dtype=np.float64)
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name}: contains NaN or inf ({int(np.sum(~np.isfinite(array)))} values)")
    return array


def _check_svbrdf(svbrdf) -> np.ndarray:
    check_svbrdf(svbrdf)
    return _as_array("svbrdf", svbrdf, 4)


def _check_pattern(pattern) -> np.ndarray:
    check_pattern(pattern)
    return _as_array("pattern", pattern, 3)


def _check_setup(setup) -> CaptureSetup:
    setup = setup or CaptureSetup()
    if not isinstance(setup, CaptureSetup):
        raise ValueError(f"setup: expected a CaptureSetup or None, got {type(setup).__name__}")
    return setup


def _check_precision(precision) -> str:
    if precision not in ("float", "double"):
        raise ValueError(f"precision: expected 'float' or 'double', got {precision!r}")
    return precision


def _check_supersample(supersample) -> int:
    if isinstance(supersample, bool) or not isinstance(supersample, (int, np.integer)):
        raise ValueError(f"supersample: expected a positive integer or None, got {supersample!r}")
    if supersample < 1:
        raise ValueError(f"supersample: must be positive, got {supersample}")
    if supersample > SUPERSAMPLE_MAX:
        raise ValueError(f"supersample: at most {SUPERSAMPLE_MAX} sub-samples per texel axis, got {supersample}")
    return int(supersample)


# ---------------------------------------------------------------------------------- geometry
def _screen(setup: CaptureSetup) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    corners = np.asarray(setup.light_corners(), np.float64)
    normal = np.asarray(setup.light_normal(), np.float64)
    return corners[0], corners[1] - corners[0], corners[3] - corners[0], normal / np.linalg.norm(normal)


def auto_supersample(svbrdf, pattern_shape: Sequence[int], setup: CaptureSetup | None = None,
                     points: np.ndarray | None = None) -> int:
    """The supersampling :func:`render_exact` picks when ``supersample=None`` (module docstring).

    ``svbrdf``: ``[B, 10, H, W]`` tensor or array (only roughness and the map size are used);
    ``pattern_shape``: ``(3, Hp, Wp)`` or ``(Hp, Wp)``; ``points``: the texels' world points
    (``[H, W, 3]``, default ``setup.surface_points``). Returns an int in ``[1, 8]``.
    """
    setup = _check_setup(setup)
    r = svbrdf[:, 6]
    r_min = float(r.min().item() if isinstance(r, torch.Tensor) else np.min(r))
    alpha = max(r_min * r_min, ALPHA_MIN)
    hp, wp = (int(pattern_shape[-2]), int(pattern_shape[-1]))
    c0, e1, e2, normal = _screen(setup)
    texel = max(np.linalg.norm(e1) / wp, np.linalg.norm(e2) / hp)
    if points is None:
        points = setup.surface_points(int(svbrdf.shape[-2]), int(svbrdf.shape[-1]))
    d_min = float(np.min((points - c0) @ normal))
    if d_min <= 0:  # some texel lies behind the screen's plane: no bound, use the cap
        return AUTO_SUPERSAMPLE_MAX
    theta = texel / d_min
    return int(min(max(math.ceil(theta / (AUTO_SPACING_FRACTION * alpha) - 1e-9), 1), AUTO_SUPERSAMPLE_MAX))


# ---------------------------------------------------------------------------------- kernels
def _launch(kernel_name: str, precision: str, n_items: int, *args) -> None:
    import pyopencl as cl

    program = runtime.get_program(_KERNEL_FILE, precision, (("BRDF_VECTOR_WIDTH", str(VECTOR_WIDTH)),))
    kernel = cl.Kernel(program, kernel_name)
    queue = runtime.get_runtime().queue
    kernel(queue, (runtime.padded(n_items),), (runtime.LOCAL_SIZE,), *args)


def _emission(pattern: np.ndarray, ss: int, dtype: np.dtype) -> tuple[np.ndarray, int]:
    """``[Hp, 3, wpad]``: the pattern repeated ``ss`` times along each row, zero-padded."""
    _, hp, wp = pattern.shape
    wpad = -(-wp * ss // VECTOR_WIDTH) * VECTOR_WIDTH
    out = np.zeros((hp, 3, wpad), dtype)
    out[:, :, : wp * ss] = np.repeat(pattern.transpose(1, 0, 2), ss, axis=2)
    return out, wpad


def _output(out: np.ndarray, like) -> torch.Tensor:
    result = torch.from_numpy(out)
    if isinstance(like, torch.Tensor) and like.device.type != "cpu":
        result = result.to(like.device)
    return result


def _check_points(points, height: int, width: int, setup: CaptureSetup) -> np.ndarray:
    if points is None:
        return setup.surface_points(height, width)
    p = _as_array("points", points, 3)
    if p.shape != (height, width, 3):
        raise ValueError(f"points: expected [H, W, 3] = [{height}, {width}, 3] world points, got {p.shape}")
    return p


def _render_exact(svbrdf, pattern, setup, supersample, precision, kernel_name: str, points=None,
                  channels: int = 3, max_level: int | None = None, parts: bool = False) -> torch.Tensor:
    """One launch of an exact kernel; ``max_level`` (not None) adds the adaptive kernel's arguments:
    the block levels up to it and ``parts``."""
    precision = _check_precision(precision)
    maps = _check_svbrdf(svbrdf)
    pat = _check_pattern(pattern)
    setup = _check_setup(setup)
    world = _check_points(points, maps.shape[2], maps.shape[3], setup)
    ss = auto_supersample(maps, pat.shape, setup, world) if supersample is None else _check_supersample(supersample)
    dtype = runtime.real_dtype(precision)
    batch, _, height, width = maps.shape
    _, hp, wp = pat.shape
    c0, e1, e2, normal = _screen(setup)
    d_area = float(np.linalg.norm(np.cross(e1, e2))) / (hp * wp * ss * ss)
    geom = np.concatenate([c0, e1, e2, setup.camera_position(), normal, [setup.intensity * d_area]]).astype(dtype)
    emission, wpad = _emission(pat, ss, dtype)
    arrays = [np.ascontiguousarray(maps, dtype), np.ascontiguousarray(world, dtype), geom, emission]
    tail: tuple = ()
    if max_level is not None:
        # the scale is intensity dA, dA a sub-sample's area; blocks sum whole texels, so their
        # emission is scaled back by SS^2
        levels, info = _block_levels(pat.astype(np.float64) * (ss * ss), max_level, dtype)
        texel_edge = max(np.linalg.norm(e1) / wp, np.linalg.norm(e2) / hp)
        arrays += [levels, info]
        tail = (np.int32(max_level), dtype.type(texel_edge), dtype.type(AUTO_SPACING_FRACTION), np.int32(parts))
    out = np.empty((batch, channels, height, width), dtype)
    out_buf = runtime.empty_device(out.nbytes)
    with runtime.Submission() as sub:
        shared = [sub.share(a) for a in arrays]
        _launch(kernel_name, precision, batch * height * width, *shared[:4],
                *(np.int32(n) for n in (batch, height, width, hp, wp, ss, wpad)), out_buf, *shared[4:], *tail)
        runtime.from_device(out_buf, out)
    return _output(out, svbrdf)


def render_exact(svbrdf: torch.Tensor, pattern: torch.Tensor, setup: CaptureSetup | None = None,
                 supersample: int | None = None, precision: str = "float",
                 points: np.ndarray | None = None) -> torch.Tensor:
    """Eq. 1 by brute force over the whole screen: the reference of every accuracy figure.

    Args:
        svbrdf: ``[B, 10, H, W]`` float tensor (any float dtype; a numpy array also works) in the
            CONVENTIONS layout: unit normal (``| |n| - 1 | <= checks.NORMAL_TOLERANCE``, not renormalised),
            diffuse albedo, roughness, specular albedo, all albedos and roughness in ``[0, 1]``.
        pattern: ``[3, Hp, Wp]`` float tensor, the screen's RGB pattern, values in ``[0, 1]``
            (row 0 at the screen's ``+y`` edge, column 0 at its ``-x`` edge).
        setup: the capture geometry; ``None`` means ``CaptureSetup()``. Its ``intensity`` scales
            the emitted radiance.
        supersample: sub-samples per pattern texel along each axis (``SS``; ``SS^2`` per texel),
            a positive int up to 64, or ``None`` for the automatic choice (module docstring,
            :func:`auto_supersample`).
        precision: ``"float"`` or ``"double"`` (the kernel's double build, for tests).
        points: ``[H, W, 3]`` world points of the texels, for surfaces other than the sample
            square (a whole table seen by a camera); ``None`` means ``setup.surface_points(H, W)``.
            The view vector of each texel still points to ``setup.camera_position()``.

    Returns:
        ``[B, 3, H, W]`` linear radiance, ``torch.float32`` (``torch.float64`` for
        ``precision="double"``), on ``svbrdf``'s device. Not differentiable.

    Raises:
        ValueError: naming the argument: wrong shape or channel count, NaN or inf, normals of zero
            or non-unit length, values outside ``[0, 1]``, a non-positive ``supersample``.
        DeviceError: no OpenCL device (or no double precision for ``precision="double"``).
    """
    return _render_exact(svbrdf, pattern, setup, supersample, precision, "render_exact", points)


EXACT_PARTS = 9  # render_exact_parts' channels: P_d, P_a, P_b, RGB each


def render_exact_parts(svbrdf: torch.Tensor, pattern: torch.Tensor, setup: CaptureSetup | None = None,
                       supersample: int | None = None, precision: str = "float") -> torch.Tensor:
    """:func:`render_exact` taken apart in the albedos.

    At a fixed normal and roughness the pixel is affine in the diffuse albedo ``kd`` and the
    specular albedo ``ks`` (Schlick's ``F = ks + (1 - ks) S`` is), channel by channel::

        pixel = kd * P_d + ks * P_a + P_b

    so one pass gives the exact image of any albedos over these normals and roughness
    (:func:`compose_exact_parts`). Same sums, samples and supersampling as :func:`render_exact`
    (``supersample=None`` picks it from the roughness alone, so the parts and the render agree).

    Args: as :func:`render_exact` (the maps' albedos are checked but not used).

    Returns:
        ``[B, 9, H, W]``: ``P_d`` (3), ``P_a`` (3), ``P_b`` (3), float32 (float64 for
        ``precision="double"``), on ``svbrdf``'s device.
    """
    return _render_exact(svbrdf, pattern, setup, supersample, precision, "render_exact_parts",
                         channels=EXACT_PARTS)


def compose_exact_parts(parts: torch.Tensor, diffuse: torch.Tensor, specular: torch.Tensor) -> torch.Tensor:
    """The exact image ``[B, 3, H, W]`` of albedos ``diffuse``, ``specular`` (``[B, 3, H, W]``
    each) over the normals and roughness :func:`render_exact_parts` rendered ``parts`` for."""
    if parts.shape[1] != EXACT_PARTS or diffuse.shape != specular.shape or parts.shape[2:] != diffuse.shape[2:]:
        raise ValueError(f"parts [B, {EXACT_PARTS}, H, W] and albedos [B, 3, H, W] expected, got "
                         f"{tuple(parts.shape)}, {tuple(diffuse.shape)}, {tuple(specular.shape)}")
    return diffuse * parts[:, 0:3] + specular * parts[:, 3:6] + parts[:, 6:9]


# A block spans at most this share of the screen's edge (8 x 8 texels of a 256 x 256 pattern): the
# diffuse term and wide lobes vary on the scale of the screen's distance, and the midpoint rule's
# second-order error grows with the block's size against it.
ADAPTIVE_BLOCK_FRACTION = 1.0 / 32.0


def adaptive_max_level(pattern_shape: Sequence[int]) -> int:
    """The coarsest block level :func:`render_exact_adaptive` uses for a ``(..., Hp, Wp)`` pattern:
    the largest ``L`` with ``2^L <= ADAPTIVE_BLOCK_FRACTION * max(Hp, Wp)``, at least 0."""
    room = ADAPTIVE_BLOCK_FRACTION * max(int(pattern_shape[-2]), int(pattern_shape[-1]))
    return max(int(math.floor(math.log2(room) + 1e-9)), 0) if room >= 1 else 0


def _block_levels(pattern: np.ndarray, max_level: int, dtype: np.dtype) -> tuple[np.ndarray, np.ndarray]:
    """The adaptive kernel's ``levels`` buffer and ``level_info`` (kernels/exact_render.cl): for each
    ``L = 1..max_level`` the pattern summed over blocks of ``2^L x 2^L`` texels, with each colour
    channel's emission-weighted centroid in the screen's parameters."""
    _, hp, wp = pattern.shape
    u = (np.arange(wp) + 0.5) / wp
    v = (np.arange(hp) + 0.5) / hp
    chunks, info, offset = [], [0, 0, 0], 0
    for level in range(1, max_level + 1):
        b = 2**level
        rows, cols = -(-hp // b), -(-wp // b)
        cols_pad = -(-cols // VECTOR_WIDTH) * VECTOR_WIDTH
        padded = np.zeros((3, rows * b, cols * b))
        padded[:, :hp, :wp] = pattern
        uu = np.zeros(cols * b)
        uu[:wp] = u
        vv = np.zeros(rows * b)
        vv[:hp] = v
        blocks = padded.reshape(3, rows, b, cols, b)
        total = blocks.sum(axis=(2, 4))  # [3, rows, cols]
        mu = (blocks * uu.reshape(1, 1, 1, cols, b)).sum(axis=(2, 4))
        mv = (blocks * vv.reshape(1, rows, b, 1, 1)).sum(axis=(2, 4))
        centre_u = np.minimum((np.arange(cols) + 0.5) * b, wp) / wp
        centre_v = np.minimum((np.arange(rows) + 0.5) * b, hp) / hp
        safe = np.where(total > 0, total, 1.0)
        cu = np.where(total > 0, mu / safe, centre_u[None, None, :])
        cv = np.where(total > 0, mv / safe, centre_v[None, :, None])
        out = np.zeros((rows, 9, cols_pad))
        out[:, 3:9, :] = 0.5  # padding lanes: a point on the screen, no emission
        out[:, 0:3, :cols] = total.transpose(1, 0, 2)
        out[:, 3:6, :cols] = cu.transpose(1, 0, 2)
        out[:, 6:9, :cols] = cv.transpose(1, 0, 2)
        chunks.append(out.reshape(-1))
        info += [offset, rows, cols_pad]
        offset += out.size
    levels = np.concatenate(chunks) if chunks else np.zeros(1)
    return levels.astype(dtype), np.asarray(info, np.int32)


def render_exact_adaptive(svbrdf: torch.Tensor, pattern: torch.Tensor, setup: CaptureSetup | None = None,
                          supersample: int | None = None, precision: str = "float", parts: bool = False,
                          max_level: int | None = None) -> torch.Tensor:
    """:func:`render_exact` (``parts=True``: :func:`render_exact_parts`) with the screen summed as
    coarsely as each texel's lobe allows where each part of the screen lies.

    The fixed rule samples every texel's whole screen as finely as the glossiest texel's peak needs.
    Here the screen is summed in blocks of ``2^L x 2^L`` pattern texels (``L = 0``: texels with
    ``supersample`` sub-samples, as :func:`render_exact`), each colour channel of a block evaluated
    at that channel's emission-weighted centroid with the block's summed emission: the midpoint
    rule's first-order term vanishes for any pattern inside a block, and the second-order one is
    what the sampling rule bounds. Level ``L`` is used where ``2^L theta <= AUTO_SPACING_FRACTION *
    max(alpha, delta / 4)``: ``theta`` a screen texel's angle from the texel (at its distance to the
    screen's plane), ``alpha`` its lobe's width, ``delta`` the angle from its mirror direction (the
    GGX lobe varies on the scale ``delta / 4`` away from its peak). So a rough texel sums coarse
    blocks everywhere, a glossy one fine samples in a window around its mirror point and coarser
    blocks in rings beyond (kernels/exact_render.cl), up to ``max_level`` (default
    :func:`adaptive_max_level`: blocks of at most 1/32 of the screen's edge, where the diffuse term's
    variation over a block stays small). A texel whose mirror ray misses the screen's plane sums the
    whole screen at its finest level. Same arguments (but ``points``: the sample square only) and result as
    :func:`render_exact`
    (``max_level=0``: its samples exactly); accuracy and speed against it: ``tests/test_exact_render.py``
    and BENCHMARKS.md (exact-adaptive: 2e-4 on rough materials, within the fixed rule's own
    supersampling error on glossy ones, 13.8x faster over 8 training materials).
    """
    if max_level is None:
        max_level = adaptive_max_level(_check_pattern(pattern).shape)
    if isinstance(max_level, bool) or not isinstance(max_level, int) or not 0 <= max_level <= 8:
        raise ValueError(f"max_level: expected an integer in [0, 8] or None, got {max_level!r}")
    return _render_exact(svbrdf, pattern, setup, supersample, precision, "render_exact_adaptive",
                         channels=EXACT_PARTS if parts else 3, max_level=max_level, parts=parts)


def render_exact_scalar(svbrdf: torch.Tensor, pattern: torch.Tensor, setup: CaptureSetup | None = None,
                        supersample: int = 1, precision: str = "double") -> torch.Tensor:
    """:func:`render_exact` computed one screen sample at a time through ``brdf_cos`` (slow).

    Same arguments, shapes and result as :func:`render_exact` (``supersample`` must be given);
    it exists to check the vectorised kernel against the BRDF's one definition on small cases.
    """
    return _render_exact(svbrdf, pattern, setup, _check_supersample(supersample), precision,
                         "render_exact_scalar")


def render_point_light(svbrdf: torch.Tensor, light_position: Sequence[float], intensity: float = 1.0,
                       setup: CaptureSetup | None = None, precision: str = "float") -> torch.Tensor:
    """The paper's point-light baseline: ``pixel = brdf_cos(n, v, l) * I / d^2``.

    Args:
        svbrdf: ``[B, 10, H, W]`` float tensor, as for :func:`render_exact` (unit normals within
            ``checks.NORMAL_TOLERANCE``, not renormalised).
        light_position: ``(3,)`` world position of the light (x, y, z).
        intensity: radiant intensity ``I`` of the light (a finite number >= 0).
        setup: gives the camera position and the map's world points; ``None`` means
            ``CaptureSetup()``. Its ``intensity`` and screen are not used.
        precision: ``"float"`` or ``"double"``.

    Returns:
        ``[B, 3, H, W]`` linear radiance, ``torch.float32`` (``torch.float64`` for
        ``precision="double"``), with ``l = normalize(light - x)``, ``d = |light - x|``,
        ``v = normalize(camera - x)``.

    Raises:
        ValueError: naming the argument (bad svbrdf as for :func:`render_exact`, a light position
            that is not 3 finite numbers, a negative or non-finite intensity).
    """
    precision = _check_precision(precision)
    maps = _check_svbrdf(svbrdf)
    setup = _check_setup(setup)
    light = _as_array("light_position", light_position, 1)
    if light.shape != (3,):
        raise ValueError(f"light_position: expected 3 numbers (x, y, z), got shape {light.shape}")
    if isinstance(intensity, bool) or not isinstance(intensity, (int, float, np.floating, np.integer)):
        raise ValueError(f"intensity: expected a number, got {intensity!r}")
    if not (math.isfinite(intensity) and intensity >= 0):
        raise ValueError(f"intensity: must be a finite number >= 0, got {intensity}")
    dtype = runtime.real_dtype(precision)
    batch, _, height, width = maps.shape
    geom = np.concatenate([setup.camera_position(), light, [float(intensity), 0.0]]).astype(dtype)
    points = np.ascontiguousarray(setup.surface_points(height, width), dtype)
    maps_d = np.ascontiguousarray(maps, dtype)
    out = np.empty((batch, 3, height, width), dtype)
    out_buf = runtime.empty_device(out.nbytes)
    with runtime.Submission() as sub:
        _launch("render_point", precision, batch * height * width, *(sub.share(a) for a in (maps_d, points, geom)),
                *(np.int32(n) for n in (batch, height, width)), out_buf)
        runtime.from_device(out_buf, out)
    return _output(out, svbrdf)
