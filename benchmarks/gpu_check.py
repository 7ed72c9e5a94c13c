"""A few minutes of ``configs/paper.toml`` on a CUDA GPU: throughput, time split, peak memory and
the projected wall time of the whole schedule (``scripts/gpu_check.sh`` runs it).

    python benchmarks/gpu_check.py                          # paper.toml, up to 100 steps or 4 minutes
    python benchmarks/gpu_check.py --steps 30 --write       # and its section in BENCHMARKS.md

Where no CUDA device exists it prints one line saying so and exits 0 (nothing is measured). It
trains a ``reconstruct.training.Trainer`` directly (no checkpoints, logs or validation), excludes
``--warmup`` steps (cuDNN's autotuning, OpenCL builds, the allocator's growth) and then times the
steps that fit in ``--steps`` and ``--minutes``. The split is the trainer's own ``timing_split``:
host wall time per phase (data, renderer, staging, network, critic); the loss terms' ``.item()``
calls synchronise the GPU inside the network and critic phases, so queued GPU work is charged
to the phase that waits for it. The renderer is the OpenCL op on the host's OpenCL device (PoCL, or
the one ``LTCRENDER_DEVICE`` names, e.g. the GPU's vendor ICD), staged across explicitly; the
torch oracle (``ltcrender.torch_ltc.render_torch``) makes its tensors on the pattern's device, but
the trainer has no setting that renders with it yet, so it is not timed here. The materials come
from ``--workers`` ``torch.utils.data`` processes (4 by default: a GPU host has the cores, and the
batches are the same for any number).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from reconstruct import training  # noqa: E402

PHASES = ("data", "render", "staging", "network", "critic")
NO_GPU_LINE = "gpu_check: no CUDA GPU on this machine (torch.cuda.is_available() is false); nothing measured"


def measure(config: training.TrainConfig, steps: int, warmup: int = 5, minutes: float = 4.0) -> dict:
    """Train ``warmup`` untimed steps, then up to ``steps`` timed ones (stopping after ``minutes``);
    returns the figures :func:`format_report` prints. Runs on whatever device ``config`` resolves to."""
    trainer = training.Trainer(config)
    cuda = trainer.device.type == "cuda"
    try:
        for _ in range(warmup):
            trainer.train_step()
        if cuda:
            torch.cuda.synchronize(trainer.device)
            torch.cuda.reset_peak_memory_stats(trainer.device)
        before = dict(trainer.timing)
        start = time.perf_counter()
        done = 0
        while done < steps and time.perf_counter() - start < 60 * minutes:
            trainer.train_step()
            done += 1
        if cuda:
            torch.cuda.synchronize(trainer.device)
        seconds = time.perf_counter() - start
        split = {k: (trainer.timing[k] - before[k]) / done for k in PHASES}
        per_step = seconds / done
        return {
            "device": torch.cuda.get_device_name(trainer.device) if cuda else "CPU",
            "steps": done, "warmup": warmup, "batch": config.batch, "size": config.size,
            "seconds": seconds, "seconds_per_step": per_step, "samples_per_second": config.batch / per_step,
            "split": split,
            "peak_gpu_bytes": torch.cuda.max_memory_allocated(trainer.device) if cuda else None,
            "schedule_steps": config.steps, "projected_seconds": per_step * config.steps,
            "amp": config.amp,
        }
    finally:
        trainer.close()


def _duration(seconds: float) -> str:
    if seconds >= 2 * 86400:
        return f"{seconds / 86400:.1f} days"
    if seconds >= 2 * 3600:
        return f"{seconds / 3600:.1f} hours"
    return f"{seconds / 60:.1f} minutes"


def format_report(figures: dict) -> str:
    """The figures of :func:`measure` as the lines the check prints (also its BENCHMARKS.md section)."""
    per_step = figures["seconds_per_step"]
    split = figures["split"]
    lines = [
        f"device: {figures['device']}" + (" (bf16 autocast)" if figures["amp"] else ""),
        f"{figures['steps']} steps timed after {figures['warmup']} warm-up steps, batch {figures['batch']} "
        f"at {figures['size']}^2: {figures['samples_per_second']:.2f} samples/s, {per_step:.3f} s/step",
        "time split per step: " + ", ".join(
            f"{k} {split[k]:.4f} s ({100 * split[k] / per_step:.1f} %)" for k in PHASES),
        "peak GPU memory: " + (f"{figures['peak_gpu_bytes'] / 2 ** 30:.2f} GiB (torch.cuda.max_memory_allocated)"
                               if figures["peak_gpu_bytes"] is not None else "n/a (not a CUDA run)"),
        f"projected wall time of {figures['schedule_steps']} steps: {_duration(figures['projected_seconds'])} "
        "on one such device",
        f"issue 17 targets: renderer + staging {100 * (split['render'] + split['staging']) / per_step:.1f} % of a "
        f"step (target <= 15 %), data wait {100 * split['data'] / per_step:.1f} % (target <= 5 %)",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--config", default=str(ROOT / "configs" / "paper.toml"))
    p.add_argument("--steps", type=int, default=100, help="timed steps at most (default 100)")
    p.add_argument("--warmup", type=int, default=5, help="untimed steps first (default 5)")
    p.add_argument("--minutes", type=float, default=4.0, help="stop the timed steps after this long (default 4)")
    p.add_argument("--device", default="cuda", help="cuda or cuda:N (default cuda)")
    p.add_argument("--amp", action="store_true", help="bf16 autocast (the config's amp otherwise)")
    p.add_argument("--workers", "--data-workers", dest="workers", type=int, default=4,
                   help="data worker processes (default 4; the batches are the same for any number)")
    p.add_argument("--write", action="store_true", help="write the report into BENCHMARKS.md")
    args = p.parse_args(argv)
    if args.steps < 1 or args.warmup < 0 or args.minutes <= 0 or args.workers < 0:
        p.error("--steps must be >= 1, --warmup >= 0, --minutes > 0 and --workers >= 0")
    if not torch.cuda.is_available():
        print(NO_GPU_LINE)
        return 0
    with tempfile.TemporaryDirectory() as out:
        overrides = {"out": out, "device": args.device, "workers": args.workers}
        if args.amp:
            overrides["amp"] = True
        config = training.load_config(args.config, overrides)
        figures = measure(config, args.steps, args.warmup, args.minutes)
    report = format_report(figures)
    print(report)
    if args.write:
        from benchmarks_md import write_section

        write_section(ROOT / "BENCHMARKS.md", "gpu_check",
                      f"## GPU check (`scripts/gpu_check.sh`, {Path(args.config).name})\n\n```\n{report}\n```")
    return 0


if __name__ == "__main__":
    sys.exit(main())
