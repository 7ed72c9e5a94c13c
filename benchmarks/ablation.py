"""The paper's Table 2 ablation: the same network trained under each light pattern.

One run per pattern of ``patterns.ABLATION_PATTERNS`` (learned, constant, linear light, step
edge, point light, hand-picked RGB), identical otherwise (``configs/ablation.toml``: network,
steps, data, seed). Runs are ``svbrdf-train ... --resume`` subprocesses, ``--parallel`` at a time,
each on one core (two one-core runs do 1.6x the work of one two-core run here); a finished run is
not trained again, an interrupted one resumes from its checkpoint. Each model is then scored on
held-out procedural materials rendered by the *exact* renderer under its own pattern (the point
light by the point-light renderer), as ``bench_model.py`` does, and on online (LTC) inputs.

``--seeds`` repeats every run under other seeds (``svbrdf-train --seed``: other initial weights
and image noise, the same training batches); the config's seed trains in ``OUT/<pattern>``, another
seed S in ``OUT/seedS/<pattern>``. The table then holds each pattern's mean over the seeds and its
spread, and the target is judged on the means: one seed's ranking of close patterns is noise.

Writes ``OUT/ablation.csv`` (a row per seed and pattern), ``OUT/ablation.png`` (each pattern, one
material's input and predicted maps under it, the first seed) and the ``<!-- ablation -->``
section of BENCHMARKS.md.

    python benchmarks/ablation.py [--config configs/ablation.toml] [--out runs/ablation] [--seeds 0 1 2]
    python benchmarks/ablation.py --score runs/ablation_experiments/learned_grid32   # one run's scores
"""

from __future__ import annotations

import argparse
import csv
import os
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import torch
from bench_model import capture_identity, exact_inputs, relight_rmse
from benchmarks_md import write_section

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from reconstruct import baselines, load_model, patterns, procedural  # noqa: E402
from reconstruct.encoding import MAP_SLICES, encode_svbrdf, linear_to_srgb  # noqa: E402
from reconstruct.evaluation import predict_batched, render_images  # noqa: E402
from reconstruct.imageio import write_exr, write_png  # noqa: E402
from reconstruct.metrics import map_rmse  # noqa: E402
from reconstruct.training import load_config  # noqa: E402
from svbrdf_base.errors import InputError  # noqa: E402

PICKED_FILE = "picked_pattern.exr"
LABELS = {"learned": "learned", "constant": "constant", "linear": "linear light", "step": "step edge",
          "point": "point light", "picked": "hand-picked"}
FIGURE_TILE = 128
TRAIN_WALL_FILE = "train_wall_seconds.txt"
PROBE_MATERIALS = 512  # training materials the mean maps and the linear probes are fitted on


def pattern_argument(name: str, out: Path, size: int) -> str:
    """The ``--pattern`` value of a run; the hand-picked pattern is written once as linear EXR."""
    if name != "picked":
        return name
    path = out / PICKED_FILE
    if not path.exists():
        pattern = patterns.hand_picked_pattern(size)
        write_exr(path, {c: pattern[i].numpy() for i, c in enumerate("RGB")})
    return f"picked:{path}"


def run_folder(out: Path, name: str, seed: int, config_seed: int) -> Path:
    return out / name if seed == config_seed else out / f"seed{seed}" / name


def finished_steps(run: Path) -> int:
    """Steps of the run's exported model, 0 when it has none yet. svbrdf-train writes model.pt
    atomically, so one that is there is complete: one that does not load stops the ablation
    (training it again would silently throw its run away)."""
    path = run / "model.pt"
    if not path.exists():
        return 0
    try:
        model = load_model(path)
    except InputError as exc:
        raise SystemExit(f"ablation: {exc}; delete the file to train that run again") from exc
    return int(model.info.get("steps", 0))


