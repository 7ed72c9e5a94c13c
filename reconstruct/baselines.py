"""Reference predictors that tell how much a trained network has learned beyond the trivial.

Mean maps
    The image-free predictor: every pixel of every material gets the per-channel mean of the
    *encoded* training maps (the constant that minimises the encoded-map RMSE the paper reports),
    decoded back to an SVBRDF, so its normal is the renormalised mean, close to flat. A network
    scoring near it has learned per-material averages at best.

Per-pixel linear probe
    Least squares from a fixed set of per-pixel features of the input image to the encoded maps
    (:func:`probe_features`): the model-side log image, its square, its products with the pixel's
    position, the position, and the image's mean log radiance (the one non-local feature: it
    carries the material's overall level). It sees no neighbourhood, so it measures what one
    pixel's colour under a pattern says about the maps there, without the run-to-run noise of
    training a network; a pattern whose structure a network can only use through spatial context
    gains nothing here.
"""

from __future__ import annotations

import torch

from .encoding import SVBRDF_CHANNELS, decode_svbrdf, encode_svbrdf
from .network import position_grid, transform_input

PROBE_RIDGE = 1e-6  # Tikhonov weight per sample: the features are O(1), so this only guards against rank loss


def mean_maps(train_maps: torch.Tensor) -> torch.Tensor:
    """The image-free predictor of ``train_maps [N, 10, H, W]`` (float32): ``[10]`` linear SVBRDF values,
    the decoded per-channel mean of the encoded maps."""
    if train_maps.dim() != 4 or train_maps.shape[1] != SVBRDF_CHANNELS:
        raise ValueError(f"train_maps: expected [N, {SVBRDF_CHANNELS}, H, W], got {list(train_maps.shape)}")
    encoded = encode_svbrdf(train_maps.float()).mean(dim=(0, 2, 3))
    return decode_svbrdf(encoded[:, None, None])[:, 0, 0]


def best_constant_material(maps: torch.Tensor) -> torch.Tensor:
    """The single constant SVBRDF ``[10]`` that minimises ``map_rmse(constant, maps)["average"]``
    over a set ``maps [N, 10, H, W]`` (the figure an outside set's scores are judged against).

    ``map_rmse`` pools each map's squared error over the whole batch and its channels, and the
    average is a sum of one term per map, each depending on that map's channels only; so each map
    is minimised on its own, and the square root is monotone. For diffuse, roughness and
    specular the encoded channels are free in [0, 1], and the pooled squared error is least at the
    per-channel mean of the encoded maps. The encoded normal ``n * 0.5 + 0.5`` of a unit normal lies
    on the sphere of radius 1/2 about (1/2, 1/2, 1/2); the point of a sphere nearest to the mean
    (which minimises the pooled squared error up to a constant) is the radial projection of the
    mean, i.e. the mean decoded and renormalised. Both are what :func:`mean_maps` computes, here
    of the set itself rather than of training materials."""
    return mean_maps(maps)


def predict_mean_maps(mean: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
    """``mean [10]`` broadcast to the shape of the SVBRDF batch ``like [B, 10, H, W]``."""
    return mean[None, :, None, None].expand_as(like).contiguous()


def probe_features(images: torch.Tensor) -> torch.Tensor:
    """Per-pixel probe features of linear images ``[B, 3, H, W]`` -> ``[B * H * W, 18]`` (float64)."""
    if images.dim() != 4 or images.shape[1] != 3:
        raise ValueError(f"images: expected [B, 3, H, W], got {list(images.shape)}")
    b, _, h, w = images.shape
    log_image = transform_input(images.double())
    pos = position_grid(h, w, dtype=torch.float64)[None].expand(b, -1, -1, -1)
    level = log_image.mean(dim=(2, 3), keepdim=True).expand(-1, -1, h, w)
    parts = [log_image, log_image ** 2, log_image * pos[:, :1], log_image * pos[:, 1:], pos, level,
             torch.ones_like(pos[:, :1])]
    return torch.cat(parts, dim=1).permute(0, 2, 3, 1).reshape(b * h * w, -1)


def fit_probe(images: torch.Tensor, maps: torch.Tensor) -> torch.Tensor:
    """Least-squares weights ``[18, 10]`` (float64) from :func:`probe_features` of ``images [N, 3, H, W]``
    to the encoded ``maps [N, 10, H, W]``."""
    if maps.shape[0] != images.shape[0] or maps.shape[-2:] != images.shape[-2:]:
        raise ValueError(f"images {list(images.shape)} and maps {list(maps.shape)} do not pair up")
    x = probe_features(images)
    y = encode_svbrdf(maps.double()).permute(0, 2, 3, 1).reshape(x.shape[0], SVBRDF_CHANNELS)
    gram = x.T @ x + PROBE_RIDGE * x.shape[0] * torch.eye(x.shape[1], dtype=x.dtype)
    return torch.linalg.solve(gram, x.T @ y)


def predict_probe(weights: torch.Tensor, images: torch.Tensor) -> torch.Tensor:
    """The probe's SVBRDF ``[B, 10, H, W]`` (float32) for ``images [B, 3, H, W]``: encoded maps clamped
    to [0, 1], then decoded (normals renormalised)."""
    b, _, h, w = images.shape
    encoded = (probe_features(images) @ weights).clamp(0.0, 1.0)
    encoded = encoded.reshape(b, h, w, SVBRDF_CHANNELS).permute(0, 3, 1, 2)
    return decode_svbrdf(encoded).float()
