"""How well can one image tell a normal's x-tilt and its y-tilt, per screen pattern? (issue 15 item 4)

The shipped model predicts the x component of held-out normals far better than the y component
(``bench_model.py``'s tilt line: `metrics.normal_tilt_rmse`), and the shipped pattern varies along x
only. This puts a number on the cause: the per-pixel Cramer-Rao bound at the truth
(``reconstruct.identifiability``: the torch oracle's Jacobian, 1 % sensor noise with its floor, the
weak uniform prior), split into the normal's two tilt parameters, with the other maps known
(``normal``), or roughness or diffuse unknown too. The tilts are along the identifiability
study's tangents ``t1 = n x X`` and ``t2 = n x t1``, which for a near-flat normal are the world's +y
and -x. Patterns: the shipped one, the shipped one with red replaced by a y ramp
(``patterns.with_y_ramp``, the pattern of ``configs/experiments/pattern_y_red.toml``), the RGB ramp
(``patterns.ramp_pattern``) and a constant white screen. Materials: the first ``--count`` held-out v1
seeds and the outside set, made at 128 and area-downsampled to ``--size``. Writes the
``<!-- tilt-bounds -->`` section of BENCHMARKS.md.

    python benchmarks/tilt_bounds.py [--count 48] [--size 32]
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

from identifiability import downsampled  # noqa: E402

from reconstruct import identifiability, load_model, outside_set, patterns, procedural  # noqa: E402

SUBSETS = (("normal",), ("normal", "roughness"), ("normal", "diffuse"))  # the unknown maps
# the normal's two parameters, first in identifiability.bound_covariance's order: t1 ~ +y, t2 ~ -x near flat
TILTS = (("y", 0), ("x", 1))


def tilt_screens(shipped: torch.Tensor, constant: bool = True) -> dict[str, torch.Tensor]:
    """The screens both tilt benchmarks compare: the shipped pattern, it with red a y ramp, the RGB
    ramp and (``constant``) a constant white screen, all at the shipped pattern's size."""
    screens = {"shipped": shipped, "shipped, red a y ramp": patterns.with_y_ramp(shipped),
               "RGB ramp": patterns.ramp_pattern(shipped.shape[-1])}
    if constant:
        screens["constant white"] = torch.ones_like(shipped)
    return screens


def tilt_bounds(maps: torch.Tensor, pattern: torch.Tensor, setup) -> dict[str, dict[str, dict[str, float]]]:
    """Per subset of :data:`SUBSETS` and tilt axis: the bound's RMS over pixels and the share of pixels
    where it is below ``identifiability.DETERMINED``."""
    oracle = identifiability.Oracle(pattern, setup)
    with torch.no_grad():
        image = oracle.render(maps)
    white = identifiability.whitened(identifiability.local_jacobian(maps, oracle), image).double()
    out = {}
    for subset in SUBSETS:
        cov = identifiability.bound_covariance(white, subset)
        name = " + ".join(subset)
        out[name] = {}
        for axis, col in TILTS:
            bound = cov[..., col, col].sqrt()
            out[name][axis] = {"rms": float(bound.pow(2).mean().sqrt()),
                               "determined": float((bound < identifiability.DETERMINED).float().mean())}
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--count", type=int, default=48, help="held-out v1 seeds")
    p.add_argument("--size", type=int, default=32, help="resolution of the bound (the maps area-downsampled)")
    args = p.parse_args()
    start = time.perf_counter()
    model = load_model(None)
    shipped = model.pattern.float()
    screens = tilt_screens(shipped)
    sets = {"held-out": downsampled(procedural.generate_batch(procedural.test_seeds(args.count), 128), args.size),
            "outside": downsampled(outside_set.outside_materials(128)[1], args.size)}
    lines = [f"Command: `python benchmarks/tilt_bounds.py --count {args.count} --size {args.size}`; {args.count} "
             f"held-out v1 materials and the outside set's {len(sets['outside'])}, made at 128 and "
             f"area-downsampled to {args.size} x {args.size}. Cramer-Rao bound of each tilt (encoded units, RMS "
             f"over pixels; in brackets the share of pixels below {identifiability.DETERMINED}), the other maps "
             "known, or roughness or diffuse unknown too. Cells: held-out / outside.", "",
             "| pattern | unknowns | y-tilt bound | x-tilt bound | y / x |", "|---|---|---|---|---|"]
    for name, pattern in screens.items():
        bounds = {k: tilt_bounds(maps, pattern, model.setup) for k, maps in sets.items()}
        for subset in (" + ".join(subset) for subset in SUBSETS):
            cells = []
            for axis, _ in TILTS:
                cells.append(" / ".join(f"{bounds[k][subset][axis]['rms']:.4f} "
                                        f"({100 * bounds[k][subset][axis]['determined']:.0f} %)" for k in sets))
            ratio = " / ".join(f"{bounds[k][subset]['y']['rms'] / bounds[k][subset]['x']['rms']:.2f}" for k in sets)
            lines.append(f"| {name} | {subset} | {cells[0]} | {cells[1]} | {ratio} |")
    lines += ["", f"Took {time.perf_counter() - start:.0f} s."]
    text = "## The normal's two tilts: what each screen lets one image tell (`benchmarks/tilt_bounds.py`)\n\n" + \
        "\n".join(lines)
    print(text)
    write_section(ROOT / "BENCHMARKS.md", "tilt-bounds", text)


if __name__ == "__main__":
    main()