def train_all(args: argparse.Namespace, config) -> float:
    """Train (or resume) every (seed, pattern) run that has not reached the config's steps, seed by
    seed; returns the wall time."""
    env = dict(os.environ, POCL_MAX_PTHREAD_COUNT="1", OMP_NUM_THREADS="1")
    queue = [(n, s, run_folder(args.out, n, s, config.seed)) for s in args.seeds for n in patterns.ABLATION_PATTERNS]
    queue = [item for item in queue if finished_steps(item[2]) < config.steps]
    running: list[tuple[str, Path, subprocess.Popen]] = []
    start = time.perf_counter()
    while queue or running:
        while queue and len(running) < args.parallel:
            name, seed, run = queue.pop(0)
            run.mkdir(parents=True, exist_ok=True)
            cmd = [sys.executable, "-m", "cli.svbrdf_train", "--config", str(args.config), "--out", str(run),
                   "--pattern", pattern_argument(name, args.out, config.pattern_size), "--seed", str(seed), "--resume"]
            log = open(run / "train.log", "a")
            log.write(f"\n$ {' '.join(cmd)}\n")
            log.flush()
            proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT)
            running.append((f"{name} seed {seed}", run, proc))
            print(f"training {name} seed {seed} -> {run}", flush=True)
        time.sleep(5)
        for item in list(running):
            label, run, proc = item
            if proc.poll() is not None:
                running.remove(item)
                if proc.returncode:
                    raise SystemExit(f"ablation: training {label} failed (exit {proc.returncode}), "
                                     f"see {run / 'train.log'}")
                print(f"finished {label} ({time.perf_counter() - start:.0f} s)", flush=True)
    return time.perf_counter() - start


def probe_rmse(model, train_maps: torch.Tensor, exact: torch.Tensor, maps: torch.Tensor,
               fitted: dict[bytes, torch.Tensor]) -> float:
    """Average map RMSE on the held-out ``exact`` inputs of the per-pixel linear probe fitted on
    ``train_maps`` rendered online under the model's pattern (reconstruct/baselines.py). A fixed
    pattern's probe is the same for every seed, so ``fitted`` keeps the weights by pattern."""
    pattern, kind, setup = capture_identity(model)
    key = pattern + repr((kind, setup)).encode()
    if key not in fitted:
        train_images = render_images(train_maps, model.pattern, model.setup, "ltc", kind=model.pattern_kind)
        fitted[key] = baselines.fit_probe(train_images, train_maps)
    return map_rmse(baselines.predict_probe(fitted[key], exact), maps)["average"]


def evaluate_run(name: str, run: Path, maps: torch.Tensor, seeds: list[int], cache: Path,
                 train_maps: torch.Tensor, fitted_probes: dict[bytes, torch.Tensor]) -> dict:
    """One run's scores (floats) and, under ``_`` keys, its pattern, inputs and predictions."""
    model = load_model(run / "model.pt")
    exact, _ = exact_inputs(model, maps, seeds, cache)
    online = render_images(maps, model.pattern, model.setup, "ltc", kind=model.pattern_kind)
    pred = predict_batched(model, exact)
    m = map_rmse(pred, maps)
    probe = probe_rmse(model, train_maps, exact, maps, fitted_probes)
    online_avg = map_rmse(predict_batched(model, online), maps)["average"]
    validation = list(csv.DictReader(open(run / "validation.csv")))
    per_material = torch.tensor([map_rmse(pred[i:i + 1], maps[i:i + 1])["average"] for i in range(len(maps))],
                                dtype=torch.float64)
    return {"pattern": name, **{k: m[k] for k in ("normal", "diffuse", "roughness", "specular", "average")},
            "relit": relight_rmse(pred, maps, model.setup), "online_average": online_avg, "probe_average": probe,
            "validation_average": float(validation[-1]["average"]) if validation else float("nan"),
            "steps": int(model.info.get("steps", 0)),
            "_per_material": per_material, "_pattern": model.pattern, "_input": exact, "_pred": pred,
            "_kind": model.pattern_kind}


