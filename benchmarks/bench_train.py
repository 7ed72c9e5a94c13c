"""Training throughput and where a step's time goes, and what the paper's schedule would cost here.

Times ``reconstruct.training.Trainer.train_step`` (the step ``svbrdf-train`` runs) for the shipped
config and for variants of it, side by side in one process: the critic on, the paper's crops and
batch (256 x 256, batch 6), and that with NAFNet-width32 (Chen et al. 2022's SIDD model: width 32,
blocks 2-2-4-8, 12 middle, 2-2-2-2; the paper follows Chen et al. without naming a size). The
trainer's own split (data, renderer, network, critic) puts the renderer's backward pass inside
"network", because one ``backward()`` runs both; it is therefore also timed alone, on the same
batch. The last column is the paper's schedule (400,000 iterations, Sec. 4.1) at the measured rate.

The throughput levers of ``svbrdf-train`` (``threads``, ``channels_last``, ``compile``,
``workers``; none changes what a step computes) are timed side by side at the shipped config:
one trainer per combination, all built first, then ``--rounds`` rounds in which each trainer runs
a block of ``--block`` consecutive steps, timing all but the first of each block (whose batch a
data worker made while another trainer ran). Interleaving puts every variant under the same
background load, which on this shared machine moves single timings by a factor of several; the
table holds the median step. ``torch.compile``'s first step (compilation) is timed apart.
OpenMP's wait policy (``OMP_WAIT_POLICY``, read when torch loads) and the thread count are compared
across processes instead: ``--omp-rounds`` rounds, each starting one child process per variant.
Writes the ``<!-- train -->`` and ``<!-- train-levers -->`` sections of BENCHMARKS.md.

``--part compare --other PATH`` times the shipped config's step in two checkouts side by side (e.g.
a ``git worktree`` of an older commit against this one, ``--this PATH`` to name another): each of
``--rounds`` rounds starts one child process per checkout and thread count of
``--compare-threads``, in rotating order, each running the same code (:data:`COMPARE_CHILD`)
against its checkout's modules: ``--warmup`` untimed steps, then ``--block`` timed ones, with
their losses (equal losses say both checkouts computed the same steps). ``--control PATH``, a
second checkout of ``--other``'s commit, is timed the same way: its ratio to ``--other`` is what
the machine's noise alone gives. It reports the median step per checkout and the median of the
per-round ratios, and writes the ``<!-- train-compare -->`` section.

``--part renderers`` times the trainer's two renderers (``renderer = "opencl"`` and ``"oracle"``) at
the shipped config side by side: one trainer each, then ``--rounds`` rounds in which each runs its
renderer's forward and backward to the pattern on the step-0 batch (``gpu_check.RendererTimer``,
the pass a step runs) and then ``--block`` training steps, in alternating order. It reports the
median pass, the median of the rounds' oracle / OpenCL ratios and the median step of each, and
writes the ``<!-- train-renderers -->`` section.

    python benchmarks/bench_train.py [--steps 6] [--warmup 2] [--threads 2] [--rounds 4] [--block 3]
    python benchmarks/bench_train.py --part levers      # the levers' table alone
    python benchmarks/bench_train.py --part renderers --rounds 3 --block 1
    git worktree add /tmp/old SHA && git worktree add /tmp/old2 SHA
    python benchmarks/bench_train.py --part compare --other /tmp/old --control /tmp/old2
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import statistics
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
# Combinations of the throughput levers timed side by side in one process (the first is the
# shipped config as is: threads = 2).
LEVERS = [
    ("shipped config (levers off)", {}),
    ("threads 1", {"threads": 1}),
    ("channels_last", {"channels_last": True}),
    ("threads 1, channels_last", {"threads": 1, "channels_last": True}),
    ("threads 1, channels_last, workers 1", {"threads": 1, "channels_last": True, "workers": 1}),
    ("threads 1, channels_last, compile", {"threads": 1, "channels_last": True, "compile": True}),
    ("threads 1, channels_last, compile, workers 1",
     {"threads": 1, "channels_last": True, "compile": True, "workers": 1}),
]
# OpenMP's wait policy is read when torch loads, so it is compared across processes: each round
# starts one child per variant (environment, config changes), alternately.
OMP_VARIANTS = [
    ("threads 2, OpenMP default (shipped as is)", {}, {}),
    ("threads 2, OMP_WAIT_POLICY=PASSIVE", {"OMP_WAIT_POLICY": "PASSIVE"}, {}),
    ("threads 1", {}, {"threads": 1}),
    ("threads 2, OMP_WAIT_POLICY=PASSIVE, channels_last", {"OMP_WAIT_POLICY": "PASSIVE"}, {"channels_last": True}),
    ("threads 1, channels_last", {}, {"threads": 1, "channels_last": True}),
]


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


def measure_levers(shipped, threads: int, rounds: int, block: int, warmup: int) -> list[tuple[str, dict]]:
    """Median seconds per step of each combination of ``LEVERS``, interleaved (module docstring)."""
    trainers = []
    for name, changes in LEVERS:
        config = dataclasses.replace(shipped, **{**changes, "out": os.path.join(shipped.out, f"lever{len(trainers)}")})
        torch.set_num_threads(config.threads or threads)
        trainer = Trainer(config)
        start = time.perf_counter()
        trainer.train_step()  # compilation, the data workers' start, program builds
        first = time.perf_counter() - start
        for _ in range(warmup):
            trainer.train_step()
        trainers.append((name, config, trainer, first))
        print(f"{name}: first step {first:.1f} s", flush=True)
    times: dict[str, list[float]] = {name: [] for name, *_ in trainers}
    try:
        for _ in range(rounds):
            for name, config, trainer, _ in trainers:
                torch.set_num_threads(config.threads or threads)
                for k in range(block):
                    start = time.perf_counter()
                    trainer.train_step()
                    if k:
                        times[name].append(time.perf_counter() - start)
    finally:
        for _, _, trainer, _ in trainers:
            trainer.close()
        torch.set_num_threads(threads)
    rows = []
    for name, config, _, first in trainers:
        seconds = statistics.median(times[name])
        rows.append((name, {"seconds": seconds, "samples": config.batch / seconds, "first": first,
                            "spread": (min(times[name]), max(times[name])), "count": len(times[name])}))
    return rows


def child_steps(config, block: int, warmup: int, threads: int) -> list[float]:
    """Seconds of ``block`` steps after ``warmup + 1`` untimed ones (a child of :func:`measure_omp`)."""
    torch.set_num_threads(config.threads or threads)
    trainer = Trainer(config)
    try:
        for _ in range(warmup + 1):
            trainer.train_step()
        times = []
        for _ in range(block):
            start = time.perf_counter()
            trainer.train_step()
            times.append(time.perf_counter() - start)
    finally:
        trainer.close()
    return times


def measure_omp(args, rounds: int) -> list[tuple[str, dict]]:
    """Median step of each of ``OMP_VARIANTS``, a child process per variant and round, alternately."""
    import json
    import subprocess

    times: dict[str, list[float]] = {name: [] for name, *_ in OMP_VARIANTS}
    for _ in range(rounds):
        for name, env, changes in OMP_VARIANTS:
            cmd = [sys.executable, __file__, "--config", str(args.config), "--block", str(args.block),
                   "--warmup", str(args.warmup), "--threads", str(args.threads), "--child", json.dumps(changes)]
            out = subprocess.run(cmd, env={**os.environ, **env}, capture_output=True, text=True, check=True).stdout
            times[name] += json.loads(out.strip().splitlines()[-1])
            print(f"{name}: {statistics.median(times[name]):.3f} s/step so far", flush=True)
    return [(name, {"seconds": statistics.median(t), "spread": (min(t), max(t)), "count": len(t)})
            for name, t in times.items()]


def omp_lines(rows: list[tuple[str, dict]], args, batch: int, load: str) -> list[str]:
    base = rows[0][1]["seconds"]
    lines = ["", "OpenMP's wait policy and the thread count, one child process per variant and round, "
             f"alternately ({args.omp_rounds} rounds of {args.block} timed steps each after {args.warmup + 1}; "
             f"`--omp-rounds {args.omp_rounds}`; load average at the end {load}). With threads spinning "
             "at OpenMP's barriers (its default policy), a core taken by another process stalls both "
             "threads of every parallel region:", "",
             "| variant | s / step (median) | range | samples / s | speed-up |", "|---|---|---|---|---|"]
    for name, r in rows:
        lines.append(f"| {name} | {r['seconds']:.3f} | {r['spread'][0]:.3f} to {r['spread'][1]:.3f} | "
                     f"{batch / r['seconds']:.1f} | {base / r['seconds']:.2f}x |")
    return lines


def levers_lines(rows: list[tuple[str, dict]], args, load: str) -> list[str]:
    base = rows[0][1]["seconds"]
    lines = ["### Throughput levers, side by side at the shipped config", "",
             f"Command: `python benchmarks/bench_train.py --part {args.part} --rounds {args.rounds} "
             f"--block {args.block} --warmup {args.warmup} --threads {args.threads} "
             f"--omp-rounds {args.omp_rounds}`: every combination trained by its own `Trainer`, interleaved "
             f"in blocks of {args.block} steps ({rows[0][1]['count']} timed steps each); "
             f"median and range of the step time; load average at the end {load}. The first step includes "
             "`torch.compile`'s compilation, the data workers' start and the OpenCL builds. The figures hold "
             "for that load: the gains of one thread and of a passive OpenMP wait grow with the load of other "
             "processes and may shrink or reverse on an idle machine.", "",
             "| levers | s / step (median) | range | samples / s | speed-up | first step |",
             "|---|---|---|---|---|---|"]
    for name, r in rows:
        lines.append(f"| {name} | {r['seconds']:.3f} | {r['spread'][0]:.3f} to {r['spread'][1]:.3f} | "
                     f"{r['samples']:.1f} | {base / r['seconds']:.2f}x | {r['first']:.1f} s |")
    return lines


# The timed block of ``--part compare``, run by ``python -c`` in each checkout with that checkout's
# modules first on sys.path; it uses only what every version of the trainer has.
COMPARE_CHILD = r"""
import json, os, sys, tempfile, time
tree, config_path = sys.argv[1], sys.argv[2]
threads, warmup, block = (int(a) for a in sys.argv[3:6])
sys.path.insert(0, tree)
import torch
torch.set_num_threads(threads)
from reconstruct import training
with tempfile.TemporaryDirectory() as out:
    config = training.load_config(config_path, {"out": out, "threads": threads})
    trainer = training.Trainer(config)
    for _ in range(warmup):
        trainer.train_step()
    times, losses = [], []
    for _ in range(block):
        start = time.perf_counter()
        row = trainer.train_step()
        times.append(time.perf_counter() - start)
        losses.append(row["loss"])
