"""Light patterns: the learned one's parametrisation and the fixed ones of the paper's ablation.

The learned pattern is ``sigmoid(logits)``, so it always lies in (0, 1) and gradient steps never
have to be clipped; zero logits are the paper's uniform grey start (0.5). The ``centred``
parametrisation subtracts each channel's mean logit first: under purely relative sensor noise a
channel's overall gain carries no information (the render is linear in the pattern), yet its
gradient is the largest and most consistent one, and with free gains it drives the channels into
the sigmoid's flat tails within a few hundred steps, where the spatial structure can no longer
grow (the 3000-step ablation of session 3 ended as a uniform yellow screen). Centred logits keep
every channel's gain fixed and leave only the structure to learn. Fixed patterns
(Table 2): constant, linear light (a bright bar across the screen), step edge (Wang et al.
2011), point light (a point source at the screen's centre, rendered with the point-light
renderer), and a picked pattern read from an image (:func:`hand_picked_pattern` makes the one
the ablation uses: low-frequency RGB variation plus high-frequency detail, as the paper describes
its hand-picked pattern).
"""

from __future__ import annotations

import numpy as np
import torch

import ltcrender
from ltcrender.exact import render_point_light

FIXED_PATTERNS = ("constant", "linear", "step", "point")
ABLATION_PATTERNS = ("learned", "constant", "linear", "step", "point", "picked")
LINEAR_LIGHT_WIDTH = 1 / 16  # fraction of the screen width lit by the linear light
POINT_LIGHT_INTENSITY = 0.25  # radiant intensity of the point light, matched to the screen's power
PICKED_STRIPES = 8  # periods of the picked pattern's high-frequency stripes across the screen
PICKED_STRIPE_DEPTH = 0.3  # their modulation depth


def logits_from_pattern(pattern: torch.Tensor, eps: float = 1e-4) -> torch.Tensor:
    p = pattern.clamp(eps, 1 - eps)
    return torch.log(p) - torch.log1p(-p)


PATTERN_PARAMETRIZATIONS = ("sigmoid", "centred")


def upsample_logits(logits: torch.Tensor, size: int) -> torch.Tensor:
    """``[3, g, g]`` logits -> ``[3, size, size]`` by bilinear interpolation (cell centres aligned,
    edges clamped); the identity when ``g == size``. A coarse logit grid is the ablation's learned
    pattern: Adam normalises each parameter's step, so with one logit per texel the texels that few
    fetches reach take full-size steps on pure noise and the pattern turns to speckle; one logit per
    block pools the gradient of all its texels."""
    if logits.shape[-1] == size and logits.shape[-2] == size:
        return logits
    return torch.nn.functional.interpolate(logits[None], size=(size, size), mode="bilinear",
                                           align_corners=False)[0]


def pattern_from_logits(logits: torch.Tensor, parametrization: str = "sigmoid") -> torch.Tensor:
    """``[3, Hp, Wp]`` logits -> pattern in (0, 1): ``sigmoid(logits)``, or with ``"centred"``
    ``sigmoid(logits - per-channel mean of logits)`` (module docstring)."""
    if parametrization == "centred":
        logits = logits - logits.mean(dim=(1, 2), keepdim=True)
    elif parametrization != "sigmoid":
        raise ValueError(f"parametrization: expected one of {', '.join(PATTERN_PARAMETRIZATIONS)}, "
                         f"got {parametrization!r}")
    return torch.sigmoid(logits)


def _ramp(size: int) -> torch.Tensor:
    """``[size]``: 0.05 to 1 over texel centres, so that a ramp lights every pixel."""
    t = (torch.arange(size, dtype=torch.float32) + 0.5) / size
    return 0.05 + 0.95 * t


def ramp_pattern(size: int) -> torch.Tensor:
    """``[3, size, size]`` gradient illumination: red rises along the screen's x (columns), green along
    its y (from the ``-y`` edge, the last row, to the ``+y`` edge), blue constant at 1/2; both ramps from
    0.05 so every channel lights every pixel. A glossy pixel's red/blue and green/blue ratios say where
    on the screen its reflection lands (the identifiability study's third screen, and a learned
    pattern's possible start: ``PATTERN_STARTS``)."""
    ramp = _ramp(size)
    red = ramp[None, :].expand(size, size)
    green = ramp.flip(0)[:, None].expand(size, size)
    return torch.stack([red, green, torch.full((size, size), 0.5)]).contiguous()


