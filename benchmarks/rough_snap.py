#!/usr/bin/env python
"""Is the network's specular hedge on rough dielectric-looking pixels worth undoing? A what-if.

``benchmarks/rough_prior.py`` shows the training prior: of the generator's pixels rougher than 0.7,
a third have a dielectric's specular and their mean is 0.20, so where the photo does not tell, the
squared map loss answers a rough dielectric with a specular of 0.10 to 0.14. This measures, with no
training, what a prior closer to dielectrics at high roughness could buy: the model's maps with the
specular set to a dielectric's F0 (0.04) wherever the *predicted* roughness is above
:data:`ROUGH` and the predicted specular (grey mean) below :data:`HEDGED` (the model already reads
a dielectric there, only hedged), paired per material against the maps as predicted.

The rule's two thresholds were fixed on the sets the question came from (held-out v1 seeds 0..95,
v2 non-classic, the first outside set) and then judged once on sets that played no part: held-out
v1 seeds ``--fresh-from`` onwards and the second outside set (``reconstruct.outside_set_b``, as
``ship_test.material_sets`` draws it).
A what-if, not a change of ``svbrdf-run``: it sizes a change of the training prior. Writes the
section <!-- rough-snap:begin --> ... <!-- rough-snap:end --> of BENCHMARKS.md.

    python benchmarks/rough_snap.py [--model PATH] [--count 96] [--fresh-from 96] [--fresh-count 96]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch
from bench_model import exact_inputs, per_material_average
from benchmarks_md import write_section
from ship_test import OUTSIDE_B, material_sets

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from reconstruct import load_model, procedural  # noqa: E402
from reconstruct.evaluation import predict_batched  # noqa: E402
from reconstruct.metrics import map_rmse, paired_difference  # noqa: E402

SECTION = "rough-snap"
ROUGH = 0.7  # predicted roughness above which the rule applies
HEDGED = 0.2  # ... and predicted specular below which the model reads a dielectric
DIELECTRIC_F0 = 0.04


def snap_rough_dielectrics(pred: torch.Tensor, rough: float = ROUGH, hedged: float = HEDGED) -> torch.Tensor:
    """``pred`` ``[B, 10, H, W]`` with the specular set to :data:`DIELECTRIC_F0` on the pixels whose
    predicted roughness is above ``rough`` and predicted specular (grey mean) below ``hedged``."""
    out = pred.clone()
    specular = out[:, 7:10]
    mask = (out[:, 6:7] > rough) & (specular.mean(dim=1, keepdim=True) < hedged)
    out[:, 7:10] = torch.where(mask, torch.full_like(specular, DIELECTRIC_F0), specular)
    return out


def snap_row(label: str, pred: torch.Tensor, maps: torch.Tensor) -> str:
    """A table row: pooled average and specular RMSE before and after the rule, the paired
    per-material difference (after - before), where it is lower, and the share of pixels it touched."""
    snapped = snap_rough_dielectrics(pred)
    before, after = map_rmse(pred, maps), map_rmse(snapped, maps)
    a, b = per_material_average(pred, maps), per_material_average(snapped, maps)
    mean, half, n = paired_difference(a, b)
    touched = float((snapped != pred).any(dim=1).double().mean())
    return (f"| {label} | {n} | {before['average']:.4f} -> {after['average']:.4f} | "
            f"{before['specular']:.4f} -> {after['specular']:.4f} | {mean:+.4f} +- {half:.4f} | "
            f"{int((b < a).sum())} of {n} | {100 * touched:.0f} % |")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--model", default=None, help="model file (default: the shipped one)")
    p.add_argument("--count", type=int, default=96, help="held-out v1 seeds the rule was fixed on")
    p.add_argument("--fresh-from", type=int, default=96, help="first held-out v1 seed index of the judging set")
    p.add_argument("--fresh-count", type=int, default=96)
    p.add_argument("--cache", default="/tmp/bench_cache")
    p.add_argument("--no-write", action="store_true")
    args = p.parse_args()
    model = load_model(args.model)
    size = int(model.info.get("size", 128))
    cache = Path(args.cache)

    def predicted(names, maps):
        images, _ = exact_inputs(model, maps, names, cache, True)
        return predict_batched(model, images)

    sets = material_sets(args.count, args.count // 2, size)
    names_b, maps_b = sets.pop(OUTSIDE_B)  # judged once, below
    rows = [snap_row(f"{key} (the rule fixed on it)", predicted(names, maps), maps)
            for key, (names, maps) in sets.items()]
    fresh = procedural.test_seeds(args.fresh_from + args.fresh_count)[args.fresh_from:]
    fresh_maps = procedural.generate_batch(fresh, size)
    rows.append(snap_row(f"held-out v1, seeds {fresh[0]}..{fresh[-1]} (judged once)", predicted(fresh, fresh_maps),
                         fresh_maps))
    rows.append(snap_row("outside set B (judged once)", predicted(names_b, maps_b), maps_b))
    text = "\n".join([
        "## The specular hedge on rough dielectrics, undone at test time: a what-if (`benchmarks/rough_snap.py`)",
        "", f"Command: `python benchmarks/rough_snap.py{' --model ' + args.model if args.model else ''} --count "
        f"{args.count} --fresh-from {args.fresh_from} --fresh-count {args.fresh_count}`; model: {model.info}. "
        f"Exact inputs (adaptive form). The rule: specular := {DIELECTRIC_F0} where the predicted roughness "
        f"is above {ROUGH} and the predicted specular below {HEDGED}; paired difference = with the rule - "
        "without, per material, mean +- 1.96 s.e.", "",
        "| set | materials | average, pooled | specular, pooled | paired difference | lower on | pixels touched |",
        "|---|---|---|---|---|---|---|", *rows])
    print(text)
    if not args.no_write:
        write_section(ROOT / "BENCHMARKS.md", SECTION, text)


if __name__ == "__main__":
    main()
