"""A few minutes of ``configs/paper.toml`` on a CUDA GPU: throughput, time split, peak memory and
the projected wall time of the whole schedule (``scripts/gpu_check.sh`` runs it).

    python benchmarks/gpu_check.py                          # paper.toml, up to 100 steps or 4 minutes
    python benchmarks/gpu_check.py --steps 30 --write       # and its section in BENCHMARKS.md
    python benchmarks/gpu_check.py --renderer oracle        # the step with the torch oracle on the GPU

Where no CUDA device exists it prints one line saying so and exits 0 (nothing is measured). It
trains a ``reconstruct.training.Trainer`` directly (no checkpoints, logs or validation), excludes
``--warmup`` steps (cuDNN's autotuning, OpenCL builds, the allocator's growth) and then times the
steps that fit in ``--steps`` and ``--minutes``. The split is the trainer's own ``timing_split``:
host wall time per phase (data, renderer, staging, network, critic); the loss terms' ``.item()``
calls synchronise the GPU inside the network and critic phases, so queued GPU work is charged
to the phase that waits for it. The step's renderer is the config's ``renderer`` (``--renderer``):
the OpenCL op on the host's OpenCL device (PoCL, or the one ``LTCRENDER_DEVICE`` names), staged
across explicitly, or the torch oracle (``ltcrender.torch_ltc.render_torch``) on the GPU. The
materials come from ``--workers`` ``torch.utils.data`` processes (4 by default: a GPU host has the
cores, and the batches are the same for any number).

Then each of the renderer's three paths is timed alone where it exists (:func:`measure_paths`),
forward and backward to the pattern on the step's batch, as a step runs them (:class:`RendererTimer`):
the OpenCL op on the host's PoCL (or CPU) device, staged; the OpenCL op on the first GPU device
pyopencl lists (a child process with ``LTCRENDER_DEVICE`` naming it: the OpenCL device is chosen
once per process), staged too, since the op takes host tensors; and the torch oracle on the
training device. Each one's share of a step is its time over the measured step with the step's own
renderer (timed the same way) swapped for it. A path that does not exist gets a line saying why.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import statistics
import subprocess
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


class RendererTimer:
    """Seconds of one forward and backward to the pattern by ``config`` with ``renderer``, on the step-0
    batch of a :class:`reconstruct.training.Trainer` of it, as ``train_step`` runs them: the pattern
    from its logits, ``Trainer.render`` (the oracle's maps already on the device, where the step
    moves them for its losses anyway), the image to the device, the backward to the logits.
    Synchronised on CUDA. Needs a learned pattern (a fixed one has no gradient)."""

    def __init__(self, config: training.TrainConfig, renderer: str) -> None:
        self.trainer = training.Trainer(dataclasses.replace(config, renderer=renderer, workers=0))
        if not self.trainer.learned:
            raise ValueError(f"pattern {config.pattern!r}: the renderer's backward needs a learned pattern")
        self.device = self.trainer.device
        maps = self.trainer.batches.materials(0)
        self.maps = self.trainer.staging.to_device(maps) if self.trainer.oracle else maps
        g = torch.Generator().manual_seed(0)
        self.weights = torch.rand(maps.shape[0], 3, *maps.shape[2:], generator=g).to(self.device)

    def _sync(self) -> None:
        if self.device.type == "cuda":
            torch.cuda.synchronize(self.device)

    def __call__(self) -> float:
        t = self.trainer
        self._sync()
        start = time.perf_counter()
        image = t.staging.to_device(t.render(self.maps, t.pattern(), t.setup))
        image.backward(self.weights)
        self._sync()
        seconds = time.perf_counter() - start
        t.pattern_module.logits.grad = None
        return seconds

    def close(self) -> None:
        self.trainer.close()


def time_renderer(config: training.TrainConfig, renderer: str, repeats: int, warmup: int = 1) -> list[float]:
    """``repeats`` timed passes of :class:`RendererTimer` after ``warmup`` untimed ones."""
    timer = RendererTimer(config, renderer)
    try:
        for _ in range(warmup):
            timer()
        return [timer() for _ in range(repeats)]
    finally:
        timer.close()


def opencl_devices() -> list[dict]:
    """Every device pyopencl lists: ``name`` (platform / device), ``gpu``, ``host`` (PoCL or a CPU
    device), ``select`` (an ``LTCRENDER_DEVICE`` value that picks it, or None where its name holds
    a colon) and ``device`` (the pyopencl object)."""
    import pyopencl as cl

    found = []
    for p in cl.get_platforms():
        try:
            found += [(p, d) for d in p.get_devices()]
        except cl.LogicError:
            continue
    rows = []
    for p, d in found:
        # LTCRENDER_DEVICE matches a substring of "platform version device" and takes the index-th match
        name = d.name.strip()
        matches = [dd for pp, dd in found if name.lower() in f"{pp.name} {pp.version} {dd.name}".lower()]
        index = next(i for i, dd in enumerate(matches) if dd.int_ptr == d.int_ptr)
        rows.append({"name": f"{p.name.strip()} / {name}", "gpu": bool(d.type & cl.device_type.GPU),
                     "host": "portable computing language" in p.name.lower() or bool(d.type & cl.device_type.CPU),
                     "select": None if ":" in name else f"{name}:{index}", "device": d})
    return rows


def child_times(config: training.TrainConfig, select: str, repeats: int) -> dict:
    """:func:`time_renderer` of the OpenCL path in a child process whose ``LTCRENDER_DEVICE`` is
    ``select``: ``{"device": the runtime's description, "times": [...]}``."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "config.toml"
        path.write_text(dataclasses.replace(config, out=str(Path(tmp) / "run")).to_toml())
        cmd = [sys.executable, __file__, "--render-child", str(path), "--render-repeats", str(repeats)]
        result = subprocess.run(cmd, env={**os.environ, "LTCRENDER_DEVICE": select}, capture_output=True,
                                text=True, timeout=1800)
    if result.returncode:
        raise RuntimeError(f"LTCRENDER_DEVICE={select}: " + (result.stderr.strip().splitlines() or ["failed"])[-1])
    return json.loads(result.stdout.strip().splitlines()[-1])


def measure_paths(config: training.TrainConfig, repeats: int) -> list[dict]:
    """The renderer's three paths (module docstring), each ``{"label", "times"}``, ``times`` None and
    a ``note`` where the path does not exist or failed, ``own`` on the one the step of ``config`` uses:
    the OpenCL op on this process's OpenCL device, then on the host's and the GPU's first device
    where that is another one (in a child process), then the torch oracle."""
    from ltcrender.runtime import get_runtime

    runtime = get_runtime()
    devices = opencl_devices()
    here = next(d for d in devices if d["device"].int_ptr == runtime.device.int_ptr)
    crossing = "staged" if training.resolve_device(config.device).type == "cuda" else "no copies on the CPU"

    def label(device: dict) -> str:
        return f"OpenCL on {'the GPU' if device['gpu'] else 'the host'} ({device['name']}, {crossing})"

    rows = [{"label": label(here), "times": time_renderer(config, "opencl", repeats),
             "own": config.renderer == "opencl"}]
    for kind, missing in (("host", "pyopencl lists no PoCL or CPU device"), ("gpu", "pyopencl lists no GPU device")):
        if here[kind]:
            continue  # timed above
        device = next((d for d in devices if d[kind]), None)
        if device is None:
            rows.append({"label": f"OpenCL on {'the GPU' if kind == 'gpu' else 'the host'}", "times": None,
                         "note": missing})
        elif device["select"] is None:
            rows.append({"label": label(device), "times": None,
                         "note": "its name holds a colon, which LTCRENDER_DEVICE cannot name"})
        else:
            try:
                times = child_times(config, device["select"], repeats)["times"]
                rows.append({"label": label(device), "times": times})
            except (RuntimeError, subprocess.TimeoutExpired) as exc:
                rows.append({"label": label(device), "times": None, "note": str(exc)})
    rows.append({"label": f"torch oracle on {training.resolve_device(config.device)}",
                 "times": time_renderer(config, "oracle", repeats), "own": config.renderer == "oracle"})
    return rows


def paths_report(rows: list[dict], figures: dict) -> str:
    """Lines of :func:`measure_paths`' rows, each path's share of a step of :func:`measure`'s
    ``figures`` with the step's own renderer (the ``own`` row, timed the same way) swapped for it."""
    own = next(r for r in rows if r.get("own"))
    per_step, own_seconds = figures["seconds_per_step"], statistics.median(own["times"])
    count = max(len(r["times"]) for r in rows if r["times"])
    lines = [f"renderer paths, forward + backward to the pattern on the step's batch (median of {count}); "
             "share of a step: the path over the measured step with its own renderer swapped for it:"]
    shares = {}
    for r in rows:
        if r["times"] is None:
            lines.append(f"  {r['label']}: not timed ({r['note']})")
            continue
        t = statistics.median(r["times"])
        shares[r["label"]] = 100 * t / (per_step - own_seconds + t)
        lines.append(f"  {r['label']}: {t:.4f} s ({min(r['times']):.4f} to {max(r['times']):.4f}), "
                     f"{shares[r['label']]:.1f} % of a step" + ("  <- the step's renderer" if r is own else ""))
    best = min(shares, key=shares.get)
    lines.append(f"fastest renderer path: {best}, {shares[best]:.1f} % of a step (issue 17 target <= 15 %)")
    return "\n".join(lines)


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
            "amp": config.amp, "renderer": config.renderer,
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
        f"device: {figures['device']}" + (" (bf16 autocast)" if figures["amp"] else "")
        + f", renderer {figures['renderer']}",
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
    p.add_argument("--renderer", choices=training.RENDERERS, help="the step's renderer (the config's otherwise)")
    p.add_argument("--render-repeats", type=int, default=5,
                   help="timed passes of each renderer path (default 5; 0: the paths are not timed)")
    p.add_argument("--write", action="store_true", help="write the report into BENCHMARKS.md")
    p.add_argument("--render-child", help=argparse.SUPPRESS)  # a config file: time its OpenCL path, print JSON
    args = p.parse_args(argv)
    if args.steps < 1 or args.warmup < 0 or args.minutes <= 0 or args.workers < 0 or args.render_repeats < 0:
        p.error("--steps must be >= 1, --warmup >= 0, --minutes > 0, --workers >= 0 and --render-repeats >= 0")
    if args.render_child:
        from ltcrender.runtime import get_runtime

        times = time_renderer(training.load_config(args.render_child), "opencl", max(args.render_repeats, 1))
        print(json.dumps({"device": get_runtime().description, "times": times}))
        return 0
    if not torch.cuda.is_available():
        print(NO_GPU_LINE)
        return 0
    with tempfile.TemporaryDirectory() as out:
        overrides = {"out": out, "device": args.device, "workers": args.workers, "renderer": args.renderer}
        if args.amp:
            overrides["amp"] = True
        config = training.load_config(args.config, overrides)
        figures = measure(config, args.steps, args.warmup, args.minutes)
        report = format_report(figures)
        print(report, flush=True)
        if args.render_repeats:
            paths = paths_report(measure_paths(config, args.render_repeats), figures)
            print(paths)
            report += "\n" + paths
    if args.write:
        from benchmarks_md import write_section

        write_section(ROOT / "BENCHMARKS.md", "gpu_check",
                      f"## GPU check (`scripts/gpu_check.sh`, {Path(args.config).name})\n\n```\n{report}\n```")
    return 0


if __name__ == "__main__":
    sys.exit(main())
