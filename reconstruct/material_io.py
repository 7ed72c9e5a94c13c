"""A material on disk: a folder of four PNG maps plus ``maps.exr`` (CONVENTIONS section 2).

File contract (part of the product; keep it stable):

``normal.png``
    RGB, ``n * 0.5 + 0.5`` of the unit normal (tangent space = world x, y, z,
    "+y up"), red = x.
``diffuse.png``
    RGB, sRGB-encoded linear diffuse albedo ``k_d``.
``roughness.png``
    **single-channel grey**, roughness ``r`` stored linearly (perceptual
    roughness, ``alpha = r^2``; no sRGB curve). The loader also accepts a grey
    image stored as 3 (or 4, alpha ignored) equal channels, or grey + alpha.
``specular.png``
    RGB, sRGB-encoded linear specular albedo ``k_s`` (Schlick F0).

The PNGs are 16-bit by default (8-bit on request), values rounded to the
nearest code. Colour PNGs may also be read as RGBA, the alpha being ignored.

``maps.exr``
    all 10 channels as linear float32, lossless ZIP compression, scanline,
    with the channel names of :data:`EXR_CHANNELS`, in SVBRDF channel order::

        normal.X normal.Y normal.Z  diffuse.R diffuse.G diffuse.B
        roughness.Y  specular.R specular.G specular.B

    (OpenEXR itself stores channels sorted by name; the loader restores the
    order by name.) The header carries the string attribute
    ``reconstruct:layout`` describing this layout, plus any metadata given to
    :func:`save_material`.

:func:`load_material` reads ``maps.exr`` back bit-exactly and the PNGs back
to within their quantisation (decoded with :func:`encoding.decode_svbrdf`,
normals renormalised).
"""

from __future__ import annotations

import os
from collections.abc import Mapping

import numpy as np
import torch

from svbrdf_base.errors import InputError

from .encoding import DIFFUSE, NORMAL, ROUGHNESS, SPECULAR, SVBRDF_CHANNELS, decode_svbrdf, encode_svbrdf
from .imageio import read_exr, read_image, write_exr, write_png

__all__ = [
    "EXR_CHANNELS",
    "EXR_FILE",
    "PNG_FILES",
    "LAYOUT_ATTRIBUTE",
    "save_material",
    "load_material",
    "material_files",
]

EXR_FILE = "maps.exr"
# Map name -> file name, in SVBRDF channel order.
PNG_FILES = {
    "normal": "normal.png",
    "diffuse": "diffuse.png",
    "roughness": "roughness.png",
    "specular": "specular.png",
}
# The EXR channel name of each SVBRDF channel, index i = SVBRDF channel i.
EXR_CHANNELS = (
    "normal.X",
    "normal.Y",
    "normal.Z",
    "diffuse.R",
    "diffuse.G",
    "diffuse.B",
    "roughness.Y",
    "specular.R",
    "specular.G",
    "specular.B",
)
LAYOUT_ATTRIBUTE = "reconstruct:layout"
_LAYOUT = (
    "SVBRDF v1: normal.XYZ unit normal (tangent = world x,y,z, +y up); diffuse.RGB linear k_d; "
    "roughness.Y perceptual r (alpha = r^2); specular.RGB linear k_s (Schlick F0)"
)
_SLICES = {"normal": NORMAL, "diffuse": DIFFUSE, "roughness": ROUGHNESS, "specular": SPECULAR}

assert len(EXR_CHANNELS) == SVBRDF_CHANNELS


def material_files(folder: str | os.PathLike) -> list[str]:
    """The paths :func:`save_material` writes in ``folder`` (PNGs in channel order, then the EXR)."""
    base = os.fspath(folder)
    return [os.path.join(base, name) for name in PNG_FILES.values()] + [os.path.join(base, EXR_FILE)]


def _check_svbrdf(svbrdf: torch.Tensor) -> torch.Tensor:
    if isinstance(svbrdf, np.ndarray):
        svbrdf = torch.from_numpy(svbrdf)
    if not isinstance(svbrdf, torch.Tensor):
        raise InputError(f"svbrdf: expected a torch.Tensor [10, H, W], got {type(svbrdf).__name__}")
    if (
        svbrdf.dim() != 3
        or svbrdf.shape[0] != SVBRDF_CHANNELS
        or svbrdf.shape[1] == 0
        or svbrdf.shape[2] == 0
    ):
        raise InputError(f"svbrdf: expected shape [10, H, W] with H, W > 0, got {tuple(svbrdf.shape)}")
    if not svbrdf.is_floating_point():
        raise InputError(f"svbrdf: expected a floating-point tensor, got {svbrdf.dtype}")
    svbrdf = svbrdf.detach().to(device="cpu", dtype=torch.float32)
    bad = ~torch.isfinite(svbrdf)
    if bool(bad.any()):
        channel = int(bad.flatten(1).any(dim=1).nonzero()[0])
        raise InputError(
            f"svbrdf: contains {int(bad.sum())} NaN or infinite value(s) (first in channel {channel} "
            f"{EXR_CHANNELS[channel]})"
        )
    return svbrdf


