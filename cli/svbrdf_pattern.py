"""``svbrdf-pattern``: the model's learned pattern for a real display, and how to set up the capture."""

from __future__ import annotations

import os
import sys
from pathlib import Path

from cli.common import Parser, pixel_size, positive_float, run, writable_file

EXAMPLE = """orientation:
  The pattern is defined as seen from above through the screen (row 0 = +y edge, column 0 = -x
  edge; docs/conventions.md section 4). The display faces down and is seen from below, so the image
  written here is the pattern MIRRORED LEFT-RIGHT (rows unchanged). Put the camera beside the
  display's RIGHT edge (right as the displayed picture is oriented).

example:
  svbrdf-pattern --screen-px 1536x2048 --screen-cm 14.7 --out ipad_pattern
      writes ipad_pattern.png and ipad_pattern.html (open the page on the display, tap it
      for full screen: it shows the pattern pixel for pixel, never scaled to the window, locks
      the orientation where the browser allows, and says on screen when the display cannot show
      it at its planned size) and prints where to put display, camera and sample
  svbrdf-pattern --model runs/shipped/model.pt --screen-px 2048x1536 --align camera
"""


def output_stem(text: str) -> str:
    """An output name whose NAME.png and NAME.html can be written (checked before any work)."""
    for ext in (".png", ".html"):
        writable_file(text + ext)
    return text


def build_parser() -> Parser:
    p = Parser(prog="svbrdf-pattern", description="Write the model's learned light pattern for display "
               "on a screen (PNG and a self-contained HTML page) and print the capture set-up.",
               epilog=EXAMPLE)
    p.add_argument("--model", help="model file (default: the model shipped with the package)")
    p.add_argument("--screen-px", type=pixel_size, required=True, metavar="WxH",
                   help="the display's resolution in pixels, width x height as the picture will be shown")
    p.add_argument("--screen-cm", type=positive_float, metavar="W",
                   help="physical width of the display's picture in cm (the W pixels): print lengths in cm")
    p.add_argument("--align", choices=("centre", "camera"), default="centre",
                   help="where the square pattern sits: centred (black bars both sides) or flush with the "
                        "camera-side (right) edge (default centre)")
    p.add_argument("--out", type=output_stem, default="capture_pattern", metavar="NAME",
                   help="output name: writes NAME.png and NAME.html (default capture_pattern)")
    return p


def _length(plan, value: float) -> str:
    cm = plan.cm(value)
    return f"{value:.3f} L" + (f" = {cm:.1f} cm" if cm is not None else "")


def instructions(plan, model_path: str, png: str, html: str) -> list[str]:
    """The printed capture instructions (README-ready text)."""
    box = plan.layout
    (h0, h1), (v0, v1) = plan.fov_deg
    size = f"{box.side} px" + (f" = {plan.cm_per_l:.1f} cm" if plan.cm_per_l is not None else "")
    lines = [
        f"model: {model_path}",
        f"wrote {png} ({box.width}x{box.height}, sRGB 8-bit) and {html}: open the page on the display and tap",
        f"  for full screen. It shows the picture pixel for pixel ({box.width}x{box.height} device pixels, never "
        "scaled) and",
        "  says on screen when it cannot: another screen size, the display turned, or not full screen.",
        "",
        "The picture is the pattern MIRRORED LEFT-RIGHT: the pattern is defined as seen from above through",
        "the screen, the display is seen from below. Do not flip or rotate it on the display.",
        "",
        f"Lengths below are in L = side of the lit square on the display = {size}.",
        f"  display: face down, parallel to the table, its picture h = {_length(plan, plan.h)} above the sample.",
        "  camera:  lens in the plane of the picture, looking straight down, beside the display's RIGHT edge",
        "           (right as the picture is oriented), level with the middle of the lit square, lens centre",
        f"           delta = {_length(plan, plan.delta)} from the lit square's right edge.",
        f"  sample:  a square of side s = {_length(plan, plan.s)}, flat, edges parallel to the display's, centred",
        "           below the point halfway between the lens and the lit square's centre",
        f"           ({_length(plan, plan.sample_offset)} in from the lit square's right edge).",
        f"  field of view: the camera must see from {h0:.1f} to {h1:.1f} degrees off its axis towards the display",
        f"           and {v1:.1f} degrees either side along the display's edge.",
        "  display settings: fixed full brightness, auto-brightness, night shift and True Tone off; room dark.",
    ]
    if box.camera_side_bar > 0:
        bar = _length(plan, plan.camera_bar)
        lines += ["",
                  f"warning: a black bar {bar} wide lies between the lit square and the display's right edge;",
                  f"  the lens must be delta = {_length(plan, plan.delta)} from the lit square, so use a portrait",
                  f"  resolution (--screen-px {box.height}x{box.width}) or --align camera."]
    lines += ["  delta is measured to the lit square: the display's bezel must be narrower than it."]
    return lines


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)

    def body() -> int:
        from reconstruct import load_model
        from reconstruct.imageio import atomic_write, write_png
        from reconstruct.model import default_model_path
        from reconstruct.outputs import OutputFolder
        from reconstruct.pattern_display import capture_plan, display_image, html_page

        png_path, html_path = Path(args.out + ".png"), Path(args.out + ".html")
        width, height = args.screen_px
        model = load_model(args.model)
        plan = capture_plan(model.setup, width, height, args.screen_cm, args.align)
        image = display_image(model.pattern, width, height, args.align)
        with OutputFolder(png_path.parent if str(png_path.parent) else ".") as folder:
            staged_png = folder.path(png_path.name)
            write_png(staged_png, image.astype("float32") / 255.0, bits=8)
            with open(staged_png, "rb") as fh:
                data = fh.read()
            with atomic_write(folder.path(html_path.name)) as tmp, open(tmp, "w", encoding="utf-8") as fh:
                fh.write(html_page(data))
        model_name = args.model or f"{default_model_path()} (shipped)"
        print("\n".join(instructions(plan, os.fspath(model_name), str(png_path), str(html_path))))
        return 0

    return run("svbrdf-pattern", body)


if __name__ == "__main__":
    sys.exit(main())
