"""A printable ArUco marker frame that lies flat on the table around the sample, and its detection.

Everything is in *normalised sample coordinates* ``(x, y)``: the sample square is
``[-1/2, 1/2]^2``, ``x`` along world ``+x``, ``y`` along world ``+y`` (multiply by
``CaptureSetup.s`` for world units). The frame is a square sheet of white paper with a square
opening exactly the sample's size, and square ArUco markers (OpenCV's ``DICT_4X4_50`` by default)
on a ring around the opening: one at each corner and ``per_edge`` more along each edge. Marker
images are laid in map orientation (their row 0 towards ``+y``), so a camera above the table that
is not mirrored sees each marker's OpenCV corner order (top-left, top-right, bottom-right,
bottom-left) at ``(-x, +y), (+x, +y), (+x, -y), (-x, -y)`` of the marker.

:func:`detect_frame` returns the homography ``H`` with ``(u, v, 1) ~ H (x, y, 1)`` from normalised
sample coordinates to photo pixels (``reconstruct.camera``'s pixel convention: pixel
``(row i, col j)`` spans ``[j, j + 1] x [i, i + 1]``), the same direction as
``reconstruct.photo``'s homographies, so ``photo.rectify(linear, H, size)`` crops the sample.

Printing: :func:`write_frame` writes a PNG at a given DPI (resolution recorded in the file) or a
one-page PDF (a minimal PDF written by hand, the frame embedded as a Flate-compressed grey image
placed at its true physical size; print at 100 %, no "fit to page").
"""

from __future__ import annotations

import functools
import math
import os
import zlib
from dataclasses import dataclass

import cv2
import numpy as np
import OpenImageIO as oiio

from svbrdf_base.errors import InputError

from .encoding import linear_to_srgb
from .imageio import atomic_write, write_pixels

__all__ = [
    "FrameLayout",
    "frame_coverage",
    "frame_albedo",
    "frame_print_image",
    "largest_sample_mm",
    "sheet_mm",
    "write_frame",
    "detect_markers",
    "detect_frame",
    "PAPER_ALBEDO",
    "INK_ALBEDO",
]

# Linear albedos of office paper and laser/inkjet black, for rendering the frame into photos.
PAPER_ALBEDO = 0.8
INK_ALBEDO = 0.03
MM_PER_INCH = 25.4
POINTS_PER_INCH = 72.0
# A4 portrait in points: the PDF page when the frame fits with its margins, else a page just large enough.
A4_POINTS = (595.276, 841.890)
PDF_MARGIN_MM = 12.0
PDF_CAPTION_POINTS = 40.0  # room below the frame for the caption and the 50 mm scale bar
DEFAULT_PNG_DPI = 300.0
DEFAULT_PDF_DPI = 600.0
MAX_PRINT_SIDE = 20000  # pixels per side of a printed image (bounds memory)
# The printed cut line: a light grey band this wide (sample widths) just inside the opening.
CUT_LINE_WIDTH = 0.004
CUT_LINE_DARKNESS = 0.4


