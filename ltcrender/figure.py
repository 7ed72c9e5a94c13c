"""One picture of the LTC renderer against the exact one, for a material and a pattern.

``python -m ltcrender.figure --seed N --pattern {constant,smooth,step,noise,PATH.png} --size 128
--out fig.png [--pixel I,J]`` writes one PNG: the pattern | the LTC render | the exact render,
then the relative error | the gradient of one pixel's luminance with respect to the pattern
(``torch.autograd.grad`` through ``ltcrender.render``) | the numbers.

Renders are shown tone-mapped: one exposure for both (the exact render's 99th percentile maps
to 1), then sRGB. The error map is ``|LTC - exact|`` in luminance divided by the exact render's
mean luminance (the normalisation of the benchmark's relative RMSE, so dark pixels do not blow
up). The pattern is shown sRGB-encoded (its values are linear radiance).

This module also holds the benchmark patterns (:func:`bench_pattern`), so that the figure,
``benchmarks/bench_render.py`` and ``benchmarks/calibrate_ltc.py`` use one definition.

Example::

    python -m ltcrender.figure --seed 1000000003 --pattern noise --size 128 --out fig.png --pixel 64,40
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

from svbrdf_base.fileio import atomic_write

BENCH_PATTERNS = ("constant", "smooth", "step", "noise")
BENCH_PATTERN_SIZE = 256
NOISE_BLOCKS = 16  # blocks per side of the blocky RGB noise
NOISE_SEED = 0
LUMINANCE = (0.2126, 0.7152, 0.0722)  # linear Rec. 709


def bench_pattern(name: str, size: int = BENCH_PATTERN_SIZE) -> torch.Tensor:
    """``[3, size, size]`` float32 in [0, 1], row 0 the screen's +y edge, column 0 its -x edge.

    - ``constant``: 1 everywhere (a uniformly lit screen).
    - ``smooth``: one smooth period per channel, in [0.1, 0.9]:
      ``R = 0.5 + 0.4 sin(2 pi (x + 0.1))``, ``G = 0.5 + 0.4 sin(2 pi (y + 0.3))``,
      ``B = 0.5 + 0.4 cos(2 pi (x - y) / sqrt 2)``, with ``x`` the column and ``y`` the row
      (texel centres, in [0, 1]).
    - ``step``: a step edge, the left half (``x < 0.5``) dark (0), the right half lit (1), in
      all channels (as ``reconstruct.patterns.fixed_pattern("step")``).
    - ``noise``: blocky RGB noise, ``16 x 16`` blocks each with an independent uniform [0, 1]
      value per channel (``numpy.random.default_rng(0)``), nearest-neighbour upsampled.
    """
    size = int(size)
    if size < NOISE_BLOCKS or size % NOISE_BLOCKS:
        raise ValueError(f"pattern size: expected a positive multiple of {NOISE_BLOCKS}, got {size}")
    c = (torch.arange(size, dtype=torch.float64) + 0.5) / size
    y, x = torch.meshgrid(c, c, indexing="ij")
    if name == "constant":
        p = torch.ones(3, size, size, dtype=torch.float64)
    elif name == "smooth":
        two_pi = 2 * np.pi
        p = torch.stack([0.5 + 0.4 * torch.sin(two_pi * (x + 0.1)),
                         0.5 + 0.4 * torch.sin(two_pi * (y + 0.3)),
                         0.5 + 0.4 * torch.cos(two_pi * (x - y) / np.sqrt(2.0))])
    elif name == "step":
        p = (x >= 0.5).to(torch.float64)[None].expand(3, size, size)
    elif name == "noise":
        blocks = np.random.default_rng(NOISE_SEED).random((3, NOISE_BLOCKS, NOISE_BLOCKS))
        rep = size // NOISE_BLOCKS
        p = torch.from_numpy(np.repeat(np.repeat(blocks, rep, axis=1), rep, axis=2))
    else:
        raise ValueError(f"pattern: expected one of {', '.join(BENCH_PATTERNS)} or an image path, got {name!r}")
    return p.to(torch.float32).contiguous()


def luminance(image: torch.Tensor) -> torch.Tensor:
    """``[..., 3, H, W]`` -> ``[..., H, W]``."""
    w = torch.tensor(LUMINANCE, dtype=image.dtype).reshape(3, 1, 1)
    return (image * w).sum(-3)


def srgb_encode(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def tone_map(image: np.ndarray, exposure: float) -> np.ndarray:
    """``[3, H, W]`` linear -> ``[H, W, 3]`` display sRGB in [0, 1]."""
    return srgb_encode(image.transpose(1, 2, 0) * exposure)


def exposure_for(image: np.ndarray, percentile: float = 99.0) -> float:
    """The factor that maps the ``percentile`` of ``image`` to 1 (1 for a black image)."""
    top = float(np.percentile(image, percentile))
    return 1.0 / top if top > 0 else 1.0


def load_pattern(spec: str, size: int) -> torch.Tensor:
    if spec in BENCH_PATTERNS:
        return bench_pattern(spec, size)
    if not spec.lower().endswith((".png", ".jpg", ".jpeg", ".exr", ".tif", ".tiff")):
        raise ValueError(f"--pattern: expected one of {', '.join(BENCH_PATTERNS)} or an image file, got {spec!r}")
    if not Path(spec).is_file():
        raise ValueError(f"{spec}: no such file")
    from reconstruct.patterns import read_pattern

    return read_pattern(spec, size)


def pixel_gradient(svbrdf: torch.Tensor, pattern: torch.Tensor, pixel: tuple[int, int], options) -> torch.Tensor:
    """``d luminance(LTC image[0, :, i, j]) / d pattern``, ``[3, Hp, Wp]``."""
    from . import render

    p = pattern.clone().requires_grad_(True)
    image = render(svbrdf, p, options=options)
    i, j = pixel
    value = luminance(image[0, :, i, j, None, None])[0, 0]
    (grad,) = torch.autograd.grad(value, p)
    return grad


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


def _save_atomically(fig, out: Path) -> None:
    with atomic_write(out) as tmp:
        fig.savefig(tmp, dpi=100, format="png")


def make_figure(seed: int, pattern_spec: str, size: int, out: Path, pixel: tuple[int, int] | None = None,
                pattern_size: int = BENCH_PATTERN_SIZE, fetch: str | None = None, supersample: int | None = None,
                diffuse_gradient: bool = False) -> dict:
    """Render, compare and draw (see the module docstring); returns the numbers it printed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from reconstruct.procedural import generate

    from . import ltc, render
    from .exact import auto_supersample

    if size < 8:
        raise ValueError(f"--size: at least 8, got {size}")
    if supersample is not None and supersample < 1:
        raise ValueError(f"--supersample: must be >= 1, got {supersample}")
    if seed < 0:
        raise ValueError(f"--seed: must be >= 0, got {seed}")
    pixel = pixel if pixel is not None else (size // 2, size // 2)
    if not (0 <= pixel[0] < size and 0 <= pixel[1] < size):
        raise ValueError(f"--pixel: ({pixel[0]}, {pixel[1]}) outside the {size} x {size} image")
    pattern = load_pattern(pattern_spec, pattern_size)
    fetch = fetch or ltc.LTCOptions.fetch
    options = ltc.LTCOptions(fetch=fetch, diffuse_gradient=diffuse_gradient)
    svbrdf = generate(seed, size)[None]
    ss = auto_supersample(svbrdf, pattern.shape) if supersample is None else supersample
    print(f"material {seed} at {size} x {size}, pattern {pattern_spec} {tuple(pattern.shape)}", flush=True)
    ltc_img = render(svbrdf, pattern, options=options)
    print(f"exact render (supersample {ss}) ...", flush=True)
    exact_img = render(svbrdf, pattern, method="exact", supersample=ss)
    grad = pixel_gradient(svbrdf, pattern, pixel, options)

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
    ax.imshow(srgb_encode(pattern.numpy().transpose(1, 2, 0)), interpolation="nearest")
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
             "",
             f"display: exposure {exposure:.3g} (exact p99 -> 1), sRGB"]
    ax.text(0.0, 1.0, "\n".join(lines), va="top", ha="left", family="monospace", fontsize=9.5,
            transform=ax.transAxes)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    _save_atomically(fig, out)
    plt.close(fig)
    print(f"relative RMSE {100 * rel_rmse:.2f} %; wrote {out}")
    return {"relative_rmse": rel_rmse, "supersample": ss, "exposure": exposure}


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit status 2
        self.exit(2, f"{self.prog}: error: {message}\n")


