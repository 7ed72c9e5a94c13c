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
and the others. Writes the ``<!-- metal-ambiguity -->`` section of BENCHMARKS.md.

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
from reconstruct import load_model, procedural  # noqa: E402
from reconstruct.evaluation import predict_batched  # noqa: E402
from reconstruct.exact_pool import SUPERSAMPLE_MAX  # noqa: E402
from reconstruct.identifiability import ramp_pattern  # noqa: E402
from reconstruct.metal_ambiguity import (  # noqa: E402
    albedo_bases,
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
    if ambiguous_from is not None:
        hard = metal & (rough >= ambiguous_from)
        variants += [(f"everywhere except metals of roughness >= {ambiguous_from} (the ambiguous ones)",
                      torch.where(hard, pred, decided)),
                     (f"on metals of roughness >= {ambiguous_from} only", torch.where(hard, decided, pred))]
    share = float(metal.float().mean())
    hard_share = float((metal & (rough >= ambiguous_from)).float().mean()) if ambiguous_from is not None else 0.0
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
    text = "## Metal or dielectric: what one photo tells (`benchmarks/metal_ambiguity.py`)\n\n" + "\n".join(lines)
    print(text)
    write_section(ROOT / "BENCHMARKS.md", "metal-ambiguity", text)


if __name__ == "__main__":
    main()
