"""The quick-run recipes of issue 15's levers side by side, and the checkerboard at initialisation.

Scores every trained run under ``--runs`` (``runs/recipe_quick/<name>`` for seed 0 and
``<name>_s<seed>`` for the others, trained from ``configs/experiments/recipe_<name>.toml`` by
``scripts/train_recipes.sh``, one lever each on ``recipe_baseline.toml``) on
``--count`` held-out procedural materials with exact-rendered inputs under each run's own pattern
(as ``ablation.py`` scores): the average map RMSE and its maps', the per-material difference to
the baseline run (mean and standard error, paired on the same materials), the re-render error
under the capture pattern (relative RMSE of the online render of the prediction against the exact
input) and the checkerboard: ``metrics.stride_energy`` of the encoded predicted maps, the share of
their non-constant power at the frequencies of a period-2 pattern (the last PixelShuffle's stride)
and of a period-4 one (the one before it), beside the true maps' share.

Seeds (initial weights and image noise; the training materials are the same for every seed): each
recipe's figures are the mean over its seeds, and its difference to the baseline is paired by seed
and material, with two standard errors: over seeds (of the per-seed mean differences; what a
rerun would change) and over materials (of the per-material differences averaged over the seeds).
Per layers: the average on the held-out materials with a metal layer and on the dielectric ones
(``bench_model.material_group``), where one image leaves the metal/dielectric decision open.

The checkerboard at initialisation: the same figures for freshly built networks of the baseline
recipe's shape with the default and the ICNR upsampler initialisation, ``--init-seeds`` each.
Writes the ``<!-- levers -->`` section of BENCHMARKS.md; ``--reference NAME`` compares against
recipe NAME instead of the baseline (``--section`` names the section it then writes, and
``--init-seeds 0`` leaves the initialisation table out).

    python benchmarks/bench_levers.py [--runs runs/recipe_quick] [--count 48] [--reference baseline]
                                      [--section levers] [--init-seeds 3]
"""

from __future__ import annotations

import argparse
import math
import re
import sys
from pathlib import Path

import torch
from bench_model import MEAN_MAPS_MATERIALS, exact_inputs, material_group, per_material_average
from benchmarks_md import write_section

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from ltcrender import render  # noqa: E402
from reconstruct import baselines, load_model, outside_set, procedural  # noqa: E402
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


def score(model: ReconstructionModel, maps: torch.Tensor, seeds: list[int], cache: Path) -> dict:
    exact, _ = exact_inputs(model, maps, seeds, cache)
    pred = predict_batched(model, exact)
    rerender = render(pred, model.pattern, model.setup)
    return {**map_rmse(pred, maps), "per_material": per_material_average(pred, maps),
            "rerender": float((rerender - exact).norm() / exact.norm()),
            "checker": checkerboard(pred), "steps": int(model.info.get("steps", 0))}


def recipe_and_seed(run: Path) -> tuple[str, int]:
    """``runs/recipe_quick/height_s2`` -> ``("height", 2)``; a name without a suffix is seed 0."""
    match = re.fullmatch(r"(.+)_s(\d+)", run.name)
    return (match.group(1), int(match.group(2))) if match else (run.name, 0)


def seconds_per_step(run: Path) -> float | None:
    """The network's seconds per step from the run's ``train.log`` summary line, if there."""
    log = run / "train.log"
    found = re.findall(r"network ([0-9.]+)", log.read_text(errors="replace")) if log.is_file() else []
    return float(found[-1]) if found else None


