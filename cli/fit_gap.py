"""``svbrdf-fit-gap``: fit a model of the online renderer's error (reconstruct/render_gap.py) to an
exact pool's materials, for ``svbrdf-train``'s ``render_gap``."""

from __future__ import annotations

import sys

from cli.common import Parser, Progress, non_negative_int, positive_int, run, writable_file

EXAMPLE = """example:
  svbrdf-fit-gap --pool runs/exact_pool_v2 --out runs/render_gap_v2.pt
      fits the correction on the pool's materials but the last 56 (by seed), and reports the LTC
      renders' relative error against the exact ones on those 56, before and after. Then train with
      render_gap = "runs/render_gap_v2.pt" (the pattern held: pattern_lr = 0).
"""


def build_parser() -> Parser:
    p = Parser(prog="svbrdf-fit-gap", description="Fit a per-pixel model of the online (LTC) renderer's error "
               "against the exact renders of an exact pool, under the pool's pattern and setup.", epilog=EXAMPLE)
    p.add_argument("--pool", required=True, help="the exact pool's folder (svbrdf-exact-pool)")
    p.add_argument("--out", required=True, type=writable_file, help="the model file to write")
    p.add_argument("--steps", type=positive_int, default=3000, help="Adam steps (default 3000)")
    p.add_argument("--holdout", type=non_negative_int, default=56,
                   help="the pool's last materials left out of the fit and reported on (default 56)")
    p.add_argument("--seed", type=non_negative_int, default=0)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)

    def body() -> int:
        from reconstruct import exact_pool, render_gap
        from reconstruct.identifiability import relative_image_error
        from svbrdf_base.errors import InputError

        pool, pattern, setup = exact_pool.load_pool_as_made(args.pool)
        fit = len(pool) - args.holdout
        if fit < 1:
            raise InputError(f"--holdout {args.holdout}: the pool holds {len(pool)} materials, none left to fit")
        bar = Progress("fitting", args.steps, "steps")
        model = render_gap.fit_render_gap(pool.maps[:fit], pool.images[:fit], pattern, setup, args.steps,
                                          seed=args.seed, progress=lambda step, loss: bar.update(step))
        info = {"pool": str(args.pool), "fitted_on": fit, "steps": args.steps, "seed": args.seed,
                "seeds": [pool.seeds[0], pool.seeds[fit - 1]]}
        if args.holdout:
            maps, exact = pool.maps[fit:], pool.images[fit:]
            probes = render_gap.probe_images(maps, pattern, setup)
            before = relative_image_error(probes[:, :3], exact)
            after = relative_image_error(model.correct(maps, probes).detach(), exact)
            info.update(holdout=args.holdout, ltc_error_median=float(before.median()),
                        corrected_error_median=float(after.median()))
            print(f"{args.holdout} held-out pool materials, relative error against the exact render: LTC median "
                  f"{100 * float(before.median()):.2f} % (mean {100 * float(before.mean()):.2f} %), corrected "
                  f"median {100 * float(after.median()):.2f} % (mean {100 * float(after.mean()):.2f} %)")
        render_gap.save_render_gap(model, args.out, info)
        print(f"{args.out}: fitted on {fit} materials, {args.steps} steps")
        return 0

    return run("svbrdf-fit-gap", body)
