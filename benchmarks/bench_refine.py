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

Two more parts, each its own block inside the section (``--part``; ``main`` is the above):

- ``tiled``: a 512 x 512 sample (a held-out material's LTC render, the network's prediction on its
  25 tiles) refined as a whole (``refine``, what ``svbrdf-run`` does up to
  ``refine.WHOLE_MAX_PIXELS``) and tile by tile (``refine_tiled``, ``--refine-tiles``), under the
  default limit and without it: time, steps, re-render error, map RMSE and the refinement's peak
  memory (each run in a fresh process, its peak resident memory reset after the kernels are built);
- ``limits``: two candidate causes of the study's finding, on the tuning materials at the model's
  size: the online renderer's own error (the same refinement against LTC-rendered photos, where
  its renderer is exact) and the want of a learned prior (the refinement in the network's weight
  space, test-time adaptation as in Gao et al. 2019's deep inverse rendering, with the per-pixel
  refinement's data and prior terms) or of a shared-material prior (k-means regions of the
  network's maps sharing one roughness correction, :func:`region_refine`), the last also on
  ``--count`` held-out materials and the outside set, since it was chosen on the tuning materials;
  and a prior of the network's full error covariance across the maps' encoded channels
  (``refine.prior_whitening``, estimated on ``CALIBRATION_COUNT`` other training-range materials)
  in place of one width per map;
- ``study``: why the maps do not get better, on *tuning* materials (training-range seeds
  ``TUNING_SEED_START + k``, none of the benchmark's, never the outside set), at 64 x 64
  (``--study-size``) with exact inputs: a linearised analysis at the network's maps (how much of each map's error the
  image sees at all, and what the best linear estimators would reach) and the refinement under
  other prior widths, image sigma, smoothness, free maps and a low-resolution correction, per map
  with the direction the correction takes against the error.

    python benchmarks/bench_refine.py [--part main|tiled|study|limits|all] [--count 6] [--photos 3]
                                      [--tuning 6] [--study-size 64] [--cache /tmp/bench_cache] [--no-write]
"""

from __future__ import annotations

import argparse
import math
import multiprocessing
import re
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
from reconstruct.refine import RefineOptions, refine, refine_tiled, rerender_error  # noqa: E402
from reconstruct.relight import relight_lights  # noqa: E402

SECTION = "refine"
PARTS = ("main", "tiled", "study", "limits")
MAPS = ("normal", "diffuse", "roughness", "specular")
RERENDER_TARGET, MAP_TARGET = 0.5, 0.85
TILED_SIZE = 512
TUNING_SEED_START = 500_000_000  # training range, far beyond the ~10^5 seeds the shipped model saw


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


def main_part(args, model, header: list[str]) -> str:
    """The per-material tables, from the truth and 256 x 256 (module docstring)."""
    import bench_model
    import bench_run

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
    return "\n".join(body)


# --------------------------------------------------------------------------- 512 x 512, whole and tiled
def _status_kib(field: str) -> int:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return int(line.split()[1])
    return -1


def tiled_run(job: dict) -> dict:
    """One refinement of the tiled part, in a fresh process (``job``: the inputs, ``tiles``, the
    options): its figures and its peak resident memory above the start's."""
    import torch as t

    from ltcrender import render as render_

    maps, photo, pattern, setup = job["net"], job["photo"], job["pattern"], job["setup"]
    corner = maps[..., :1, :1].clone().requires_grad_(True)  # kernels built, torch.optim imported
    render_(corner, pattern, setup).sum().backward()
    t.optim.Adam([corner])
    try:  # reset the peak resident memory (VmHWM) to the current, so the peak is the refinement's
        Path("/proc/self/clear_refs").write_text("5")
    except OSError:
        pass
    base = _status_kib("VmRSS")
    if job["tiles"]:
        result = refine_tiled(maps, photo, pattern, setup, job["tile"], job["options"])
    else:
        result = refine(maps, photo, pattern, setup, job["options"])
    return {"svbrdf": result.svbrdf, "steps": result.steps, "tiles": result.tiles, "seconds": result.seconds,
            "stopped": result.stopped, "before": float(result.error_before[0]), "after": float(result.error_after[0]),
            "memory_mib": (_status_kib("VmHWM") - base) / 1024}


def tiled_part(args, model, header: list[str]) -> str:
    """512 x 512 as a whole and tile by tile (module docstring)."""
    from reconstruct.inference import predict_maps, tile_layout, training_size

    seed = procedural.test_seeds(1)[0]
    truth = procedural.generate(seed, TILED_SIZE)[None]
    # the online render as the input: an exact one at 512 x 512 takes hours here
    photo = render(truth, model.pattern, model.setup)
    with torch.no_grad():
        net = predict_maps(model, photo, size=TILED_SIZE)
    tile = training_size(model)
    n = len(tile_layout(TILED_SIZE, tile))
    variants = [("whole sample, 200 steps, 30 s (svbrdf-run --size 512 --refine)", False, RefineOptions()),
                ("tiles, 200 steps in all, 30 s (--refine-tiles)", True, RefineOptions()),
                (f"tiles, {200 * n} steps (200 a tile), 30 s", True, RefineOptions(steps=200 * n)),
                ("whole sample, 200 steps, no time limit", False, RefineOptions(time_limit=None)),
                (f"tiles, {200 * n} steps (200 a tile), no time limit", True,
                 RefineOptions(steps=200 * n, time_limit=None))]
    net_rmse, net_light = map_rmse(net, truth), novel_light_error(net, truth, model.setup)
    lines = ["### 512 x 512: the whole sample or tile by tile", "", *header, "",
             f"One held-out material ({seed}) at {TILED_SIZE} x {TILED_SIZE}, its LTC render as the input (an exact "
             f"one takes hours here), the network's prediction on its {n} tiles of {tile} x {tile}; each refinement in "
             "a fresh process. Memory: the refinement's peak resident memory above the process's before it "
             f"(the kernels built). The network alone: average map RMSE {net_rmse['average']:.4f}, novel lights "
             f"{net_light:.4f}.", "",
             "| refinement | steps | seconds (stopped by) | re-render net -> refined | avg map RMSE | novel lights "
             "| peak memory |", "|---|---|---|---|---|---|---|"]
    context = multiprocessing.get_context("spawn")
    for label, tiles, options in variants:
        job = {"net": net, "photo": photo, "pattern": model.pattern, "setup": model.setup, "tiles": tiles,
               "tile": tile, "options": options}
        with context.Pool(1) as pool:
            r = pool.apply(tiled_run, (job,))
        rmse = map_rmse(r["svbrdf"], truth)["average"]
        on = f" on {r['tiles']} tiles" if r["tiles"] > 1 else ""
        lines.append(f"| {label} | {r['steps']}{on} | "
                     f"{r['seconds']:.1f} ({r['stopped']}) | {r['before']:.4f} -> {r['after']:.4f} "
                     f"({r['after'] / r['before']:.2f}x) | {rmse:.4f} ({rmse / net_rmse['average']:.2f}x) | "
                     f"{novel_light_error(r['svbrdf'], truth, model.setup):.4f} | {r['memory_mib']:.0f} MiB |")
        print(f"tiled part: {label} done", file=sys.stderr, flush=True)
    lines += ["", load_line("at end")]
    return "\n".join(lines)


# --------------------------------------------------------------------------- why the maps do not move
def parameter_error(start: torch.Tensor, truth: torch.Tensor) -> torch.Tensor:
    """``[B, H, W, 9]``: ``truth - start`` in the Jacobian's encoded parameters
    (``identifiability.local_jacobian``: the normal as two offsets along its tangent basis, a unit
    offset one unit of encoded normal; then encoded diffuse, roughness, encoded specular)."""
    from reconstruct.identifiability import _tangent_basis, encoded_parts

    t1, t2 = _tangent_basis(start[:, 0:3])
    d = truth[:, 0:3] - start[:, 0:3]
    es, et = encoded_parts(start), encoded_parts(truth)
    return torch.cat([(d * t1).sum(1, keepdim=True) / 2, (d * t2).sum(1, keepdim=True) / 2,
                      *(et[m] - es[m] for m in ("diffuse", "roughness", "specular"))], 1).permute(0, 2, 3, 1)


def parameter_rmse(e: torch.Tensor) -> dict[str, float]:
    """Per-map RMSE (per encoded channel, as ``map_rmse``) of a parameter error ``[..., 9]``; the
    normal's from its two tangent offsets (its radial part is second order)."""
    from reconstruct.identifiability import PARAMETER_SLICES

    out = {m: float((e[..., PARAMETER_SLICES[m]] ** 2).sum(-1).mean().div(1 if m == "roughness" else 3).sqrt())
           for m in MAPS}
    out["average"] = sum(out.values()) / len(MAPS)
    return out


SEEN_ROW = "share of the error the image sees"  # linear_study's rows, by label
WIENER_LABEL = "the error's covariance (Wiener)"
SOURCES = ("linearised image", "actual residual")  # what the linear updates are driven by


def wiener_row(source: str) -> str:
    """The label of linear_study's Wiener-update row driven by ``source`` (one of :data:`SOURCES`)."""
    return f"linear update, {WIENER_LABEL}, {source}"


def wiener_ratios(table: dict[str, dict]) -> dict[str, float]:
    """Per source, the Wiener update's average map RMSE over the network's, from linear_study's rows
    as a dict."""
    return {source: table[wiener_row(source)]["average"] / table["network"]["average"] for source in SOURCES}


def linear_study(net: torch.Tensor, truth: torch.Tensor, photo: torch.Tensor, model) -> list[tuple[str, dict]]:
    """The network's maps linearised (module docstring): rows ``(label, per-map RMSE or share)``.

    Each pixel's whitened Jacobian ``J`` (3 x 9, the refinement's noise: ``image_sigma``) at the
    network's maps; ``e`` the network's parameter error. *Seen*: the share of each map's squared
    error in the row space of ``J`` (what the image responds to at all). Then the linear MAP update
    ``delta = W J^T (J W J^T + I)^-1 y`` with ``y`` the error's image, either its linearisation
    ``J e`` (a renderer linear in the maps) or the actual residual ``(photo - render(net)) / sigma``,
    for ``W`` the refinement's prior widths, the network's actual error scale per map (the best
    diagonal prior), the error's full covariance (the best linear estimator, Wiener), and that for a
    correction constant over 2 x 2 pixels (the pixels' errors inside a block as part of the noise)."""
    from reconstruct.identifiability import NOISE_RELATIVE, PARAMETER_SLICES, Oracle, local_jacobian, noise_sigma
    from reconstruct.refine import IMAGE_SIGMA, PRIOR_SIGMA

    jac = local_jacobian(net, Oracle(model.pattern, model.setup)).double()
    sigma = (noise_sigma(photo) * (IMAGE_SIGMA / NOISE_RELATIVE)).permute(0, 2, 3, 1)[..., None].double()
    jw = jac / sigma
    e = parameter_error(net, truth).double()
    with torch.no_grad():
        residual = ((photo - render(net, model.pattern, model.setup)).permute(0, 2, 3, 1)[..., None].double()
                    / sigma)
    rows = [("network", parameter_rmse(e))]
    seen = (torch.linalg.pinv(jw) @ jw @ e[..., None])[..., 0]
    rows.append((SEEN_ROW,
                 {m: float((seen[..., PARAMETER_SLICES[m]] ** 2).sum() / (e[..., PARAMETER_SLICES[m]] ** 2).sum())
                  for m in MAPS}))
    scale = {m: v * (math.sqrt(1.5) if m == "normal" else 1) for m, v in parameter_rmse(e).items()}
    order = ["normal"] * 2 + ["diffuse"] * 3 + ["roughness"] + ["specular"] * 3
    def diagonal(values) -> torch.Tensor:
        return torch.diag(torch.tensor([dict(zip(MAPS, values, strict=True))[m] ** 2 for m in order],
                                       dtype=torch.float64))

    widths = {"before": diagonal(BEFORE_STUDY), "shipped": diagonal(PRIOR_SIGMA),
              "error scale": torch.diag(torch.tensor([scale[m] ** 2 for m in order], dtype=torch.float64)),
              "covariance": (e.reshape(-1, 9, 1) @ e.reshape(-1, 1, 9)).mean(0)}
    eye = torch.eye(3, dtype=torch.float64)
    for source, y in zip(SOURCES, (jw @ e[..., None], residual), strict=True):
        for name, label in (("before", f"widths {BEFORE_STUDY}"), ("shipped", f"widths {PRIOR_SIGMA} (shipped)"),
                            ("error scale", "the error's scale per map"),
                            ("covariance", WIENER_LABEL)):
            if name == "shipped" and tuple(PRIOR_SIGMA) == BEFORE_STUDY:
                continue
            w = widths[name]
            delta = (w @ jw.transpose(-1, -2) @ torch.linalg.solve(jw @ w @ jw.transpose(-1, -2) + eye, y))[..., 0]
            rows.append((f"linear update, {label}, {source}", parameter_rmse(e - delta)))
        rows.append((f"linear update, 2 x 2 blocks, covariance, {source}",
                     parameter_rmse(e - _block_update(jw, e, y, 2))))
    return rows


def _block_update(jw: torch.Tensor, e: torch.Tensor, y: torch.Tensor, k: int) -> torch.Tensor:
    """The Wiener update of a correction constant over ``k x k`` blocks, the error's variation inside
    a block counted as noise: ``[B, H, W, 9]``."""
    b, h, w = e.shape[:3]

    def blocks(t: torch.Tensor) -> torch.Tensor:  # [B, H, W, ...] -> [B, H/k, W/k, k*k, ...]
        t = t.reshape(b, h // k, k, w // k, k, *t.shape[3:]).transpose(2, 3)
        return t.reshape(b, h // k, w // k, k * k, *t.shape[5:])

    means = blocks(e).mean(3)
    inside = blocks(e) - means[:, :, :, None]
    cov_means = (means.reshape(-1, 9, 1) @ means.reshape(-1, 1, 9)).mean(0)
    cov_inside = (inside.reshape(-1, 9, 1) @ inside.reshape(-1, 1, 9)).mean(0)
    jb = blocks(jw)
    noise = torch.linalg.inv(torch.eye(3, dtype=torch.float64) + jb @ cov_inside @ jb.transpose(-1, -2))
    lhs = (jb.transpose(-1, -2) @ noise @ jb).sum(3) + torch.linalg.inv(cov_means)
    rhs = (jb.transpose(-1, -2) @ noise @ blocks(y)).sum(3)
    delta = torch.linalg.solve(lhs, rhs)[..., 0]
    return delta[:, :, None, :, None, :].expand(b, h // k, k, w // k, k, 9).reshape(b, h, w, 9)


def low_resolution(net: torch.Tensor, photo: torch.Tensor, model, factor: int, options: RefineOptions):
    """The refinement of a correction field at ``1 / factor`` of the resolution: the problem
    area-downsampled, refined there, its correction (slopes and logits) upsampled bilinearly onto the
    network's maps. Returns the maps and the gains."""
    from reconstruct.identifiability import MAPS as ALL
    from reconstruct.identifiability import MapParameters
    from reconstruct.refine import _area_half, _downsample_maps

    small, target = net, photo
    while small.shape[-1] > net.shape[-1] // factor:
        small, target = _downsample_maps(small), _area_half(target)
    r = refine(small, target, model.pattern, model.setup, options)
    correction = MapParameters(r.svbrdf, ALL).pixel.detach() - MapParameters(small, ALL).pixel.detach()
    correction = torch.nn.functional.interpolate(correction, size=net.shape[-2:], mode="bilinear", align_corners=False)
    fine = MapParameters(net, ALL)
    with torch.no_grad():
        fine.pixel.add_(correction)
        return fine.maps().detach(), r.gains


BEFORE_STUDY = (0.05, 0.3, 0.1, 0.03)  # refine.PRIOR_SIGMA before this study
STUDY_CONFIGS: list[tuple[str, dict]] = [
    ("widths before the study (0.05, 0.3, 0.1, 0.03)", {"prior_sigma": BEFORE_STUDY}),
    ("those x 0.5", {"prior_sigma": tuple(0.5 * w for w in BEFORE_STUDY)}),
    ("those x 2", {"prior_sigma": tuple(2 * w for w in BEFORE_STUDY)}),
    ("those, image_sigma 0.15", {"prior_sigma": BEFORE_STUDY, "image_sigma": 0.15}),
    ("those, smoothness 0", {"prior_sigma": BEFORE_STUDY, "smoothness": 0.0}),
    ("those, smoothness 100", {"prior_sigma": BEFORE_STUDY, "smoothness": 100.0}),
    ("those, normal fixed", {"prior_sigma": BEFORE_STUDY, "free": ("diffuse", "roughness", "specular")}),
    ("those, diffuse and roughness only", {"prior_sigma": BEFORE_STUDY, "free": ("diffuse", "roughness")}),
    ("those, known gains", {"prior_sigma": BEFORE_STUDY, "gains": False}),
    ("those, low-resolution correction (1/4)", {"prior_sigma": BEFORE_STUDY, "low": 4, "levels": 1}),
    ("the error's scale (0.09, 0.09, 0.16, 0.13)", {"prior_sigma": (0.09, 0.09, 0.16, 0.13)}),
    ("half of it (0.045, 0.045, 0.08, 0.065)", {"prior_sigma": (0.045, 0.045, 0.08, 0.065)}),
    ("(0.045, 0.03, 0.08, 0.03)", {"prior_sigma": (0.045, 0.03, 0.08, 0.03)}),
    ("(0.045, 0.03, 0.08, 0.03), 600 steps", {"prior_sigma": (0.045, 0.03, 0.08, 0.03), "steps": 600}),
    ("as shipped (refine.PRIOR_SIGMA)", {}),
]


def tuning_set(model, count: int, size: int, cache: Path) -> tuple[list[int], torch.Tensor, torch.Tensor,
                                                                     torch.Tensor]:
    """The study's tuning materials under ``model``'s capture: their seeds, truth, exact photo and the
    network's maps, each ``[count, C, size, size]`` float32 (C = 10, 3, 10)."""
    import bench_model

    from reconstruct.evaluation import resample_maps
    from reconstruct.inference import predict_maps

    seeds = [TUNING_SEED_START + k for k in range(count)]
    # made at the model's 128 and area-downsampled (exact renders at 128 take minutes each here)
    truth = torch.stack([resample_maps(procedural.generate(s, int(model.info.get("size", 128))), size) for s in seeds])
    photo, _ = bench_model.exact_renders(truth, seeds, model.pattern, model.setup, model.pattern_kind, cache)
    with torch.no_grad():  # the network on each photo as svbrdf-run runs it (resampled to its size), back to size
        net = torch.stack([resample_maps(predict_maps(model, photo[k:k + 1])[0], size) for k in range(len(seeds))])
    return seeds, truth, photo, net


def study_part(args, model, header: list[str]) -> str:
    """Why the maps do not get better, on tuning materials (module docstring)."""
    from reconstruct.identifiability import encoded_parts

    size = args.study_size
    seeds, truth, photo, net = tuning_set(model, args.tuning, size, args.cache)
    lines = ["### Why the maps do not get better: a study on tuning materials", "", *header, "",
             f"{len(seeds)} training-range materials (seeds {seeds[0]}..{seeds[-1]}: none of the benchmark's, not the "
             f"outside set), made at 128 x 128 and area-downsampled to {size} x {size}, exact-rendered inputs, the "
             "shipped model's maps (its prediction from each photo, resampled to its 128 x 128 and back). "
             "Cells of the linearised "
             "analysis: per-map RMSE in the Jacobian's parameters (the normal's from its tangent offsets), or the "
             "share of each map's squared error in the row space of the pixel's Jacobian.", "",
             "| linearised at the network's maps | normal | diffuse | roughness | specular | average |",
             "|---|---|---|---|---|---|"]
    linear = linear_study(net, truth, photo, model)
    for label, v in linear:
        cells = " | ".join(f"{v[m]:.4f}" if "share" not in label else f"{100 * v[m]:.0f} %" for m in MAPS)
        average = f"{v['average']:.4f}" if "average" in v else ""
        lines.append(f"| {label} | {cells} | {average} |")
    print("study: linear analysis done", file=sys.stderr, flush=True)
    net_rmse, net_light = map_rmse(net, truth), novel_light_error(net, truth, model.setup)
    lines += ["", "The refinement (200 steps, no time limit unless a row says otherwise) under other settings: each "
              "map's RMSE against the network's, and in brackets the cosine between the correction (refined - "
              "network, encoded) and the network's error (truth - network): positive where it moves towards the "
              f"truth. The network alone: average map RMSE {net_rmse['average']:.4f}, novel lights {net_light:.4f}.",
              "", "| setting | re-render net -> refined | avg map RMSE | " + " | ".join(MAPS)
              + " | novel lights |", "|---|---|---|" + "---|" * len(MAPS) + "---|"]
    enc_net, enc_truth = encoded_parts(net), encoded_parts(truth)
    ratios = []
    from reconstruct.refine import PRIOR_SIGMA

    for label, change in STUDY_CONFIGS:
        if not change and tuple(PRIOR_SIGMA) == BEFORE_STUDY:
            continue  # the first row
        change = dict(change)
        low = change.pop("low", None)
        options = RefineOptions(time_limit=None, **change)
        if low:
            maps, gains = low_resolution(net, photo, model, low, options)
        else:
            result = refine(net, photo, model.pattern, model.setup, options)
            maps, gains = result.svbrdf, result.gains
        before = float(rerender_error(net, photo, model.pattern, model.setup).mean())
        after = float(rerender_error(maps, photo, model.pattern, model.setup, gains).mean())
        rmse, enc = map_rmse(maps, truth), encoded_parts(maps)
        cells = []
        for m in MAPS:
            error, correction = enc_truth[m] - enc_net[m], enc[m] - enc_net[m]
            cosine = float((error * correction).sum() / (error.norm() * correction.norm()).clamp_min(1e-12))
            cells.append(f"{rmse[m] / net_rmse[m]:.3f}x ({cosine:+.2f})")
        ratios.append((rmse["average"] / net_rmse["average"], label))
        lines.append(f"| {label} | {before:.4f} -> {after:.4f} | {ratios[-1][0]:.3f}x | "
                     + " | ".join(cells) + f" | {novel_light_error(maps, truth, model.setup) / net_light:.3f}x |")
        print(f"study: {label} done", file=sys.stderr, flush=True)
    table = dict(linear)
    wiener = wiener_ratios(table)
    seen = table[SEEN_ROW]
    lines += ["", f"In short: the image sees {100 * min(seen[m] for m in MAPS):.0f} to "
              f"{100 * max(seen[m] for m in MAPS):.0f} % of each map's error; the best linear estimator, knowing the "
              f"error's covariance, would reach {wiener['linearised image']:.3f}x of the network's average map RMSE "
              f"if the renderer were linear in the maps, and reaches {wiener['actual residual']:.3f}x from the actual "
              f"residual; the refinement's settings span {min(ratios)[0]:.3f}x ({min(ratios)[1]}) to "
              f"{max(ratios)[0]:.3f}x ({max(ratios)[1]}) against the issue's 0.85x.", "", load_line("at end")]
    return "\n".join(lines)


ADAPT_STEPS = 100
# (label, which weights, Adam's peak rate): the output convolution, the decoder half (upsamplers,
# decoder blocks, output), every weight at two rates, and the network's input (a per-pixel,
# per-channel log-gain on the photo it sees) instead of its weights
ADAPT_CONFIGS = [("output convolution", "ending", 1e-3), ("decoder", "decoder", 1e-4), ("all weights", "all", 3e-5),
                 ("all weights, 3x the rate", "all", 1e-4), ("the network's input", "input", 3e-2)]


def adapt_network(model, photo: torch.Tensor, which: str, lr: float, steps: int = ADAPT_STEPS) -> torch.Tensor:
    """Maps ``[1, 10, H, W]`` of the network adapted to one ``photo [1, 3, H, W]``: Adam on the chosen
    weights (or on a log-gain of its input) minimising the per-pixel refinement's objective at its
    shipped widths (data term with free gains, prior towards the network's own first maps), with a
    half-cosine decay of the rate. A copy of the network; the model is left as it was."""
    import copy

    from reconstruct.identifiability import NOISE_RELATIVE, encoded_parts, noise_sigma
    from reconstruct.refine import GAIN_SIGMA, IMAGE_SIGMA, PRIOR_SIGMA, _best_gains

    net = copy.deepcopy(model.net).eval().requires_grad_(False)
    params = {"all": list(net.parameters()), "ending": list(net.ending.parameters()),
              "decoder": [p for m in (net.ups, net.decoders, net.ending) for p in m.parameters()], "input": []}[which]
    log_gain = torch.zeros_like(photo, requires_grad=which == "input")
    for p in params:
        p.requires_grad_(True)
    adam = torch.optim.Adam(params or [log_gain], lr=lr)
    sigma = noise_sigma(photo) * (IMAGE_SIGMA / NOISE_RELATIVE)
    widths = dict(zip(MAPS, PRIOR_SIGMA, strict=True))

    def maps_now() -> torch.Tensor:
        out = net(photo * log_gain.exp())
        return torch.cat([torch.nn.functional.normalize(out[:, 0:3], dim=1), out[:, 3:]], 1)

    with torch.no_grad():
        prior = encoded_parts(maps_now())
    for step in range(steps):
        for group in adam.param_groups:
            group["lr"] = lr * 0.5 * (1 + math.cos(math.pi * step / steps))
        maps = maps_now()
        image = render(maps, model.pattern, model.setup)
        gains = _best_gains(image.detach(), photo, 1 / sigma ** 2, GAIN_SIGMA)[:, :, None, None]
        enc = encoded_parts(maps)
        loss = (((gains * image - photo) / sigma) ** 2).sum() + sum((((enc[m] - prior[m]) / widths[m]) ** 2).sum()
                                                                   for m in MAPS)
        adam.zero_grad()
        loss.backward()
        adam.step()
    with torch.no_grad():
        return maps_now()


CALIBRATION_SEED_START = TUNING_SEED_START + 1000  # the covariance prior's materials: apart from the tuning ones
CALIBRATION_COUNT = 24
REGION_CLUSTERS = 4  # k-means clusters of the network's maps that share a roughness correction
REGION_TEMPERATURE = 0.05  # soft membership: softmax(-d^2 / T^2) over the clusters, d in encoded units
REGION_SIGMA = 0.15  # prior width of a cluster's roughness correction (encoded units, per pixel it covers)
KMEANS_ITERATIONS = 30
COVARIANCE_LABEL = f"per-pixel, the network's error covariance ({CALIBRATION_COUNT} calibration materials)"
REGION_LABEL = f"roughness shared per region ({REGION_CLUSTERS} k-means clusters of the network's maps)"


def region_weights(net: torch.Tensor, clusters: int = REGION_CLUSTERS,
                   temperature: float = REGION_TEMPERATURE) -> torch.Tensor:
    """``[B, K, H, W]`` soft memberships of each pixel in ``clusters`` k-means clusters of the
    network's encoded diffuse, roughness and specular (seeded, so repeatable)."""
    from reconstruct.identifiability import encoded_parts

    enc = encoded_parts(net)
    feat = torch.cat([enc["diffuse"], enc["roughness"], enc["specular"]], 1)
    b, c, h, w = feat.shape
    out = []
    for one in feat:
        x = one.reshape(c, -1).T
        centres = x[torch.randperm(len(x), generator=torch.Generator().manual_seed(0))[:clusters]].clone()
        for _ in range(KMEANS_ITERATIONS):
            nearest = torch.cdist(x, centres).argmin(1)
            for k in range(clusters):
                if (nearest == k).any():
                    centres[k] = x[nearest == k].mean(0)
        weights = torch.softmax(-torch.cdist(x, centres) ** 2 / temperature ** 2, 1)
        out.append(weights.T.reshape(clusters, h, w))
    return torch.stack(out)


def region_refine(model, net: torch.Tensor, photo: torch.Tensor, steps: int = 200) -> torch.Tensor:
    """The classic shared-material prior (Lensch et al. 2003's basis BRDFs, in the small): the
    network's maps clustered (:func:`region_weights`), each cluster's roughness moved by one shared
    logit offset (so that every pixel of a region pools its evidence on it), normals, diffuse and
    specular per pixel under the shipped widths and coherence; Adam, half-cosine rate, free gains."""
    from reconstruct.identifiability import NOISE_RELATIVE, MapParameters, encoded_parts, noise_sigma
    from reconstruct.refine import (
        ADAM_EPS,
        GAIN_SIGMA,
        IMAGE_SIGMA,
        LR,
        PRIOR_SIGMA,
        SMOOTHNESS,
        _apply_gains,
        _best_gains,
        _charbonnier_tv,
    )

    weights = region_weights(net)
    params = MapParameters(net, MAPS)
    base = params.pixel.detach().clone()
    rough = params.layout["roughness"]
    per_pixel = torch.ones(1, base.shape[1], 1, 1)
    per_pixel[:, rough] = 0
    delta = torch.zeros_like(base, requires_grad=True)
    shift = torch.zeros(len(net), weights.shape[1], requires_grad=True)
    prior = {k: v.detach() for k, v in encoded_parts(net).items()}
    widths = dict(zip(MAPS, PRIOR_SIGMA, strict=True))
    sigma = noise_sigma(photo) * (IMAGE_SIGMA / NOISE_RELATIVE)
    adam = torch.optim.Adam([delta, shift], lr=LR, eps=ADAM_EPS)

    def maps_now() -> torch.Tensor:
        pixel = base + delta * per_pixel
        offset = torch.zeros_like(pixel)
        offset[:, rough] = torch.einsum("bkhw,bk->bhw", weights, shift)[:, None]
        return params.maps(pixel + offset)

    pixel_maps = ("normal", "diffuse", "specular")
    for step in range(steps):
        for group in adam.param_groups:
            group["lr"] = LR * 0.5 * (1 + math.cos(math.pi * step / steps))
        maps = maps_now()
        image = render(maps, model.pattern, model.setup)
        image = _apply_gains(image, _best_gains(image.detach(), photo, 1 / sigma ** 2, GAIN_SIGMA))
        enc = encoded_parts(maps)
        moved = [(enc[m] - prior[m]) / widths[m] for m in pixel_maps]
        loss = ((((image - photo) / sigma) ** 2).sum() + sum((d ** 2).sum() for d in moved)
                + (((enc["roughness"] - prior["roughness"]) / REGION_SIGMA) ** 2).sum()
                + SMOOTHNESS * sum(_charbonnier_tv(d).sum() for d in moved))
        adam.zero_grad()
        loss.backward()
        adam.step()
    with torch.no_grad():
        return maps_now()


def limits_part(args, model, header: list[str]) -> str:
    """The renderer's error and a learned prior as causes (module docstring)."""
    import bench_model

    from reconstruct.identifiability import NOISE_RELATIVE, noise_sigma
    from reconstruct.inference import predict_maps
    from reconstruct.refine import GAIN_SIGMA, IMAGE_SIGMA, _best_gains, prior_whitening

    torch.set_num_threads(1)  # the refinement's own setting (refine._one_torch_thread)
    size = int(model.info.get("size", 128))
    seeds = [TUNING_SEED_START + k for k in range(args.tuning)]
    truth = torch.stack([procedural.generate(s, size) for s in seeds])
    exact, _ = bench_model.exact_renders(truth, seeds, model.pattern, model.setup, model.pattern_kind, args.cache)
    with torch.no_grad():
        ltc = render(truth, model.pattern, model.setup)
    truth_error = rerender_error(truth, exact, model.pattern, model.setup)
    lines = ["### What stops the maps: the renderer's error or the prior", "", *header, "",
             f"{len(seeds)} tuning materials (seeds {seeds[0]}..{seeds[-1]}, the study's) at the model's {size} x "
             f"{size}. The truth's LTC render is {100 * float(truth_error.min()):.1f} to "
             f"{100 * float(truth_error.max()):.1f} % off its exact one. Average map RMSE over the set (pooled), "
             "each map's, and the re-render error (relative, with the result's gains).", "",
             "| photo | maps | avg map RMSE (x network) | " + " | ".join(MAPS) + " | re-render | s |",
             "|---|---|---|" + "---|" * len(MAPS) + "---|---|"]
    summary: dict[str, float] = {}

    def row(kind: str, label: str, maps: torch.Tensor, photo: torch.Tensor, net_rmse: dict, seconds: float,
            gains: torch.Tensor | None = None) -> None:
        if gains is None:
            sigma = noise_sigma(photo) * (IMAGE_SIGMA / NOISE_RELATIVE)
            with torch.no_grad():
                gains = _best_gains(render(maps, model.pattern, model.setup), photo, 1 / sigma ** 2, GAIN_SIGMA)
        rmse = map_rmse(maps, truth)
        ratio = rmse["average"] / net_rmse["average"]
        summary[f"{kind}: {label}"] = ratio
        error = float(rerender_error(maps, photo, model.pattern, model.setup, gains).mean())
        lines.append(f"| {kind} | {label} | {rmse['average']:.4f} ({ratio:.3f}x) | "
                     + " | ".join(f"{rmse[m]:.4f}" for m in MAPS) + f" | {error:.4f} | {seconds:.0f} |")
        print(f"limits: {kind}, {label} done", file=sys.stderr, flush=True)

    # the network's error covariance, from materials apart from the tuning ones, for each kind of photo
    calibration_seeds = [CALIBRATION_SEED_START + k for k in range(CALIBRATION_COUNT)]
    calibration = torch.stack([procedural.generate(s, size) for s in calibration_seeds])
    calibration_photos = {"exact": bench_model.exact_renders(calibration, calibration_seeds, model.pattern,
                                                             model.setup, model.pattern_kind, args.cache,
                                                             adaptive=True)[0]}
    with torch.no_grad():
        calibration_photos["LTC"] = render(calibration, model.pattern, model.setup)
    for kind, photo in (("exact", exact), ("LTC", ltc)):
        with torch.no_grad():
            net = torch.cat([predict_maps(model, photo[k:k + 1]) for k in range(len(seeds))])
            calibration_net = torch.cat([predict_maps(model, calibration_photos[kind][k:k + 1])
                                         for k in range(len(calibration_seeds))])
        whitening = prior_whitening(calibration_net, calibration)
        net_rmse = map_rmse(net, truth)
        row(kind, "network", net, photo, net_rmse, 0.0, torch.ones(len(seeds), 3))
        for label, options in (("per-pixel refinement (svbrdf-run --refine)", RefineOptions(time_limit=None)),
                               ("per-pixel, widths (0.045, 0.03, 0.08, 0.03)",
                                RefineOptions(time_limit=None, prior_sigma=(0.045, 0.03, 0.08, 0.03))),
                               (COVARIANCE_LABEL, RefineOptions(time_limit=None, prior_whitening=whitening))):
            start = time.perf_counter()
            result = refine(net, photo, model.pattern, model.setup, options)
            row(kind, label, result.svbrdf, photo, net_rmse, time.perf_counter() - start, result.gains)
        start = time.perf_counter()
        row(kind, REGION_LABEL, region_refine(model, net, photo), photo, net_rmse, time.perf_counter() - start)
        linear = dict(linear_study(net, truth, photo, model))
        for source, ratio in wiener_ratios(linear).items():
            wiener = linear[wiener_row(source)]
            summary[f"{kind}: Wiener, {source}"] = ratio
            lines.append(f"| {kind} | {wiener_row(source)} (in the Jacobian's "
                         f"parameters) | {wiener['average']:.4f} ({ratio:.3f}x) | "
                         + " | ".join(f"{wiener[m]:.4f}" for m in MAPS) + " | | |")
        if kind != "exact":
            continue
        for label, which, lr in ADAPT_CONFIGS:
            start = time.perf_counter()
            maps = torch.cat([adapt_network(model, photo[k:k + 1], which, lr) for k in range(len(seeds))])
            row(kind, f"network adapted, {label} (lr {lr:g}, {ADAPT_STEPS} steps)", maps, photo, net_rmse,
                time.perf_counter() - start)
    # the shared-region prior, chosen on the tuning materials, on the benchmark's sets
    from reconstruct.outside_set import outside_materials as outside

    lines += ["", f"The shared-region prior ({REGION_LABEL}) beside the per-pixel refinement on the benchmark's sets "
              "(exact inputs, free gains; average map RMSE, x the network's):", "",
              "| set | network | per-pixel refinement | shared roughness per region | roughness: net, per-pixel, "
              "regions |", "|---|---|---|---|---|"]
    held = procedural.test_seeds(args.count)
    for set_name, names, maps in ((f"held-out ({args.count})", held, torch.stack([procedural.generate(k, size)
                                                                                   for k in held])),
                                  ("outside set", *outside(size))):
        photo = bench_model.exact_renders(maps, names, model.pattern, model.setup, model.pattern_kind, args.cache)[0]
        with torch.no_grad():
            net = torch.cat([predict_maps(model, photo[k:k + 1]) for k in range(len(maps))])
        base = map_rmse(net, maps)
        pixel = map_rmse(refine(net, photo, model.pattern, model.setup, RefineOptions(time_limit=None)).svbrdf, maps)
        region = map_rmse(torch.cat([region_refine(model, net[k:k + 1], photo[k:k + 1]) for k in range(len(maps))]),
                          maps)
        summary[f"{set_name}: regions"] = region["average"] / base["average"]
        lines.append(f"| {set_name} | {base['average']:.4f} | {pixel['average']:.4f} "
                     f"({pixel['average'] / base['average']:.3f}x) | {region['average']:.4f} "
                     f"({region['average'] / base['average']:.3f}x) | {base['roughness']:.4f}, "
                     f"{pixel['roughness']:.4f}, {region['roughness']:.4f} |")
    adapted = {k: v for k, v in summary.items() if "adapted" in k}
    best = min(adapted, key=adapted.get)
    lines += ["", f"In short: against LTC-rendered photos, where the refinement's renderer is exact, the per-pixel "
              f"refinement gives {summary['LTC: per-pixel refinement (svbrdf-run --refine)']:.3f}x (exact photos "
              f"{summary['exact: per-pixel refinement (svbrdf-run --refine)']:.3f}x) and the Wiener update from the "
              f"actual residual {summary['LTC: Wiener, actual residual']:.3f}x (exact "
              f"{summary['exact: Wiener, actual residual']:.3f}x) against "
              f"{summary['LTC: Wiener, linearised image']:.3f}x "
              "from the linearised image: the online renderer's error is not what stops the maps; the renderer's "
              "response to an error of the network's size is. A prior of the network's full error covariance "
              f"(estimated on {CALIBRATION_COUNT} other materials; it ties, e.g., a diffuse too bright to a specular "
              "too dark) instead of one width per map gives "
              f"{summary['exact: ' + COVARIANCE_LABEL]:.3f}x (LTC photos "
              f"{summary['LTC: ' + COVARIANCE_LABEL]:.3f}x). Adapting the network itself to the photo, so that every "
              f"correction is one the network can express, is worse still: {min(adapted.values()):.3f}x at best "
              f"({best.split(': ', 1)[1]}) to {max(adapted.values()):.3f}x. Pooling a region's evidence on its "
              f"roughness gives {summary['exact: ' + REGION_LABEL]:.3f}x on the tuning materials and "
              f"{summary[f'held-out ({args.count}): regions']:.3f}x / {summary['outside set: regions']:.3f}x on the "
              "held-out and outside sets.", "", load_line("at end")]
    return "\n".join(lines)


# --------------------------------------------------------------------------- parts and the section
def _nested_blocks(text: str) -> list[str]:
    """The parts' blocks (``<!-- refine-NAME:begin -->`` ... ``end``) inside the refine section."""
    i, j = text.find(f"<!-- {SECTION}:begin -->"), text.find(f"<!-- {SECTION}:end -->")
    inside = text[i:j] if 0 <= i < j else ""
    return [m.group(0) for m in re.finditer(r"<!-- (refine-[a-z]+):begin -->.*?<!-- \1:end -->", inside, re.S)]


def write_part(part: str, text: str) -> None:
    """The main part replaces the section and keeps the other parts' blocks; another part replaces
    its own block inside the section (made at the section's end the first time)."""
    md = ROOT / "BENCHMARKS.md"
    current = md.read_text() if md.exists() else ""
    blocks = _nested_blocks(current)
    if part == "main":
        write_section(md, SECTION, "\n\n".join([text.rstrip(), *blocks]))
        return
    name = f"{SECTION}-{part}"
    if not any(b.startswith(f"<!-- {name}:begin -->") for b in blocks):
        i, j = current.find(f"<!-- {SECTION}:begin -->"), current.find(f"<!-- {SECTION}:end -->")
        if not 0 <= i < j:
            raise SystemExit(f"BENCHMARKS.md has no {SECTION!r} section: run --part main first")
        body = current[i + len(f"<!-- {SECTION}:begin -->"):j].strip("\n")
        write_section(md, SECTION, f"{body}\n\n<!-- {name}:begin -->\n<!-- {name}:end -->")
    write_section(md, name, text)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                epilog="example: python benchmarks/bench_refine.py --count 3 --photos 1 --no-write")
    p.add_argument("--part", choices=(*PARTS, "all"), default="main", help="which part (default main)")
    p.add_argument("--count", type=int, default=6, help="held-out materials (default 6)")
    p.add_argument("--photos", type=int, default=3, help="simulated photos (default 3; 0: none)")
    p.add_argument("--outside", type=int, default=17, help="outside-set materials (default all 17)")
    p.add_argument("--tuning", type=int, default=6, help="study: tuning materials (default 6)")
    p.add_argument("--study-size", type=int, default=64, help="study: map size (default 64)")
    p.add_argument("--cache", type=Path, default=Path("/tmp/bench_cache"))
    p.add_argument("--no-write", action="store_true")
    args = p.parse_args(argv)
    header = machine_lines([str(Path(__file__).relative_to(ROOT)), *argv])
    model = load_model()
    for part in PARTS if args.part == "all" else (args.part,):
        text = {"main": main_part, "tiled": tiled_part, "study": study_part, "limits": limits_part}[part](
            args, model, header)
        print(text)
        if not args.no_write:
            write_part(part, text)
            print(f"wrote the {part!r} part of the {SECTION!r} section of BENCHMARKS.md", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
