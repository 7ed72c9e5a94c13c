"""svbrdf-run end to end on simulated photos, against the same model on rectified inputs; and the
time of one run on a 12-megapixel photo.

For each held-out procedural material (256 x 256 maps): the *rectified* input is the exact render
of the maps (area-reduced to the model's resolution) under the model's pattern; the *photo* is a
whole capture scene (``reconstruct.scene.simulate_photo``: wood table, marker frame, the camera at
the setup's place looking down, 1600 x 1200, 70 degree FOV, sensor noise) kept as a linear EXR,
and the same photo as an 8-bit sRGB JPEG at quality 90. Both photos go through
``reconstruct.pipeline.run_photo`` in FOV mode (EXIF / --fov), exactly what ``svbrdf-run`` does.
Figures: the average map RMSE (encoded maps, pooled over the materials) of each, and the ratios
photo / rectified and JPEG / photo (issue target: each at most 1.25).

The timing: the bundled example photo enlarged to 4000 x 3000 and written as a JPEG, then the
``svbrdf-run`` command run on it in a fresh process (FOV mode, then --markers); the split
decode / detection / inference / writing is the command's own.

    python benchmarks/bench_run.py [--count 8] [--cache /tmp/bench_cache]
"""

from __future__ import annotations

import argparse
import hashlib
import math
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from benchmarks_md import write_section

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from reconstruct import load_model, procedural  # noqa: E402
from reconstruct.camera import PinholeCamera  # noqa: E402
from reconstruct.evaluation import predict_batched, render_images, resample_maps  # noqa: E402
from reconstruct.imageio import write_exr  # noqa: E402
from reconstruct.markers import FrameLayout  # noqa: E402
from reconstruct.metrics import map_rmse  # noqa: E402
from reconstruct.photo import read_photo  # noqa: E402
from reconstruct.pipeline import RunOptions, run_photo  # noqa: E402
from reconstruct.scene import simulate_photo, write_photo  # noqa: E402

PHOTO_SIZE = (1600, 1200)
FOV_DEG = 70.0
JPEG_QUALITY = 90
MAP_SIZE = 256
BIG_PHOTO = (4000, 3000)
PHOTO_SUPERSAMPLE = 2  # exact renderer's sub-samples per screen texel for the photos' samples
TARGET_RATIO = 1.25


def _photo(maps: torch.Tensor, model, seed: int, cache: Path) -> np.ndarray:
    key = hashlib.sha1(model.pattern.numpy().tobytes()
                       + repr((seed, PHOTO_SIZE, FOV_DEG, MAP_SIZE, PHOTO_SUPERSAMPLE)).encode())
    path = cache / f"photo_{key.hexdigest()[:16]}.npy"
    if path.exists():
        return np.load(path)
    camera = PinholeCamera.looking_down(model.setup, *PHOTO_SIZE, math.radians(FOV_DEG))
    linear = simulate_photo(maps, model.pattern, model.setup, camera, frame=FrameLayout(), table_seed=seed,
                            seed=seed, sample_supersample=PHOTO_SUPERSAMPLE)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.save(path, linear)
    return linear


def _run(path: Path, model, out: Path) -> torch.Tensor:
    result = run_photo(path, out, model, RunOptions(mode="fov", fov_deg=FOV_DEG))
    return result.svbrdf


def _row(name: str, m: dict) -> str:
    return (f"| {name} | {m['normal']:.4f} | {m['diffuse']:.4f} | {m['roughness']:.4f} | {m['specular']:.4f} | "
            f"{m['average']:.4f} |")


