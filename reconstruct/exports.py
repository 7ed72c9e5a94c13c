"""What ``svbrdf-run`` writes once the maps are predicted: :func:`write_outputs` renders the
pictures that need the renderer and writes every file in one transaction.

The pieces, each importable alone:

- reconstruct.outputs: the files (list in its docstring), :class:`OutputFolder` (stage, then move
  into place together) and ``write_files``, which writes them all from pictures already rendered:
  it needs no OpenCL;
- reconstruct.relight: the re-render and the three relit views, the only part that renders;
- reconstruct.tonemap: one exposure shared by the crop and its re-render, clip, sRGB;
- reconstruct.summary: the layout of ``rerender.png``, ``relit.png`` and ``summary.png``, drawn
  with reconstruct.sheet, the compositor ``svbrdf-eval``'s grid shares;
- reconstruct.materialx: ``material.mtlx`` and how our Cook-Torrance maps onto ``standard_surface``.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence

import torch

from .materialx import F0_MAX, F0_MIN, materialx_document, specular_ior_and_tint
from .outputs import (
    MTLX_FILE,
    OUTPUT_FILES,
    RELIT_FILE,
    RERENDER_FILE,
    STAGE_PREFIX,
    SUMMARY_FILE,
    OutputFolder,
    check_maps,
    write_files,
)
from .relight import RELIT_IRRADIANCE, relight_lights, render_pictures
from .summary import PANEL
from .tonemap import EXPOSURE_PERCENTILE, as_chw, shared_exposure, tone_map

__all__ = [
    "OUTPUT_FILES",
    "OutputFolder",
    "shared_exposure",
    "tone_map",
    "relight_lights",
    "specular_ior_and_tint",
    "materialx_document",
    "write_outputs",
    "write_files",
    "RERENDER_FILE",
    "RELIT_FILE",
    "SUMMARY_FILE",
    "MTLX_FILE",
    "STAGE_PREFIX",
    "F0_MIN",
    "F0_MAX",
    "RELIT_IRRADIANCE",
    "EXPOSURE_PERCENTILE",
    "PANEL",
]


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
    """Render the pictures and write every file (reconstruct.outputs' module doc) into ``out_dir``;
    returns the final paths.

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
    svbrdf = check_maps(svbrdf)
    as_chw(crop, "crop")  # a bad crop is refused before the renders, not after
    renders = render_pictures(svbrdf, model, render_method)
    return write_files(out_dir, svbrdf, crop, model, photo, crop_outline, renders=renders,
                       photo_exposure=photo_exposure, metadata=metadata, notes=notes, bits=bits)
