"""What ``svbrdf-run`` writes once the maps are predicted: maps, comparisons, a summary, MaterialX.

:func:`write_outputs` fills one folder:

``normal.png diffuse.png roughness.png specular.png maps.exr``
    the material (:func:`reconstruct.material_io.save_material`, CONVENTIONS section 2).
``rerender.png``
    *input crop | re-render*: the predicted maps rendered under the model's pattern with the
    model's setup (the online LTC renderer, or the exact one), next to the crop resampled to
    the maps' size. One exposure for both (the crop's 99th percentile of the brightest channel
    maps to 1), then sRGB, so brightness differences are the reconstruction's.
``relit.png``
    the material under three point lights (:func:`relight_lights`): grazing from the left
    (world ``-x``, 20 degrees above the sample's plane, shows the normals), from the top
    (world ``+y``, 45 degrees) and overhead (above the sample's centre, at the camera's
    height, a little beside the camera: its highlight falls inside the sample). Each light's
    intensity gives an irradiance of ``0.8 pi`` at the sample's centre, so at exposure 1 a
    flat white Lambertian surface there shows 0.8: the panels show albedo times falloff.
``summary.png``
    one labelled sheet: photo thumbnail (with the crop outline, first corner dotted), crop,
    re-render, notes; the four maps; the three relit views and the model's pattern as seen
    from above through the screen.
``material.mtlx``
    a MaterialX 1.39 document: ``standard_surface`` fed by the PNG maps (relative paths).

Every file is written into a staging folder inside the output folder and moved into place
only when all of them are complete (:class:`OutputFolder`): a run that fails part way leaves
the output folder as it was, with nothing of its own in it.

MaterialX mapping (our Cook-Torrance, CONVENTIONS section 3, onto ``standard_surface``)
    * diffuse: ``base = 1``, ``base_color = k_d`` (``diffuse.png``, ``srgb_texture``),
      ``diffuse_roughness = 0`` (Lambert), ``metalness = 0``.
    * roughness: ``specular_roughness = r`` (``roughness.png``, raw float). Both are
      perceptual with ``alpha = r^2`` and GGX with Smith masking, so this is exact.
    * normal: ``normal.png`` read as raw ``vector3`` through a ``normalmap`` node. Our
      normals are tangent space, world x = +u (column direction), world y = +v (up in the
      image, "+y up", OpenGL), which is MaterialX's convention: no channel flip.
    * specular: standard_surface's dielectric lobe has Fresnel ``F_d(ior)`` scaled by
      ``specular * specular_color``; ours is Schlick with RGB ``F0 = k_s``. With
      ``m = clamp(max(k_s.r, k_s.g, k_s.b), 1e-4, 0.99)``, ``specular = 1``,
      ``specular_IOR = (1 + sqrt(m)) / (1 - sqrt(m))`` (so ``F_d`` at normal incidence is
      ``m``) and ``specular_color = k_s / m``, the reflectance at normal incidence is
      ``k_s`` in every channel (exact), and ``specular_color`` stays in [0, 1] (taking the
      maximum rather than the luminance keeps the tint a valid colour: a luminance-normalised
      tint exceeds 1 in a saturated channel and adds energy at grazing angles). Computed per
      texel in a nodegraph (:func:`specular_ior_and_tint` is the same formula in Python).
    Approximations, all of the specular lobe away from normal incidence or of the layering:
      - towards grazing, ``F_d`` rises to 1 like Schlick but along the exact dielectric curve
        (close to Schlick for ``ior`` about 1.5, higher at mid angles for large ``ior``), and
        the grazing reflectance is ``specular_color`` (white only for a grey ``k_s``) where
        ours is white;
      - ``k_s`` below 1e-4 is raised to it (ours still reflects ``(1 - v.h)^5`` at grazing);
        above 0.99 it is capped (a conductor-like F0 as a very high-index dielectric);
      - standard_surface layers the specular over the diffuse and scales the diffuse by one
        minus the specular layer's directional albedo (energy conservation); ours adds the
        two lobes, so renderers show the diffuse a few percent darker (about ``k_s`` at
        normal view, more at grazing);
      - renderers may add multiple-scattering compensation to GGX, which ours lacks.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Mapping, Sequence
from xml.sax.saxutils import escape

import cv2
import numpy as np
import torch

from ltcrender.errors import InputError

from .encoding import encode_svbrdf, linear_to_srgb
from .imageio import atomic_write, write_png
from .inference import resample_area
from .material_io import EXR_FILE, PNG_FILES, save_material

__all__ = [
    "OUTPUT_FILES",
    "OutputFolder",
    "shared_exposure",
    "tone_map",
    "relight_lights",
    "specular_ior_and_tint",
    "materialx_document",
    "write_outputs",
]

RERENDER_FILE = "rerender.png"
RELIT_FILE = "relit.png"
SUMMARY_FILE = "summary.png"
MTLX_FILE = "material.mtlx"
OUTPUT_FILES = (*PNG_FILES.values(), EXR_FILE, RERENDER_FILE, RELIT_FILE, SUMMARY_FILE, MTLX_FILE)

F0_MIN, F0_MAX = 1e-4, 0.99  # the specular_IOR mapping's clamp (module doc)
RELIT_IRRADIANCE = 0.8 * np.pi  # at the sample's centre, for every relighting light
EXPOSURE_PERCENTILE = 99.0
PANEL = 256  # summary panel size in pixels
_LABEL_H = 22
_BACKGROUND = 0.12


# ----------------------------------------------------------------------------- the output folder
STAGE_PREFIX = ".staging-"


class OutputFolder:
    """Stage output files inside ``folder`` and move them into place together on success.

    ``with OutputFolder(out) as f: write_png(f.path("a.png"), ...)``: :meth:`path` names a
    file in a hidden staging folder inside ``out`` (same file system, so the final renames are
    atomic). Leaving the block normally moves every staged file over its target; leaving it
    with an exception (interrupt included) deletes the staging folder, and ``out`` itself if
    this call created it and it is empty, so a failed run leaves nothing behind. Should a
    final rename fail, the files already moved are removed too. A run killed outright (SIGKILL,
    power loss) cannot clean up: its staging folder carries its process id, and the next run into
    the same folder removes the staging folders of processes that no longer exist.
    """

    def __init__(self, folder: str | os.PathLike):
        self.folder = os.fspath(folder)
        self.names: list[str] = []
        self.stage = ""
        self._created = False

    def __enter__(self) -> OutputFolder:
        if os.path.exists(self.folder) and not os.path.isdir(self.folder):
            raise InputError(f"{self.folder}: exists and is not a folder")
        self._created = not os.path.exists(self.folder)
        os.makedirs(self.folder, exist_ok=True)
        self._remove_stale_stages()
        self.stage = tempfile.mkdtemp(prefix=f"{STAGE_PREFIX}{os.getpid()}-", dir=self.folder)
        return self

    def _remove_stale_stages(self) -> None:
        for entry in os.scandir(self.folder):
            if not (entry.name.startswith(STAGE_PREFIX) and entry.is_dir()):
                continue
            pid = entry.name[len(STAGE_PREFIX):].split("-", 1)[0]
            if not pid.isdigit():
                continue
            try:
                os.kill(int(pid), 0)
            except ProcessLookupError:  # its process is gone: nobody will finish or remove it
                shutil.rmtree(entry.path, ignore_errors=True)
            except (PermissionError, OverflowError):  # alive under another user / not a real pid
                pass

    def path(self, name: str) -> str:
        """The staging path of output file ``name`` (a plain file name), recorded for the commit."""
        if os.path.basename(name) != name or name in ("", ".", ".."):
            raise ValueError(f"output name must be a plain file name, got {name!r}")
        if name not in self.names:
            self.names.append(name)
        return os.path.join(self.stage, name)

    def final_paths(self) -> list[str]:
        return [os.path.join(self.folder, n) for n in self.names]

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            moved = []
            try:
                for name in self.names:
                    staged = os.path.join(self.stage, name)
                    if not os.path.isfile(staged):
                        raise FileNotFoundError(f"{staged}: output {name} was never written")
                    os.replace(staged, os.path.join(self.folder, name))
                    moved.append(name)
            except BaseException:
                for name in moved:
                    with contextlib.suppress(OSError):
                        os.remove(os.path.join(self.folder, name))
                self._discard()
                raise
        self._discard()

    def _discard(self) -> None:
        shutil.rmtree(self.stage, ignore_errors=True)
        if self._created:
            with contextlib.suppress(OSError):
                os.rmdir(self.folder)  # only if empty: never removes anything else


# ----------------------------------------------------------------------------- tone mapping
def _as_chw(image, name: str) -> np.ndarray:
    """A linear RGB image as float32 ``[3, H, W]`` from a ``[1, 3, H, W]``/``[3, H, W]`` tensor or an
    ``[H, W, C]`` numpy array (grey repeated, alpha dropped)."""
    if isinstance(image, torch.Tensor):
        a = image.detach().to("cpu", torch.float32).numpy()
        if a.ndim == 4 and a.shape[0] == 1:
            a = a[0]
    else:
        a = np.asarray(image, dtype=np.float32)  # arrays are [H, W, C] as image files hold them
        if a.ndim == 2:
            a = a[..., None]
        if a.ndim == 3 and a.shape[2] in (1, 2, 3, 4):
            a = np.transpose(np.repeat(a[..., :1], 3, 2) if a.shape[2] < 3 else a[..., :3], (2, 0, 1))
    if a.ndim != 3 or a.shape[0] != 3 or 0 in a.shape:
        raise InputError(f"{name}: expected an RGB image [3, H, W] or [H, W, 3], got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{name}: contains NaN or infinite values")
    return a


def shared_exposure(image, percentile: float = EXPOSURE_PERCENTILE) -> float:
    """The scale that maps ``image``'s ``percentile`` of the brightest channel to 1."""
    peak = float(np.percentile(np.max(_as_chw(image, "image"), axis=0), percentile))
    return 1.0 / peak if peak > 1e-12 else 1.0


