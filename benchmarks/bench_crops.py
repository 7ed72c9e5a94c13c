"""Runs trained side by side for the same minutes (``svbrdf-train --time-limit``) or the same steps,
scored on the same materials: whole samples against crops of whole renders (issue 15 item 6), or
any two recipes (the exact-render pool against the online renderer alone: ``--inputs ltc,exact
--section exact-pool``).

Each ``--runs`` folder holds a ``model.pt`` (the arm's model at its time limit) and the arm's
``log.csv`` rows since the common start (``--start-step`` on): its steps and the seconds they took
come from there. ``--start`` is the model the arms began from, scored beside them, so that the
table shows what each arm gained. Scores: ``--count`` held-out procedural materials under today's
generator (v1) and the same seeds under the widened one (v2), and the frozen outside set, at the
models' resolution, with *online* (LTC) inputs under each model's own pattern and setup (exact
inputs for a pattern cost minutes per material; the arms see the same renderer) or, with ``--inputs``
naming ``exact``, exact ones too (``bench_model``'s cache: arms with one held pattern share them),
average map RMSE
and its maps, and per material the difference to the first arm (mean and two standard errors, paired
on the same materials). Writes the ``<!-- crops -->`` section of BENCHMARKS.md (``--section``).

    python benchmarks/bench_crops.py --start runs/crop_compare/start/model.pt --start-step 13000 \\
        --runs runs/crop_compare/whole runs/crop_compare/crop64 [--count 64] [--inputs ltc[,exact]] \\
        [--section crops] [--cache /tmp/bench_cache]
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import tomllib
import torch
from benchmarks_md import write_section

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench_model import MEAN_MAPS_MATERIALS, exact_inputs, per_material_average  # noqa: E402

from reconstruct import baselines, load_model, outside_set, procedural  # noqa: E402
from reconstruct.evaluation import predict_batched, render_images  # noqa: E402
from reconstruct.metrics import map_rmse  # noqa: E402

MAPS = ("normal", "diffuse", "roughness", "specular", "average")


def steps_and_seconds(run: Path, start_step: int) -> tuple[int, int, float, int]:
    """The arm's first and last logged step after ``start_step``, the seconds between them
    (``log.csv``'s seconds column counts from the start of each training call) and its batch."""
    with open(run / "log.csv", newline="") as f:
        rows = [r for r in csv.DictReader(f) if int(r["step"]) > start_step]
    if not rows:
        raise SystemExit(f"{run}/log.csv has no step after {start_step}")
    batch = tomllib.loads((run / "config.toml").read_text())["batch"]
    return (int(rows[0]["step"]), int(rows[-1]["step"]), float(rows[-1]["seconds"]) - float(rows[0]["seconds"]),
            batch)


TITLES = {"crops": "Crops against whole samples at equal wall clock",
          "exact-pool": "Exact renders in training (`exact_pool`) against the online renderer alone"}


def score_sets(model, sets: dict[str, tuple[list, torch.Tensor]], inputs: list[str],
               cache: Path) -> dict[str, tuple[dict, torch.Tensor]]:
    """Per set and input renderer (``"SET, RENDERER inputs"``): the map RMSE and the per-material
    average of the model."""
    out = {}
    for name, (names, maps) in sets.items():
        for renderer in inputs:
            if renderer == "exact":
                image = exact_inputs(model, maps, names, cache)[0]
            else:
                image = render_images(maps, model.pattern, model.setup, "ltc", kind=model.pattern_kind)
            pred = predict_batched(model, image)
            out[f"{name}, {renderer} inputs"] = (map_rmse(pred, maps), per_material_average(pred, maps))
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", nargs="+", required=True, help="arm folders; the first is the reference")
    p.add_argument("--start", required=True, help="the model all arms began from")
    p.add_argument("--start-step", type=int, required=True, help="the step the arms began from")
    p.add_argument("--count", type=int, default=64, help="held-out materials per generator")
    p.add_argument("--inputs", default="ltc", help="comma-separated input renderers: ltc, exact (default ltc)")
    p.add_argument("--section", default="crops", choices=sorted(TITLES), help="BENCHMARKS.md section (default crops)")
    p.add_argument("--cache", default="/tmp/bench_cache", help="exact inputs' cache (bench_model's)")
    args = p.parse_args()
    inputs = args.inputs.split(",")
    if not inputs or any(i not in ("ltc", "exact") for i in inputs):
        raise SystemExit(f"--inputs: expected ltc and/or exact, got {args.inputs!r}")
    start_model = load_model(args.start)
    size = int(start_model.info.get("size", 128))
    seeds = procedural.test_seeds(args.count)
    sets = {"held-out v1": (seeds, procedural.generate_batch(seeds, size)),
            "held-out v2": ([f"{s} (v2)" for s in seeds],
                            torch.stack([procedural.generate_with_info(s, size, "v2")[0] for s in seeds])),
            "outside set": outside_set.outside_materials(size)}
    arms = [(f"start, step {args.start_step}", start_model, None)]
    for run in map(Path, args.runs):
        arms.append((run.name, load_model(run / "model.pt"), steps_and_seconds(run, args.start_step)))
    scores = [(name, score_sets(model, sets, inputs, Path(args.cache)), timing) for name, model, timing in arms]
    reference = scores[1]
    lines = [f"Command: `python benchmarks/bench_crops.py --start {args.start} --start-step {args.start_step} "
             f"--runs {' '.join(args.runs)} --count {args.count} --inputs {args.inputs} --section {args.section}`. "
             f"Arms trained at the same time on the same machine from the same checkpoint; {args.count} held-out "
             f"seeds under each generator and the {len(sets['outside set'][0])} outside materials at {size} x {size}, "
             f"{' and '.join(inputs)} inputs under each arm's own pattern. Difference: per material, against the "
             "first arm, mean +- two standard errors over the materials.", "",
             "| arm | steps | samples/s | set | normal | diffuse | roughness | specular | average | "
             "difference to " + reference[0] + " |", "|---|---|---|---|---|---|---|---|---|---|"]
    for name, by_set, timing in scores:
        if timing is None:
            steps, rate = "-", "-"
        else:
            first, last, seconds, batch = timing
            steps, rate = f"{first - 1}..{last}", f"{batch * (last - first) / max(seconds, 1e-9):.2f}"
        for set_name, (m, per) in by_set.items():
            diff = per - reference[1][set_name][1]
            diff_text = f"{float(diff.mean()):+.4f} +- {2 * float(diff.std() / len(diff) ** 0.5):.4f}"
            lines.append(f"| {name} | {steps} | {rate} | {set_name} | " + " | ".join(f"{m[k]:.4f}" for k in MAPS)
                         + f" | {diff_text if name != reference[0] else '-'} |")
    train = procedural.generate_batch([procedural.train_seed(i) for i in range(MEAN_MAPS_MATERIALS)], size)
    mean = baselines.mean_maps(train)
    for set_name, (_, maps) in sets.items():
        m = map_rmse(baselines.predict_mean_maps(mean, maps), maps)
        lines.append(f"| *mean maps, no image ({MEAN_MAPS_MATERIALS} training materials)* | | | {set_name} | "
                     + " | ".join(f"{m[k]:.4f}" for k in MAPS) + " | |")
    outside = sets["outside set"][1]
    constant = baselines.best_constant_material(outside)
    m = map_rmse(baselines.predict_mean_maps(constant, outside), outside)
    lines.append("| *best constant material for the set, no image* | | | outside set | "
                 + " | ".join(f"{m[k]:.4f}" for k in MAPS) + " | |")
    text = f"## {TITLES[args.section]}\n\n" + "\n".join(lines)
    print(text)
    write_section(ROOT / "BENCHMARKS.md", args.section, text)


if __name__ == "__main__":
    main()
