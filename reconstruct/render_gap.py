"""A learned model of the online renderer's error under one held capture: LTC renders made to look
like exact ones, for training on as many "exact" inputs as the generator can draw.

Why: the shipped model scores 0.127 on LTC inputs and 0.142 on exact renders of the same held-out
materials (BENCHMARKS.md input-gap); the exact pool (:mod:`reconstruct.exact_pool`) closes part of
that with a few hundred exact renders at 5 to 80 s each, which training then sees again and again.
The LTC render is about 2 % off the exact one, and the error is a function of each pixel's material
and of where its lobe falls on the screen, so it can be learned from the pool's pairs once and applied
to every online render after.

The model: per pixel (1 x 1 convolutions, so that it cannot copy texture across pixels), from the
pixel's maps, its position (with sines and cosines of :data:`FOURIER_OCTAVES` octaves, the capture's
geometry) and the logs of five LTC renders (:func:`probe_images`: the render itself, its specular and
diffuse parts, and the specular part at :data:`ROUGHNESS_PROBES` times the roughness, which tell how the
pattern under the lobe changes with the lobe's size, where the LTC's prefiltered fetch errs), it
predicts ``log(exact + eps) - log(ltc + eps)`` per channel; :meth:`RenderGapModel.correct` applies it.
Its last layer starts at zero, so an untrained model is the identity. It is fitted to a pool's
materials by :func:`fit_render_gap` with the squared error relative to each image's mean (every
material counts alike), and holds the capture it was fitted under (:func:`capture_key`), so that it
is never applied under another.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Callable
from pathlib import Path

import torch
from torch import nn

from ltcrender import render
from ltcrender.geometry import CaptureSetup
from svbrdf_base.errors import InputError

GAP_EPS = 1e-4  # radiance added before the logs: the darkest pixels' ratio is noise
FOURIER_OCTAVES = 4
ROUGHNESS_PROBES = (0.7, 1.4)  # roughness factors of the extra specular-only probes
PROBE_CHANNELS = 3 * (3 + len(ROUGHNESS_PROBES))
MAP_CHANNELS = 10
WIDTH = 48
FORMAT = "render-gap-1"


def capture_key(pattern: torch.Tensor, setup: CaptureSetup) -> str:
    """A digest of the capture (pattern values, setup) a gap model belongs to."""
    return hashlib.sha1(pattern.detach().float().cpu().contiguous().numpy().tobytes()
                        + repr(setup.to_dict()).encode()).hexdigest()


def probe_images(maps: torch.Tensor, pattern: torch.Tensor, setup: CaptureSetup) -> torch.Tensor:
    """``[B, 15, H, W]`` float32: the LTC renders of ``maps [B, 10, H, W]`` under ``pattern`` that
    the model reads, in order: the render, its specular part (diffuse albedo 0), its diffuse part
    (specular albedo 0), and the specular part at each of :data:`ROUGHNESS_PROBES` times the
    roughness (clamped to [0, 1]). The first three channels are the render to be corrected."""
    with torch.no_grad():
        maps = maps.detach().float()
        pattern = pattern.detach().float()
        variants = [maps]
        specular = maps.clone()
        specular[:, 3:6] = 0
        variants.append(specular)
        diffuse = maps.clone()
        diffuse[:, 7:10] = 0
        variants.append(diffuse)
        for factor in ROUGHNESS_PROBES:
            scaled = specular.clone()
            scaled[:, 6] = (scaled[:, 6] * factor).clamp(0, 1)
            variants.append(scaled)
        images = render(torch.cat(variants), pattern, setup).float()
        return images.reshape(len(variants), len(maps), 3, *maps.shape[2:]).transpose(0, 1).flatten(1, 2)


def _positions(batch: int, height: int, width: int, octaves: int) -> torch.Tensor:
    """``[B, 2 + 4 octaves, H, W]``: x, y in [-1, 1] and their sines and cosines at 2^k pi."""
    ys, xs = torch.meshgrid(torch.linspace(-1, 1, height), torch.linspace(-1, 1, width), indexing="ij")
    p = torch.stack([xs, ys])[None]
    angles = p[:, :, None] * (2.0 ** torch.arange(octaves) * math.pi)[None, None, :, None, None]
    return torch.cat([p, angles.sin().flatten(1, 2), angles.cos().flatten(1, 2)], 1).expand(batch, -1, -1, -1)


class RenderGapModel(nn.Module):
    """Per-pixel MLP: ``log(exact) - log(ltc)`` from the maps, the position and :func:`probe_images`."""

    def __init__(self, width: int = WIDTH, octaves: int = FOURIER_OCTAVES, capture: str = ""):
        super().__init__()
        self.width, self.octaves, self.capture = int(width), int(octaves), str(capture)
        inputs = MAP_CHANNELS + 2 + 4 * self.octaves + PROBE_CHANNELS
        self.mlp = nn.Sequential(nn.Conv2d(inputs, width, 1), nn.GELU(), nn.Conv2d(width, width, 1), nn.GELU(),
                                 nn.Conv2d(width, width, 1), nn.GELU(), nn.Conv2d(width, 3, 1))
        nn.init.zeros_(self.mlp[-1].weight)  # the identity until fitted
        nn.init.zeros_(self.mlp[-1].bias)

    def forward(self, maps: torch.Tensor, probes: torch.Tensor) -> torch.Tensor:
        """``[B, 3, H, W]`` predicted log ratio for ``maps [B, 10, H, W]`` and ``probes [B, 15, H, W]``."""
        b, _, h, w = maps.shape
        x = torch.cat([maps.float(), _positions(b, h, w, self.octaves).to(maps.device),
                       torch.log(probes.float() + GAP_EPS)], 1)
        return self.mlp(x)

    def correct(self, maps: torch.Tensor, probes: torch.Tensor) -> torch.Tensor:
        """``[B, 3, H, W]``: the LTC render (``probes[:, :3]``) times the predicted ratio, >= 0."""
        ltc = probes[:, :3].float()
        return ((ltc + GAP_EPS) * self.forward(maps, probes).exp() - GAP_EPS).clamp_min(0)

    def apply_to(self, maps: torch.Tensor, pattern: torch.Tensor, setup: CaptureSetup) -> torch.Tensor:
        """The corrected LTC render of ``maps`` under this model's capture (InputError under another)."""
        if self.capture and capture_key(pattern, setup) != self.capture:
            raise InputError("render gap model: fitted under another pattern or setup")
        with torch.no_grad():
            return self.correct(maps, probe_images(maps, pattern, setup))


