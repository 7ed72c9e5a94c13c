"""Evaluation of a trained model on ground-truth materials (``svbrdf-eval``) and the paper's
Fig. 5 capture-perturbation sweep.

For each material the input photograph is rendered under the model's pattern and setup (the
exact renderer by default, so the model meets a renderer it was not trained with), the model
predicts the maps, and the prediction is re-rendered under the same pattern. Figures:

- per-map RMSE of the encoded maps, :func:`metrics.map_rmse` (what ``svbrdf-train``'s validation
  reports), and their average;
- the re-render RMSE in linear radiance, and the same divided by the input's mean radiance;
- SSIM (:func:`metrics.ssim`) of the re-render against the input (both sRGB-encoded and
  clamped to [0, 1], as displayed) and of each predicted map against the ground truth (encoded
  maps, as stored on disk), data range 1.

The perturbation sweep renders the inputs under a perturbed capture while the model assumes the
nominal one. As in the paper's Fig. 5, each value on the horizontal axis is the standard
deviation of a normal distribution the perturbation is drawn from: screen tilt about its x and
y axes (degrees), screen shift in x and y (fraction of the screen size ``l``) and a relative
intensity bias (the radiance scaled by ``1 + bias``). Each material draws its standard-normal
numbers once (seeded by its index) and every value scales the same draws, so the curves show
the trend rather than fresh sampling noise at each point.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import torch

from ltcrender.geometry import CaptureSetup
from svbrdf_base.errors import InputError
from svbrdf_base.fileio import output_folder

from . import patterns, procedural, sheet
from .encoding import MAP_SLICES, NORMAL, SVBRDF_CHANNELS, encode_svbrdf, linear_to_srgb
from .imageio import atomic_write, write_png
from .material_io import EXR_FILE, PNG_FILES, load_material
from .metrics import map_rmse, ssim
from .model import ReconstructionModel

RENDERERS = ("exact", "ltc")
MAP_NAMES = tuple(MAP_SLICES)
RESULT_FIELDS = ("material", *MAP_NAMES, "average", "render_rmse", "render_rel", "ssim_render",
                 *(f"ssim_{n}" for n in MAP_NAMES))
PERTURB_FIELDS = ("kind", "value", "unit", *MAP_NAMES, "average", "materials", "renderer")
PERTURB_KINDS = ("tilt", "shift", "intensity")
PERTURB_UNITS = {"tilt": "degrees (sigma)", "shift": "fraction of l (sigma)",
                 "intensity": "relative bias (sigma)"}
# Defaults of the sweep: training-time augmentation (when enabled) uses sigmas of 0.02 rad
# (1.1 degrees), 0.02 l and 0.05; the sweep goes well past them, to where the paper's curves
# rise clearly.
DEFAULT_PERTURB_VALUES = {"tilt": (0.0, 2.5, 5.0, 7.5, 10.0),
                          "shift": (0.0, 0.025, 0.05, 0.075, 0.1),
                          "intensity": (0.0, 0.1, 0.2, 0.3, 0.4)}
INTENSITY_MIN = 0.05  # a drawn scale below this (a dark screen) is clamped to it
RANGE_TOLERANCE = 1e-4  # maps.exr values this far outside [0, 1] are clamped, further is an error
PREDICT_CHUNK = 8
GRID_TILE_MIN = 128  # grid tiles are drawn at least this large (nearest-neighbour enlarged)

Progress = Callable[[int, int], None]


# --------------------------------------------------------------------------- materials


@dataclass
class Material:
    """A ground-truth material: its name (for tables) and maps ``[10, size, size]``."""

    name: str
    maps: torch.Tensor
    source: str = ""


def resample_maps(maps: torch.Tensor, size: int) -> torch.Tensor:
    """``maps [10, H, W]`` -> ``[10, size, size]``: centre-cropped to a square (the sample is
    square), area-filtered (linear interpolation when enlarging), normals renormalised."""
    if maps.dim() != 3 or maps.shape[0] != SVBRDF_CHANNELS:
        raise ValueError(f"maps: expected [10, H, W], got {list(maps.shape)}")
    h, w = maps.shape[1:]
    side = min(h, w)
    top, left = (h - side) // 2, (w - side) // 2
    maps = maps[:, top:top + side, left:left + side]
    if side == size:
        return maps.contiguous().float()
    interpolation = cv2.INTER_AREA if size < side else cv2.INTER_LINEAR
    # one map at a time: OpenCV's area filter takes at most 4 channels at non-integer factors
    parts = []
    for part in MAP_SLICES.values():
        hwc = np.ascontiguousarray(maps[part].permute(1, 2, 0).numpy(), dtype=np.float32)
        resized = cv2.resize(hwc, (size, size), interpolation=interpolation).reshape(size, size, -1)
        parts.append(torch.from_numpy(np.ascontiguousarray(resized)).permute(2, 0, 1))
    out = torch.cat(parts).contiguous()
    # averaging unit vectors shortens them; the rest are convex combinations and stay in range
    out[NORMAL] = out[NORMAL] / out[NORMAL].norm(dim=0, keepdim=True).clamp_min(1e-8)
    return out


def _checked(maps: torch.Tensor, where: str) -> torch.Tensor:
    """Maps the renderer accepts: unit normals, the rest in [0, 1]; InputError naming ``where``."""
    rest = maps[3:]
    if rest.min() < -RANGE_TOLERANCE or rest.max() > 1 + RANGE_TOLERANCE:
        raise InputError(f"{where}: albedos or roughness outside [0, 1] (from {float(rest.min()):.4g} "
                         f"to {float(rest.max()):.4g})")
    length = maps[NORMAL].norm(dim=0, keepdim=True)
    if float(length.min()) < 1e-3:
        raise InputError(f"{where}: normal map has zero-length normals")
    maps = maps.clone()
    maps[NORMAL] = maps[NORMAL] / length
    maps[3:] = maps[3:].clamp(0.0, 1.0)
    return maps


def _is_material_folder(path: Path) -> bool:
    return (path / EXR_FILE).is_file() or any((path / name).is_file() for name in PNG_FILES.values())


def find_materials(spec: str) -> list[tuple[str, str]]:
    """``(name, source)`` of every material ``spec`` names, in order.

    ``spec`` is ``procedural:N`` (the first N held-out procedural seeds), a material folder, a
    Deschaintre strip PNG, or a folder holding material sub-folders and/or strip PNGs (sorted by
    name). InputError for a missing path or a folder without materials.
    """
    if spec.startswith("procedural:"):
        text = spec.split(":", 1)[1]
        try:
            count = int(text)
        except ValueError:
            count = 0
        if count <= 0:
            raise InputError(f"{spec}: expected procedural:N with N a positive integer")
        return [(f"procedural-{seed}", f"procedural:{seed}") for seed in procedural.test_seeds(count)]
    path = Path(spec)
    if not path.exists():
        raise InputError(f"{path}: no such folder")
    if path.is_file():
        if path.suffix.lower() != ".png":
            raise InputError(f"{path}: not a material folder or a strip PNG")
        return [(path.stem, str(path))]
    if _is_material_folder(path):
        return [(path.name or str(path), str(path))]
    found = []
    for child in sorted(path.iterdir()):
        if child.name.startswith("."):
            continue
        if child.is_dir() and _is_material_folder(child):
            found.append((child.name, str(child)))
        elif child.is_file() and child.suffix.lower() == ".png":
            found.append((child.stem, str(child)))
    if not found:
        raise InputError(f"{path}: no materials found (expected sub-folders with {EXR_FILE} or "
                         f"{', '.join(PNG_FILES.values())}, or Deschaintre strip PNGs)")
    return found


def load_one(source: str, size: int) -> torch.Tensor:
    """The maps of one ``source`` of :func:`find_materials` at ``size`` x ``size``."""
    if source.startswith("procedural:"):
        return procedural.generate(int(source.split(":", 1)[1]), size)
    path = Path(source)
    if path.is_file():
        from .deschaintre import load_strip

        _, maps = load_strip(path)  # the strip's photo was not lit by our pattern: unused
    else:
        maps = load_material(path)
    return resample_maps(_checked(maps, str(path)), size)


def load_materials(spec: str, size: int, limit: int | None = None) -> list[Material]:
    """Every material of ``spec`` (at most ``limit``) at ``size`` x ``size``."""
    found = find_materials(spec)[:limit] if limit else find_materials(spec)
    return [Material(name, load_one(source, size), source) for name, source in found]


# --------------------------------------------------------------------------- rendering, inference


def render_images(maps: torch.Tensor, pattern: torch.Tensor, setup: CaptureSetup, renderer: str = "exact",
                  progress: Callable[[int], None] | None = None, kind: str = "learned") -> torch.Tensor:
    """``maps [B, 10, H, W]`` rendered one material at a time (progress per image) -> ``[B, 3, H, W]``;
    ``kind`` is the model's pattern kind (``"point"``: the point-light baseline, see
    :func:`patterns.render_under`)."""
    if renderer not in RENDERERS:
        raise ValueError(f"renderer: expected one of {RENDERERS}, got {renderer!r}")
    out = []
    for i in range(len(maps)):
        out.append(patterns.render_under(maps[i:i + 1].contiguous(), pattern.detach(), setup, kind, renderer))
        if progress:
            progress(i + 1)
    return torch.cat(out)


def predict_batched(model: ReconstructionModel, images: torch.Tensor, chunk: int = PREDICT_CHUNK) -> torch.Tensor:
    """``model.predict`` over ``images [B, 3, H, W]`` in chunks (bounded memory)."""
    return torch.cat([model.predict(images[i:i + chunk]) for i in range(0, len(images), chunk)])


# --------------------------------------------------------------------------- evaluation


@dataclass
class Evaluation:
    """Per-material rows (:data:`RESULT_FIELDS`), their mean and the tensors behind them."""

    rows: list[dict]
    mean: dict
    pooled: dict  # map RMSE over all materials at once, as svbrdf-train's validation computes it
    maps: torch.Tensor
    inputs: torch.Tensor
    predictions: torch.Tensor
    rerenders: torch.Tensor
    renderer: str = "exact"
    size: int = 128


def material_figures(name: str, gt: torch.Tensor, image: torch.Tensor, pred: torch.Tensor,
                     rerender: torch.Tensor) -> dict:
    """One row of :data:`RESULT_FIELDS` from one material's ``[1, C, H, W]`` tensors."""
    row: dict = {"material": name, **map_rmse(pred, gt)}
    rmse = float((rerender.double() - image.double()).pow(2).mean().sqrt())
    row["render_rmse"] = rmse
    row["render_rel"] = rmse / max(float(image.double().mean()), 1e-12)
    row["ssim_render"] = float(ssim(linear_to_srgb(rerender), linear_to_srgb(image))[0])
    enc_pred, enc_gt = encode_svbrdf(pred), encode_svbrdf(gt)
    for n, sl in MAP_SLICES.items():
        row[f"ssim_{n}"] = float(ssim(enc_pred[:, sl], enc_gt[:, sl])[0])
    return row


