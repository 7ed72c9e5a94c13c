"""``svbrdf-exact-pool``: exact renders of training materials under a model's (held) pattern, for
``svbrdf-train``'s ``exact_pool`` (reconstruct/exact_pool.py)."""

from __future__ import annotations

import sys
from pathlib import Path

from cli.common import Parser, Progress, non_negative_int, positive_int, run

EXAMPLE = """example:
  svbrdf-exact-pool --out runs/exact_pool --count 500
      renders training materials 700000000..700000499 (generator mix v2) under the shipped model's
      pattern and setup at its size (--model for another), one file each; run it again with a
      larger --count to extend the pool, or after an interruption to finish it. Then train with
      exact_pool = "runs/exact_pool" and exact_fraction = 0.5 (the pattern held: pattern_lr = 0).
  svbrdf-exact-pool --out runs/exact_pool --count 500 --parts
      the same, and first renders the albedo parts of materials made before the pool stored them
      (exact_recolour uses them).
"""


def build_parser() -> Parser:
    p = Parser(prog="svbrdf-exact-pool", description="Render training materials with the exact renderer under "
               "a model's pattern, into a pool svbrdf-train draws exact inputs from.", epilog=EXAMPLE)
    p.add_argument("--model", help="model file whose pattern, setup and size the pool is for (default: the "
                   "shipped model)")
    p.add_argument("--out", required=True, help="the pool's folder (created, or extended)")
    p.add_argument("--count", type=positive_int, required=True, help="how many materials the pool should hold")
    p.add_argument("--start", type=non_negative_int, default=None,
                   help="first training seed (default reconstruct.exact_pool.DEFAULT_SEED_START)")
    p.add_argument("--families", default="v2", help="the generator's family mix, as svbrdf-train's families "
                   "(default v2)")
    p.add_argument("--parts", action="store_true", help="also render the albedo parts of the pool's materials "
                   "made before the parts existed (for svbrdf-train's exact_recolour; new materials always get them)")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)

    def body() -> int:
        from reconstruct import exact_pool, load_model, procedural
        from svbrdf_base.errors import InputError

        if args.families not in procedural.FAMILY_MIXES:
            raise InputError(f"--families: expected one of {sorted(procedural.FAMILY_MIXES)}, got {args.families!r}")
        start = exact_pool.DEFAULT_SEED_START if args.start is None else args.start
        if start + args.count > procedural.TRAIN_SEED_LIMIT:
            raise InputError(f"--start + --count: must stay below the training range's end "
                             f"{procedural.TRAIN_SEED_LIMIT}")
        model = load_model(args.model)
        if model.pattern_kind == "point":
            raise InputError("the model is the point-light baseline: it has no screen pattern to render under")
        bar: list[Progress] = []

        def progress(done: int, total: int, seed: int, seconds: float) -> None:
            if not bar:
                bar.append(Progress("exact renders", total, "materials"))
            bar[0].update(done)

        if args.parts and (Path(args.out) / exact_pool.CAPTURE_FILE).exists():
            parts_bar: list[Progress] = []

            def parts_progress(done: int, total: int, seed: int, seconds: float) -> None:
                if not parts_bar:
                    parts_bar.append(Progress("albedo parts", total, "materials"))
                parts_bar[0].update(done)

            added = exact_pool.add_parts(args.out, parts_progress)
            print(f"{args.out}: albedo parts rendered for {added} materials")
        size = int(model.info.get("size", 128))
        made = exact_pool.extend_pool(args.out, model.pattern, model.setup, range(start, start + args.count), size,
                                      args.families, progress)
        print(f"{args.out}: {made} materials rendered, seeds {start}..{start + args.count - 1} present")
        return 0

    return run("svbrdf-exact-pool", body)
