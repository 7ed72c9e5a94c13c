"""One picture of the LTC renderer against the exact one, for a procedural material and a pattern.

:func:`make_figure` writes one PNG: the pattern | the LTC render | the exact render, then the
relative error | the gradient of one pixel's luminance with respect to the pattern (and, in the
notes, with respect to that pixel's ten map channels)
(``torch.autograd.grad`` through ``ltcrender.render``) | the numbers. The command is ``ltc-figure``
(cli/render_figure.py).

Renders are shown tone-mapped: one exposure for both (the exact render's 99th percentile over all
values maps to 1), then sRGB. The error map is ``|LTC - exact|`` in luminance divided by the exact
render's mean luminance (the normalisation of the benchmark's relative RMSE, so dark pixels do not
blow up). The pattern is shown sRGB-encoded (its values are linear radiance). Patterns are the
benchmark's (:func:`reconstruct.patterns.bench_pattern`) or an image file.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

import ltcrender
from ltcrender.exact import auto_supersample
from ltcrender.ltc import LTCOptions
from svbrdf_base.errors import InputError
from svbrdf_base.fileio import atomic_write

from . import procedural
from .encoding import linear_to_srgb
from .patterns import BENCH_PATTERN_SIZE, BENCH_PATTERNS, bench_pattern, read_pattern
from .photo import LUMINANCE
from .tonemap import tone_map

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".exr", ".tif", ".tiff")
MIN_SIZE = 8  # map pixels per side: below it the panels show nothing legible


def luminance(image: torch.Tensor) -> torch.Tensor:
    """``[..., 3, H, W]`` -> ``[..., H, W]`` (linear Rec. 709 weights)."""
    w = torch.tensor(LUMINANCE, dtype=image.dtype).reshape(3, 1, 1)
    return (image * w).sum(-3)


def exposure_for(image: np.ndarray, percentile: float = 99.0) -> float:
    """The factor that maps the ``percentile`` of all of ``image``'s values to 1 (1 for a black image)."""
    top = float(np.percentile(image, percentile))
    return 1.0 / top if top > 0 else 1.0


def load_pattern(spec: str, size: int) -> torch.Tensor:
    """A benchmark pattern by name, or an image file resized to ``size`` x ``size``; InputError otherwise."""
    if spec in BENCH_PATTERNS:
        try:
            return bench_pattern(spec, size)
        except ValueError as exc:  # its size check: the name is known
            raise InputError(f"--pattern-size: {exc}") from None
    if not spec.lower().endswith(IMAGE_SUFFIXES):
        raise InputError(f"--pattern: expected one of {', '.join(BENCH_PATTERNS)} or an image file, got {spec!r}")
    if not Path(spec).is_file():
        raise InputError(f"{spec}: no such file")
    return read_pattern(spec, size)


def pixel_gradient(svbrdf: torch.Tensor, pattern: torch.Tensor, pixel: tuple[int, int],
                   options: LTCOptions) -> torch.Tensor:
    """``d luminance(LTC image[0, :, i, j]) / d pattern``, ``[3, Hp, Wp]``."""
    p = pattern.clone().requires_grad_(True)
    image = ltcrender.render(svbrdf, p, options=options)
    i, j = pixel
    value = luminance(image[0, :, i, j, None, None])[0, 0]
    (grad,) = torch.autograd.grad(value, p)
    return grad


def map_gradient(svbrdf: torch.Tensor, pattern: torch.Tensor, pixel: tuple[int, int],
                 options: LTCOptions) -> torch.Tensor:
    """``d luminance(LTC image[0, :, i, j]) / d svbrdf[0, :, i, j]``, ``[10]`` (normal xyz, diffuse
    rgb, roughness, specular rgb): through the renderer's backward to the maps. A pixel depends on
    its own texel's maps only, so these ten numbers are the whole gradient."""
    maps = svbrdf.clone().requires_grad_(True)
    image = ltcrender.render(maps, pattern.detach(), options=options)
    i, j = pixel
    value = luminance(image[0, :, i, j, None, None])[0, 0]
    (grad,) = torch.autograd.grad(value, maps)
    return grad[0, :, i, j]