print(json.dumps({"module": os.path.realpath(training.__file__), "times": times, "losses": losses}))
"""


def tree_commit(tree: Path) -> str:
    """The short commit of checkout ``tree``, with ``+changes`` when its tracked files differ from it."""
    import subprocess

    sha = subprocess.run(["git", "-C", str(tree), "rev-parse", "--short", "HEAD"], capture_output=True,
                         text=True, check=True).stdout.strip()
    dirty = subprocess.run(["git", "-C", str(tree), "diff", "--quiet", "HEAD", "--"], capture_output=True).returncode
    return sha + (" +changes" if dirty else "")


def measure_compare(args) -> dict:
    """Step times and losses of each (checkout, threads) of ``--part compare`` (module docstring)."""
    import subprocess

    trees = {"before": args.other.resolve(), "after": args.this.resolve()}
    if args.control is not None:
        trees["control"] = args.control.resolve()
    runs = {(name, t): [] for t in args.compare_threads for name in trees}
    losses: dict[tuple, list] = {}
    config = args.config.resolve()
    names = list(trees)
    for r in range(args.rounds):
        for t in args.compare_threads:
            for name in names[r % len(names):] + names[:r % len(names)]:
                tree = trees[name]
                cmd = [sys.executable, "-c", COMPARE_CHILD, str(tree), str(config), str(t), str(args.warmup),
                       str(args.block)]
                env = {**os.environ, "PYTHONPATH": str(tree)}
                out = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True, check=True).stdout
                result = json.loads(out.strip().splitlines()[-1])
                if not Path(result["module"]).is_relative_to(tree):
                    raise SystemExit(f"compare: the child in {tree} imported {result['module']}")
                runs[(name, t)].append(result["times"])
                losses.setdefault((name, t), result["losses"])
                print(f"round {r + 1}, threads {t}, {name}: median {statistics.median(result['times']):.3f} s/step",
                      flush=True)
    return {"trees": trees, "runs": runs, "losses": losses}


def _ratios(result: dict, top: str, bottom: str, t: int) -> list[float]:
    """Per round, the median step of checkout ``top`` over that of ``bottom``, at ``t`` threads."""
    return [statistics.median(x) / statistics.median(y)
            for x, y in zip(result["runs"][(top, t)], result["runs"][(bottom, t)], strict=True)]


def compare_lines(result: dict, args, load_start: str, load_end: str) -> list[str]:
    trees = result["trees"]
    before, after = tree_commit(trees["before"]), tree_commit(trees["after"])
    control = "control" in trees
    lines = ["### The CPU step before and after, side by side", "",
             "Command: `python benchmarks/bench_train.py --part compare --other OLD "
             + ("--control OLD2 " if control else "")
             + f"--rounds {args.rounds} --block {args.block} --warmup {args.warmup} --compare-threads "
             f"{' '.join(str(t) for t in args.compare_threads)}` with OLD "
             + ("and OLD2 two `git worktree`s" if control else "a `git worktree`")
             + f" of `{before}` (before) and this checkout at `{after}` (after); config "
             f"`{os.path.relpath(args.config, ROOT)}` with `threads` set per row. Each of {args.rounds} rounds "
             "starts one child process per checkout and thread count, in rotating order, each timing "
             f"{args.block} steps after {args.warmup} untimed ones. Medians and ranges over all timed steps; "
             "a ratio is the median of the rounds' ratios of their median steps"
             + (" (control / before: the same commit twice, the noise alone)" if control else "")
             + f". Load average at the start {load_start}, at the end {load_end}.", "",
             "| threads | before: s / step (median) | range | after: s / step (median) | range | "
             "after / before | rounds' ratios | " + ("control / before | rounds' ratios | " if control else "")
             + "same losses |",
             "|---|---|---|---|---|---|---|" + ("---|---|" if control else "") + "---|"]
    for t in args.compare_threads:
        flat_b = [x for r in result["runs"][("before", t)] for x in r]
        flat_a = [x for r in result["runs"][("after", t)] for x in r]
        cells = [f"{statistics.median(flat_b):.3f}", f"{min(flat_b):.3f} to {max(flat_b):.3f}",
                 f"{statistics.median(flat_a):.3f}", f"{min(flat_a):.3f} to {max(flat_a):.3f}"]
        for top in ("after", "control") if control else ("after",):
            ratios = _ratios(result, top, "before", t)
            cells += [f"{statistics.median(ratios):.3f}", f"{min(ratios):.3f} to {max(ratios):.3f}"]
        same = len({json.dumps(result["losses"][(name, t)]) for name in trees}) == 1
        lines.append(f"| {t} | " + " | ".join(cells) + f" | {'yes' if same else 'no'} |")
    return lines


def measure_renderers(shipped, rounds: int, block: int, warmup: int) -> dict:
    """Per renderer: the pass times (forward + backward to the pattern) and the step times of
    ``--part renderers`` (module docstring), interleaved."""
    from gpu_check import RendererTimer

    from reconstruct.train_config import RENDERERS

    timers = {}
    for renderer in RENDERERS:
        timers[renderer] = RendererTimer(dataclasses.replace(shipped, out=os.path.join(shipped.out, renderer)),
                                         renderer)
        for _ in range(warmup):  # the OpenCL builds, the allocator
            timers[renderer]()
            timers[renderer].trainer.train_step()
    passes: dict[str, list[float]] = {r: [] for r in RENDERERS}
    steps: dict[str, list[float]] = {r: [] for r in RENDERERS}
    try:
        for k in range(rounds):
            for renderer in RENDERERS[k % 2:] + RENDERERS[:k % 2]:
                passes[renderer].append(timers[renderer]())
                for _ in range(block):
                    start = time.perf_counter()
                    timers[renderer].trainer.train_step()
                    steps[renderer].append(time.perf_counter() - start)
            print(f"round {k + 1}: " + ", ".join(f"{r} pass {passes[r][-1]:.3f} s" for r in RENDERERS), flush=True)
    finally:
        for timer in timers.values():
            timer.close()
    return {"passes": passes, "steps": steps}


def renderers_lines(result: dict, args, shipped, load_start: str, load_end: str) -> list[str]:
    passes, steps = result["passes"], result["steps"]
    ratios = [o / c for o, c in zip(passes["oracle"], passes["opencl"], strict=True)]
    lines = ["### The trainer's renderers side by side (`renderer = \"opencl\"` | `\"oracle\"`)", "",
             f"Command: `python benchmarks/bench_train.py --part renderers --rounds {args.rounds} --block {args.block} "
             f"--warmup {args.warmup} --threads {args.threads}` (config `{os.path.relpath(args.config, ROOT)}`: "
             f"batch {shipped.batch} at {shipped.size}^2, pattern {shipped.pattern_size}^2, on the CPU; torch "
             f"threads {args.threads}, PoCL on every core). One trainer per renderer; in each of {args.rounds} "
             f"rounds, in alternating order, each runs its renderer's forward and backward to the pattern on "
             f"the step-0 batch (the pass a step runs: pattern from its logits, render, backward to the logits) "
             f"and then {args.block} training step(s), after {args.warmup} untimed of each. Medians and ranges; "
             "the ratio is the median of the rounds' ratios. A step's renderer share is the median pass over "
             f"the median step. Load average at the start {load_start}, at the end {load_end}.", "",
             "| renderer | pass: s (median) | range | oracle / OpenCL | step: s (median) | range | pass / step |",
             "|---|---|---|---|---|---|---|"]
    for renderer, name in (("opencl", "OpenCL op (PoCL)"), ("oracle", "torch oracle (`render_torch`)")):
        p, t = statistics.median(passes[renderer]), statistics.median(steps[renderer])
        ratio = (f"{statistics.median(ratios):.1f}x ({min(ratios):.1f} to {max(ratios):.1f})"
                 if renderer == "oracle" else "1")
        lines.append(f"| {name} | {p:.3f} | {min(passes[renderer]):.3f} to {max(passes[renderer]):.3f} | {ratio} | "
                     f"{t:.3f} | {min(steps[renderer]):.3f} to {max(steps[renderer]):.3f} | {100 * p / t:.0f} % |")
    return lines


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config", type=Path, default=ROOT / "configs" / "shipped.toml")
    p.add_argument("--steps", type=int, default=6, help="timed steps per setting")
    p.add_argument("--warmup", type=int, default=2, help="untimed steps first")
    p.add_argument("--threads", type=int, default=2, help="torch threads (PoCL uses every core)")
    p.add_argument("--rounds", type=int, default=4, help="interleaved rounds of the levers' comparison")
    p.add_argument("--block", type=int, default=3, help="consecutive steps per trainer and round")
    p.add_argument("--part", choices=("all", "levers", "settings", "compare", "renderers"), default="all")
    p.add_argument("--other", type=Path, help="--part compare: the checkout to compare with (before)")
    p.add_argument("--this", type=Path, default=ROOT, help="--part compare: the checkout after (default: this one)")
    p.add_argument("--control", type=Path, help="--part compare: a second checkout of --other's commit (noise)")
    p.add_argument("--compare-threads", type=int, nargs="+", default=[2, 1],
                   help="--part compare: torch thread counts to time (default 2 1)")
    p.add_argument("--print-only", action="store_true", help="print the tables, leave BENCHMARKS.md alone")
    p.add_argument("--omp-rounds", type=int, default=3, help="rounds of the wait-policy comparison (0: none)")
    p.add_argument("--child", help=argparse.SUPPRESS)  # JSON config changes: time steps, print them
    args = p.parse_args()
    if args.child is not None:
        import json

        with tempfile.TemporaryDirectory() as tmp:
            config = load_config(args.config, {"out": tmp, **json.loads(args.child)})
            print(json.dumps(child_steps(config, args.block, args.warmup, args.threads)))
        return
    if args.part == "compare":
        if args.other is None or not (args.other / "reconstruct" / "training.py").is_file():
            p.error("--part compare needs --other PATH, a checkout of this project")
        load_start = " ".join(f"{x:.2f}" for x in os.getloadavg())
        result = measure_compare(args)
        text = "\n".join(compare_lines(result, args, load_start, " ".join(f"{x:.2f}" for x in os.getloadavg())))
        print(text)
        if not args.print_only:
            write_section(ROOT / "BENCHMARKS.md", "train-compare", text)
        return
    torch.set_num_threads(args.threads)
    if args.part == "renderers":
        load_start = " ".join(f"{x:.2f}" for x in os.getloadavg())
        with tempfile.TemporaryDirectory() as tmp:
            shipped = load_config(args.config, {"out": tmp, "threads": args.threads})
            result = measure_renderers(shipped, args.rounds, args.block, args.warmup)
        text = "\n".join(renderers_lines(result, args, shipped, load_start,
                                         " ".join(f"{x:.2f}" for x in os.getloadavg())))
        print(text)
        if not args.print_only:
            write_section(ROOT / "BENCHMARKS.md", "train-renderers", text)
        return
    rows, lever_rows, omp_rows = [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        shipped = load_config(args.config, {"out": tmp})
        if args.part in ("all", "levers"):
            lever_rows = measure_levers(shipped, args.threads, args.rounds, args.block, args.warmup)
            for name, r in lever_rows:
                print(f"{name}: {r['seconds']:.3f} s/step, {r['samples']:.1f} samples/s", flush=True)
            omp_rows = measure_omp(args, args.omp_rounds) if args.omp_rounds else []
        if args.part in ("all", "settings"):
            for name, config in settings(shipped):
                r = measure(config, args.steps, args.warmup)
                rows.append((name, r))
                print(f"{name}: {r['seconds']:.3f} s/step, {r['samples']:.1f} samples/s", flush=True)
    load = " ".join(f"{x:.2f}" for x in os.getloadavg())
    if lever_rows:
        lever_text = levers_lines(lever_rows, args, load)
        if omp_rows:
            lever_text += omp_lines(omp_rows, args, shipped.batch, load)
    if args.part == "levers":  # keep the settings' table that is there, replace the levers'
        text = lever_text
        print("\n".join(text))
        if not args.print_only:
            write_section(ROOT / "BENCHMARKS.md", "train-levers", "\n".join(text))
        return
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
    if not args.print_only:
        write_section(ROOT / "BENCHMARKS.md", "train", text)
    if lever_rows:
        text = "\n".join(lever_text)
        print(text)
        if not args.print_only:
            write_section(ROOT / "BENCHMARKS.md", "train-levers", text)


if __name__ == "__main__":
    main()