def _pixel(text: str) -> tuple[int, int]:
    try:
        i, j = (int(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected I,J (two integers), got {text!r}") from None
    return i, j


def main(argv: list[str] | None = None) -> int:
    parser = _Parser(prog="python -m ltcrender.figure",
                     description="LTC render | exact render | relative error | one pixel's gradient over "
                                 "the pattern, as one PNG.",
                     epilog="example: python -m ltcrender.figure --seed 1000000003 --pattern noise "
                            "--size 128 --out fig.png --pixel 64,40",
                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seed", type=int, required=True, help="procedural material seed (>= 0)")
    parser.add_argument("--pattern", required=True,
                        help=f"one of {', '.join(BENCH_PATTERNS)} (ltcrender.figure.bench_pattern) or an image file")
    parser.add_argument("--size", type=int, default=128, help="map size in pixels (default 128)")
    parser.add_argument("--out", required=True, help="the PNG to write (atomically)")
    parser.add_argument("--pixel", type=_pixel, default=None, help="I,J: row, column of the pixel whose "
                        "gradient is drawn (default the centre)")
    parser.add_argument("--pattern-size", type=int, default=BENCH_PATTERN_SIZE, help="pattern size (default 256)")
    from .ltc import FETCHES, LTCOptions

    parser.add_argument("--fetch", choices=tuple(FETCHES), default=LTCOptions.fetch,
                        help=f"LTC fetch (default {LTCOptions.fetch})")
    parser.add_argument("--supersample", type=int, default=None, help="exact renderer's supersampling "
                        "(default automatic)")
    parser.add_argument("--diffuse-gradient", action="store_true", help="keep the diffuse term's gradient "
                        "(the paper truncates it)")
    args = parser.parse_args(argv)
    from svbrdf_base.errors import DeviceError

    try:
        make_figure(args.seed, args.pattern, args.size, Path(args.out), args.pixel, args.pattern_size,
                    args.fetch, args.supersample, args.diffuse_gradient)
    except (ValueError, OSError, DeviceError) as exc:
        msg = " ".join(str(exc).split())
        print(f"{parser.prog}: error: {msg}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
