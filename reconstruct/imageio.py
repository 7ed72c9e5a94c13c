"""Reading and writing images and named-channel EXR files, always atomically.

* :func:`read_image` reads JPEG, PNG, TIFF, EXR, HDR (and whatever else
  OpenImageIO reads) into a float32 ``[H, W, C]`` array (channels last, as
  image files store them; transpose for the ``[C, H, W]`` layout of
  CONVENTIONS section 2). Integer formats are scaled to ``[0, 1]``; EXIF
  orientation is applied. Any problem with the file raises
  :class:`svbrdf_base.errors.InputError` with one line naming the file.
* :func:`write_png`, :func:`write_exr` write atomically through
  :func:`atomic_write` (CONVENTIONS section 6): the data goes to a temporary
  file in the target's folder, which is renamed over the target only once it
  is complete; on any failure the temporary file is removed and the target is
  left as it was.
* :func:`read_exr` reads the named channels and string attributes written by
  :func:`write_exr` back exactly.

Note: the image libraries (libpng, OpenEXR) may print their own diagnostic
line on stderr for a damaged file before the :class:`InputError` is raised.
"""

from __future__ import annotations

import contextlib
import io
import os
import sys
import tempfile
import threading
from collections.abc import Iterator, Mapping

import numpy as np
import OpenEXR
import OpenImageIO as oiio
import torch

from svbrdf_base.errors import InputError
from svbrdf_base.fileio import atomic_write

from .encoding import srgb_to_linear

__all__ = [
    "atomic_write",
    "read_image",
    "read_camera_metadata",
    "write_png",
    "write_pixels",
    "write_exr",
    "read_exr",
    "EXR_RESERVED_ATTRIBUTES",
]

_FLOAT_BASETYPES = (oiio.BASETYPE.HALF, oiio.BASETYPE.FLOAT, oiio.BASETYPE.DOUBLE)

# Header attributes that OpenEXR manages itself; write_exr refuses them as metadata
# and read_exr never returns them.
EXR_RESERVED_ATTRIBUTES = frozenset(
    {
        "channels",
        "compression",
        "dataWindow",
        "displayWindow",
        "lineOrder",
        "pixelAspectRatio",
        "screenWindowCenter",
        "screenWindowWidth",
        "type",
        "tiles",
        "name",
        "version",
        "chunkCount",
    }
)

_EXR_COMPRESSION = {
    "none": OpenEXR.NO_COMPRESSION,
    "zip": OpenEXR.ZIP_COMPRESSION,
    "zips": OpenEXR.ZIPS_COMPRESSION,
    "piz": OpenEXR.PIZ_COMPRESSION,
    "rle": OpenEXR.RLE_COMPRESSION,
}


# --------------------------------------------------------------------------- atomic writes


# --------------------------------------------------------------------------- reading


def _one_line(message: str, limit: int = 200) -> str:
    """First distinct non-empty line of a library error message, shortened."""
    lines = [ln.strip() for ln in str(message).splitlines() if ln.strip()]
    text = lines[0] if lines else "unknown error"
    return text if len(text) <= limit else text[: limit - 3] + "..."


_CAPTURE_LOCK = threading.RLock()