def save_material(
    folder: str | os.PathLike,
    svbrdf: torch.Tensor,
    bits: int = 16,
    metadata: Mapping[str, str] | None = None,
) -> list[str]:
    """Write ``svbrdf`` (``[10, H, W]``) as a material folder; returns the paths written.

    Writes ``normal.png``, ``diffuse.png``, ``roughness.png`` (single-channel
    grey), ``specular.png`` (``bits`` = 8 or 16) and ``maps.exr`` (float32, named
    channels :data:`EXR_CHANNELS`, ``metadata`` as string header attributes).
    The folder is created if needed; each file is written atomically. NaN or
    infinite values, a wrong shape or a non-tensor raise :class:`InputError`
    naming ``svbrdf``; ``bits`` other than 8/16 raises ``ValueError``.
    """
    if bits not in (8, 16):
        raise ValueError(f"bits: expected 8 or 16, got {bits!r}")
    svbrdf = _check_svbrdf(svbrdf)
    base = os.fspath(folder)
    if os.path.exists(base) and not os.path.isdir(base):
        raise InputError(f"{base}: exists and is not a folder")
    os.makedirs(base, exist_ok=True)

    encoded = encode_svbrdf(svbrdf).numpy()  # [10, H, W] in [0, 1]
    written = []
    for name, filename in PNG_FILES.items():
        path = os.path.join(base, filename)
        write_png(path, np.transpose(encoded[_SLICES[name]], (1, 2, 0)), bits=bits)
        written.append(path)

    data = svbrdf.numpy()
    channels = {EXR_CHANNELS[i]: data[i] for i in range(SVBRDF_CHANNELS)}
    header = {LAYOUT_ATTRIBUTE: _LAYOUT}
    header.update(dict(metadata or {}))
    exr_path = os.path.join(base, EXR_FILE)
    write_exr(exr_path, channels, header, compression="zip")
    written.append(exr_path)
    return written


def _load_exr(base: str) -> torch.Tensor:
    path = os.path.join(base, EXR_FILE)
    channels, _ = read_exr(path)
    missing = [c for c in EXR_CHANNELS if c not in channels]
    if missing:
        raise InputError(f"{path}: missing channel(s) {', '.join(missing)} (has {', '.join(channels)})")
    shape = channels[EXR_CHANNELS[0]].shape
    for c in EXR_CHANNELS:
        if channels[c].shape != shape:  # only with subsampled channels: one data window per part
            raise InputError(f"{path}: channel {c} is {channels[c].shape}, {EXR_CHANNELS[0]} is {shape}")
    data = np.stack([channels[c] for c in EXR_CHANNELS])
    if not np.all(np.isfinite(data)):
        raise InputError(f"{path}: contains NaN or infinite values")
    return torch.from_numpy(np.ascontiguousarray(data, dtype=np.float32))


def _map_channels(path: str, name: str, image: np.ndarray) -> np.ndarray:
    """Select the map's channels from a read PNG (``[H, W, C]``) or raise InputError."""
    c = image.shape[2]
    if name == "roughness":
        if c in (1, 2):  # grey, grey + alpha
            return image[:, :, :1]
        if c in (3, 4):
            rgb = image[:, :, :3]
            if np.array_equal(rgb[:, :, 0], rgb[:, :, 1]) and np.array_equal(rgb[:, :, 0], rgb[:, :, 2]):
                return image[:, :, :1]
            raise InputError(f"{path}: roughness must be a grey image, got {c} channels that differ")
        raise InputError(f"{path}: expected 1 channel (grey), got {c}")
    if c in (3, 4):  # RGB, RGBA (alpha ignored)
        return image[:, :, :3]
    raise InputError(f"{path}: expected 3 channels (RGB), got {c}")


def _load_png(base: str) -> torch.Tensor:
    parts = []
    ref_path, ref_size = None, None
    for name, filename in PNG_FILES.items():
        path = os.path.join(base, filename)
        image = _map_channels(path, name, read_image(path))
        size = image.shape[:2]
        if ref_size is None:
            ref_path, ref_size = path, size
        elif size != ref_size:
            raise InputError(
                f"{path}: size {size[1]}x{size[0]} differs from {os.path.basename(ref_path)} "
                f"({ref_size[1]}x{ref_size[0]})"
            )
        parts.append(np.transpose(image, (2, 0, 1)))
    encoded = torch.from_numpy(np.ascontiguousarray(np.concatenate(parts, axis=0), dtype=np.float32))
    return decode_svbrdf(encoded)


def load_material(folder: str | os.PathLike, source: str = "auto") -> torch.Tensor:
    """Read a material folder back as a float32 ``[10, H, W]`` tensor.

    ``source="exr"`` reads ``maps.exr`` (bit-exact), ``"png"`` the four PNGs
    (to within their quantisation; normals renormalised), ``"auto"`` (default)
    ``maps.exr`` if it exists and the PNGs otherwise. Missing files, maps of
    different sizes, wrong channel counts, missing EXR channels or NaN values
    raise :class:`InputError` naming the file.
    """
    if source not in ("auto", "exr", "png"):
        raise ValueError(f"source: expected 'auto', 'exr' or 'png', got {source!r}")
    base = os.fspath(folder)
    if not os.path.exists(base):
        raise InputError(f"{base}: no such material folder")
    if not os.path.isdir(base):
        raise InputError(f"{base}: not a folder (a material is a folder of maps)")
    if source == "auto":
        source = "exr" if os.path.exists(os.path.join(base, EXR_FILE)) else "png"
    if source == "exr":
        return _load_exr(base)
    return _load_png(base)