def mean_row(rows: Sequence[dict], label: str = "mean") -> dict:
    return {"material": label, **{k: sum(r[k] for r in rows) / len(rows) for k in RESULT_FIELDS[1:]}}


def evaluate(model: ReconstructionModel, materials: Sequence[Material], renderer: str = "exact",
             progress: Progress | None = None) -> Evaluation:
    """Render, predict, re-render and score every material (module docstring)."""
    if not materials:
        raise InputError("no materials to evaluate")
    maps = torch.stack([m.maps for m in materials])
    n = len(materials)

    def step(offset: int) -> Callable[[int], None] | None:
        return (lambda done: progress(offset + done, 2 * n)) if progress else None

    kind = model.pattern_kind
    inputs = render_images(maps, model.pattern, model.setup, renderer, step(0), kind)
    predictions = predict_batched(model, inputs)
    rerenders = render_images(predictions, model.pattern, model.setup, renderer, step(n), kind)
    rows = [material_figures(m.name, maps[i:i + 1], inputs[i:i + 1], predictions[i:i + 1], rerenders[i:i + 1])
            for i, m in enumerate(materials)]
    return Evaluation(rows, mean_row(rows), map_rmse(predictions, maps), maps, inputs, predictions, rerenders,
                      renderer, int(maps.shape[-1]))


