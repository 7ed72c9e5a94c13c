"""The sheet compositor: images fitted into square panels, captioned, laid out in rows and columns,
and notes wrapped into a panel. ``svbrdf-run``'s pictures (reconstruct.summary) and ``svbrdf-eval``'s
grid (reconstruct.evaluation) are drawn with it, each in its own :class:`Style`.

Images are float32 ``[H, W, 3]`` display values in [0, 1]. Text is drawn with OpenCV's Hershey
font on 8-bit strips (cv2 draws text on 8-bit images only), so a caption's pixels are exact
multiples of 1/255.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

__all__ = ["Style", "fit", "caption", "labelled", "row", "column", "text_panel", "wrap_note", "note_width",
           "NOTE_INDENT", "NOTE_SCALES"]

FONT = cv2.FONT_HERSHEY_SIMPLEX


@dataclass(frozen=True)
class Style:
    """How a sheet looks: grey levels in [0, 1], lengths in pixels. The defaults are the summary's."""

    background: float = 0.12  # gaps, padding and the space around a fitted image
    gap: int = 4  # between panels in a row and between rows
    caption_height: int = 22
    caption_background: float = 0.0
    ink: float = 1.0  # caption text
    font_scale: float = 0.45
    text_left: int = 5  # the caption's text starts this far from the strip's left edge
    text_bottom: int = 7  # and its baseline lies this far above the strip's bottom


def _grey8(level: float) -> int:
    return round(255 * level)


def fit(image: np.ndarray, size: int, style: Style) -> tuple[np.ndarray, float, tuple[int, int]]:
    """``image [H, W, 3]`` scaled to fit a ``size`` square (centred on the background); returns
    the panel, the scale and the (x, y) offset of the image in it."""
    h, w = image.shape[:2]
    scale = size / max(h, w)
    nh, nw = max(1, round(h * scale)), max(1, round(w * scale))
    interp = cv2.INTER_AREA if scale < 1 else cv2.INTER_NEAREST  # nearest: texels stay visible
    small = cv2.resize(np.ascontiguousarray(image, np.float32), (nw, nh), interpolation=interp)
    panel = np.full((size, size, 3), style.background, np.float32)
    y0, x0 = (size - nh) // 2, (size - nw) // 2
    panel[y0:y0 + nh, x0:x0 + nw] = small.reshape(nh, nw, -1)[..., :3]
    return panel, scale, (x0, y0)


def caption(text: str, width: int, style: Style) -> np.ndarray:
    """A caption strip ``[style.caption_height, width, 3]`` holding ``text``."""
    strip = np.full((style.caption_height, width, 3), _grey8(style.caption_background), np.uint8)
    cv2.putText(strip, text, (style.text_left, style.caption_height - style.text_bottom), FONT, style.font_scale,
                (_grey8(style.ink),) * 3, 1, cv2.LINE_AA)
    return strip.astype(np.float32) / 255


def labelled(panel: np.ndarray, text: str, style: Style) -> np.ndarray:
    """The panel with its caption strip above it."""
    return np.concatenate([caption(text, panel.shape[1], style), panel], axis=0)


def _join(parts: Sequence[np.ndarray], axis: int, style: Style, gap: int | None) -> np.ndarray:
    """``parts`` joined along ``axis`` (1: side by side, 0: one below the other), ``gap`` (default the
    style's) apart, each padded at its end of the other axis to the largest."""
    gap = style.gap if gap is None else gap
    other = 1 - axis
    extent = max(p.shape[other] for p in parts)

    def filler(along: int, across: int) -> np.ndarray:
        shape = [0, 0, 3]
        shape[axis], shape[other] = along, across
        return np.full(shape, style.background, np.float32)

    pieces = []
    for k, p in enumerate(parts):
        if k:
            pieces.append(filler(gap, extent))
        pieces.append(np.concatenate([p, filler(p.shape[axis], extent - p.shape[other])], axis=other))
    return np.concatenate(pieces, axis=axis)


def row(panels: Sequence[np.ndarray], style: Style, gap: int | None = None) -> np.ndarray:
    """Panels side by side, top-aligned, padded below to the tallest."""
    return _join(panels, 1, style, gap)


def column(rows: Sequence[np.ndarray], style: Style, gap: int | None = None) -> np.ndarray:
    """Rows one below the other, left-aligned, padded on the right to the widest."""
    return _join(rows, 0, style, gap)


# The notes panel's font scales, largest first: it shrinks until the wrapped notes fit.
NOTE_SCALES = (0.42, 0.37, 0.32)
NOTE_MARGIN = 6  # pixels left and right of the text
NOTE_INDENT = "  "  # before the continuation lines of a wrapped note
NOTE_INK = 230  # 8-bit grey of the notes' text


def note_width(text: str, scale: float) -> int:
    """The width in pixels of ``text`` drawn at font ``scale``."""
    return cv2.getTextSize(text, FONT, scale, 1)[0][0]


def wrap_note(text: str, width: int, scale: float) -> list[str]:
    """``text`` in lines at most ``width`` pixels wide at font ``scale``: broken between words,
    continuation lines indented, a word longer than a line broken where it overflows."""
    lines: list[str] = []
    current = ""
    for word in text.split():
        candidate = f"{current} {word}" if current else (NOTE_INDENT if lines else "") + word
        if note_width(candidate, scale) <= width:
            current = candidate
            continue
        if current:
            lines.append(current)
        current = (NOTE_INDENT if lines else "") + word
        while note_width(current, scale) > width:
            keep = len(current) - 1
            while keep > len(NOTE_INDENT) + 1 and note_width(current[:keep], scale) > width:
                keep -= 1
            lines.append(current[:keep])
            current = NOTE_INDENT + current[keep:]
    return [*lines, current] if current or not lines else lines


def text_panel(lines: Sequence[str], size: int, style: Style) -> np.ndarray:
    """A ``size`` square of notes on the background, wrapped to its width; the font shrinks
    (:data:`NOTE_SCALES`) until they fit its height, and at the smallest size the lines that still
    do not fit are counted instead."""
    for scale in NOTE_SCALES:
        pitch = round(18 * scale / NOTE_SCALES[0])
        top = pitch + 2
        rows = (size - NOTE_MARGIN - top) // pitch + 1
        wrapped = [part for line in lines for part in wrap_note(line, size - 2 * NOTE_MARGIN, scale)]
        if len(wrapped) <= rows:
            break
    if len(wrapped) > rows:
        wrapped = [*wrapped[:rows - 1], f"... {len(wrapped) - rows + 1} more lines"]
    panel = np.full((size, size, 3), _grey8(style.background), np.uint8)
    for k, line in enumerate(wrapped):
        cv2.putText(panel, line, (NOTE_MARGIN, top + pitch * k), FONT, scale, (NOTE_INK,) * 3, 1, cv2.LINE_AA)
    return panel.astype(np.float32) / 255
