"""``svbrdf-run``'s job as one function: photo in, material maps out, with the time of each stage.

Stages: *decode* (read and linearise the photo), *detection* (find the sample: FOV geometry,
marker frame or a hand crop; check the capture geometry against the model's), *inference*
(rectify, expose, white-balance, run the network, tiled above its resolution), *refinement*
(with ``RunOptions.refine`` steps: ``reconstruct.refine`` fits the maps to the rectified crop
through the renderer's backward at the output size: the whole sample at once, or tile by tile on
the inference's tiles, blended alike, for a sample too large to refine at once; pixels clipped in
an 8/16-bit photo are masked) and *writing* (the maps and the pictures of
``reconstruct.exports``). Nothing is written before the last stage,
and a failure there removes what was written, so a failed run leaves the output folder as it was.
"""

from __future__ import annotations

import contextlib
import math
import os
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import numpy as np
import torch

from ltcrender.geometry import CaptureSetup
from svbrdf_base.errors import InputError

from . import photo as photo_mod
from .camera import PinholeCamera
from .model import ReconstructionModel

# The camera found from the marker frame may stand this far (fraction of the screen's distance h)
# from where the model's geometry puts it before the geometry is refused.
CAMERA_POSITION_TOLERANCE = 0.1
# Every how many-th paper point lights the white-balance reference (a few hundred points suffice).
WHITE_POINT_STRIDE = 8


@dataclass
class RunOptions:
    """What ``svbrdf-run`` was asked to do (see ``cli/svbrdf_run.py`` for each option's meaning)."""

    mode: str = "fov"  # "fov" | "markers" | "crop"
    screen: float | None = None
    distance: float | None = None
    gap: float | None = None
    fov_deg: float | None = None
    crop: tuple[float, float, float, float] | None = None
    exposure: float | str = 1.0
    white_balance: tuple[float, float, float, float] | str | None = None
    size: int | None = None
    force: bool = False
    refine: int = 0  # refinement steps (0: none)
    refine_time: float | None = None  # its time limit in seconds (None: reconstruct.refine's default)
    refine_tiles: bool | None = None  # refine on the inference's tiles (None: above refine.WHOLE_MAX_PIXELS only)


@dataclass
class RunResult:
    svbrdf: torch.Tensor  # [1, 10, N, N]
    crop: torch.Tensor  # [1, 3, N, N] the rectified, exposed input
    quad: np.ndarray  # (4, 2) the sample's corners in the photo
    timings: dict[str, float] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    files: list[str] = field(default_factory=list)


def capture_setup(model: ReconstructionModel, options: RunOptions) -> CaptureSetup:
    """The capture's geometry: the model's, with any of screen / distance / gap the user gave."""
    base = model.setup
    l = options.screen if options.screen is not None else base.l
    scale = l / base.l  # lengths the user did not give follow the screen's size
    h = options.distance if options.distance is not None else base.h * scale
    delta = options.gap if options.gap is not None else base.delta * scale
    try:
        return CaptureSetup(l=l, h=h, delta=delta, s=base.s * scale,
                            light_shift=tuple(v * scale for v in base.light_shift),
                            light_tilt=base.light_tilt, intensity=base.intensity)
    except ValueError as exc:
        raise InputError(f"capture geometry: {exc}") from None


def camera_from_homography(homography: np.ndarray, width: int, height: int, fov_x: float) -> np.ndarray:
    """The pinhole's position in normalised sample units ((3,), z up) from the plane homography of
    normalised sample coordinates and the camera's intrinsics (``K^-1 H ~ [r1 r2 t]``)."""
    k = PinholeCamera((0.0, 0.0, 0.0), np.eye(3), width, height, fov_x).intrinsics()  # pose unused
    m = np.linalg.solve(k, np.asarray(homography, np.float64))
    m = m / math.sqrt(np.linalg.norm(m[:, 0]) * np.linalg.norm(m[:, 1]))
    if m[2, 2] < 0:  # the sample's centre must lie in front of the camera
        m = -m
    r1, r2, t = m[:, 0], m[:, 1], m[:, 2]
    r1 = r1 / np.linalg.norm(r1)
    r2 = r2 - r1 * (r1 @ r2)
    r2 = r2 / np.linalg.norm(r2)
    r_t = np.stack([r1, r2, np.cross(r1, r2)], 1)  # world-to-camera rotation, R^T
    return -r_t.T @ t