# --------------------------------------------------------------------------- perturbation sweep


@dataclass
class PerturbSweep:
    """Average map RMSE (mean over materials) for each perturbation kind and value."""

    rows: list[dict] = field(default_factory=list)
    renderer: str = "exact"
    materials: int = 0


def perturbation_draws(count: int, seed: int = 0) -> np.ndarray:
    """Standard-normal draws ``[count, 5]`` (tilt x, tilt y, shift x, shift y, intensity), one row
    per material, fixed by ``seed`` and the material's index."""
    return np.stack([np.random.default_rng([seed, i]).standard_normal(5) for i in range(count)])


def perturbed_setup(setup: CaptureSetup, kind: str, value: float, draw: np.ndarray) -> CaptureSetup:
    """``setup`` perturbed by ``value`` (the sigma) times one material's ``draw`` (5 numbers)."""
    if kind == "tilt":
        tilt = np.radians(value) * draw[0:2]
        return dataclasses.replace(setup, light_tilt=(setup.light_tilt[0] + float(tilt[0]),
                                                      setup.light_tilt[1] + float(tilt[1])))
    if kind == "shift":
        shift = value * setup.l * draw[2:4]
        return dataclasses.replace(setup, light_shift=(setup.light_shift[0] + float(shift[0]),
                                                       setup.light_shift[1] + float(shift[1])))
    if kind == "intensity":
        return dataclasses.replace(setup, intensity=setup.intensity * max(INTENSITY_MIN, 1.0 + value * float(draw[4])))
    raise ValueError(f"kind: expected one of {PERTURB_KINDS}, got {kind!r}")


