"""The second frozen outside set (B), written 2026-12-24 before any model was scored on it.

The first outside set (``reconstruct.outside_set``) has been looked at by every ship test since it
was frozen, and the sixth restart's loss on it traced to its rough dielectrics (README, *The shipped
model*). A change of the training prior aimed at that loss would be chosen on that set, so it could
no longer judge the change. Set B is for that judgement: materials a user photographs, written
apart from the generator (this module does not use ``reconstruct.procedural``), balanced between
rough and glossy and between metals and dielectrics as the world has them (rough metals included:
sandblasted aluminium, cast iron), never trained on and never used to pick a recipe.

Same contract as the first set: each material is a pure function of ``size`` returning a
``[10, size, size]`` float32 SVBRDF (CONVENTIONS section 2), computed in float64 from closed forms
with the first set's helpers and rounded to float32 once; ``tests/test_outside_set_b.py`` pins a
SHA-256 of the set's bytes at size 64, so a change is deliberate and makes it a different set.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from .outside_set import (
    DIELECTRIC_F0,
    MIX_SMOOTH,
    PARTIAL_METAL,
    SMOOTH,
    OutsideMaterial,
    assemble,
    dimples,
    flat,
    grey,
    grid,
    lerp,
    normals,
    partial_metal,
    smoothstep,
    srgb,
    waves,
)

ROUGH_DIELECTRIC = "rough_dielectric"  # tag: roughness at or above 0.7 over most of it, F0 0.04
ROUGH_METAL = "rough_metal"  # tag: a metal at roughness 0.65 or more
GLOSSY = "glossy"  # tag: roughness at or below 0.25 over most of it
METAL = "metal"  # tag: a metal over some of it (metalness 1 there)


def metal(base: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray]:
    """``(diffuse, specular)`` of a pure metal of sRGB colour ``base``: no diffuse, specular = base."""
    return grey(0.0, size) + 0.0, grey(0.0, size) + base[:, None, None]


def raw_concrete(size: int) -> torch.Tensor:
    """Grey cast concrete: very rough, faint pores and a slow stain."""
    x, y = grid(size)
    _, hx, hy = waves(x, y, ((0.002, 3.1, 2.3, 0.2), (0.0015, -2.7, 3.7, 1.4), (0.001, 5.3, -4.1, 2.9)))
    t = 0.5 + 0.5 * np.sin(2 * math.pi * (0.35 * x - 0.45 * y) + 1.2)
    diffuse = lerp(srgb(0.55, 0.54, 0.51), srgb(0.47, 0.46, 0.44), t)
    rough = 0.86 + 0.06 * np.sin(2 * math.pi * (0.9 * x + 0.6 * y) + 0.3)
    return assemble(normals(hx, hy), diffuse, rough, grey(DIELECTRIC_F0, size))


def terracotta(size: int) -> torch.Tensor:
    """Unglazed terracotta tile: orange-red clay, rough, gently uneven."""
    x, y = grid(size)
    _, hx, hy = waves(x, y, ((0.006, 0.9, 0.5, 0.7), (0.003, -1.3, 1.8, 2.1)))
    t = 0.5 + 0.5 * np.sin(2 * math.pi * (0.5 * x + 0.2 * y) + 2.4)
    diffuse = lerp(srgb(0.72, 0.38, 0.24), srgb(0.66, 0.33, 0.21), t)
    rough = 0.76 + 0.05 * t
    return assemble(normals(hx, hy), diffuse, rough, grey(DIELECTRIC_F0, size))


def felt_fabric(size: int) -> torch.Tensor:
    """Saturated green felt: the roughest of the set, a soft weave-scale undulation."""
    x, y = grid(size)
    _, hx, hy = waves(x, y, ((0.0015, 6.0, 6.0, 0.0), (0.0015, -6.0, 6.0, 1.0)))
    t = 0.5 + 0.5 * np.sin(2 * math.pi * 0.4 * (x + y))
    diffuse = lerp(srgb(0.16, 0.45, 0.22), srgb(0.13, 0.40, 0.19), t)
    rough = np.full((size, size), 0.95)
    return assemble(normals(hx, hy), diffuse, rough, grey(DIELECTRIC_F0, size))


def slate(size: int) -> torch.Tensor:
    """Dark blue-grey slate: cleft relief of long low ridges, roughness 0.6 to 0.7."""
    x, y = grid(size)
    _, hx, hy = waves(x, y, ((0.012, 1.6, 0.4, 0.9), (0.005, 2.8, -0.7, 0.1)))
    t = 0.5 + 0.5 * np.sin(2 * math.pi * (0.2 * x + 0.7 * y) + 0.6)
    diffuse = lerp(srgb(0.24, 0.27, 0.31), srgb(0.30, 0.32, 0.35), t)
    rough = 0.6 + 0.1 * t
    return assemble(normals(hx, hy), diffuse, rough, grey(DIELECTRIC_F0, size))


def leather(size: int) -> torch.Tensor:
    """Brown leather: a fine pebbled grain (dents 12 across), satin, F0 0.04."""
    x, y = grid(size)
    _, hx, hy = dimples(x, y, pitch=1.0 / 12.0, depth=0.003, width=0.018)
    t = 0.5 + 0.5 * np.sin(2 * math.pi * (0.3 * x + 0.3 * y) + 0.9)
    diffuse = lerp(srgb(0.42, 0.24, 0.13), srgb(0.50, 0.30, 0.17), t)
    rough = 0.55 + 0.08 * t
    return assemble(normals(hx, hy), diffuse, rough, grey(DIELECTRIC_F0, size))


def oiled_wood(size: int) -> torch.Tensor:
    """Light oak finished with oil (no film): grain bands along y, roughness about 0.45, F0 0.04."""
    x, y = grid(size)
    _, hx, hy = waves(x, y, ((0.0015, 0.2, 4.0, 0.4),))
    grain = 0.5 + 0.5 * np.sin(2 * math.pi * (3.5 * y + 0.3 * np.sin(2 * math.pi * 0.8 * x)))
    diffuse = lerp(srgb(0.78, 0.62, 0.42), srgb(0.66, 0.50, 0.32), grain)
    rough = 0.42 + 0.08 * grain
    return assemble(normals(hx, hy), diffuse, rough, grey(DIELECTRIC_F0, size))


def polished_marble(size: int) -> torch.Tensor:
    """Polished white marble with soft grey veins: glossy, flat, F0 0.045."""
    x, y = grid(size)
    warp = 0.15 * np.sin(2 * math.pi * (1.3 * y + 0.2)) + 0.08 * np.sin(2 * math.pi * (2.1 * x - 0.7 * y))
    vein = np.exp(-(np.sin(2 * math.pi * (0.9 * x + 0.4 * y + warp))) ** 2 / 0.02)
    diffuse = lerp(srgb(0.90, 0.89, 0.86), srgb(0.55, 0.55, 0.56), vein)
    rough = 0.14 + 0.03 * vein
    return assemble(flat(size), diffuse, rough, grey(0.045, size))


def sandblasted_aluminium(size: int) -> torch.Tensor:
    """Bead-blasted aluminium: a bright metal, rough (0.65 to 0.75), faint unevenness."""
    x, y = grid(size)
    _, hx, hy = waves(x, y, ((0.001, 4.2, 3.3, 0.5), (0.001, -3.6, 4.8, 1.7)))
    diffuse, spec = metal(srgb(0.91, 0.92, 0.92), size)
    rough = 0.7 + 0.05 * np.sin(2 * math.pi * (0.5 * x - 0.4 * y) + 0.2)
    return assemble(normals(hx, hy), diffuse, rough, spec)


def cast_iron(size: int) -> torch.Tensor:
    """Bare cast iron: a dark grey metal, very rough (0.8 to 0.9), pitted (dents 10 across)."""
    x, y = grid(size)
    _, hx, hy = dimples(x, y, pitch=0.1, depth=0.004, width=0.02)
    diffuse, spec = metal(srgb(0.53, 0.51, 0.49), size)
    rough = 0.85 + 0.05 * np.sin(2 * math.pi * (0.6 * x + 0.3 * y) + 1.0)
    return assemble(normals(hx, hy), diffuse, rough, spec)


def polished_brass(size: int) -> torch.Tensor:
    """Polished brass plate: glossy yellow metal, flat, roughness 0.15 to 0.2."""
    x, y = grid(size)
    diffuse, spec = metal(srgb(0.91, 0.78, 0.42), size)
    rough = 0.15 + 0.05 * (0.5 + 0.5 * np.sin(2 * math.pi * (0.4 * x + 0.6 * y)))
    return assemble(flat(size), diffuse, rough, spec)


def brushed_nickel(size: int) -> torch.Tensor:
    """Satin nickel: a warm light metal at roughness 0.4 with faint brushing ripples along x."""
    x, y = grid(size)
    _, hx, hy = waves(x, y, ((0.0008, 0.0, 9.0, 0.0), (0.0005, 0.3, 14.0, 1.1)))
    diffuse, spec = metal(srgb(0.83, 0.80, 0.74), size)
    rough = 0.38 + 0.04 * np.sin(2 * math.pi * 0.7 * x)
    return assemble(normals(hx, hy), diffuse, rough, spec)


def rusted_steel(size: int) -> torch.Tensor:
    """Steel plate rusting: rough orange-brown rust (a dielectric) over most of it, bare steel
    showing through in smooth-edged patches; metalness goes from 0 to 1 across each patch's rim."""
    x, y = grid(size)
    _, hx, hy = waves(x, y, ((0.004, 1.1, 0.8, 0.3), (0.002, -2.3, 1.9, 2.2)))
    field = np.sin(2 * math.pi * (0.9 * x + 0.3 * y) + 0.4) * np.cos(2 * math.pi * (0.5 * x - 0.8 * y) + 1.3)
    m = smoothstep(0.1, 0.7, field)  # 1: bare steel
    base = lerp(srgb(0.45, 0.20, 0.09), srgb(0.60, 0.61, 0.62), m)
    diffuse, spec = partial_metal(base, m)
    rough = 0.85 + (0.45 - 0.85) * m
    return assemble(normals(hx, hy), diffuse, rough, spec)