def tone_map(image, exposure: float) -> np.ndarray:
    """Linear ``[3, H, W]`` (or ``[H, W, 3]``) -> display ``[H, W, 3]`` in [0, 1]: scale, clip, sRGB."""
    a = np.transpose(_as_chw(image, "image"), (1, 2, 0)) * float(exposure)
    return linear_to_srgb(torch.from_numpy(np.ascontiguousarray(a))).numpy()


# ----------------------------------------------------------------------------- relighting
def relight_lights(setup) -> list[tuple[str, np.ndarray, float]]:
    """``(label, position (3,), intensity)`` of the three relighting point lights for ``setup``.

    At distance ``setup.h`` from the sample's centre: grazing from ``-x`` (20 degrees
    elevation), from ``+y`` (45 degrees) and overhead (``(0, 0, h)``). Intensities give the
    same irradiance ``0.8 pi`` at the centre.
    """
    d = float(setup.h)
    lights = []
    for label, azimuth, elevation in (("grazing from left", np.pi, 20.0), ("from top", np.pi / 2, 45.0),
                                      ("overhead", 0.0, 90.0)):
        e = np.radians(elevation)
        direction = np.array([np.cos(e) * np.cos(azimuth), np.cos(e) * np.sin(azimuth), np.sin(e)])
        intensity = RELIT_IRRADIANCE * d * d / direction[2]  # E = I cos(theta) / d^2
        lights.append((label, d * direction, float(intensity)))
    return lights


