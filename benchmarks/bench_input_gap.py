#!/usr/bin/env python
"""Why exact-rendered inputs score worse than the online renderer's: the model's maps from each,
and from inputs that differ from the online render in one way only.

On the held-out materials (``--count``, exact inputs from ``bench_model``'s cache) for each
``--models`` file: average map RMSE and its maps from

- the online (LTC) render and the exact render;
- the LTC render times a random smooth gain field ``exp(a f)`` (``f`` a unit-variance bicubic
  field on a ``cells x cells`` grid, one per material, shared by the channels): is the network
  merely sensitive to smooth intensity changes of the size of the LTC error?
- the LTC render times the exact-over-LTC ratio low-passed (box of ``LOWPASS`` pixels), and the
  exact render divided by it: how much of the gap is the ratio's smooth, material-dependent part;
- the exact render with its per-channel mean gain to the LTC render removed (exposure);
- with ``--gap FILE``, the LTC render corrected by that render gap model (``svbrdf-fit-gap``,
  :mod:`reconstruct.render_gap`, fitted on training materials): does it make the inputs the network
  sees in training behave like exact ones at test?

Beside each input's map RMSE, its relative RMSE against the exact render (median over materials).

Also the relative RMSE of the exact render against the LTC one (median over materials). Writes the
``<!-- input-gap -->`` section of BENCHMARKS.md.

    python benchmarks/bench_input_gap.py [--models reconstruct/data/model.pt ...] [--count 24]
                                         [--cache /tmp/bench_cache] [--gap runs/render_gap_v2.pt]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch
import torch.nn.functional as F
from bench_model import exact_inputs
from benchmarks_md import write_section

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from ltcrender import render  # noqa: E402
from reconstruct import load_model, procedural  # noqa: E402
from reconstruct.evaluation import predict_batched  # noqa: E402
from reconstruct.identifiability import relative_image_error  # noqa: E402
from reconstruct.metrics import map_rmse  # noqa: E402
from reconstruct.render_gap import load_render_gap  # noqa: E402

MAPS = ("normal", "diffuse", "roughness", "specular", "average")
LOWPASS = 17  # pixels of the box the exact/LTC ratio is averaged over (of 128)
FIELDS = ((0.015, 4), (0.03, 4), (0.03, 8))  # (amplitude a, grid cells) of the random gain fields


def smooth_field(shape: torch.Size, cells: int, seed: int) -> torch.Tensor:
    """``[B, 1, H, W]`` unit-variance (per material) bicubic random field on a ``cells`` grid."""
    b, _, h, w = shape
    z = torch.randn(b, 1, cells + 1, cells + 1, generator=torch.Generator().manual_seed(seed))
    f = F.interpolate(z, size=(h, w), mode="bicubic", align_corners=True)
    return (f - f.mean(dim=(2, 3), keepdim=True)) / f.std(dim=(2, 3), keepdim=True)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--models", nargs="+", default=[str(ROOT / "reconstruct" / "data" / "model.pt")])
    p.add_argument("--count", type=int, default=24)
    p.add_argument("--cache", default="/tmp/bench_cache")
    p.add_argument("--gap", default=None, help="a render gap model (svbrdf-fit-gap) whose corrected LTC renders "
                   "are scored too")
    args = p.parse_args()
    gap_model = load_render_gap(args.gap) if args.gap else None
    seeds = procedural.test_seeds(args.count)
    lines = [f"Command: `python benchmarks/bench_input_gap.py --models {' '.join(args.models)} --count {args.count}`; "
             f"{args.count} held-out materials at the models' size, exact inputs from bench_model's cache. Average "
             "map RMSE and its maps from each input.", ""]
    for path in args.models:
        model = load_model(path)
        size = int(model.info.get("size", 128))
        truth = procedural.generate_batch(seeds, size)
        exact = exact_inputs(model, truth, seeds, Path(args.cache))[0]
        with torch.no_grad():
            ltc = render(truth, model.pattern, model.setup)
        ratio = exact / ltc.clamp_min(1e-6)
        smooth = F.avg_pool2d(ratio, LOWPASS, 1, LOWPASS // 2, count_include_pad=False)
        gain = exact.mean(dim=(2, 3), keepdim=True) / ltc.mean(dim=(2, 3), keepdim=True)
        inputs = {"online (LTC) render": ltc, "exact render": exact}
        for amplitude, cells in FIELDS:
            inputs[f"LTC x exp({amplitude:g} f), a random field on {cells} x {cells} cells"] = \
                ltc * torch.exp(amplitude * smooth_field(ltc.shape, cells, 1))
        inputs[f"LTC x the exact/LTC ratio low-passed ({LOWPASS} px)"] = ltc * smooth
        inputs["exact / that low-passed ratio"] = exact / smooth
        inputs["exact / its mean gain to LTC per channel"] = exact / gain
        if gap_model is not None:
            inputs[f"LTC corrected by the render gap model `{args.gap}`"] = gap_model.apply_to(truth, model.pattern,
                                                                                                 model.setup)
        gap = float(relative_image_error(exact, ltc).median())
        lines += [f"Model `{path}` (step {model.info.get('steps')}); the exact render is {100 * gap:.1f} % off "
                  "the LTC one (relative RMSE, median over materials).", "",
                  "| input | " + " | ".join(MAPS) + " | off the exact render |", "|---|" + "---|" * (len(MAPS) + 1)]
        for label, image in inputs.items():
            with torch.no_grad():
                m = map_rmse(predict_batched(model, image), truth)
            off = float(relative_image_error(image, exact).median())
            lines.append(f"| {label} | " + " | ".join(f"{m[k]:.4f}" for k in MAPS) + f" | {100 * off:.2f} % |")
            print(lines[-1], flush=True)
        lines.append("")
    text = "## What makes exact inputs harder (`benchmarks/bench_input_gap.py`)\n\n" + "\n".join(lines).rstrip()
    print(text)
    write_section(ROOT / "BENCHMARKS.md", "input-gap", text)


if __name__ == "__main__":
    main()
