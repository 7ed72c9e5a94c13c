"""Layers over a structure: colour palettes, metal F0, roughness levels and the layer models
(``dielectric``, ``metal``, ``coated``, ``partial_metal``) turned into diffuse, roughness and
specular maps."""

from __future__ import annotations

import colorsys
from collections.abc import Sequence

import numpy as np
import torch

from ..encoding import srgb_to_linear
from .noise import log_uniform
from .params import (
    COAT_F0_MAX,
    COAT_F0_MIN,
    COAT_TINT_PROBABILITY,
    COLOURED_SATURATION_MIN,
    DIELECTRIC_F0_MAX,
    DIELECTRIC_F0_MIN,
    DIFFUSE_VALUE_MAX,
    DIFFUSE_VALUE_MIN,
    GLOSSY_ROUGHNESS_MAX,
    MATTE_ROUGHNESS_MIN,
    METAL_DIFFUSE_MAX,
    METAL_F0_MAX,
    METAL_F0_MIN,
    METAL_F0_PRESETS,
    METALNESS_CONSTANT_PROBABILITY,
    METALNESS_DIELECTRIC_F0,
    METALNESS_MAX,
    METALNESS_MIN,
    METALNESS_SPAN_MIN,
    ROUGHNESS_MAX,
    ROUGHNESS_MIN,
    Array,
)


def to_linear(rgb_srgb: Sequence[float]) -> Array:
    return srgb_to_linear(torch.tensor(rgb_srgb, dtype=torch.float32)).numpy()


def hsv(h: float, s: float, v: float) -> tuple[float, float, float]:
    return colorsys.hsv_to_rgb(h % 1.0, float(np.clip(s, 0, 1)), float(np.clip(v, 0, 1)))


def draw_palette(rng: np.random.Generator, style: str) -> tuple[Array, Array]:
    """Two related diffuse colours (linear RGB), drawn in sRGB HSV so the spread is perceptual."""
    if style == "wood":
        h, s, v = rng.uniform(0.02, 0.12), rng.uniform(0.35, 0.85), rng.uniform(0.3, 0.85)
        c0 = hsv(h, s, v)
        c1 = hsv(h + rng.normal(0, 0.01), s + 0.1, v * rng.uniform(0.35, 0.8))
    elif style == "brick":
        h, s, v = rng.uniform(-0.02, 0.08), rng.uniform(0.3, 0.8), rng.uniform(0.25, 0.75)
        c0 = hsv(h, s, v)
        c1 = hsv(h + rng.normal(0, 0.02), s * rng.uniform(0.7, 1.2), v * rng.uniform(0.6, 1.3))
    elif style == "leather":
        h, s, v = rng.uniform(-0.03, 0.1), rng.uniform(0.2, 0.8), rng.uniform(0.1, 0.6)
        c0 = hsv(h, s, v)
        c1 = hsv(h, s, v * rng.uniform(0.3, 0.7))
    elif style in ("grout", "stone"):
        h, s, v = rng.uniform(0, 1), rng.uniform(0.0, 0.2), rng.uniform(0.25, 0.85)
        c0 = hsv(h, s, v)
        c1 = hsv(h + rng.normal(0, 0.05), s, v * rng.uniform(0.5, 1.2))
    elif style == "dark":
        h, s, v = rng.uniform(0, 1), rng.uniform(0.0, 0.4), rng.uniform(0.05, 0.25)
        c0 = c1 = hsv(h, s, v)
    elif style == "coloured":  # clearly coloured (paints, plastics, dyed coats), never grey
        h, s, v = rng.uniform(0, 1), rng.uniform(COLOURED_SATURATION_MIN, 0.9), rng.uniform(0.2, DIFFUSE_VALUE_MAX)
        c0 = hsv(h, s, v)
        c1 = hsv(h + rng.normal(0, 0.03), s * rng.uniform(0.8, 1.1), v * rng.uniform(0.6, 1.1))
    else:
        h = rng.uniform(0, 1)
        s = 0.9 * rng.beta(1.2, 2.0)  # mostly muted colours, some saturated
        v = rng.uniform(DIFFUSE_VALUE_MIN, DIFFUSE_VALUE_MAX)
        c0 = hsv(h, s, v)
        if rng.random() < 0.2:  # contrasting second colour (prints, patterns)
            v1 = rng.uniform(DIFFUSE_VALUE_MIN, DIFFUSE_VALUE_MAX)
            c1 = hsv(rng.uniform(0, 1), 0.9 * rng.beta(1.2, 2.0), v1)
        else:
            c1 = hsv(h + rng.normal(0, 0.04), s * rng.uniform(0.6, 1.3), v * rng.uniform(0.5, 1.2))
    lo, hi = DIFFUSE_VALUE_MIN * 0.5, DIFFUSE_VALUE_MAX
    c0 = np.clip(np.asarray(c0), 0.0, hi)
    c1 = np.clip(np.asarray(c1), 0.0, hi)
    if max(c0) < lo:
        c0 = c0 + lo - max(c0)
    return to_linear(c0), to_linear(np.maximum(c1, 0.0))


