"""The frozen outside set: analytic materials of the kind a new user tries, written apart from the
procedural generator (this module does not use ``reconstruct.procedural``) and never trained on.

Each material is a pure function of ``size`` returning a ``[10, size, size]`` float32 SVBRDF in
the layout of CONVENTIONS section 2 (unit normals; albedos and roughness in [0, 1]). The set is
*data*: ``tests/test_outside_set.py`` pins a SHA-256 of its float32 bytes at size 64, so a change
to any material has to be deliberate (and then it is a different outside set; say so beside any
figure measured on it).

What the set covers and the generator's families lack or draw rarely: slowly varying colours and
roughness; gentle bumps from analytic height fields (normals from the exact gradient, slopes of a
few hundredths to about 0.3); grey and tinted specular coatings between a dielectric's F0 (0.04)
and a glossy coating's (about 0.5); partial metalness (``specular = lerp(0.04, base, m)``,
``diffuse = base (1 - m)`` with ``m`` strictly inside (0, 1)); and mixes of two materials across a
smooth or a sharp boundary. Roughness stays at or above 0.12 (real coatings; it also keeps the
exact renderer at one screen sample per texel).

Everything is computed in float64 numpy from closed forms and rounded to float32 once at the end,
so the bytes do not depend on the map size's factorisation or on torch's kernels.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

Array = np.ndarray
DIELECTRIC_F0 = 0.04  # the F0 that partial metalness blends from (``lerp(0.04, base, m)``)
ROUGHNESS_FLOOR = 0.12  # no material of the set is glossier than this
SMOOTH = "smooth"  # tag: every map varies slowly (small neighbour differences)
PARTIAL_METAL = "partial_metal"  # tag: built by partial_metal() with m strictly inside (0, 1)
MIX_SMOOTH = "mix_smooth"  # tag: two materials across a smooth boundary
MIX_SHARP = "mix_sharp"  # tag: two materials across a sharp (one-pixel) boundary
TINTED = "tinted_specular"  # tag: a coloured specular that is no metal's


def srgb(r: float, g: float, b: float) -> Array:
    """Linear RGB ``[3]`` (float64) of an sRGB-encoded colour (IEC 61966-2-1)."""
    def one(c: float) -> float:
        return c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4
    return np.array([one(r), one(g), one(b)], dtype=np.float64)


def grid(size: int) -> tuple[Array, Array]:
    """World coordinates of the pixel centres in sample widths (CONVENTIONS section 2): ``x`` from
    -1/2 to 1/2 along the columns, ``y`` from 1/2 down to -1/2 along the rows; ``[size, size]``."""
    t = (np.arange(size, dtype=np.float64) + 0.5) / size - 0.5
    return np.broadcast_to(t[None, :], (size, size)), np.broadcast_to(-t[:, None], (size, size))


def waves(x: Array, y: Array, terms: tuple[tuple[float, float, float, float], ...]) -> tuple[Array, Array, Array]:
    """``h = sum a sin(2 pi (fx x + fy y) + phase)`` over ``terms`` of ``(a, fx, fy, phase)`` (frequencies
    in cycles per sample width) and its exact gradient ``(dh/dx, dh/dy)``."""
    h, hx, hy = np.zeros_like(x), np.zeros_like(x), np.zeros_like(x)
    for a, fx, fy, phase in terms:
        arg = 2 * math.pi * (fx * x + fy * y) + phase
        h = h + a * np.sin(arg)
        c = a * 2 * math.pi * np.cos(arg)
        hx, hy = hx + c * fx, hy + c * fy
    return h, hx, hy


def dimples(x: Array, y: Array, pitch: float, depth: float, width: float) -> tuple[Array, Array, Array]:
    """A hammered surface: Gaussian dents of ``depth`` and standard deviation ``width`` on a square
    lattice of ``pitch`` (alternate rows shifted by half a pitch), with the exact gradient."""
    h, hx, hy = np.zeros_like(x), np.zeros_like(x), np.zeros_like(x)
    n = int(math.ceil(0.5 / pitch)) + 2
    for i in range(-n, n + 1):
        for j in range(-n, n + 1):
            cx, cy = (j + 0.5 * (i % 2)) * pitch, i * pitch
            dx, dy = x - cx, y - cy
            g = -depth * np.exp(-(dx * dx + dy * dy) / (2 * width * width))
            h = h + g
            hx, hy = hx - g * dx / (width * width), hy - g * dy / (width * width)
    return h, hx, hy


def normals(hx: Array, hy: Array) -> Array:
    """Unit normals ``(-dh/dx, -dh/dy, 1) / norm`` of a height field's gradient, ``[3, H, W]``."""
    inv = 1.0 / np.sqrt(hx * hx + hy * hy + 1.0)
    return np.stack([-hx * inv, -hy * inv, inv])


