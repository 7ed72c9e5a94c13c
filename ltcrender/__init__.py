"""OpenCL rendering under a textured planar light: runtime, LTC tables, geometry and ops."""

from .geometry import CaptureSetup

__all__ = ["CaptureSetup"]
