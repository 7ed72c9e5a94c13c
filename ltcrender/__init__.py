"""OpenCL rendering under a textured planar light: runtime, LTC tables, geometry and ops.

What users need, at the top level: :func:`render` (the online renderer and the exact reference),
:class:`CaptureSetup` (the capture geometry), :class:`LTCOptions` (the online renderer's choices),
:class:`LTCTable` (LTC tables: load, look up, save), :func:`render_exact` and
:func:`render_point_light` (the references), and the input checks every op applies.
"""

from .checks import check_pattern, check_svbrdf
from .exact import render_exact, render_point_light
from .geometry import CaptureSetup
from .ltc import LTCOptions
from .render import render
from .tables import LTCTable

__all__ = ["CaptureSetup", "LTCOptions", "LTCTable", "check_pattern", "check_svbrdf", "render", "render_exact",
           "render_point_light"]
