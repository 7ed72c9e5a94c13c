"""How far the accuracy table's cells (``bench_render.py``) move with the float32 rounding of the
exact reference: the cells of one glossy material recomputed against exact renders built with
other, equally valid float32 arithmetic, and against the float64 build.

The table's rerun on another CPU (issue 18) moved the cells of the three materials with r min 0.05
by up to 0.07 points while the code on one machine gives bitwise the same renders. OpenCL C leaves
``rsqrt`` 2 ulp of error and lets the compiler fuse ``a * b + c`` (``FP_CONTRACT``), so two devices'
float32 exact renders may differ and both be right. At r = 0.05 GGX's ``d = cos_h^2 (a^2 - 1) + 1``
cancels to ``a^2 = 6e-6`` at the lobe's peak, where float32's ``6e-8`` on ``cos_h^2`` is 1 % of ``d``,
so those ulps are amplified. Variants of the float32 build, each a prefix to the kernel source:

- ``as built``: the renderer's own (the table's reference on this machine);
- ``rsqrt +1 ulp`` / ``rsqrt -1 ulp``: every ``rsqrt`` scaled by ``1 +- 2^-23``, inside the
  standard's 2 ulp;
- ``no contraction``: ``#pragma OPENCL FP_CONTRACT OFF``, products and sums rounded separately;
- ``float64``: the kernel's double build, the reference's reference.

Per variant: the relative RMSE of its exact render against the float64 one, and the table's cell
(relative RMSE of the LTC render, per fetch, against that variant). Writes the
``<!-- exact-rounding -->`` section of BENCHMARKS.md.

    python benchmarks/exact_reference_rounding.py [--seed 1000000011] [--pattern noise]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch
from bench_render import DEFAULT_CACHE, exact_cached, relative_rmse
from benchmarks_md import write_section

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import ltcrender  # noqa: E402
from ltcrender import exact, ltc, runtime  # noqa: E402
from reconstruct import procedural  # noqa: E402
from reconstruct.patterns import BENCH_PATTERN_SIZE, bench_pattern  # noqa: E402

ULP = 2.0 ** -23  # float32's unit roundoff at 1 (half its epsilon is the rounding bound)


def _scaled_rsqrt(factor: str) -> str:
    """A prefix that makes every ``rsqrt`` of the float build return ``rsqrt(x) * factor``: overloads
    for the scalar and vector types, then ``rsqrt`` (a macro in PoCL's headers) redefined to them."""
    types = ("float", "float2", "float3", "float4", "float8", "float16")
    overloads = "".join(f"__attribute__((overloadable)) inline {t} scaled_rsqrt({t} x) "
                        f"{{ return rsqrt(x) * ({factor}f); }}\n" for t in types)
    return overloads + "#undef rsqrt\n#define rsqrt(x) scaled_rsqrt(x)\n"


VARIANTS = {
    "rsqrt +1 ulp": _scaled_rsqrt(repr(1.0 + ULP)),
    "rsqrt -1 ulp": _scaled_rsqrt(repr(1.0 - ULP)),
    "no contraction": "#pragma OPENCL FP_CONTRACT OFF\n",
}
FETCHES = ("peak", "paper", "original")


def render_variant(maps: torch.Tensor, pattern: torch.Tensor, prefix: str, ss: int) -> np.ndarray:
    """The float32 exact render of ``maps [1, 10, H, W]`` with ``prefix`` before the kernel source."""
    own = runtime.kernel_source

    def patched(name: str) -> str:
        text = own(name)
        return prefix + text if name == exact._KERNEL_FILE else text

    runtime.kernel_source = patched
    runtime._build_program.cache_clear()
    try:
        return exact.render_exact(maps, pattern, supersample=ss)[0].numpy()
    finally:
        runtime.kernel_source = own
        runtime._build_program.cache_clear()


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seed", type=int, default=1000000011, help="held-out material (r min 0.05 in the table)")
    p.add_argument("--pattern", default="noise", help="bench pattern")
    p.add_argument("--cache", default=str(DEFAULT_CACHE))
    args = p.parse_args()
    maps = procedural.generate_batch([args.seed], 128)
    pattern = bench_pattern(args.pattern, BENCH_PATTERN_SIZE)
    ss = exact.auto_supersample(maps, pattern.shape, ltcrender.CaptureSetup())
    start = time.perf_counter()
    renders = {"as built": exact_cached(maps, pattern, Path(args.cache), supersample=ss)[0]}
    for name, prefix in VARIANTS.items():
        renders[name] = render_variant(maps, pattern, prefix, ss)
        print(f"  {name}: {time.perf_counter() - start:.0f} s", flush=True)
    renders["float64"] = exact.render_exact(maps, pattern, supersample=ss, precision="double")[0].numpy()
    seconds = time.perf_counter() - start
    ltc_images = {f: ltcrender.render(maps, pattern, options=ltc.LTCOptions(fetch=f))[0].numpy() for f in FETCHES}
    lines = [f"Command: `python benchmarks/exact_reference_rounding.py --seed {args.seed} --pattern {args.pattern}`; "
             f"material {args.seed} (r min {float(maps[0, 6].min()):.3f}) under the {args.pattern} pattern "
             "at 128 x 128, "
             f"SS {ss}, {runtime.get_runtime().description}; {seconds:.0f} s for the exact renders.", "",
             "| exact reference | its relative RMSE against float64 | table cell, LTC against it (% peak / paper / "
             "original) |", "|---|---|---|"]
    for name, image in renders.items():
        cells = " / ".join(f"{100 * relative_rmse(ltc_images[f], image):.3f}" for f in FETCHES)
        lines.append(f"| {name} | {100 * relative_rmse(image, renders['float64']):.4f} % | {cells} |")
    spread = [100 * relative_rmse(ltc_images["peak"], image) for image in renders.values()]
    lines += ["", f"The peak fetch's cell spans {min(spread):.3f} to {max(spread):.3f} % over these references "
              f"({max(spread) - min(spread):.3f} points)."]
    text = "## The accuracy table's cells under the exact reference's float32 rounding\n\n" + "\n".join(lines)
    print(text)
    write_section(ROOT / "BENCHMARKS.md", "exact-rounding", text)


if __name__ == "__main__":
    main()
