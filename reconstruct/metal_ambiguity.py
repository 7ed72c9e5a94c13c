"""Can one image tell a metal from a dielectric? Global fits of uniform materials of one kind to the
image of the other (issue 15 item 1: the metal/dielectric decision holds most of the held-out error).

For a flat, uniform material and a fixed roughness, a photo under any pattern is affine in the
albedos, channel by channel: ``image_c = k_d,c A_c + k_s,c B_c + C_c`` (``kernels/brdf.h``:
``k_d cos / pi + (k_s + (1 - k_s) w) D G / (4 cos cos)``, with Schlick's weight ``w``). Three renders
per roughness (:func:`albedo_bases`) therefore give, for every candidate roughness on a grid, the
best albedos of a family in closed form (least squares per channel, clamped to the family's box),
and so the family's *global* best fit up to the grid: no local minimum can hide a better one. The
families (:data:`FAMILIES`) are the generator's classic layers (``procedural.params``): a
dielectric has any diffuse colour and a grey specular in ``[DIELECTRIC_F0_MIN, DIELECTRIC_F0_MAX]``;
a metal has a coloured specular up to ``METAL_F0_MAX`` and a diffuse of at most
``METAL_DIFFUSE_MAX``.

The misfit is the relative image error (``identifiability.relative_image_error``); what it is set
against is the 1 % sensor noise of training and the online renderer's own error of about 2 %
(BENCHMARKS.md input-gap): below those, the other kind explains the photo as well as the truth does.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import torch

from .identifiability import relative_image_error
from .procedural.params import (
    DIELECTRIC_F0_MAX,
    DIELECTRIC_F0_MIN,
    METAL_DIFFUSE_MAX,
    METAL_F0_MAX,
    ROUGHNESS_MAX,
    ROUGHNESS_MIN,
)

FAMILIES = ("dielectric", "metal")
ROUGHNESS_STEP = 0.025  # the roughness grid's spacing
DIELECTRIC_F0_LEVELS = 13  # grey speculars tried between DIELECTRIC_F0_MIN and DIELECTRIC_F0_MAX
METAL_DIFFUSE_LEVELS = 4  # metal diffuse levels tried between 0 and METAL_DIFFUSE_MAX

Renderer = Callable[[torch.Tensor], torch.Tensor]  # maps [B, 10, H, W] -> images [B, 3, H, W]


def roughness_grid(step: float = ROUGHNESS_STEP) -> list[float]:
    """Roughness values from ``ROUGHNESS_MIN`` to ``ROUGHNESS_MAX`` every ``step``."""
    count = int(round((ROUGHNESS_MAX - ROUGHNESS_MIN) / step)) + 1
    return [round(ROUGHNESS_MIN + k * step, 6) for k in range(count)]


def uniform_svbrdf(size: int, diffuse: Sequence[float], roughness: float, specular: Sequence[float],
                   dtype: torch.dtype = torch.float32) -> torch.Tensor:
    """``[1, 10, size, size]``: a flat material with one diffuse and specular colour (linear RGB)
    and one roughness."""
    maps = torch.zeros(1, 10, size, size, dtype=dtype)
    maps[:, 2] = 1.0
    maps[:, 3:6] = torch.as_tensor(diffuse, dtype=dtype).view(1, 3, 1, 1)
    maps[:, 6] = roughness
    maps[:, 7:10] = torch.as_tensor(specular, dtype=dtype).view(1, 3, 1, 1)
    return maps


@dataclass(frozen=True)
class AlbedoBasis:
    """``image = k_d A + k_s B + C`` per channel at one roughness: ``A``, ``B``, ``C`` ``[3, H, W]``."""

    roughness: float
    diffuse: torch.Tensor
    specular: torch.Tensor
    constant: torch.Tensor


def albedo_bases(render: Renderer, size: int, roughnesses: Sequence[float]) -> list[AlbedoBasis]:
    """The affine bases of flat uniform materials at each roughness, three renders each (one call per
    roughness: the exact renderer's automatic supersampling follows a batch's smoothest material)."""
    black, one = (0.0, 0.0, 0.0), (1.0, 1.0, 1.0)
    bases = []
    for r in roughnesses:
        maps = torch.cat([uniform_svbrdf(size, kd, r, ks) for kd, ks in ((black, black), (one, black), (black, one))])
        constant, with_diffuse, with_specular = render(maps).double()
        bases.append(AlbedoBasis(float(r), with_diffuse - constant, with_specular - constant, constant))
    return bases


@dataclass(frozen=True)
class UniformFit:
    """A family's best uniform material for an image: its albedos (linear RGB), roughness and
    relative image error."""

    family: str
    diffuse: tuple[float, float, float]
    roughness: float
    specular: tuple[float, float, float]
    relative_error: float


def channel_gain(basis: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Per channel, ``argmin_x |x basis - target|^2`` over all of a channel's values: ``[3, ...]`` -> ``[3]``."""
    num = (basis * target).flatten(1).sum(1)
    den = (basis * basis).flatten(1).sum(1).clamp_min(1e-30)
    return num / den


