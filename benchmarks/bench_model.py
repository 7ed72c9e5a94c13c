"""Figures of a trained model on the held-out procedural set and the frozen outside set.

Inputs are rendered by the *exact* renderer (not the online one the model was trained with) under
the model's own pattern and setup, at the model's resolution; per-map RMSE on encoded maps
(normal n*0.5+0.5, albedos sRGB, roughness linear) and their average; re-render RMSE under three
novel point lights (sRGB-encoded, clamped). Beside the model, two image-free references: the mean
maps of training materials, and on the outside set (``reconstruct.outside_set``, all of it) the
best constant material for that set (``baselines.best_constant_material``), the figure its target
is stated against; the same three rows for the second frozen outside set (``reconstruct.outside_set_b``).

Per family: the held-out seeds under today's generator (v1) split by what their layers are
(dielectric only, metal only, both: the metal/dielectric decision is where one image leaves the
most open), and the same seeds under the widened generator (``families="v2"``: a ``classic`` draw
is the v1 material of the seed, bitwise, the others are partial metals, coatings, smooth
materials and mixes), per family; ``--no-v2`` skips the second set, whose non-classic exact renders
take about 100 s each the first time (``--adaptive``: a second each, by the exact renderer's
adaptive form). The held-out and outside figures carry a bootstrap interval over their materials
(``metrics.map_rmse_interval``): a few metals read as dielectrics carry much of a set's squared
error, and the first 24 seeds, the figure issue 15's targets were first stated on, hold more of
them than the first 96. Writes the section <!-- model:begin --> ... <!-- model:end --> of
BENCHMARKS.md (``--section``: another).

    python benchmarks/bench_model.py [--model PATH] [--count 24] [--cache /tmp/bench_cache] [--no-v2]
                                     [--adaptive] [--section model]
"""

from __future__ import annotations

import argparse
import hashlib
import os
import sys
import time
from pathlib import Path

import torch
from benchmarks_md import write_section

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from ltcrender.exact import render_exact_adaptive, render_point_light  # noqa: E402
from reconstruct import baselines, load_model, outside_set, outside_set_b, procedural  # noqa: E402
from reconstruct.encoding import MAP_SLICES, encode_svbrdf  # noqa: E402
from reconstruct.evaluation import predict_batched, render_images  # noqa: E402
from reconstruct.identifiability import relative_image_error  # noqa: E402
from reconstruct.metal_ambiguity import metal_mask  # noqa: E402
from reconstruct.metrics import image_rmse, map_rmse, map_rmse_interval, normal_tilt_rmse  # noqa: E402

# Novel point lights for re-rendering (world positions, unit radiant intensity scaled below).
RELIGHT_POSITIONS = ((0.0, 0.0, 1.0), (-0.6, 0.4, 0.8), (0.5, -0.5, 0.6))
RELIGHT_INTENSITY = 0.6
MEAN_MAPS_MATERIALS = 256  # training materials the image-free mean maps are averaged over
# from this roughness up, every metal of benchmarks/metal_ambiguity.py has a dielectric twin within
# 2 % under the shipped pattern (exact renders): the image cannot take the decision there
AMBIGUOUS_METAL_ROUGHNESS = 0.85
PIXEL_GROUPS = (f"metal, roughness < {AMBIGUOUS_METAL_ROUGHNESS}", f"metal, roughness >= {AMBIGUOUS_METAL_ROUGHNESS}",
                "dielectric")  # pixel_groups' names, in its order


def capture_identity(model) -> tuple[bytes, str, dict]:
    """What a model's captures depend on: its pattern's bytes, the pattern kind (a picked
    pattern's path left out) and its setup."""
    return model.pattern.numpy().tobytes(), model.pattern_kind.split(":")[0], model.setup.to_dict()


def exact_inputs(model, maps: torch.Tensor, seeds: list, cache: Path,
                 adaptive: bool = False) -> tuple[torch.Tensor, bool]:
    """The exact-rendered inputs of ``maps [B, 10, H, W]`` under the model's pattern and setup (the
    point light for a point-light model), through :func:`exact_renders`."""
    return exact_renders(maps, seeds, model.pattern, model.setup, model.pattern_kind, cache, adaptive)


