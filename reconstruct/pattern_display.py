"""The learned pattern as a picture for a real screen, and where to put screen, camera and sample.

Orientation (CONVENTIONS section 4)
    Pattern row 0 is the screen's world ``+y`` edge and column 0 its ``-x`` edge *as seen from
    above through the screen* (the orientation of the maps). The display faces down onto the
    sample; a person looking at it from its front (from below, looking up, ``+z``) with the
    display's top edge at world ``+y`` has world ``-x`` on their right (right = forward x up
    = ``(0, 0, 1) x (0, 1, 0) = (-1, 0, 0)``). So the image shown on the display is the
    pattern **mirrored left-right** (rows unchanged): the display's left edge is the
    pattern's ``+x`` column, its right edge the pattern's column 0 (``-x``). The camera, on the
    screen's ``-x`` side with gap ``delta``, is therefore beside the display's **right** edge
    as the display's own image is oriented (:func:`display_frame` gives the world position of
    every display pixel, from which tests check both statements).

Letterbox
    The pattern is square and is the whole light of the model's :class:`CaptureSetup` (side
    ``l``). On a ``W x H`` pixel display it is scaled to ``min(W, H)`` pixels (bilinear when
    enlarging, area-averaged when shrinking), placed centred (or flush with the camera-side
    edge, ``align="camera"``) and surrounded by black. Lengths in the capture instructions are
    then in units of the lit square's side. When the black bars fall on the camera's side
    (a display wider than tall in this orientation) the camera cannot sit ``delta`` from the lit
    square if the bar is wider than ``delta``: use a portrait resolution (``H > W``), which puts
    the bars at the ``+-y`` ends, or ``align="camera"``.

Encoding
    The pattern's values are emitted radiance (linear). Displays turn code values into light
    through (about) the sRGB curve, so the PNG holds ``linear_to_srgb(pattern)`` as 8-bit
    codes, which a display at fixed brightness emits as radiance proportional to the pattern
    (the absolute scale is the model's ``intensity``, not calibrated here).
"""

from __future__ import annotations

import base64
import math
from dataclasses import dataclass

import cv2
import numpy as np
import torch

from ltcrender.geometry import CaptureSetup
from svbrdf_base.errors import InputError

from .encoding import linear_to_srgb

__all__ = ["ALIGNMENTS", "DisplayLayout", "layout", "display_image", "display_frame", "html_page", "png_size",
           "CapturePlan", "capture_plan"]

ALIGNMENTS = ("centre", "camera")


@dataclass(frozen=True)
class DisplayLayout:
    """Where the lit square sits on a ``width x height`` pixel display (display's own orientation)."""

    width: int
    height: int
    side: int  # the lit square's side in pixels
    left: int  # its first column
    top: int  # its first row

    @property
    def camera_side_bar(self) -> int:
        """Black pixels between the lit square and the display's right (camera-side) edge."""
        return self.width - self.left - self.side


