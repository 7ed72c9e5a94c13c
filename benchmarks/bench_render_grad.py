#!/usr/bin/env python
"""The online renderer's gradient with respect to the maps: speed and accuracy, into BENCHMARKS.md.

(a) Speed: ``ltcrender.render`` forward + ``.backward()`` of a random linear functional of the
image, 8 procedural materials of 128 x 128 under a 256 x 256 pattern, float build, in three
arms measured interleaved in one run (medians after a warm-up): the pattern requires grad (the
training case before this gradient existed: the baseline), the maps and the pattern require grad,
and the maps only. The target: maps and pattern at most 2x the pattern alone.

(b) Accuracy, float64 build: every map's gradient against the torch oracle's autograd
(``ltcrender.torch_ltc.render_torch``) and against central finite differences (step 1e-6, a
random direction per map), on procedural materials with their normals tilted at random up to
``--tilt`` degrees under a smooth pattern; the float32 build against the float64 oracle. Errors
are max |a - b| / max |b| per map (oracle) and |<g, d> - fd| / |fd| (finite differences).

Example::

    python benchmarks/bench_render_grad.py                  # full run, writes BENCHMARKS.md
    python benchmarks/bench_render_grad.py --reps 5 --no-write
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch
from bench_render import load_line, machine_lines
from benchmarks_md import write_section

REPO = Path(__file__).resolve().parents[1]
DEFAULT_BENCHMARKS = REPO / "BENCHMARKS.md"
SECTION = "render_grad"
SPEED_RATIO_TARGET = 2.0
ORACLE_TARGET = 1e-4
FD_TARGET = 1e-3
MAPS = {"normal": slice(0, 3), "diffuse": slice(3, 6), "roughness": slice(6, 7), "specular": slice(7, 10)}


def smooth_pattern(hp: int, wp: int, dtype=torch.float64) -> torch.Tensor:
    y, x = torch.meshgrid((torch.arange(hp, dtype=torch.float64) + 0.5) / hp,
                          (torch.arange(wp, dtype=torch.float64) + 0.5) / wp, indexing="ij")
    p = torch.stack([0.5 + 0.4 * torch.sin(3 * x + 1) * torch.cos(2 * y), 0.2 + 0.7 * x * y,
                     0.5 + 0.3 * torch.cos(4 * y - 2 * x)])
    return p.to(dtype).contiguous()


def tilted_materials(seeds: list[int], size: int, tilt_deg: float) -> torch.Tensor:
    """Procedural materials (float64) with each normal replaced by one tilted up to tilt_deg in a
    random direction, albedos and roughness moved inside [0.02, 0.98] (finite differences step
    both ways)."""
    from reconstruct.procedural import generate_batch

    maps = generate_batch(seeds, size).double()
    g = torch.Generator().manual_seed(sum(seeds))
    tilt = np.radians(tilt_deg) * torch.rand(len(seeds), size, size, generator=g, dtype=torch.float64).sqrt()
    phi = 2 * np.pi * torch.rand(len(seeds), size, size, generator=g, dtype=torch.float64)
    maps[:, 0] = tilt.sin() * phi.cos()
    maps[:, 1] = tilt.sin() * phi.sin()
    maps[:, 2] = tilt.cos()
    maps[:, 3:10] = maps[:, 3:10].clamp(0.02, 0.98)
    return maps


# --------------------------------------------------------------------------- speed
def speed(reps: int) -> dict:
    from ltcrender import render
    from reconstruct.procedural import generate_batch

    svbrdf = generate_batch(list(range(8)), 128)
    pattern = torch.rand(3, 256, 256, generator=torch.Generator().manual_seed(0))
    weights = torch.randn(8, 3, 128, 128, generator=torch.Generator().manual_seed(1))
    arms = {"pattern": (False, True), "maps + pattern": (True, True), "maps": (True, False)}
    times: dict = {arm: {"forward": [], "backward": [], "total": []} for arm in arms}
    for rep in range(reps + 2):  # the first two are warm-up (program builds, buffer pools)
        for arm, (maps_grad, pattern_grad) in arms.items():
            s = svbrdf.clone().requires_grad_(maps_grad)
            p = pattern.clone().requires_grad_(pattern_grad)
            t0 = time.perf_counter()
            image = render(s, p)
            t1 = time.perf_counter()
            (image * weights).sum().backward()
            t2 = time.perf_counter()
            if rep >= 2:
                times[arm]["forward"].append(t1 - t0)
                times[arm]["backward"].append(t2 - t1)
                times[arm]["total"].append(t2 - t0)
    return {arm: {k: statistics.median(v) for k, v in t.items()} for arm, t in times.items()}


# --------------------------------------------------------------------------- accuracy
def grad_of(renderer, svbrdf, pattern, setup, opts, weights):
    s = svbrdf.clone().requires_grad_(True)
    (g,) = torch.autograd.grad((renderer(s, pattern, setup, options=opts) * weights).sum(), s)
    return g


def accuracy(tilt: float, size: int) -> list[dict]:
    from ltcrender import CaptureSetup, render
    from ltcrender.ltc import LTCOptions
    from ltcrender.torch_ltc import render_torch

    rows = []
    setups = {"default": CaptureSetup(),
              "perturbed": CaptureSetup(light_shift=(0.05, -0.03), light_tilt=(0.05, -0.08), intensity=1.3)}
    pattern = smooth_pattern(64, 64)
    for fetch in ("peak", "paper", "original"):
        for setup_name, setup in setups.items():
            svbrdf = tilted_materials([11, 12, 13, 14], size, tilt)
            g = torch.Generator().manual_seed(5)
            w = torch.randn(len(svbrdf), 3, size, size, generator=g, dtype=torch.float64)
            opts = LTCOptions(fetch=fetch, precision="double")
            ours = grad_of(render, svbrdf, pattern, setup, opts, w)
            ref = grad_of(render_torch, svbrdf, pattern, setup, opts, w)
            ours32 = grad_of(render, svbrdf.float(), pattern.float(), setup, LTCOptions(fetch=fetch), w.float())

            def loss(x, opts=opts, setup=setup, w=w):
                return float((render(x, pattern, setup, options=opts) * w).sum())

            row = {"fetch": fetch, "setup": setup_name}
            for name, sl in MAPS.items():
                scale = ref[:, sl].abs().max()
                row[f"oracle {name}"] = float((ours[:, sl] - ref[:, sl]).abs().max() / scale)
                row[f"float32 {name}"] = float((ours32[:, sl].double() - ref[:, sl]).abs().max() / scale)
                d = torch.zeros_like(svbrdf)
                d[:, sl] = 2 * torch.rand(d[:, sl].shape, generator=g, dtype=torch.float64) - 1
                h = 1e-6
                fd = (loss(svbrdf + h * d) - loss(svbrdf - h * d)) / (2 * h)
                row[f"fd {name}"] = abs(float((ours * d).sum()) - fd) / abs(fd)
            rows.append(row)
            print(f"  {fetch} {setup_name}: oracle max {max(v for k, v in row.items() if k.startswith('oracle')):.1e}, "
                  f"fd max {max(v for k, v in row.items() if k.startswith('fd ')):.1e}, "
                  f"float32 max {max(v for k, v in row.items() if k.startswith('float32')):.1e}", flush=True)
    return rows


# --------------------------------------------------------------------------- report
def report(argv: list[str], sp: dict, rows: list[dict], args, header: list[str], end_load: str) -> tuple[str, bool]:
    ratio = sp["maps + pattern"]["total"] / sp["pattern"]["total"]
    worst = {kind: max(r[f"{kind} {m}"] for r in rows for m in MAPS) for kind in ("oracle", "fd", "float32")}
    ok = ratio <= SPEED_RATIO_TARGET and worst["oracle"] <= ORACLE_TARGET and worst["fd"] <= FD_TARGET
    lines = ["## Online renderer: gradient with respect to the maps (`benchmarks/bench_render_grad.py`)", "",
             *header, end_load, "",
             "### Speed: forward + backward, 8 x 128^2 maps, 256^2 pattern, float build", "",
             "Three arms interleaved in one run; medians of "
             f"{args.reps} repetitions after 2 warm-up rounds; `.backward()` of a random linear functional "
             "of the image, with whichever inputs require grad.", "",
             "| requires grad | forward (s) | backward (s) | total (s) | vs pattern only |",
             "|---|---|---|---|---|"]
    base = sp["pattern"]["total"]
    for arm, t in sp.items():
        lines.append(f"| {arm} | {t['forward']:.4f} | {t['backward']:.4f} | {t['total']:.4f} "
                     f"| {t['total'] / base:.2f}x |")
    lines += ["", f"Maps and pattern cost **{ratio:.2f}x** the pattern alone "
              f"(target <= {SPEED_RATIO_TARGET:g}x: {'met' if ratio <= SPEED_RATIO_TARGET else 'NOT met'}).", "",
              f"### Accuracy, float64 build (materials of {args.size}^2 with normals tilted up to "
              f"{args.tilt:g} degrees, smooth 64^2 pattern)", "",
              "Per map: max relative error against the torch oracle's autograd, relative error of a directional "
              "derivative against central differences (step 1e-6), and the float32 build against the float64 oracle.",
              "", "| fetch | setup | " + " | ".join(f"oracle {m}" for m in MAPS) + " | "
              + " | ".join(f"FD {m}" for m in MAPS) + " | float32 worst |",
              "|---|---|" + "---|" * (2 * len(MAPS) + 1)]
    for r in rows:
        lines.append(f"| {r['fetch']} | {r['setup']} | "
                     + " | ".join(f"{r[f'oracle {m}']:.1e}" for m in MAPS) + " | "
                     + " | ".join(f"{r[f'fd {m}']:.1e}" for m in MAPS) + " | "
                     + f"{max(r[f'float32 {m}'] for m in MAPS):.1e} |")
    lines += ["", f"Worst: oracle {worst['oracle']:.1e} (target <= {ORACLE_TARGET:g}), finite differences "
              f"{worst['fd']:.1e} (target <= {FD_TARGET:g}), float32 against the float64 oracle "
              f"{worst['float32']:.1e}."]
    return "\n".join(lines), ok


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog="example: python benchmarks/bench_render_grad.py --reps 5 --no-write")
    ap.add_argument("--reps", type=int, default=15, help="timed repetitions per arm (default 15)")
    ap.add_argument("--size", type=int, default=24, help="accuracy materials' size (default 24)")
    ap.add_argument("--tilt", type=float, default=35.0, help="largest normal tilt of the accuracy materials, degrees")
    ap.add_argument("--benchmarks", type=Path, default=DEFAULT_BENCHMARKS, help="BENCHMARKS.md to update")
    ap.add_argument("--no-write", action="store_true", help="print only")
    args = ap.parse_args(argv)
    if args.reps < 1 or args.size < 2:
        ap.error("--reps must be >= 1 and --size >= 2")
    header = machine_lines([str(Path(__file__).relative_to(REPO)), *argv])
    print("speed ...", flush=True)
    sp = speed(args.reps)
    for arm, t in sp.items():
        print(f"  {arm}: forward {t['forward']:.4f} s, backward {t['backward']:.4f} s, total {t['total']:.4f} s",
              flush=True)
    print("accuracy ...", flush=True)
    rows = accuracy(args.tilt, args.size)
    body, ok = report(argv, sp, rows, args, header, load_line("at end"))
    print(body)
    if not args.no_write:
        write_section(args.benchmarks, SECTION, body)
        print(f"wrote the {SECTION!r} section of {args.benchmarks}")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