def exact_renders(maps: torch.Tensor, names: list, pattern: torch.Tensor, setup, kind: str,
                  cache: Path, adaptive: bool = False) -> tuple[torch.Tensor, bool]:
    """``maps [B, 10, H, W]`` (named by ``names``: held-out seeds or outside-set names, for the
    progress lines) rendered by the exact renderer under ``pattern`` and ``setup`` (``kind`` as in
    ``patterns.render_under``), one cache file per material under ``cache``, keyed by the material's
    own bytes and the capture (so any subset or superset of a set shares them, and a changed
    material is never served stale); and whether all of them came from the cache. ``adaptive``:
    by ``ltcrender.exact.render_exact_adaptive`` at the automatic supersampling (within the fixed
    rule's own sampling error, many times faster: BENCHMARKS.md exact-adaptive), cached apart."""
    capture = hashlib.sha1(pattern.detach().float().numpy().tobytes()
                           + repr((kind.split(":")[0], setup.to_dict())).encode()
                           + (b"render_exact_adaptive" if adaptive else b"")).digest()
    images, all_cached = [], True
    for name, one in zip(names, maps, strict=True):
        one = one[None].contiguous()
        key = hashlib.sha1(capture + one.numpy().tobytes() + repr(tuple(one.shape)).encode()).hexdigest()
        path = Path(cache) / f"exact_input_{key[:20]}.pt"
        if path.exists():
            images.append(torch.load(path, weights_only=True))
            continue
        all_cached = False
        start = time.perf_counter()
        if adaptive and kind != "point":
            image = render_exact_adaptive(one, pattern.detach(), setup).float()
        else:
            image = render_images(one, pattern, setup, "exact", kind=kind)
        print(f"  exact render of {name}: {time.perf_counter() - start:.1f} s", flush=True)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + f".tmp-{os.getpid()}")
        torch.save(image, tmp)
        os.replace(tmp, path)
        images.append(image)
    return torch.cat(images), all_cached


def relight_rmse(pred: torch.Tensor, maps: torch.Tensor, setup) -> float:
    """Mean over :data:`RELIGHT_POSITIONS` of the re-render RMSE of ``pred`` against ``maps``."""
    errors = [image_rmse(render_point_light(pred, pos, RELIGHT_INTENSITY, setup),
                         render_point_light(maps, pos, RELIGHT_INTENSITY, setup)) for pos in RELIGHT_POSITIONS]
    return sum(errors) / len(errors)


def capture_rerender_error(pred: torch.Tensor, images: torch.Tensor, model) -> float:
    """Mean over materials of the relative RMSE, ``|render - input| / |input|``, of ``pred``'s online
    (LTC) render under the model's own capture against the exact-rendered inputs ``images``
    (issue 15's capture re-render target; the truth's figure is the online renderer's own error)."""
    rendered = render_images(pred, model.pattern, model.setup, "ltc", kind=model.pattern_kind)
    return float(relative_image_error(rendered, images).mean())


def row(name: str, pred: torch.Tensor, maps: torch.Tensor, setup, model=None,
        images: torch.Tensor | None = None) -> tuple[str, dict, float, float]:
    """A table row: the map RMSE, the novel-light re-render RMSE and, given the exact ``images``
    and the ``model`` they were captured for, :func:`capture_rerender_error` (else NaN)."""
    capture = float("nan") if images is None else capture_rerender_error(pred, images, model)
    return name, map_rmse(pred, maps), relight_rmse(pred, maps, setup), capture


def material_group(info: dict) -> str:
    """A held-out material's group for the per-family tables: its v2 family, and for a classic
    (v1) material what its one or two layers are (``generate_with_info``'s ``metal_a``/``metal_b``,
    ``None`` for an absent second layer)."""
    if info["family"] != "classic":
        return info["family"]
    layers = {info["metal_a"], info["metal_b"]} - {None}
    return "classic, " + ("metal and dielectric" if len(layers) == 2 else "metal" if True in layers
                          else "dielectric")


def per_material_average(pred: torch.Tensor, maps: torch.Tensor) -> torch.Tensor:
    """``[B]`` float64: each material's average map RMSE."""
    return torch.tensor([map_rmse(pred[k:k + 1], maps[k:k + 1])["average"] for k in range(len(maps))],
                        dtype=torch.float64)


