"""``svbrdf-frame``: write the printable ArUco marker frame that lies around the sample."""

from __future__ import annotations

import math
import sys

from cli.common import Parser, positive_float, run, writable_file

EXAMPLE = """example:
  svbrdf-frame --out frame.pdf --sample-mm 100          # one A4 page; print at 100 %
  svbrdf-frame --out frame.png --sample-mm 100 --dpi 300

Print it at 100 % (no "fit to page"), check the 50 mm bar of the PDF with a ruler, cut out the
square opening (exactly --sample-mm wide) and lay the frame flat around the sample. The sheet is
{ratio:.2f} times the sample's width: up to a {largest} mm sample fits on A4; a larger one gets a page of
its own size (and a warning).
"""


def build_parser() -> Parser:
    from reconstruct.markers import FrameLayout, largest_sample_mm, sheet_mm

    layout = FrameLayout()
    epilog = EXAMPLE.format(ratio=sheet_mm(layout, 1.0), largest=math.floor(largest_sample_mm(layout)))
    p = Parser(prog="svbrdf-frame", description="Write the printable marker frame (ArUco markers around "
               "a square opening the size of the sample) as a one-page PDF or a PNG.", epilog=epilog)
    p.add_argument("--out", type=writable_file, required=True, help="output file, .pdf or .png")
    p.add_argument("--sample-mm", type=positive_float, default=100.0,
                   help="side of the material sample (the frame's opening) in millimetres (default 100)")
    p.add_argument("--dpi", type=positive_float,
                   help="image resolution (default 300 for PNG, 600 for the image inside the PDF)")
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    if args.out.suffix.lower() not in (".pdf", ".png"):
        parser.error(f"--out: {args.out}: the frame is written as .pdf or .png")

    def body() -> int:
        from reconstruct.markers import FrameLayout, largest_sample_mm, sheet_mm, write_frame

        layout = FrameLayout()
        write_frame(args.out, layout, sample_mm=args.sample_mm, dpi=args.dpi)
        side = sheet_mm(layout, args.sample_mm)
        print(f"wrote {args.out}: {layout.count} markers around a {args.sample_mm:g} mm opening, "
              f"sheet {side:.1f} mm square")
        largest = largest_sample_mm(layout)
        if args.sample_mm > largest:
            made = "the PDF's page is made as large" if args.out.suffix.lower() == ".pdf" else "so is the image"
            sys.stderr.write(f"svbrdf-frame: warning: the sheet is {side:.0f} mm square and does not fit on an A4 "
                             f"page (210 x 297 mm); {made}: print it at 100 % on paper that size, or use a smaller "
                             f"--sample-mm (up to {math.floor(largest)} mm fits on A4)\n")
        return 0

    return run("svbrdf-frame", body)


if __name__ == "__main__":
    sys.exit(main())