def _relit(svbrdf: torch.Tensor, setup) -> list[tuple[str, torch.Tensor]]:
    from ltcrender.exact import render_point_light

    return [(label, render_point_light(svbrdf, pos, intensity, setup))
            for label, pos, intensity in relight_lights(setup)]


# ----------------------------------------------------------------------------- MaterialX
def specular_ior_and_tint(ks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """standard_surface ``(specular_IOR, specular_color)`` for Schlick F0 ``ks [..., 3]`` (module doc)."""
    ks = np.asarray(ks, dtype=np.float64)
    m = np.clip(ks.max(axis=-1), F0_MIN, F0_MAX)
    root = np.sqrt(m)
    return (1 + root) / (1 - root), ks / m[..., None]


def materialx_document(files: Mapping[str, str] | None = None, name: str = "svbrdf",
                       comment: str = "") -> str:
    """A MaterialX 1.39 document (text) of a ``standard_surface`` reading the four map PNGs.

    ``files`` maps ``normal diffuse roughness specular`` to file names relative to the
    document (default :data:`reconstruct.material_io.PNG_FILES`).
    """
    files = dict(PNG_FILES if files is None else files)
    f = {k: escape(v, {'"': "&quot;"}) for k, v in files.items()}
    note = escape(comment.replace("--", "- -")) if comment else ""

    def inp(n: str, t: str, **attrs: str) -> str:
        extra = "".join(f' {k}="{v}"' for k, v in attrs.items())
        return f'<input name="{n}" type="{t}"{extra} />'

    ng = f"NG_{name}"
    lines = [
        '<?xml version="1.0"?>',
        '<materialx version="1.39" colorspace="lin_rec709">',
        f"  <!-- {note} -->" if note else None,
        "  <!-- Cook-Torrance (GGX, alpha = roughness^2, Schlick F0 = specular map, Lambert diffuse) mapped",
        "       onto standard_surface: F0 = specular_color * dielectric Fresnel(specular_IOR) at normal",
        "       incidence, with m = max(F0), specular_IOR = (1 + sqrt m) / (1 - sqrt m), specular_color = F0 / m.",
        "       Normal map: tangent space, +y up (OpenGL). -->",
        f'  <nodegraph name="{ng}">',
        '    <image name="diffuse_image" type="color3">',
        "      " + inp("file", "filename", value=f["diffuse"], colorspace="srgb_texture"),
        "    </image>",
        '    <image name="specular_image" type="color3">',
        "      " + inp("file", "filename", value=f["specular"], colorspace="srgb_texture"),
        "    </image>",
        "    <!-- roughness and normal are data: no colorspace, read as stored -->",
        '    <image name="roughness_image" type="float">',
        "      " + inp("file", "filename", value=f["roughness"]),
        "    </image>",
        '    <image name="normal_image" type="vector3">',
        "      " + inp("file", "filename", value=f["normal"]),
        "    </image>",
        '    <normalmap name="normal_map" type="vector3">',
        "      " + inp("in", "vector3", nodename="normal_image"),
        "      " + inp("scale", "float", value="1.0"),
        "    </normalmap>",
    ]
    for i, c in enumerate("rgb"):
        lines += [f'    <extract name="f0_{c}" type="float">',
                  "      " + inp("in", "color3", nodename="specular_image"),
                  "      " + inp("index", "integer", value=str(i)),
                  "    </extract>"]
    lines += [
        '    <max name="f0_max_rg" type="float">',
        "      " + inp("in1", "float", nodename="f0_r"), "      " + inp("in2", "float", nodename="f0_g"),
        "    </max>",
        '    <max name="f0_max" type="float">',
        "      " + inp("in1", "float", nodename="f0_max_rg"), "      " + inp("in2", "float", nodename="f0_b"),
        "    </max>",
        '    <clamp name="f0_m" type="float">',
        "      " + inp("in", "float", nodename="f0_max"),
        "      " + inp("low", "float", value=repr(F0_MIN)), "      " + inp("high", "float", value=repr(F0_MAX)),
        "    </clamp>",
        '    <sqrt name="f0_root" type="float">',
        "      " + inp("in", "float", nodename="f0_m"),
        "    </sqrt>",
        '    <add name="ior_numerator" type="float">',
        "      " + inp("in1", "float", value="1.0"), "      " + inp("in2", "float", nodename="f0_root"),
        "    </add>",
        '    <subtract name="ior_denominator" type="float">',
        "      " + inp("in1", "float", value="1.0"), "      " + inp("in2", "float", nodename="f0_root"),
        "    </subtract>",
        '    <divide name="specular_ior" type="float">',
        "      " + inp("in1", "float", nodename="ior_numerator"),
        "      " + inp("in2", "float", nodename="ior_denominator"),
        "    </divide>",
        '    <divide name="specular_tint" type="color3">',
        "      " + inp("in1", "color3", nodename="specular_image"),
        "      " + inp("in2", "float", nodename="f0_m"),
        "    </divide>",
        '    <output name="base_color_out" type="color3" nodename="diffuse_image" />',
        '    <output name="specular_color_out" type="color3" nodename="specular_tint" />',
        '    <output name="specular_ior_out" type="float" nodename="specular_ior" />',
        '    <output name="specular_roughness_out" type="float" nodename="roughness_image" />',
        '    <output name="normal_out" type="vector3" nodename="normal_map" />',
        "  </nodegraph>",
        f'  <standard_surface name="SR_{name}" type="surfaceshader">',
        "    " + inp("base", "float", value="1.0"),
        "    " + inp("base_color", "color3", nodegraph=ng, output="base_color_out"),
        "    " + inp("diffuse_roughness", "float", value="0.0"),
        "    " + inp("metalness", "float", value="0.0"),
        "    " + inp("specular", "float", value="1.0"),
        "    " + inp("specular_color", "color3", nodegraph=ng, output="specular_color_out"),
        "    " + inp("specular_roughness", "float", nodegraph=ng, output="specular_roughness_out"),
        "    " + inp("specular_IOR", "float", nodegraph=ng, output="specular_ior_out"),
        "    " + inp("normal", "vector3", nodegraph=ng, output="normal_out"),
        "  </standard_surface>",
        f'  <surfacematerial name="M_{name}" type="material">',
        "    " + inp("surfaceshader", "surfaceshader", nodename=f"SR_{name}"),
        "  </surfacematerial>",
        "</materialx>",
    ]
    return "\n".join(line for line in lines if line is not None) + "\n"


# ----------------------------------------------------------------------------- panels
def _fit(image: np.ndarray, size: int) -> tuple[np.ndarray, float, tuple[int, int]]:
    """``image [H, W, 3]`` scaled to fit a ``size`` square (centred on the background); returns
    the panel, the scale and the (x, y) offset of the image in it."""
    h, w = image.shape[:2]
    scale = size / max(h, w)
    nh, nw = max(1, round(h * scale)), max(1, round(w * scale))
    interp = cv2.INTER_AREA if scale < 1 else cv2.INTER_NEAREST  # nearest: texels stay visible
    small = cv2.resize(np.ascontiguousarray(image, np.float32), (nw, nh), interpolation=interp)
    panel = np.full((size, size, 3), _BACKGROUND, np.float32)
    y0, x0 = (size - nh) // 2, (size - nw) // 2
    panel[y0:y0 + nh, x0:x0 + nw] = small.reshape(nh, nw, -1)[..., :3]
    return panel, scale, (x0, y0)


def _label(panel: np.ndarray, text: str) -> np.ndarray:
    """The panel with a caption strip above it."""
    strip = np.zeros((_LABEL_H, panel.shape[1], 3), np.uint8)  # cv2 draws text on 8-bit images only
    cv2.putText(strip, text, (5, _LABEL_H - 7), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
    return np.concatenate([strip.astype(np.float32) / 255, panel], axis=0)


def _row(panels: Sequence[np.ndarray], gap: int = 4) -> np.ndarray:
    h = max(p.shape[0] for p in panels)
    parts = []
    for k, p in enumerate(panels):
        if k:
            parts.append(np.full((h, gap, 3), _BACKGROUND, np.float32))
        pad = np.full((h - p.shape[0], p.shape[1], 3), _BACKGROUND, np.float32)
        parts.append(np.concatenate([p, pad], axis=0))
    return np.concatenate(parts, axis=1)


def _column(rows: Sequence[np.ndarray], gap: int = 4) -> np.ndarray:
    w = max(r.shape[1] for r in rows)
    parts = []
    for k, r in enumerate(rows):
        if k:
            parts.append(np.full((gap, w, 3), _BACKGROUND, np.float32))
        parts.append(np.concatenate([r, np.full((r.shape[0], w - r.shape[1], 3), _BACKGROUND, np.float32)], 1))
    return np.concatenate(parts, axis=0)


# The notes panel's font scales, largest first: it shrinks until the wrapped notes fit.
_NOTE_SCALES = (0.42, 0.37, 0.32)
_NOTE_MARGIN = 6  # pixels left and right of the text
_NOTE_INDENT = "  "  # before the continuation lines of a wrapped note


def _note_width(text: str, scale: float) -> int:
    return cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)[0][0]


def _wrap_note(text: str, width: int, scale: float) -> list[str]:
    """``text`` in lines at most ``width`` pixels wide at font ``scale``: broken between words,
    continuation lines indented, a word longer than a line broken where it overflows."""
    lines: list[str] = []
    current = ""
    for word in text.split():
        candidate = f"{current} {word}" if current else (_NOTE_INDENT if lines else "") + word
        if _note_width(candidate, scale) <= width:
            current = candidate
            continue
        if current:
            lines.append(current)
        current = (_NOTE_INDENT if lines else "") + word
        while _note_width(current, scale) > width:
            keep = len(current) - 1
            while keep > len(_NOTE_INDENT) + 1 and _note_width(current[:keep], scale) > width:
                keep -= 1
            lines.append(current[:keep])
            current = _NOTE_INDENT + current[keep:]
    return [*lines, current] if current or not lines else lines


def _text_panel(lines: Sequence[str], size: int) -> np.ndarray:
    """The notes, wrapped to the panel's width; the font shrinks (_NOTE_SCALES) until they fit
    its height, and at the smallest size the lines that still do not fit are counted instead."""
    for scale in _NOTE_SCALES:
        pitch = round(18 * scale / _NOTE_SCALES[0])
        top = pitch + 2
        rows = (size - _NOTE_MARGIN - top) // pitch + 1
        wrapped = [part for line in lines for part in _wrap_note(line, size - 2 * _NOTE_MARGIN, scale)]
        if len(wrapped) <= rows:
            break
    if len(wrapped) > rows:
        wrapped = [*wrapped[:rows - 1], f"... {len(wrapped) - rows + 1} more lines"]
    panel = np.full((size, size, 3), round(255 * _BACKGROUND), np.uint8)
    for k, line in enumerate(wrapped):
        cv2.putText(panel, line, (_NOTE_MARGIN, top + pitch * k), cv2.FONT_HERSHEY_SIMPLEX, scale, (230, 230, 230),
                    1, cv2.LINE_AA)
    return panel.astype(np.float32) / 255


def _photo_panel(photo, outline, exposure: float | None, size: int) -> np.ndarray:
    a = _as_chw(photo, "photo")
    h, w = a.shape[1:]
    scale = min(1.0, 4 * size / max(h, w))  # shrink a large photo once before tone mapping
    if scale < 1:
        small = cv2.resize(np.ascontiguousarray(np.transpose(a, (1, 2, 0))), (max(1, round(w * scale)),
                           max(1, round(h * scale))), interpolation=cv2.INTER_AREA)
        a = np.transpose(small, (2, 0, 1))
    exposure = shared_exposure(a) if exposure is None else exposure
    panel, fit_scale, (x0, y0) = _fit(tone_map(a, exposure), size)
    if outline is not None:
        corners = np.asarray(outline, dtype=np.float64)
        if corners.shape != (4, 2) or not np.all(np.isfinite(corners)):
            raise InputError(f"crop_outline: expected 4 finite (x, y) pixel corners, got shape {corners.shape}")
        # Continuous photo coordinates (pixel k spans [k, k + 1), as reconstruct.photo's sample_quad)
        # -> panel pixel indices.
        k = scale * fit_scale
        pts = np.stack([corners[:, 0] * k + x0 - 0.5, corners[:, 1] * k + y0 - 0.5], 1)
        canvas = np.round(panel * 255).astype(np.uint8)
        cv2.polylines(canvas, [np.round(pts).astype(np.int32).reshape(-1, 1, 2)], True, (30, 255, 50), 1,
                      cv2.LINE_AA)
        cv2.circle(canvas, tuple(int(v) for v in np.round(pts[0])), 3, (255, 50, 30), -1, cv2.LINE_AA)
        panel = canvas.astype(np.float32) / 255
    return panel


def _maps_display(svbrdf: torch.Tensor) -> dict[str, np.ndarray]:
    enc = encode_svbrdf(svbrdf[0].detach().float()).numpy()
    hwc = lambda x: np.ascontiguousarray(np.transpose(x, (1, 2, 0)))  # noqa: E731
    return {"normal": hwc(enc[0:3]), "diffuse": hwc(enc[3:6]), "roughness": hwc(np.repeat(enc[6:7], 3, 0)),
            "specular": hwc(enc[7:10])}


# ----------------------------------------------------------------------------- write_outputs
def _check_maps(svbrdf: torch.Tensor) -> torch.Tensor:
    if not isinstance(svbrdf, torch.Tensor) or svbrdf.dim() != 4 or svbrdf.shape[:2] != (1, 10):
        shape = tuple(svbrdf.shape) if isinstance(svbrdf, torch.Tensor) else type(svbrdf).__name__
        raise InputError(f"svbrdf: expected a tensor [1, 10, H, W], got {shape}")
    return svbrdf.detach().to("cpu", torch.float32).contiguous()


def write_outputs(
    out_dir: str | os.PathLike | OutputFolder,
    svbrdf: torch.Tensor,
    crop: torch.Tensor,
    model,
    photo=None,
    crop_outline: Sequence[Sequence[float]] | None = None,
    *,
    render_method: str = "ltc",
    photo_exposure: float | None = None,
    metadata: Mapping[str, str] | None = None,
    notes: Sequence[str] = (),
    bits: int = 16,
) -> list[str]:
    """Write the material and its pictures (module doc) into ``out_dir``; returns the final paths.

    Args:
        out_dir: the output folder (created if needed), or an open :class:`OutputFolder` to add
            these files to a larger transaction (the caller's ``with`` then commits them).
        svbrdf: ``[1, 10, S, S]`` predicted maps (:func:`reconstruct.inference.predict_maps`).
        crop: ``[1, 3, N, N]`` the rectified linear-radiance crop the maps came from.
        model: the :class:`reconstruct.model.ReconstructionModel` (pattern, setup, info).
        photo: optional whole photograph, linear RGB (``[3, H, W]``/``[1, 3, H, W]`` tensor or
            ``[H, W, 3]`` array), shown as a thumbnail with its own exposure (``photo_exposure``,
            default its 99th percentile).
        crop_outline: optional 4 ``(x, y)`` photo coordinates of the crop's corners (continuous:
            pixel ``(col c, row r)`` spans ``[c, c + 1) x [r, r + 1)``, as
            ``reconstruct.photo.sample_quad`` gives them), in the order crop (row 0, col 0),
            (row 0, col N), (row N, col N), (row N, col 0): the sample's (-x, +y), (+x, +y),
            (+x, -y), (-x, -y) corners. The first is marked with a dot.
        render_method: ``"ltc"`` or ``"exact"`` for ``rerender.png``.
        metadata: string attributes for ``maps.exr``.
        notes: extra lines for the summary's notes panel.
        bits: 8 or 16 for the map PNGs.
    """
    import ltcrender

    svbrdf = _check_maps(svbrdf)
    crop_chw = _as_chw(crop, "crop")
    size = svbrdf.shape[-1]
    crop_small = resample_area(torch.from_numpy(crop_chw)[None], svbrdf.shape[-2], size)[0]
    rendered = ltcrender.render(svbrdf, model.pattern, model.setup, method=render_method)[0]
    exposure = shared_exposure(crop_small)
    relit = _relit(svbrdf, model.setup)

    if isinstance(out_dir, OutputFolder):
        return _write_all(out_dir, svbrdf, crop_small, rendered, exposure, relit, model, photo, crop_outline,
                          photo_exposure, metadata, notes, bits, render_method)
    with OutputFolder(out_dir) as folder:
        _write_all(folder, svbrdf, crop_small, rendered, exposure, relit, model, photo, crop_outline,
                   photo_exposure, metadata, notes, bits, render_method)
    return folder.final_paths()


def _write_all(folder: OutputFolder, svbrdf, crop_small, rendered, exposure, relit, model, photo, outline,
               photo_exposure, metadata, notes, bits, render_method) -> list[str]:
    for name in (*PNG_FILES.values(), EXR_FILE):
        folder.path(name)
    save_material(folder.stage, svbrdf[0], bits=bits, metadata=metadata)

    crop_disp, render_disp = tone_map(crop_small, exposure), tone_map(rendered, exposure)
    write_png(folder.path(RERENDER_FILE), _row([_label(crop_disp, "input crop"),
                                               _label(render_disp, f"re-render ({render_method})")]))
    relit_disp = [(label, tone_map(img[0], 1.0)) for label, img in relit]
    write_png(folder.path(RELIT_FILE), _row([_label(img, label) for label, img in relit_disp]))

    p = PANEL
    fit = lambda img: _fit(img, p)[0]  # noqa: E731
    photo_panel = (_photo_panel(photo, outline, photo_exposure, p) if photo is not None
                   else _text_panel(["(no photo given)"], p))
    info = model.info if isinstance(getattr(model, "info", None), dict) else {}
    setup = model.setup
    lines = [f"maps {svbrdf.shape[-1]}x{svbrdf.shape[-2]}",
             f"model: {info.get('steps', '?')} steps, trained at {info.get('size', '?')} px",
             f"setup: l={setup.l:g} h={setup.h:g} delta={setup.delta:g} s={setup.s:g}",
             f"crop/re-render exposure x{exposure:.3g}", "relit: exposure 1 (white = 0.8)", *notes]
    maps = _maps_display(svbrdf)
    pattern = np.ascontiguousarray(np.transpose(model.pattern.detach().float().numpy(), (1, 2, 0)))
    pattern_disp = linear_to_srgb(torch.from_numpy(pattern)).numpy()
    sheet = _column([
        _row([_label(photo_panel, "photo"), _label(fit(crop_disp), "crop (rectified)"),
              _label(fit(render_disp), "re-render"), _label(_text_panel(lines, p), "notes")]),
        _row([_label(fit(maps[k]), k) for k in ("normal", "diffuse", "roughness", "specular")]),
        _row([*(_label(fit(img), "relit: " + label) for label, img in relit_disp),
              _label(fit(pattern_disp), "pattern (from above)")]),
    ])
    write_png(folder.path(SUMMARY_FILE), sheet)

    comment = f"written by svbrdf-run; maps {svbrdf.shape[-1]}x{svbrdf.shape[-2]}"
    with atomic_write(folder.path(MTLX_FILE)) as tmp, open(tmp, "w", encoding="utf-8") as fh:
        fh.write(materialx_document(comment=comment))
    return folder.final_paths()

