"""The quick-run recipes of issue 15's levers side by side, and the checkerboard at initialisation.

Scores every trained run under ``--runs`` (``runs/recipe_quick/<name>``, trained from
``configs/experiments/recipe_<name>.toml``, one lever each on ``recipe_baseline.toml``) on
``--count`` held-out procedural materials with exact-rendered inputs under each run's own pattern
(as ``ablation.py`` scores): the average map RMSE and its maps', the per-material difference to
the baseline run (mean and standard error, paired on the same materials), the re-render error
under the capture pattern (relative RMSE of the online render of the prediction against the exact
input) and the checkerboard: ``metrics.stride_energy`` of the encoded predicted maps, the share of
their non-constant power at the frequencies of a period-2 pattern (the last PixelShuffle's stride)
and of a period-4 one (the one before it), beside the true maps' share.

The checkerboard at initialisation: the same figures for freshly built networks of the baseline
recipe's shape with the default and the ICNR upsampler initialisation, ``--init-seeds`` each.
Writes the ``<!-- levers -->`` section of BENCHMARKS.md.

    python benchmarks/bench_levers.py [--runs runs/recipe_quick] [--count 48]
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import torch
from bench_model import exact_inputs
from benchmarks_md import write_section

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from ltcrender import render  # noqa: E402
from reconstruct import load_model, procedural  # noqa: E402
from reconstruct.encoding import encode_svbrdf  # noqa: E402
from reconstruct.evaluation import predict_batched  # noqa: E402
from reconstruct.metrics import map_rmse, stride_energy  # noqa: E402
from reconstruct.model import ReconstructionModel  # noqa: E402
from reconstruct.network import SVBRDFNet  # noqa: E402
from reconstruct.training import load_config  # noqa: E402

MAPS = ("normal", "diffuse", "roughness", "specular")


STRIDES = (2, 4)  # the last two upsamplers' periods; at 32 x 32 a period of 16 is half of all content


def checkerboard(pred: torch.Tensor) -> tuple[float, float]:
    """Mean over materials and channels of ``stride_energy`` of the encoded maps at ``STRIDES``."""
    encoded = encode_svbrdf(pred)
    return tuple(float(stride_energy(encoded, s).mean()) for s in STRIDES)


def per_material(pred: torch.Tensor, maps: torch.Tensor) -> torch.Tensor:
    return torch.tensor([map_rmse(pred[i:i + 1], maps[i:i + 1])["average"] for i in range(len(maps))],
                        dtype=torch.float64)


def score(model: ReconstructionModel, maps: torch.Tensor, seeds: list[int], cache: Path) -> dict:
    exact, _ = exact_inputs(model, maps, seeds, cache)
    pred = predict_batched(model, exact)
    rerender = render(pred, model.pattern, model.setup)
    return {**map_rmse(pred, maps), "per_material": per_material(pred, maps),
            "rerender": float((rerender - exact).norm() / exact.norm()),
            "checker": checkerboard(pred), "steps": int(model.info.get("steps", 0))}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=Path, default=ROOT / "runs" / "recipe_quick")
    p.add_argument("--count", type=int, default=48, help="held-out materials")
    p.add_argument("--init-seeds", type=int, default=3, help="fresh networks per initialisation")
    p.add_argument("--cache", type=Path, default=Path("/tmp/bench_cache"))
    args = p.parse_args()
    base_config = load_config(ROOT / "configs" / "experiments" / "recipe_baseline.toml")
    seeds = procedural.test_seeds(args.count)
    maps = procedural.generate_batch(seeds, base_config.size)
    truth_checker = checkerboard(maps)

    runs = sorted((d for d in args.runs.iterdir() if (d / "model.pt").is_file()),
                  key=lambda d: (d.name != "baseline", d.name))
    rows = []
    for run in runs:
        r = score(load_model(run / "model.pt"), maps, seeds, args.cache)
        rows.append((run.name, r))
        print(f"{run.name}: average {r['average']:.4f} after {r['steps']} steps", flush=True)

    # Fresh networks under the baseline run's pattern (or a grey screen without one).
    reference = load_model(runs[0] / "model.pt") if runs else None
    init_rows = []
    for init in ("default", "icnr"):
        values = []
        for seed in range(args.init_seeds):
            torch.manual_seed(seed)
            net = SVBRDFNet(**{**base_config.network, "upsample_init": init})
            pattern = reference.pattern if reference else torch.full((3, 64, 64), 0.5)
            model = ReconstructionModel(net, pattern, base_config.capture_setup(), {"pattern_kind": "learned"})
            exact, _ = exact_inputs(model, maps, seeds, args.cache)
            values.append(checkerboard(predict_batched(model, exact)))
        init_rows.append((init, [sum(v[k] for v in values) / len(values) for k in range(2)]))
        print(f"init {init}: stride-2 share {init_rows[-1][1][0]:.4f}", flush=True)

    s = STRIDES[1]
    lines = ["## Levers of issue 15 at quick-run scale (`benchmarks/bench_levers.py`)", "",
             f"Command: `python benchmarks/bench_levers.py --count {args.count}` after training each "
             f"`configs/experiments/recipe_<name>.toml` (`svbrdf-train --config ...`, one at a time, one core): "
             f"{base_config.size} x {base_config.size}, batch {base_config.batch}, seed {base_config.seed}, "
             f"{base_config.steps} steps. Scored on {args.count} held-out procedural materials with exact-rendered "
             "inputs under each run's own learned pattern. One seed each: differences within the ablation's "
             "run-to-run spread (0.0014 between seeds of the learned pattern at 5000 steps, README) say nothing. "
             "Average: the mean of the four maps' RMSE over the set; vs baseline: the mean and standard error of "
             "the per-material difference of that average to the baseline run's (negative is better); re-render "
             "error: relative RMSE of the prediction rendered online under the run's pattern against the exact "
             "input (it includes the online renderer's own error of a few per cent).",
             "",
             f"| recipe | steps | normal | diffuse | roughness | specular | average | vs baseline (paired, +- s.e.) "
             f"| re-render error | stride-2 share | stride-{s} share |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    base = rows[0][1]["per_material"] if rows and rows[0][0] == "baseline" else None
    for name, r in rows:
        if base is not None and name != "baseline":
            d = r["per_material"] - base
            paired = f"{d.mean():+.4f} +- {d.std(unbiased=True) / math.sqrt(len(d)):.4f}"
        else:
            paired = "-"
        lines.append(f"| {name} | {r['steps']} | " + " | ".join(f"{r[m]:.4f}" for m in MAPS)
                     + f" | {r['average']:.4f} | {paired} | {100 * r['rerender']:.1f} % | {r['checker'][0]:.4f} | "
                     f"{r['checker'][1]:.4f} |")
    lines += ["", f"Checkerboard, as the share of the encoded maps' non-constant power at the frequencies of a "
              f"period-2 and a period-{s} pattern (white noise: {3 / (base_config.size ** 2 - 1):.4f} and "
              f"{(s * s - 1) / (base_config.size ** 2 - 1):.4f}); the true maps: {truth_checker[0]:.4f} and "
              f"{truth_checker[1]:.4f}. At initialisation (mean of {args.init_seeds} fresh networks of the "
              "baseline's shape, same inputs):", "",
              f"| upsampler initialisation | stride-2 share | stride-{s} share |", "|---|---|---|"]
    for init, (c2, cs) in init_rows:
        lines.append(f"| {init} | {c2:.4f} | {cs:.4f} |")
    text = "\n".join(lines)
    print(text)
    write_section(ROOT / "BENCHMARKS.md", "levers", text)


if __name__ == "__main__":
    main()
