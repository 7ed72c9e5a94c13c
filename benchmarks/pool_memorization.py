"""Does the network learn the exact pool by heart? A model's average map RMSE on pool materials it
trained on against pool materials made after its run last loaded the pool: same generator, same
seeds' range, same exact renderer and pattern, so the two groups differ only in whether the run
saw them. A model from before the pool (the control) should score them alike.

The split is the pool's size when the runs compared last loaded it (``--split``, the first that many
materials by seed); ``--count`` materials of each group: evenly spaced below the split, the first
ones above it. With ``--holdout DIR`` the second group is instead a pool no run trains on, made
under the same capture from seeds apart from the pool's (``svbrdf-exact-pool --out
runs/exact_holdout_v2 --start 790000000 --count 200``), which later pool growth cannot reach.
Each ``--models`` entry is ``LABEL=PATH``. Writes the section
<!-- pool-memorization:begin --> ... <!-- pool-memorization:end --> of BENCHMARKS.md.

    python benchmarks/pool_memorization.py --split 462 --models "step 24000=/tmp/m24000.pt" \\
        "step 50316=/tmp/main_models/shipped_v2_50316.pt" [--pool runs/exact_pool_v2] [--count 120]
        [--holdout runs/exact_holdout_v2]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch
from benchmarks_md import write_section

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench_model import per_material_average  # noqa: E402

from reconstruct import load_model  # noqa: E402
from reconstruct.evaluation import predict_batched  # noqa: E402
from reconstruct.exact_pool import load_pool_as_made  # noqa: E402


def groups(pool_size: int, split: int, count: int) -> dict[str, list[int]]:
    """Pool indices of the two groups: ``count`` evenly spaced below ``split``, the first ``count``
    from ``split`` on."""
    if not 0 < split < pool_size:
        raise SystemExit(f"--split must be inside the pool (1 to {pool_size - 1}), got {split}")
    below = torch.linspace(0, split - 1, min(count, split)).round().long().unique().tolist()
    return {"trained on": below, "made later": list(range(split, min(pool_size, split + count)))}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--models", nargs="+", required=True, help="LABEL=PATH entries")
    p.add_argument("--split", type=int, required=True, help="the pool's size when the runs last loaded it")
    p.add_argument("--pool", default="runs/exact_pool_v2")
    p.add_argument("--count", type=int, default=120)
    p.add_argument("--holdout", default=None, help="a pool no run trains on, for the second group")
    p.add_argument("--section", default="pool-memorization", help="the BENCHMARKS.md section written")
    p.add_argument("--title", default="trained on, or made later", help="the section's title")
    args = p.parse_args()
    pool, pattern, setup = load_pool_as_made(ROOT / args.pool)
    index = groups(len(pool), args.split, args.count)
    second = "held apart" if args.holdout else "made later"  # the second group's name in the tables
    index[second] = index.pop("made later")
    sources = {"trained on": pool, second: pool}
    if args.holdout:
        held, held_pattern, held_setup = load_pool_as_made(ROOT / args.holdout)
        if not (torch.equal(held_pattern, pattern) and held_setup.to_dict() == setup.to_dict()):
            raise SystemExit(f"{args.holdout} was made under another capture than {args.pool}")
        index[second] = list(range(min(args.count, len(held))))
        sources[second] = held
    holdout = f" --holdout {args.holdout}" if args.holdout else ""
    if args.section != "pool-memorization":
        holdout += f" --section {args.section} --title {args.title!r}"
    lines = [f"Command: `python benchmarks/pool_memorization.py --split {args.split} --count {args.count}{holdout} "
             f"--models {' '.join(repr(m) for m in args.models)}`; pool `{args.pool}` ({len(pool)} materials; "
             f"group 'trained on': {len(index['trained on'])} of its first {args.split}, seeds "
             f"{pool.seeds[index['trained on'][0]]}..{pool.seeds[index['trained on'][-1]]}; '{second}': "
             f"{len(index[second])}{' of ' + args.holdout if args.holdout else ''}, seeds "
             f"{sources[second].seeds[index[second][0]]}.."
             f"{sources[second].seeds[index[second][-1]]}). Average map RMSE per material on the exact "
             f"renders (no noise), mean +- 1.96 s.e.; the gap is '{second}' - 'trained on' (two "
             "independent groups).", "",
             f"| model | trained on | {second} | gap |", "|---|---|---|---|"]
    per_model = {}
    for entry in args.models:
        label, _, path = entry.partition("=")
        model = load_model(path)
        scores = {}
        for name, idx in index.items():
            source = sources[name]
            scores[name] = per_material_average(predict_batched(model, source.images[idx]), source.maps[idx])
        per_model[label] = scores
        a, b = scores["trained on"], scores[second]
        gap = float(b.mean() - a.mean())
        half = 1.96 * float((a.var() / len(a) + b.var() / len(b)).sqrt())
        cells = [f"{float(s.mean()):.4f} +- "
                 f"{1.96 * float(s.std() / len(s) ** 0.5):.4f}" for s in (a, b)]
        lines.append(f"| {label} | {cells[0]} | {cells[1]} | {gap:+.4f} +- {half:.4f} |")
        print(lines[-1], flush=True)
    labels = list(per_model)
    if len(labels) > 1:
        lines += ["", f"Paired per material against {labels[0]!r} (the same materials; mean +- 1.96 s.e. of the "
                  "differences):", "", f"| model | trained on | {second} |", "|---|---|---|"]
        for label in labels[1:]:
            cells = []
            for name in index:
                d = per_model[label][name] - per_model[labels[0]][name]
                cells.append(f"{float(d.mean()):+.4f} +- {1.96 * float(d.std() / len(d) ** 0.5):.4f}")
            lines.append(f"| {label} | {cells[0]} | {cells[1]} |")
    text = f"## The exact pool: {args.title} (`benchmarks/pool_memorization.py`)\n\n" + "\n".join(lines)
    print(text)
    write_section(ROOT / "BENCHMARKS.md", args.section, text)


if __name__ == "__main__":
    main()
