"""Point lights in torch: ``render_point``'s sum (kernels/exact_render.cl) written with torch ops, so
that a loss can differentiate it in the maps.

The kernel's point-light render is forward only. A relighting loss (``reconstruct.losses``) needs
the gradient with respect to the predicted maps, and under one point light a pixel depends on its
own texel alone: a handful of elementwise operations, which autograd differentiates exactly. The
BRDF is kernels/brdf.h's (height-correlated Smith masking, the renderers' default build) term by
term, with its clamps; tests/test_torch_point.py holds it to the kernel's double build.

The view and light directions depend on the geometry only, so the maps enter through
``n . l``, ``n . v``, ``n . h`` and ``alpha = max(r^2, ALPHA_MIN)``: the gradient is finite
everywhere (no square root of a map-dependent cosine), zero where a clamp or the horizon holds.
"""

from __future__ import annotations

import math

import torch

from .checks import check_svbrdf
from .geometry import CaptureSetup
from .kernel_interface import ALPHA_MIN

# kernels/brdf.h's COS_MIN (grazing cosines clamped, so that Lambda stays finite).
COS_MIN = 1e-4


def _ggx_lambda(alpha: torch.Tensor, cos_w: torch.Tensor) -> torch.Tensor:
    c2 = (cos_w * cos_w).clamp_min(COS_MIN * COS_MIN)
    tan2 = (1.0 - c2).clamp_min(0.0) / c2
    return (torch.sqrt(1.0 + alpha * alpha * tan2) - 1.0) * 0.5


def _brdf_cos_terms(n: torch.Tensor, v: torch.Tensor, l: torch.Tensor, alpha: torch.Tensor):
    """The diffuse factor ``cos_l / pi``, the specular lobe times cosine ``D G / (4 n.v)`` (both
    zero below either horizon) and Schlick's weight ``(1 - v.h)^5``: ``brdf_cos = kd * diffuse +
    (ks + (1 - ks) S) spec``. ``n`` ``[B, 3, H, W]``, ``v`` and ``l`` ``[..., 3, H, W]`` broadcast
    against it, ``alpha`` ``[B, 1, H, W]``."""
    cos_l = (n * l).sum(dim=-3, keepdim=True)
    cos_v = (n * v).sum(dim=-3, keepdim=True)
    v_dot_l = (v * l).sum(dim=-3, keepdim=True)
    cos_h = (cos_v + cos_l) * torch.rsqrt((2.0 * (1.0 + v_dot_l)).clamp_min(1e-12))
    a2 = alpha * alpha
    d = cos_h * cos_h * (a2 - 1.0) + 1.0
    ggx_d = a2 / (math.pi * d * d)
    cv = cos_v.clamp_min(COS_MIN)
    masking = 1.0 / (1.0 + _ggx_lambda(alpha, cv) + _ggx_lambda(alpha, cos_l.clamp_min(COS_MIN)))
    lit = (cos_l > 0) & (cos_v > 0)
    zero = torch.zeros((), dtype=n.dtype, device=n.device)
    spec = torch.where(lit, ggx_d * masking / (4.0 * cv), zero)
    diffuse = torch.where(lit, cos_l / math.pi, zero)
    v_dot_h = torch.sqrt(((1.0 + v_dot_l) * 0.5).clamp_min(0.0))
    x = 1.0 - v_dot_h.clamp(0.0, 1.0)
    return diffuse, spec, x * x * x * x * x


def render_point_lights_torch(svbrdf: torch.Tensor, positions: torch.Tensor, intensities: torch.Tensor,
                              setup: CaptureSetup | None = None) -> torch.Tensor:
    """Each material under each of its point lights, seen from the capture camera.

    Args:
        svbrdf: ``[B, 10, H, W]`` float tensor in the CONVENTIONS layout (unit normals, albedos and
            roughness in ``[0, 1]``), on any device; differentiable.
        positions: ``[B, K, 3]`` float tensor, the world positions of material ``b``'s ``K`` lights
            (a ``[K, 3]`` tensor gives every material the same lights).
        intensities: ``[B, K]`` (or ``[K]``) float tensor of radiant intensities, ``>= 0``.
        setup: the capture geometry (camera position, the texels' world points); ``None`` means
            ``CaptureSetup()``. Its screen and ``intensity`` are not used.

    Returns:
        ``[B, K, 3, H, W]`` linear radiance ``brdf_cos(n, v, l) I / d^2`` in ``svbrdf``'s dtype and
        device: ``ltcrender.render_point_light`` of each (material, light) pair, differentiable in
        ``svbrdf`` (not in the lights).

    Raises:
        ValueError: a bad ``svbrdf`` (as for the kernels' renderers), or lights of the wrong shape,
            non-finite positions, negative or non-finite intensities.
    """
    check_svbrdf(svbrdf.detach())
    setup = setup or CaptureSetup()
    batch, _, height, width = svbrdf.shape
    dtype, device = svbrdf.dtype, svbrdf.device
    positions = torch.as_tensor(positions, dtype=dtype, device=device)
    intensities = torch.as_tensor(intensities, dtype=dtype, device=device)
    if positions.dim() == 2:
        positions = positions.expand(batch, -1, -1)
    if intensities.dim() == 1:
        intensities = intensities.expand(batch, -1)
    if positions.dim() != 3 or positions.shape[0] != batch or positions.shape[2] != 3:
        raise ValueError(f"positions: expected [B, K, 3] or [K, 3] with B = {batch}, got {tuple(positions.shape)}")
    if intensities.shape != positions.shape[:2]:
        raise ValueError(f"intensities: expected {tuple(positions.shape[:2])} (one per light), "
                         f"got {tuple(intensities.shape)}")
    if not torch.isfinite(positions).all():
        raise ValueError("positions: NaN or inf")
    if not (torch.isfinite(intensities).all() and (intensities >= 0).all()):
        raise ValueError("intensities: must be finite and >= 0")
    points = torch.as_tensor(setup.surface_points(height, width), dtype=dtype, device=device).permute(2, 0, 1)
    camera = torch.as_tensor(setup.camera_position(), dtype=dtype, device=device).view(3, 1, 1)
    v = camera - points
    v = v / v.norm(dim=0, keepdim=True)                                    # [3, H, W]
    to_light = positions.view(batch, -1, 3, 1, 1) - points                 # [B, K, 3, H, W]
    dist2 = (to_light * to_light).sum(dim=2, keepdim=True)
    l = to_light * torch.rsqrt(dist2)
    n = svbrdf[:, None, 0:3]
    kd, ks = svbrdf[:, None, 3:6], svbrdf[:, None, 7:10]
    alpha = (svbrdf[:, None, 6:7] ** 2).clamp_min(ALPHA_MIN)
    diffuse, spec, schlick = _brdf_cos_terms(n, v, l, alpha)
    radiance = kd * diffuse + (ks + (1.0 - ks) * schlick) * spec
    return radiance * (intensities.view(batch, -1, 1, 1, 1) / dist2)