def support_box(g: np.ndarray, mass: float = 0.995, pad: float = 0.25, minimum: int = 16) -> tuple[int, int, int, int]:
    """Rows ``[r0, r1)`` and columns ``[c0, c1)`` holding ``mass`` of ``|g|`` (trimmed equally at both ends),
    padded by ``pad`` of their size, at least ``minimum`` texels wide; the whole array if ``g`` is 0."""
    a = np.abs(g)
    total = a.sum()
    if not total > 0:
        return 0, g.shape[0], 0, g.shape[1]
    box = []
    for axis in (1, 0):
        cum = np.cumsum(a.sum(axis)) / total
        lo = int(np.searchsorted(cum, (1 - mass) / 2))
        hi = int(np.searchsorted(cum, 1 - (1 - mass) / 2)) + 1
        n = g.shape[1 - axis]
        width = max(hi - lo, 1)
        extra = max(int(np.ceil(pad * width)), (minimum - width + 1) // 2, 0)
        lo, hi = max(0, lo - extra), min(n, hi + extra)
        box += [lo, hi]
    return box[0], box[1], box[2], box[3]


def make_figure(seed: int, pattern_spec: str, size: int, out: Path, pixel: tuple[int, int] | None = None,
                pattern_size: int = BENCH_PATTERN_SIZE, fetch: str | None = None, supersample: int | None = None,
                diffuse_gradient: bool = False) -> dict:
    """Render, compare and draw (see the module docstring) into the PNG ``out``, atomically; returns the
    relative RMSE, the exact renderer's supersampling and the display exposure. InputError for a bad
    argument."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if size < MIN_SIZE:
        raise InputError(f"--size: at least {MIN_SIZE}, got {size}")
    if supersample is not None and supersample < 1:
        raise InputError(f"--supersample: must be >= 1, got {supersample}")
    if seed < 0:
        raise InputError(f"--seed: must be >= 0, got {seed}")
    pixel = pixel if pixel is not None else (size // 2, size // 2)
    if not (0 <= pixel[0] < size and 0 <= pixel[1] < size):
        raise InputError(f"--pixel: ({pixel[0]}, {pixel[1]}) outside the {size} x {size} image")
    pattern = load_pattern(pattern_spec, pattern_size)
    fetch = fetch or LTCOptions.fetch
    options = LTCOptions(fetch=fetch, diffuse_gradient=diffuse_gradient)
    svbrdf = procedural.generate(seed, size)[None]
    ss = auto_supersample(svbrdf, pattern.shape) if supersample is None else supersample
    print(f"material {seed} at {size} x {size}, pattern {pattern_spec} {tuple(pattern.shape)}", flush=True)
    ltc_img = ltcrender.render(svbrdf, pattern, options=options)
    print(f"exact render (supersample {ss}) ...", flush=True)
    exact_img = ltcrender.render(svbrdf, pattern, method="exact", supersample=ss)
    grad = pixel_gradient(svbrdf, pattern, pixel, options)
    dmaps = map_gradient(svbrdf, pattern, pixel, options).numpy()

    a, e = ltc_img[0].double().numpy(), exact_img[0].double().numpy()
    mean = float(e.mean())
    rel_rmse = float(np.sqrt(np.mean((a - e) ** 2)) / mean) if mean > 0 else float("nan")
    lum_mean = float(luminance(exact_img[0]).mean())
    err = (luminance(ltc_img[0]) - luminance(exact_img[0])).abs().numpy() / max(lum_mean, 1e-12)
    g = grad.sum(0).numpy()  # the three channels' contributions to the luminance
    exposure = exposure_for(e)
    i, j = pixel

    fig, axes = plt.subplots(2, 3, figsize=(13.5, 9.0))
    ax = axes[0, 0]
    ax.imshow(linear_to_srgb(pattern.permute(1, 2, 0)).numpy(), interpolation="nearest")
    ax.set_title(f"pattern '{Path(pattern_spec).name}' {pattern.shape[1]} x {pattern.shape[2]}")
    for ax, img, title in ((axes[0, 1], a, f"LTC ({fetch} fetch)"), (axes[0, 2], e, f"exact (SS = {ss})")):
        ax.imshow(tone_map(img, exposure), interpolation="nearest")
        ax.plot([j], [i], marker="+", color="cyan", markersize=12, mew=1.5)
        ax.set_title(title)
    ax = axes[1, 0]
    im = ax.imshow(err, cmap="magma", vmin=0, vmax=max(float(np.percentile(err, 99.5)), 1e-6), interpolation="nearest")
    ax.set_title("relative error: |LTC - exact| (luminance)\n/ mean exact luminance", fontsize=10)
    fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04)
    ax = axes[1, 1]
    r0, r1, c0, c1 = support_box(g)
    lim = float(np.abs(g).max()) or 1.0
    signed = bool(g.min() < 0)
    im = ax.imshow(g[r0:r1, c0:c1], cmap="RdBu_r" if signed else "inferno", vmin=-lim if signed else 0.0,
                   vmax=lim, interpolation="nearest", extent=(c0 - 0.5, c1 - 0.5, r1 - 0.5, r0 - 0.5))
    zoomed = (r1 - r0, c1 - c0) != g.shape
    ax.set_title(f"d lum(pixel {i},{j}) / d pattern, R+G+B" + ("\n(zoom: the box on the pattern)" if zoomed else ""),
                 fontsize=10)
    ax.set_xlabel("pattern column")
    ax.set_ylabel("pattern row")
    fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04)
    if zoomed:
        from matplotlib.patches import Rectangle

        axes[0, 0].add_patch(Rectangle((c0 - 0.5, r0 - 0.5), c1 - c0, r1 - r0, fill=False, edgecolor="cyan", lw=1.5))
    for ax in axes.flat[:4]:
        ax.set_xticks([])
        ax.set_yticks([])
    ax = axes[1, 2]
    ax.axis("off")
    m = svbrdf[0]
    lines = [f"material seed {seed}, {size} x {size}",
             f"roughness {float(m[6].min()):.3f} .. {float(m[6].max()):.3f} (mean {float(m[6].mean()):.3f})",
             f"mean kd {float(m[3:6].mean()):.3f}, mean ks {float(m[7:10].mean()):.3f}",
             "",
             f"relative RMSE (RMSE / mean exact): {100 * rel_rmse:.2f} %",
             f"mean radiance: LTC {float(a.mean()):.4g}, exact {mean:.4g}",
             f"pixel ({i}, {j}): LTC {np.round(a[:, i, j], 4)}",
             f"                exact {np.round(e[:, i, j], 4)}",
             f"gradient: sum {float(g.sum()):.4g}, max {float(g.max()):.4g}",
             f"diffuse gradient {'kept' if diffuse_gradient else 'truncated (paper)'}",
             f"d lum / d maps at the pixel: normal {np.round(dmaps[0:3], 4)}",
             f"  diffuse {np.round(dmaps[3:6], 4)}, roughness {dmaps[6]:.4g}",
             f"  specular {np.round(dmaps[7:10], 4)}",
             "",
             f"display: exposure {exposure:.3g} (exact p99 -> 1), sRGB"]
    ax.text(0.0, 1.0, "\n".join(lines), va="top", ha="left", family="monospace", fontsize=9.5,
            transform=ax.transAxes)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(out) as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    plt.close(fig)
    print(f"relative RMSE {100 * rel_rmse:.2f} %; wrote {out}")
    return {"relative_rmse": rel_rmse, "supersample": ss, "exposure": exposure}