def _tile(chw: torch.Tensor) -> np.ndarray:
    img = chw.expand(3, -1, -1).permute(1, 2, 0).clamp(0, 1).numpy()
    img = cv2.resize(img, (FIGURE_TILE, FIGURE_TILE), interpolation=cv2.INTER_AREA if img.shape[0] > FIGURE_TILE
                     else cv2.INTER_NEAREST)
    return img


def _text(width: int, text: str, height: int = 20) -> np.ndarray:
    strip = np.full((height, width, 3), 255, np.uint8)
    cv2.putText(strip, text, (4, height - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    return strip.astype(np.float32) / 255


def figure(rows: list[dict], maps: torch.Tensor, index: int, path: Path) -> None:
    """A row per pattern: pattern | input (sRGB, scaled to its 99th percentile) | predicted maps;
    the first row holds the ground truth."""
    columns = ("pattern", "input", "normal", "diffuse", "roughness", "specular")
    width = len(columns) * FIGURE_TILE
    blank = np.ones((FIGURE_TILE, FIGURE_TILE, 3), np.float32)
    gt = encode_svbrdf(maps[index:index + 1])[0]
    parts = [np.concatenate([_text(FIGURE_TILE, c) for c in columns], axis=1), _text(width, "ground truth"),
             np.concatenate([blank, blank] + [_tile(gt[sl]) for sl in MAP_SLICES.values()], axis=1)]
    for r in rows:
        image = r["_input"][index]
        image = image / max(float(torch.quantile(image.flatten(), 0.99)), 1e-8)
        pattern = r["_pattern"] if r["_kind"] != "point" else torch.zeros_like(r["_pattern"])
        if r["_kind"] == "point":  # a dot where the point light is
            s = pattern.shape[-1]
            pattern[:, s // 2 - s // 32:s // 2 + s // 32, s // 2 - s // 32:s // 2 + s // 32] = 1
        pred = encode_svbrdf(r["_pred"][index:index + 1])[0]
        parts.append(_text(width, f"{LABELS[r['pattern']]}: average map RMSE {r['average']:.4f}"))
        parts.append(np.concatenate([_tile(linear_to_srgb(pattern)), _tile(linear_to_srgb(image.clamp(0, 1)))]
                                    + [_tile(pred[sl]) for sl in MAP_SLICES.values()], axis=1))
    write_png(path, np.concatenate(parts, axis=0), bits=8)


SCORES = ("normal", "diffuse", "roughness", "specular", "average", "relit", "online_average", "probe_average",
          "validation_average")


def seed_means(rows: list[dict]) -> list[dict]:
    """Per pattern, in ABLATION_PATTERNS order: every score averaged over the seeds, the per-seed
    averages and their spread (largest minus smallest)."""
    means = []
    for name in patterns.ABLATION_PATTERNS:
        runs = [r for r in rows if r["pattern"] == name]
        averages = [r["average"] for r in runs]
        means.append({"pattern": name, **{k: float(np.mean([r[k] for r in runs])) for k in SCORES},
                      "per_seed": averages, "spread": max(averages) - min(averages)})
    return means


def paired_differences(rows: list[dict]) -> dict[str, torch.Tensor]:
    """Per fixed pattern: for each held-out material, its average map RMSE minus the learned
    pattern's, both averaged over the seeds (positive: the learned pattern is better there)."""
    def per_material(name: str) -> torch.Tensor:
        return torch.stack([r["_per_material"] for r in rows if r["pattern"] == name]).mean(0)

    learned = per_material("learned")
    return {n: per_material(n) - learned for n in patterns.ABLATION_PATTERNS if n != "learned"}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config", type=Path, default=ROOT / "configs" / "ablation.toml")
    p.add_argument("--out", type=Path, default=ROOT / "runs" / "ablation")
    p.add_argument("--seeds", type=int, nargs="+", help="training seeds (default: the config's)")
    p.add_argument("--parallel", type=int, default=2, help="runs trained at once, one core each")
    p.add_argument("--count", type=int, default=48, help="held-out materials")
    p.add_argument("--figure-index", type=int, default=0, help="held-out material shown in the figure")
    p.add_argument("--cache", type=Path, default=Path("/tmp/bench_cache"))
    p.add_argument("--evaluate-only", action="store_true", help="score the runs as they are")
    p.add_argument("--score", type=Path, metavar="RUN",
                   help="only print the scores of one finished run folder (an experiment beside the table)")
    args = p.parse_args()
    args.out = args.out.resolve()
    config = load_config(args.config)
    args.seeds = list(dict.fromkeys(args.seeds or [config.seed]))
    seeds = procedural.test_seeds(args.count)
    # a run scored alone is scored at its own size, which need not be the config's
    size = int(load_model(args.score / "model.pt").info.get("size", config.size)) if args.score else config.size
    maps = procedural.generate_batch(seeds, size)
    train_maps = procedural.generate_batch([procedural.train_seed(i) for i in range(PROBE_MATERIALS)], size)
    if args.score:
        row = evaluate_run(args.score.name, args.score, maps, seeds, args.cache, train_maps, {})
        print(", ".join(f"{k} {v:.5f}" if isinstance(v, float) else f"{k} {v}"
                        for k, v in row.items() if not k.startswith("_")))
        return
    wall_file = args.out / TRAIN_WALL_FILE  # so that --evaluate-only still reports the training time
    if not args.evaluate_only:
        wall_file.write_text(f"{train_all(args, config):.1f}\n")
    train_seconds = float(wall_file.read_text()) if wall_file.exists() else float("nan")
    start = time.perf_counter()
    rows, fitted_probes = [], {}
    for seed in args.seeds:
        for n in patterns.ABLATION_PATTERNS:
            row = evaluate_run(n, run_folder(args.out, n, seed, config.seed), maps, seeds, args.cache, train_maps,
                               fitted_probes)
            rows.append({"seed": seed, **row})
            print(f"scored {n} seed {seed}: average {row['average']:.4f}", flush=True)
    mean_row = map_rmse(baselines.predict_mean_maps(baselines.mean_maps(train_maps), maps), maps)
    eval_seconds = time.perf_counter() - start
    fields = ["seed", "pattern", "steps", *SCORES]
    with open(args.out / "ablation.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(fields)
        for r in rows:
            w.writerow([r[k] if isinstance(r[k], (str, int)) else f"{r[k]:.5f}" for k in fields])
    figure([r for r in rows if r["seed"] == args.seeds[0]], maps, args.figure_index, args.out / "ablation.png")
    means = seed_means(rows)
    best = min(means, key=lambda r: r["average"])
    wins = sum(min((r for r in rows if r["seed"] == s), key=lambda r: r["average"])["pattern"] == "learned"
               for s in args.seeds)
    rel = os.path.relpath(args.out, ROOT)
    seed_text = " ".join(map(str, args.seeds))
    over = f"mean over seeds {seed_text}" if len(args.seeds) > 1 else f"seed {args.seeds[0]}"
    lines = ["## Table 2 ablation: light patterns (`benchmarks/ablation.py`)", "",
             f"- command: `python benchmarks/ablation.py --out {rel} --count {args.count}"
             + (f" --seeds {seed_text}" if args.seeds != [config.seed] else "") + "` "
             f"(config `{os.path.relpath(args.config, ROOT)}`: "
             f"{config.steps} steps, batch {config.batch}, {config.size} x {config.size} maps, "
             f"{config.pattern_size}^2 pattern, critic {'on' if config.critic else 'off'}, "
             f"learning rates {config.lr_schedule}"
             + (f" from step {config.lr_decay_from}" if config.lr_schedule == "cosine" else "")
             + f", learned pattern parametrisation {config.pattern_parametrization}"
             + (f" on a {config.pattern_grid}^2 logit grid" if config.pattern_grid else "") + ")",
             f"- training seeds {seed_text} (initial weights and image noise; the training batches are the same "
             f"materials for every seed); every figure below is the {over}",
             f"- training wall time, last training invocation: {train_seconds / 60:.1f} min "
             f"({args.parallel} runs at once, one core each); evaluation {eval_seconds:.0f} s",
             f"- scored on {len(seeds)} held-out procedural materials (seeds {seeds[0]}..{seeds[-1]}), inputs "
             "rendered by the exact renderer under each model's own pattern (point light: the point-light "
             "renderer); maps encoded as stored images; re-render RMSE under 3 novel point lights",
             f"- reference predictors fitted on {PROBE_MATERIALS} training materials (reconstruct/baselines.py): "
             "the image-free mean maps, and per pattern a per-pixel linear least-squares probe of the image "
             "(online renders for fitting, the same exact inputs for scoring); a network near the mean maps "
             "has learned little beyond per-material averages", "",
             "| pattern | normal | diffuse | roughness | specular | average | re-render | average, LTC inputs "
             "| linear probe, average |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in means:
        avg = f"**{r['average']:.4f}**" if r is best else f"{r['average']:.4f}"
        lines.append(f"| {LABELS[r['pattern']]} | {r['normal']:.4f} | {r['diffuse']:.4f} | {r['roughness']:.4f} | "
                     f"{r['specular']:.4f} | {avg} | {r['relit']:.4f} | {r['online_average']:.4f} | "
                     f"{r['probe_average']:.4f} |")
    lines.append(f"| *mean maps, no image* | {mean_row['normal']:.4f} | {mean_row['diffuse']:.4f} | "
                 f"{mean_row['roughness']:.4f} | {mean_row['specular']:.4f} | {mean_row['average']:.4f} | | | |")
    if len(args.seeds) > 1:
        lines += ["", "Average map RMSE per seed:", "",
                  "| pattern | " + " | ".join(f"seed {s}" for s in args.seeds) + " | mean | spread (max - min) |",
                  "|---|" + "---|" * (len(args.seeds) + 2)]
        for r in means:
            lines.append(f"| {LABELS[r['pattern']]} | " + " | ".join(f"{a:.4f}" for a in r["per_seed"])
                         + f" | {r['average']:.4f} | {r['spread']:.4f} |")
    differences = paired_differences(rows)
    lines += ["", "Paired per material (each held-out material's average map RMSE under a fixed pattern minus "
              f"under the learned one, {over}; positive favours the learned pattern; s.e. is the standard error "
              f"over the {len(seeds)} materials):", "",
              "| fixed pattern | mean difference | s.e. | mean / s.e. | materials where learned is better |",
              "|---|---|---|---|---|"]
    for name, d in differences.items():
        se = float(d.std() / len(d) ** 0.5)
        lines.append(f"| {LABELS[name]} | {float(d.mean()):+.4f} | {se:.4f} | {float(d.mean()) / se:+.1f} | "
                     f"{int((d > 0).sum())} of {len(d)} |")
    verdict = "PASS" if best["pattern"] == "learned" else "FAIL"
    lines += ["", f"Lowest average map RMSE ({over}): {LABELS[best['pattern']]} (target: the learned pattern): "
              f"**{verdict}**; the learned pattern is the lowest on {wins} of {len(args.seeds)} seeds alone.",
              f"Figure: `{rel}/ablation.png` (seed {args.seeds[0]}, held-out material {seeds[args.figure_index]}); "
              f"per-run configs, logs, validation curves and patterns under `{rel}/<pattern>/` and "
              f"`{rel}/seed<S>/<pattern>/` (checkpoints and models are not committed: about 20 MB a run)."]
    text = "\n".join(lines)
    print(text)
    write_section(ROOT / "BENCHMARKS.md", "ablation", text)


if __name__ == "__main__":
    main()
