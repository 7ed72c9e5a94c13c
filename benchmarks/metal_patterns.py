"""Does a screen that keeps rough metals apart from dielectrics help the network take the metal
decision? (issue 15 item 1, after ``benchmarks/metal_ambiguity.py`` part 1b: the step screen keeps
them 3 to 4x further apart than the constant one).

Scores quick runs trained under fixed screens (``runs/metal_patterns/run.sh``: the pattern ablation's
config, ``configs/ablation.toml``, 32 x 32, 5000 steps, per screen and seed) on held-out v1
materials with exact inputs under each run's screen: the average map RMSE, and per pixel group of
``bench_model.pixel_groups`` (metals the image can tell, rough metals it cannot, dielectrics) the
mean of the four maps' RMSE over the group's pixels. Per screen: the mean over its seeds; against
the first screen, per (seed, material) paired differences, mean +- two standard errors (materials
without a group's pixels left out of that group's). Writes the ``<!-- metal-patterns -->`` section
of BENCHMARKS.md.

    python benchmarks/metal_patterns.py --runs runs/metal_patterns/constant_s0 runs/metal_patterns/step_s0 ...
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import tomllib
import torch
from benchmarks_md import write_section

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench_model import (  # noqa: E402
    MEAN_MAPS_MATERIALS,
    PIXEL_GROUPS,
    exact_inputs,
    per_material_average,
    pixel_group_rmse,
)

from reconstruct import baselines, load_model, procedural  # noqa: E402
from reconstruct.evaluation import predict_batched  # noqa: E402
from reconstruct.metrics import map_rmse, paired_difference  # noqa: E402

MAPS = ("normal", "diffuse", "roughness", "specular")


def group_average(g: dict[str, float]) -> float:
    return sum(g[m] for m in MAPS) / len(MAPS)


def score_run(run: Path, count: int, cache: Path) -> dict:
    """One run's figures, and per material (``[count]`` float64, NaN where a group is absent)."""
    model = load_model(run / "model.pt")
    config = tomllib.loads((run / "config.toml").read_text())
    size = int(model.info.get("size", config["size"]))
    seeds = procedural.test_seeds(count)
    maps = procedural.generate_batch(seeds, size)
    exact, _ = exact_inputs(model, maps, seeds, cache)
    pred = predict_batched(model, exact)
    groups = pixel_group_rmse(pred, maps)
    per_material = {"all": per_material_average(pred, maps)}
    present = [pixel_group_rmse(pred[k:k + 1], maps[k:k + 1]) for k in range(count)]
    for name in PIXEL_GROUPS:
        per_material[name] = torch.tensor([group_average(g[name]) if name in g else float("nan") for g in present],
                                          dtype=torch.float64)
    return {"screen": model.pattern_kind.split(":")[0], "seed": int(config["seed"]), "steps": model.info.get("steps"),
            "size": size,
            "average": map_rmse(pred, maps)["average"], "groups": groups, "per_material": per_material}


def paired(a: torch.Tensor, b: torch.Tensor) -> str:
    mean, half_width, n = paired_difference(a, b, z=2.0)
    return "n/a" if n < 2 else f"{mean:+.4f} +- {half_width:.4f} ({n})"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=Path, nargs="+", required=True)
    p.add_argument("--count", type=int, default=48)
    p.add_argument("--cache", type=Path, default=Path("/tmp/bench_cache"))
    args = p.parse_args()
    rows = [score_run(run, args.count, args.cache) for run in args.runs]
    screens = list(dict.fromkeys(r["screen"] for r in rows))
    group_names = list(PIXEL_GROUPS)
    lines = ["Command: `python benchmarks/metal_patterns.py --runs "
             + " ".join(str(r) for r in args.runs)
             + f"`; {args.count} held-out v1 materials, exact inputs under each run's screen. Group columns: the "
             "mean of the four maps' RMSE over the group's pixels (in brackets its diffuse and specular RMSE).", "",
             "| screen | seeds | steps | average | " + " | ".join(group_names) + " |", "|---|---|---|---|"
             + "---|" * len(group_names)]
    for screen in screens:
        mine = [r for r in rows if r["screen"] == screen]

        def mean(f, mine=mine) -> float:
            return sum(f(r) for r in mine) / len(mine)

        cells = [f"{mean(lambda r, n=n: group_average(r['groups'][n])):.4f} "
                 f"({mean(lambda r, n=n: r['groups'][n]['diffuse']):.3f}, "
                 f"{mean(lambda r, n=n: r['groups'][n]['specular']):.3f})" for n in group_names]
        lines.append(f"| {screen} | {', '.join(str(r['seed']) for r in mine)} | {mine[0]['steps']} | "
                     f"{mean(lambda r: r['average']):.4f} | " + " | ".join(cells) + " |")
    # the image-free reference on the same materials and pixel groups
    size = rows[0]["size"]
    maps = procedural.generate_batch(procedural.test_seeds(args.count), size)
    train = procedural.generate_batch([procedural.train_seed(i) for i in range(MEAN_MAPS_MATERIALS)], size)
    mean_pred = baselines.predict_mean_maps(baselines.mean_maps(train), maps)
    mean_groups = pixel_group_rmse(mean_pred, maps)
    lines.append(f"| mean maps ({MEAN_MAPS_MATERIALS} training materials, no image) | - | - | "
                 f"{map_rmse(mean_pred, maps)['average']:.4f} | "
                 + " | ".join(f"{group_average(mean_groups[n]):.4f} ({mean_groups[n]['diffuse']:.3f}, "
                              f"{mean_groups[n]['specular']:.3f})" for n in group_names) + " |")
    reference = screens[0]
    lines += ["", f"Paired against {reference} (same seed, same material; the number of pairs in brackets):", "",
              "| screen | average | " + " | ".join(group_names) + " |", "|---|---|" + "---|" * len(group_names)]
    for screen in screens[1:]:
        cells = []
        for key in ["all", *group_names]:
            a, b = [], []
            for r in rows:
                if r["screen"] != screen:
                    continue
                ref = [q for q in rows if q["screen"] == reference and q["seed"] == r["seed"]]
                if ref:
                    a.append(ref[0]["per_material"][key])
                    b.append(r["per_material"][key])
            cells.append(paired(torch.cat(a), torch.cat(b)) if a else "n/a")
        lines.append(f"| {screen} | " + " | ".join(cells) + " |")
    text = "## The screen and the metal decision (`benchmarks/metal_patterns.py`)\n\n" + "\n".join(lines)
    print(text)
    write_section(ROOT / "BENCHMARKS.md", "metal-patterns", text)


if __name__ == "__main__":
    main()
