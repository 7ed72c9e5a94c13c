#!/usr/bin/env python
"""Refinement (``reconstruct.refine``, ``svbrdf-run --refine``) against the network alone, per
material, written into BENCHMARKS.md.

Shipped model, its pattern and setup, maps at its size (128 x 128), refinement options as
``svbrdf-run --refine`` uses them (200 steps, 30 s) unless a row says otherwise:

- *held-out, exact inputs*: ``procedural.test_seeds(count)``, rendered by the exact renderer
  (``bench_model``'s cache), the network's maps refined with free colour gains (the CLI's
  default) and with known exposure (gains fixed at 1);
- *outside set, exact inputs*: ``reconstruct.outside_set`` (smooth materials from outside the
  generator), the same two ways;
- *simulated photos*: ``bench_run``'s whole capture scenes (linear EXR, FOV mode) through
  ``run_photo`` with and without refinement (photos cached under ``--cache``);
- *from the truth*: the truth as the start, LTC-rendered inputs (the issue: it must stay within
  0.01 map RMSE) and exact-rendered ones (how far the LTC renderer's own error pulls it).

Figures per material: the re-render error against the input (relative, ``refine.rerender_error``,
the refined maps with their gains), the average map RMSE (encoded, ``metrics.map_rmse``) and each
map's, and the *novel-light* error: the relative RMSE of the maps' renders under the three point
lights of ``reconstruct.relight`` against the truth's (exact point-light renders, unlike the
capture's screen). Last, the time of one 256 x 256 refinement (a held-out material's LTC render,
the network's tiled prediction at 256).

Targets (issue 16): re-render error <= 0.5x the network's; average map RMSE <= 0.85x with no map
worse; novel lights better; a 256 x 256 sample in <= 30 s; from the truth on LTC inputs within
0.01.

    python benchmarks/bench_refine.py [--count 6] [--photos 3] [--cache /tmp/bench_cache] [--no-write]
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import tempfile
import time
from pathlib import Path

import torch
from bench_render import load_line, machine_lines
from benchmarks_md import write_section

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from ltcrender import render  # noqa: E402
from ltcrender.exact import render_point_light  # noqa: E402
from reconstruct import load_model, procedural  # noqa: E402
from reconstruct.metrics import map_rmse  # noqa: E402
from reconstruct.outside_set import outside_materials  # noqa: E402
from reconstruct.refine import RefineOptions, refine  # noqa: E402
from reconstruct.relight import relight_lights  # noqa: E402

SECTION = "refine"
MAPS = ("normal", "diffuse", "roughness", "specular")
RERENDER_TARGET, MAP_TARGET = 0.5, 0.85


def novel_light_error(maps: torch.Tensor, truth: torch.Tensor, setup) -> float:
    """Relative RMSE of ``maps [1, 10, H, W]`` rendered under the relighting point lights against
    the truth's, over the three lights together."""
    num = den = 0.0
    for _, position, intensity in relight_lights(setup):
        a = render_point_light(maps, position, intensity, setup)
        b = render_point_light(truth, position, intensity, setup)
        num += float(((a - b) ** 2).sum())
        den += float((b ** 2).sum())
    return math.sqrt(num / den)


def evaluate(name: str, truth: torch.Tensor, image: torch.Tensor, start: torch.Tensor, model,
             options: RefineOptions) -> dict:
    """One material ``[1, ...]``: the network's maps ``start`` refined against ``image``."""
    result = refine(start, image, model.pattern, model.setup, options)
    net_rmse, ref_rmse = map_rmse(start, truth), map_rmse(result.svbrdf, truth)
    return {"name": name, "rerender_net": float(result.error_before[0]), "rerender_ref": float(result.error_after[0]),
            "rmse_net": net_rmse, "rmse_ref": ref_rmse,
            "light_net": novel_light_error(start, truth, model.setup),
            "light_ref": novel_light_error(result.svbrdf, truth, model.setup),
            "steps": result.steps, "seconds": result.seconds, "stopped": result.stopped,
            "gains": result.gains[0].tolist()}


