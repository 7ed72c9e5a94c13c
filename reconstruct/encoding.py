"""Channel layout of an SVBRDF tensor and the encodings maps are stored in.

CONVENTIONS section 2: an SVBRDF is ``[..., 10, H, W]`` with channels
``0:3`` unit normal, ``3:6`` diffuse albedo (linear), ``6:7`` roughness
(perceptual, ``alpha = r^2``), ``7:10`` specular albedo (linear, Schlick F0).
On disk and for the paper's RMSE figures, maps are *encoded*: normal as
``n * 0.5 + 0.5``, diffuse and specular sRGB-encoded, roughness linear.
"""

from __future__ import annotations

import torch

NORMAL = slice(0, 3)
DIFFUSE = slice(3, 6)
ROUGHNESS = slice(6, 7)
SPECULAR = slice(7, 10)
SVBRDF_CHANNELS = 10
MAP_SLICES = {"normal": NORMAL, "diffuse": DIFFUSE, "roughness": ROUGHNESS, "specular": SPECULAR}

# IEC 61966-2-1 sRGB transfer function constants.
_SRGB_LINEAR_THRESHOLD = 0.0031308
_SRGB_ENCODED_THRESHOLD = 0.04045


def linear_to_srgb(x: torch.Tensor) -> torch.Tensor:
    """sRGB-encode linear values in [0, 1] (values are clamped first)."""
    x = x.clamp(0.0, 1.0)
    low = 12.92 * x
    high = 1.055 * x.clamp_min(_SRGB_LINEAR_THRESHOLD) ** (1.0 / 2.4) - 0.055
    return torch.where(x <= _SRGB_LINEAR_THRESHOLD, low, high)


def srgb_to_linear(x: torch.Tensor) -> torch.Tensor:
    """Decode sRGB-encoded values in [0, 1] to linear (values are clamped first)."""
    x = x.clamp(0.0, 1.0)
    low = x / 12.92
    high = ((x.clamp_min(_SRGB_ENCODED_THRESHOLD) + 0.055) / 1.055) ** 2.4
    return torch.where(x <= _SRGB_ENCODED_THRESHOLD, low, high)


def encode_svbrdf(svbrdf: torch.Tensor) -> torch.Tensor:
    """Map an SVBRDF ``[..., 10, H, W]`` to its stored encoding, every channel in [0, 1]."""
    if svbrdf.shape[-3] != SVBRDF_CHANNELS:
        raise ValueError(f"svbrdf: expected {SVBRDF_CHANNELS} channels, got shape {tuple(svbrdf.shape)}")
    out = torch.empty_like(svbrdf)
    out[..., NORMAL, :, :] = (svbrdf[..., NORMAL, :, :] * 0.5 + 0.5).clamp(0.0, 1.0)
    out[..., DIFFUSE, :, :] = linear_to_srgb(svbrdf[..., DIFFUSE, :, :])
    out[..., ROUGHNESS, :, :] = svbrdf[..., ROUGHNESS, :, :].clamp(0.0, 1.0)
    out[..., SPECULAR, :, :] = linear_to_srgb(svbrdf[..., SPECULAR, :, :])
    return out


def decode_svbrdf(encoded: torch.Tensor) -> torch.Tensor:
    """Inverse of :func:`encode_svbrdf`; normals are renormalised to unit length."""
    if encoded.shape[-3] != SVBRDF_CHANNELS:
        raise ValueError(f"encoded: expected {SVBRDF_CHANNELS} channels, got shape {tuple(encoded.shape)}")
    out = torch.empty_like(encoded)
    normal = encoded[..., NORMAL, :, :] * 2.0 - 1.0
    out[..., NORMAL, :, :] = normal / normal.norm(dim=-3, keepdim=True).clamp_min(1e-8)
    out[..., DIFFUSE, :, :] = srgb_to_linear(encoded[..., DIFFUSE, :, :])
    out[..., ROUGHNESS, :, :] = encoded[..., ROUGHNESS, :, :].clamp(0.0, 1.0)
    out[..., SPECULAR, :, :] = srgb_to_linear(encoded[..., SPECULAR, :, :])
    return out