def _clamped_coefficient(basis: torch.Tensor, residual: torch.Tensor, upper: float) -> torch.Tensor:
    """:func:`channel_gain` over ``x in [0, upper]`` (a convex 1-D quadratic: the clamped unconstrained
    minimum is the constrained one). ``[3, H, W]`` -> ``[3]``."""
    return channel_gain(basis, residual).clamp(0.0, upper)


def fit_uniform(image: torch.Tensor, bases: Sequence[AlbedoBasis], family: str) -> UniformFit:
    """The best flat uniform material of ``family`` for ``image [3, H, W]`` over ``bases``' roughnesses:
    per roughness and per level of the family's second albedo (the dielectric's grey specular, the
    metal's diffuse), the other albedo per channel in closed form."""
    if family not in FAMILIES:
        raise ValueError(f"family must be one of {FAMILIES}, not {family!r}")
    target = image.double()
    if family == "dielectric":
        levels = torch.linspace(DIELECTRIC_F0_MIN, DIELECTRIC_F0_MAX, DIELECTRIC_F0_LEVELS, dtype=torch.float64)
    else:
        levels = torch.linspace(0.0, METAL_DIFFUSE_MAX, METAL_DIFFUSE_LEVELS, dtype=torch.float64)
    best = None
    for basis in bases:
        for level in levels:
            if family == "dielectric":
                ks = level.repeat(3)
                residual = target - basis.constant - ks.view(3, 1, 1) * basis.specular
                kd = _clamped_coefficient(basis.diffuse, residual, 1.0)
            else:
                kd = level.repeat(3)
                ks = _clamped_coefficient(basis.specular, target - basis.constant - kd.view(3, 1, 1) * basis.diffuse,
                                          METAL_F0_MAX)
            fitted = kd.view(3, 1, 1) * basis.diffuse + ks.view(3, 1, 1) * basis.specular + basis.constant
            error = float(relative_image_error(fitted[None], target[None])[0])
            if best is None or error < best.relative_error:
                best = UniformFit(family, tuple(float(x) for x in kd), basis.roughness, tuple(float(x) for x in ks),
                                  error)
    return best


def metal_mask(maps: torch.Tensor) -> torch.Tensor:
    """``[B, 1, H, W]`` bool: pixels of ``maps [B, 10, H, W]`` whose specular (mean over channels) is
    above any dielectric's, i.e. the metal layers of classic (v1) materials."""
    return maps[:, 7:10].mean(dim=1, keepdim=True) > DIELECTRIC_F0_MAX


def decided_maps(pred: torch.Tensor, metal: torch.Tensor) -> torch.Tensor:
    """``pred [B, 10, H, W]`` with the metal/dielectric decision taken per pixel by ``metal
    [B, 1, H, W]``, keeping the light the prediction put into the albedos: a metal pixel's diffuse
    goes into its specular (clamped to ``METAL_F0_MAX``) and becomes 0, a dielectric pixel's specular
    becomes the dielectric range's middle grey. Normals and roughness are kept. With the truth's mask
    this is what a correct decision alone would buy the prediction (an oracle, not a method)."""
    out = pred.clone()
    diffuse, specular = pred[:, 3:6], pred[:, 7:10]
    mid_f0 = 0.5 * (DIELECTRIC_F0_MIN + DIELECTRIC_F0_MAX)
    out[:, 3:6] = torch.where(metal, torch.zeros_like(diffuse), diffuse)
    out[:, 7:10] = torch.where(metal, (specular + diffuse).clamp(0.0, METAL_F0_MAX), torch.full_like(specular, mid_f0))
    return out