def metal_f0(rng: np.random.Generator) -> Array:
    if rng.random() < 0.8:
        f0 = np.asarray(METAL_F0_PRESETS[int(rng.integers(len(METAL_F0_PRESETS)))])
        f0 = f0 * rng.uniform(0.92, 1.05) + rng.normal(0.0, 0.015, 3)
    else:  # tinted / anodised metal
        f0 = np.asarray(hsv(rng.uniform(0, 1), rng.uniform(0.1, 0.5), rng.uniform(0.6, 1.0)))
    f0 = np.clip(f0, 0.0, METAL_F0_MAX)
    if f0.mean() < METAL_F0_MIN:
        f0 = np.clip(f0 * (METAL_F0_MIN / max(f0.mean(), 1e-3)) + 1e-3, 0.0, METAL_F0_MAX)
    return f0.astype(np.float32)


def sample_roughness(rng: np.random.Generator, lo: float, hi: float) -> float:
    """Base roughness: the mirror-like and fully rough ends are drawn on purpose."""
    u = rng.random()
    if u < 0.2:
        r = rng.uniform(ROUGHNESS_MIN, GLOSSY_ROUGHNESS_MAX)
    elif u < 0.4:
        r = rng.uniform(MATTE_ROUGHNESS_MIN, ROUGHNESS_MAX)
    else:
        r = rng.uniform(GLOSSY_ROUGHNESS_MAX, MATTE_ROUGHNESS_MIN)
    return float(np.clip(r, lo, hi))


def sample_layer(rng: np.random.Generator, metal_prob: float, palette: str, rough_range) -> dict:
    metal = bool(rng.random() < metal_prob)
    if metal:
        f0 = metal_f0(rng)
        dark = rng.uniform(0.0, METAL_DIFFUSE_MAX) * rng.uniform(0.5, 1.0, 3)
        c0 = c1 = dark.astype(np.float32)
    else:
        f0 = np.full(3, rng.uniform(DIELECTRIC_F0_MIN, DIELECTRIC_F0_MAX), np.float32)
        c0, c1 = draw_palette(rng, palette)
    rough = sample_roughness(rng, *rough_range)
    rough_var = 0.0 if rng.random() < 0.3 else log_uniform(rng, 0.03, 0.3)
    return {
        "metal": metal,
        "f0": f0,
        "c0": np.asarray(c0, np.float32),
        "c1": np.asarray(c1, np.float32),
        "rough": rough,
        "rough_var": rough_var,
        "ao": rng.uniform(0.0, 0.6),  # cavity darkening
        "tone_noise": rng.uniform(0.0, 0.4),
    }


def colour_map(layer: dict, tone: Array, cavity: Array) -> Array:
    """[3, H, W]: the layer's colour pair blended by ``tone``, darkened in the cavities."""
    diffuse = layer["c0"][:, None, None] + (layer["c1"] - layer["c0"])[:, None, None] * tone[None]
    return diffuse * (1.0 - layer["ao"] * cavity)[None]


def roughness_map(layer: dict, tone: Array, rnoise: Array, cavity: Array) -> Array:
    """[H, W]: the layer's roughness level varied by its own noise and the tone (worn/dirty parts
    are rougher or smoother). Zero-mean variation so the drawn level stays the map's typical value."""
    vary = rnoise + 0.5 * (tone - tone.mean()) + 0.5 * (cavity - cavity.mean())
    rough = layer["rough"] + layer["rough_var"] * vary
    return np.clip(rough, ROUGHNESS_MIN, ROUGHNESS_MAX)


def layer_maps(layer: dict, tone: Array, rnoise: Array, cavity: Array) -> tuple[Array, Array, Array]:
    """Diffuse [3,H,W], roughness [H,W], specular [3,H,W] of one layer over the whole map."""
    t = tone[None]
    diffuse = colour_map(layer, tone, cavity)
    rough = roughness_map(layer, tone, rnoise, cavity)
    spec = layer["f0"][:, None, None]
    if layer["metal"]:  # metals: the specular colour carries the texture, slightly
        spec = spec * (1.0 - 0.25 * layer["tone_noise"] * (1.0 - t))
    spec = np.broadcast_to(spec, diffuse.shape)
    return diffuse, rough, spec


def metalness_albedos(base: Array, metalness: Array | float) -> tuple[Array, Array]:
    """The metalness workflow of artist data: ``diffuse = base (1 - m)`` and
    ``specular = lerp(METALNESS_DIELECTRIC_F0, base, m)``, for ``base [3, H, W]`` (linear RGB)
    and ``m`` a number or ``[H, W]`` in [0, 1]."""
    m = np.asarray(metalness, np.float32)
    m = m[None] if m.ndim == 2 else m
    base = np.asarray(base, np.float32)
    return base * (1.0 - m), METALNESS_DIELECTRIC_F0 + (base - METALNESS_DIELECTRIC_F0) * m


