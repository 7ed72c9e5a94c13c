"""``svbrdf-run``: one photo of a capture in, material maps out."""

from __future__ import annotations

import sys

from cli.common import (
    OrWord,
    Parser,
    field_of_view,
    non_negative_float,
    non_negative_int,
    pixel_box,
    positive_float,
    positive_int,
    run,
)

EXAMPLE = """examples:
  svbrdf-run photo.jpg --out maps/                       # FOV from EXIF, the model's geometry
  svbrdf-run photo.jpg --out maps/ --screen 20 --distance 20 --gap 2 --fov 68
  svbrdf-run photo.jpg --out maps/ --markers --white-balance frame
  svbrdf-run photo.jpg --out maps/ --crop 1210,380,1790,960 --exposure auto
  svbrdf-run photo.jpg --out maps/ --size 512             # tiled inference at 512 x 512
  svbrdf-run photo.jpg --out maps/ --refine               # then 200 steps of refinement

Finding the sample: by default (FOV mode) the camera is taken to stand where the capture
geometry puts it, looking straight down, and the sample is the mirror-configuration square seen
through the given (or EXIF) horizontal field of view. --markers detects the printed frame of
svbrdf-frame instead (any camera pose); --crop takes a pixel rectangle.

Exposure: by default the photo's linear values are radiance in units of the screen's white
(lock the exposure so the screen's white would just reach the top of the range); --exposure K
says the photo is K times brighter than that; --exposure auto matches the brightness the model
saw in training (an unknown exposure, at the cost of absolute albedo).

Refinement: --refine [STEPS] fits the network's maps to the photo by inverse rendering (the
online renderer's gradient with respect to the maps), keeping them near the prediction and
smooth, with unknown colour gains for the exposure and white balance and clipped pixels masked
(reconstruct/refine.py says how); the re-render error before and after goes into summary.png.
--refine 0 is no refinement. A sample above 1024 x 1024 pixels (or any, with --refine-tiles) is
refined on the tiles the network ran on, blended alike, with STEPS and the time limit shared
among them.

Writes normal.png diffuse.png roughness.png specular.png maps.exr rerender.png relit.png
summary.png material.mtlx into --out.
"""


def build_parser() -> Parser:
    p = Parser(prog="svbrdf-run", description="Estimate the SVBRDF maps of a flat material from one photo "
               "taken under the learned light pattern (see svbrdf-pattern).", epilog=EXAMPLE)
    p.add_argument("photo", help="the photo: JPEG, PNG, TIFF, EXR, HDR (8/16-bit sRGB or linear float)")
    p.add_argument("--out", required=True, help="output folder (created; existing map files are replaced)")
    p.add_argument("--model", help="model file from svbrdf-train (default: the shipped model)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--markers", action="store_true", help="find the sample by the printed marker frame")
    where.add_argument("--crop", type=pixel_box, metavar="X0,Y0,X1,Y1", help="the sample's pixel rectangle")
    p.add_argument("--screen", type=positive_float, metavar="L", help="screen side length (any unit)")
    p.add_argument("--distance", type=positive_float, metavar="H", help="screen (and camera) height above the sample")
    p.add_argument("--gap", type=non_negative_float, metavar="D",
                   help="gap between the camera and the screen's near edge")
    p.add_argument("--fov", type=field_of_view, metavar="DEG",
                   help="the photo's horizontal field of view (default: EXIF)")
    p.add_argument("--exposure", type=OrWord("auto", positive_float), default=1.0, metavar="K|auto",
                   help="exposure (see below)")
    p.add_argument("--white-balance", type=OrWord("frame", pixel_box), metavar="X0,Y0,X1,Y1|frame",
                   help="neutralise a grey-card region, or the frame's white paper (with --markers)")
    p.add_argument("--size", type=positive_int, help="output resolution (default: the model's; larger is tiled)")
    p.add_argument("--force", action="store_true", help="run even for a geometry the model was not trained for")
    p.add_argument("--refine", type=non_negative_int, nargs="?", const=-1, default=0, metavar="STEPS",
                   help="refine the maps against the photo for STEPS steps (200 without a number; default 0: none)")
    p.add_argument("--refine-time", type=positive_float, metavar="SECONDS",
                   help="time limit of the refinement (default 30)")
    p.add_argument("--refine-tiles", action="store_true",
                   help="refine tile by tile on the inference's tiles (default: only a sample above 1024 x 1024)")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)

    def body() -> int:
        from reconstruct import load_model
        from reconstruct.pipeline import RunOptions, run_photo
        from reconstruct.refine import REFINE_STEPS
        from svbrdf_base.errors import InputError
        from svbrdf_base.fileio import check_output_folder

        if args.white_balance == "frame" and not args.markers:
            raise InputError("--white-balance frame needs --markers (the frame's paper is found through them)")
        out = check_output_folder(args.out)  # before any work; the folder is made when the maps are written
        model = load_model(args.model)
        mode = "markers" if args.markers else "crop" if args.crop else "fov"
        options = RunOptions(mode=mode, screen=args.screen, distance=args.distance, gap=args.gap,
                             fov_deg=args.fov, crop=args.crop, exposure=args.exposure,
                             white_balance=args.white_balance, size=args.size, force=args.force,
                             refine=REFINE_STEPS if args.refine == -1 else args.refine, refine_time=args.refine_time,
                             refine_tiles=True if args.refine_tiles else None)
        result = run_photo(args.photo, out, model, options, log=lambda line: print(line, file=sys.stderr))
        for note in result.notes:
            print(note, file=sys.stderr)
        split = ", ".join(f"{k} {v:.2f} s" for k, v in result.timings.items())
        print(f"wrote {out}/summary.png and the maps ({split}; total {sum(result.timings.values()):.2f} s)")
        return 0

    return run("svbrdf-run", body)


if __name__ == "__main__":
    sys.exit(main())
