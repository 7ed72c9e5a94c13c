"""The material families: ``classic`` (the v1 generator) and the widened ``partial_metal``,
``coated``, ``smooth`` and ``mix``, each a function of a generator and the map size."""

from __future__ import annotations

import numpy as np
import torch

from .layers import finish_maps, layer_maps, nominal, sample_finish, sample_layer
from .noise import fbm, log_uniform, scratch_field, smooth_field, smoothstep, standardise, unit
from .normals import draw_slope, normal_map
from .params import (
    FLAT_PROBABILITY,
    FLAT_SLOPE_MAX,
    GLOSSY_ROUGHNESS_MAX,
    MATTE_ROUGHNESS_MIN,
    MIX_CAVITY_PROBABILITY,
    MIX_CONTRAST_MIN,
    MIX_COVERAGE,
    MIX_EDGE_MAX,
    MIX_FINISHES,
    MIX_NOISE_PROBABILITY,
    MIX_REDRAWS,
    MIX_SCRATCH_PROBABILITY,
    MIX_TIE_NOISE,
    ROUGHNESS_MAX,
    ROUGHNESS_MIN,
    SMOOTH_FINISHES,
    SMOOTH_FMAX,
    SMOOTH_SLOPE_MAX,
    STRUCTURE_MASK_PROBABILITY,
    Array,
)
from .structures import Structure, draw_structure


def shared_noise(rng: np.random.Generator, size: int) -> tuple[Array, Array]:
    """Colour and roughness noise shared by a material's layers: low-frequency blotches plus grain."""
    tone_noise = fbm(rng, size, rng.uniform(2.0, 3.5), 1.0, rng.uniform(8.0, max(8.0, size / 2)))
    rnoise = fbm(rng, size, rng.uniform(1.5, 3.5), 1.0, rng.uniform(6.0, max(6.0, size / 2)))
    return tone_noise, rnoise


def cavities_of(height: Array) -> tuple[Array, Array]:
    """The standardised height and its cavities (0 on the upper half, up to 1 two deviations down)."""
    hn = standardise(height)
    return hn, np.clip(-hn, 0.0, 2.0) * 0.5


def assemble(normal: Array, diffuse: Array, rough: Array, spec: Array) -> torch.Tensor:
    out = np.concatenate([
        normal,
        np.clip(diffuse, 0.0, 1.0),
        np.clip(rough, ROUGHNESS_MIN, ROUGHNESS_MAX)[None],
        np.clip(spec, 0.0, 1.0),
    ]).astype(np.float32)
    return torch.from_numpy(np.ascontiguousarray(out))


def pick(rng: np.random.Generator, weights: dict[str, float]) -> str:
    names = tuple(weights)
    p = np.array([weights[n] for n in names], np.float64)
    return names[int(rng.choice(len(names), p=p / p.sum()))]


def classic_material(seed: int, size: int) -> tuple[torch.Tensor, dict]:
    """The v1 generator: one of the eleven structures, one or two layers (dielectric or metal)."""
    rng = np.random.default_rng(seed)
    kind, st = draw_structure(rng, size)
    height = st.height.astype(np.float32)
    tone = st.tone.astype(np.float32)
    rough_range = st.rough_range
    tone_noise, rnoise = shared_noise(rng, size)
    hn, cavity = cavities_of(height)

    metal_prob = st.metal_prob
    layer_a = sample_layer(rng, metal_prob, st.palette, rough_range)
    tone_a = np.clip(tone + layer_a["tone_noise"] * 0.25 * tone_noise, 0.0, 1.0)
    diffuse, rough, spec = layer_maps(layer_a, tone_a, rnoise, cavity)

    # Second layer through a mask.
    mask = None
    mixture = None
    scratches = st.scratches
    u = rng.random()
    if st.mask is not None and (st.mask_always or rng.random() < STRUCTURE_MASK_PROBABILITY):
        mask, mixture = st.mask, st.mask_name
    elif u < MIX_NOISE_PROBABILITY:
        n = fbm(rng, size, rng.uniform(2.0, 3.5), 1.0, rng.uniform(6.0, 32.0))
        edge = log_uniform(rng, 0.02, 0.8)
        thr = rng.uniform(-1.0, 1.0)
        mask, mixture = smoothstep(thr - edge, thr + edge, n), "noise"
    elif u < MIX_NOISE_PROBABILITY + MIX_CAVITY_PROBABILITY:
        thr = rng.uniform(-1.5, 0.5)
        mask, mixture = smoothstep(thr, thr + 0.5, -hn), "cavities"
    elif u < MIX_NOISE_PROBABILITY + MIX_CAVITY_PROBABILITY + MIX_SCRATCH_PROBABILITY:
        if scratches is None:
            scratches = scratch_field(rng, size, int(rng.integers(20, 250)))
        mask, mixture = np.clip(scratches * 1.5, 0.0, 1.0), "scratches"
    layer_b = None
    if mask is not None:
        layer_b = sample_layer(rng, st.metal_prob_b, st.palette_b,
                                (ROUGHNESS_MIN, ROUGHNESS_MAX))
        tone_b = np.clip(0.5 + 0.5 * (tone - 0.5) + layer_b["tone_noise"] * 0.25 * tone_noise, 0.0, 1.0)
        d_b, r_b, s_b = layer_maps(layer_b, tone_b, rnoise, cavity)
        m = mask.astype(np.float32)
        diffuse = diffuse + (d_b - diffuse) * m[None]
        rough = rough + (r_b - rough) * m
        spec = spec + (s_b - spec) * m[None]

    slope = draw_slope(rng) * st.slope_scale
    normal, scratches = normal_map(rng, size, height, slope, scratches, st.tilt)
    info = {
        "seed": seed,
        "family": "classic",
        "kind": kind,
        "variant": st.variant,
        "mixture": mixture,
        "metal_a": layer_a["metal"],
        "metal_b": None if layer_b is None else layer_b["metal"],
        "slope": float(slope),
        "scratches": scratches is not None,
    }
    return assemble(normal, diffuse, rough, spec), info


