"""OpenCL rendering under a textured planar light: runtime, LTC tables, geometry and ops."""

from .geometry import CaptureSetup
from .render import render

__all__ = ["CaptureSetup", "render"]
