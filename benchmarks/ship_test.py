"""Should a candidate model replace the shipped one? A paired test on the same materials.

Both models predict from exact-rendered inputs under their own captures (``bench_model.exact_inputs``,
cached in ``--cache``), and each material's average map RMSE is paired between them, on three sets:

- the held-out procedural seeds under today's generator (v1), ``--count`` of them;
- the first ``--v2-count`` held-out seeds under the widened generator (v2), its non-classic draws only
  (a classic v2 draw is the v1 material of the seed, bitwise, already in the first set);
- the frozen outside set (``reconstruct.outside_set``), all of it;
- the second frozen outside set (``reconstruct.outside_set_b``, written 2026-12-24), reported beside
  and not part of the decision (the rule was fixed before it existed).

A candidate ships when its mean paired difference is below zero on the held-out materials of both
generators taken together and on the outside set, and no set shows it worse beyond its 95 % interval.
Whether the held-out gain is itself beyond its interval is printed beside the decision. This replaces
comparing two unpaired averages on 24 materials: those moved by about 0.002 from one checkpoint to the
next, while most of the spread between materials is shared by the two models and cancels in the
pairs. Beside the decision, and not part of it, the same pairs for the re-render error under
bench_model's three novel point lights (``bench_model.relight_rmse`` per material). Writes the
section <!-- ship-test:begin --> ... <!-- ship-test:end --> of BENCHMARKS.md.

    python benchmarks/ship_test.py --candidate PATH [--shipped PATH] [--count 48] [--v2-count 24]
                                   [--section ship-test] [--title TEXT]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch
from benchmarks_md import write_section

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench_model import exact_inputs, per_material_average, relight_rmse  # noqa: E402

from reconstruct import load_model, outside_set, outside_set_b, procedural  # noqa: E402
from reconstruct.evaluation import predict_batched  # noqa: E402
from reconstruct.metrics import map_rmse, normal_tilt_rmse, paired_difference  # noqa: E402

HELD_OUT = ("held-out v1", "held-out v2 (non-classic)")  # the sets pooled for the held-out decision
OUTSIDE = "outside set"
OUTSIDE_B = "outside set B"  # reported, not part of the decision


def material_sets(count: int, v2_count: int, size: int) -> dict[str, tuple[list, torch.Tensor]]:
    """Per set (:data:`HELD_OUT`, :data:`OUTSIDE`, then :data:`OUTSIDE_B`): its material names and maps
    ``[B, 10, size, size]``."""
    seeds = procedural.test_seeds(count)
    v2 = [(seed, *procedural.generate_with_info(seed, size, "v2")) for seed in procedural.test_seeds(v2_count)]
    v2 = [(seed, maps) for seed, maps, info in v2 if info["family"] != "classic"]
    names, outside = outside_set.outside_materials(size)
    names_b, outside_b = outside_set_b.outside_materials_b(size)
    return {HELD_OUT[0]: (seeds, procedural.generate_batch(seeds, size)),
            HELD_OUT[1]: ([f"{seed} (v2)" for seed, _ in v2], torch.stack([m for _, m in v2])),
            OUTSIDE: (names, outside), OUTSIDE_B: (names_b, outside_b)}


def per_material_relight(pred: torch.Tensor, maps: torch.Tensor, setup) -> torch.Tensor:
    """``[B]`` float64: each material's re-render RMSE under the novel point lights."""
    return torch.tensor([relight_rmse(pred[k:k + 1], maps[k:k + 1], setup) for k in range(len(maps))],
                        dtype=torch.float64)


def paired_rows(scores: dict[str, dict[str, torch.Tensor]]) -> list[str]:
    """Table rows: per set its size, both means, the paired difference and where the candidate is lower."""
    rows = []
    for key, s in scores.items():
        mean, half, n = paired_difference(s["shipped"], s["candidate"])
        better = int((s["candidate"] < s["shipped"]).sum())
        rows.append(f"| {key} | {n} | {float(s['shipped'].mean()):.4f} | {float(s['candidate'].mean()):.4f} | "
                    f"{mean:+.4f} +- {half:.4f} | {better} of {n} |")
    return rows


def map_rows(key: str, preds: dict[str, torch.Tensor], maps: torch.Tensor) -> list[str]:
    """Table rows for one set: per model its per-map RMSE pooled over the set (``map_rmse``) and the
    share of the normal's x- and y-tilt it explains (``normal_tilt_rmse``)."""
    rows = []
    for label, pred in preds.items():
        m, tilt = map_rmse(pred, maps), normal_tilt_rmse(pred, maps)
        rows.append(f"| {key} | {label} | {m['normal']:.4f} | {m['diffuse']:.4f} | {m['roughness']:.4f} | "
                    f"{m['specular']:.4f} | {m['average']:.4f} | {100 * tilt['x']['explained']:.0f} % | "
                    f"{100 * tilt['y']['explained']:.0f} % |")
    return rows


def per_material_rows(names: list, preds: dict[str, torch.Tensor], maps: torch.Tensor) -> list[str]:
    """Table rows, one a material: both models' average map RMSE, their difference and each map's
    difference (candidate - shipped), so a set's mean shows which materials and maps move it."""
    rows = []
    for k, name in enumerate(names):
        s, c = (map_rmse(preds[label][k:k + 1], maps[k:k + 1]) for label in ("shipped", "candidate"))
        rows.append(f"| {name} | {s['average']:.4f} | {c['average']:.4f} | {c['average'] - s['average']:+.4f} | "
                    + " | ".join(f"{c[m] - s[m]:+.4f}" for m in ("normal", "diffuse", "roughness", "specular"))
                    + " |")
    return rows