def _find_sample(options: RunOptions, picture: photo_mod.Photo, setup: CaptureSetup, size: int,
                 notes: list[str]) -> tuple[np.ndarray, str]:
    """The sample's homography, and how it was found (for messages), checked against the photo
    the same way whichever way it was found: inside it, and enough pixels for ``size`` maps."""
    fov = math.radians(options.fov_deg) if options.fov_deg is not None else picture.fov_x
    if options.mode == "crop":
        if options.crop is None:
            raise InputError("--crop needs X0,Y0,X1,Y1")
        x0, y0, x1, y1 = options.crop
        if not (x1 > x0 and y1 > y0):
            raise InputError(f"--crop {x0:g},{y0:g},{x1:g},{y1:g}: X1 and Y1 must exceed X0 and Y0")
        homography = photo_mod.homography_from_crop(options.crop)
        what = "--crop"
        notes.append("sample from the hand crop (camera assumed straight above it)")
    elif options.mode == "markers":
        from .markers import detect_frame

        homography = detect_frame(picture.linear)
        what = "the marker frame"
        if fov is None:
            notes.append("no field of view known (no --fov, no EXIF focal length): camera position not checked")
        else:
            found = camera_from_homography(homography, picture.width, picture.height, fov)
            expected = setup.camera_position() / setup.s
            error = float(np.linalg.norm(found - expected)) / (setup.h / setup.s)
            notes.append(f"camera found at {np.round(found * setup.s, 3).tolist()} "
                         f"(expected {np.round(expected * setup.s, 3).tolist()}, off by {100 * error:.1f} % of h)")
            if error > CAMERA_POSITION_TOLERANCE and not options.force:
                raise InputError(
                    f"{picture.path}: the camera stands {100 * error:.0f} % of the screen's distance from where "
                    f"the model's geometry puts it (found {np.round(found * setup.s, 3).tolist()}, expected "
                    f"{np.round(expected * setup.s, 3).tolist()}); the model was not trained for this capture "
                    "(--force to run anyway)")
    elif options.mode == "fov":
        if fov is None:
            raise InputError(f"{picture.path}: no field of view: pass --fov DEG (the photo has no EXIF focal "
                             "length), or use --markers or --crop")
        homography = photo_mod.homography_from_fov(picture.width, picture.height, setup, fov)
        what = f"the capture geometry and a {math.degrees(fov):.1f} degree field of view"
        source = "--fov" if options.fov_deg is not None else picture.fov_source
        notes.append(f"sample from the capture geometry, FOV {math.degrees(fov):.2f} deg ({source})")
    else:
        raise ValueError(f"unknown mode {options.mode!r}")
    quad = photo_mod.sample_quad(homography)
    photo_mod.check_inside(quad, picture.width, picture.height, what)
    photo_mod.check_resolution(quad, size, what)
    return homography, what


def paper_points(layout=None, spacing: float = 0.01, margin: float = 0.02) -> np.ndarray:
    """(N, 2) normalised sample coordinates on the frame's white paper, at least ``margin`` from the
    opening, the markers and the paper's edge."""
    from .markers import FrameLayout

    layout = layout or FrameLayout()
    half = layout.outer_half - margin
    axis = np.arange(-half, half + 1e-12, spacing)
    x, y = np.meshgrid(axis, axis)
    keep = np.maximum(np.abs(x), np.abs(y)) > 0.5 + margin  # outside the opening
    for cx, cy in layout.marker_centres:
        reach = layout.marker_size / 2 + margin
        keep &= (np.abs(x - cx) > reach) | (np.abs(y - cy) > reach)
    return np.stack([x[keep], y[keep]], 1)


def paper_mean(linear: np.ndarray, homography: np.ndarray, layout=None) -> np.ndarray:
    """Mean linear RGB of the frame's white paper in the photo (the white-balance reference)."""
    points = paper_points(layout)
    uvw = np.concatenate([points, np.ones((len(points), 1))], 1) @ np.asarray(homography).T
    uv = uvw[:, :2] / uvw[:, 2:]
    height, width = linear.shape[:2]
    cols, rows = np.floor(uv[:, 0]).astype(int), np.floor(uv[:, 1]).astype(int)
    inside = (cols >= 0) & (cols < width) & (rows >= 0) & (rows < height)
    if inside.sum() < 50:
        raise InputError("the frame's white paper is not in the photo: cannot white-balance on it")
    mean = linear[rows[inside], cols[inside]].astype(np.float64).mean(0)
    if mean.min() <= 0:
        raise InputError("the frame's white paper is black in some channel: cannot white-balance on it")
    return mean


def _white_balance(options: RunOptions, picture: photo_mod.Photo, homography: np.ndarray,
                   model: ReconstructionModel, setup: CaptureSetup) -> np.ndarray | None:
    wb = options.white_balance
    if wb is None:
        return None
    if wb == "frame":
        reference = paper_mean(picture.linear, homography)
        points = paper_points()[::WHITE_POINT_STRIDE]
    else:
        reference = photo_mod.region_mean(picture.linear, wb, "--white-balance region")
        points = photo_mod.box_points(homography, wb)
    expected = photo_mod.lit_neutral_colour(points, model.pattern, setup)
    return photo_mod.white_balance_gains(reference, expected)


@contextlib.contextmanager
def _naming(path: str) -> Iterator[None]:
    """Prefix the photo's name to an InputError that does not name it yet."""
    try:
        yield
    except InputError as exc:
        text = str(exc)
        raise InputError(text if text.startswith(path) else f"{path}: {text}") from None