def fit_render_gap(maps: torch.Tensor, exact: torch.Tensor, pattern: torch.Tensor, setup: CaptureSetup,
                   steps: int = 3000, batch: int = 4, lr: float = 2e-3, seed: int = 0,
                   progress: Callable[[int, float], None] | None = None) -> RenderGapModel:
    """A :class:`RenderGapModel` fitted to materials ``maps [N, 10, H, W]`` and their exact renders
    ``exact [N, 3, H, W]`` under ``pattern`` and ``setup``: Adam at ``lr`` along a cosine to 0 over
    ``steps``, ``batch`` materials a step drawn with ``seed``, on the squared error of the corrected
    render relative to each material's mean exact radiance. ``progress(step, loss)`` every step."""
    if maps.shape[0] != exact.shape[0] or maps.shape[2:] != exact.shape[2:]:
        raise InputError(f"render gap fit: maps {tuple(maps.shape)} and exact renders {tuple(exact.shape)} differ")
    torch.manual_seed(seed)
    model = RenderGapModel(capture=capture_key(pattern, setup))
    probes = torch.cat([probe_images(maps[i:i + 16], pattern, setup) for i in range(0, len(maps), 16)])
    opt = torch.optim.Adam(model.parameters(), lr)
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(opt, max(steps, 1))
    g = torch.Generator().manual_seed(seed)
    scale = exact.float().mean(dim=(1, 2, 3), keepdim=True).clamp_min(1e-12)
    for step in range(steps):
        idx = torch.randint(len(maps), (batch,), generator=g)
        loss = ((model.correct(maps[idx], probes[idx]) - exact[idx].float()) / scale[idx]).pow(2).mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        schedule.step()
        if progress is not None:
            progress(step + 1, loss.item())
    return model.eval()


def save_render_gap(model: RenderGapModel, path: str | Path, info: dict | None = None) -> None:
    torch.save({"format": FORMAT, "width": model.width, "octaves": model.octaves, "capture": model.capture,
                "state": model.state_dict(), "info": dict(info or {})}, Path(path))


def load_render_gap(path: str | Path) -> RenderGapModel:
    """The model :func:`save_render_gap` wrote (InputError for a missing or foreign file)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"render gap model {path}: not found (fit one with svbrdf-fit-gap)")
    data = torch.load(path, weights_only=True)
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise InputError(f"render gap model {path}: not a {FORMAT} file")
    model = RenderGapModel(data["width"], data["octaves"], data["capture"])
    model.load_state_dict(data["state"])
    model.info = data.get("info", {})
    return model.eval()