@dataclass(frozen=True)
class FrameLayout:
    """Where the frame's markers are (normalised sample coordinates, see the module docstring).

    ``marker_size``: side of each marker's black square (sample widths); ``gap``: white between the
    opening's edge and the markers; ``border``: white between the markers and the paper's edge
    (ArUco needs a white quiet zone around each marker); ``per_edge``: markers between the corner
    markers along each edge; ids run from ``first_id`` in the order of :attr:`marker_centres`.
    """

    dictionary: int = cv2.aruco.DICT_4X4_50
    marker_size: float = 0.18
    gap: float = 0.03
    border: float = 0.03
    per_edge: int = 2
    first_id: int = 0

    def __post_init__(self) -> None:
        for name in ("marker_size", "gap", "border"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"FrameLayout.{name}: must be a positive finite number, got {value}")
        if self.per_edge < 0:
            raise ValueError(f"FrameLayout.per_edge: must be >= 0, got {self.per_edge}")
        # Edge markers share the corners' ring; they must not overlap one another or the corners.
        if self.per_edge and (1.0 + 2 * self.gap) / (self.per_edge + 1) < self.marker_size * 1.25:
            raise ValueError(f"FrameLayout: {self.per_edge} markers per edge of size {self.marker_size} "
                             "do not fit along the opening")
        if self.first_id < 0 or self.first_id + self.count > _dictionary(self.dictionary).bytesList.shape[0]:
            raise ValueError(f"FrameLayout: ids {self.first_id}..{self.first_id + self.count - 1} are not all in "
                             f"the ArUco dictionary {self.dictionary}")

    @property
    def bits(self) -> int:
        """Data cells per marker side (4 for DICT_4X4_*)."""
        return int(_dictionary(self.dictionary).markerSize)

    @property
    def ring(self) -> float:
        """Distance from the sample's centre to the marker centres' ring (along x or y)."""
        return 0.5 + self.gap + self.marker_size / 2

    @property
    def outer_half(self) -> float:
        """Half the paper's side: the paper is ``[-outer_half, outer_half]^2``."""
        return 0.5 + self.gap + self.marker_size + self.border

    @property
    def count(self) -> int:
        return 4 + 4 * self.per_edge

    @property
    def ids(self) -> tuple[int, ...]:
        return tuple(range(self.first_id, self.first_id + self.count))

    @property
    def marker_centres(self) -> np.ndarray:
        """(count, 2): the corner markers in map order (-x, +y), (+x, +y), (+x, -y), (-x, -y), then the
        edge markers along the top (+y), right (+x), bottom (-y) and left (-x) edges, clockwise."""
        r = self.ring
        centres = [(-r, r), (r, r), (r, -r), (-r, -r)]
        ts = [(-r + 2 * r * (k + 1) / (self.per_edge + 1)) for k in range(self.per_edge)]
        centres += [(t, r) for t in ts] + [(r, -t) for t in ts] + [(-t, -r) for t in ts] + [(-r, t) for t in ts]
        return np.array(centres, np.float64)

    def marker_corners(self) -> dict[int, np.ndarray]:
        """id -> (4, 2) the marker's corners in OpenCV's order (top-left, top-right, bottom-right,
        bottom-left of the marker image) = (-x, +y), (+x, +y), (+x, -y), (-x, -y)."""
        half = self.marker_size / 2
        offsets = np.array([[-half, half], [half, half], [half, -half], [-half, -half]])
        return {i: c + offsets for i, c in zip(self.ids, self.marker_centres, strict=True)}

    def cells(self, marker_id: int) -> np.ndarray:
        """(bits + 2, bits + 2) bool, True where the marker is black (row 0 at its +y side)."""
        return _marker_cells(self.dictionary, int(marker_id), self.bits)


@functools.lru_cache(maxsize=8)
def _dictionary(dictionary: int) -> cv2.aruco.Dictionary:
    return cv2.aruco.getPredefinedDictionary(dictionary)


@functools.lru_cache(maxsize=256)
def _marker_cells(dictionary: int, marker_id: int, bits: int) -> np.ndarray:
    # One pixel per cell (bits + 2 with the one-cell black border): the marker's exact bit matrix.
    image = cv2.aruco.generateImageMarker(_dictionary(dictionary), marker_id, bits + 2, borderBits=1)
    cells = image == 0
    cells.setflags(write=False)
    return cells


