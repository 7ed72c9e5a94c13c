"""``ltc-fit``: fit LTC tables for the Cook-Torrance BRDF (kernels/brdf.h)."""

from __future__ import annotations

import shlex
import sys

from cli.common import Number, Parser, Progress, number_in, positive_int, run, writable_file

EXAMPLE = """example:
  ltc-fit --size 64 --out ltc_64.exr --report ltc_64.png
  ltc-fit --size 32 --masking schlick-ggx --out ltc_schlick.npz --validate 200
"""

# fitting.FitOptions' limits, checked as the arguments are read (before any work, one line)
TABLE_SIZE = Number(int, "an integer >= 2", lambda v: v >= 2)
SAMPLES = Number(int, "a positive multiple of 4", lambda v: v > 0 and v % 4 == 0)


def build_parser() -> Parser:
    from ltcrender import fitting

    p = Parser(prog="ltc-fit", description="Fit an LTC table (M^-1, norm, Fresnel) for Cook-Torrance "
               "with GGX, on a (roughness, sqrt(1 - cos theta_v)) grid.", epilog=EXAMPLE)
    p.add_argument("--size", type=TABLE_SIZE, default=64, help="cells per axis (default 64)")
    p.add_argument("--samples", type=SAMPLES, default=32,
                   help="samples per axis of each error integral, a multiple of 4 (default 32)")
    p.add_argument("--masking", choices=list(fitting.MASKINGS), default="height-correlated",
                   help="masking-shadowing term (default height-correlated Smith)")
    p.add_argument("--out", type=writable_file, default="ltc_table.exr",
                   help="output table, .exr or .npz (default ltc_table.exr)")
    p.add_argument("--report", type=writable_file, help="also write a PNG: error heat map and lobes")
    p.add_argument("--validate", type=positive_int, metavar="N",
                   help="also measure the table on N random quad lights against brute force")
    p.add_argument("--parametrization", choices=("tilted", "reference"), default="tilted",
                   help="tilted: 4 free LTC parameters; reference: tilt fixed as in Heitz et al.'s fitLTC")
    p.add_argument("--error-power", type=int, choices=(1, 2, 3), default=1,
                   help="exponent p of the fit objective integral |f cos - norm D|^p (default 1; "
                        "Heitz et al.'s fitLTC uses 3)")
    p.add_argument("--fresnel-f0", type=number_in(0, 1), default=0.0,
                   help="also fit the lobe weighted by Schlick's F with this F0 (default 0: off)")
    p.add_argument("--fresnel-weight", type=number_in(0, 1000), default=1.0,
                   help="weight of that Schlick term against the F = 1 term (default 1)")
    p.add_argument("--precision", choices=("float", "double"), default="float",
                   help="floating-point type of the OpenCL error integrals and the fit (default float; double "
                        "needs a device with cl_khr_fp64); the table is stored as float either way")
    return p


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    args = build_parser().parse_args(argv)

    def body() -> int:
        from ltcrender import fitting, report
        from ltcrender.tables import LTCTable
        from svbrdf_base.errors import InputError

        if args.out.suffix.lower() not in (".exr", ".npz"):
            raise InputError(f"{args.out}: table files must end in .exr or .npz")
        opts = fitting.FitOptions(size=args.size, samples=args.samples, masking=args.masking,
                                  precision=args.precision, error_power=args.error_power,
                                  parametrization=args.parametrization, fresnel_f0=args.fresnel_f0,
                                  fresnel_weight=args.fresnel_weight)
        bar = Progress("fitting", args.size, "rows")
        result = fitting.fit(opts, progress=lambda done, total: bar.update(done))
        table = LTCTable(result.m_inv, result.norm, result.fresnel, result.lobe_error, args.masking, {
            "ltc_command": "ltc-fit " + shlex.join(argv),
            "ltc_samples": str(args.samples),
            "ltc_error_power": str(args.error_power),
            "ltc_parametrization": args.parametrization,
            "ltc_fresnel_f0": str(args.fresnel_f0),
            "ltc_fresnel_weight": str(args.fresnel_weight),
            "ltc_fit_seconds": f"{result.seconds:.2f}",
        })
        table.save(args.out)
        print(f"fitted {args.size}x{args.size} cells in {result.seconds:.2f} s "
              f"({result.iterations.mean():.0f} Nelder-Mead iterations per cell on average)")
        print(f"lobe vs LTC relative L1 distance: mean {result.lobe_error.mean():.4f}, "
              f"median {float(__import__('numpy').median(result.lobe_error)):.4f}, max {result.lobe_error.max():.4f}")
        print(f"wrote {args.out}")
        if args.report:
            report.write_fit_report(args.report, table, title=f"ltc-fit {shlex.join(argv)}")
            print(f"wrote {args.report}")
        if args.validate:
            from ltcrender import validation

            cases = validation.random_quad_cases(args.validate, seed=0)
            for f0, name in ((None, "F = 1"), (0.04, "Schlick F0 = 0.04")):
                ref = [validation.brute_force_quad_integral(c, args.masking, f0) for c in cases]
                acc = validation.accuracy(table, cases, ref, f0)
                print(f"quad lights, {name}: relative RMS error {100 * acc.relative_rms:.2f} %, "
                      f"median {100 * acc.median_relative:.2f} % ({acc.count} lights)")
        return 0

    return run("ltc-fit", body)


if __name__ == "__main__":
    sys.exit(main())
