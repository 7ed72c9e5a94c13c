#!/usr/bin/env python
"""Speed and accuracy of the LTC fit (``ltcrender.fitting``, ``ltc-fit``), written into BENCHMARKS.md.

(a) Fit time of the default 64 x 64 table against ``--samples`` (samples per axis of each error
integral), all in the same run, after a warm-up that builds the OpenCL programs (the build time
is reported separately); each fit is timed ``--repeat`` times, the minimum and the median are
reported. Also the fit time of ``parametrization="reference"``.

(b) Accuracy on ``--cases`` random quad lights of ``ltcrender.validation.random_quad_cases``
(seed 0) against brute-force integrals of the BRDF over each quad
(``validation.brute_force_quad_integral``, 256 x 256 stratified samples), for F = 1 and Schlick
F0 = 0.04: relative RMS error ``sqrt(mean((ltc - ref)^2)) / sqrt(mean(ref^2))`` and the median of
``|ltc - ref| / ref``, for every fitted table (the default "tilted" 4-parameter fit at each
sample count, the "reference" 3-parameter fit with the tilt fixed at the lobe's average
direction, as in Heitz et al.'s fitLTC) and for the table shipped with the package.

Example::

    python benchmarks/bench_ltc_fit.py                       # full run, writes BENCHMARKS.md
    python benchmarks/bench_ltc_fit.py --samples 16 32 --cases 100 --repeat 1 --no-write
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from benchmarks_md import write_section

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from ltcrender import fitting, runtime, validation  # noqa: E402
from ltcrender.tables import LTCTable  # noqa: E402

DEFAULT_BENCHMARKS = REPO / "BENCHMARKS.md"
SECTION = "ltc-fit"
TARGET_SECONDS = 8.0
REFERENCE_ERROR_POWER = 3  # fitLTC minimises integral |f cos - norm D|^3
FRESNEL_OBJECTIVE_F0 = 0.04  # the Schlick F0 of the accuracy test
# Quoted from the issue for context (not measured here): Heitz et al.'s fitLTC, 64 x 64 table,
# 32 x 32 samples, on their test lights; their single-threaded C++ fitter on this machine.
REFERENCE_FIGURES = {"f1_rms": 1.46, "f1_median": 2.0, "schlick_rms": 8.3, "schlick_median": 2.7, "seconds": 80.0}


# --------------------------------------------------------------------------- machine
def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "?"


def machine_lines(argv: list[str]) -> list[str]:
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO, capture_output=True, text=True,
                              timeout=10).stdout.strip() or "?"
    except (OSError, subprocess.SubprocessError):
        head = "?"
    load = os.getloadavg()
    return [
        f"- command: `{' '.join(['python', 'benchmarks/bench_ltc_fit.py'] + argv)}`",
        f"- date: {datetime.datetime.now().isoformat(timespec='seconds')}, commit {head} (plus uncommitted work)",
        f"- machine: nproc {os.cpu_count()}, {cpu_model()}; OpenCL device: {runtime.get_runtime().description}",
        f"- load average at the start: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} (other work on the machine "
        "slows the timings down)",
    ]


# --------------------------------------------------------------------------- measurements
def timed_fit(opts: fitting.FitOptions, repeat: int):
    times, result = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = fitting.fit(opts)
        times.append(time.perf_counter() - t0)
    table = LTCTable(result.m_inv, result.norm, result.fresnel, result.lobe_error, opts.masking)
    return times, result, table


def figures(table, cases, ref_f1, ref_schlick):
    f1 = validation.accuracy(table, cases, ref_f1)
    schlick = validation.accuracy(table, cases, ref_schlick, 0.04)
    return f1, schlick


def pct(x: float) -> str:
    return f"{100 * x:.2f} %"


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--size", type=int, default=64, help="table size (default 64)")
    parser.add_argument("--samples", type=int, nargs="+", default=[16, 24, 32, 48],
                        help="sample counts per axis to time (multiples of 4; default 16 24 32 48)")
    parser.add_argument("--reference-samples", type=int, default=32,
                        help="samples per axis of the reference-parametrization fit (default 32)")
    parser.add_argument("--cases", type=int, default=400, help="random quad lights (default 400)")
    parser.add_argument("--repeat", type=int, default=2, help="timed fits per setting (default 2)")
    parser.add_argument("--benchmarks", type=Path, default=DEFAULT_BENCHMARKS, help="the file to update")
    parser.add_argument("--no-write", action="store_true", help="print only, leave BENCHMARKS.md alone")
    args = parser.parse_args(argv)

    header = machine_lines(argv)
    print("\n".join(header), flush=True)

    t0 = time.perf_counter()  # the programs' builds (and PoCL's kernel compiles) happen once
    for parametrization in ("tilted", "reference"):
        fitting.fit(fitting.FitOptions(size=4, samples=8, parametrization=parametrization))
    warmup = time.perf_counter() - t0
    print(f"warm-up (program builds + two 4 x 4 fits): {warmup:.2f} s", flush=True)

    fits = []  # (label, samples, parametrization, times, result, table)

    def add_fit(label: str, **options) -> None:
        opts = fitting.FitOptions(size=args.size, **options)
        times, result, table = timed_fit(opts, args.repeat)
        fits.append((label, opts.samples, opts.parametrization, times, result, table))
        print(f"fit {args.size}x{args.size}, {label}: " + ", ".join(f"{t:.2f}" for t in times) + " s", flush=True)

    for samples in args.samples:
        add_fit(f"tilted (4 params), {samples} x {samples}", samples=samples)
    s = args.reference_samples
    # fitLTC's own objective is the cube of the lobe difference (REFERENCE_ERROR_POWER).
    add_fit(f"reference (3 params, cubic objective: fitLTC), {s} x {s}", samples=s, parametrization="reference",
            error_power=REFERENCE_ERROR_POWER)
    add_fit(f"tilted (4 params), cubic objective (`--error-power 3`), {s} x {s}", samples=s,
            error_power=REFERENCE_ERROR_POWER)
    # The single-matrix split (CONVENTIONS section 5) shares one shape between the F = 1 lobe and the
    # Schlick-weighted one: fitting to both (`ltc-fit --fresnel-f0 0.04`) moves along that trade-off.
    for parametrization, label, power in (("tilted", "tilted (4 params)", 1),
                                          ("reference", "reference (3 params, cubic)", REFERENCE_ERROR_POWER)):
        add_fit(f"{label}, {s} x {s}, F = 1 and Schlick F0 = {FRESNEL_OBJECTIVE_F0:g} in the objective "
                f"(`--fresnel-f0 {FRESNEL_OBJECTIVE_F0:g}`)", samples=s, parametrization=parametrization,
                fresnel_f0=FRESNEL_OBJECTIVE_F0, error_power=power)

    t0 = time.perf_counter()
    cases = validation.random_quad_cases(args.cases, seed=0)
    ref_f1 = np.array([validation.brute_force_quad_integral(c) for c in cases])
    ref_schlick = np.array([validation.brute_force_quad_integral(c, f0=0.04) for c in cases])
    print(f"brute-force references of {args.cases} quad lights: {time.perf_counter() - t0:.1f} s", flush=True)

    shipped = LTCTable.load()
    rows_time, rows_acc = [], []
    for label, _samples, _, times, result, table in fits:
        f1, schlick = figures(table, cases, ref_f1, ref_schlick)
        capped = np.mean(result.iterations >= fitting.MAX_ITERATIONS)
        rows_time.append(f"| {label} | {min(times):.2f} | {statistics.median(times):.2f} | "
                         f"{result.iterations.mean():.1f} | {100 * capped:.1f} % | {result.lobe_error.mean():.4f} |")
        rows_acc.append(f"| {label} | {pct(f1.relative_rms)} | {pct(f1.median_relative)} | "
                        f"{pct(schlick.relative_rms)} | {pct(schlick.median_relative)} |")
    f1, schlick = figures(shipped, cases, ref_f1, ref_schlick)
    rows_acc.append(f"| shipped table (`{shipped.metadata.get('ltc_command', '?')}`) | {pct(f1.relative_rms)} | "
                    f"{pct(f1.median_relative)} | {pct(schlick.relative_rms)} | {pct(schlick.median_relative)} |")
    default = next((f for f in fits if f[1] == 32 and f[2] == "tilted"), fits[0])  # the first: F = 1 only
    r = REFERENCE_FIGURES
    rows_acc.append(f"| *Heitz et al. fitLTC, 32 x 32 (quoted by the issue, their lights, not measured here)* | "
                    f"*{r['f1_rms']} %* | *{r['f1_median']} %* | *{r['schlick_rms']} %* | *{r['schlick_median']} %* |")

    body = [
        "## LTC fit (`ltc-fit`)", "",
        "Fit of the 64 x 64 LTC table for Cook-Torrance GGX (height-correlated Smith), "
        "`benchmarks/bench_ltc_fit.py`.", "",
        *header,
        f"- warm-up (OpenCL program builds and two 4 x 4 fits, not counted below): {warmup:.2f} s", "",
        f"### (a) Fit time, {args.size} x {args.size} cells (seconds, {args.repeat} run(s) each, same process)", "",
        "| fit, samples per axis | min s | median s | Nelder-Mead iterations / cell | cells at the cap "
        f"({fitting.MAX_ITERATIONS}) | mean lobe L1 error |",
        "|---|---|---|---|---|---|",
        *rows_time, "",
        f"Target: <= {TARGET_SECONDS:.0f} s for the default fit ({default[0]}: {min(default[3]):.2f} s here); "
        f"Heitz et al.'s single-threaded C++ fitLTC: {r['seconds']:.0f} s on this machine (quoted by the issue).", "",
        f"### (b) Accuracy on {args.cases} random quad lights (seed 0)", "",
        "Relative RMS `sqrt(mean((ltc - ref)^2)) / sqrt(mean(ref^2))` and median of `|ltc - ref| / ref` "
        "against brute force (256 x 256 stratified samples per light), see `ltcrender/validation.py`.", "",
        "| table | F = 1 RMS | F = 1 median | Schlick F0 = 0.04 RMS | Schlick median |",
        "|---|---|---|---|---|",
        *rows_acc, "",
        "Notes: rows that name no objective use the default, the L1 distance `integral |f cos - norm D_ltc|` "
        "(`--error-power 1`); fitLTC's is its cube. The lobe L1 error is the fit's own MIS estimate "
        "(`lobe_l1_error`) of "
        "`integral |f cos - norm D_ltc| / norm` over the sphere, averaged over the cells. The quoted fitLTC "
        "figures are for Heitz et al.'s test lights, not these, so only the rows measured here compare "
        "directly. Timings are wall-clock on a shared 2-core machine (see the load average above).",
    ]
    text = "\n".join(body)
    print()
    print(text)
    if not args.no_write:
        write_section(args.benchmarks, SECTION, text)
        print(f"\nwrote the {SECTION} section of {args.benchmarks}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
