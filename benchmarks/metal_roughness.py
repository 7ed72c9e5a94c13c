"""Where the metal/dielectric error lies, by the metal's roughness: a model on held-out v1 materials
(exact inputs, cached as bench_model caches them), its metal pixels binned by their true roughness.
Per bin: the share of the pixels, the share of the set's squared map error (all four maps, encoded),
the diffuse and specular RMSE, and the share of pixels the model takes for a metal (its specular
above its diffuse, channel means); then the materials holding the most of the error, each also
from its online (LTC) render: where the two renders differ by a few per cent, the decision can
flip with the renderer. Writes the
section <!-- metal-roughness:begin --> ... <!-- metal-roughness:end --> of BENCHMARKS.md.

    python benchmarks/metal_roughness.py [--model PATH] [--count 48] [--cache /tmp/bench_cache]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch
from benchmarks_md import write_section

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench_model import exact_inputs  # noqa: E402

from ltcrender import render  # noqa: E402
from reconstruct import load_model, procedural  # noqa: E402
from reconstruct.encoding import MAP_SLICES, encode_svbrdf  # noqa: E402
from reconstruct.evaluation import predict_batched  # noqa: E402
from reconstruct.metal_ambiguity import metal_mask  # noqa: E402
from reconstruct.metrics import map_rmse  # noqa: E402

# Roughness bins; 0.7 and 0.85 are where benchmarks/metal_ambiguity.py's best dielectric comes
# within about 2.5 % and 0.5 % of a uniform metal's exact render under the shipped pattern.
BINS = ((0.0, 0.3), (0.3, 0.5), (0.5, 0.7), (0.7, 0.85), (0.85, 1.0))
TOP_MATERIALS = 5


def squared_errors(pred: torch.Tensor, maps: torch.Tensor) -> torch.Tensor:
    """``[B, 4, H, W]``: each map's squared encoded error, its channels' mean."""
    sq = (encode_svbrdf(pred.float()) - encode_svbrdf(maps.float())).pow(2)
    return torch.cat([sq[:, sl].mean(dim=1, keepdim=True) for sl in MAP_SLICES.values()], dim=1)


def taken_for_metal(pred: torch.Tensor) -> torch.Tensor:
    """``[B, 1, H, W]`` bool: the prediction's specular above its diffuse (channel means)."""
    return pred[:, 7:10].mean(dim=1, keepdim=True) > pred[:, 3:6].mean(dim=1, keepdim=True)


def roughness_bins(pred: torch.Tensor, maps: torch.Tensor) -> list[dict[str, float]]:
    """Per :data:`BINS` bin with metal pixels: ``share``, ``error_share``, ``diffuse``, ``specular``
    (RMSE over the bin's pixels) and ``taken`` (share taken for a metal)."""
    err = squared_errors(pred, maps)
    total = float(err.sum())
    names = list(MAP_SLICES)
    metal, rough, taken = metal_mask(maps), maps[:, 6:7], taken_for_metal(pred)
    rows = []
    for lo, hi in BINS:
        mask = metal & (rough >= lo) & ((rough < hi) if hi < 1.0 else (rough <= hi))
        if not mask.any():
            continue
        e = err.permute(1, 0, 2, 3)[:, mask.squeeze(1)]  # [4, pixels]
        rows.append({"bin": (lo, hi), "share": float(mask.float().mean()), "error_share": float(e.sum()) / total,
                     "diffuse": float(e[names.index("diffuse")].mean().sqrt()),
                     "specular": float(e[names.index("specular")].mean().sqrt()),
                     "taken": float(taken[mask].float().mean())})
    return rows


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--model", default=None, help="model file (default: the shipped one)")
    p.add_argument("--count", type=int, default=48, help="held-out v1 seeds")
    p.add_argument("--cache", default="/tmp/bench_cache")
    args = p.parse_args()
    model = load_model(args.model)
    size = int(model.info.get("size", 128))
    seeds = procedural.test_seeds(args.count)
    maps = procedural.generate_batch(seeds, size)
    images, _ = exact_inputs(model, maps, seeds, Path(args.cache))
    pred = predict_batched(model, images)
    lines = [f"Command: `python benchmarks/metal_roughness.py{' --model ' + args.model if args.model else ''} "
             f"--count {args.count}`; model: {model.info}; {args.count} held-out v1 materials, exact inputs. "
             "Metal pixels (`metal_ambiguity.metal_mask`) by their true roughness.", "",
             "| roughness | share of pixels | share of squared error | diffuse | specular | taken for a metal |",
             "|---|---|---|---|---|---|"]
    for row in roughness_bins(pred, maps):
        lo, hi = row["bin"]
        lines.append(f"| {lo:.2f} to {hi:.2f} | {100 * row['share']:.1f} % | {100 * row['error_share']:.0f} % | "
                     f"{row['diffuse']:.3f} | {row['specular']:.3f} | {100 * row['taken']:.0f} % |")
    err = squared_errors(pred, maps)
    per_material = err.flatten(1).sum(dim=1) / err.sum()
    metal = metal_mask(maps)
    lines += ["", f"The {TOP_MATERIALS} materials holding the most of the set's squared error, from the exact "
              "render and from the online (LTC) one (relative RMSE between the two renders):", "",
              "| material | share of squared error | metal pixels | their mean roughness | taken for a metal, exact "
              "/ LTC input | average map RMSE, exact / LTC input | LTC against exact render |",
              "|---|---|---|---|---|---|---|"]
    for k in torch.argsort(per_material, descending=True)[:TOP_MATERIALS].tolist():
        m = metal[k:k + 1]
        ltc = render(maps[k:k + 1], model.pattern, model.setup)
        pred_ltc = predict_batched(model, ltc)
        rough = f"{float(maps[k:k + 1, 6:7][m].mean()):.2f}" if m.any() else "-"
        both = (pred[k:k + 1], pred_ltc)
        taken = (" / ".join(f"{100 * float(taken_for_metal(q)[m].float().mean()):.0f} %" for q in both)
                 if m.any() else "-")
        scores = " / ".join(f"{map_rmse(q, maps[k:k + 1])['average']:.4f}" for q in both)
        gap = float((ltc - images[k:k + 1]).pow(2).mean().sqrt() / images[k:k + 1].mean())
        lines.append(f"| {seeds[k]} | {100 * float(per_material[k]):.1f} % | {100 * float(m.float().mean()):.0f} % | "
                     f"{rough} | {taken} | {scores} | {100 * gap:.1f} % |")
    text = "## Metal errors by roughness (`benchmarks/metal_roughness.py`)\n\n" + "\n".join(lines)
    print(text)
    write_section(ROOT / "BENCHMARKS.md", "metal-roughness", text)


if __name__ == "__main__":
    main()