def copper_patina(size: int) -> torch.Tensor:
    """Weathered copper: rough blue-green verdigris (a dielectric) receding from a band of polished
    copper along a smooth, wavy boundary."""
    x, y = grid(size)
    _, hx, hy = waves(x, y, ((0.003, 1.4, 0.9, 1.0),))
    w = smoothstep(-0.1, 0.1, y - 0.15 * np.sin(2 * math.pi * 1.1 * x + 0.3))  # 1: copper (upper part)
    diffuse = lerp(srgb(0.35, 0.62, 0.55), grey(0.0, size) + 0.0, w)
    spec = lerp(grey(DIELECTRIC_F0, size), srgb(0.93, 0.62, 0.52), w)
    rough = 0.8 + (0.3 - 0.8) * w
    return assemble(normals(hx, hy), diffuse, rough, spec)


OUTSIDE_MATERIALS_B: tuple[OutsideMaterial, ...] = tuple(
    OutsideMaterial(f.__name__, f, frozenset(tags)) for f, tags in (
        (raw_concrete, {ROUGH_DIELECTRIC, SMOOTH}),
        (terracotta, {ROUGH_DIELECTRIC, SMOOTH}),
        (felt_fabric, {ROUGH_DIELECTRIC}),
        (slate, {SMOOTH}),
        (leather, set()),
        (oiled_wood, set()),
        (polished_marble, {GLOSSY}),
        (sandblasted_aluminium, {ROUGH_METAL, METAL, SMOOTH}),
        (cast_iron, {ROUGH_METAL, METAL}),
        (polished_brass, {GLOSSY, METAL, SMOOTH}),
        (brushed_nickel, {METAL}),
        (rusted_steel, {METAL, PARTIAL_METAL, MIX_SMOOTH}),
        (copper_patina, {METAL, MIX_SMOOTH}),
    ))


def outside_materials_b(size: int) -> tuple[list[str], torch.Tensor]:
    """The names and the ``[N, 10, size, size]`` float32 maps of the whole second outside set."""
    size = int(size)
    if size < 4:
        raise ValueError(f"size {size} too small (at least 4)")
    return [m.name for m in OUTSIDE_MATERIALS_B], torch.stack([m.make(size) for m in OUTSIDE_MATERIALS_B])


__all__ = ["OUTSIDE_MATERIALS_B", "outside_materials_b"]