@contextlib.contextmanager
def _native_output_captured(fds: tuple[int, ...] = (2,)) -> Iterator[dict[int, str]]:
    """Collect what C/C++ libraries print on the file descriptors ``fds`` during the block.

    libpng and OpenEXR print their own diagnostics for a damaged file (OpenEXR's
    Python binding even on stdout); the readers turn those into one
    :class:`InputError` line instead (CONVENTIONS section 6). After the block the
    dict maps each fd to the captured text; callers that do not raise re-emit
    it with :func:`_reemit`, so warnings about good files are not lost.
    """
    captured: dict[int, str] = {}
    streams = {1: sys.stdout, 2: sys.stderr}
    saved: dict[int, int] = {}
    with _CAPTURE_LOCK, contextlib.ExitStack() as stack:
        sinks = {}
        for fd in fds:
            try:
                if streams.get(fd) is not None:
                    streams[fd].flush()
                dup = os.dup(fd)
            except (OSError, ValueError, AttributeError):
                continue  # no usable descriptor: nothing to capture
            saved[fd] = dup
            sinks[fd] = stack.enter_context(tempfile.TemporaryFile())
            os.dup2(sinks[fd].fileno(), fd)
        # Python-level writes too (pybind11's py::print goes through sys.stdout).
        texts = {fd: io.StringIO() for fd in fds if fd in streams}
        if 1 in texts:
            stack.enter_context(contextlib.redirect_stdout(texts[1]))
        if 2 in texts:
            stack.enter_context(contextlib.redirect_stderr(texts[2]))
        try:
            yield captured
        finally:
            for fd, dup in saved.items():
                os.dup2(dup, fd)
                os.close(dup)
                sinks[fd].seek(0)
                captured[fd] = sinks[fd].read().decode("utf-8", errors="replace")
            for fd, text in texts.items():
                captured[fd] = captured.get(fd, "") + text.getvalue()


def _reemit(captured: dict[int, str]) -> None:
    for fd, stream in ((1, sys.stdout), (2, sys.stderr)):
        text = captured.get(fd, "")
        if text and stream is not None:
            stream.write(text)
            stream.flush()


def _library_detail(captured: dict[int, str], name: str) -> str:
    """The first captured library line, without a leading ``<file>:`` (stderr first)."""
    for line in (captured.get(2, "") + "\n" + captured.get(1, "")).splitlines():
        line = line.strip()
        for prefix in (name + ":", os.path.basename(name) + ":"):
            if line.startswith(prefix):
                line = line[len(prefix) :].strip()
        if line:
            return _one_line(line)
    return ""


def _check_file(path: str) -> None:
    """Raise InputError unless ``path`` is an existing, non-empty, readable regular file."""
    if not os.path.exists(path):
        raise InputError(f"{path}: no such file")
    if os.path.isdir(path):
        raise InputError(f"{path}: is a directory, not an image file")
    if not os.path.isfile(path):
        raise InputError(f"{path}: not a regular file")
    if not os.access(path, os.R_OK):
        raise InputError(f"{path}: permission denied")
    if os.path.getsize(path) == 0:
        raise InputError(f"{path}: empty file (0 bytes)")


def read_image(path: str | os.PathLike, linearize: bool = False) -> np.ndarray:
    """Read an image file as a float32 ``[H, W, C]`` array, EXIF orientation applied.

    Integer formats (8/16/32-bit) are scaled to ``[0, 1]``; float formats (EXR,
    HDR, float TIFF) are returned as stored. With ``linearize=True`` integer
    formats are taken as sRGB-encoded and decoded to linear (alpha, if the file
    has one, is left as is); float formats are taken as linear already and left
    untouched. PNG alpha is read unassociated (colour not premultiplied).

    Raises :class:`InputError` (one line naming the file) for a missing file, a
    directory, an empty, truncated, corrupt or unsupported file, or a zero-size image.
    """
    name = os.fspath(path)
    _check_file(name)
    with _native_output_captured((2,)) as noise:
        pixels, is_float, alpha, orientation = _read_pixels(name)
    _reemit(noise)
    if orientation != 1:
        pixels = _reorient(name, pixels, orientation)

    if linearize and not is_float:
        colour = [c for c in range(pixels.shape[2]) if c != alpha]
        lin = srgb_to_linear(torch.from_numpy(np.ascontiguousarray(pixels[..., colour]))).numpy()
        pixels = pixels.copy()
        pixels[..., colour] = lin
    return np.ascontiguousarray(pixels, dtype=np.float32)


# EXIF FocalPlaneResolutionUnit values (TIFF/EXIF: 2 inch, 3 centimetre, 4 mm, 5 micrometre).
_MM_PER_RESOLUTION_UNIT = {2: 25.4, 3: 10.0, 4: 1.0, 5: 1e-3}


