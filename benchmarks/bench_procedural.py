"""The procedural generator's families side by side: time per material and what each draws.

Generates the first ``--count`` held-out seeds (``procedural.test_seeds``) at ``--size`` under the
classic generator (``families="v1"``, the default) and the widened one (``"v2"``), one seed after
the other in one process, timing each call, and prints per family: the count, milliseconds per
material, and statistics of the maps (linear diffuse mean and its sRGB saturation, roughness mean
and spatial spread, specular mean and the share of pixels whose specular is dielectric
(mean <= 0.08), in between, or metallic (>= 0.5), the median diffuse gradient per sample width
and the mean normal tilt ``1 - n_z``). A second table breaks v1 down by structure kind. Writes
the section <!-- procedural:begin --> ... <!-- procedural:end --> of BENCHMARKS.md.

    python benchmarks/bench_procedural.py [--count 500] [--size 128] [--no-write]
"""

from __future__ import annotations

import argparse
import colorsys
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import torch
from benchmarks_md import write_section

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from reconstruct import procedural  # noqa: E402
from reconstruct.encoding import DIFFUSE, NORMAL, ROUGHNESS, SPECULAR, linear_to_srgb  # noqa: E402

COLUMNS = ("materials", "ms each", "diffuse", "saturation", "roughness", "rough. spread", "specular",
           "dielectric px", "between px", "metal px", "diffuse grad.", "tilt")


def statistics(m: torch.Tensor) -> dict[str, float]:
    """What one material's maps show (the columns after the count and time)."""
    size = m.shape[-1]
    diffuse = m[DIFFUSE]
    srgb = linear_to_srgb(diffuse.mean((1, 2))).numpy()
    spec = m[SPECULAR].mean(0)
    d = diffuse.numpy()
    grad = np.hypot(np.diff(d, axis=2)[:, :-1, :], np.diff(d, axis=1)[:, :, :-1]).max(0) * size
    return {
        "diffuse": float(diffuse.mean()),
        "saturation": colorsys.rgb_to_hsv(*(float(c) for c in srgb))[1],
        "roughness": float(m[ROUGHNESS].mean()),
        "rough. spread": float(m[ROUGHNESS].std()),
        "specular": float(spec.mean()),
        "dielectric px": float((spec <= procedural.DIELECTRIC_F0_MAX + 1e-6).float().mean()),
        "between px": float(((spec > procedural.DIELECTRIC_F0_MAX + 1e-6) & (spec < 0.5)).float().mean()),
        "metal px": float((spec >= 0.5).float().mean()),
        "diffuse grad.": float(grad.mean()),
        "tilt": float(1.0 - m[NORMAL][2].mean()),
    }


def table(rows: list[tuple[str, list[dict], list[float]]], total: int, first: str = "family") -> list[str]:
    lines = [f"| {first} | " + " | ".join(COLUMNS) + " |", "|---" * (len(COLUMNS) + 1) + "|"]
    for name, stats, times in rows:
        cells = [f"{len(stats)} ({100 * len(stats) / total:.0f} %)", f"{1000 * np.mean(times):.1f}"]
        for col in COLUMNS[2:]:
            values = [s[col] for s in stats]
            cells.append(f"{np.mean(values):.3f}" if "px" in col or col == "tilt" else f"{np.mean(values):.2f}")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--count", type=int, default=500, help="held-out seeds (default 500)")
    parser.add_argument("--size", type=int, default=128, help="map size (default 128)")
    parser.add_argument("--no-write", action="store_true", help="print only, leave BENCHMARKS.md alone")
    args = parser.parse_args()
    torch.set_num_threads(1)
    seeds = procedural.test_seeds(args.count)
    procedural.generate(seeds[0], args.size, "v2")  # warm the caches (FFT grids, coordinates)
    groups: dict[tuple[str, str], tuple[list, list]] = defaultdict(lambda: ([], []))
    start = time.perf_counter()
    for k, seed in enumerate(seeds):
        for version in ("v1", "v2"):
            t0 = time.perf_counter()
            m, info = procedural.generate_with_info(seed, args.size, version)
            elapsed = time.perf_counter() - t0
            keys = [(version, "all"), (version, info["family"])]
            if version == "v1":
                keys.append(("v1 kind", info["kind"]))
            for key in keys:
                groups[key][0].append(statistics(m))
                groups[key][1].append(elapsed)
        if (k + 1) % 100 == 0:
            print(f"{k + 1}/{len(seeds)} seeds, {time.perf_counter() - start:.0f} s", file=sys.stderr)
    n = len(seeds)
    rows = [("v1 (all classic)", *groups[("v1", "all")])]
    rows += [(f"v2 {f}", *groups[("v2", f)]) for f in procedural.FAMILIES if ("v2", f) in groups]
    rows.append(("v2 (all)", *groups[("v2", "all")]))
    kinds = [(f"v1 {kind}", *groups[("v1 kind", kind)]) for kind in procedural.KINDS if ("v1 kind", kind) in groups]
    command = f"python benchmarks/bench_procedural.py --count {args.count} --size {args.size}"
    text = "\n".join([
        "## Procedural materials, classic (v1) and widened (v2) generator (`benchmarks/bench_procedural.py`)",
        "",
        f"Command: `{command}`; the first {n} held-out seeds ({seeds[0]}..{seeds[-1]}) at {args.size} x "
        f"{args.size} under each version, timed one call at a time in one process (one torch thread; the "
        "machine's two cores are shared, so times are indicative). v2's classic draws are v1's materials of "
        "the same seeds. Means over materials; *px* columns are shares of pixels by mean specular "
        "(dielectric <= 0.08 < between < 0.5 <= metal); saturation is that of the mean diffuse colour in "
        "sRGB HSV; the diffuse gradient is the mean over pixels of its largest channel's gradient, per "
        "sample width; tilt is 1 - mean n_z.",
        "",
        *table(rows, n),
        "",
        "The v1 materials by structure kind:",
        "",
        *table(kinds, n, "kind"),
    ])
    print(text)
    if not args.no_write:
        write_section(ROOT / "BENCHMARKS.md", "procedural", text)


if __name__ == "__main__":
    main()
