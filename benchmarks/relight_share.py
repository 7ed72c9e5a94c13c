"""Which map's error do the novel point lights show? A model's re-render error under bench_model's
three novel point lights, with one predicted map at a time replaced by the truth, and with only one
map predicted (the other three true), on held-out v1 materials and the outside set (exact inputs,
cached as bench_model caches them). Writes the section <!-- relight-share:begin --> ...
<!-- relight-share:end --> of BENCHMARKS.md.

    python benchmarks/relight_share.py [--model PATH] [--count 32] [--cache /tmp/bench_cache]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch
from benchmarks_md import write_section

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench_model import exact_inputs, relight_rmse  # noqa: E402

from reconstruct import load_model, outside_set, procedural  # noqa: E402
from reconstruct.encoding import MAP_SLICES  # noqa: E402
from reconstruct.evaluation import predict_batched  # noqa: E402


def swapped(base: torch.Tensor, source: torch.Tensor, name: str) -> torch.Tensor:
    """``base`` with map ``name``'s channels taken from ``source``."""
    out = base.clone()
    out[:, MAP_SLICES[name]] = source[:, MAP_SLICES[name]]
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--model", default=None, help="model file (default: the shipped one)")
    p.add_argument("--count", type=int, default=32, help="held-out v1 seeds")
    p.add_argument("--cache", default="/tmp/bench_cache")
    args = p.parse_args()
    model = load_model(args.model)
    size = int(model.info.get("size", 128))
    seeds = procedural.test_seeds(args.count)
    names, outside = outside_set.outside_materials(size)
    sets = {f"held-out v1 ({args.count})": (seeds, procedural.generate_batch(seeds, size)),
            f"outside set ({len(names)})": (names, outside)}
    maps_order = list(MAP_SLICES)
    lines = [f"Command: `python benchmarks/relight_share.py{' --model ' + args.model if args.model else ''} "
             f"--count {args.count}`; model: {model.info}. Re-render RMSE under bench_model's three novel point "
             "lights (sRGB, clamped, over the set), exact-rendered inputs.", "",
             "| set | prediction | " + " | ".join(f"{m} true" for m in maps_order) + " | "
             + " | ".join(f"only {m} predicted" for m in maps_order) + " |",
             "|---|---|" + "---|" * (2 * len(maps_order))]
    for key, (material_names, maps) in sets.items():
        images, _ = exact_inputs(model, maps, material_names, Path(args.cache))
        pred = predict_batched(model, images)
        cells = [relight_rmse(pred, maps, model.setup)]
        cells += [relight_rmse(swapped(pred, maps, m), maps, model.setup) for m in maps_order]
        cells += [relight_rmse(swapped(maps, pred, m), maps, model.setup) for m in maps_order]
        lines.append(f"| {key} | " + " | ".join(f"{c:.4f}" for c in cells) + " |")
    text = "## Novel lights: which map's error they show (`benchmarks/relight_share.py`)\n\n" + "\n".join(lines)
    print(text)
    write_section(ROOT / "BENCHMARKS.md", "relight-share", text)


if __name__ == "__main__":
    main()