def mean_se(values: list[float]) -> tuple[float, float]:
    t = torch.tensor(values, dtype=torch.float64)
    return float(t.mean()), (float(t.std(unbiased=True) / math.sqrt(len(t))) if len(t) > 1 else float("nan"))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=Path, default=ROOT / "runs" / "recipe_quick")
    p.add_argument("--count", type=int, default=48, help="held-out materials")
    p.add_argument("--init-seeds", type=int, default=3, help="fresh networks per initialisation")
    p.add_argument("--cache", type=Path, default=Path("/tmp/bench_cache"))
    p.add_argument("--reference", default="baseline", help="the recipe the others are paired with")
    p.add_argument("--section", default="levers", help="the BENCHMARKS.md section written")
    args = p.parse_args()
    ref = args.reference
    base_config = load_config(ROOT / "configs" / "experiments" / "recipe_baseline.toml")
    seeds = procedural.test_seeds(args.count)
    maps = procedural.generate_batch(seeds, base_config.size)
    truth_checker = checkerboard(maps)
    outside_names, outside = outside_set.outside_materials(base_config.size)

    runs = sorted((d for d in args.runs.iterdir() if (d / "model.pt").is_file()),
                  key=lambda d: (recipe_and_seed(d)[0] != ref, recipe_and_seed(d)))
    metal = torch.tensor([material_group(procedural.generate_with_info(seed, 8)[1]) != "classic, dielectric"
                          for seed in seeds])
    recipes: dict[str, dict[int, dict]] = {}
    for run in runs:
        name, seed = recipe_and_seed(run)
        model = load_model(run / "model.pt")
        r = score(model, maps, seeds, args.cache)
        r["seconds"] = seconds_per_step(run)
        outside_exact, _ = exact_inputs(model, outside, outside_names, args.cache)
        r["outside"] = map_rmse(predict_batched(model, outside_exact), outside)["average"]
        recipes.setdefault(name, {})[seed] = r
        print(f"{run.name}: average {r['average']:.4f} after {r['steps']} steps", flush=True)
    runs_all = runs
    runs = [d for d in runs if recipe_and_seed(d)[1] == 0] or runs

    # Fresh networks under the reference run's pattern (or a grey screen without one).
    reference = load_model(runs[0] / "model.pt") if runs else None
    init_rows = []
    for init in ("default", "icnr") if args.init_seeds else ():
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
    against = "" if ref == "baseline" else f" against `{ref}`"
    options = "".join(f" --{k.replace('_', '-')} {v}" for k, v in (("reference", ref), ("section", args.section),
                                                                   ("init_seeds", args.init_seeds))
                      if v != p.get_default(k))
    lines = [f"## Levers of issue 15 at quick-run scale{against} (`benchmarks/bench_levers.py`)", "",
             f"Command: `python benchmarks/bench_levers.py --count {args.count}"
             f"{'' if args.runs == ROOT / 'runs' / 'recipe_quick' else ' --runs ' + str(args.runs)}{options}` "
             f"(runs: {', '.join(d.name for d in runs_all)}) after training each "
             f"`configs/experiments/recipe_<name>.toml` over seeds with `scripts/train_recipes.sh` (one run at a "
             f"time, one core): {base_config.size} x {base_config.size}, batch {base_config.batch}, "
             f"{base_config.steps} steps, equal steps for every recipe (s / step: the network's share of a step "
             "from each run's log, mean over seeds, measured under whatever else the machine ran). Scored on "
             f"{args.count} held-out procedural materials ({int(metal.sum())} with a metal layer) with exact-rendered "
             f"inputs under each run's own learned pattern. Figures are means over the seeds; vs {ref} (negative "
             "is better), paired by seed: of the average (the set's RMSE per map, which large errors dominate) "
             "and of the per-material mean of each material's average (every material counts alike; paired by "
             "seed and material, +- the standard error over seeds / over materials); metal layer / dielectric: "
             "that per-material mean on each part; re-render error: relative RMSE of the "
             "prediction rendered online under the run's pattern against the exact input (it includes the "
             "online renderer's own error of a few per cent); outside set: the average map RMSE on the "
             f"{len(outside_names)} materials of the frozen outside set (`reconstruct/outside_set.py`, exact inputs "
             f"under each run's pattern), its mean over seeds and, paired by seed, its difference to {ref}.",
             "",
             "| recipe | seeds | s / step | normal | diffuse | roughness | specular | average (+- s.e. seeds) "
             f"| vs {ref}, average (+- s.e. seeds) | vs {ref}, per-material mean (+- s.e. seeds / materials) "
             f"| metal layer / dielectric | outside set (vs {ref}) | re-render error "
             f"| stride-2 share | stride-{s} share |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    baseline = recipes.get(ref, {})
    for name, by_seed in recipes.items():
        rs = list(by_seed.values())
        avg, avg_se = mean_se([r["average"] for r in rs])
        common = sorted(set(by_seed) & set(baseline)) if name != ref else []
        if common:
            diffs = [by_seed[k]["per_material"] - baseline[k]["per_material"] for k in common]
            seed_mean, seed_se = mean_se([float(d.mean()) for d in diffs])
            per_material = torch.stack(diffs).mean(0)
            paired = (f"{seed_mean:+.4f} +- {seed_se:.4f} / "
                      f"{float(per_material.std(unbiased=True)) / math.sqrt(len(per_material)):.4f}")
            pooled_mean, pooled_se = mean_se([by_seed[k]["average"] - baseline[k]["average"] for k in common])
            pooled = f"{pooled_mean:+.4f} +- {pooled_se:.4f}"
            outside_diff = mean_se([by_seed[k]["outside"] - baseline[k]["outside"] for k in common])
            outside_vs = f" ({outside_diff[0]:+.4f} +- {outside_diff[1]:.4f})"
        else:
            paired = pooled = "-"
            outside_vs = ""
        per_material = torch.stack([r["per_material"] for r in rs]).mean(0)
        split = f"{float(per_material[metal].mean()):.4f} / {float(per_material[~metal].mean()):.4f}"
        times = [r["seconds"] for r in rs if r["seconds"] is not None]
        step_time = f"{sum(times) / len(times):.3f}" if times else "-"
        mean_of = {key: sum(r[key] for r in rs) / len(rs) for key in (*MAPS, "rerender")}
        checker = [sum(r["checker"][k] for r in rs) / len(rs) for k in range(2)]
        steps = sorted({r["steps"] for r in rs})
        lines.append(f"| {name} | {' '.join(str(k) for k in sorted(by_seed))} ({'/'.join(map(str, steps))} steps) | "
                     f"{step_time} | "
                     + " | ".join(f"{mean_of[m]:.4f}" for m in MAPS)
                     + f" | {avg:.4f} +- {avg_se:.4f} | {pooled} | {paired} | {split} | "
                     f"{sum(r['outside'] for r in rs) / len(rs):.4f}{outside_vs} | "
                     f"{100 * mean_of['rerender']:.1f} % | {checker[0]:.4f} | {checker[1]:.4f} |")
    train = procedural.generate_batch([procedural.train_seed(i) for i in range(MEAN_MAPS_MATERIALS)], base_config.size)
    mean = baselines.mean_maps(train)
    mean_pred = baselines.predict_mean_maps(mean, maps)
    mean_rmse, mean_per_material = map_rmse(mean_pred, maps), per_material_average(mean_pred, maps)
    lines.append(f"| *mean maps, no image ({MEAN_MAPS_MATERIALS} training materials)* | | | "
                 + " | ".join(f"{mean_rmse[m]:.4f}" for m in MAPS) + f" | {mean_rmse['average']:.4f} | | | "
                 f"{float(mean_per_material[metal].mean()):.4f} / "
                 f"{float(mean_per_material[~metal].mean()):.4f} | "
                 f"{map_rmse(baselines.predict_mean_maps(mean, outside), outside)['average']:.4f} | | | |")
    constant = baselines.predict_mean_maps(baselines.best_constant_material(outside), outside)
    lines.append("| *best constant material for the outside set, no image* | | | | | | | | | | | "
                 f"{map_rmse(constant, outside)['average']:.4f} | | | |")
    lines += [""] if not init_rows else [
              "", f"Checkerboard, as the share of the encoded maps' non-constant power at the frequencies of a "
              f"period-2 and a period-{s} pattern (white noise: {3 / (base_config.size ** 2 - 1):.4f} and "
              f"{(s * s - 1) / (base_config.size ** 2 - 1):.4f}); the true maps: {truth_checker[0]:.4f} and "
              f"{truth_checker[1]:.4f}. At initialisation (mean of {args.init_seeds} fresh networks of the "
              "baseline's shape, same inputs):", "",
              f"| upsampler initialisation | stride-2 share | stride-{s} share |", "|---|---|---|"]
    for init, (c2, cs) in init_rows:
        lines.append(f"| {init} | {c2:.4f} | {cs:.4f} |")
    text = "\n".join(lines)
    print(text)
    write_section(ROOT / "BENCHMARKS.md", args.section, text)


if __name__ == "__main__":
    main()