def _refine(svbrdf: torch.Tensor, crop: torch.Tensor, picture: photo_mod.Photo, homography: np.ndarray, size: int,
            model: ReconstructionModel, setup: CaptureSetup, options: RunOptions, notes: list[str],
            log: Callable[[str], None]) -> torch.Tensor:
    """The refinement stage: the maps fitted to ``crop`` (module docstring), the whole sample at
    once, or on the tiles the network ran on (``options.refine_tiles``; by default where the whole
    sample has more than ``refine.WHOLE_MAX_PIXELS`` pixels); a note of the re-render error before
    and after."""
    from .inference import training_size
    from .refine import TIME_LIMIT_S, WHOLE_MAX_PIXELS, RefineOptions, clip_mask, refine_tiled

    mask = None
    if float(picture.linear.max()) <= 1.0:  # an integer format (or a float photo in its range): it clips at 1
        mask = clip_mask(photo_mod.rectify(picture.linear, homography, size)[None])
    every = max(1, options.refine // 10)

    def progress(done: int, total: int, error: float, tile: int, tiles: int) -> None:
        if done % every == 0 or done == total:
            where = f"tile {tile}/{tiles}, " if tiles > 1 else ""
            log(f"refinement: {where}step {done}/{total}, re-render error {error:.4f}")

    limit = TIME_LIMIT_S if options.refine_time is None else options.refine_time
    tiles = options.refine_tiles if options.refine_tiles is not None else size * size > WHOLE_MAX_PIXELS
    result = refine_tiled(svbrdf, crop, model.pattern, setup, training_size(model) if tiles else size,
                          RefineOptions(steps=options.refine, time_limit=limit), mask=mask, progress=progress)
    stop = f", stopped by the {limit:g} s time limit" if result.stopped == "time" else ""
    masked = f", {int((~mask).sum())} clipped pixels masked" if mask is not None and not mask.all() else ""
    tiles = f" on {result.tiles} tiles" if result.tiles > 1 else ""
    notes.append(f"refinement: re-render error {float(result.error_before[0]):.4f} -> "
                 f"{float(result.error_after[0]):.4f} ({result.steps} steps{tiles}, {result.seconds:.1f} s{stop}; "
                 "colour gains " + ", ".join(f"{g:.3f}" for g in result.gains[0].tolist()) + masked + ")")
    return result.svbrdf


def run_photo(path: str | os.PathLike, out_dir: str | os.PathLike, model: ReconstructionModel,
              options: RunOptions, log: Callable[[str], None] = lambda _: None) -> RunResult:
    """Photo at ``path`` -> maps and pictures in ``out_dir`` (module docstring).

    ``log`` receives progress lines during long stages (tiled inference); errors raise
    InputError before anything is logged or written.
    """
    from .exports import write_outputs
    from .inference import predict_maps

    timings: dict[str, float] = {}
    notes: list[str] = []
    setup = capture_setup(model, options)  # before any work: a wrong geometry needs no photo
    model.check_setup(setup, force=options.force)
    t0 = time.perf_counter()
    picture = photo_mod.read_photo(path)
    timings["decode"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    train_size = int(model.info.get("size", 128))
    size = options.size or train_size
    with _naming(picture.path):
        homography, what = _find_sample(options, picture, setup, size, notes)
        quad = photo_mod.sample_quad(homography)
        gains = _white_balance(options, picture, homography, model, setup)
    timings["detection"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    crop = photo_mod.rectify(picture.linear, homography, size)[None]
    if gains is not None:
        crop = crop * torch.from_numpy(gains.astype(np.float32))[None, :, None, None]
        notes.append("white balance gains " + ", ".join(f"{g:.3f}" for g in gains))
    reference = None
    if options.exposure == "auto":
        reference = photo_mod.reference_mean_radiance(model.pattern, model.setup, train_size)
    with _naming(picture.path):
        scale = photo_mod.exposure_scale(crop, options.exposure, reference)
        crop = crop * scale
        photo_mod.check_lit(crop, what)
    if options.exposure == "auto":
        notes.append(f"auto exposure: input scaled by {scale:.4g}")
    tiles = (lambda done, total: log(f"inference: tile {done}/{total}")) if size > train_size else None
    svbrdf = predict_maps(model, crop, size=size, progress=tiles)
    timings["inference"] = time.perf_counter() - t0
    if options.refine:
        t0 = time.perf_counter()
        svbrdf = _refine(svbrdf, crop, picture, homography, size, model, setup, options, notes, log)
        timings["refinement"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    metadata = {"svbrdf_source_photo": os.path.basename(picture.path), "svbrdf_find_mode": options.mode,
                "svbrdf_notes": "; ".join(notes)}
    files = write_outputs(out_dir, svbrdf, crop, model, photo=picture.linear, crop_outline=quad,
                          metadata=metadata, notes=notes)
    timings["writing"] = time.perf_counter() - t0
    return RunResult(svbrdf, crop, quad, timings, notes, [os.fspath(f) for f in files or []])
