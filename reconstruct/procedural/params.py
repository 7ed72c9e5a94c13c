"""The procedural generator's numbers: value ranges, probabilities, metal presets and the family
mixes of each generator version (one place for every figure a test or a benchmark quotes)."""

from __future__ import annotations

import numpy as np

# --- value ranges ----------------------------------------------------------------------------
ROUGHNESS_MIN = 0.05  # near mirror; below this GGX with alpha = r^2 is numerically a delta
ROUGHNESS_MAX = 1.0
GLOSSY_ROUGHNESS_MAX = 0.15  # the "near mirror" band, drawn often enough to be learned
MATTE_ROUGHNESS_MIN = 0.85  # the "fully rough" band
DIELECTRIC_F0_MIN = 0.02  # common dielectrics: water 0.02, plastics/glass 0.04, gems up to 0.08
DIELECTRIC_F0_MAX = 0.08
METAL_F0_MIN = 0.5  # mean F0 of a metal is at least this (titanium/chromium/iron ~0.5-0.56)
METAL_F0_MAX = 1.0
METAL_DIFFUSE_MAX = 0.03  # metals have (almost) no diffuse term
METAL_PROBABILITY = 0.3  # chance for a layer to be metallic when the structure has no preference
# Diffuse colours are drawn in sRGB (perceptual) HSV: value between these bounds keeps albedos in
# the range of real materials (about 0.01 .. 0.85 linear), away from black holes and pure white.
DIFFUSE_VALUE_MIN = 0.1
DIFFUSE_VALUE_MAX = 0.93
# Bump strength: RMS slope (dh/dx per sample width) of the main height field.
FLAT_PROBABILITY = 0.1  # nearly flat materials (polished, printed, painted)
FLAT_SLOPE_MAX = 0.02
SLOPE_MIN = 0.04
SLOPE_MAX = 1.0
MAX_SLOPE = 4.0  # per-pixel cap (~76 degrees) so sparse features cannot produce grazing normals
MIX_NOISE_PROBABILITY = 0.3  # second layer through a thresholded noise
MIX_CAVITY_PROBABILITY = 0.1  # second layer (dirt, oxide) in the cavities of the height field
MIX_SCRATCH_PROBABILITY = 0.1  # scratches through a coat exposing the layer beneath
STRUCTURE_MASK_PROBABILITY = 0.8  # use the structure's own mask (grout, threads...) when it has one
SCRATCH_OVERLAY_PROBABILITY = 0.2  # extra scratches on top of any structure

# --- families: generator versions --------------------------------------------------------------
# "classic" is the v1 generator (the eleven structures with dielectric and metal layers); the others
# add what artist-made SVBRDFs have and it lacks (issue 15, item 3).
FAMILIES = ("classic", "partial_metal", "coated", "smooth", "mix")
FAMILY_MIXES = {
    "v1": {"classic": 1.0},
    # The sharp structures keep the largest share; the four new families split the rest evenly.
    "v2": {"classic": 0.4, "partial_metal": 0.15, "coated": 0.15, "smooth": 0.15, "mix": 0.15},
}
# v1 stays the default so that held-out figures, the shipped model's training data and every
# caller that names no mix keep their materials bitwise; training should ask for "v2".
DEFAULT_FAMILIES = "v1"
FAMILY_STREAM = 0x7632  # second word of the family draw's seed sequence [seed, FAMILY_STREAM]
METALNESS_DIELECTRIC_F0 = 0.04  # the metalness workflow's F0 at m = 0
METALNESS_MIN = 0.05  # partial metalness stays strictly inside (0, 1): the ends are classic layers
METALNESS_MAX = 0.95
METALNESS_SPAN_MIN = 0.2  # a spatially varying metalness spans at least this much
METALNESS_CONSTANT_PROBABILITY = 0.4  # else m varies between two levels over the map
COAT_F0_MIN = 0.02  # grey or tinted coatings, from a dielectric's F0 to a glossy coat's
COAT_F0_MAX = 0.6
COAT_TINT_PROBABILITY = 0.4
COLOURED_SATURATION_MIN = 0.25  # sRGB HSV saturation of the "coloured" palette
SMOOTH_FMAX = 3.0  # cycles per sample width: the smooth family's colour and roughness fields
SMOOTH_SLOPE_MAX = 0.15  # RMS slope of the smooth family's gentle bumps
SMOOTH_FINISHES = {"dielectric": 0.3, "coated": 0.35, "partial_metal": 0.25, "metal": 0.1}
MIX_FINISHES = {"dielectric": 0.3, "coated": 0.3, "partial_metal": 0.25, "metal": 0.15}
MIX_COVERAGE = 0.25  # each of the two materials covers at least this share of the map
MIX_CONTRAST_MIN = 0.15  # the two materials differ by this much in some albedo channel or roughness
MIX_REDRAWS = 20
MIX_EDGE_MAX = 0.12  # a smooth boundary's half-width, in quantiles of the mask's pattern
MIX_TIE_NOISE = 0.05  # breaks the plateaus of a structure's tone (tiles, studs) before thresholding

# Linear F0 of common metals (Hoffman, "Physics and Math of Shading", RTR 4th ed. table 9.2).
METAL_F0_PRESETS = (
    (1.000, 0.782, 0.344),  # gold
    (0.955, 0.638, 0.538),  # copper
    (0.972, 0.960, 0.915),  # silver
    (0.913, 0.922, 0.924),  # aluminium
    (0.562, 0.565, 0.578),  # iron / steel
    (0.549, 0.556, 0.554),  # chromium
    (0.660, 0.609, 0.526),  # nickel
    (0.673, 0.637, 0.585),  # platinum
    (0.664, 0.824, 0.850),  # zinc
    (0.910, 0.780, 0.420),  # brass
)

Array = np.ndarray

# What ``reconstruct.procedural`` re-exports (``from .params import *``): every number above, and
# Array; written once here, by rule, so that a new constant needs no second list.
__all__ = sorted(name for name in dict(globals()) if name.isupper()) + ["Array"]
