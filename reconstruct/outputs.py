"""What ``svbrdf-run`` writes, written as one transaction, with no renderer needed.

:func:`write_files` fills one folder:

``normal.png diffuse.png roughness.png specular.png maps.exr``
    the material (:func:`reconstruct.material_io.save_material`, CONVENTIONS section 2).
``rerender.png`` (with :class:`Renders`)
    *input crop | re-render*: the predicted maps rendered under the model's pattern with the
    model's setup, next to the crop resampled to the maps' size. One exposure for both (the
    crop's 99th percentile of the brightest channel maps to 1), then sRGB, so brightness
    differences are the reconstruction's.
``relit.png`` (with :class:`Renders` that hold relit views)
    the material under point lights (reconstruct.relight says which), at exposure 1.
``summary.png``
    one labelled sheet (reconstruct.summary): photo thumbnail (with the crop outline, first
    corner dotted), crop, re-render, notes; the four maps; the relit views and the model's
    pattern as seen from above through the screen.
``material.mtlx``
    a MaterialX 1.39 document (reconstruct.materialx): ``standard_surface`` fed by the PNG maps
    (relative paths).

The pictures that need the renderer come in as :class:`Renders` (reconstruct.relight's
``render_pictures`` makes them; reconstruct.exports' ``write_outputs`` does both): this module
and the ones it uses import no rendering op, so writing files needs no OpenCL.

Every file is written into a staging folder inside the output folder and moved into place
only when all of them are complete (:class:`OutputFolder`): a run that fails part way leaves
the output folder as it was, with nothing of its own in it.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import torch

from svbrdf_base.errors import InputError

from . import summary
from .imageio import atomic_write, write_png
from .inference import resample_area
from .material_io import EXR_FILE, PNG_FILES, save_material
from .materialx import materialx_document
from .tonemap import as_chw, shared_exposure, tone_map

__all__ = ["STAGE_PREFIX", "OutputFolder", "Renders", "write_files", "check_maps", "RERENDER_FILE", "RELIT_FILE",
           "SUMMARY_FILE", "MTLX_FILE", "OUTPUT_FILES"]

RERENDER_FILE = "rerender.png"
RELIT_FILE = "relit.png"
SUMMARY_FILE = "summary.png"
MTLX_FILE = "material.mtlx"
OUTPUT_FILES = (*PNG_FILES.values(), EXR_FILE, RERENDER_FILE, RELIT_FILE, SUMMARY_FILE, MTLX_FILE)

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



@dataclass(frozen=True)
class Renders:
    """The pictures of the outputs that need the renderer (reconstruct.relight.render_pictures)."""

    rerender: torch.Tensor  # [1, 3, S, S] or [3, S, S] linear: the maps under the model's pattern and setup
    method: str  # the renderer that drew it, named in rerender.png
    relit: Sequence[tuple[str, torch.Tensor]] = ()  # (label, [1, 3, S, S] linear) under point lights
    notes: Sequence[str] = ()  # lines for the summary's notes panel (how to read the relit views)


def check_maps(svbrdf: torch.Tensor) -> torch.Tensor:
    """``svbrdf`` as a CPU float32 ``[1, 10, H, W]`` tensor, or InputError."""
    if not isinstance(svbrdf, torch.Tensor) or svbrdf.dim() != 4 or svbrdf.shape[:2] != (1, 10):
        shape = tuple(svbrdf.shape) if isinstance(svbrdf, torch.Tensor) else type(svbrdf).__name__
        raise InputError(f"svbrdf: expected a tensor [1, 10, H, W], got {shape}")
    return svbrdf.detach().to("cpu", torch.float32).contiguous()


def write_files(
    out_dir: str | os.PathLike | OutputFolder,
    svbrdf: torch.Tensor,
    crop: torch.Tensor | np.ndarray,
    model,
    photo: torch.Tensor | np.ndarray | None = None,
    crop_outline: Sequence[Sequence[float]] | None = None,
    *,
    renders: Renders | None = None,
    photo_exposure: float | None = None,
    metadata: Mapping[str, str] | None = None,
    notes: Sequence[str] = (),
    bits: int = 16,
) -> list[str]:
    """Write the material and its pictures (module doc) into ``out_dir``; returns the final paths.

    Without ``renders`` the re-render and relit pictures are left out (the summary says so).
    The other arguments are those of reconstruct.exports.write_outputs.
    """
    svbrdf = check_maps(svbrdf)
    crop_chw = as_chw(crop, "crop")
    crop_small = resample_area(torch.from_numpy(crop_chw)[None], svbrdf.shape[-2], svbrdf.shape[-1])[0]
    exposure = shared_exposure(crop_small)
    args = (svbrdf, crop_small, exposure, renders, model, photo, crop_outline, photo_exposure, metadata, notes, bits)
    if isinstance(out_dir, OutputFolder):
        return _write_all(out_dir, *args)
    with OutputFolder(out_dir) as folder:
        _write_all(folder, *args)
    return folder.final_paths()


def _write_all(folder: OutputFolder, svbrdf, crop_small, exposure, renders, model, photo, outline, photo_exposure,
               metadata, notes, bits) -> list[str]:
    for name in (*PNG_FILES.values(), EXR_FILE):
        folder.path(name)
    save_material(folder.stage, svbrdf[0], bits=bits, metadata=metadata)

    crop_disp = tone_map(crop_small, exposure)
    render_disp, relit_disp = None, []
    if renders is not None:
        render_disp = tone_map(renders.rerender, exposure)
        write_png(folder.path(RERENDER_FILE), summary.comparison(crop_disp, render_disp, renders.method))
        relit_disp = [(label, tone_map(img, 1.0)) for label, img in renders.relit]
        if relit_disp:
            write_png(folder.path(RELIT_FILE), summary.relit_strip(relit_disp))
        notes = [*renders.notes, *notes]
    write_png(folder.path(SUMMARY_FILE), summary.summary_sheet(
        svbrdf, model, crop_disp, exposure, render_disp=render_disp, relit_disp=relit_disp, photo=photo,
        outline=outline, photo_exposure=photo_exposure, notes=notes))

    comment = f"written by svbrdf-run; maps {svbrdf.shape[-1]}x{svbrdf.shape[-2]}"
    with atomic_write(folder.path(MTLX_FILE)) as tmp, open(tmp, "w", encoding="utf-8") as fh:
        fh.write(materialx_document(comment=comment))
    return folder.final_paths()
