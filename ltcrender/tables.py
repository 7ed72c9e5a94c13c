"""LTC tables: the file format, loading with checks, and the lookup the kernels also do.

A table holds, at the corners of an ``N x N`` grid over roughness ``r`` (rows) and
``u = sqrt(1 - cos theta_v)`` (columns), both on [0, 1]:

* ``m_inv``: the inverse LTC matrix in the local frame (normal +z, view in the xz-plane with
  positive x), of the form ``[[a, 0, b], [0, 1, 0], [c, 0, d]]``: normalised so that its
  middle entry is 1 (an LTC is invariant to the scale of its matrix);
* ``norm``: the specular lobe's directional albedo with F = 1;
* ``fresnel``: ``integral f cos (1 - v.h)^5``;
* ``fit_error``: the relative L1 distance between lobe and LTC after the fit.

Lookup is bilinear in (r, u) on the grid corners, on each stored entry, clamped at the edges
(``kernels/ltc_table.h`` does the same). Files are OpenEXR (one pixel per cell, named
channels, string attributes) or ``.npz``; both carry the metadata below and loading checks it.
"""

from __future__ import annotations

import importlib.resources
import json
import os
import tokenize
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from svbrdf_base.errors import InputError
from svbrdf_base.fileio import atomic_write

from .kernel_interface import TABLE_STRIDE

FORMAT = "ltc-table/1"
BRDF = "cook-torrance-ggx-schlick"
MASKINGS = ("height-correlated", "uncorrelated", "schlick-ggx")
AXES = "rows: roughness r in [0,1]; columns: sqrt(1 - cos theta_v) in [0,1]; samples at cell corners"
NORMALISATION = "m_inv[1][1] = 1"
CHANNELS = ("m_inv.00", "m_inv.02", "m_inv.20", "m_inv.22", "norm", "fresnel", "fit_error")
DEFAULT_TABLE = "ltc_ggx_height_correlated_64.exr"