def perturb_sweep(model: ReconstructionModel, materials: Sequence[Material], renderer: str = "exact",
                  values: dict[str, Sequence[float]] | None = None, seed: int = 0,
                  progress: Progress | None = None) -> PerturbSweep:
    """The paper's Fig. 5: inputs rendered under perturbed captures, the model told the nominal one.

    A value of 0 is the unperturbed capture; it is rendered once and shared by every kind.
    """
    if not materials:
        raise InputError("no materials to evaluate")
    values = {k: tuple(float(v) for v in vs) for k, vs in (values or DEFAULT_PERTURB_VALUES).items()}
    for kind, vs in values.items():
        if kind not in PERTURB_KINDS:
            raise ValueError(f"kind: expected one of {PERTURB_KINDS}, got {kind!r}")
        if any(not math.isfinite(v) or v < 0 for v in vs):
            raise InputError(f"--{kind}: perturbation values are sigmas, expected numbers >= 0, got {list(vs)}")
    maps = torch.stack([m.maps for m in materials])
    draws = perturbation_draws(len(materials), seed)
    jobs = [("zero", 0.0)] if any(0.0 in vs for vs in values.values()) else []
    jobs += [(k, v) for k, vs in values.items() for v in vs if v != 0.0]
    total, done = len(jobs) * len(materials), 0
    errors: dict[tuple[str, float], dict] = {}
    for kind, value in jobs:
        per_material = []
        for i in range(len(materials)):
            setup = model.setup if kind == "zero" else perturbed_setup(model.setup, kind, value, draws[i])
            image = patterns.render_under(maps[i:i + 1], model.pattern.detach(), setup, model.pattern_kind, renderer)
            per_material.append(map_rmse(model.predict(image), maps[i:i + 1]))
            done += 1
            if progress:
                progress(done, total)
        errors[(kind, value)] = {k: sum(e[k] for e in per_material) / len(per_material)
                                 for k in (*MAP_NAMES, "average")}
    sweep = PerturbSweep(renderer=renderer, materials=len(materials))
    for kind, vs in values.items():
        for v in vs:
            figures = errors[("zero", 0.0) if v == 0.0 else (kind, v)]
            sweep.rows.append({"kind": kind, "value": v, "unit": PERTURB_UNITS[kind], **figures,
                               "materials": len(materials), "renderer": renderer})
    return sweep


