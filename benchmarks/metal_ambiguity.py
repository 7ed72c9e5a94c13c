"""Which metals can one photo tell from dielectrics, and what the decision is worth to the shipped
model (issue 15 item 1).

Part 1, global fits (``reconstruct.metal_ambiguity``): flat uniform metals (four of the generator's
F0 presets) and dielectrics (four colours, F0 0.04) at six roughnesses, each rendered under the
shipped pattern and setup, and each fitted by the best uniform material of the *other* kind (and of
its own, a check that should come back near 0: the truth is on the fit's grid). Both with the
online (LTC) renderer for targets and fits, and with the exact one for both: what the training
renderer allows, and what physics allows (the exact renders with the pool's supersampling clamp,
``exact_pool.SUPERSAMPLE_MAX``).

Part 1b, other screens: the metals at the rough end fitted by dielectrics under the other
patterns of the project (the ablation's fixed ones, the RGB ramp, the hand-picked pattern, blocky
RGB noise), the online renderer for targets and fits (the point light: its own renderer): whether
a pattern could tell them apart where the learned one cannot.

Part 2, the decision's worth: on the held-out set (exact inputs under the shipped pattern, cached
as in ``bench_model.py``), the shipped model's maps with the metal/dielectric decision taken
correctly per pixel (``metal_ambiguity.decided_maps`` with the truth's mask: an oracle, not a
method), everywhere, on dielectric pixels only, on metal pixels only, and on the metals the
exact fits of part 1 find a dielectric for within the online renderer's error (``--ambiguous``, 2 %)
and the others.

Part 3, the decision from the photo at test time: per k-means region of the network's maps
(``bench_refine.region_weights``, 4 regions), both hypotheses built from the network's maps (a metal:
diffuse 0, specular the light of both albedos; a dielectric: specular 0.05, the rest in the diffuse),
each with one gain per channel fitted to the photo by least squares (the render is affine in an
albedo), and the network's own maps with such a gain; a region takes a hypothesis whose residual is
below ``TAU`` times both others'. On the held-out and outside sets. Writes the
``<!-- metal-ambiguity -->`` section of BENCHMARKS.md.

    python benchmarks/metal_ambiguity.py [--size 64] [--count 24] [--cache /tmp/bench_cache]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import torch
from benchmarks_md import write_section

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench_model import exact_inputs  # noqa: E402

from ltcrender import render  # noqa: E402
from ltcrender.exact import auto_supersample  # noqa: E402
from reconstruct import load_model, outside_set, procedural  # noqa: E402
from reconstruct.evaluation import predict_batched  # noqa: E402
from reconstruct.exact_pool import SUPERSAMPLE_MAX  # noqa: E402
from reconstruct.identifiability import ramp_pattern  # noqa: E402
from reconstruct.metal_ambiguity import (  # noqa: E402
    albedo_bases,
    channel_gain,
    decided_maps,
    fit_uniform,
    metal_mask,
    roughness_grid,
    uniform_svbrdf,
)
from reconstruct.metrics import map_rmse  # noqa: E402
from reconstruct.patterns import bench_pattern, fixed_pattern, hand_picked_pattern, render_under  # noqa: E402
from reconstruct.procedural.params import METAL_F0_PRESETS  # noqa: E402

METALS = {"gold": METAL_F0_PRESETS[0], "copper": METAL_F0_PRESETS[1], "silver": METAL_F0_PRESETS[2],
          "iron": METAL_F0_PRESETS[4]}
DIELECTRICS = {"orange": (0.6, 0.3, 0.08), "grey": (0.4, 0.4, 0.4), "dark blue": (0.04, 0.07, 0.25),
               "dull orange": (0.35, 0.2, 0.07)}
DIELECTRIC_F0 = 0.04
ROUGHNESSES = (0.1, 0.3, 0.5, 0.7, 0.85, 1.0)
SCREEN_ROUGHNESSES = (0.5, 0.7, 0.85, 1.0)  # part 1b's metals
TAUS = (0.5, 0.7, 0.9)  # part 3: how much better a hypothesis must explain a region's pixels
HYPOTHESIS_DIELECTRIC_F0 = 0.05


def screens(size: int, learned: torch.Tensor) -> dict[str, tuple[str, torch.Tensor]]:
    """Part 1b's screens: name -> (``render_under``'s kind, pattern ``[3, size, size]``)."""
    out = {"learned (shipped)": ("learned", learned)}
    out.update({name: (name, fixed_pattern(name, size)) for name in ("constant", "linear", "step", "point")})
    out["RGB ramp"] = ("learned", ramp_pattern(size))
    out["hand-picked"] = ("learned", hand_picked_pattern(size))
    out["blocky RGB noise"] = ("learned", bench_pattern("noise", size))
    return out


def screens_table(model, size: int) -> list[str]:
    """Part 1b's lines: per screen, the best dielectric's error for each metal and roughness."""
    head = [f"{name} {r}" for name in METALS for r in SCREEN_ROUGHNESSES]
    lines = ["| screen | " + " | ".join(head) + " |", "|---|" + "---|" * len(head)]
    for name, (kind, pattern) in screens(model.pattern.shape[-1], model.pattern).items():
        def draw(maps: torch.Tensor, kind=kind, pattern=pattern) -> torch.Tensor:
            return render_under(maps, pattern, model.setup, kind)

        bases = albedo_bases(draw, size, roughness_grid())
        images = draw(torch.cat([uniform_svbrdf(size, (0.0, 0.0, 0.0), r, f0) for f0 in METALS.values()
                                 for r in SCREEN_ROUGHNESSES]))
        errors = [fit_uniform(image, bases, "dielectric").relative_error for image in images]
        lines.append(f"| {name} | " + " | ".join(f"{100 * e:.2f} %" for e in errors) + " |")
    return lines


def fits_table(renderer: str, model, size: int) -> tuple[list[dict], float]:
    """Every target of part 1 under ``renderer``: its own and the other family's best fit."""
    start = time.perf_counter()

    def draw(maps: torch.Tensor) -> torch.Tensor:
        if renderer == "ltc":
            return render(maps, model.pattern, model.setup, "ltc")
        # the pool's clamp (reconstruct/exact_pool.py): near-mirror bases would otherwise take hours
        supersample = min(auto_supersample(maps, model.pattern.shape, model.setup), SUPERSAMPLE_MAX)
        return render(maps, model.pattern, model.setup, "exact", supersample=supersample)

    bases = albedo_bases(draw, size, roughness_grid())
    targets = [("metal", name, (0.0, 0.0, 0.0), r, f0) for name, f0 in METALS.items() for r in ROUGHNESSES]
    targets += [("dielectric", name, kd, r, (DIELECTRIC_F0,) * 3) for name, kd in DIELECTRICS.items()
                for r in ROUGHNESSES]
    images = torch.cat([draw(uniform_svbrdf(size, kd, r, ks)) for _, _, kd, r, ks in targets])
    rows = []
    for (family, name, _, r, _), image in zip(targets, images, strict=True):
        other = "dielectric" if family == "metal" else "metal"
        rows.append({"family": family, "name": name, "roughness": r, "own": fit_uniform(image, bases, family),
                     "other": fit_uniform(image, bases, other)})
    return rows, time.perf_counter() - start