def structured_material(rng: np.random.Generator, size: int, seed: int, family: str) -> tuple[torch.Tensor, dict, dict]:
    """``coated`` or ``partial_metal``: the new layer models over the classic structures (their
    relief, tone, scratches and facet tilts; their layer hints other than palette and roughness
    range are not used). One layer, no second one: mixes are the ``mix`` family's."""
    kind, st = draw_structure(rng, size)
    height = st.height.astype(np.float32)
    tone = st.tone.astype(np.float32)
    rough_range = st.rough_range
    tone_noise, rnoise = shared_noise(rng, size)
    _, cavity = cavities_of(height)
    palette = st.palette
    palette = palette if palette in ("wood", "leather", "brick") else "coloured"
    layer = sample_finish(rng, family, palette, rough_range)
    tone_a = np.clip(tone + layer["tone_noise"] * 0.25 * tone_noise, 0.0, 1.0)
    source = pick(rng, {"tone": 1.0, "smooth": 1.0, "blotches": 1.0})  # what varies m or the coat
    if source == "smooth":
        field = smooth_field(rng, size)
    elif source == "blotches":
        field = unit(tone_noise)
    else:
        field = tone_a
    diffuse, rough, spec, metalness = finish_maps(layer, tone_a, rnoise, cavity, field)
    slope = draw_slope(rng) * st.slope_scale
    normal, scratches = normal_map(rng, size, height, slope, st.scratches, st.tilt)
    info = {
        "seed": seed,
        "family": family,
        "kind": kind,
        "variant": st.variant,
        "mixture": None,
        "finish_a": layer["model"],
        "finish_b": None,
        "field": source,
        "slope": float(slope),
        "scratches": scratches is not None,
    }
    return assemble(normal, diffuse, rough, spec), info, {"metalness": metalness, "layer": layer}


def smooth_material(rng: np.random.Generator, size: int, seed: int) -> tuple[torch.Tensor, dict, dict]:
    """Slow variation only: colour and roughness gradients below ``SMOOTH_FMAX`` cycles per width
    and gentle bumps (RMS slope at most ``SMOOTH_SLOPE_MAX``), under any of the layer models."""
    model = pick(rng, SMOOTH_FINISHES)
    layer = sample_finish(rng, model, "any" if model in ("dielectric", "metal") else "coloured",
                           (ROUGHNESS_MIN, ROUGHNESS_MAX))
    tone = smooth_field(rng, size)
    rnoise = 2.0 * smooth_field(rng, size) - 1.0
    field = smooth_field(rng, size)
    height = fbm(rng, size, rng.uniform(3.0, 4.5), 1.0, rng.uniform(1.0, 2.0 * SMOOTH_FMAX))
    # No cavities (the colour follows the tone alone) and no scratches or tilts.
    diffuse, rough, spec, metalness = finish_maps(layer, tone, rnoise, np.zeros_like(tone), field)
    flat = rng.random() < FLAT_PROBABILITY
    slope = rng.uniform(0.0, FLAT_SLOPE_MAX) if flat else log_uniform(rng, 0.005, SMOOTH_SLOPE_MAX)
    normal, _ = normal_map(rng, size, height, slope, None, None, overlay=False)
    info = {
        "seed": seed,
        "family": "smooth",
        "kind": "smooth",
        "variant": model,
        "mixture": None,
        "finish_a": model,
        "finish_b": None,
        "field": "smooth",
        "slope": float(slope),
        "scratches": False,
    }
    return assemble(normal, diffuse, rough, spec), info, {"metalness": metalness, "layer": layer}


