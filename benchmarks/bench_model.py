"""Figures of a trained model on the held-out procedural set (the training issue's metrics).

Inputs are rendered by the *exact* renderer (not the online one the model was trained with) under
the model's own pattern and setup, at the model's resolution; per-map RMSE on encoded maps
(normal n*0.5+0.5, albedos sRGB, roughness linear) and their average; re-render RMSE under three
novel point lights (sRGB-encoded, clamped). Writes the section <!-- model:begin --> ... <!-- model:end -->
of BENCHMARKS.md.

    python benchmarks/bench_model.py [--model PATH] [--count 24] [--cache /tmp/bench_cache]
"""

from __future__ import annotations

import argparse
import hashlib
import sys
import time
from pathlib import Path

import torch
from benchmarks_md import write_section

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from ltcrender.exact import render_point_light  # noqa: E402
from reconstruct import load_model, procedural  # noqa: E402
from reconstruct.evaluation import predict_batched, render_images  # noqa: E402
from reconstruct.metrics import image_rmse, map_rmse  # noqa: E402

# Novel point lights for re-rendering (world positions, unit radiant intensity scaled below).
RELIGHT_POSITIONS = ((0.0, 0.0, 1.0), (-0.6, 0.4, 0.8), (0.5, -0.5, 0.6))
RELIGHT_INTENSITY = 0.6


def capture_identity(model) -> tuple[bytes, str, dict]:
    """What a model's captures depend on: its pattern's bytes, the pattern kind (a picked
    pattern's path left out) and its setup."""
    return model.pattern.numpy().tobytes(), model.pattern_kind.split(":")[0], model.setup.to_dict()


def exact_inputs(model, maps: torch.Tensor, seeds: list[int], cache: Path) -> tuple[torch.Tensor, bool]:
    """The exact-rendered inputs of ``maps`` (the held-out ``seeds``) under the model's pattern
    and setup (the point light for a point-light model), from ``cache`` when there; and whether
    they came from it."""
    pattern, kind, setup = capture_identity(model)
    key = hashlib.sha1(pattern + repr((seeds, kind, tuple(maps.shape), setup)).encode())
    path = Path(cache) / f"exact_inputs_{key.hexdigest()[:16]}.pt"
    if path.exists():
        return torch.load(path, weights_only=True), True
    images = render_images(maps, model.pattern, model.setup, "exact", kind=model.pattern_kind)
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save(images, path)
    return images, False


def relight_rmse(pred: torch.Tensor, maps: torch.Tensor, setup) -> float:
    """Mean over :data:`RELIGHT_POSITIONS` of the re-render RMSE of ``pred`` against ``maps``."""
    errors = [image_rmse(render_point_light(pred, pos, RELIGHT_INTENSITY, setup),
                         render_point_light(maps, pos, RELIGHT_INTENSITY, setup)) for pos in RELIGHT_POSITIONS]
    return sum(errors) / len(errors)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--model", default=None, help="model file (default: the shipped one)")
    p.add_argument("--count", type=int, default=24)
    p.add_argument("--cache", default="/tmp/bench_cache")
    args = p.parse_args()
    model = load_model(args.model)
    size = int(model.info.get("size", 128))
    seeds = procedural.test_seeds(args.count)
    maps = procedural.generate_batch(seeds, size)
    start = time.perf_counter()
    exact, cached = exact_inputs(model, maps, seeds, Path(args.cache))
    exact_seconds = time.perf_counter() - start
    online = render_images(maps, model.pattern, model.setup, "ltc", kind=model.pattern_kind)
    pred_exact = predict_batched(model, exact)
    pred_online = predict_batched(model, online)
    rows = []
    for name, pred in (("exact-rendered inputs", pred_exact), ("online (LTC) inputs", pred_online)):
        rows.append((name, map_rmse(pred, maps), relight_rmse(pred, maps, model.setup)))
    lines = [f"Command: `python benchmarks/bench_model.py{' --model ' + args.model if args.model else ''} "
             f"--count {args.count}`; model: {model.info}; {len(seeds)} held-out procedural materials "
             f"(seeds {seeds[0]}..{seeds[-1]}) at {size} x {size}; exact inputs took {exact_seconds:.0f} s "
             f"(cached: {cached}).", "",
             "| inputs | normal | diffuse | roughness | specular | average | re-render (3 point lights) |",
             "|---|---|---|---|---|---|---|"]
    for name, m, relit in rows:
        lines.append(f"| {name} | {m['normal']:.4f} | {m['diffuse']:.4f} | {m['roughness']:.4f} | "
                     f"{m['specular']:.4f} | {m['average']:.4f} | {relit:.4f} |")
    text = "## Trained model on the held-out set\n\n" + "\n".join(lines)
    print(text)
    write_section(ROOT / "BENCHMARKS.md", "model", text)


if __name__ == "__main__":
    main()
