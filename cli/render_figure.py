"""``ltc-figure``: one picture of the LTC renderer against the exact one (reconstruct.render_figure)."""

from __future__ import annotations

import sys
from pathlib import Path

from cli.common import Number, Numbers, Parser, non_negative_int, positive_int, run

PROG = "ltc-figure"
EXAMPLE = f"""examples:
  {PROG} --seed 1000000003 --pattern noise --size 128 --out fig.png --pixel 64,40
  {PROG} --seed 7 --pattern runs/try/pattern.png --size 64 --out fig.png --fetch original

Writes one PNG: the pattern | the LTC render | the exact render, then the relative error | the
gradient of one pixel's luminance with respect to the pattern | the numbers. The material is
reconstruct.procedural's SEED; the pattern a benchmark pattern (reconstruct.patterns.bench_pattern)
or an image file (8/16-bit sRGB-decoded, resized to --pattern-size).
"""

pixel_index = Numbers("I,J: a row and a column, integers >= 0", count=2, accept=lambda v: v >= 0 and v == int(v))


def build_parser() -> Parser:
    from ltcrender.ltc import FETCHES, LTCOptions
    from reconstruct.patterns import BENCH_PATTERN_SIZE, BENCH_PATTERNS
    from reconstruct.render_figure import MIN_SIZE

    p = Parser(prog=PROG, description="LTC render | exact render | relative error | one pixel's gradient over "
               "the pattern, as one PNG.", epilog=EXAMPLE)
    p.add_argument("--seed", type=non_negative_int, required=True, help="procedural material seed (>= 0)")
    p.add_argument("--pattern", required=True,
                   help=f"one of {', '.join(BENCH_PATTERNS)} (reconstruct.patterns.bench_pattern) or an image file")
    p.add_argument("--size", type=Number(int, f"an integer >= {MIN_SIZE}", lambda v: v >= MIN_SIZE), default=128,
                   help="map size in pixels (default 128)")
    p.add_argument("--out", type=Path, required=True, help="the PNG to write (atomically; folders are created)")
    p.add_argument("--pixel", type=pixel_index, default=None,
                   help="I,J: row, column of the pixel whose gradient is drawn (default the centre)")
    p.add_argument("--pattern-size", type=positive_int, default=BENCH_PATTERN_SIZE,
                   help=f"pattern size (default {BENCH_PATTERN_SIZE}; a multiple of 16 for the benchmark patterns)")
    p.add_argument("--fetch", choices=tuple(FETCHES), default=LTCOptions.fetch,
                   help=f"LTC fetch (default {LTCOptions.fetch})")
    p.add_argument("--supersample", type=positive_int, default=None,
                   help="exact renderer's supersampling (default automatic)")
    p.add_argument("--diffuse-gradient", action="store_true",
                   help="keep the diffuse term's gradient (the paper truncates it)")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)

    def body() -> int:
        from reconstruct.render_figure import make_figure

        pixel = None if args.pixel is None else (int(args.pixel[0]), int(args.pixel[1]))
        make_figure(args.seed, args.pattern, args.size, args.out, pixel, args.pattern_size, args.fetch,
                    args.supersample, args.diffuse_gradient)
        return 0

    return run(PROG, body)


if __name__ == "__main__":
    sys.exit(main())
