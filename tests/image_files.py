"""Writing small test images with chosen metadata (EXIF, orientation) through the project's writer."""

import numpy as np
import OpenImageIO as oiio

from reconstruct.imageio import write_pixels


def write_image(path, pixels: np.ndarray, attributes: dict | None = None) -> None:
    """``pixels`` ``[H, W, C]`` uint8 or float32 to ``path`` (format by extension) with ``attributes``."""
    h, w, c = pixels.shape
    spec = oiio.ImageSpec(w, h, c, oiio.UINT8 if pixels.dtype == np.uint8 else oiio.FLOAT)
    for key, value in (attributes or {}).items():
        spec.attribute(key, value)
    write_pixels(path, np.ascontiguousarray(pixels), spec)
