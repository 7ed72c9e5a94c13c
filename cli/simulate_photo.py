"""``svbrdf-simulate``: simulate a capture photo of a procedural material (the bundled example), with
reconstruct.scene."""

from __future__ import annotations

import argparse
import math
import shlex
import sys
import time

from cli.common import (
    Number,
    Parser,
    field_of_view,
    integer_in,
    non_negative_int,
    positive_float,
    positive_int,
    run,
    writable_file,
)

PROG = "svbrdf-simulate"
EXAMPLE = f"""example:
  {PROG} --seed 1000000 --out photo.jpg --truth truth/
  {PROG} --seed 1000000 --out photo.jpg --width 800 --height 600 --fov 70 --no-frame --yaw 5

The photo shows the table, the printed marker frame (--frame, the default) and the procedural
material SEED in the sample square, lit by the model's pattern on its screen and rendered with the
exact renderer from the model's capture geometry. Values are linear radiance x --exposure, then
sensor noise, sRGB, 8-bit JPEG with the field of view in EXIF. --truth writes the material's maps.
"""


def build_parser() -> Parser:
    p = Parser(prog=PROG, description="Simulate a photograph of a capture: table, marker frame and a "
               "procedural sample under the model's light pattern.", epilog=EXAMPLE)
    p.add_argument("--seed", type=non_negative_int, required=True,
                   help="procedural material seed (reconstruct.procedural; test_seeds() are held out)")
    p.add_argument("--out", type=writable_file, required=True, help="output photo, .jpg/.jpeg or linear .exr")
    p.add_argument("--width", type=positive_int, default=1600, help="photo width in pixels (default 1600)")
    p.add_argument("--height", type=positive_int, default=1200, help="photo height in pixels (default 1200)")
    p.add_argument("--fov", type=field_of_view, default=70.0,
                   help="horizontal field of view in degrees (default 70)")
    p.add_argument("--yaw", type=Number(float, "degrees from -180 to 180", lambda v: abs(v) <= 180), default=0.0,
                   help="camera turned about its optical axis, degrees (default 0)")
    p.add_argument("--tilt", type=Number(float, "degrees between -30 and 30", lambda v: abs(v) < 30), nargs=2,
                   default=(0.0, 0.0), metavar=("X", "Y"), help="camera tilted about its x and y axes, degrees")
    p.add_argument("--frame", action=argparse.BooleanOptionalAction, default=True,
                   help="lay the printed marker frame around the sample (default on)")
    p.add_argument("--model", help="model file whose pattern and setup light the scene (default: the shipped one)")
    p.add_argument("--size", type=positive_int, default=256, help="material map resolution (default 256)")
    p.add_argument("--table-seed", type=non_negative_int, default=0,
                   help="procedural wooden table (default 0)")
    p.add_argument("--exposure", type=positive_float, default=1.0,
                   help="photo = exposure x radiance (default 1: the screen's white would read 1.0)")
    p.add_argument("--noise", action=argparse.BooleanOptionalAction, default=True, help="sensor noise (default on)")
    p.add_argument("--noise-seed", type=int, default=0, help="seed of the sensor noise (default 0)")
    p.add_argument("--supersample", type=integer_in(1, 64),
                   help="exact renderer's sub-samples per screen texel axis for the sample (default: its "
                   "automatic choice, up to 5 for glossy maps and the slowest part; 2 is ~6 x faster)")
    p.add_argument("--quality", type=integer_in(1, 100), default=92,
                   help="JPEG quality (default 92)")
    p.add_argument("--truth", help="also write the material's maps to this folder (normal/diffuse/roughness/"
                   "specular PNGs and maps.exr)")
    return p


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = build_parser()
    args = parser.parse_args(argv)
    suffix = args.out.suffix.lower()
    if suffix not in (".jpg", ".jpeg", ".exr"):
        parser.error(f"--out: {args.out}: expected a .jpg, .jpeg or .exr file name")

    def body() -> int:
        import numpy as np

        from reconstruct import load_model, procedural
        from reconstruct.camera import PinholeCamera
        from reconstruct.imageio import write_exr
        from reconstruct.markers import FrameLayout
        from reconstruct.material_io import save_material
        from reconstruct.scene import SensorNoise, simulate_photo, write_photo

        start = time.perf_counter()
        model = load_model(args.model)
        svbrdf = procedural.generate(args.seed, args.size)
        fov = math.radians(args.fov)
        camera = PinholeCamera.looking_down(model.setup, args.width, args.height, fov, yaw=math.radians(args.yaw),
                                            tilt=(math.radians(args.tilt[0]), math.radians(args.tilt[1])))
        try:
            photo = simulate_photo(svbrdf, model.pattern, model.setup, camera,
                                   frame=FrameLayout() if args.frame else None, table_seed=args.table_seed,
                                   exposure=args.exposure, noise=SensorNoise() if args.noise else None,
                                   seed=args.noise_seed, sample_supersample=args.supersample,
                                   progress=lambda message: print(f"{message} ...", file=sys.stderr, flush=True))
        except ValueError as exc:  # a camera that sees the horizon, a canvas too large
            from svbrdf_base.errors import InputError

            raise InputError(str(exc)) from None
        held_out = "held-out test material" if procedural.is_test_seed(args.seed) else "training-range material"
        steps = model.info.get("steps", "?")
        description = (f"Simulated capture photo ({held_out} {args.seed}, reconstruct.procedural) made by: "
                       f"{PROG} {shlex.join(argv)} | model: {args.model or 'shipped'} (step {steps})")
        if suffix == ".exr":
            write_exr(args.out, {c: photo[..., k] for k, c in enumerate("RGB")}, {"ImageDescription": description,
                      "fov_x_degrees": f"{args.fov:.9g}"})
        else:
            write_photo(args.out, photo, fov, quality=args.quality, description=description)
        print(f"wrote {args.out}: {args.width} x {args.height}, mean {float(np.mean(photo)):.4f}, "
              f"{float(np.mean(photo >= 1.0)) * 100:.2f} % clipped, {time.perf_counter() - start:.1f} s")
        if args.truth:
            save_material(args.truth, svbrdf, metadata={"description": f"ground truth of {args.out}: "
                                                         f"reconstruct.procedural.generate({args.seed}, {args.size})"})
            print(f"wrote {args.truth}/ (ground-truth maps)")
        return 0

    return run(PROG, body)


if __name__ == "__main__":
    sys.exit(main())
