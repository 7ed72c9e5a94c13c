"""The shipped model's learning curve, fitted, and what it says about reaching 0.08 and 0.04
(issue 15 item 8).

Reads a run's ``validation.csv`` (average map RMSE of ``val_count`` held-out materials, online
inputs, every ``val_every`` steps) and ``config.toml`` (batch, learning-rate schedule). Only the
steps before ``lr_decay_from`` are fitted: there the learning rate is constant, so the curve is
the error against samples seen at one rate; the decay's last drop is a different effect (it is
shown beside, not fitted). The first ``--from-step`` steps are left out as well: the network sits
on a plateau near the mean maps there, which no power law describes.

Model: ``err(n) = a + b n^-c`` over samples ``n``, least squares; ``a`` (the floor) by a grid in
``[0, min err)`` with ``b`` and ``c`` from a linear fit of ``log(err - a)`` on ``log n`` at each ``a``,
and also the pure power law (``a = 0``). The ranges are from a residual bootstrap
(``--bootstrap`` resamples). Samples to a target: ``((target - a) / b)^(-1/c)``, never when
``a >= target``. Days on this machine: samples / ``--samples-per-second``, by default the median
of the run's own logged steps per second times its batch (the conditions it really trained in).

A second, coarser reading: the *annealed* points, steps where a run's learning rate had decayed to 0
(``--annealed RUN:STEP``; by default the shipped run's step 11000 and its continuation's steps 24000
and 40000, the ends of their cosine decays; step numbers, and so samples, count on across a continuation).
At a constant rate the error carries the rate's noise floor, which a decay removes, so a curve
through the annealed points is what a run decayed at any length would reach; it is a pure power
law through those points (exact with two; least squares in log-log with more), with no range: two
points allow none. The annealed runs differ in more than samples (the continuation's generator and
losses changed), which this reading cannot separate.

Writes the ``<!-- learning-curve -->`` section of BENCHMARKS.md.

    python benchmarks/learning_curve.py [--run runs/shipped] [--from-step 2000] [--also runs/shipped_v2]
                                        [--annealed runs/shipped:11000 runs/shipped_v2:24000 runs/shipped_v2:40000]
"""

from __future__ import annotations

import argparse
import csv
import re
import sys
from pathlib import Path

import numpy as np
import tomllib
from benchmarks_md import write_section

ROOT = Path(__file__).resolve().parents[1]
TARGETS = (0.10, 0.08, 0.04)
FLOOR_GRID = 400  # floors tried between 0 and the smallest error
SECONDS_PER_DAY = 86400.0