def read_camera_metadata(path: str | os.PathLike) -> dict[str, float]:
    """The camera facts of an image's EXIF block that fix its field of view, as far as present.

    Returns a dict with ``width``, ``height`` (as displayed, after the EXIF orientation) and,
    when the file has them, ``focal_mm`` (Exif:FocalLength), ``focal_35mm``
    (Exif:FocalLengthIn35mmFilm) and ``sensor_width_mm`` (the sensor's extent along the
    displayed width, from Exif:FocalPlaneXResolution/YResolution and its unit). Raises
    :class:`InputError` as :func:`read_image` does.
    """
    name = os.fspath(path)
    _check_file(name)
    inp = oiio.ImageInput.open(name)
    if inp is None:
        raise InputError(f"{name}: not a readable image ({_one_line(oiio.geterror())})")
    try:
        spec = inp.spec()
        orientation = spec.get_int_attribute("Orientation", 1)
        width, height = spec.width, spec.height
        quarter_turn = orientation in (5, 6, 7, 8)  # EXIF orientations that swap the axes
        info: dict[str, float] = {"width": float(height if quarter_turn else width),
                                  "height": float(width if quarter_turn else height)}
        focal = spec.get_float_attribute("Exif:FocalLength", 0.0)
        if focal > 0:
            info["focal_mm"] = focal
        focal_35 = spec.get_float_attribute("Exif:FocalLengthIn35mmFilm", 0.0)
        if focal_35 > 0:
            info["focal_35mm"] = focal_35
        unit = _MM_PER_RESOLUTION_UNIT.get(spec.get_int_attribute("Exif:FocalPlaneResolutionUnit", 2))
        key = "Exif:FocalPlaneYResolution" if quarter_turn else "Exif:FocalPlaneXResolution"
        resolution = spec.get_float_attribute(key, 0.0)  # pixels per unit along the displayed width
        if unit and resolution > 0:
            info["sensor_width_mm"] = info["width"] / resolution * unit
    finally:
        inp.close()
    return info


def _read_pixels(name: str) -> tuple[np.ndarray, bool, int, int]:
    """(pixels [H, W, C] float32, is_float_format, alpha channel or -1, EXIF orientation)."""
    config = oiio.ImageSpec()
    config.attribute("oiio:UnassociatedAlpha", 1)
    try:
        inp = oiio.ImageInput.open(name, config)
    except Exception as exc:  # OIIO raises on some builds instead of returning None
        oiio.geterror()
        raise InputError(f"{name}: cannot read image ({_one_line(str(exc))})") from None
    if inp is None:
        detail = _one_line(oiio.geterror())
        raise InputError(f"{name}: not a readable image ({detail})")
    try:
        spec = inp.spec()
        if spec.width <= 0 or spec.height <= 0 or spec.nchannels <= 0:
            raise InputError(f"{name}: image has zero size ({spec.width}x{spec.height}x{spec.nchannels})")
        is_float = spec.format.basetype in _FLOAT_BASETYPES
        try:
            pixels = inp.read_image(0, 0, 0, spec.nchannels, oiio.FLOAT)
        except Exception as exc:
            inp.geterror()
            raise InputError(f"{name}: truncated or corrupt image ({_one_line(str(exc))})") from None
        # A truncated JPEG/PNG may come back as partial data with only the error flag set.
        if pixels is None or inp.has_error:
            detail = _one_line(inp.geterror() or oiio.geterror() or "read failed")
            raise InputError(f"{name}: truncated or corrupt image ({detail})")
        alpha = spec.alpha_channel
        orientation = spec.get_int_attribute("Orientation", 1)
    finally:
        inp.close()
        inp.geterror()

    pixels = np.asarray(pixels, dtype=np.float32).reshape(spec.height, spec.width, spec.nchannels)
    return pixels, is_float, alpha, orientation


