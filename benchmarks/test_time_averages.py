#!/usr/bin/env python
"""Averages at test time: a mirrored pass and checkpoint ensembles, paired per material.

Two ways to lower a squared-error estimate's variance without training:

- *A mirrored pass.* The capture geometry is symmetric under ``y -> -y`` (the camera sits on the
  screen's ``-x`` side at ``y = 0``; docs/conventions.md section 1), so if the pattern were too, the
  photo of the mirrored material would be the mirrored photo, and the network's maps of the mirrored
  photo, mirrored back (with the normal's ``y`` negated), would be a second estimate. The learned
  pattern is not exactly symmetric: its relative asymmetry, ``|P - flip_y P| / |P|``, is printed.
- *A checkpoint ensemble.* The mean of the maps of models trained under the same pattern (the
  normal renormalised), e.g. fine-tunes from one start.

Inputs are the ship test's sets (``ship_test.material_sets``: ``--count`` held-out v1 seeds, the
non-classic v2 draws of ``--v2-count`` seeds, the outside set), exact-rendered under the base model's
pattern (``bench_model.exact_inputs``, cached in ``--cache``). Each row pairs a variant's per-material
average map RMSE with the base model's (variant - base, mean +- 1.96 s.e.). Writes the section
<!-- test-time:begin --> ... <!-- test-time:end --> of BENCHMARKS.md.

    python benchmarks/test_time_averages.py --models BASE [OTHER ...] [--count 96] [--v2-count 48]
                                            [--adaptive] [--cache /tmp/bench_cache] [--no-write]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch
from bench_model import exact_inputs, per_material_average
from bench_render import machine_lines
from benchmarks_md import write_section
from ship_test import material_sets

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from reconstruct import load_model  # noqa: E402
from reconstruct.encoding import NORMAL  # noqa: E402
from reconstruct.evaluation import predict_batched  # noqa: E402
from reconstruct.metrics import map_rmse, paired_difference  # noqa: E402

SECTION = "test-time"
ROW_AXIS = 2  # [B, C, H, W]: rows run along the sample's y (row 0 its +y edge)
NORMAL_Y = 1  # the unit normal's y channel


def pattern_y_asymmetry(pattern: torch.Tensor) -> float:
    """``|P - flip_y P| / |P|`` of a pattern ``[3, Hp, Wp]`` (row 0 the screen's +y edge): 0 for a
    pattern the mirrored pass would be exact under."""
    return float((pattern - pattern.flip(1)).norm() / pattern.norm())


def mirrored_prediction(model, images: torch.Tensor) -> torch.Tensor:
    """The maps of the y-mirrored photos ``images [B, 3, H, W]``, mirrored back: rows flipped, the
    normal's y negated."""
    pred = predict_batched(model, images.flip(ROW_AXIS)).flip(ROW_AXIS)
    pred[:, NORMAL_Y] = -pred[:, NORMAL_Y]
    return pred


def mean_maps(preds: list[torch.Tensor]) -> torch.Tensor:
    """The mean of maps ``[B, 10, H, W]`` with the mean normal renormalised."""
    out = torch.stack(preds).mean(dim=0)
    normal = out[:, NORMAL]
    out[:, NORMAL] = normal / normal.norm(dim=1, keepdim=True).clamp_min(1e-8)
    return out


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--models", nargs="+", required=True, help="the base model, then the others of the ensemble "
                   "(all under the base model's pattern and setup)")
    p.add_argument("--count", type=int, default=96)
    p.add_argument("--v2-count", type=int, default=48)
    p.add_argument("--adaptive", action="store_true", help="exact inputs by the adaptive exact renderer")
    p.add_argument("--cache", type=Path, default=Path("/tmp/bench_cache"))
    p.add_argument("--no-write", action="store_true")
    args = p.parse_args(argv)
    models = [load_model(path) for path in args.models]
    base = models[0]
    for path, model in zip(args.models[1:], models[1:], strict=True):
        if not torch.equal(model.pattern, base.pattern) or not model.setup.same_geometry(base.setup):
            raise SystemExit(f"{path}: its pattern or setup differs from the base model's "
                             "(an ensemble needs one capture)")
    rows = []
    for key, (names, maps) in material_sets(args.count, args.v2_count, int(base.info.get("size", 128))).items():
        images, _ = exact_inputs(base, maps, names, args.cache, args.adaptive)
        pred = predict_batched(base, images)
        mirrored = mirrored_prediction(base, images)
        variants = {"mirrored pass alone": mirrored,
                    "mean of the pass and the mirrored pass": mean_maps([pred, mirrored])}
        if len(models) > 1:
            variants[f"ensemble of the {len(models)} models"] = mean_maps(
                [pred] + [predict_batched(m, images) for m in models[1:]])
        reference = per_material_average(pred, maps)
        rows.append(f"| {key} | base model | {map_rmse(pred, maps)['average']:.4f} | | |")
        for label, variant in variants.items():
            scores = per_material_average(variant, maps)
            mean, half, n = paired_difference(reference, scores)
            rows.append(f"| {key} | {label} | {map_rmse(variant, maps)['average']:.4f} | {mean:+.4f} +- {half:.4f} "
                        f"| {int((scores < reference).sum())} of {n} |")
    header = machine_lines([str(Path(__file__).relative_to(ROOT)), *argv])
    lines = [f"## Averages at test time (`{Path(__file__).relative_to(ROOT)}`)", "", *header, "",
             f"Models: {', '.join(f'`{m}`' for m in args.models)} (the first is the base). The learned pattern's "
             f"y-asymmetry `|P - flip_y P| / |P|`: {pattern_y_asymmetry(base.pattern):.3f} (0 would make the "
             "mirrored pass exact). Average map RMSE pooled over each set, and per material paired against "
             "the base model (variant - base, mean +- 1.96 s.e.).", "",
             "| set | prediction | average map RMSE | paired difference | lower on |", "|---|---|---|---|---|",
             *rows]
    text = "\n".join(lines)
    print(text)
    if not args.no_write:
        write_section(ROOT / "BENCHMARKS.md", SECTION, text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