def ship_decision(differences: dict[str, torch.Tensor]) -> tuple[bool, str]:
    """Whether a candidate ships, from each set's per-material ``candidate - shipped`` differences
    (keys :data:`HELD_OUT` and :data:`OUTSIDE`; any other set is ignored), and why, in words."""
    def interval(d: torch.Tensor) -> tuple[float, float]:
        mean, half_width, _ = paired_difference(torch.zeros_like(d), d)
        return mean, half_width

    held_mean, held_half = interval(torch.cat([differences[k] for k in HELD_OUT]))
    intervals = {k: interval(differences[k]) for k in (*HELD_OUT, OUTSIDE)}
    outside_mean = intervals[OUTSIDE][0]
    worse = [k for k, (mean, half_width) in intervals.items() if mean - half_width > 0]
    ships = held_mean < 0 and outside_mean < 0 and not worse
    why = (f"held-out {held_mean:+.4f} +- {held_half:.4f} ({'beyond' if held_mean + held_half < 0 else 'within'} "
           f"its 95 % interval), outside set {outside_mean:+.4f}"
           + (f"; worse beyond the interval on: {', '.join(worse)}" if worse else ""))
    return ships, why


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--candidate", required=True, help="the model file that would replace the shipped one")
    p.add_argument("--shipped", default=None, help="the model it is tested against (default: the shipped one)")
    p.add_argument("--count", type=int, default=48, help="held-out seeds under the v1 generator")
    p.add_argument("--v2-count", type=int, default=24, help="held-out seeds drawn under v2 (non-classic kept)")
    p.add_argument("--cache", default="/tmp/bench_cache")
    p.add_argument("--section", default="ship-test", help="the BENCHMARKS.md section written (another for "
                   "comparisons that are not a ship decision)")
    p.add_argument("--title", default="a candidate model against the shipped one", help="the section's title")
    p.add_argument("--adaptive", action="store_true", help="exact inputs by the exact renderer's adaptive form "
                   "(cached apart; cheap enough for hundreds of held-out materials)")
    args = p.parse_args()
    shipped, candidate = load_model(args.shipped), load_model(args.candidate)
    size = int(shipped.info.get("size", 128))
    if int(candidate.info.get("size", 128)) != size:
        raise SystemExit(f"the models' sizes differ: {size} and {candidate.info.get('size')}")
    sets = material_sets(args.count, args.v2_count, size)
    scores: dict[str, dict[str, torch.Tensor]] = {}
    relit: dict[str, dict[str, torch.Tensor]] = {}
    pooled: list[str] = []
    outside_rows: dict[str, list[str]] = {}
    for key, (names, maps) in sets.items():
        scores[key], relit[key], preds = {}, {}, {}
        for label, model in (("shipped", shipped), ("candidate", candidate)):
            images, _ = exact_inputs(model, maps, names, Path(args.cache), args.adaptive)
            preds[label] = pred = predict_batched(model, images)
            scores[key][label] = per_material_average(pred, maps)
            relit[key][label] = per_material_relight(pred, maps, model.setup)
        pooled += map_rows(key, preds, maps)
        if key in (OUTSIDE, OUTSIDE_B):
            outside_rows[key] = per_material_rows(names, preds, maps)
    differences = {k: s["candidate"] - s["shipped"] for k, s in scores.items()}
    ships, why = ship_decision(differences)
    lines = [f"Command: `python benchmarks/ship_test.py --candidate {args.candidate}"
             f"{' --shipped ' + args.shipped if args.shipped else ''} --count {args.count} --v2-count "
             f"{args.v2_count}{' --section ' + args.section if args.section != 'ship-test' else ''}"
             f"{' --adaptive' if args.adaptive else ''}`; "
             f"shipped: {shipped.info}; candidate: {candidate.info}. Average map RMSE per "
             "material on exact-rendered inputs; difference = candidate - shipped, mean +- 1.96 s.e.", "",
             "| set | materials | shipped | candidate | paired difference | candidate better on |",
             "|---|---|---|---|---|---|"]
    lines += paired_rows(scores)
    lines += ["", f"Decision: **{'ship' if ships else 'keep the shipped model'}** ({why}).", "",
              "Not part of the decision: the re-render RMSE under bench_model's three novel point lights, per "
              "material, paired the same way:", "",
              "| set | materials | shipped | candidate | paired difference | candidate lower on |",
              "|---|---|---|---|---|---|", *paired_rows(relit), "",
              "Not part of the decision: each map's RMSE pooled over the set (as bench_model reports it) and "
              "the share of the normal's x- and y-tilt each model explains (`metrics.normal_tilt_rmse`):", "",
              "| set | model | normal | diffuse | roughness | specular | average | x-tilt explained "
              "| y-tilt explained |", "|---|---|---|---|---|---|---|---|---|", *pooled, "",
              "Not part of the decision: the two outside sets per material, average map RMSE and each map's "
              "difference (candidate - shipped):", "",
              "| outside material | shipped | candidate | difference | normal | diffuse | roughness | specular |",
              "|---|---|---|---|---|---|---|---|", *outside_rows[OUTSIDE],
              f"| *{OUTSIDE_B}* | | | | | | | |", *outside_rows[OUTSIDE_B]]
    text = f"## Ship test: {args.title}, paired per material\n\n" + "\n".join(lines)
    print(text)
    write_section(ROOT / "BENCHMARKS.md", args.section, text)


if __name__ == "__main__":
    main()