def _reorient(name: str, pixels: np.ndarray, orientation: int) -> np.ndarray:
    """Apply an EXIF orientation (2..8) with ``ImageBufAlgo.reorient``."""
    h, w, c = pixels.shape
    spec = oiio.ImageSpec(w, h, c, oiio.FLOAT)
    spec.attribute("Orientation", int(orientation))
    buf = oiio.ImageBuf(spec)
    buf.set_pixels(oiio.ROI(), pixels)
    out = oiio.ImageBufAlgo.reorient(buf)
    if out.has_error:
        raise InputError(f"{name}: cannot apply EXIF orientation {orientation} ({_one_line(out.geterror())})")
    res = out.get_pixels(oiio.FLOAT)
    ospec = out.spec()
    return np.asarray(res, dtype=np.float32).reshape(ospec.height, ospec.width, ospec.nchannels)


# --------------------------------------------------------------------------- PNG


def write_png(path: str | os.PathLike, image: np.ndarray, bits: int = 8) -> None:
    """Write ``image`` (``[H, W, C]`` or ``[H, W]``, values in [0, 1]) as an 8- or 16-bit PNG.

    ``C`` is 1 (grey), 2 (grey + alpha), 3 (RGB, channel 0 red) or 4 (RGBA,
    unassociated alpha). Values are clamped to [0, 1] and rounded to the
    nearest code (``round(x * (2**bits - 1))``); no transfer function is
    applied, so encode first (e.g. ``encoding.linear_to_srgb``) if the file
    should be sRGB. The write is atomic.
    """
    if bits not in (8, 16):
        raise ValueError(f"bits: expected 8 or 16, got {bits!r}")
    arr = np.asarray(image)
    if arr.ndim == 2:
        arr = arr[:, :, None]
    if arr.ndim != 3 or arr.shape[2] not in (1, 2, 3, 4) or arr.shape[0] == 0 or arr.shape[1] == 0:
        raise ValueError(f"image: expected shape [H, W, C] with C in 1..4 and H, W > 0, got {arr.shape}")
    arr = arr.astype(np.float64)
    if not np.all(np.isfinite(arr)):
        raise InputError(f"image: contains NaN or infinite values (writing {os.fspath(path)})")
    maxval = (1 << bits) - 1
    dtype = np.uint8 if bits == 8 else np.uint16
    codes = np.ascontiguousarray(np.rint(np.clip(arr, 0.0, 1.0) * maxval).astype(dtype))
    h, w, c = codes.shape
    spec = oiio.ImageSpec(w, h, c, oiio.UINT8 if bits == 8 else oiio.UINT16)
    spec.attribute("oiio:UnassociatedAlpha", 1)  # write alpha and colour as given
    write_pixels(path, codes, spec)


def write_pixels(path: str | os.PathLike, pixels: np.ndarray, spec: oiio.ImageSpec) -> None:
    """Write ``pixels`` (``[H, W, C]``, already in ``spec``'s format) with OpenImageIO, atomically;
    the format comes from the file's extension, ``spec`` carries its attributes (EXIF, DPI ...).
    Raises OSError naming the file when the writer cannot be created, opened or written."""
    target = os.fspath(path)
    with atomic_write(target) as tmp:
        out = oiio.ImageOutput.create(tmp)
        if out is None:
            raise OSError(f"{target}: cannot create an image writer ({_one_line(oiio.geterror())})")
        try:
            if not out.open(tmp, spec):
                raise OSError(f"{target}: cannot open for writing ({_one_line(out.geterror())})")
            if not out.write_image(pixels):
                raise OSError(f"{target}: write failed ({_one_line(out.geterror())})")
        finally:
            out.close()
            err = out.geterror()
        if err:
            raise OSError(f"{target}: write failed ({_one_line(err)})")


# --------------------------------------------------------------------------- EXR