# --------------------------------------------------------------------------- outputs


def _fmt(value) -> str:
    return f"{value:.6f}" if isinstance(value, float) else str(value)


def _write_text(path: Path, text: str) -> None:
    with atomic_write(path) as tmp, open(tmp, "w", newline="") as f:
        f.write(text)


def _csv_text(fields: Sequence[str], rows: Sequence[dict]) -> str:
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(fields)
    for r in rows:
        writer.writerow([_fmt(r[k]) for k in fields])
    return buf.getvalue()


def results_markdown(ev: Evaluation, title: str = "") -> str:
    head = ("| material | normal | diffuse | roughness | specular | average | re-render RMSE | re-render rel. | "
            "SSIM re-render | SSIM normal | SSIM diffuse | SSIM roughness | SSIM specular |")
    lines = [f"# svbrdf-eval{': ' + title if title else ''}", "",
             f"{len(ev.rows)} materials at {ev.size} x {ev.size}, inputs and re-renders by the {ev.renderer} "
             "renderer under the model's pattern and setup. Map RMSE on encoded maps (normal n*0.5+0.5, albedos "
             "sRGB, roughness linear); re-render RMSE in linear radiance, and relative to the input's mean; SSIM "
             "(11 x 11 Gaussian, sigma 1.5, K1 0.01, K2 0.03, data range 1) of the sRGB re-render against the "
             "input and of each encoded map.", "", head, "|" + "---|" * 13]
    for r in [*ev.rows, ev.mean]:
        name = f"**{r['material']}**" if r is ev.mean else r["material"]
        lines.append("| " + " | ".join([name] + [f"{r[k]:.4f}" for k in RESULT_FIELDS[1:]]) + " |")
    p = ev.pooled
    lines += ["", "Map RMSE pooled over all materials (as svbrdf-train's validation computes it): "
              + ", ".join(f"{k} {p[k]:.4f}" for k in (*MAP_NAMES, "average")) + "."]
    return "\n".join(lines) + "\n"


GRID_COLUMNS = ("input", "re-render", "GT normal", "GT diffuse", "GT rough.", "GT spec.",
                "pred normal", "pred diffuse", "pred rough.", "pred spec.")


def grid_style(side: int) -> sheet.Style:
    """The grid's look for tiles of ``side`` pixels: white, black captions scaled with the tiles."""
    return sheet.Style(background=1.0, gap=2, caption_height=int(round(18 * side / GRID_TILE_MIN)),
                       caption_background=1.0, ink=0.0, font_scale=0.4 * side / GRID_TILE_MIN, text_left=3,
                       text_bottom=5)


def _tile(chw: torch.Tensor, side: int, style: sheet.Style) -> np.ndarray:
    """An encoded image ``[1 or 3, H, W]`` in [0, 1] as a ``[side, side, 3]`` tile (nearest-neighbour
    enlarged: texels stay visible)."""
    return sheet.fit(chw.expand(3, -1, -1).permute(1, 2, 0).clamp(0, 1).numpy(), side, style)[0]


