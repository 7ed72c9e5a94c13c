"""Procedural SVBRDF materials for training and for a fixed, held-out test set.

``generate(seed, size)`` returns a ``[10, size, size]`` float32 tensor in the channel layout of
CONVENTIONS section 2 (``reconstruct.encoding``): unit normal (+z up, tangent space = world
x, y, z), diffuse albedo (linear RGB), roughness (perceptual, ``alpha = r^2``) and specular
albedo (linear RGB, Schlick F0).

A material is built in three steps, all drawn from one ``numpy.random.Generator`` seeded by
``seed`` (never the global RNG state), so a seed always gives bitwise the same maps:

1. a *structure* of one kind (noise, brushed, tiles, bricks, wood, scratches, pebbles, bumps,
   woven, leather, flakes): a height field, a ``tone`` field in [0, 1] that drives the colour
   (grout, tile-to-tile variation, wood rings, threads, creases), optionally a region ``mask``
   (grout, gaps, weft threads, flakes, scratches) and per-pixel facet tilts (flakes);
2. one or two base *layers* (dielectric or metal, a colour pair, a roughness level and its
   spatial variation), mixed through a mask from the structure, a thresholded noise, the
   cavities of the height field or scratches exposing the layer beneath;
3. normals from the height field at a random bump strength (from nearly flat to steep),
   plus scratch grooves and flake tilts.

These are the *classic* families, the v1 generator. ``generate(seed, size, families="v2")`` widens
it with what artist-made SVBRDFs have and v1 lacks (``FAMILIES``, mixed by ``FAMILY_MIXES``):

- ``partial_metal``: a base colour under metalness ``m`` strictly inside (0, 1), constant or varying
  between two levels, ``diffuse = base (1 - m)``, ``specular = lerp(0.04, base, m)``
  (:func:`metalness_albedos`), over the classic structures;
- ``coated``: a coloured diffuse under a grey or tinted specular coating, k_s in [0.02, 0.6], over
  the classic structures;
- ``smooth``: slow variation only, colour and roughness gradients below ``SMOOTH_FMAX`` cycles per
  sample width and gentle bumps, under any layer model;
- ``mix``: two distinct materials (any layer models) through a mask from a structure or from noise,
  with a sharp or a smooth boundary.

``v2`` draws ``classic`` 40 % of the time and each new family 15 %; a ``classic`` draw is the v1
material of the same seed, bitwise (the family is drawn from its own stream, :func:`draw_family`),
so the held-out seeds of ``test_seeds`` give the same classic materials under both versions and a
benchmark can report the two side by side, per family (``generate_with_info``'s ``"family"``).
The default stays ``"v1"`` so that every existing figure and the shipped model's training data
keep their materials; training should ask for ``"v2"``.

Draws whose length depends on the map size come from child generators (``noise.fork``), so a seed
gives the same recipe (kind, colours, roughness, bump strength, mixture) at every size; only the
noise realisations change with the size.

Height fields are in units of the sample width (the map spans width 1), so the slope of a height
field ``h`` is ``dh/dx`` per sample width. Image row 0 is the ``+y`` edge and column 0 the ``-x``
edge, hence ``x`` grows with the column and ``y`` *decreases* with the row
(:func:`height_to_normal`).

Seeds: training uses ``train_seed(index)`` in ``[0, TRAIN_SEED_LIMIT)``; the held-out test set
is ``test_seeds(count)``, the first ``count`` seeds from ``TEST_SEED_START`` upwards, a range no
training index maps to.

Layout: ``params`` (every range and probability), ``seeds``, ``noise`` (fields), ``normals``,
``structures`` (the ``Structure`` dataclass and the eleven structures), ``layers`` (palettes and
layer models), ``families`` (classic and the widened ones) and ``generator`` (the entry points).
Everything public is importable from ``reconstruct.procedural`` itself.
"""

from __future__ import annotations

from . import params
from .generator import (
    ProceduralDataset,
    draw_family,
    family_mix,
    generate,
    generate_batch,
    generate_with_info,
)
from .layers import (
    metalness_albedos,
)
from .normals import (
    height_to_normal,
)
from .params import *  # noqa: F403 (each name once, in params.__all__)
from .seeds import (
    TEST_SEED_COUNT_MAX,
    TEST_SEED_START,
    TRAIN_SEED_LIMIT,
    is_test_seed,
    test_seeds,
    train_seed,
)
from .structures import (
    KINDS,
    Structure,
)

__all__ = [
    *params.__all__,
    "KINDS",
    "ProceduralDataset",
    "Structure",
    "TEST_SEED_COUNT_MAX",
    "TEST_SEED_START",
    "TRAIN_SEED_LIMIT",
    "draw_family",
    "family_mix",
    "generate",
    "generate_batch",
    "generate_with_info",
    "height_to_normal",
    "is_test_seed",
    "metalness_albedos",
    "test_seeds",
    "train_seed",
]
