"""The pictures of ``svbrdf-run`` that need the renderer: the re-render of the predicted maps
under the model's pattern and setup, and the material under three point lights. The only module of
the outputs that renders, so the only one that needs OpenCL (reconstruct.outputs writes the files).

The relighting lights (:func:`relight_lights`): grazing from the left (world ``-x``, 20 degrees
above the sample's plane, shows the normals), from the top (world ``+y``, 45 degrees) and overhead
(above the sample's centre, at the camera's height, a little beside the camera: its highlight falls
inside the sample). Each light's intensity gives an irradiance of ``0.8 pi`` at the sample's
centre, so at exposure 1 a flat white Lambertian surface there shows 0.8: the panels show albedo
times falloff.
"""

from __future__ import annotations

import numpy as np
import torch

from ltcrender.exact import render_point_light
from ltcrender.geometry import CaptureSetup
from ltcrender.render import render

from .outputs import Renders, check_maps

__all__ = ["RELIT_IRRADIANCE", "relight_lights", "relit", "render_pictures"]

RELIT_IRRADIANCE = 0.8 * np.pi  # at the sample's centre, for every relighting light
RELIT_NOTE = f"relit: exposure 1 (white = {RELIT_IRRADIANCE / np.pi:g})"


def relight_lights(setup: CaptureSetup) -> list[tuple[str, np.ndarray, float]]:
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


def relit(svbrdf: torch.Tensor, setup: CaptureSetup) -> list[tuple[str, torch.Tensor]]:
    """``(label, [1, 3, H, W] linear radiance)`` of ``svbrdf`` under each of :func:`relight_lights`."""
    return [(label, render_point_light(svbrdf, pos, intensity, setup))
            for label, pos, intensity in relight_lights(setup)]


def render_pictures(svbrdf: torch.Tensor, model, method: str = "ltc") -> Renders:
    """The re-render (by ``method``, ``"ltc"`` or ``"exact"``) and the relit views of ``svbrdf
    [1, 10, S, S]`` for reconstruct.outputs.write_files; ``model`` gives the pattern and setup."""
    svbrdf = check_maps(svbrdf)
    rerender = render(svbrdf, model.pattern, model.setup, method=method)[0]
    return Renders(rerender, method, relit(svbrdf, model.setup), (RELIT_NOTE,))