def region_hypotheses(model, pred: torch.Tensor, photo: torch.Tensor, tau: float) -> tuple[torch.Tensor, dict]:
    """Part 3: ``pred [B, 10, H, W]`` with each region's decision taken where the photo ``[B, 3, H, W]``
    supports one (module docstring); and the count of regions per outcome."""
    from bench_refine import region_weights

    def draw(diffuse: torch.Tensor, specular: torch.Tensor) -> torch.Tensor:
        maps = pred.clone()
        maps[:, 3:6], maps[:, 7:10] = diffuse, specular
        return render(maps, model.pattern, model.setup, "ltc")

    metal_texture = (pred[:, 3:6] + pred[:, 7:10]).clamp(0.0, 1.0)
    dielectric_texture = (pred[:, 3:6] + (pred[:, 7:10] - HYPOTHESIS_DIELECTRIC_F0).clamp_min(0.0)).clamp(0.0, 1.0)
    zero, grey = torch.zeros_like(metal_texture), torch.full_like(metal_texture, HYPOTHESIS_DIELECTRIC_F0)
    metal_const = draw(zero, zero)
    metal_basis = draw(zero, metal_texture) - metal_const
    dielectric_const = draw(zero, grey)
    dielectric_basis = draw(dielectric_texture, grey) - dielectric_const
    own = render(pred, model.pattern, model.setup, "ltc")
    labels = region_weights(pred).argmax(1)
    out, counts = pred.clone(), {"metal": 0, "dielectric": 0, "kept": 0}
    for b in range(len(pred)):
        for k in labels[b].unique():
            region = labels[b] == k

            def fit(basis: torch.Tensor, const: torch.Tensor, b=b, region=region) -> tuple[torch.Tensor, float]:
                a, y = basis[b][:, region], photo[b][:, region] - const[b][:, region]
                gain = channel_gain(a, y)
                return gain, float(((gain[:, None] * a - y) ** 2).sum())

            metal_gain, metal_res = fit(metal_basis, metal_const)
            dielectric_gain, dielectric_res = fit(dielectric_basis, dielectric_const)
            _, own_res = fit(own, torch.zeros_like(own))
            if metal_res < tau * min(dielectric_res, own_res):
                out[b, 3:6][:, region] = 0.0
                out[b, 7:10][:, region] = (metal_gain[:, None] * metal_texture[b][:, region]).clamp(0.0, 1.0)
                counts["metal"] += 1
            elif dielectric_res < tau * min(metal_res, own_res):
                out[b, 3:6][:, region] = (dielectric_gain[:, None] * dielectric_texture[b][:, region]).clamp(0.0, 1.0)
                out[b, 7:10][:, region] = HYPOTHESIS_DIELECTRIC_F0
                counts["dielectric"] += 1
            else:
                counts["kept"] += 1
    return out, counts