def evaluate_photo(name: str, truth: torch.Tensor, path: Path, model, out: Path) -> dict:
    from reconstruct.pipeline import RunOptions, run_photo

    plain = run_photo(path, out / "plain", model, RunOptions(mode="fov", fov_deg=70.0))
    refined = run_photo(path, out / "refined", model, RunOptions(mode="fov", fov_deg=70.0, refine=200))
    note = next(n for n in refined.notes if n.startswith("refinement:"))
    before, after = (float(v) for v in note.split("error ")[1].split(" (")[0].split(" -> "))
    return {"name": name, "rerender_net": before, "rerender_ref": after,
            "rmse_net": map_rmse(plain.svbrdf, truth), "rmse_ref": map_rmse(refined.svbrdf, truth),
            "light_net": novel_light_error(plain.svbrdf, truth, model.setup),
            "light_ref": novel_light_error(refined.svbrdf, truth, model.setup),
            "steps": int(note.split("(")[1].split(" steps")[0]), "seconds": refined.timings["refinement"],
            "stopped": "time" if "time limit" in note else "steps", "gains": [float("nan")] * 3}


def table(title: str, rows: list[dict]) -> tuple[list[str], dict]:
    lines = [f"#### {title}", "",
             "| material | re-render net -> refined | avg map RMSE net -> refined | " + " | ".join(MAPS)
             + " | novel lights net -> refined | steps, s | gains |",
             "|---|---|---|" + "---|" * len(MAPS) + "---|---|---|"]
    for r in rows:
        maps = " | ".join(f"{r['rmse_net'][m]:.3f} -> {r['rmse_ref'][m]:.3f}" for m in MAPS)
        gains = ", ".join(f"{g:.2f}" for g in r["gains"]) if not math.isnan(r["gains"][0]) else "(see note)"
        lines.append(f"| {r['name']} | {r['rerender_net']:.4f} -> {r['rerender_ref']:.4f} "
                     f"({r['rerender_ref'] / r['rerender_net']:.2f}x) | {r['rmse_net']['average']:.4f} -> "
                     f"{r['rmse_ref']['average']:.4f} ({r['rmse_ref']['average'] / r['rmse_net']['average']:.2f}x) | "
                     f"{maps} | {r['light_net']:.4f} -> {r['light_ref']:.4f} | {r['steps']}, {r['seconds']:.1f} "
                     f"({r['stopped']}) | {gains} |")
    pooled = {k: statistics.mean(r[k] for r in rows)
              for k in ("rerender_net", "rerender_ref", "light_net", "light_ref")}
    for m in (*MAPS, "average"):
        pooled[f"net {m}"] = statistics.mean(r["rmse_net"][m] for r in rows)
        pooled[f"ref {m}"] = statistics.mean(r["rmse_ref"][m] for r in rows)
    re_ratio = pooled["rerender_ref"] / pooled["rerender_net"]
    map_ratio = pooled["ref average"] / pooled["net average"]
    worse = [m for m in MAPS if pooled[f"ref {m}"] > pooled[f"net {m}"]]
    lines += ["", f"Means: re-render {pooled['rerender_net']:.4f} -> {pooled['rerender_ref']:.4f} "
              f"(**{re_ratio:.2f}x**, target <= {RERENDER_TARGET}); average map RMSE {pooled['net average']:.4f} -> "
              f"{pooled['ref average']:.4f} "
              f"(**{map_ratio:.2f}x**, target <= {MAP_TARGET}); maps worse: {', '.join(worse) or 'none'}; novel lights "
              f"{pooled['light_net']:.4f} -> {pooled['light_ref']:.4f}.", ""]
    pooled.update(re_ratio=re_ratio, map_ratio=map_ratio, worse=worse)
    return lines, pooled


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                epilog="example: python benchmarks/bench_refine.py --count 3 --photos 1 --no-write")
    p.add_argument("--count", type=int, default=6, help="held-out materials (default 6)")
    p.add_argument("--photos", type=int, default=3, help="simulated photos (default 3; 0: none)")
    p.add_argument("--outside", type=int, default=17, help="outside-set materials (default all 17)")
    p.add_argument("--cache", type=Path, default=Path("/tmp/bench_cache"))
    p.add_argument("--no-write", action="store_true")
    args = p.parse_args(argv)
    import bench_model
    import bench_run

    header = machine_lines([str(Path(__file__).relative_to(ROOT)), *argv])
    model = load_model()
    size = int(model.info.get("size", 128))
    default, known = RefineOptions(), RefineOptions(gains=False)
    body = ["## Refinement against the photo (`benchmarks/bench_refine.py`)", "", *header, ""]
    summary = {}

    seeds = procedural.test_seeds(args.count)
    truth = torch.stack([procedural.generate(s, size) for s in seeds])
    exact, _ = bench_model.exact_renders(truth, seeds, model.pattern, model.setup, model.pattern_kind, args.cache)
    with torch.no_grad():
        net = model.predict(exact)
    names, outside = outside_materials(size)
    names, outside = names[:args.outside], outside[:args.outside]
    outside_exact, _ = bench_model.exact_renders(outside, names, model.pattern, model.setup, model.pattern_kind,
                                                 args.cache)
    with torch.no_grad():
        outside_net = model.predict(outside_exact)
    for label, opts in (("free colour gains (svbrdf-run's default)", default), ("known exposure (gains fixed)", known)):
        for set_name, tr, img, start, labels in (("held-out, exact inputs", truth, exact, net, [str(s) for s in seeds]),
                                                 ("outside set, exact inputs", outside, outside_exact, outside_net,
                                                  names)):
            rows = []
            for k, name in enumerate(labels):
                rows.append(evaluate(name, tr[k:k + 1], img[k:k + 1], start[k:k + 1], model, opts))
                print(f"{set_name}, {label}: {name} done", file=sys.stderr, flush=True)
            lines, pooled = table(f"{set_name}, {label}", rows)
            body += lines
            summary[f"{set_name}, {label}"] = pooled

    if args.photos:
        rows = []
        full = [procedural.generate(s, bench_run.MAP_SIZE) for s in seeds[:args.photos]]
        from reconstruct.evaluation import resample_maps
        from reconstruct.imageio import write_exr

        with tempfile.TemporaryDirectory() as tmp:
            tmp = Path(tmp)
            for k, seed in enumerate(seeds[:args.photos]):
                linear = bench_run._photo(full[k], model, seed, args.cache)
                exr = tmp / f"{seed}.exr"
                write_exr(exr, {"R": linear[..., 0], "G": linear[..., 1], "B": linear[..., 2]})
                rows.append(evaluate_photo(str(seed), resample_maps(full[k], size)[None], exr, model, tmp / str(seed)))
                print(f"photo {seed} done", file=sys.stderr, flush=True)
        lines, pooled = table("simulated photos (bench_run's scenes, linear EXR, svbrdf-run --refine)", rows)
        body += lines
        summary["photos"] = pooled

    ltc_truth = render(truth, model.pattern, model.setup)
    drift = {"LTC": [], "exact": []}
    for k in range(len(seeds)):
        for kind, image in (("LTC", ltc_truth), ("exact", exact)):
            r = refine(truth[k:k + 1], image[k:k + 1], model.pattern, model.setup, default)
            drift[kind].append(map_rmse(r.svbrdf, truth[k:k + 1])["average"])
    body += ["#### From the truth", "",
             "Average map RMSE of the refined truth (free gains): LTC-rendered inputs "
             + ", ".join(f"{v:.4f}" for v in drift["LTC"]) + f" (max {max(drift['LTC']):.4f}, target <= 0.01); "
             "exact-rendered inputs " + ", ".join(f"{v:.4f}" for v in drift["exact"])
             + f" (max {max(drift['exact']):.4f}: what the LTC renderer's own error pulls it by).", ""]

    from reconstruct.inference import predict_maps

    big_truth = procedural.generate(seeds[0], 256)[None]
    # the online render as the input: an exact one at 256 x 256 takes hours here (glossy lobes are
    # supersampled per screen texel), and the timing does not depend on it
    big_exact = render(big_truth, model.pattern, model.setup)
    with torch.no_grad():
        big_net = predict_maps(model, big_exact, size=256)
    start = time.perf_counter()
    big = refine(big_net, big_exact, model.pattern, model.setup, default)
    wall = time.perf_counter() - start
    untimed = refine(big_net, big_exact, model.pattern, model.setup, RefineOptions(time_limit=None))
    body += ["#### 256 x 256", "",
             f"One held-out material ({seeds[0]}) at 256 x 256 (LTC input, tiled prediction): the default refinement "
             f"took **{wall:.1f} s** ({big.steps} of 200 steps, stopped by {big.stopped}; target <= 30 s), re-render "
             f"{float(big.error_before[0]):.4f} -> {float(big.error_after[0]):.4f}, average map RMSE "
             f"{map_rmse(big_net, big_truth)['average']:.4f} -> {map_rmse(big.svbrdf, big_truth)['average']:.4f}; "
             f"all 200 steps without the limit: {untimed.seconds:.1f} s, re-render "
             f"{float(untimed.error_after[0]):.4f}, "
             f"map RMSE {map_rmse(untimed.svbrdf, big_truth)['average']:.4f}.", "", load_line("at end")]
    text = "\n".join(body)
    print(text)
    if not args.no_write:
        write_section(ROOT / "BENCHMARKS.md", SECTION, text)
        print(f"wrote the {SECTION!r} section of BENCHMARKS.md", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
