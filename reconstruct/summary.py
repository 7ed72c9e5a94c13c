"""The pictures of ``svbrdf-run`` laid out (reconstruct.outputs writes them): ``rerender.png``,
``relit.png`` and the ``summary.png`` sheet of photo, crop, re-render and notes; the four maps;
the relit views and the model's pattern as seen from above through the screen.

Everything here takes display values (reconstruct.tonemap) and renders nothing.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np
import torch

from svbrdf_base.errors import InputError

from . import sheet
from .encoding import encode_svbrdf, linear_to_srgb
from .tonemap import as_chw, shared_exposure, tone_map

__all__ = ["PANEL", "STYLE", "comparison", "relit_strip", "photo_panel", "maps_display", "summary_sheet"]

PANEL = 256  # summary panel size in pixels
STYLE = sheet.Style()  # dark grey, white captions


def comparison(crop_disp: np.ndarray, render_disp: np.ndarray, method: str) -> np.ndarray:
    """``rerender.png``: input crop | re-render, side by side."""
    return sheet.row([sheet.labelled(crop_disp, "input crop", STYLE),
                      sheet.labelled(render_disp, f"re-render ({method})", STYLE)], STYLE)


def relit_strip(relit_disp: Sequence[tuple[str, np.ndarray]]) -> np.ndarray:
    """``relit.png``: the relit views side by side, each under its label."""
    return sheet.row([sheet.labelled(img, label, STYLE) for label, img in relit_disp], STYLE)


def photo_panel(photo: torch.Tensor | np.ndarray, outline: Sequence[Sequence[float]] | None,
                exposure: float | None, size: int) -> np.ndarray:
    """The photo fitted to a ``size`` square with the crop's outline (first corner dotted)."""
    a = as_chw(photo, "photo")
    h, w = a.shape[1:]
    scale = min(1.0, 4 * size / max(h, w))  # shrink a large photo once before tone mapping
    if scale < 1:
        small = cv2.resize(np.ascontiguousarray(np.transpose(a, (1, 2, 0))), (max(1, round(w * scale)),
                           max(1, round(h * scale))), interpolation=cv2.INTER_AREA)
        a = np.transpose(small, (2, 0, 1))
    exposure = shared_exposure(a) if exposure is None else exposure
    panel, fit_scale, (x0, y0) = sheet.fit(tone_map(a, exposure), size, STYLE)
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


def maps_display(svbrdf: torch.Tensor) -> dict[str, np.ndarray]:
    """The four maps of ``svbrdf [1, 10, H, W]`` encoded as stored on disk, ``[H, W, 3]`` each."""
    enc = encode_svbrdf(svbrdf[0].detach().float()).numpy()
    hwc = lambda x: np.ascontiguousarray(np.transpose(x, (1, 2, 0)))  # noqa: E731
    return {"normal": hwc(enc[0:3]), "diffuse": hwc(enc[3:6]), "roughness": hwc(np.repeat(enc[6:7], 3, 0)),
            "specular": hwc(enc[7:10])}


def summary_sheet(svbrdf: torch.Tensor, model, crop_disp: np.ndarray, exposure: float, *,
                  render_disp: np.ndarray | None = None, relit_disp: Sequence[tuple[str, np.ndarray]] = (),
                  photo: torch.Tensor | np.ndarray | None = None, outline: Sequence[Sequence[float]] | None = None,
                  photo_exposure: float | None = None, notes: Sequence[str] = ()) -> np.ndarray:
    """``summary.png``: three rows of captioned panels (module doc). Without ``render_disp`` the
    re-render's panel says so; without ``relit_disp`` the last row holds the pattern alone."""
    p = PANEL
    fit = lambda img: sheet.fit(img, p, STYLE)[0]  # noqa: E731
    photo_disp = (photo_panel(photo, outline, photo_exposure, p) if photo is not None
                  else sheet.text_panel(["(no photo given)"], p, STYLE))
    render_panel = fit(render_disp) if render_disp is not None else sheet.text_panel(["(not rendered)"], p, STYLE)
    info = model.info if isinstance(getattr(model, "info", None), dict) else {}
    setup = model.setup
    lines = [f"maps {svbrdf.shape[-1]}x{svbrdf.shape[-2]}",
             f"model: {info.get('steps', '?')} steps, trained at {info.get('size', '?')} px",
             f"setup: l={setup.l:g} h={setup.h:g} delta={setup.delta:g} s={setup.s:g}",
             f"{'crop/re-render' if render_disp is not None else 'crop'} exposure x{exposure:.3g}", *notes]
    maps = maps_display(svbrdf)
    pattern = np.ascontiguousarray(np.transpose(model.pattern.detach().float().numpy(), (1, 2, 0)))
    pattern_disp = linear_to_srgb(torch.from_numpy(pattern)).numpy()
    label = lambda img, text: sheet.labelled(img, text, STYLE)  # noqa: E731
    return sheet.column([
        sheet.row([label(photo_disp, "photo"), label(fit(crop_disp), "crop (rectified)"),
                   label(render_panel, "re-render"), label(sheet.text_panel(lines, p, STYLE), "notes")], STYLE),
        sheet.row([label(fit(maps[k]), k) for k in ("normal", "diffuse", "roughness", "specular")], STYLE),
        sheet.row([*(label(fit(img), "relit: " + text) for text, img in relit_disp),
                   label(fit(pattern_disp), "pattern (from above)")], STYLE),
    ], STYLE)