def colour(values: tuple[float, ...]) -> str:
    return "(" + ", ".join(f"{v:.2f}" for v in values) + ")"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--size", type=int, default=64, help="resolution of part 1's uniform targets")
    p.add_argument("--count", type=int, default=24, help="held-out materials of part 2")
    p.add_argument("--cache", default="/tmp/bench_cache")
    p.add_argument("--ambiguous", type=float, default=0.02,
                   help="a metal is ambiguous where a dielectric fits it within this relative error")
    args = p.parse_args()
    torch.manual_seed(0)
    model = load_model(None)
    tables = {renderer: fits_table(renderer, model, args.size) for renderer in ("ltc", "exact")}

    lines = [f"Command: `python benchmarks/metal_ambiguity.py --size {args.size} --count {args.count}`; "
             f"model: {model.info}. Part 1: flat uniform materials at {args.size} x {args.size} under the "
             "shipped pattern and setup, each fitted by the best uniform material of the other kind "
             "(`reconstruct/metal_ambiguity.py`: global up to a roughness grid of 0.025, the albedos in "
             "closed form), targets and fits by the same renderer; relative image error, against the "
             "1 % sensor noise of training and the online renderer's own ~2 % "
             f"(ltc: {tables['ltc'][1]:.0f} s; exact: {tables['exact'][1]:.0f} s).", "",
             "| truth | roughness | own kind's refit, ltc / exact | best other kind, ltc | best other kind, "
             "exact | its roughness, diffuse, specular (exact) |", "|---|---|---|---|---|---|"]
    exact_rows = tables["exact"][0]
    for ltc_row, exact_row in zip(tables["ltc"][0], exact_rows, strict=True):
        fit = exact_row["other"]
        lines.append(f"| {exact_row['family']} {exact_row['name']} | {exact_row['roughness']} | "
                     f"{100 * ltc_row['own'].relative_error:.2f} / {100 * exact_row['own'].relative_error:.2f} % | "
                     f"{100 * ltc_row['other'].relative_error:.2f} % | {100 * fit.relative_error:.2f} % | "
                     f"{fit.roughness:.3f}, {colour(fit.diffuse)}, {colour(fit.specular)} |")
    # the roughness from which every metal has a dielectric within --ambiguous (exact fits)
    metal_rows = [row for row in exact_rows if row["family"] == "metal"]
    ambiguous_from = min((r for r in ROUGHNESSES
                          if all(row["other"].relative_error < args.ambiguous for row in metal_rows
                                 if row["roughness"] >= r)), default=None)

    lines += ["", "Part 1b: the best dielectric's relative error for each metal (columns: metal and "
              "roughness) under other screens (online renderer; the point light its own):", ""]
    lines += screens_table(model, args.size)

    size = int(model.info.get("size", 128))
    seeds = procedural.test_seeds(args.count)
    maps = procedural.generate_batch(seeds, size)
    exact, cached = exact_inputs(model, maps, seeds, Path(args.cache))
    pred = predict_batched(model, exact)
    metal = metal_mask(maps)
    decided = decided_maps(pred, metal)
    rough = maps[:, 6:7]
    variants = [("the shipped model", pred), ("decided correctly everywhere", decided),
                ("on dielectric pixels only", torch.where(metal, pred, decided)),
                ("on metal pixels only", torch.where(metal, decided, pred))]
    hard = metal & (rough >= ambiguous_from) if ambiguous_from is not None else torch.zeros_like(metal)
    if ambiguous_from is not None:
        variants += [(f"everywhere except metals of roughness >= {ambiguous_from} (the ambiguous ones)",
                      torch.where(hard, pred, decided)),
                     (f"on metals of roughness >= {ambiguous_from} only", torch.where(hard, decided, pred))]
    share = float(metal.float().mean())
    hard_share = float(hard.float().mean())
    lines += ["", f"Part 2: the shipped model on {len(seeds)} held-out v1 materials (exact inputs; all cached: "
              f"{cached}); {100 * share:.1f} % of their pixels are metal, {100 * hard_share:.1f} % metals of "
              f"roughness >= {ambiguous_from} (from which every metal of part 1 has a dielectric within "
              f"{100 * args.ambiguous:.0f} %, exact). The decision is taken with the truth's mask "
              "(`metal_ambiguity.decided_maps`: an oracle, what a correct decision alone is worth):", "",
              "| maps | normal | diffuse | roughness | specular | average |", "|---|---|---|---|---|---|"]
    for name, maps_variant in variants:
        m = map_rmse(maps_variant, maps)
        lines.append(f"| {name} | {m['normal']:.4f} | {m['diffuse']:.4f} | {m['roughness']:.4f} | "
                     f"{m['specular']:.4f} | {m['average']:.4f} |")
    names, outside = outside_set.outside_materials(size)
    outside_exact, outside_cached = exact_inputs(model, outside, names, Path(args.cache))
    lines += ["", "Part 3: the decision from the photo at test time, per k-means region of the network's maps "
              f"(exact inputs, all cached: {cached}, {outside_cached}):", "",
              "| set | network | " + " | ".join(f"tau {t}: average (regions metal / dielectric / kept)" for t in TAUS)
              + " |", "|---|---|" + "---|" * len(TAUS)]
    for set_name, set_maps, photo, set_pred in (("held-out v1", maps, exact, pred),
                                                ("outside set", outside, outside_exact,
                                                 predict_batched(model, outside_exact))):
        cells = []
        for tau in TAUS:
            decided_set, counts = region_hypotheses(model, set_pred, photo, tau)
            cells.append(f"{map_rmse(decided_set, set_maps)['average']:.4f} ({counts['metal']} / "
                         f"{counts['dielectric']} / {counts['kept']})")
        lines.append(f"| {set_name} | {map_rmse(set_pred, set_maps)['average']:.4f} | " + " | ".join(cells) + " |")
    text = "## Metal or dielectric: what one photo tells (`benchmarks/metal_ambiguity.py`)\n\n" + "\n".join(lines)
    print(text)
    write_section(ROOT / "BENCHMARKS.md", "metal-ambiguity", text)


if __name__ == "__main__":
    main()
