#!/usr/bin/env python
"""What refinement against the photo could reach under each model's capture: the linear bound.

Issue 16 asks the refinement for an average map RMSE of 0.85x the network's. Under the shipped
pattern the best linear estimator (the Wiener update, knowing the network's error covariance) reaches
0.86 to 0.89x even where the renderer is linear in the maps (BENCHMARKS.md refine-study,
refine-limits), so no refinement meets the target there. This asks whether a screen that carries
more (the red y ramp of ``patterns.with_y_ramp``) moves that bound, each model under its own
pattern: for every ``--models 'LABEL=PATH'``, on bench_refine's tuning materials (training-range
seeds, none of the benchmark's; ``bench_refine.tuning_set``, exact-rendered, area-downsampled to
``--size``), ``bench_refine.linear_study`` at the network's maps: the network's per-map error in the
Jacobian's parameters, the share of each map's error the image sees at all, and the Wiener update
from the linearised image and from the actual residual, as a ratio of the network's average. Writes
the section <!-- refine-bound:begin --> ... <!-- refine-bound:end --> of BENCHMARKS.md.

    python benchmarks/refine_bound.py --models 'shipped=reconstruct/data/model.pt' 'red y=runs/.../model.pt'
                                      [--tuning 8] [--size 64] [--cache /tmp/bench_cache] [--no-write]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from bench_refine import MAP_TARGET, MAPS, SEEN_ROW, linear_study, tuning_set, wiener_ratios
from bench_render import load_line, machine_lines
from benchmarks_md import write_section

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from reconstruct import load_model  # noqa: E402

SECTION = "refine-bound"


def bound_row(label: str, rows: list[tuple[str, dict]]) -> str:
    """One table row of a model's linear study: network error per map, share seen per map, the
    Wiener update's average from the linearised image and the actual residual (x the network's)."""
    table = dict(rows)
    net, seen = table["network"], table[SEEN_ROW]
    ratios = wiener_ratios(table).values()
    return (f"| {label} | " + " | ".join(f"{net[m]:.4f}" for m in MAPS) + f" | {net['average']:.4f} | "
            + " / ".join(f"{100 * seen[m]:.0f}" for m in MAPS) + " % | "
            + " | ".join(f"{r:.3f}x" for r in ratios) + " |")


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--models", nargs="+", required=True, help="'LABEL=PATH' per model (each under its own pattern)")
    p.add_argument("--tuning", type=int, default=8, help="tuning materials (default 8, as the refine study)")
    p.add_argument("--size", type=int, default=64, help="map size of the linear study (default 64)")
    p.add_argument("--cache", type=Path, default=Path("/tmp/bench_cache"))
    p.add_argument("--no-write", action="store_true")
    args = p.parse_args(argv)
    header = machine_lines([str(Path(__file__).relative_to(ROOT)), *argv])
    lines = [f"## Refinement's linear bound per capture (`{Path(__file__).relative_to(ROOT)}`)", "", *header, "",
             f"{args.tuning} tuning materials (bench_refine's: training-range seeds, none of the benchmark's), "
             f"made at 128 x 128, exact-rendered under each model's own pattern, area-downsampled to {args.size} x "
             f"{args.size}; each model's maps from its photo. Per-map error in the Jacobian's parameters "
             "(`bench_refine.linear_study`), the share of each map's squared error the image sees (normal / diffuse "
             "/ roughness / specular), and the Wiener update's average map RMSE as a ratio of the network's: from the "
             "linearised image (what a refinement could reach if the renderer were linear in the maps) and from the "
             f"actual residual. Issue 16's target: {MAP_TARGET}x.", "",
             "| model | normal | diffuse | roughness | specular | average | seen | Wiener, linearised image | "
             "Wiener, actual residual |", "|---|---|---|---|---|---|---|---|---|"]
    for spec in args.models:
        label, _, path = spec.partition("=")
        model = load_model(path)
        _, truth, photo, net = tuning_set(model, args.tuning, args.size, args.cache)
        lines.append(bound_row(label, linear_study(net, truth, photo, model)))
        print(lines[-1], file=sys.stderr, flush=True)
    lines += ["", load_line("at end")]
    text = "\n".join(lines)
    print(text)
    if not args.no_write:
        write_section(ROOT / "BENCHMARKS.md", SECTION, text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