def with_y_ramp(pattern: torch.Tensor, channel: int = 0) -> torch.Tensor:
    """``pattern [3, S, S]`` with one channel replaced by :func:`ramp_pattern`'s y ramp (0.05 at the
    screen's ``-y`` edge, the last row, to 1 at its ``+y`` edge, row 0; the same in every column),
    the other channels bitwise as they were. The shipped pattern varies along x only (red constant,
    green and blue split across x), so a normal's y-tilt barely changes the image; a y ramp in one
    channel makes it move a glossy pixel's colour (``benchmarks/tilt_bounds.py``)."""
    size = pattern.shape[-2]
    out = pattern.detach().clone()
    out[channel] = _ramp(size).flip(0)[:, None].expand(size, pattern.shape[-1]).to(out.dtype)
    return out


PATTERN_STARTS = ("grey", "ramp")  # a learned pattern's first value: uniform 0.5, or ramp_pattern


def start_logits(start: str, cells: int, parametrization: str = "sigmoid") -> torch.Tensor:
    """``[3, cells, cells]`` logits whose pattern (``pattern_from_logits``, upsampled from the cell
    centres) starts a learned pattern: zeros for ``"grey"``; for ``"ramp"`` the logits of
    ``ramp_pattern(cells)``, so that the pattern is the ramp at the cell centres. Under ``"centred"``
    each channel's mean logit is removed, as that parametrization does: the ramps keep their shape and
    direction, their mean logit moves to 0 (red and green then centre on 0.5)."""
    if start == "grey":
        return torch.zeros(3, cells, cells)
    if start != "ramp":
        raise ValueError(f"start: expected one of {', '.join(PATTERN_STARTS)}, got {start!r}")
    logits = logits_from_pattern(ramp_pattern(cells))
    if parametrization == "centred":
        logits = logits - logits.mean(dim=(1, 2), keepdim=True)
    return logits


def fixed_pattern(name: str, size: int) -> torch.Tensor:
    """``[3, size, size]`` float32 in [0, 1] for one of :data:`FIXED_PATTERNS` (``point`` gives
    the all-black screen: its light is the point source)."""
    x = (torch.arange(size, dtype=torch.float32) + 0.5) / size
    if name == "constant":
        return torch.ones(3, size, size)
    if name == "linear":  # a vertical bar of light through the screen's centre
        bar = ((x - 0.5).abs() <= LINEAR_LIGHT_WIDTH / 2).float()
        return bar[None, None, :].expand(3, size, size).clone()
    if name == "step":  # left half dark, right half lit
        return (x >= 0.5).float()[None, None, :].expand(3, size, size).clone()
    if name == "point":
        return torch.zeros(3, size, size)
    raise ValueError(f"pattern: expected one of {', '.join(FIXED_PATTERNS)}, 'learned' or 'picked:PATH', got {name!r}")


# The renderer's benchmark patterns: one registry for benchmarks/bench_render.py,
# benchmarks/calibrate_ltc.py and the renderer's picture (reconstruct.render_figure).
BENCH_PATTERNS = ("constant", "smooth", "step", "noise")
BENCH_PATTERN_SIZE = 256
NOISE_BLOCKS = 16  # blocks per side of the blocky RGB noise
NOISE_SEED = 0


