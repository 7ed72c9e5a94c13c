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


def map_rmse_interval(pred: torch.Tensor, target: torch.Tensor, draws: int = 2000, level: float = 0.95,
                      seed: int = 0) -> tuple[float, float]:
    """A percentile bootstrap interval of :func:`map_rmse`'s ``"average"`` over the materials of a batch
    ``[B, 10, H, W]``: the set redrawn ``draws`` times with replacement, each draw's figure pooled over
    its pixels as :func:`map_rmse` pools them. A few materials (a metal read as a dielectric) carry much
    of a set's squared error, so a set of 24 leaves this figure uncertain by about its tenth."""
    diff = encode_svbrdf(pred.float()) - encode_svbrdf(target.float())
    per_material = torch.stack([diff[:, sl].double().pow(2).mean(dim=(1, 2, 3)) for sl in MAP_SLICES.values()],
                               dim=1)  # [B, maps]: each material's mean squared error per map
    count = len(per_material)
    picks = torch.randint(count, (draws, count), generator=torch.Generator().manual_seed(seed))
    figures = per_material[picks].mean(dim=1).sqrt().mean(dim=1)  # same pixels per material: pooled
    tail = (1.0 - level) / 2
    return float(torch.quantile(figures, tail)), float(torch.quantile(figures, 1.0 - tail))


def normal_tilt_rmse(pred: torch.Tensor, target: torch.Tensor) -> dict[str, dict[str, float]]:
    """Per tilt axis (``"x"``, ``"y"``: the unit normal's x and y components, ``[B, 10, H, W]``
    maps), the prediction's RMSE, the flat normal's (the RMS of the true component) and the share of
    the component's mean square the prediction explains, ``1 - (rmse / flat)^2``. The screen lights
    the sample from one side, so the image can tell one axis better than the other (a pattern that
    varies along x only says little about a y-tilt)."""
    out = {}
    for axis, channel in (("x", 0), ("y", 1)):
        err = (pred[:, channel].double() - target[:, channel].double()).pow(2).mean()
        flat = target[:, channel].double().pow(2).mean()
        out[axis] = {"rmse": float(err.sqrt()), "flat": float(flat.sqrt()),
                     "explained": float(1.0 - err / flat) if flat > 0 else float("nan")}
    return out


def stride_energy(maps: torch.Tensor, stride: int) -> torch.Tensor:
    """Share of each map's non-constant power at the frequencies of a period-``stride`` pattern:
    ``[B, C]``, in [0, 1]. The DFT of each channel ``[H, W]`` (``H`` and ``W`` multiples of
    ``stride``), power on the lattice of frequencies ``(k H / stride, l W / stride)`` except (0, 0),
    over all power except (0, 0). A checkerboard at an upsampler's stride puts its energy there;
    white noise has ``(stride^2 - 1) / (H W - 1)`` of it there. A constant channel gives 0."""
    h, w = maps.shape[-2:]
    if stride < 2 or h % stride or w % stride:
        raise ValueError(f"stride_energy: map size {h} x {w} must be a multiple of stride {stride} >= 2")
    power = torch.fft.fft2(maps.double()).abs() ** 2
    power[..., 0, 0] = 0.0
    total = power.sum(dim=(-2, -1))
    lattice = power[..., :: h // stride, :: w // stride].sum(dim=(-2, -1))
    return torch.where(total > 0, lattice / total.clamp_min(1e-300), torch.zeros_like(total)).float()


def image_rmse(pred: torch.Tensor, target: torch.Tensor) -> float:
    """RMSE of two renderings ``[B, 3, H, W]`` after clamping to [0, 1] and sRGB encoding."""
    from .encoding import linear_to_srgb

    return float((linear_to_srgb(pred) - linear_to_srgb(target)).pow(2).mean().sqrt())


# SSIM of Wang et al. 2004 ("Image quality assessment: from error visibility to structural
# similarity"), with the constants of their reference implementation (ssim_index.m).
SSIM_WINDOW = 11
SSIM_SIGMA = 1.5
SSIM_K1 = 0.01
SSIM_K2 = 0.03


def gaussian_window(size: int = SSIM_WINDOW, sigma: float = SSIM_SIGMA) -> torch.Tensor:
    """The normalised 1-D Gaussian ``[size]`` (float64) whose outer product is SSIM's window."""
    t = torch.arange(size, dtype=torch.float64) - (size - 1) / 2
    g = torch.exp(-(t * t) / (2 * sigma * sigma))
    return g / g.sum()


def ssim(x: torch.Tensor, y: torch.Tensor, data_range: float = 1.0) -> torch.Tensor:
    """Mean SSIM of each image pair, ``x``, ``y`` ``[B, C, H, W]`` -> ``[B]`` (float64).

    Gaussian-weighted local statistics (11 x 11 window, sigma 1.5; population moments, no
    Bessel correction), ``C1 = (0.01 L)^2``, ``C2 = (0.03 L)^2`` with ``L = data_range``;
    each channel on its own, the SSIM map averaged over channels and pixels. Only windows lying
    wholly inside the image are used (``'valid'`` filtering, as the reference ssim_index.m does),
    so no border convention enters and H, W must be at least 11.
    """
    if x.shape != y.shape or x.dim() != 4:
        raise ValueError(f"ssim: expected two tensors [B, C, H, W] of one shape, got {list(x.shape)} "
                         f"and {list(y.shape)}")
    if min(x.shape[-2:]) < SSIM_WINDOW:
        raise ValueError(f"ssim: images must be at least {SSIM_WINDOW} x {SSIM_WINDOW}, got {list(x.shape[-2:])}")
    x, y = x.double(), y.double()
    channels = x.shape[1]
    g = gaussian_window()
    window = (g[:, None] * g[None, :]).expand(channels, 1, SSIM_WINDOW, SSIM_WINDOW).contiguous()

    def blur(a: torch.Tensor) -> torch.Tensor:
        return torch.nn.functional.conv2d(a, window, groups=channels)

    c1, c2 = (SSIM_K1 * data_range) ** 2, (SSIM_K2 * data_range) ** 2
    mu_x, mu_y = blur(x), blur(y)
    # E[xy] - E[x]E[y] in float64: the cancellation costs ~1e-16 relative, far below C2.
    var_x = blur(x * x) - mu_x * mu_x
    var_y = blur(y * y) - mu_y * mu_y
    cov = blur(x * y) - mu_x * mu_y
    index = ((2 * mu_x * mu_y + c1) * (2 * cov + c2)) / ((mu_x * mu_x + mu_y * mu_y + c1) * (var_x + var_y + c2))
    return index.mean(dim=(1, 2, 3))


def paired_difference(reference: torch.Tensor, candidate: torch.Tensor,
                      z: float = 1.96) -> tuple[float, float, int]:
    """``candidate - reference`` over paired per-item scores ``[N]`` (items where either is NaN left
    out): the mean difference, ``z`` standard errors of it (1.96: the half-width of a normal 95 %
    interval; NaN below two items) and the number of pairs."""
    d = (candidate.double() - reference.double())
    d = d[~torch.isnan(d)]
    if len(d) < 2:
        return (float(d.mean()) if len(d) else float("nan")), float("nan"), len(d)
    return float(d.mean()), float(z * d.std(unbiased=True) / len(d) ** 0.5), len(d)
