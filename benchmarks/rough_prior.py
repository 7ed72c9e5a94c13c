#!/usr/bin/env python
"""What the training generator says a rough pixel's specular albedo is: the prior the network hedges to.

At high roughness a lobe is broad and dim, and one photo tells a specular albedo of 0.04 from one of
0.15 by a few per cent of the image at most (BENCHMARKS.md identifiability, metal-ambiguity). Under
the squared map loss the network then answers with the training set's mean specular for such pixels,
whatever a photo's material really is. This counts, per roughness band, the pixels of the
generator's training draws (``--seeds`` training seeds under each ``--families``, at ``--size``)
and of the frozen outside set (for reference, not tuned on), and their specular albedo (the grey
mean of its linear RGB): its mean and the shares below 0.06 (a dielectric's F0), from 0.06 to 0.2,
and from 0.2 (metals, partial metals, strong coatings). With ``--models 'LABEL=PATH' ...``, also
what each model answers there: on the outside materials with pixels rougher than 0.7, the mean of
the specular it predicts on those pixels from their exact render under its own capture (the cached
inputs of ``bench_model.exact_inputs``). Writes the section
<!-- rough-prior:begin --> ... <!-- rough-prior:end --> of BENCHMARKS.md.

    python benchmarks/rough_prior.py [--seeds 300] [--size 64] [--families v1 v2]
                                     [--models 'LABEL=PATH' ...] [--cache /tmp/bench_cache] [--no-write]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch
from benchmarks_md import write_section

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from reconstruct import outside_set, procedural  # noqa: E402

SECTION = "rough-prior"
ROUGHNESS_BANDS = ((0.0, 0.4), (0.4, 0.7), (0.7, 1.0001))  # [low, high): the last one holds 1
SPECULAR_EDGES = (0.06, 0.2)  # a dielectric's F0 lies below the first; metals above the second


def band_rows(label: str, maps: torch.Tensor) -> list[str]:
    """Table rows, one a roughness band, for a batch ``[B, 10, H, W]``: the band's share of the
    pixels, then of its pixels the specular's mean and the shares below, between and above
    :data:`SPECULAR_EDGES`."""
    roughness = maps[:, 6].reshape(-1)
    specular = maps[:, 7:10].mean(dim=1).reshape(-1)
    lo, hi = SPECULAR_EDGES
    rows = []
    for low, high in ROUGHNESS_BANDS:
        inside = (roughness >= low) & (roughness < high)
        s = specular[inside]
        band = f"{low:.1f} to {min(high, 1.0):.1f}"
        if s.numel() == 0:
            rows.append(f"| {label} | {band} | 0 % | | | | |")
            continue
        shares = [(s < lo).double().mean(), ((s >= lo) & (s < hi)).double().mean(), (s >= hi).double().mean()]
        rows.append(f"| {label} | {band} | {100 * float(inside.double().mean()):.0f} % | {float(s.mean()):.3f} | "
                    + " | ".join(f"{100 * float(x):.0f} %" for x in shares) + " |")
    return rows


def rough_specular(maps: torch.Tensor, pred: torch.Tensor, threshold: float = ROUGHNESS_BANDS[-1][0]) -> list:
    """Per material of ``maps`` / ``pred`` (``[B, 10, H, W]``): the true and the predicted specular's
    mean (grey) over its pixels rougher than ``threshold`` by the truth, or None where it has none."""
    out = []
    for truth, guess in zip(maps, pred, strict=True):
        rough = truth[6] >= threshold
        out.append(None if not rough.any() else
                   (float(truth[7:10].mean(dim=0)[rough].mean()), float(guess[7:10].mean(dim=0)[rough].mean())))
    return out


def model_rows(models: list[str], cache: Path) -> list[str]:
    """The outside-set table's rows: per material with rough pixels, the truth's specular there and
    each model's answer, from exact inputs at the model's size."""
    from bench_model import exact_inputs

    from reconstruct import load_model
    from reconstruct.evaluation import predict_batched

    answers, truth, names = {}, None, None
    for item in models:
        label, path = item.split("=", 1)
        model = load_model(path)
        names, maps = outside_set.outside_materials(int(model.info.get("size", 128)))
        images, _ = exact_inputs(model, maps, names, cache, True)
        pairs = rough_specular(maps, predict_batched(model, images))
        truth = [None if p is None else p[0] for p in pairs]
        answers[label] = [None if p is None else p[1] for p in pairs]
    return [f"| {name} | {truth[k]:.3f} | " + " | ".join(f"{answers[label][k]:.3f}" for label in answers) + " |"
            for k, name in enumerate(names) if truth[k] is not None]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=300, help="training seeds drawn under each generator")
    p.add_argument("--size", type=int, default=64)
    p.add_argument("--families", nargs="+", default=["v1", "v2"])
    p.add_argument("--models", nargs="*", default=[], help="LABEL=PATH: models whose answers are listed")
    p.add_argument("--cache", type=Path, default=Path("/tmp/bench_cache"))
    p.add_argument("--no-write", action="store_true")
    args = p.parse_args()
    rows = []
    for families in args.families:
        maps = torch.stack([procedural.generate_with_info(procedural.train_seed(k), args.size, families)[0]
                            for k in range(args.seeds)])
        rows += band_rows(f"training draws, families {families} ({args.seeds} seeds)", maps)
    names, outside = outside_set.outside_materials(args.size)
    rows += band_rows(f"outside set ({len(names)} materials, reference only)", outside)
    lo, hi = SPECULAR_EDGES
    models_flag = " --models " + " ".join(args.models) if args.models else ""
    text = "\n".join([
        "## What the generator says a rough pixel's specular is (`benchmarks/rough_prior.py`)", "",
        f"Command: `python benchmarks/rough_prior.py --seeds {args.seeds} --size {args.size} --families "
        f"{' '.join(args.families)}{models_flag}`. Pixels per roughness band and, of a band's pixels, the specular "
        "albedo "
        "(grey mean of its linear RGB): its mean and its shares by value. The squared map loss makes the "
        "network answer a pixel whose specular the photo does not tell with the band's mean.", "",
        f"| draws | roughness | pixels | specular mean | below {lo} | {lo} to {hi} | from {hi} |",
        "|---|---|---|---|---|---|---|", *rows])
    if args.models:
        labels = [item.split("=", 1)[0] for item in args.models]
        text += "\n".join([
            "", "", f"What the models answer on the outside materials' pixels rougher than {ROUGHNESS_BANDS[-1][0]} "
            "(exact inputs, adaptive form): the mean specular there, true and predicted. Models: "
            + "; ".join(f"`{item}`" for item in args.models) + ".", "",
            "| outside material | truth | " + " | ".join(labels) + " |",
            "|---|---|" + "---|" * len(labels), *model_rows(args.models, args.cache)])
    print(text)
    if not args.no_write:
        write_section(ROOT / "BENCHMARKS.md", SECTION, text)


if __name__ == "__main__":
    main()