def mix_material(rng: np.random.Generator, size: int, seed: int) -> tuple[torch.Tensor, dict, dict]:
    """Two distinct materials (any layer models) through a mask from a structure's tone (sharp
    boundaries) or from low-frequency noise (sharp or smooth ones), each material covering about
    ``MIX_COVERAGE`` of the map or more."""
    source = pick(rng, {"noise": 0.5, "structure": 0.5})
    if source == "structure":
        kind, st = draw_structure(rng, size)
        height = st.height.astype(np.float32)
        tone = st.tone.astype(np.float32)
        pattern = unit(tone) + MIX_TIE_NOISE * fbm(rng, size, 3.0, 1.0, 8.0)
        variant = st.variant
    else:
        kind = variant = "noise"
        pattern = fbm(rng, size, rng.uniform(2.0, 3.5), 1.0, rng.uniform(3.0, 16.0))
        relief = fbm(rng, size, rng.uniform(2.0, 3.5), 1.0, rng.uniform(4.0, max(4.0, size / 4)))
        st = Structure(height=relief, tone=pattern, variant=variant)  # no scratches, tilts or relief scale
        height = None  # the step at the boundary is added once the mask is known
        tone = None  # the colour follows the blotches
    tone_noise, rnoise = shared_noise(rng, size)
    coverage = rng.uniform(MIX_COVERAGE, 1.0 - MIX_COVERAGE)  # of layer b
    # A structure's edges are sharp whatever the threshold; noise boundaries may be either.
    sharp = source == "structure" or bool(rng.random() < 0.4)
    edge = rng.uniform(0.002, 0.01) if sharp else rng.uniform(0.05, MIX_EDGE_MAX)  # in quantiles of the pattern
    # Threshold at quantiles so each region keeps its share whatever the pattern's distribution.
    q = np.quantile(pattern, [max(0.0, 1.0 - coverage - edge), min(1.0, 1.0 - coverage + edge)])
    lo, hi = float(q[0]), float(q[1])
    mask = smoothstep(lo, hi + 1e-6, pattern) if hi > lo else (pattern > lo).astype(np.float32)
    if height is None:
        step = rng.uniform(0.2, 2.0) * (1.0 if rng.random() < 0.7 else -1.0)  # b a layer on top, or inlaid
        height = (relief + step * mask).astype(np.float32)
    _, cavity = cavities_of(height)
    layer_a = sample_finish(rng, pick(rng, MIX_FINISHES), "any", (ROUGHNESS_MIN, ROUGHNESS_MAX))
    for _ in range(MIX_REDRAWS):  # the second material must differ visibly from the first
        layer_b = sample_finish(rng, pick(rng, MIX_FINISHES), "any", (ROUGHNESS_MIN, ROUGHNESS_MAX))
        if np.abs(nominal(layer_a) - nominal(layer_b)).max() >= MIX_CONTRAST_MIN:
            break
    else:  # still alike: push b's roughness to the far end
        layer_b["rough"] = GLOSSY_ROUGHNESS_MAX if layer_a["rough"] > 0.5 else MATTE_ROUGHNESS_MIN
    field = smooth_field(rng, size)
    tone = unit(tone_noise) if tone is None else tone
    maps = []
    for layer in (layer_a, layer_b):
        t = np.clip(tone + layer["tone_noise"] * 0.25 * tone_noise, 0.0, 1.0)
        maps.append(finish_maps(layer, t, rnoise, cavity, field))
    (d_a, r_a, s_a, m_a), (d_b, r_b, s_b, m_b) = maps
    diffuse = d_a + (d_b - d_a) * mask[None]
    rough = r_a + (r_b - r_a) * mask
    spec = s_a + (s_b - s_a) * mask[None]
    slope = draw_slope(rng) * st.slope_scale
    normal, scratches = normal_map(rng, size, height, slope, st.scratches, st.tilt)
    info = {
        "seed": seed,
        "family": "mix",
        "kind": kind,
        "variant": variant,
        "mixture": "sharp" if sharp else "smooth",
        "finish_a": layer_a["model"],
        "finish_b": layer_b["model"],
        "field": source,
        "slope": float(slope),
        "scratches": scratches is not None,
    }
    fields = {"mask": mask, "metalness": None, "metalness_b": None, "layer": layer_a, "layer_b": layer_b}
    fields["metalness"], fields["metalness_b"] = m_a, m_b
    return assemble(normal, diffuse, rough, spec), info, fields


FAMILY_BUILDERS = {
    "partial_metal": lambda rng, size, seed: structured_material(rng, size, seed, "partial_metal"),
    "coated": lambda rng, size, seed: structured_material(rng, size, seed, "coated"),
    "smooth": smooth_material,
    "mix": mix_material,
}