def accuracy(model, count: int, cache: Path) -> tuple[list[str], dict]:
    size = int(model.info.get("size", 128))
    seeds = procedural.test_seeds(count)
    full = torch.stack([procedural.generate(s, MAP_SIZE) for s in seeds])
    truth = torch.stack([resample_maps(m, size) for m in full])
    rectified_pred = predict_batched(model, render_images(truth, model.pattern, model.setup, "exact"))
    photo_pred, jpeg_pred = [], []
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for k, seed in enumerate(seeds):
            linear = _photo(full[k], model, seed, cache)
            exr = tmp / f"{seed}.exr"
            write_exr(exr, {"R": linear[..., 0], "G": linear[..., 1], "B": linear[..., 2]})
            jpeg = tmp / f"{seed}.jpg"
            write_photo(jpeg, linear, math.radians(FOV_DEG), quality=JPEG_QUALITY)
            photo_pred.append(_run(exr, model, tmp / f"out_exr_{seed}"))
            jpeg_pred.append(_run(jpeg, model, tmp / f"out_jpg_{seed}"))
            print(f"material {k + 1}/{count} done ({time.perf_counter() - start:.0f} s)", file=sys.stderr)
    figures = {"rectified": map_rmse(rectified_pred, truth), "photo": map_rmse(torch.cat(photo_pred), truth),
               "jpeg": map_rmse(torch.cat(jpeg_pred), truth)}
    photo_ratio = figures["photo"]["average"] / figures["rectified"]["average"]
    jpeg_ratio = figures["jpeg"]["average"] / figures["photo"]["average"]
    lines = [f"{count} held-out procedural materials (seeds {seeds[0]}..{seeds[-1]}), {MAP_SIZE}^2 maps, "
             f"photos {PHOTO_SIZE[0]} x {PHOTO_SIZE[1]} at {FOV_DEG:g} deg with the marker frame and sensor noise "
             f"(sample {PHOTO_SUPERSAMPLE}x{PHOTO_SUPERSAMPLE} sub-samples per screen texel); "
             f"model {model.info}.", "",
             "| input | normal | diffuse | roughness | specular | average |", "|---|---|---|---|---|---|",
             _row("rectified (exact render at the model's size)", figures["rectified"]),
             _row("full photo, linear EXR, sample found by FOV", figures["photo"]),
             _row(f"full photo, 8-bit sRGB JPEG q{JPEG_QUALITY}", figures["jpeg"]), "",
             f"Ratios (target <= {TARGET_RATIO}): photo / rectified **{photo_ratio:.3f}** "
             f"({'PASS' if photo_ratio <= TARGET_RATIO else 'FAIL'}), JPEG / photo **{jpeg_ratio:.3f}** "
             f"({'PASS' if jpeg_ratio <= TARGET_RATIO else 'FAIL'}), JPEG / rectified "
             f"{figures['jpeg']['average'] / figures['rectified']['average']:.3f}."]
    return lines, figures


_SPLIT = re.compile(r"\((decode .*?); total ([0-9.]+) s\)")


def timing() -> list[str]:
    example = ROOT / "reconstruct" / "data" / "example_photo.jpg"
    picture = read_photo(example)
    import cv2

    big = cv2.resize(picture.linear, BIG_PHOTO, interpolation=cv2.INTER_CUBIC)
    lines = [f"`svbrdf-run` on the bundled example enlarged to {BIG_PHOTO[0]} x {BIG_PHOTO[1]} "
             f"({BIG_PHOTO[0] * BIG_PHOTO[1] / 1e6:.0f} MP, JPEG q92), a fresh process each:", "",
             "| mode | wall clock (s) | split reported by the command |", "|---|---|---|"]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "big.jpg"
        write_photo(path, big, picture.fov_x, quality=92)
        for name, extra in (("FOV (EXIF)", []), ("--markers", ["--markers"])):
            start = time.perf_counter()
            done = subprocess.run([sys.executable, "-m", "cli.svbrdf_run", str(path), "--out", f"{tmp}/o{len(extra)}",
                                   *extra], capture_output=True, text=True, cwd=ROOT)
            wall = time.perf_counter() - start
            if done.returncode:
                raise SystemExit(f"svbrdf-run failed: {done.stderr.strip()}")
            match = _SPLIT.search(done.stdout)
            split = match.group(1) if match else done.stdout.strip()
            lines.append(f"| {name} | {wall:.1f} | {split} |")
    lines += ["", "Wall clock includes starting Python, importing torch and building the OpenCL programs."]
    return lines


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--model", default=None)
    p.add_argument("--count", type=int, default=8)
    p.add_argument("--cache", default="/tmp/bench_cache")
    p.add_argument("--skip-accuracy", action="store_true")
    args = p.parse_args()
    model = load_model(args.model)
    body = ["## svbrdf-run end to end", "",
            f"Command: `python benchmarks/bench_run.py --count {args.count}` ({time.strftime('%Y-%m-%d')}).", ""]
    if not args.skip_accuracy:
        lines, _ = accuracy(model, args.count, Path(args.cache))
        body += lines + [""]
    body += timing()
    text = "\n".join(body)
    print(text)
    write_section(ROOT / "BENCHMARKS.md", "run", text)


if __name__ == "__main__":
    main()