@dataclass
class LTCTable:
    """An LTC table (see the module docstring for the meaning of each array)."""

    m_inv: np.ndarray  # [N, N, 3, 3]
    norm: np.ndarray  # [N, N]
    fresnel: np.ndarray  # [N, N]
    fit_error: np.ndarray  # [N, N]
    masking: str = "height-correlated"
    metadata: dict[str, str] = field(default_factory=dict)
    # precision -> (packed bytes, device buffer): see device_buffer
    _device_buffers: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    @property
    def size(self) -> int:
        return self.norm.shape[0]

    # ---------------------------------------------------------------- lookup
    def lookup(self, roughness, cos_theta) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(m_inv [..., 3, 3], norm [...], fresnel [...])`` at (roughness, cos theta_v).

        Bilinear on the grid corners in (r, sqrt(1 - cos theta)), clamped to the table.
        """
        r = np.clip(np.asarray(roughness, np.float64), 0.0, 1.0)
        u = np.sqrt(np.clip(1.0 - np.asarray(cos_theta, np.float64), 0.0, 1.0))
        r, u = np.broadcast_arrays(r, u)
        packed = self.packed().reshape(self.size, self.size, TABLE_STRIDE).astype(np.float64)
        fr, fu = r * (self.size - 1), u * (self.size - 1)
        i0 = np.minimum(np.floor(fr).astype(int), self.size - 2)
        j0 = np.minimum(np.floor(fu).astype(int), self.size - 2)
        tr, tu = (fr - i0)[..., None], (fu - j0)[..., None]
        value = ((1 - tr) * (1 - tu) * packed[i0, j0] + (1 - tr) * tu * packed[i0, j0 + 1]
                 + tr * (1 - tu) * packed[i0 + 1, j0] + tr * tu * packed[i0 + 1, j0 + 1])
        m = np.zeros(r.shape + (3, 3))
        m[..., 0, 0], m[..., 0, 2], m[..., 2, 0], m[..., 2, 2] = (value[..., k] for k in range(4))
        m[..., 1, 1] = 1.0
        return m, value[..., 4], value[..., 5]

    def packed(self) -> np.ndarray:
        """The table as the kernels read it: float32 ``[N * N, TABLE_STRIDE]``, row-major in (r, u)."""
        m = self.m_inv
        cols = [m[..., 0, 0], m[..., 0, 2], m[..., 2, 0], m[..., 2, 2], self.norm, self.fresnel]
        return np.stack(cols, -1).reshape(-1, TABLE_STRIDE).astype(np.float32)

    def device_buffer(self, precision: str = "float"):
        """:meth:`packed` on the OpenCL device in the kernels' ``real`` type: a device-owned copy,
        made once per precision and again only when the table's values have changed."""
        from . import runtime

        packed = self.packed().astype(runtime.real_dtype(precision))
        key = packed.tobytes()
        cached = self._device_buffers.get(precision)
        if cached is None or cached[0] != key:
            cached = self._device_buffers[precision] = (key, runtime.to_device(packed))
        return cached[1]

    # ---------------------------------------------------------------- files
    def save(self, path: str | os.PathLike) -> None:
        """Write the table atomically as ``.exr`` or ``.npz`` (by the file's extension)."""
        path = Path(path)
        meta = self._full_metadata()
        channels = dict(zip(CHANNELS, self._channel_arrays(), strict=True))
        if path.suffix.lower() not in (".exr", ".npz"):
            raise InputError(f"{path}: table files must end in .exr or .npz")
        with atomic_write(path) as tmp:
            if path.suffix.lower() == ".exr":
                _write_exr(Path(tmp), channels, meta)
            else:
                with open(tmp, "wb") as f:
                    np.savez(f, metadata=json.dumps(meta), **channels)

    @classmethod
    def load(cls, path: str | os.PathLike | None = None, masking: str | None = None) -> LTCTable:
        """Read a table; ``None`` loads the one shipped with the package.

        Checks the format, BRDF, size and channels, and ``masking`` when given; raises
        :class:`InputError` naming the file otherwise.
        """
        if path is None:
            ref = importlib.resources.files("ltcrender") / "data" / DEFAULT_TABLE
            with importlib.resources.as_file(ref) as real:
                return cls.load(real, masking)
        path = Path(path)
        if not path.is_file():
            raise InputError(f"{path}: no such table file")
        npz = path.suffix.lower() == ".npz"
        bad_file = NPZ_ERRORS if npz else EXR_ERRORS
        try:
            channels, meta = _read_npz(path) if npz else _read_exr(path)
        except InputError:  # already names the file and the fault
            raise
        except bad_file as exc:
            detail = str(exc).strip().splitlines()[0][:160] if str(exc).strip() else type(exc).__name__
            raise InputError(f"{path}: not a readable LTC table ({detail})") from exc
        return cls._from_parts(path, channels, meta, masking)

    @classmethod
    def _from_parts(cls, path, channels, meta, masking) -> LTCTable:
        if not isinstance(meta, dict):
            raise InputError(f"{path}: table metadata is not a JSON object")
        if meta.get("ltc_format") != FORMAT:
            raise InputError(f"{path}: not an LTC table of format {FORMAT} (ltc_format={meta.get('ltc_format')!r})")
        if meta.get("ltc_brdf") != BRDF:
            raise InputError(f"{path}: table fitted for BRDF {meta.get('ltc_brdf')!r}, expected {BRDF!r}")
        file_masking = meta.get("ltc_masking")
        if file_masking not in MASKINGS:
            raise InputError(f"{path}: unknown masking term {file_masking!r}")
        if masking is not None and file_masking != masking:
            raise InputError(f"{path}: table fitted with masking {file_masking!r}, expected {masking!r}")
        missing = [c for c in CHANNELS if c not in channels]
        if missing:
            raise InputError(f"{path}: missing channels {', '.join(missing)}")
        try:
            size = int(meta.get("ltc_size", -1))
        except (TypeError, ValueError):
            raise InputError(f"{path}: ltc_size={meta.get('ltc_size')!r} is not an integer") from None
        shapes = {c: channels[c].shape for c in CHANNELS}
        if any(s != (size, size) for s in shapes.values()) or size < 2:
            raise InputError(f"{path}: channel sizes {set(shapes.values())} do not match ltc_size={size}")
        if not all(np.isfinite(channels[c]).all() for c in CHANNELS):
            raise InputError(f"{path}: table contains NaN or infinite values")
        m = np.zeros((size, size, 3, 3), np.float32)
        m[..., 0, 0], m[..., 0, 2] = channels["m_inv.00"], channels["m_inv.02"]
        m[..., 2, 0], m[..., 2, 2] = channels["m_inv.20"], channels["m_inv.22"]
        m[..., 1, 1] = 1.0
        return cls(m, channels["norm"], channels["fresnel"], channels["fit_error"], file_masking, meta)

    def _channel_arrays(self):
        m = self.m_inv
        return [np.ascontiguousarray(a, np.float32) for a in
                (m[..., 0, 0], m[..., 0, 2], m[..., 2, 0], m[..., 2, 2], self.norm, self.fresnel, self.fit_error)]

    def _full_metadata(self) -> dict[str, str]:
        meta = {k: str(v) for k, v in self.metadata.items()}
        meta.update({
            "ltc_format": FORMAT, "ltc_brdf": BRDF, "ltc_masking": self.masking,
            "ltc_size": str(self.size), "ltc_axes": AXES, "ltc_normalisation": NORMALISATION,
            "ltc_fit_error_mean": f"{float(np.mean(self.fit_error)):.6g}",
            "ltc_fit_error_max": f"{float(np.max(self.fit_error)):.6g}",
        })
        return meta


def _write_exr(path: Path, channels: dict[str, np.ndarray], meta: dict[str, str]) -> None:
    import OpenEXR

    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage, **meta}
    with OpenEXR.File(header, {k: np.ascontiguousarray(v) for k, v in channels.items()}) as f:
        f.write(str(path))


# What a damaged or foreign file raises while it is decoded (found by feeding the readers
# truncated, overwritten and random files): anything else is a bug and propagates.
# zipfile, numpy's .npy header parser (tokenize) and json (ValueError) for .npz:
NPZ_ERRORS = (OSError, EOFError, ValueError, zipfile.BadZipFile, tokenize.TokenError)
# OpenEXR: RuntimeError when it cannot open a file, ValueError when it finds no image part in it.
EXR_ERRORS = (OSError, RuntimeError, ValueError)


def _read_npz(path: Path) -> tuple[dict[str, np.ndarray], object]:
    data = np.load(path, allow_pickle=False)
    if not isinstance(data, np.lib.npyio.NpzFile):  # a single .npy array
        raise InputError(f"{path}: a .npy array, not an .npz archive of table channels")
    with data:
        if "metadata" not in data:
            raise InputError(f"{path}: no table metadata in the .npz file")
        meta = json.loads(str(data["metadata"]))
        channels = {k: np.asarray(data[k], np.float32) for k in CHANNELS if k in data}
    return channels, meta


def _read_exr(path: Path) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    import OpenEXR

    with OpenEXR.File(str(path)) as f:
        header = {k: v for k, v in f.header().items() if isinstance(v, str)}
        channels = {k: np.array(v.pixels, np.float32) for k, v in f.channels().items()}
    return channels, header