def flat(size: int) -> Array:
    n = np.zeros((3, size, size))
    n[2] = 1.0
    return n


def smoothstep(e0: float, e1: float, a: Array) -> Array:
    t = np.clip((a - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def lerp(a: Array, b: Array, t: Array) -> Array:
    """``a + (b - a) t`` with colours ``[3]`` (or maps ``[C, H, W]``) and a weight ``[H, W]``."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if a.ndim == 1:
        a = a[:, None, None]
    if b.ndim == 1:
        b = b[:, None, None]
    return a + (b - a) * t[None]


def partial_metal(base: Array, m: Array) -> tuple[Array, Array]:
    """``(diffuse, specular)`` of partial metalness ``m`` over ``base`` ``[3, H, W]``: specular
    ``lerp(0.04, base, m)``, diffuse ``base (1 - m)`` (the metal/roughness workflow of artist data)."""
    return base * (1.0 - m)[None], DIELECTRIC_F0 + (base - DIELECTRIC_F0) * m[None]


def grey(value: float | Array, size: int) -> Array:
    v = np.broadcast_to(np.asarray(value, dtype=np.float64), (size, size))
    return np.broadcast_to(v[None], (3, size, size))


def assemble(normal: Array, diffuse: Array, roughness: Array, specular: Array) -> torch.Tensor:
    """The ``[10, H, W]`` float32 SVBRDF of the four maps (float64 in; albedos clipped to [0, 1],
    roughness to [ROUGHNESS_FLOOR, 1], normals renormalised)."""
    n = normal / np.sqrt((normal * normal).sum(axis=0, keepdims=True))
    out = np.concatenate([n, np.clip(diffuse, 0.0, 1.0), np.clip(roughness, ROUGHNESS_FLOOR, 1.0)[None],
                          np.clip(specular, 0.0, 1.0)]).astype(np.float32)
    return torch.from_numpy(np.ascontiguousarray(out))


# --- the materials --------------------------------------------------------------------------------
# Each takes the size and returns the SVBRDF; fields are functions of the world position, so a
# material looks the same at every size (only the sampling changes).


def painted_plaster(size: int) -> torch.Tensor:
    """Warm off-white wall paint over a gently undulating plaster: matte, dielectric."""
    x, y = grid(size)
    _, hx, hy = waves(x, y, ((0.004, 1.3, 0.4, 0.3), (0.003, -0.5, 1.7, 1.1), (0.0015, 2.6, 2.1, 2.0)))
    t = 0.5 + 0.5 * np.sin(2 * math.pi * (0.6 * x + 0.3 * y) + 0.4)
    diffuse = lerp(srgb(0.86, 0.82, 0.74), srgb(0.80, 0.77, 0.72), t)
    rough = 0.72 + 0.08 * np.sin(2 * math.pi * (0.4 * x - 0.7 * y))
    return assemble(normals(hx, hy), diffuse, rough, grey(DIELECTRIC_F0, size))


def glazed_ceramic(size: int) -> torch.Tensor:
    """A glossy blue glaze whose colour pools and thins slowly; a higher-index dielectric coat."""
    x, y = grid(size)
    _, hx, hy = waves(x, y, ((0.002, 0.8, 1.1, 0.0), (0.0015, -1.4, 0.6, 1.9)))
    t = smoothstep(-0.6, 0.6, np.sin(2 * math.pi * (0.7 * x + 0.5 * y) + 0.8) + 0.3 * np.cos(2 * math.pi * 1.1 * y))
    diffuse = lerp(srgb(0.16, 0.33, 0.62), srgb(0.30, 0.50, 0.78), t)
    rough = 0.16 + 0.04 * t
    return assemble(normals(hx, hy), diffuse, rough, grey(0.06, size))


def lacquered_wood(size: int) -> torch.Tensor:
    """Brown wood under a clear lacquer: colour drifting slowly across the grain, a grey coat of
    F0 0.2 (a thick polyurethane finish, brighter than bare varnish), slight waviness."""
    x, y = grid(size)
    _, hx, hy = waves(x, y, ((0.003, 0.3, 2.0, 0.5), (0.001, 0.9, 3.1, 2.2)))
    t = 0.5 + 0.35 * np.sin(2 * math.pi * (1.5 * y + 0.2 * x) + 1.0) + 0.15 * np.sin(2 * math.pi * 0.5 * x)
    diffuse = lerp(srgb(0.45, 0.27, 0.14), srgb(0.62, 0.42, 0.24), t)
    rough = 0.22 + 0.10 * (0.5 + 0.5 * np.sin(2 * math.pi * (0.5 * x + 0.25 * y) + 2.0))
    return assemble(normals(hx, hy), diffuse, rough, grey(0.2, size))


def satin_plastic(size: int) -> torch.Tensor:
    """Flat red satin plastic: roughness from 0.35 to 0.55 across the sample, F0 0.04."""
    x, y = grid(size)
    t = 0.5 + 0.5 * np.sin(2 * math.pi * (0.45 * x - 0.3 * y) + 0.2)
    diffuse = lerp(srgb(0.70, 0.09, 0.08), srgb(0.78, 0.14, 0.10), t)
    rough = 0.35 + 0.2 * smoothstep(-0.5, 0.5, x + 0.3 * y)
    return assemble(flat(size), diffuse, rough, grey(DIELECTRIC_F0, size))


def partial_metal_gold(size: int) -> torch.Tensor:
    """A gold-coloured base whose metalness ramps from 0.15 to 0.85 across the sample (worn gilt,
    metallic paint)."""
    base, m = partial_metal_gold_fields(size)
    x, y = grid(size)
    diffuse, spec = partial_metal(base, m)
    rough = 0.30 + 0.05 * np.sin(2 * math.pi * (0.5 * x + 0.5 * y))
    return assemble(flat(size), diffuse, rough, spec)


def partial_metal_gold_fields(size: int) -> tuple[Array, Array]:
    """``(base [3, H, W], m [H, W])`` of :func:`partial_metal_gold`."""
    x, y = grid(size)
    base = grey(0.0, size) + srgb(0.95, 0.80, 0.45)[:, None, None]
    m = 0.15 + 0.7 * (x + 0.5)
    return base, m


def partial_metal_copper(size: int) -> torch.Tensor:
    """Copper with slowly varying metalness (0.3 to 0.7: a metallic lacquer, or tarnish) and gentle
    bumps."""
    base, m = partial_metal_copper_fields(size)
    x, y = grid(size)
    _, hx, hy = waves(x, y, ((0.006, 1.0, 0.7, 0.0), (0.004, -0.6, 1.6, 1.2)))
    diffuse, spec = partial_metal(base, m)
    rough = 0.25 + 0.1 * (m - 0.3) / 0.4
    return assemble(normals(hx, hy), diffuse, rough, spec)


def partial_metal_copper_fields(size: int) -> tuple[Array, Array]:
    """``(base [3, H, W], m [H, W])`` of :func:`partial_metal_copper`."""
    x, y = grid(size)
    base = grey(0.0, size) + srgb(0.93, 0.62, 0.52)[:, None, None]
    blob = np.sin(2 * math.pi * (0.6 * x + 0.2 * y) + 0.5) * np.cos(2 * math.pi * (0.3 * x - 0.5 * y))
    m = 0.5 + 0.2 * blob
    return base, m


def tinted_coating(size: int) -> torch.Tensor:
    """A green-tinted glossy coat (specular 0.12 / 0.24 / 0.10) over a dark green-grey base: car
    paint or anodised finishes read like this."""
    x, y = grid(size)
    _, hx, hy = waves(x, y, ((0.002, 0.6, 0.9, 0.7),))
    t = 0.5 + 0.5 * np.sin(2 * math.pi * (0.35 * x + 0.55 * y) + 0.1)
    diffuse = lerp(srgb(0.18, 0.28, 0.20), srgb(0.25, 0.36, 0.26), t)
    spec = grey(0.0, size) + np.array([0.12, 0.24, 0.10])[:, None, None]
    rough = 0.2 + 0.05 * t
    return assemble(normals(hx, hy), diffuse, rough, spec)


def coating_ramp(size: int) -> torch.Tensor:
    """One grey diffuse under a grey specular that ramps from a dielectric's 0.04 (left) to a glossy
    coating's 0.5 (right): what the image says about F0 alone."""
    x, _ = grid(size)
    spec = grey(DIELECTRIC_F0 + (0.5 - DIELECTRIC_F0) * (x + 0.5), size)
    return assemble(flat(size), grey(0.25, size), np.full((size, size), 0.3), spec)


def roughness_ramp(size: int) -> torch.Tensor:
    """Beige dielectric whose roughness ramps from 0.15 (top) to 0.85 (bottom)."""
    _, y = grid(size)
    rough = 0.15 + 0.7 * (0.5 - y)
    diffuse = grey(0.0, size) + srgb(0.78, 0.70, 0.56)[:, None, None]
    return assemble(flat(size), diffuse, rough, grey(DIELECTRIC_F0, size))


def sand_dunes(size: int) -> torch.Tensor:
    """Matte sand-coloured relief: long dunes of RMS slope about 0.15 with a cross ripple."""
    x, y = grid(size)
    _, hx, hy = waves(x, y, ((0.02, 1.2, 0.3, 0.4), (0.008, -0.8, 2.2, 1.3), (0.004, 2.9, 1.0, 2.5)))
    t = 0.5 + 0.5 * np.sin(2 * math.pi * (0.3 * x + 0.4 * y))
    diffuse = lerp(srgb(0.76, 0.64, 0.45), srgb(0.70, 0.58, 0.40), t)
    rough = 0.8 + 0.05 * t
    return assemble(normals(hx, hy), diffuse, rough, grey(DIELECTRIC_F0, size))


def hammered_coating(size: int) -> torch.Tensor:
    """A hammered surface (shallow dents, 8 across) under a bright grey coat of F0 0.45 over a dark
    base: hammered enamel or powder coat."""
    x, y = grid(size)
    _, hx, hy = dimples(x, y, pitch=0.125, depth=0.008, width=0.03)
    diffuse = grey(0.0, size) + srgb(0.12, 0.13, 0.15)[:, None, None]
    rough = 0.3 + 0.04 * np.sin(2 * math.pi * 0.5 * (x - y))
    return assemble(normals(hx, hy), diffuse, rough, grey(0.45, size))


def matte_rubber(size: int) -> torch.Tensor:
    """Near-black rubber with a faint undulation: little diffuse, rough, F0 0.04."""
    x, y = grid(size)
    _, hx, hy = waves(x, y, ((0.003, 1.5, 1.5, 0.0), (0.002, -1.9, 0.8, 0.9)))
    diffuse = grey(0.0, size) + srgb(0.10, 0.10, 0.11)[:, None, None]
    rough = 0.88 + 0.05 * np.sin(2 * math.pi * (0.8 * x + 0.2 * y))
    return assemble(normals(hx, hy), diffuse, rough, grey(DIELECTRIC_F0, size))


def anodised_gradient(size: int) -> torch.Tensor:
    """Hue sliding from purple to teal across the sample (anodised or iridescent-looking paint), with
    a specular tinted the same way at about a third of the diffuse."""
    x, y = grid(size)
    t = smoothstep(-0.5, 0.5, 0.8 * x - 0.6 * y)
    diffuse = lerp(srgb(0.45, 0.22, 0.62), srgb(0.12, 0.55, 0.55), t)
    spec = 0.04 + 0.3 * diffuse
    rough = 0.25 + 0.1 * (0.5 + 0.5 * np.cos(2 * math.pi * 0.7 * y))
    return assemble(flat(size), diffuse, rough, spec)


def mix_paint_steel(size: int) -> torch.Tensor:
    """Matte blue paint worn away towards bare steel across a smooth, wavy boundary (a band about a
    fifth of the sample wide)."""
    x, y = grid(size)
    _, hx, hy = waves(x, y, ((0.003, 0.9, 1.3, 0.2),))
    boundary = x + 0.12 * np.sin(2 * math.pi * 1.2 * y + 0.5)
    w = smoothstep(-0.1, 0.1, boundary)  # 0: paint, 1: steel
    steel = srgb(0.77, 0.78, 0.79)
    diffuse = lerp(srgb(0.12, 0.22, 0.50), grey(0.0, size) + 0.0, w)
    spec = lerp(grey(DIELECTRIC_F0, size), steel, w)
    rough = 0.6 + (0.28 - 0.6) * w
    return assemble(normals(hx, hy), diffuse, rough, spec)


def mix_tile_grout(size: int) -> torch.Tensor:
    """A glossy white tile meeting rough grey grout at a sharp straight edge (grout in the lower
    third), both flat."""
    x, y = grid(size)
    g = (y < -1.0 / 6.0).astype(np.float64)
    diffuse = lerp(srgb(0.88, 0.88, 0.85), srgb(0.48, 0.47, 0.45), g)
    rough = 0.15 + (0.85 - 0.15) * g
    spec = lerp(grey(0.05, size), grey(DIELECTRIC_F0, size), g)
    return assemble(flat(size), diffuse, rough, spec)


def mix_gold_inlay(size: int) -> torch.Tensor:
    """A disc of polished gold (metal) inlaid in dark lacquered wood, sharp boundary."""
    x, y = grid(size)
    inside = ((x - 0.05) ** 2 + (y + 0.04) ** 2 < 0.28 ** 2).astype(np.float64)
    t = 0.5 + 0.5 * np.sin(2 * math.pi * (1.2 * y + 0.1 * x))
    wood = lerp(srgb(0.25, 0.14, 0.08), srgb(0.33, 0.19, 0.11), t)
    diffuse = lerp(wood, grey(0.0, size) + 0.0, inside)
    spec = lerp(grey(0.1, size), srgb(1.0, 0.86, 0.57), inside)
    rough = 0.28 + (0.18 - 0.28) * inside
    return assemble(flat(size), diffuse, rough, spec)


def mix_two_paints(size: int) -> torch.Tensor:
    """Two paints, glossy orange and satin grey-blue, blended smoothly along a diagonal (a fade)."""
    x, y = grid(size)
    w = smoothstep(-0.35, 0.35, x + y)
    diffuse = lerp(srgb(0.85, 0.45, 0.12), srgb(0.42, 0.48, 0.58), w)
    rough = 0.18 + (0.5 - 0.18) * w
    spec = lerp(grey(0.05, size), grey(DIELECTRIC_F0, size), w)
    _, hx, hy = waves(x, y, ((0.0015, 1.7, -0.9, 0.3),))
    return assemble(normals(hx, hy), diffuse, rough, spec)


@dataclass(frozen=True)
class OutsideMaterial:
    name: str
    make: Callable[[int], torch.Tensor]
    tags: frozenset[str]


OUTSIDE_MATERIALS: tuple[OutsideMaterial, ...] = tuple(
    OutsideMaterial(f.__name__, f, frozenset(tags)) for f, tags in (
        (painted_plaster, {SMOOTH}),
        (glazed_ceramic, {SMOOTH}),
        (lacquered_wood, {SMOOTH}),
        (satin_plastic, {SMOOTH}),
        (partial_metal_gold, {SMOOTH, PARTIAL_METAL}),
        (partial_metal_copper, {SMOOTH, PARTIAL_METAL}),
        (tinted_coating, {SMOOTH, TINTED}),
        (coating_ramp, {SMOOTH}),
        (roughness_ramp, {SMOOTH}),
        (sand_dunes, {SMOOTH}),
        (hammered_coating, set()),
        (matte_rubber, {SMOOTH}),
        (anodised_gradient, {SMOOTH, TINTED}),
        (mix_paint_steel, {MIX_SMOOTH}),
        (mix_tile_grout, {MIX_SHARP}),
        (mix_gold_inlay, {MIX_SHARP}),
        (mix_two_paints, {SMOOTH, MIX_SMOOTH}),
    ))

PARTIAL_METAL_FIELDS = {"partial_metal_gold": partial_metal_gold_fields,
                        "partial_metal_copper": partial_metal_copper_fields}


def outside_materials(size: int) -> tuple[list[str], torch.Tensor]:
    """The names and the ``[N, 10, size, size]`` float32 maps of the whole outside set."""
    size = int(size)
    if size < 4:
        raise ValueError(f"size {size} too small (at least 4)")
    return [m.name for m in OUTSIDE_MATERIALS], torch.stack([m.make(size) for m in OUTSIDE_MATERIALS])


__all__ = ["OUTSIDE_MATERIALS", "OutsideMaterial", "outside_materials", "PARTIAL_METAL_FIELDS"]