def grid_image(ev: Evaluation, max_rows: int = 16) -> np.ndarray:
    """Per material a row: input | re-render (sRGB) | GT maps | predicted maps (encoded as on
    disk); a header of column names and a name strip above each row. ``[H, W, 3]`` uint8."""
    side = max(ev.size, GRID_TILE_MIN)
    style = grid_style(side)
    header = sheet.row([sheet.caption(name, side, style) for name in GRID_COLUMNS], style)
    parts = [header]
    enc_gt, enc_pred = encode_svbrdf(ev.maps), encode_svbrdf(ev.predictions)
    for i, row in enumerate(ev.rows[:max_rows]):
        parts.append(sheet.caption(f"{row['material']}: map RMSE {row['average']:.3f}, re-render "
                                   f"rel. {row['render_rel']:.3f}, SSIM {row['ssim_render']:.3f}", header.shape[1],
                                   style))
        tiles = [linear_to_srgb(ev.inputs[i]), linear_to_srgb(ev.rerenders[i])]
        tiles += [enc_gt[i, sl] for sl in MAP_SLICES.values()] + [enc_pred[i, sl] for sl in MAP_SLICES.values()]
        parts.append(sheet.row([_tile(t, side, style) for t in tiles], style))
    return np.rint(sheet.column(parts, style, gap=0) * 255).astype(np.uint8)


def write_evaluation(ev: Evaluation, out: str | os.PathLike, title: str = "", max_rows: int = 16) -> list[Path]:
    """``results.md``, ``results.csv`` and ``grid.png`` in ``out`` (created), each atomically."""
    out = output_folder(out)
    paths = [out / "results.md", out / "results.csv", out / "grid.png"]
    _write_text(paths[0], results_markdown(ev, title))
    _write_text(paths[1], _csv_text(RESULT_FIELDS, [*ev.rows, ev.mean]))
    write_png(paths[2], grid_image(ev, max_rows).astype(np.float32) / 255.0, bits=8)
    return paths


def perturb_figure(sweep: PerturbSweep, path: str | os.PathLike) -> None:
    """Three panels (tilt, shift, intensity): average map RMSE per map against the sigma."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    kinds = [k for k in PERTURB_KINDS if any(r["kind"] == k for r in sweep.rows)]
    xlabels = {"tilt": "screen tilt sigma (degrees)", "shift": "screen shift sigma (fraction of l)",
               "intensity": "intensity bias sigma (fraction of nominal)"}
    fig, axes = plt.subplots(1, len(kinds), figsize=(4.2 * len(kinds), 3.6), squeeze=False)
    for ax, kind in zip(axes[0], kinds, strict=True):
        rows = [r for r in sweep.rows if r["kind"] == kind]
        x = [r["value"] for r in rows]
        for name in (*MAP_NAMES, "average"):
            style = {"color": "black", "linewidth": 2.2} if name == "average" else {"linewidth": 1.2}
            ax.plot(x, [r[name] for r in rows], marker="o", markersize=3, label=name, **style)
        ax.set_xlabel(xlabels[kind])
        ax.set_ylabel("map RMSE (encoded)")
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=8)
    fig.suptitle(f"Capture perturbations: {sweep.materials} materials, {sweep.renderer} renderer "
                 "(model assumes the nominal setup)", fontsize=10)
    fig.tight_layout()
    with atomic_write(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)


def write_perturb(sweep: PerturbSweep, out: str | os.PathLike) -> list[Path]:
    """``perturb.csv`` and ``perturb.png`` in ``out`` (created), each atomically."""
    out = output_folder(out)
    paths = [out / "perturb.csv", out / "perturb.png"]
    _write_text(paths[0], _csv_text(PERTURB_FIELDS, sweep.rows))
    perturb_figure(sweep, paths[1])
    return paths


def read_csv(path: str | os.PathLike) -> list[dict]:
    """Rows of a ``results.csv`` / ``perturb.csv``, numbers as floats."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    for r in rows:
        for k, v in r.items():
            if k not in ("material", "kind", "unit", "renderer"):
                r[k] = float(v)
    return rows


__all__ = ["Material", "Evaluation", "PerturbSweep", "find_materials", "load_materials", "load_one",
           "resample_maps", "render_images", "predict_batched", "evaluate", "perturb_sweep", "perturbed_setup",
           "perturbation_draws", "write_evaluation", "write_perturb", "results_markdown", "grid_image",
           "read_csv", "output_folder", "DEFAULT_PERTURB_VALUES", "RENDERERS"]