# ------------------------------------------------------------------------------------ rasterising
def _overlap(starts: np.ndarray, texel: float, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """[K, P]: the fraction of each pixel ``[starts[p], starts[p] + texel]`` covered by ``[lo[k], hi[k]]``."""
    a = np.maximum(starts[None, :], lo[:, None])
    b = np.minimum(starts[None, :] + texel, hi[:, None])
    return np.clip(b - a, 0.0, None) / texel


def _box(xs: np.ndarray, ys_bottom: np.ndarray, texel: float, x_lo: float, x_hi: float, y_lo: float,
         y_hi: float) -> np.ndarray:
    """[H, W] coverage of the pixel grid by one axis-aligned box."""
    ox = _overlap(xs, texel, np.array([x_lo]), np.array([x_hi]))[0]
    oy = _overlap(ys_bottom, texel, np.array([y_lo]), np.array([y_hi]))[0]
    return np.outer(oy, ox)


def frame_coverage(layout: FrameLayout, width: int, height: int, x0: float, y_top: float,
                   texel: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact area coverage of a pixel grid by the paper and by its ink.

    The grid has ``width x height`` square pixels of side ``texel`` (normalised units), column 0
    starting at ``x = x0`` and row 0 at ``y = y_top`` going down (map orientation). Returns
    ``(paper, ink)``, each ``[height, width]`` float64 in [0, 1]: the fraction of each pixel's
    area covered by paper (the opening and the outside excluded) and by the markers' black cells
    (a subset of the paper). Boxes are axis-aligned, so each coverage is a product of 1-D overlaps
    (exact anti-aliasing, no supersampling).
    """
    xs = x0 + texel * np.arange(width)
    ys_bottom = y_top - texel * (np.arange(height) + 1)  # each row spans [bottom, bottom + texel]
    o = layout.outer_half
    paper = _box(xs, ys_bottom, texel, -o, o, -o, o) - _box(xs, ys_bottom, texel, -0.5, 0.5, -0.5, 0.5)
    ink = np.zeros((height, width))
    n = layout.bits + 2
    cell = layout.marker_size / n
    for marker_id, corners in layout.marker_corners().items():
        left, top = corners[0]
        edges = np.arange(n)
        ox = _overlap(xs, texel, left + edges * cell, left + (edges + 1) * cell)  # [n, W], cell column
        oy = _overlap(ys_bottom, texel, top - (edges + 1) * cell, top - edges * cell)  # [n, H], cell row
        cols = np.flatnonzero(ox.any(axis=0))
        rows = np.flatnonzero(oy.any(axis=0))
        if cols.size and rows.size:  # only the marker's own block of pixels
            c, r = slice(cols[0], cols[-1] + 1), slice(rows[0], rows[-1] + 1)
            ink[r, c] += oy[:, r].T @ layout.cells(marker_id).astype(np.float64) @ ox[:, c]
    return np.clip(paper, 0.0, 1.0), np.clip(ink, 0.0, 1.0)


def frame_albedo(layout: FrameLayout, px_per_unit: float, region: tuple[float, float, float, float] | None = None,
                 paper: float = PAPER_ALBEDO, ink: float = INK_ALBEDO) -> np.ndarray:
    """The paper frame as a linear RGBA albedo image ``[H, W, 4]`` float32, for rendering photos.

    ``region = (x0, x1, y0, y1)`` in normalised sample coordinates (default the paper's square),
    sampled at ``px_per_unit`` pixels per sample width: ``W = round((x1 - x0) px_per_unit)``,
    column 0 at ``x0``, row 0 at ``y1`` (map orientation). RGB is the albedo of the paper under
    the pixel (``paper`` white, ``ink`` black, mixed by coverage; not premultiplied), alpha the
    paper's coverage: 0 in the sample's opening and outside the sheet.
    """
    if not (math.isfinite(px_per_unit) and px_per_unit > 0):
        raise ValueError(f"px_per_unit: must be a positive number, got {px_per_unit}")
    o = layout.outer_half
    x0, x1, y0, y1 = region if region is not None else (-o, o, -o, o)
    if not (x1 > x0 and y1 > y0):
        raise ValueError(f"region: expected x0 < x1 and y0 < y1, got {region}")
    width = max(1, round((x1 - x0) * px_per_unit))
    height = max(1, round((y1 - y0) * px_per_unit))
    cover, black = frame_coverage(layout, width, height, x0, y1, 1.0 / px_per_unit)
    white_part = np.clip(cover - black, 0.0, None)
    grey = np.where(cover > 1e-9, (paper * white_part + ink * black) / np.maximum(cover, 1e-9), paper)
    out = np.empty((height, width, 4), np.float32)
    out[..., :3] = grey[..., None]
    out[..., 3] = cover
    return out


def frame_print_image(layout: FrameLayout, px_per_unit: float, cut_line: bool = True) -> np.ndarray:
    """The sheet as printed: ``[H, W]`` float in [0, 1] (1 white, 0 black) over the paper's square,
    ``H = W = round(2 outer_half px_per_unit)``. The opening is white with, if ``cut_line``, a thin
    grey band just inside its edge (:data:`CUT_LINE_WIDTH` sample widths) to cut along: it goes
    away with the cut-out, so no line remains on the frame."""
    side = max(1, round(2 * layout.outer_half * px_per_unit))
    if side > MAX_PRINT_SIDE:
        raise InputError(f"frame image would be {side} pixels wide (more than {MAX_PRINT_SIDE}): lower the DPI")
    texel = 2 * layout.outer_half / side  # exactly spans the sheet
    o = layout.outer_half
    _, black = frame_coverage(layout, side, side, -o, o, texel)
    image = 1.0 - black
    if cut_line:
        xs = -o + texel * np.arange(side)
        ys_bottom = o - texel * (np.arange(side) + 1)
        w = CUT_LINE_WIDTH
        band = _box(xs, ys_bottom, texel, -0.5, 0.5, -0.5, 0.5) - _box(xs, ys_bottom, texel, -0.5 + w, 0.5 - w,
                                                                      -0.5 + w, 0.5 - w)
        image -= CUT_LINE_DARKNESS * np.clip(band, 0.0, 1.0)
    return image


# ------------------------------------------------------------------------------------ printing
def _pdf_text(text: str) -> str:
    return "(" + text.replace("\\", "\\\\").replace("(", "\\(").replace(")", "\\)") + ")"


def _frame_room_points(page_points: tuple[float, float]) -> float:
    """The largest frame side (points) a page holds with the PDF's margins and caption."""
    margin = PDF_MARGIN_MM * POINTS_PER_INCH / MM_PER_INCH
    return min(page_points[0] - 2 * margin, page_points[1] - 2 * margin - PDF_CAPTION_POINTS)


def sheet_mm(layout: FrameLayout, sample_mm: float) -> float:
    """Side in millimetres of the frame's square sheet for a ``sample_mm`` wide sample."""
    return 2 * layout.outer_half * sample_mm


def largest_sample_mm(layout: FrameLayout, page_points: tuple[float, float] = A4_POINTS) -> float:
    """The widest sample whose frame fits one page (default A4) with the PDF's margins and caption;
    :func:`frame_pdf` writes a larger frame on a page of its own size."""
    return _frame_room_points(page_points) * MM_PER_INCH / POINTS_PER_INCH / (2 * layout.outer_half)


def frame_pdf(layout: FrameLayout, sample_mm: float, dpi: float = DEFAULT_PDF_DPI) -> bytes:
    """A one-page PDF of the frame at true size: the frame image (``DeviceGray``, FlateDecode) is
    placed at ``2 outer_half sample_mm`` millimetres, with a caption and a 50 mm scale bar."""
    side_mm = sheet_mm(layout, sample_mm)
    side_px = round(side_mm / MM_PER_INCH * dpi)
    codes = np.rint(frame_print_image(layout, side_px / (2 * layout.outer_half)) * 255).astype(np.uint8)
    pt = POINTS_PER_INCH / MM_PER_INCH
    margin = PDF_MARGIN_MM * pt
    caption_h = PDF_CAPTION_POINTS
    side_pt = side_mm * pt
    page_w, page_h = A4_POINTS
    if side_pt > _frame_room_points(A4_POINTS):
        page_w, page_h = side_pt + 2 * margin, side_pt + 2 * margin + caption_h
    x = (page_w - side_pt) / 2
    y = page_h - margin - side_pt
    bar = 50.0 * pt
    lines = [
        f"Marker frame for a {sample_mm:g} mm sample (ArUco dictionary {layout.dictionary}, ids "
        f"{layout.ids[0]}-{layout.ids[-1]}). Print at 100 % (no fit to page); cut out the opening.",
        "The bar below is 50 mm long: measure it to check the print's scale.",
    ]
    content = [f"q {side_pt:.4f} 0 0 {side_pt:.4f} {x:.4f} {y:.4f} cm /Im1 Do Q"]
    content.append("BT /F1 8 Tf")
    for k, line in enumerate(lines):
        content.append(f"1 0 0 1 {x:.4f} {y - 14 - 10 * k:.4f} Tm {_pdf_text(line)} Tj")
    content.append("ET")
    content.append(f"0 g {x:.4f} {y - 36:.4f} {bar:.4f} 2 re f")
    stream = "\n".join(content).encode("latin-1", errors="replace")
    image = zlib.compress(codes.tobytes(), 9)
    objects = [
        b"<< /Type /Catalog /Pages 2 0 R >>",
        b"<< /Type /Pages /Kids [3 0 R] /Count 1 >>",
        (f"<< /Type /Page /Parent 2 0 R /MediaBox [0 0 {page_w:.3f} {page_h:.3f}] "
         f"/Resources << /XObject << /Im1 4 0 R >> /Font << /F1 6 0 R >> >> /Contents 5 0 R >>").encode(),
        (f"<< /Type /XObject /Subtype /Image /Width {side_px} /Height {side_px} /ColorSpace /DeviceGray "
         f"/BitsPerComponent 8 /Interpolate false /Filter /FlateDecode /Length {len(image)} >>\nstream\n").encode()
        + image + b"\nendstream",
        f"<< /Length {len(stream)} >>\nstream\n".encode() + stream + b"\nendstream",
        b"<< /Type /Font /Subtype /Type1 /BaseFont /Helvetica /Encoding /WinAnsiEncoding >>",
    ]
    out = bytearray(b"%PDF-1.4\n%\xe2\xe3\xcf\xd3\n")
    offsets = []
    for number, body in enumerate(objects, start=1):
        offsets.append(len(out))
        out += f"{number} 0 obj\n".encode() + body + b"\nendobj\n"
    xref = len(out)
    out += f"xref\n0 {len(objects) + 1}\n0000000000 65535 f \n".encode()
    out += b"".join(f"{o:010d} 00000 n \n".encode() for o in offsets)
    out += f"trailer\n<< /Size {len(objects) + 1} /Root 1 0 R >>\nstartxref\n{xref}\n%%EOF\n".encode()
    return bytes(out)


def write_frame(path: str | os.PathLike, layout: FrameLayout | None = None, sample_mm: float = 100.0,
                dpi: float | None = None) -> None:
    """Write the frame for a ``sample_mm`` wide sample, atomically, as ``.pdf`` or ``.png``.

    PNG: 8-bit grey over the sheet's square at ``dpi`` (default 300; recorded as the file's
    resolution). PDF: :func:`frame_pdf` (image at ``dpi``, default 600). Other extensions, a
    non-positive size or DPI raise :class:`InputError`.
    """
    layout = layout or FrameLayout()
    target = os.fspath(path)
    ext = os.path.splitext(target)[1].lower()
    if not (math.isfinite(sample_mm) and sample_mm > 0):
        raise InputError(f"sample size: must be a positive number of millimetres, got {sample_mm}")
    if dpi is not None and not (math.isfinite(dpi) and dpi > 0):
        raise InputError(f"dpi: must be a positive number, got {dpi}")
    if ext == ".pdf":
        data = frame_pdf(layout, sample_mm, dpi or DEFAULT_PDF_DPI)
        with atomic_write(target) as tmp, open(tmp, "wb") as f:
            f.write(data)
        return
    if ext != ".png":
        raise InputError(f"{target}: the frame is written as .pdf or .png")
    dpi = dpi or DEFAULT_PNG_DPI
    px_per_unit = sample_mm / MM_PER_INCH * dpi
    # [H, W, 1]: OpenImageIO takes a 2-D array's axes the other way round (a transposed image).
    codes = np.ascontiguousarray(np.rint(frame_print_image(layout, px_per_unit) * 255).astype(np.uint8)[..., None])
    spec = oiio.ImageSpec(codes.shape[1], codes.shape[0], 1, oiio.UINT8)
    spec.attribute("XResolution", float(dpi))
    spec.attribute("YResolution", float(dpi))
    spec.attribute("ResolutionUnit", "inch")
    spec.attribute("ImageDescription", f"ArUco marker frame for a {sample_mm:g} mm sample; print at {dpi:g} dpi")
    write_pixels(target, codes, spec)


# ------------------------------------------------------------------------------------ detection
def _to_grey8(image: np.ndarray) -> np.ndarray:
    """8-bit grey for ArUco: 8/16-bit images are taken as display-encoded (sRGB) and kept so; float
    images as linear radiance, normalised by their 99.5th percentile and sRGB-encoded (the
    detector thresholds locally, but needs the contrast of a display-encoded image in the dark)."""
    a = np.asarray(image)
    if a.ndim == 3 and a.shape[2] in (1, 2, 3, 4):
        colour = a[..., :3] if a.shape[2] >= 3 else a[..., :1]
    elif a.ndim == 2:
        colour = a[..., None]
    else:
        raise InputError(f"image: expected [H, W] or [H, W, C] with C in 1..4, got shape {a.shape}")
    if a.dtype == np.uint8:
        values = colour.astype(np.float32) / 255.0
        grey = values.mean(-1) if colour.shape[-1] == 1 else values @ np.array([0.299, 0.587, 0.114], np.float32)
        return np.rint(grey * 255).astype(np.uint8)
    if a.dtype == np.uint16:
        values = colour.astype(np.float32) / 65535.0
        grey = values.mean(-1) if colour.shape[-1] == 1 else values @ np.array([0.299, 0.587, 0.114], np.float32)
        return np.rint(grey * 255).astype(np.uint8)
    if not np.issubdtype(a.dtype, np.floating):
        raise InputError(f"image: expected uint8, uint16 or float pixels, got {a.dtype}")
    lum = colour.mean(-1) if colour.shape[-1] == 1 else colour @ np.array([0.2126, 0.7152, 0.0722])
    lum = np.nan_to_num(np.asarray(lum, np.float64), nan=0.0, posinf=0.0, neginf=0.0)
    top = float(np.percentile(lum, 99.5))
    if top <= 0:
        return np.zeros(lum.shape, np.uint8)
    import torch  # encoding's transfer function works on tensors

    encoded = linear_to_srgb(torch.from_numpy(np.clip(lum / top, 0.0, 1.0))).numpy()
    return np.rint(encoded * 255).astype(np.uint8)


def detect_markers(image: np.ndarray, layout: FrameLayout | None = None) -> dict[int, np.ndarray]:
    """id -> (4, 2) pixel corners (our convention, OpenCV's corner order) of each of the layout's
    markers found in ``image``, refined to sub-pixel accuracy. Ids found twice are dropped."""
    layout = layout or FrameLayout()
    grey = _to_grey8(image)
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    detector = cv2.aruco.ArucoDetector(_dictionary(layout.dictionary), params)
    corners, ids, _ = detector.detectMarkers(grey)
    found: dict[int, list[np.ndarray]] = {}
    wanted = set(layout.ids)
    for c, i in zip(corners, [] if ids is None else ids.ravel(), strict=True):
        if int(i) in wanted:
            # OpenCV puts pixel centres at integers; ours are at + 0.5.
            found.setdefault(int(i), []).append(np.asarray(c, np.float64).reshape(4, 2) + 0.5)
    return {i: cs[0] for i, cs in found.items() if len(cs) == 1}


def detect_frame(image: np.ndarray, layout: FrameLayout | None = None, min_markers: int = 2) -> np.ndarray:
    """The homography ``H`` (3 x 3, ``H[2, 2] = 1``) with ``(u, v, 1) ~ H (x, y, 1)`` from normalised
    sample coordinates to pixels, fitted to all corners of the frame's markers found in ``image``.

    ``image``: ``[H, W, 3]`` (or grey ``[H, W]``) 8-bit or 16-bit sRGB, or float linear radiance.
    The fit is RANSAC (threshold 0.5 % of the image's larger side, at least 2 px) followed by a
    least-squares refinement on the inliers. Raises :class:`InputError` (one line) when fewer than
    ``min_markers`` markers are found or their corners do not agree on one plane.
    """
    layout = layout or FrameLayout()
    markers = detect_markers(image, layout)
    if len(markers) < min_markers:
        ids = ", ".join(map(str, sorted(markers))) or "none"
        raise InputError(f"marker frame not found: {len(markers)} of its {layout.count} ArUco markers detected "
                         f"(ids: {ids}), at least {min_markers} needed; keep the whole printed frame in view, "
                         "sharp and free of glare")
    obj = np.concatenate([layout.marker_corners()[i] for i in sorted(markers)])
    img = np.concatenate([markers[i] for i in sorted(markers)])
    threshold = max(2.0, 0.005 * max(np.shape(image)[:2]))
    h, inliers = cv2.findHomography(obj, img, cv2.RANSAC, threshold)
    if h is None or inliers is None or int(inliers.sum()) < 4 * min_markers:
        raise InputError(f"marker frame not found: the {len(markers)} detected markers do not lie on one "
                         "flat frame (is the paper creased or the photo distorted?)")
    keep = inliers.ravel().astype(bool)
    h, _ = cv2.findHomography(obj[keep], img[keep], 0)
    if h is None:
        raise InputError("marker frame not found: the homography fit failed on the detected corners")
    return h / h[2, 2]
