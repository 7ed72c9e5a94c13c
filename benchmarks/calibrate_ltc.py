#!/usr/bin/env python
"""Fit the online renderer's constants (``ltcrender.ltc``) against the exact renderer.

Stage 1, Eq. 6's ``(a, b)`` (``DELTA_A``, ``DELTA_B``): a grid search under the constant
pattern on specular-only materials (diffuse albedo set to 0, so the grazing-angle weight is the
only thing that differs between grid points), minimising the mean over materials of the
per-material relative RMSE (``RMSE / mean of exact``).

Stage 2, for each fetch (paper, original, peak), the level-of-detail scales of the specular and
of the diffuse fetch (``LOD_SCALE``, ``LOD_SCALE_DIFFUSE``): a grid search with the default
``(a, b)`` (``ltcrender/ltc.py`` says why it is not stage 1's best) on the full materials
under the step-edge and smooth patterns, minimising the mean of the two patterns' mean relative
RMSE, one specular scale for every roughness; then, at the best diffuse scale, a grid over the
specular scale at roughness 0 and at roughness 1 (``LOD_SCALE``, ``LOD_SCALE_ROUGH``, linear in
between); then ``BIAS_MAX`` (Eq. 5's ``b_max``, which does not act on the original fetch) at the
best scales. The blocky-noise pattern, not used by the fit, is a held-out
check of the defaults against the best values.

The materials are training-range procedural materials (``procedural.train_seed(i)``), not the
test seeds the render benchmark reports on, so that benchmark stays an independent check. Exact
renders are cached (``--cache``, shared with ``bench_render.py``). The constants in
``ltcrender/ltc.py`` are not changed: the best values are printed and written to the
``calibrate`` section of BENCHMARKS.md.

Example::

    python benchmarks/calibrate_ltc.py --materials 16 --size 128
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_render import (  # noqa: E402
    DEFAULT_BENCHMARKS,
    DEFAULT_CACHE,
    exact_set,
    load_line,
    machine_lines,
    relative_rmse,
)
from benchmarks_md import write_section  # noqa: E402

SECTION = "calibrate"
DELTA_A_GRID = (0.5, 1.0, 2.0, 3.0, 4.0, 6.0, 8.0, 12.0, 16.0, 32.0)
DELTA_B_GRID = (-4.0, -3.0, -2.0, -1.5, -1.0, -0.5, 0.0, 0.5, 1.0, 1.5, 2.0, 3.0)
LOD_SCALE_GRID = (0.5, 0.6, 0.7, 0.8, 0.85, 0.9, 0.95, 1.0, 1.05, 1.1, 1.15, 1.2, 1.3, 1.4, 1.5, 1.6, 1.8, 2.0)
# Finer: the diffuse fetch lands between the two coarsest levels, where the error is steep.
LOD_SCALE_ROUGH_GRID = (0.4, 0.5, 0.55, 0.6, 0.65, 0.7, 0.75, 0.8, 0.85, 0.9, 1.0, 1.1, 1.2)
LOD_SCALE_DIFFUSE_GRID = (0.5, 0.6, 0.65, 0.675, 0.7, 0.725, 0.75, 0.775, 0.8, 0.825, 0.85, 0.9, 1.0, 1.2)
BIAS_MAX_GRID = (0.05, 0.1, 0.2, 0.35, 0.5, 0.75, 1.0, 1.5, 2.5, 5.0, 20.0, 1e6)


def mean_error(maps, pattern, exact: np.ndarray, options) -> float:
    import ltcrender

    image = ltcrender.render(maps, pattern, options=options).numpy()
    return float(np.mean([relative_rmse(image[k], exact[k]) for k in range(len(maps))]))


def flatness(values: np.ndarray, within: float = 5e-4) -> str:
    """How many grid cells are within ``within`` (absolute, 0.05 percentage points) of the best."""
    n = int(np.sum(values <= values.min() + within))
    return f"{n} of {values.size} grid cells are within {100 * within:.2f} points of the best."


def one_scale_text(values: np.ndarray) -> str:
    """The best of the grid cells of ``values [spec, diffuse]`` whose two scales are equal."""
    same = [(values[i, j], s) for i, s in enumerate(LOD_SCALE_GRID)
            for j, d in enumerate(LOD_SCALE_DIFFUSE_GRID) if s == d]
    e, s = min(same)
    return f"{100 * e:.2f} % at {s:g}"


def default_mark(rows, cols, row_value: float, col_value: float) -> dict:
    """``{(i, j): " (d)"}`` for the grid cell of the current defaults, ``{}`` when it is off the grid."""
    if row_value in rows and col_value in cols:
        return {(rows.index(row_value), cols.index(col_value)): " (d)"}
    return {}


def grid_table(report, rows, cols, values: np.ndarray, row_name: str, col_name: str, marks: dict) -> None:
    """A markdown table of ``values`` (fractions, printed in %), best cell in bold, marked cells starred."""
    best = np.unravel_index(np.argmin(values), values.shape)
    report(f"| {row_name} \\ {col_name} | " + " | ".join(f"{c:g}" for c in cols) + " |")
    report("|---|" + "---|" * len(cols))
    for i, r in enumerate(rows):
        cells = []
        for j in range(len(cols)):
            text = f"{100 * values[i, j]:.2f}" + marks.get((i, j), "")
            cells.append(f"**{text}**" if (i, j) == best else text)
        report(f"| {r:g} | " + " | ".join(cells) + " |")


def main(argv: list[str] | None = None) -> int:
    from ltcrender import ltc
    from reconstruct import procedural
    from reconstruct.patterns import bench_pattern

    argv = sys.argv[1:] if argv is None else argv
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     epilog="example: python benchmarks/calibrate_ltc.py --materials 16 --size 128")
    parser.add_argument("--materials", type=int, default=16, help="number of materials (default 16)")
    parser.add_argument("--first-seed", type=int, default=0, help="first training index (default 0)")
    parser.add_argument("--size", type=int, default=128, help="map size (default 128, as bench_render)")
    parser.add_argument("--pattern-size", type=int, default=256, help="pattern size (default 256)")
    parser.add_argument("--cache", type=Path, default=DEFAULT_CACHE,
                        help=f"exact-render cache (default {DEFAULT_CACHE})")
    parser.add_argument("--no-write", action="store_true", help="print only, leave BENCHMARKS.md alone")
    parser.add_argument("--benchmarks", type=Path, default=DEFAULT_BENCHMARKS)
    args = parser.parse_args(argv)

    lines: list[str] = []

    def report(line: str = "") -> None:
        print(line, flush=True)
        lines.append(line)

    t0 = time.perf_counter()
    seeds = [procedural.train_seed(args.first_seed + i) for i in range(args.materials)]
    maps = procedural.generate_batch(seeds, args.size)
    spec_only = maps.clone()
    spec_only[:, 3:6] = 0
    defaults = {"delta_a": ltc.DELTA_A, "delta_b": ltc.DELTA_B, "lod_scale": ltc.LOD_SCALE,
                "lod_scale_rough": ltc.LOD_SCALE_ROUGH, "lod_scale_diffuse": ltc.LOD_SCALE_DIFFUSE,
                "bias_max": ltc.BIAS_MAX}
    report("## LTC constants fitted to the exact renderer (`benchmarks/calibrate_ltc.py`)")
    report("")
    for line in machine_lines(["benchmarks/calibrate_ltc.py"] + argv):
        report(line)
    report(f"- materials: `procedural.train_seed({args.first_seed} .. {args.first_seed + args.materials - 1})` at "
           f"{args.size} x {args.size} (training range, disjoint from the benchmark's test seeds), default "
           f"`CaptureSetup()`, {args.pattern_size} x {args.pattern_size} patterns of "
           f"`reconstruct.patterns.bench_pattern`; error = mean over materials of RMSE / mean(exact)")
    report("- current defaults: " + ", ".join(f"{k.upper()}={v:g}" for k, v in defaults.items()))
    report("")

    patterns = {name: bench_pattern(name, args.pattern_size) for name in ("constant", "step", "smooth", "noise")}
    print("exact renders (cached in", args.cache, ")", flush=True)
    exact_spec, _ = exact_set(spec_only, patterns["constant"], args.cache, "specular-only constant")
    exact = {}
    for name in ("step", "smooth", "noise"):
        exact[name], metas = exact_set(maps, patterns[name], args.cache, name)
    report(f"- exact: automatic supersampling per material (SS = {', '.join(str(m['supersample']) for m in metas)}); "
           f"exact renders ready after {time.perf_counter() - t0:.0f} s")
    report("")

    # Stage 1: Eq. 6's (a, b).
    base = ltc.LTCOptions()
    err1 = np.array([[mean_error(spec_only, patterns["constant"], exact_spec,
                                 ltc.LTCOptions(delta_a=a, delta_b=b, lod_scale=base.lod_scale, bias_max=base.bias_max))
                      for b in DELTA_B_GRID] for a in DELTA_A_GRID])
    ia, ib = np.unravel_index(np.argmin(err1), err1.shape)
    best_a, best_b = DELTA_A_GRID[ia], DELTA_B_GRID[ib]
    marks = default_mark(DELTA_A_GRID, DELTA_B_GRID, defaults["delta_a"], defaults["delta_b"])
    report("### Stage 1: Eq. 6's (a, b), constant pattern, specular-only materials (relative RMSE, %)")
    report("")
    report("Delta(theta) = sigmoid(2 (a cos theta_v + b)); (d) marks the current default, bold the best.")
    report("")
    grid_table(report, DELTA_A_GRID, DELTA_B_GRID, err1, "a", "b", marks)
    d_default = mean_error(spec_only, patterns["constant"], exact_spec, base)
    no_delta = mean_error(spec_only, patterns["constant"], exact_spec, ltc.LTCOptions(delta_a=1e3, delta_b=0.0))
    report("")
    report(f"Best: a = {best_a:g}, b = {best_b:g}: {100 * err1[ia, ib]:.2f} % (defaults: {100 * d_default:.2f} %; "
           f"no correction, Delta = 1: {100 * no_delta:.2f} %). {flatness(err1)}")
    report("")

    # Stage 2: the two LOD scales (specular, diffuse) on the step and smooth patterns, for each
    # fetch; then BIAS_MAX at the best scales (it acts on the paper and peak fetches only).
    def objective(opts, names=("step", "smooth")) -> dict:
        return {n: mean_error(maps, patterns[n], exact[n], opts) for n in names}

    def options(fetch: str, spec: float, diffuse: float, bias_max: float, rough: float | None = None):
        return ltc.LTCOptions(fetch=fetch, delta_a=base.delta_a, delta_b=base.delta_b, lod_scale=spec,
                              lod_scale_rough=spec if rough is None else rough, lod_scale_diffuse=diffuse,
                              bias_max=bias_max)

    def grid_search(rows, cols, options_at):
        """Every cell's objective, the grid of their step/smooth means and the best cell's index."""
        per = [[objective(options_at(r, c)) for c in cols] for r in rows]
        err = np.array([[(c["step"] + c["smooth"]) / 2 for c in row] for row in per])
        return per, err, np.unravel_index(np.argmin(err), err.shape)

    def parts(c: dict) -> str:
        return f"step {100 * c['step']:.2f} %, smooth {100 * c['smooth']:.2f} %"

    # one specular scale for every roughness: the default is on this grid only if it is one too
    marks = (default_mark(LOD_SCALE_GRID, LOD_SCALE_DIFFUSE_GRID, defaults["lod_scale"], defaults["lod_scale_diffuse"])
             if defaults["lod_scale"] == defaults["lod_scale_rough"] else {})
    best = {}
    for fetch in ltc.FETCHES:
        per, err2, (i2, j2) = grid_search(LOD_SCALE_GRID, LOD_SCALE_DIFFUSE_GRID,
                                          lambda sp, d, f=fetch: options(f, sp, d, base.bias_max))
        spec, diffuse = LOD_SCALE_GRID[i2], LOD_SCALE_DIFFUSE_GRID[j2]
        per_r, err_r, (ir, jr) = grid_search(LOD_SCALE_GRID, LOD_SCALE_ROUGH_GRID,
                                             lambda sp, q, f=fetch, d=diffuse: options(f, sp, d, base.bias_max, q))
        glossy, rough = LOD_SCALE_GRID[ir], LOD_SCALE_ROUGH_GRID[jr]
        bias_errors = []
        if fetch != "original":
            bias_errors = [np.mean(list(objective(options(fetch, glossy, diffuse, bm, rough)).values()))
                           for bm in BIAS_MAX_GRID]
        bm = BIAS_MAX_GRID[int(np.argmin(bias_errors))] if bias_errors else base.bias_max
        best[fetch] = options(fetch, glossy, diffuse, bm, rough)
        report(f"### Stage 2 ({fetch} fetch): LOD_SCALE (specular) and LOD_SCALE_DIFFUSE, the default "
               f"a = {base.delta_a:g}, b = {base.delta_b:g}, BIAS_MAX = {base.bias_max:g}, full materials")
        report("")
        report("Mean of the step-edge and smooth patterns' mean relative RMSE (%); (d) the current default "
               "scales, bold the best.")
        report("")
        grid_table(report, LOD_SCALE_GRID, LOD_SCALE_DIFFUSE_GRID, err2, "specular", "diffuse", marks)
        report("")
        report(f"Best: LOD_SCALE = {spec:g}, LOD_SCALE_DIFFUSE = {diffuse:g}: {100 * err2[i2, j2]:.2f} % "
               f"({parts(per[i2][j2])}). {flatness(err2)} "
               f"One scale for both: {one_scale_text(err2)}.")
        report("")
        report(f"At LOD_SCALE_DIFFUSE = {diffuse:g}, the specular scale at roughness 0 (LOD_SCALE, rows) and at "
               "roughness 1 (LOD_SCALE_ROUGH, columns), linear in between; same objective (%):")
        report("")
        rough_marks = (default_mark(LOD_SCALE_GRID, LOD_SCALE_ROUGH_GRID, defaults["lod_scale"],
                                    defaults["lod_scale_rough"])
                       if defaults["lod_scale_diffuse"] == diffuse else {})
        grid_table(report, LOD_SCALE_GRID, LOD_SCALE_ROUGH_GRID, err_r, "r = 0", "r = 1", rough_marks)
        report("")
        report(f"Best: LOD_SCALE = {glossy:g}, LOD_SCALE_ROUGH = {rough:g}: {100 * err_r[ir, jr]:.2f} % "
               f"({parts(per_r[ir][jr])}), against "
               f"{100 * err2[i2, j2]:.2f} % with one specular scale.")
        if bias_errors:
            report("")
            report("BIAS_MAX at those scales: " + ", ".join(f"{b:g}: {100 * e:.2f}" for b, e in
                                                         zip(BIAS_MAX_GRID, bias_errors, strict=True))
                   + f" (%); best {bm:g} (1e6 switches Eq. 5's bias off).")
        report("")

    # Summary and the held-out noise pattern.
    report("### Summary (relative RMSE, mean over materials, %)")
    report("")
    report("| constants | step | smooth | noise (held out) | specular-only constant |")
    report("|---|---|---|---|---|")
    rows = [(f"current defaults ({ltc.LTCOptions().fetch} fetch)", ltc.LTCOptions())]
    for fetch, opts in best.items():
        rows.append((f"{fetch} fetch, its best: LOD_SCALE {opts.lod_scale:g}, LOD_SCALE_ROUGH "
                     f"{opts.lod_scale_rough:g}, LOD_SCALE_DIFFUSE {opts.lod_scale_diffuse:g}, "
                     f"BIAS_MAX {opts.bias_max:g}", opts))
    for label, opts in rows:
        e = objective(opts, ("step", "smooth", "noise"))
        c = mean_error(spec_only, patterns["constant"], exact_spec, opts)
        report(f"| {label} | {100 * e['step']:.2f} | {100 * e['smooth']:.2f} | {100 * e['noise']:.2f} "
               f"| {100 * c:.2f} |")
    report("")
    chosen = best[ltc.LTCOptions().fetch]
    report(f"**Best values: DELTA_A = {best_a:g}, DELTA_B = {best_b:g} (stage 1); with the default (a, b), "
           f"for the {chosen.fetch} fetch LOD_SCALE = {chosen.lod_scale:g}, LOD_SCALE_ROUGH = "
           f"{chosen.lod_scale_rough:g}, LOD_SCALE_DIFFUSE = {chosen.lod_scale_diffuse:g}, "
           f"BIAS_MAX = {chosen.bias_max:g}** "
           "(not applied to `ltcrender/ltc.py` by this script).")
    report("")
    report(load_line("at the end"))
    report(f"- wall time {time.perf_counter() - t0:.0f} s")
    if args.no_write:
        print(f"(not writing {args.benchmarks}: --no-write)")
    else:
        write_section(args.benchmarks, SECTION, "\n".join(lines))
        print(f"wrote the '{SECTION}' section of {args.benchmarks}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