def sample_coat(rng: np.random.Generator, palette: str, rough_range) -> dict:
    """A coloured diffuse under a grey or tinted specular coating, k_s in [COAT_F0_MIN, COAT_F0_MAX]
    (varnish, lacquer, glazes, satin and glossy paints, coated plastics)."""
    c0, c1 = draw_palette(rng, palette)
    tinted = bool(rng.random() < COAT_TINT_PROBABILITY)
    if tinted:  # tinted clear coats, pearlescent and candy paints
        # The level keeps a margin to the bounds so that clipping leaves the tint visible.
        level = log_uniform(rng, COAT_F0_MIN * 1.5, COAT_F0_MAX / 1.5)
        tint = np.asarray(hsv(rng.uniform(0, 1), rng.uniform(0.15, 0.6), 1.0), np.float32)
        f0 = np.clip(level * tint / tint.mean(), COAT_F0_MIN, COAT_F0_MAX)
    else:
        f0 = np.full(3, log_uniform(rng, COAT_F0_MIN, COAT_F0_MAX), np.float32)
    return {
        "model": "coated",
        "metal": False,
        "tinted": tinted,
        "f0": f0.astype(np.float32),
        "f0_var": 0.0 if rng.random() < 0.6 else rng.uniform(0.1, 0.5),  # wear of the coat
        "c0": np.asarray(c0, np.float32),
        "c1": np.asarray(c1, np.float32),
        "rough": sample_roughness(rng, *rough_range),
        "rough_var": 0.0 if rng.random() < 0.3 else log_uniform(rng, 0.03, 0.3),
        "ao": rng.uniform(0.0, 0.6),
        "tone_noise": rng.uniform(0.0, 0.4),
    }


def sample_partial_metal(rng: np.random.Generator, palette: str, rough_range) -> dict:
    """A base colour under metalness ``m`` strictly inside (0, 1): a constant per material or a
    field between two levels (worn metal, metallic paint, dusty or oxidised metal)."""
    if rng.random() < 0.5:  # a metal's colour as base (tarnished towards darker)
        c0 = metal_f0(rng)
        c1 = (c0 * rng.uniform(0.5, 1.0)).astype(np.float32)
    else:
        c0, c1 = draw_palette(rng, palette)
    if rng.random() < METALNESS_CONSTANT_PROBABILITY:
        lo = hi = rng.uniform(0.1, 0.9)
    else:
        lo = rng.uniform(METALNESS_MIN, METALNESS_MAX - METALNESS_SPAN_MIN)
        hi = rng.uniform(lo + METALNESS_SPAN_MIN, METALNESS_MAX)
    return {
        "model": "partial_metal",
        "metal": False,
        "metalness": (float(lo), float(hi)),
        "c0": np.asarray(c0, np.float32),
        "c1": np.asarray(c1, np.float32),
        "rough": sample_roughness(rng, *rough_range),
        "rough_var": 0.0 if rng.random() < 0.3 else log_uniform(rng, 0.03, 0.3),
        "ao": rng.uniform(0.0, 0.6),
        "tone_noise": rng.uniform(0.0, 0.4),
    }


def sample_finish(rng: np.random.Generator, model: str, palette: str, rough_range) -> dict:
    """One layer of a widened material: ``dielectric`` or ``metal`` (the classic layers),
    ``coated`` or ``partial_metal``."""
    if model == "coated":
        return sample_coat(rng, palette, rough_range)
    if model == "partial_metal":
        return sample_partial_metal(rng, palette, rough_range)
    layer = sample_layer(rng, 1.0 if model == "metal" else 0.0, palette, rough_range)
    return {**layer, "model": model}


def finish_maps(
    layer: dict, tone: Array, rnoise: Array, cavity: Array, field: Array
) -> tuple[Array, Array, Array, Array | None]:
    """Diffuse, roughness, specular and (for ``partial_metal``, else None) metalness of one layer;
    ``field`` in [0, 1] places the metalness between its two levels and wears a coat."""
    if layer["model"] in ("dielectric", "metal"):
        return (*layer_maps(layer, tone, rnoise, cavity), None)
    rough = roughness_map(layer, tone, rnoise, cavity)
    colour = colour_map(layer, tone, cavity)
    if layer["model"] == "coated":
        f0 = layer["f0"][:, None, None] * (1.0 - layer["f0_var"] * field)[None]
        return colour, rough, np.clip(f0, COAT_F0_MIN, COAT_F0_MAX), None
    lo, hi = layer["metalness"]
    metalness = (lo + (hi - lo) * field).astype(np.float32)
    diffuse, spec = metalness_albedos(colour, metalness)
    return diffuse, rough, spec, metalness


def nominal(layer: dict) -> Array:
    """A layer's typical (diffuse RGB, roughness, specular RGB), to tell two layers apart."""
    colour = 0.5 * (layer["c0"] + layer["c1"])
    if layer["model"] == "partial_metal":
        diffuse, spec = metalness_albedos(colour[:, None, None], 0.5 * sum(layer["metalness"]))
        diffuse, spec = diffuse[:, 0, 0], spec[:, 0, 0]
    else:
        diffuse, spec = colour, layer["f0"]
    return np.concatenate([diffuse, [layer["rough"]], spec]).astype(np.float32)
