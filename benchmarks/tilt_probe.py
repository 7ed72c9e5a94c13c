"""How much of each normal tilt can a small model read from a pixel's neighbourhood, per screen?
(issue 15 item 4, beside ``benchmarks/tilt_bounds.py``)

The per-pixel Cramer-Rao bound leaves both tilts near the prior once diffuse is unknown, so what
a network gets of a tilt comes from context. This measures that directly, cheaply: a probe trained
from scratch on online (LTC) renders of ``--train`` training materials at 128 x 128 maps a pixel's
K x K neighbourhood (the image over its mean, raw and over the neighbourhood's per-channel mean) and
its position to the unit normal's x and y components; scored on the first ``--count`` held-out v1
seeds as the share of each component's mean square it explains (``metrics.normal_tilt_rmse``'s
figure). Two probes: ridge regression, and a two-layer MLP (:data:`MLP_WIDTH`, Adam, :data:`MLP_STEPS`
steps). Screens: the shipped pattern, it with red a y ramp (``patterns.with_y_ramp``) and the RGB ramp.
Writes the ``<!-- tilt-probe -->`` section of BENCHMARKS.md.

    python benchmarks/tilt_probe.py [--train 160] [--count 96]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import torch
import torch.nn.functional as F
from benchmarks_md import write_section
from tilt_bounds import tilt_screens

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from reconstruct import load_model, procedural  # noqa: E402
from reconstruct.evaluation import render_images  # noqa: E402

NEIGHBOURHOOD = 7  # K: the probe's window, pixels
PIXELS_PER_MATERIAL = 1500  # pixels drawn from each material, for fitting and for scoring
RIDGE = 0.1  # the ridge penalty per sample, on standardised features
MLP_WIDTH = 128
MLP_STEPS = 4000
MLP_BATCH = 2048
MLP_LR = 1e-3
RENDER_CHUNK = 16


def features(images: torch.Tensor) -> torch.Tensor:
    """``[B, F, H*W]`` per pixel: its K x K window of the image over the image's mean (exposure-free),
    the same over the window's per-channel mean (albedo-free), its position and a constant."""
    b, _, h, w = images.shape
    x = images / images.mean(dim=(1, 2, 3), keepdim=True)
    k = NEIGHBOURHOOD
    window = F.unfold(F.pad(x, (k // 2,) * 4, mode="replicate"), k).view(b, 3, k * k, h * w)
    ratio = window / window.mean(2, keepdim=True).clamp_min(1e-4)
    ys, xs = torch.meshgrid(torch.linspace(-1, 1, h), torch.linspace(-1, 1, w), indexing="ij")
    position = torch.stack([xs, ys, xs * ys, xs * xs, ys * ys]).view(1, 5, h * w).expand(b, 5, h * w)
    return torch.cat([window.flatten(1, 2), ratio.flatten(1, 2), position, torch.ones(b, 1, h * w)], 1)


def drawn_pixels(maps: torch.Tensor, images: torch.Tensor,
                 generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """:data:`PIXELS_PER_MATERIAL` random pixels of each material: features ``[N, F]`` and the normal's
    x, y ``[N, 2]``."""
    f, target = features(images), maps[:, 0:2].flatten(2)
    idx = torch.randint(f.shape[-1], (maps.shape[0], PIXELS_PER_MATERIAL), generator=generator)
    fs = torch.gather(f, 2, idx[:, None].expand(-1, f.shape[1], -1)).permute(0, 2, 1).reshape(-1, f.shape[1])
    ts = torch.gather(target, 2, idx[:, None].expand(-1, 2, -1)).permute(0, 2, 1).reshape(-1, 2)
    return fs.double(), ts.double()


def explained(pred: torch.Tensor, target: torch.Tensor) -> list[float]:
    """Per component (x, y): ``1 - mean((pred - target)^2) / mean(target^2)``."""
    return [float(1 - (pred[:, k] - target[:, k]).pow(2).mean() / target[:, k].pow(2).mean()) for k in range(2)]


def probe_scores(train: tuple, test: tuple) -> dict[str, list[float]]:
    """The two probes fitted on ``train`` (features, targets) and scored on ``test``."""
    (fx, tx), (fe, te) = train, test
    mu, sd = fx.mean(0), fx.std(0).clamp_min(1e-6)
    fx, fe = (fx - mu) / sd, (fe - mu) / sd
    fx[:, -1], fe[:, -1] = 1.0, 1.0
    weights = torch.linalg.solve(fx.T @ fx + RIDGE * len(fx) * torch.eye(fx.shape[1], dtype=fx.dtype), fx.T @ tx)
    scores = {"ridge": explained(fe @ weights, te)}
    torch.manual_seed(0)
    mlp = torch.nn.Sequential(torch.nn.Linear(fx.shape[1], MLP_WIDTH), torch.nn.GELU(),
                              torch.nn.Linear(MLP_WIDTH, MLP_WIDTH), torch.nn.GELU(), torch.nn.Linear(MLP_WIDTH, 2))
    opt = torch.optim.Adam(mlp.parameters(), MLP_LR)
    fxf, txf = fx.float(), tx.float()
    batches = torch.Generator().manual_seed(1)
    for _ in range(MLP_STEPS):
        i = torch.randint(len(fxf), (MLP_BATCH,), generator=batches)
        loss = (mlp(fxf[i]) - txf[i]).pow(2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        scores["MLP"] = explained(mlp(fe.float()).double(), te)
    return scores


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--train", type=int, default=160, help="training materials the probes are fitted on")
    p.add_argument("--count", type=int, default=96, help="held-out v1 seeds they are scored on")
    args = p.parse_args()
    start = time.perf_counter()
    model = load_model(None)
    shipped = model.pattern.float()
    screens = tilt_screens(shipped, constant=False)
    train_maps = procedural.generate_batch([procedural.train_seed(i) for i in range(args.train)], 128)
    test_maps = procedural.generate_batch(procedural.test_seeds(args.count), 128)

    def rendered(maps: torch.Tensor, pattern: torch.Tensor) -> torch.Tensor:
        return torch.cat([render_images(maps[i:i + RENDER_CHUNK], pattern, model.setup, "ltc", kind="learned")
                          for i in range(0, len(maps), RENDER_CHUNK)])

    lines = [f"Command: `python benchmarks/tilt_probe.py --train {args.train} --count {args.count}`; probes fitted "
             f"on {PIXELS_PER_MATERIAL} pixels of each of {args.train} training materials and scored on as many of "
             f"each of {args.count} held-out v1 materials, online (LTC) renders at 128 x 128, a "
             f"{NEIGHBOURHOOD} x {NEIGHBOURHOOD} window. Share of each tilt explained (the flat normal: 0 %).", "",
             "| screen | ridge, x-tilt | ridge, y-tilt | MLP, x-tilt | MLP, y-tilt |", "|---|---|---|---|---|"]
    for name, pattern in screens.items():
        g = torch.Generator().manual_seed(0)
        train = drawn_pixels(train_maps, rendered(train_maps, pattern), g)
        test = drawn_pixels(test_maps, rendered(test_maps, pattern), g)
        s = probe_scores(train, test)
        lines.append(f"| {name} | {100 * s['ridge'][0]:.1f} % | {100 * s['ridge'][1]:.1f} % | "
                     f"{100 * s['MLP'][0]:.1f} % | {100 * s['MLP'][1]:.1f} % |")
        print(lines[-1], flush=True)
    lines += ["", f"Took {time.perf_counter() - start:.0f} s."]
    text = ("## The normal's two tilts: what a small probe reads from a pixel's neighbourhood "
            "(`benchmarks/tilt_probe.py`)\n\n" + "\n".join(lines))
    print(text)
    write_section(ROOT / "BENCHMARKS.md", "tilt-probe", text)


if __name__ == "__main__":
    main()