def group_table(title: str, groups: list[str], pred: torch.Tensor, reference: torch.Tensor,
                maps: torch.Tensor) -> list[str]:
    """Markdown lines: per group (in first-seen order) its size, the model's per-map RMSE, its average
    with the standard error over the group's materials, and ``reference``'s (the mean maps) average."""
    lines = [title, "", "| group | materials | normal | diffuse | roughness | specular | average (+- s.e.) "
             "| mean maps | model / mean maps |", "|---|---|---|---|---|---|---|---|---|"]
    model_avg, reference_avg = per_material_average(pred, maps), per_material_average(reference, maps)
    for group in dict.fromkeys(groups):
        idx = [k for k, g in enumerate(groups) if g == group]
        m = map_rmse(pred[idx], maps[idx])
        values = model_avg[idx]
        se = float(values.std() / len(idx) ** 0.5) if len(idx) > 1 else float("nan")
        lines.append(f"| {group} | {len(idx)} | {m['normal']:.4f} | {m['diffuse']:.4f} | {m['roughness']:.4f} | "
                     f"{m['specular']:.4f} | {float(values.mean()):.4f} +- {se:.4f} | "
                     f"{float(reference_avg[idx].mean()):.4f} | "
                     f"{float(values.mean() / reference_avg[idx].mean()):.2f} |")
    return lines


def pixel_groups(maps: torch.Tensor) -> dict[str, torch.Tensor]:
    """``[B, 1, H, W]`` masks of classic materials' metal pixels below
    :data:`AMBIGUOUS_METAL_ROUGHNESS` (the decision the image supports), of those at or above it, and
    of dielectric pixels."""
    metal = metal_mask(maps)
    rough = maps[:, 6:7] >= AMBIGUOUS_METAL_ROUGHNESS
    return dict(zip(PIXEL_GROUPS, (metal & ~rough, metal & rough, ~metal), strict=True))


def pixel_group_rmse(pred: torch.Tensor, maps: torch.Tensor) -> dict[str, dict[str, float]]:
    """Per :func:`pixel_groups` group (absent groups left out): each map's RMSE over its pixels, the
    group's ``share`` of the pixels and its ``error_share`` of the squared error of all maps."""
    squared = (encode_svbrdf(pred.float()) - encode_svbrdf(maps.float())).pow(2)
    per_map = {name: squared[:, sl].mean(dim=1, keepdim=True) for name, sl in MAP_SLICES.items()}
    total = sum(v.sum() for v in per_map.values())
    out = {}
    for name, mask in pixel_groups(maps).items():
        if mask.any():
            out[name] = {**{m: float(v[mask].mean().sqrt()) for m, v in per_map.items()},
                         "share": float(mask.float().mean()),
                         "error_share": float(sum(v[mask].sum() for v in per_map.values()) / total)}
    return out


