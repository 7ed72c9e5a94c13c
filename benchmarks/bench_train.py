"""Training throughput and where a step's time goes, and what the paper's schedule would cost here.

Times ``reconstruct.training.Trainer.train_step`` (the step ``svbrdf-train`` runs) for the shipped
config and for variants of it, side by side in one process: the critic on, the paper's crops and
batch (256 x 256, batch 6), and that with NAFNet-width32 (Chen et al. 2022's SIDD model: width 32,
blocks 2-2-4-8, 12 middle, 2-2-2-2; the paper follows Chen et al. without naming a size). The
trainer's own split (data, renderer, network, critic) puts the renderer's backward pass inside
"network", because one ``backward()`` runs both; it is therefore also timed alone, on the same
batch. The last column is the paper's schedule (400,000 iterations, Sec. 4.1) at the measured rate.
Writes the ``<!-- train -->`` section of BENCHMARKS.md.

    python benchmarks/bench_train.py [--steps 6] [--warmup 2] [--threads 2]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import tempfile
import time
from pathlib import Path

import torch
from benchmarks_md import write_section

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from reconstruct import load_model  # noqa: E402
from reconstruct.training import Trainer, load_config  # noqa: E402

PAPER_ITERATIONS = 400_000  # Sec. 4.1: batch 6, 256 x 256 crops of the Deschaintre et al. set
PAPER_BATCH = 6
PAPER_SIZE = 256
NAFNET_WIDTH32 = {"width": 32, "enc_blocks": [2, 2, 4, 8], "middle_blocks": 12, "dec_blocks": [2, 2, 2, 2]}
SPLIT = ("data", "render", "network", "critic")


def settings(shipped) -> list[tuple[str, object]]:
    paper = dataclasses.replace(shipped, size=PAPER_SIZE, batch=PAPER_BATCH)
    return [
        ("shipped config", shipped),
        ("shipped, critic on", dataclasses.replace(shipped, critic=True)),
        (f"shipped network, {PAPER_SIZE}^2 batch {PAPER_BATCH} (paper's crops)", paper),
        (f"NAFNet-width32, {PAPER_SIZE}^2 batch {PAPER_BATCH}",
         dataclasses.replace(paper, network={**paper.network, **NAFNET_WIDTH32})),
    ]


def renderer_backward_seconds(trainer: Trainer, repeats: int) -> float:
    """Seconds of the renderer's backward pass alone, on the trainer's step-0 batch."""
    maps = trainer.batch_materials(0)
    total = 0.0
    for _ in range(repeats):
        image = trainer.render(maps, trainer.pattern(), trainer.setup)
        grad = torch.ones_like(image)
        start = time.perf_counter()
        image.backward(grad)
        total += time.perf_counter() - start
    return total / repeats


def measure(config, steps: int, warmup: int) -> dict:
    trainer = Trainer(config)
    for _ in range(warmup):  # program builds, allocator and caches
        trainer.train_step()
    before = dict(trainer.timing)
    start = time.perf_counter()
    for _ in range(steps):
        trainer.train_step()
    seconds = (time.perf_counter() - start) / steps
    split = {k: (trainer.timing[k] - before[k]) / steps for k in SPLIT}
    learned = trainer.learned
    return {"seconds": seconds, "samples": config.batch / seconds, "split": split,
            "render_backward": renderer_backward_seconds(trainer, 2) if learned else 0.0,
            "parameters": sum(p.numel() for p in trainer.net.parameters())}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config", type=Path, default=ROOT / "configs" / "shipped.toml")
    p.add_argument("--steps", type=int, default=6, help="timed steps per setting")
    p.add_argument("--warmup", type=int, default=2, help="untimed steps first")
    p.add_argument("--threads", type=int, default=2, help="torch threads (PoCL uses every core)")
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    with tempfile.TemporaryDirectory() as tmp:
        shipped = load_config(args.config, {"out": tmp})
        rows = []
        for name, config in settings(shipped):
            r = measure(config, args.steps, args.warmup)
            rows.append((name, r))
            print(f"{name}: {r['seconds']:.3f} s/step, {r['samples']:.1f} samples/s", flush=True)
    load = " ".join(f"{x:.2f}" for x in os.getloadavg())
    lines = ["## Training throughput (`benchmarks/bench_train.py`)", "",
             f"Command: `python benchmarks/bench_train.py --steps {args.steps} --warmup {args.warmup} "
             f"--threads {args.threads}` (config `{os.path.relpath(args.config, ROOT)}`, its pattern kind "
             f"`{shipped.pattern}`, {args.steps} timed steps after {args.warmup}; load average at the end {load}).",
             "",
             "| setting | parameters | s / step | samples / s | data | renderer | network (incl. renderer "
             "backward) | critic | renderer backward alone | paper's 400k iterations |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for name, r in rows:
        s = r["split"]
        days = PAPER_ITERATIONS * r["seconds"] / 86400
        lines.append(f"| {name} | {r['parameters'] / 1e6:.2f} M | {r['seconds']:.3f} | {r['samples']:.1f} | "
                     f"{s['data']:.3f} | {s['render']:.3f} | {s['network']:.3f} | {s['critic']:.3f} | "
                     f"{r['render_backward']:.3f} | {days:.1f} days |")
    shipped_row = rows[0][1]
    renderer_share = (shipped_row["split"]["render"] + shipped_row["render_backward"]) / shipped_row["seconds"]
    trained_steps = int(load_model().info.get("steps", 0))
    pixel_share = trained_steps * shipped.batch * shipped.size ** 2 / (PAPER_ITERATIONS * PAPER_BATCH * PAPER_SIZE ** 2)
    lines += ["", f"The renderer (forward and backward) is {100 * renderer_share:.0f} % of a shipped-config step; "
              f"the rest is the network. The shipped model's {trained_steps} steps of batch {shipped.batch} at "
              f"{shipped.size}^2 are {100 * pixel_share:.2f} % of the training pixels of the paper's schedule."]
    text = "\n".join(lines)
    print(text)
    write_section(ROOT / "BENCHMARKS.md", "train", text)


if __name__ == "__main__":
    main()