def layout(width: int, height: int, align: str = "centre") -> DisplayLayout:
    """The letterbox of a square pattern on a ``width x height`` display (module doc)."""
    if width <= 0 or height <= 0:
        raise InputError(f"screen size: expected positive pixel counts, got {width}x{height}")
    if align not in ALIGNMENTS:
        raise ValueError(f"align: expected one of {ALIGNMENTS}, got {align!r}")
    side = min(width, height)
    left = (width - side) // 2 if align == "centre" else width - side  # "camera": flush right
    return DisplayLayout(width, height, side, left, (height - side) // 2)


def display_image(pattern: torch.Tensor, width: int, height: int, align: str = "centre") -> np.ndarray:
    """``[height, width, 3]`` uint8 sRGB codes of ``pattern [3, P, P]`` as shown on the display:
    scaled to the letterbox, mirrored left-right (module doc), black elsewhere."""
    if not isinstance(pattern, torch.Tensor) or pattern.dim() != 3 or pattern.shape[0] != 3:
        raise InputError(f"pattern: expected a [3, H, W] tensor, got {getattr(pattern, 'shape', type(pattern))}")
    if not torch.isfinite(pattern).all():
        raise InputError("pattern: contains NaN or infinite values")
    box = layout(width, height, align)
    p = np.ascontiguousarray(pattern.detach().float().clamp(0, 1).permute(1, 2, 0).numpy())
    interp = cv2.INTER_AREA if box.side < max(p.shape[:2]) else cv2.INTER_LINEAR
    scaled = cv2.resize(p, (box.side, box.side), interpolation=interp)
    codes = np.rint(linear_to_srgb(torch.from_numpy(np.clip(scaled, 0, 1))).numpy() * 255).astype(np.uint8)
    out = np.zeros((height, width, 3), np.uint8)
    # The mirror: seen from below, world -x is on the viewer's right (module doc).
    out[box.top:box.top + box.side, box.left:box.left + box.side] = codes[:, ::-1]
    return out


def display_frame(setup: CaptureSetup, width: int, height: int,
                  align: str = "centre") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World geometry of the display pixels: ``(centre_of_pixel_00, right, down)`` (3-vectors).

    Pixel ``(row a, column b)`` of the displayed image (its own orientation, row 0 at the top)
    has its centre at ``centre_of_pixel_00 + b * right + a * down``; ``right`` and ``down`` are
    one pixel long. The display's top is at world ``+y`` and the viewer faces it from the
    sample's side, so ``right = forward x up`` with ``forward = -light_normal``. The lit square
    covers the setup's screen (an untilted, unshifted setup is assumed for the display).
    """
    box = layout(width, height, align)
    pitch = setup.l / box.side
    up = np.array([0.0, 1.0, 0.0])
    forward = -setup.light_normal()  # from the viewer towards the display face
    right = np.cross(forward, up)
    down = -up
    # The lit square's centre is the setup's light centre; pixel (top + side/2, left + side/2).
    centre = setup.light_center()
    origin = centre - (box.left + box.side / 2 - 0.5) * pitch * right - (box.top + box.side / 2 - 0.5) * pitch * down
    return origin, right * pitch, down * pitch


def png_size(png: bytes) -> tuple[int, int]:
    """``(width, height)`` in pixels from a PNG's header."""
    if len(png) < 24 or png[:8] != b"\x89PNG\r\n\x1a\n" or png[12:16] != b"IHDR":
        raise ValueError("not a PNG file")
    return int.from_bytes(png[16:20], "big"), int.from_bytes(png[20:24], "big")


def html_page(png: bytes, title: str = "SVBRDF capture pattern") -> str:
    """One self-contained HTML page that shows ``png`` (embedded as a data URI) on black at its
    own pixel size: one image pixel per device pixel (CSS size = pixels / devicePixelRatio),
    centred and never scaled to the window, since the capture geometry is in units of the lit
    square's physical size. When the screen cannot show it so, a message over the pattern says
    why and what to do: the screen has another resolution, the display is turned, or the page is
    not full screen (browser bars hide part of it). A tap asks for full screen, then locks the
    orientation where the browser allows (``screen.orientation.lock``) and keeps the screen
    awake. ``window.patternLayout()`` returns what was drawn (for tests). A content-security
    policy forbids every network fetch."""
    width, height = png_size(png)
    data = base64.b64encode(png).decode("ascii")
    csp = "default-src 'none'; img-src data:; style-src 'unsafe-inline'; script-src 'unsafe-inline'"
    viewport = "width=device-width, initial-scale=1, maximum-scale=1, user-scalable=no, viewport-fit=cover"
    orientation = "landscape" if width > height else "portrait" if height > width else ""
    return f"""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta http-equiv="Content-Security-Policy" content="{csp}">
<meta name="viewport" content="{viewport}">
<meta name="apple-mobile-web-app-capable" content="yes">
<title>{title}</title>
<style>
html, body {{ margin: 0; padding: 0; width: 100%; height: 100%; background: #000; overflow: hidden; cursor: none; }}
#pattern {{ position: fixed; display: block; max-width: none; max-height: none; image-rendering: pixelated; }}
#problem {{ position: fixed; left: 50%; top: 50%; transform: translate(-50%, -50%); width: min(80vw, 36em);
  padding: 1em 1.2em; background: #b00000; color: #fff; font: 600 20px/1.35 sans-serif; text-align: center;
  border: 3px solid #fff; border-radius: 8px; cursor: default; }}
#problem[hidden] {{ display: none; }}
#problem small {{ display: block; margin-top: 0.6em; font-weight: 400; font-size: 16px; }}
</style>
</head>
<body>
<img id="pattern" alt="capture pattern" width="{width}" height="{height}" src="data:image/png;base64,{data}">
<div id="problem" role="alert" hidden></div>
<script>
var PLANNED_W = {width}, PLANNED_H = {height}, ORIENTATION = "{orientation}";
var state = {{}};

function near(a, b, dpr) {{ return Math.abs(a - b) <= Math.max(2, Math.ceil(dpr)); }}

function layout() {{
  var dpr = window.devicePixelRatio || 1;
  var img = document.getElementById("pattern");
  // One image pixel per device pixel, placed on whole device pixels: never scaled to the window.
  var vw = Math.round(window.innerWidth * dpr), vh = Math.round(window.innerHeight * dpr);
  var left = Math.round((vw - PLANNED_W) / 2), top = Math.round((vh - PLANNED_H) / 2);
  img.style.width = (PLANNED_W / dpr) + "px";
  img.style.height = (PLANNED_H / dpr) + "px";
  img.style.left = (left / dpr) + "px";
  img.style.top = (top / dpr) + "px";
  // iOS reports the screen in portrait whichever way the display is turned: compare both ways.
  var sw = Math.round(screen.width * dpr), sh = Math.round(screen.height * dpr);
  var sameScreen = (near(sw, PLANNED_W, dpr) && near(sh, PLANNED_H, dpr)) ||
                   (near(sw, PLANNED_H, dpr) && near(sh, PLANNED_W, dpr));
  var problem = "", hint = "";
  if (!sameScreen) {{
    problem = "This pattern was made for a " + PLANNED_W + " x " + PLANNED_H + " pixel screen; this screen has " +
              sw + " x " + sh + " pixels, so the lit square would not have its planned size.";
    hint = "Make the pattern for this screen: svbrdf-pattern --screen-px " + Math.max(sw, sh) + "x" +
           Math.min(sw, sh) + " or " + Math.min(sw, sh) + "x" + Math.max(sw, sh) + " (as the picture will be shown).";
  }} else if (ORIENTATION && (vw > vh ? "landscape" : "portrait") !== ORIENTATION && vw !== vh) {{
    problem = "Wrong orientation: turn the display to " + ORIENTATION + " (" + PLANNED_W + " x " + PLANNED_H +
              " pixels as shown).";
    hint = "Lock the screen's rotation, then tap for full screen.";
  }} else if (!near(vw, PLANNED_W, dpr) || !near(vh, PLANNED_H, dpr)) {{
    problem = "Not full screen: only " + vw + " x " + vh + " of the pattern's " + PLANNED_W + " x " + PLANNED_H +
              " pixels are visible.";
    hint = "Tap for full screen (or add the page to the home screen and open it from there).";
  }}
  var box = document.getElementById("problem");
  box.hidden = !problem;
  box.innerHTML = "";
  if (problem) {{
    box.appendChild(document.createTextNode(problem + " Do not take the photo."));
    var small = document.createElement("small");
    small.textContent = hint;
    box.appendChild(small);
  }}
  var rect = img.getBoundingClientRect();
  state = {{ planned: [PLANNED_W, PLANNED_H], drawn: [Math.round(rect.width * dpr), Math.round(rect.height * dpr)],
            origin: [Math.round(rect.left * dpr), Math.round(rect.top * dpr)], viewport: [vw, vh],
            screen: [sw, sh], devicePixelRatio: dpr, ok: !problem, problem: problem, hint: hint }};
  document.body.setAttribute("data-ok", problem ? "no" : "yes");
}}

function lockOrientation() {{
  var o = screen.orientation;
  if (!ORIENTATION || !o || !o.lock) return;
  var type = o.type && o.type.indexOf(ORIENTATION) === 0 ? o.type : ORIENTATION + "-primary";
  try {{ o.lock(type).catch(function () {{}}); }} catch (e) {{}}
}}

function goFullScreen() {{
  var el = document.documentElement;
  var request = el.requestFullscreen || el.webkitRequestFullscreen || el.msRequestFullscreen;
  if (request && !(document.fullscreenElement || document.webkitFullscreenElement)) {{
    try {{
      var done = request.call(el);
      if (done && done.then) done.then(lockOrientation, function () {{}});
    }} catch (e) {{}}
  }} else {{
    lockOrientation();
  }}
  if (navigator.wakeLock) {{ navigator.wakeLock.request("screen").catch(function () {{}}); }}
}}

window.patternLayout = function () {{ layout(); return state; }};
["resize", "orientationchange"].forEach(function (e) {{ window.addEventListener(e, layout); }});
["fullscreenchange", "webkitfullscreenchange"].forEach(function (e) {{ document.addEventListener(e, layout); }});
if (screen.orientation) screen.orientation.addEventListener("change", layout);
document.addEventListener("click", goFullScreen);
document.addEventListener("touchend", goFullScreen);
layout();
</script>
</body>
</html>
"""


@dataclass(frozen=True)
class CapturePlan:
    """The capture geometry in units of the lit square's side ``l`` (and in cm when known)."""

    layout: DisplayLayout
    h: float  # camera lens and screen above the sample
    delta: float  # gap from the camera's lens centre to the lit square's camera-side edge
    s: float  # the sample's side
    sample_offset: float  # sample centre, from the lit square's camera-side edge towards its centre
    camera_bar: float  # black bar between lit square and display edge on the camera side
    fov_deg: tuple[tuple[float, float], tuple[float, float]]  # camera angles that see the sample
    cm_per_l: float | None  # physical size of l, when the screen's width is known
    mirrored: bool = True

    def cm(self, value: float) -> float | None:
        return None if self.cm_per_l is None else value * self.cm_per_l


def capture_plan(setup: CaptureSetup, width: int, height: int, screen_cm: float | None = None,
                 align: str = "centre") -> CapturePlan:
    """Distances of the capture for ``setup`` on a ``width x height`` display.

    ``screen_cm`` is the physical width of the display's picture (its ``width`` pixels), giving
    lengths in cm. Raises InputError for a tilted or shifted setup (a display cannot be put
    in such a place on purpose) or a non-positive ``screen_cm``.
    """
    if any(setup.light_tilt) or any(setup.light_shift):
        raise InputError("model setup: has a screen tilt or shift; the display plan needs the nominal geometry")
    if screen_cm is not None and not (math.isfinite(screen_cm) and screen_cm > 0):
        raise InputError(f"--screen-cm: expected a positive length, got {screen_cm}")
    box = layout(width, height, align)
    l = setup.l  # noqa: E741 (the paper's name)
    near_edge = setup.camera_x + setup.delta  # the lit square's camera-side (-x) edge
    (h0, h1), (v0, v1) = setup.fov_range()
    return CapturePlan(
        layout=box, h=setup.h / l, delta=setup.delta / l, s=setup.s / l, sample_offset=(0.0 - near_edge) / l,
        camera_bar=box.camera_side_bar / box.side,
        fov_deg=((math.degrees(h0), math.degrees(h1)), (math.degrees(v0), math.degrees(v1))),
        cm_per_l=None if screen_cm is None else screen_cm * box.side / width,
    )