def read_curve(run: Path) -> tuple[np.ndarray, np.ndarray, dict]:
    """``(steps, average RMSE, config)`` of a run folder."""
    with open(run / "validation.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    config = tomllib.loads((run / "config.toml").read_text())
    return (np.array([int(r["step"]) for r in rows]), np.array([float(r["average"]) for r in rows]), config)


def fit_power_law(n: np.ndarray, err: np.ndarray, with_floor: bool = True) -> tuple[float, float, float]:
    """``(a, b, c)`` of ``err ~ a + b n^-c`` (module docstring); ``a = 0`` without a floor."""
    floors = np.linspace(0.0, err.min() - 1e-4, FLOOR_GRID) if with_floor else np.zeros(1)
    design = np.stack([np.ones_like(n), np.log(n)], 1)
    best = (np.inf, 0.0, 0.0, 0.0)
    for a in floors:
        coef = np.linalg.lstsq(design, np.log(err - a), rcond=None)[0]
        b, c = float(np.exp(coef[0])), float(-coef[1])
        sse = float(((a + b * n ** -c - err) ** 2).sum())
        if sse < best[0]:
            best = (sse, float(a), b, c)
    return best[1:]


def samples_to(target: float, a: float, b: float, c: float) -> float:
    return float(((target - a) / b) ** (-1.0 / c)) if target > a and c > 0 else float("inf")


def logged_samples_per_second(run: Path, batch: int) -> float | None:
    """Median over the run's ``train*.log`` progress lines of steps/s, times the batch."""
    rates = [float(x) for log in run.glob("train*.log")
             for x in re.findall(r"([0-9.]+) steps/s", log.read_text(errors="replace"))]
    return float(np.median(rates)) * batch if rates else None


def annealed_points(specs: list[str]) -> list[tuple[str, int, int, float]]:
    """``(run, step, samples seen, average RMSE)`` of each ``RUN:STEP`` in ``specs``."""
    points = []
    for spec in specs:
        run_name, _, step_text = spec.rpartition(":")
        run = Path(run_name) if Path(run_name).is_absolute() else ROOT / run_name
        steps, err, config = read_curve(run)
        step = int(step_text)
        if step not in steps:
            sys.exit(f"{spec}: no validation at step {step}")
        points.append((run_name, step, step * int(config["batch"]), float(err[steps == step][0])))
    return points


def describe(samples: float, per_second: float) -> str:
    if not np.isfinite(samples):
        return "never"
    return f"{samples / 1e6:.2g} M ({samples / per_second / SECONDS_PER_DAY:.1f} d)"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--run", type=Path, default=ROOT / "runs" / "shipped")
    p.add_argument("--from-step", type=int, default=2000, help="first step fitted (after the plateau)")
    p.add_argument("--also", type=Path, nargs="*", default=[ROOT / "runs" / "shipped_v2"],
                   help="runs whose points are listed beside, not fitted")
    p.add_argument("--bootstrap", type=int, default=1000)
    p.add_argument("--samples-per-second", type=float, default=None)
    p.add_argument("--annealed", nargs="*",
                   default=["runs/shipped:11000", "runs/shipped_v2:24000", "runs/shipped_v2:40000"],
                   help="RUN:STEP where the run's learning rate had decayed to 0 (module docstring)")
    args = p.parse_args()
    steps, err, config = read_curve(args.run)
    batch = int(config["batch"])
    decay_from = int(config.get("lr_decay_from", config["steps"]))
    keep = (steps >= args.from_step) & (steps <= decay_from)
    n, y = steps[keep] * float(batch), err[keep]
    per_second = args.samples_per_second or logged_samples_per_second(args.run, batch)
    if per_second is None:
        sys.exit("no logged steps/s: give --samples-per-second")

    rng = np.random.default_rng(0)
    fits = {}
    for label, with_floor in (("power law with a floor", True), ("pure power law", False)):
        a, b, c = fit_power_law(n, y, with_floor)
        residual = y - (a + b * n ** -c)
        boot = []
        for _ in range(args.bootstrap):
            sample = a + b * n ** -c + rng.choice(residual, len(residual), replace=True)
            if sample.min() <= 0:
                continue
            boot.append([samples_to(t, *fit_power_law(n, sample, with_floor)) for t in TARGETS])
        fits[label] = (a, b, c, float(np.sqrt((residual ** 2).mean())), np.array(boot))

    rel = args.run.relative_to(ROOT) if args.run.is_relative_to(ROOT) else args.run
    seen = steps[-1] * batch
    lines = ["## Learning curve of the shipped run (`benchmarks/learning_curve.py`)", "",
             f"Command: `python benchmarks/learning_curve.py --run {rel} --from-step {args.from_step}`; "
             f"{int(keep.sum())} validation points (average map RMSE, {config.get('val_count', '?')} held-out "
             f"materials, online inputs) at steps {args.from_step}..{decay_from}, the constant-rate part "
             f"(learning rate {config['lr']}; its cosine decay from step {decay_from} to {config['steps']} "
             f"brought {err[steps <= decay_from][-1]:.4f} to {err[-1]:.4f}, not fitted), batch {batch} at "
             f"{config['size']} x {config['size']}; the run saw {seen / 1e3:.0f} k samples. Days at "
             f"{per_second:.2f} samples/s (the median of the run's own logged rate, one machine like this one "
             "as it was shared); GPU-hours: no GPU was available, `scripts/gpu_check.sh` measures the rate "
             f"that converts these sample counts. Ranges: 10th to 90th percentile of {args.bootstrap} residual "
             "bootstrap refits.", "",
             "| fit | a (floor) | b | c | fit RMSE | " + " | ".join(f"samples to {t}" for t in TARGETS) + " |",
             "|---|---|---|---|---|" + "---|" * len(TARGETS)]
    for label, (a, b, c, rmse, boot) in fits.items():
        cells = []
        for k, t in enumerate(TARGETS):
            lo, hi = (np.percentile(boot[:, k], [10, 90], method="nearest") if len(boot) else (np.nan, np.nan))
            cells.append(f"{describe(samples_to(t, a, b, c), per_second)}; {describe(lo, per_second)} "
                         f"to {describe(hi, per_second)}")
        lines.append(f"| {label} | {a:.4f} | {b:.3g} | {c:.3f} | {rmse:.4f} | " + " | ".join(cells) + " |")
    annealed = annealed_points(args.annealed)
    if len(annealed) >= 2:
        n_a = np.array([pt[2] for pt in annealed], float)
        _, b_a, c_a = fit_power_law(n_a, np.array([pt[3] for pt in annealed]), with_floor=False)
        lines += ["", "Annealed points (the learning rate decayed to 0; module docstring): "
                  + "; ".join(f"{run} step {step} ({samples / 1e3:.0f} k samples): {e:.4f}"
                              for run, step, samples, e in annealed)
                  + f". A pure power law through them: `err = {b_a:.3g} n^-{c_a:.3f}`; "
                  + "; ".join(f"{t} at {describe(samples_to(t, 0.0, b_a, c_a), per_second)}" for t in TARGETS)
                  + f" (days at the same {per_second:.2f} samples/s)."]
    lines += ["", "Validation points (average map RMSE), every 1000 steps:", "",
              "| run | " + " | ".join(str(s) for s in steps[steps % 1000 == 0]) + " |",
              "|---|" + "---|" * int((steps % 1000 == 0).sum())]
    lines.append(f"| {rel} | " + " | ".join(f"{v:.4f}" for v in err[steps % 1000 == 0]) + " |")
    for other in args.also:
        if (other / "validation.csv").is_file():
            s2, e2, c2 = read_curve(other)
            orel = other.relative_to(ROOT) if other.is_relative_to(ROOT) else other
            pts = ", ".join(f"{a}: {b:.4f}" for a, b in zip(s2, e2, strict=True) if a % 1000 == 0 or a == s2[-1])
            lines.append("")
            # the config is the run's latest: its schedule says nothing of the phases before a restart
            schedule = (f"cosine from step {c2.get('lr_decay_from', 0)} to {c2['steps']}"
                        if c2.get("lr_schedule") == "cosine" else "constant")
            lines.append(f"{orel} (families {c2.get('families', 'v1')}; its config.toml's schedule now: learning rate "
                         f"{c2['lr']}, {schedule}; the phases before are in its config's comments): {pts}.")
    text = "\n".join(lines)
    print(text)
    write_section(ROOT / "BENCHMARKS.md", "learning-curve", text)


if __name__ == "__main__":
    main()