def bench_pattern(name: str, size: int = BENCH_PATTERN_SIZE) -> torch.Tensor:
    """``[3, size, size]`` float32 in [0, 1], row 0 the screen's +y edge, column 0 its -x edge.

    - ``constant``: 1 everywhere (a uniformly lit screen), ``fixed_pattern("constant")``.
    - ``smooth``: one smooth period per channel, in [0.1, 0.9]:
      ``R = 0.5 + 0.4 sin(2 pi (x + 0.1))``, ``G = 0.5 + 0.4 sin(2 pi (y + 0.3))``,
      ``B = 0.5 + 0.4 cos(2 pi (x - y) / sqrt 2)``, with ``x`` the column and ``y`` the row
      (texel centres, in [0, 1]).
    - ``step``: a step edge, the left half (``x < 0.5``) dark (0), the right half lit (1), in
      all channels: ``fixed_pattern("step")``.
    - ``noise``: blocky RGB noise, ``16 x 16`` blocks each with an independent uniform [0, 1]
      value per channel (``numpy.random.default_rng(0)``), nearest-neighbour upsampled.
    """
    size = int(size)
    if size < NOISE_BLOCKS or size % NOISE_BLOCKS:
        raise ValueError(f"pattern size: expected a positive multiple of {NOISE_BLOCKS}, got {size}")
    if name in ("constant", "step"):
        return fixed_pattern(name, size).contiguous()
    if name == "smooth":
        c = (torch.arange(size, dtype=torch.float64) + 0.5) / size
        y, x = torch.meshgrid(c, c, indexing="ij")
        two_pi = 2 * np.pi
        p = torch.stack([0.5 + 0.4 * torch.sin(two_pi * (x + 0.1)),
                         0.5 + 0.4 * torch.sin(two_pi * (y + 0.3)),
                         0.5 + 0.4 * torch.cos(two_pi * (x - y) / np.sqrt(2.0))])
    elif name == "noise":
        blocks = np.random.default_rng(NOISE_SEED).random((3, NOISE_BLOCKS, NOISE_BLOCKS))
        rep = size // NOISE_BLOCKS
        p = torch.from_numpy(np.repeat(np.repeat(blocks, rep, axis=1), rep, axis=2))
    else:
        raise ValueError(f"pattern: expected one of {', '.join(BENCH_PATTERNS)}, got {name!r}")
    return p.to(torch.float32).contiguous()


def read_pattern(path: str, size: int) -> torch.Tensor:
    """A picked pattern from an image file (sRGB-decoded for 8/16-bit files), resized to size^2."""
    import cv2

    from .imageio import read_image

    image = read_image(path, linearize=True)[..., :3]
    if image.shape[2] == 1:
        image = np.repeat(image, 3, axis=2)
    image = cv2.resize(image, (size, size), interpolation=cv2.INTER_AREA)
    return torch.from_numpy(np.clip(image, 0, 1).transpose(2, 0, 1).copy()).float()


def hand_picked_pattern(size: int) -> torch.Tensor:
    """``[3, size, size]`` in [0, 1]: the ablation's hand-picked RGB pattern.

    Low frequencies give each channel its own gradient (red rises left to right, green top to
    bottom, blue falls from the centre outwards), so that a highlight's colour tells where on the
    screen it comes from; stripes at :data:`PICKED_STRIPES` periods, crossed in the two diagonal
    directions, add the high frequencies."""
    x = (torch.arange(size, dtype=torch.float64) + 0.5) / size
    v, u = torch.meshgrid(x, x, indexing="ij")
    radius = torch.sqrt((u - 0.5) ** 2 + (v - 0.5) ** 2) / 0.5 ** 0.5
    low = torch.stack([u, v, 1 - radius])
    stripes = torch.stack([torch.cos(2 * torch.pi * PICKED_STRIPES * (u + v)),
                           torch.cos(2 * torch.pi * PICKED_STRIPES * (u - v)),
                           torch.cos(2 * torch.pi * PICKED_STRIPES * u)])
    pattern = (0.15 + 0.7 * low) * (1 + PICKED_STRIPE_DEPTH * stripes)
    return pattern.clamp(0, 1).float()


def render_under(maps: torch.Tensor, pattern: torch.Tensor, setup: ltcrender.CaptureSetup, kind: str = "learned",
                 method: str = "ltc") -> torch.Tensor:
    """The capture of ``maps [B, 10, H, W]`` under a pattern of the given kind -> ``[B, 3, H, W]``.

    ``kind == "point"`` is the paper's point-light baseline: a point source at the screen's centre
    (physically based, so ``method`` does not apply) instead of the black screen that stands for it
    in ``pattern``; every other kind is ``ltcrender.render(maps, pattern, setup, method)``."""
    if kind == "point":
        return render_point_light(maps, setup.light_center(), POINT_LIGHT_INTENSITY * setup.intensity, setup)
    return ltcrender.render(maps, pattern, setup, method=method)