def write_exr(
    path: str | os.PathLike,
    channels: Mapping[str, np.ndarray],
    metadata: Mapping[str, str] | None = None,
    compression: str = "zip",
) -> None:
    """Write named float32 channels (each ``[H, W]``, all the same size) to a scanline EXR.

    ``metadata`` entries become string header attributes (names in
    :data:`EXR_RESERVED_ATTRIBUTES` are refused). ``compression`` is one of
    ``none, zip, zips, piz, rle`` (all lossless; default ``zip``), so
    :func:`read_exr` returns the values bit-exactly. The write is atomic.
    """
    target = os.fspath(path)
    if not channels:
        raise ValueError("channels: at least one channel is needed")
    if compression not in _EXR_COMPRESSION:
        raise ValueError(f"compression: expected one of {sorted(_EXR_COMPRESSION)}, got {compression!r}")
    arrays: dict[str, np.ndarray] = {}
    shape = None
    for key, value in channels.items():
        if not isinstance(key, str) or not key:
            raise ValueError(f"channels: channel names must be non-empty strings, got {key!r}")
        arr = np.asarray(value)
        if arr.ndim != 2 or 0 in arr.shape:
            raise ValueError(f"channels[{key!r}]: expected a non-empty [H, W] array, got shape {arr.shape}")
        if shape is None:
            shape = arr.shape
        elif arr.shape != shape:
            raise ValueError(f"channels[{key!r}]: shape {arr.shape} differs from the other channels {shape}")
        # OpenEXR silently writes garbage for non-contiguous arrays: always copy to C order.
        arrays[key] = np.ascontiguousarray(arr, dtype=np.float32)
    header: dict[str, object] = {}
    for key, value in (metadata or {}).items():
        if not isinstance(key, str) or not key:
            raise ValueError(f"metadata: attribute names must be non-empty strings, got {key!r}")
        if key in EXR_RESERVED_ATTRIBUTES:
            raise ValueError(f"metadata[{key!r}]: reserved EXR header attribute")
        if not isinstance(value, str):
            raise ValueError(f"metadata[{key!r}]: expected a string value, got {type(value).__name__}")
        header[key] = value
    header["compression"] = _EXR_COMPRESSION[compression]
    header["type"] = OpenEXR.scanlineimage
    with atomic_write(target) as tmp:
        # OpenEXR.File replaces the dict's values by Channel objects: give it a copy.
        with OpenEXR.File(header, dict(arrays)) as exr:
            exr.write(tmp)


def read_exr(path: str | os.PathLike) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    """Read an EXR's named channels and its string header attributes.

    Returns ``(channels, metadata)``: ``channels`` maps each channel name to a
    float32 ``[H, W]`` array (half channels are widened exactly; uint channels
    are converted), in the file's order (OpenEXR sorts names alphabetically);
    ``metadata`` holds the header attributes whose values are strings. Only the
    first part of a multi-part file is read. Problems raise :class:`InputError`.
    """
    name = os.fspath(path)
    _check_file(name)
    noise: dict[int, str] = {}
    try:
        with _native_output_captured((1, 2)) as noise, OpenEXR.File(name, separate_channels=True) as exr:
            # Copy everything out inside the block: the File's dicts are cleared on exit.
            metadata = {
                str(k): str(v)
                for k, v in exr.header().items()
                if isinstance(v, str) and k not in EXR_RESERVED_ATTRIBUTES
            }
            channels = {
                str(key): np.array(ch.pixels, dtype=np.float32, order="C", copy=True)
                for key, ch in exr.channels().items()
            }
    except InputError:
        raise
    except Exception as exc:
        detail = _library_detail(noise, name) or _one_line(str(exc))
        raise InputError(f"{name}: not a readable EXR file, truncated or corrupt ({detail})") from None
    _reemit(noise)
    if not channels:
        raise InputError(f"{name}: EXR file has no channels")
    for key, arr in channels.items():
        if arr.ndim != 2:
            raise InputError(f"{name}: channel {key!r} is not a 2-D image (shape {arr.shape})")
    return channels, metadata
