"""Error figures as the paper reports them: RMSE of maps encoded as stored images in [0, 1]."""

from __future__ import annotations

import torch

from .encoding import MAP_SLICES, encode_svbrdf


def map_rmse(pred: torch.Tensor, target: torch.Tensor) -> dict[str, float]:
    """Per-map RMSE of encoded maps (normal n*0.5+0.5, albedos sRGB, roughness linear) over a
    batch ``[B, 10, H, W]``, and their average ``"average"`` (the paper's Avg. column)."""
    diff = encode_svbrdf(pred.float()) - encode_svbrdf(target.float())
    out = {name: float(diff[:, sl].pow(2).mean().sqrt()) for name, sl in MAP_SLICES.items()}
    out["average"] = sum(out.values()) / len(MAP_SLICES)
    return out


def image_rmse(pred: torch.Tensor, target: torch.Tensor) -> float:
    """RMSE of two renderings ``[B, 3, H, W]`` after clamping to [0, 1] and sRGB encoding."""
    from .encoding import linear_to_srgb

    return float((linear_to_srgb(pred) - linear_to_srgb(target)).pow(2).mean().sqrt())
