"""The exact renderer's adaptive form against its fixed rule, as the exact pool uses them
(``reconstruct.exact_pool.render_material``: supersampling from the material's smallest roughness,
clamped at 2): seconds per material and the error against a finer reference.

Materials are training seeds from ``--start`` (not the pool's), generator mix v2, under the pool's
pattern and setup (``runs/exact_pool_v2/capture.pt``; or a random pattern with ``--random-pattern``).
Timing: ``--size`` (the pool's 128), each material rendered by both forms one after the other.
Accuracy: the same materials generated at ``--accuracy-size``, both forms against the fixed rule at
``--reference-ss``, relative RMSE over the image. Writes the section <!-- exact-adaptive:begin -->
... <!-- exact-adaptive:end --> of BENCHMARKS.md.

    python benchmarks/bench_exact_adaptive.py [--count 6] [--size 128] [--accuracy-size 48] [--reference-ss 4]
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

from ltcrender.exact import adaptive_max_level, auto_supersample, render_exact, render_exact_adaptive  # noqa: E402
from ltcrender.geometry import CaptureSetup  # noqa: E402
from reconstruct import procedural  # noqa: E402
from reconstruct.exact_pool import SUPERSAMPLE_MAX  # noqa: E402


def relative_rmse(a: torch.Tensor, b: torch.Tensor) -> float:
    return float((a.double() - b.double()).pow(2).mean().sqrt() / b.double().pow(2).mean().sqrt())


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--count", type=int, default=6)
    p.add_argument("--start", type=int, default=790_000_000, help="first training seed")
    p.add_argument("--size", type=int, default=128)
    p.add_argument("--accuracy-size", type=int, default=48)
    p.add_argument("--reference-ss", type=int, default=4)
    p.add_argument("--pool", default="runs/exact_pool_v2")
    args = p.parse_args()
    capture = torch.load(ROOT / args.pool / "capture.pt", weights_only=True)
    pattern, setup = capture["pattern"], CaptureSetup.from_dict(capture["setup"])
    rows, totals = [], {"fixed": 0.0, "adaptive": 0.0}
    errors = {"fixed": [], "adaptive": []}
    for k in range(args.count):
        seed = args.start + k
        maps = procedural.generate(seed, args.size, "v2")[None]
        ss = min(auto_supersample(maps, pattern.shape, setup), SUPERSAMPLE_MAX)
        t = time.perf_counter()
        render_exact(maps, pattern, setup, supersample=ss)
        fixed_s = time.perf_counter() - t
        t = time.perf_counter()
        render_exact_adaptive(maps, pattern, setup, supersample=ss)
        adaptive_s = time.perf_counter() - t
        totals["fixed"] += fixed_s
        totals["adaptive"] += adaptive_s
        small = procedural.generate(seed, args.accuracy_size, "v2")[None]
        ss_small = min(auto_supersample(small, pattern.shape, setup), SUPERSAMPLE_MAX)
        reference = render_exact(small, pattern, setup, supersample=args.reference_ss)
        err = {"fixed": relative_rmse(render_exact(small, pattern, setup, supersample=ss_small), reference),
               "adaptive": relative_rmse(render_exact_adaptive(small, pattern, setup, supersample=ss_small),
                                         reference)}
        for key in err:
            errors[key].append(err[key])
        r = maps[0, 6]
        rough = f"{float(r.min()):.2f} to {float(r.max()):.2f} (median {float(r.median()):.2f})"
        rows.append(f"| {seed} | {rough} | {ss} | "
                    f"{fixed_s:.1f} | {adaptive_s:.1f} | {fixed_s / adaptive_s:.1f}x | {err['fixed']:.1e} | "
                    f"{err['adaptive']:.1e} |")
        print(rows[-1], flush=True)
    lines = [f"Command: `python benchmarks/bench_exact_adaptive.py --count {args.count} --size {args.size} "
             f"--accuracy-size {args.accuracy_size} --reference-ss {args.reference_ss}`; training seeds "
             f"{args.start}..{args.start + args.count - 1} (v2), the pool's pattern "
             f"({pattern.shape[-1]} x {pattern.shape[-2]}) and setup, supersampling as the pool picks it "
             f"(automatic, clamped at {SUPERSAMPLE_MAX}); adaptive blocks up to level "
             f"{adaptive_max_level(pattern.shape)}. Seconds at {args.size} x {args.size}, both forms one after "
             f"the other on this machine (PoCL); error: relative RMSE at {args.accuracy_size} x "
             f"{args.accuracy_size} against the fixed rule at SS = {args.reference_ss}.", "",
             "| seed | roughness | SS | fixed s | adaptive s | speed-up | fixed error | adaptive error |",
             "|---|---|---|---|---|---|---|---|", *rows, "",
             f"All {args.count}: {totals['fixed']:.1f} s fixed, {totals['adaptive']:.1f} s adaptive "
             f"(**{totals['fixed'] / totals['adaptive']:.1f}x**); error at most {max(errors['fixed']):.1e} "
             f"fixed, {max(errors['adaptive']):.1e} adaptive (the online renderer is 1.5 to 8 % off)."]
    text = "## The exact renderer's adaptive form (`benchmarks/bench_exact_adaptive.py`)\n\n" + "\n".join(lines)
    print(text)
    write_section(ROOT / "BENCHMARKS.md", "exact-adaptive", text)


if __name__ == "__main__":
    main()