def pixel_group_table(pred: torch.Tensor, maps: torch.Tensor) -> list[str]:
    """Markdown lines of :func:`pixel_group_rmse`."""
    lines = ["| pixels | share | normal | diffuse | roughness | specular | share of squared error |",
             "|---|---|---|---|---|---|---|"]
    for name, g in pixel_group_rmse(pred, maps).items():
        lines.append(f"| {name} | {100 * g['share']:.1f} % | {g['normal']:.4f} | {g['diffuse']:.4f} | "
                     f"{g['roughness']:.4f} | {g['specular']:.4f} | {100 * g['error_share']:.0f} % |")
    return lines


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--model", default=None, help="model file (default: the shipped one)")
    p.add_argument("--count", type=int, default=24)
    p.add_argument("--cache", default="/tmp/bench_cache")
    p.add_argument("--no-v2", action="store_true", help="skip the held-out seeds under the widened generator")
    p.add_argument("--adaptive", action="store_true",
                   help="exact inputs by the exact renderer's adaptive form (within the fixed rule's own sampling "
                        "error, BENCHMARKS.md exact-adaptive; cached apart): affordable for --count 96")
    p.add_argument("--section", default="model", help="BENCHMARKS.md section to write")
    args = p.parse_args()
    model = load_model(args.model)
    size = int(model.info.get("size", 128))
    seeds = procedural.test_seeds(args.count)
    drawn = [procedural.generate_with_info(seed, size) for seed in seeds]
    maps = torch.stack([m for m, _ in drawn])
    names, outside = outside_set.outside_materials(size)
    start = time.perf_counter()
    exact, cached = exact_inputs(model, maps, seeds, Path(args.cache), args.adaptive)
    exact_seconds = time.perf_counter() - start
    start = time.perf_counter()
    outside_exact, outside_cached = exact_inputs(model, outside, names, Path(args.cache), args.adaptive)
    names_b, outside_b = outside_set_b.outside_materials_b(size)
    outside_b_exact, _ = exact_inputs(model, outside_b, names_b, Path(args.cache), args.adaptive)
    outside_seconds = time.perf_counter() - start
    online = render_images(maps, model.pattern, model.setup, "ltc", kind=model.pattern_kind)
    pred_exact = predict_batched(model, exact)
    pred_online = predict_batched(model, online)
    pred_outside = predict_batched(model, outside_exact)
    train = procedural.generate_batch([procedural.train_seed(i) for i in range(MEAN_MAPS_MATERIALS)], size)
    mean = baselines.mean_maps(train)
    constant = baselines.best_constant_material(outside)
    rows = [row("held-out, model, exact-rendered inputs", pred_exact, maps, model.setup, model, exact),
            row("held-out, model, online (LTC) inputs", pred_online, maps, model.setup),
            row(f"held-out, mean maps ({MEAN_MAPS_MATERIALS} training materials, no image)",
                baselines.predict_mean_maps(mean, maps), maps, model.setup, model, exact),
            row("held-out, the true maps (the online renderer's own error)", maps, maps, model.setup, model, exact),
            row("outside set, model, exact-rendered inputs", pred_outside, outside, model.setup, model,
                outside_exact),
            row("outside set, best constant material for the set (no image)",
                baselines.predict_mean_maps(constant, outside), outside, model.setup, model, outside_exact),
            row(f"outside set, mean maps ({MEAN_MAPS_MATERIALS} training materials, no image)",
                baselines.predict_mean_maps(mean, outside), outside, model.setup, model, outside_exact),
            row("outside set, the true maps (the online renderer's own error)", outside, outside, model.setup,
                model, outside_exact)]
    constant_b = baselines.best_constant_material(outside_b)
    rows += [row("outside set B, model, exact-rendered inputs", predict_batched(model, outside_b_exact), outside_b,
                 model.setup, model, outside_b_exact),
             row("outside set B, best constant material for the set (no image)",
                 baselines.predict_mean_maps(constant_b, outside_b), outside_b, model.setup, model, outside_b_exact),
             row(f"outside set B, mean maps ({MEAN_MAPS_MATERIALS} training materials, no image)",
                 baselines.predict_mean_maps(mean, outside_b), outside_b, model.setup, model, outside_b_exact)]
    ratio = rows[4][1]["average"] / rows[5][1]["average"]
    ratio_b = rows[8][1]["average"] / rows[9][1]["average"]
    held_out_mean = baselines.predict_mean_maps(mean, maps)
    family_lines = group_table("Held-out, today's generator (v1), by layers (exact-rendered inputs):",
                               [material_group(info) for _, info in drawn], pred_exact, held_out_mean, maps)
    family_lines += ["", "Held-out v1 by pixel (exact inputs): the metal/dielectric decision the image supports "
                     f"(metals below roughness {AMBIGUOUS_METAL_ROUGHNESS}) and the one it does not "
                     "(`benchmarks/metal_ambiguity.py`):", ""] + pixel_group_table(pred_exact, maps)
    if not args.no_v2:
        drawn_v2 = [procedural.generate_with_info(seed, size, "v2") for seed in seeds]
        maps_v2 = torch.stack([m for m, _ in drawn_v2])
        start = time.perf_counter()
        exact_v2, cached_v2 = exact_inputs(model, maps_v2, seeds, Path(args.cache), args.adaptive)
        v2_seconds = time.perf_counter() - start
        pred_v2 = predict_batched(model, exact_v2)
        family_lines += [""] + group_table(
            f"The same seeds under the widened generator (v2), by family (exact-rendered inputs; "
            f"{v2_seconds:.0f} s, all cached: {cached_v2}; classic draws are the v1 materials above):",
            [material_group(info) for _, info in drawn_v2], pred_v2, baselines.predict_mean_maps(mean, maps_v2),
            maps_v2)
        m = map_rmse(pred_v2, maps_v2)
        low, high = map_rmse_interval(pred_v2, maps_v2)
        family_lines += ["", f"v2 set as a whole: average map RMSE {m['average']:.4f} (95 % bootstrap interval "
                         f"{low:.4f} to {high:.4f}; mean maps "
                         f"{map_rmse(baselines.predict_mean_maps(mean, maps_v2), maps_v2)['average']:.4f})."]
    options = (f"{' --model ' + args.model if args.model else ''} --count {args.count}"
               f"{' --no-v2' if args.no_v2 else ''}{' --adaptive' if args.adaptive else ''}"
               f"{' --section ' + args.section if args.section != 'model' else ''}")
    lines = [f"Command: `python benchmarks/bench_model.py{options}`; model: {model.info}; "
             f"{len(seeds)} held-out procedural materials "
             f"(seeds {seeds[0]}..{seeds[-1]}) and the {len(names)} materials of the frozen outside set "
             f"(`reconstruct/outside_set.py`) at {size} x {size}; exact inputs took {exact_seconds:.0f} s "
             f"and {outside_seconds:.0f} s (all cached: {cached}, {outside_cached}).", "",
             "| set, predictor | normal | diffuse | roughness | specular | average | re-render (3 point lights) "
             "| re-render under the capture, relative (online render against the exact input) |",
             "|---|---|---|---|---|---|---|---|"]
    for name, m, relit, capture in rows:
        lines.append(f"| {name} | {m['normal']:.4f} | {m['diffuse']:.4f} | {m['roughness']:.4f} | "
                     f"{m['specular']:.4f} | {m['average']:.4f} | {relit:.4f} | "
                     + ("" if capture != capture else f"{100 * capture:.1f} %") + " |")
    intervals = [(name, map_rmse_interval(pred, truth)) for name, pred, truth in
                 (("held-out", pred_exact, maps), ("outside set", pred_outside, outside))]
    lines += ["", "Average map RMSE from exact inputs, 95 % bootstrap intervals over the materials (a set "
              "redrawn with replacement 2000 times; `metrics.map_rmse_interval`): "
              + "; ".join(f"{name} {low:.4f} to {high:.4f}" for name, (low, high) in intervals) + "."]
    tilts = [(name, normal_tilt_rmse(pred, truth)) for name, pred, truth in
             (("held-out", pred_exact, maps), ("outside set", pred_outside, outside))]
    lines += ["", "The normal's tilt per axis from exact inputs (`metrics.normal_tilt_rmse`: RMSE of the unit "
              "normal's x and y components, the flat normal's, and the share of the component the model "
              "explains): " + "; ".join(
                  f"{name} " + ", ".join(f"{axis} {t['rmse']:.4f} (flat {t['flat']:.4f}, "
                                         f"{100 * t['explained']:.0f} % explained)" for axis, t in tilt.items())
                  for name, tilt in tilts) + "."]
    lines += [""] + family_lines
    lines += ["", f"Outside set B (`reconstruct/outside_set_b.py`, written 2026-12-24, not part of any decision "
              f"before it): the model's average map RMSE is {ratio_b:.2f}x the best constant material's."]
    lines += ["", f"Outside set: the model's average map RMSE is {ratio:.2f}x the best constant material's "
              "(issue 15's target: <= 0.8x, then 0.5x). Per material (average map RMSE):", "",
              "| outside material | model | best constant | mean maps |", "|---|---|---|---|"]
    for k, name in enumerate(names):
        one = outside[k:k + 1]
        lines.append(f"| {name} | {map_rmse(pred_outside[k:k + 1], one)['average']:.4f} | "
                     f"{map_rmse(baselines.predict_mean_maps(constant, one), one)['average']:.4f} | "
                     f"{map_rmse(baselines.predict_mean_maps(mean, one), one)['average']:.4f} |")
    which = "" if args.model is None else f" (step {model.info.get('steps', '?')}, not the shipped one)"
    text = (f"## Trained model{which} on the held-out set ({len(seeds)} materials) and the outside sets\n\n"
            + "\n".join(lines))
    print(text)
    write_section(ROOT / "BENCHMARKS.md", args.section, text)


if __name__ == "__main__":
    main()
