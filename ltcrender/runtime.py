"""OpenCL runtime: device choice, program build cache, buffers over host memory.

The device is chosen once per process: ``LTCRENDER_DEVICE="platform substring[:device index]"``
overrides; otherwise a PoCL platform is preferred, then any CPU, then anything. Programs are
built once per (source, precision) and cached. ``precision="double"`` builds the same kernel
source with ``real`` = ``double`` for gradient and precision checks.
"""

from __future__ import annotations

import functools
import importlib.util
import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import DeviceError

DEVICE_ENV = "LTCRENDER_DEVICE"
INSTALL_HINT = (
    "no OpenCL platform found; install one: `apt-get install pocl-opencl-icd` (Debian/Ubuntu) "
    "or `pip install 'planar-svbrdf[pocl]'` (or `pip install '.[pocl]'` in the source tree)"
)
_INCLUDE = re.compile(r'^\s*#\s*include\s+"([^"]+)"\s*$', re.MULTILINE)
# Work-group size used for every 1-D launch; global sizes are padded up to a multiple of it
# (PoCL 3.1 has no non-uniform work-groups).
LOCAL_SIZE = 64


def _cl():
    try:
        import pyopencl as cl
    except ImportError as exc:  # pragma: no cover - pyopencl is a hard dependency
        raise DeviceError(f"pyopencl is not importable ({exc}); {INSTALL_HINT}") from exc
    return cl


@dataclass(frozen=True)
class Runtime:
    """The process-wide OpenCL context, queue and device facts."""

    context: object
    queue: object
    device: object
    has_double: bool
    host_unified: bool

    @property
    def description(self) -> str:
        return f"{self.device.platform.name.strip()} / {self.device.name.strip()}"


def _pick_device(cl):
    try:
        platforms = cl.get_platforms()
    except cl.LogicError:
        platforms = []
    candidates = []
    for p in platforms:
        try:
            candidates += [(p, d) for d in p.get_devices()]
        except cl.LogicError:
            continue
    if not candidates:
        raise DeviceError(INSTALL_HINT)
    wanted = os.environ.get(DEVICE_ENV)
    if wanted:
        name, _, index = wanted.partition(":")
        matches = [(p, d) for p, d in candidates if name.lower() in f"{p.name} {p.version} {d.name}".lower()]
        if not matches:
            found = "; ".join(f"{p.name.strip()} / {d.name.strip()}" for p, d in candidates)
            raise DeviceError(f"{DEVICE_ENV}={wanted!r} matches no OpenCL device (found: {found})")
        return matches[int(index) if index else 0][1]

    def rank(pd):
        p, d = pd
        return ("portable computing language" not in p.name.lower(), not (d.type & cl.device_type.CPU))

    return sorted(candidates, key=rank)[0][1]


@functools.cache
def get_runtime() -> Runtime:
    """The process-wide runtime (created on first use)."""
    cl = _cl()
    device = _pick_device(cl)
    context = cl.Context([device])
    queue = cl.CommandQueue(context)
    has_double = "cl_khr_fp64" in device.extensions or device.double_fp_config != 0
    return Runtime(context, queue, device, has_double, bool(device.host_unified_memory))


@functools.cache
def kernels_dir() -> Path:
    """The folder of the OpenCL sources (the ``kernels`` namespace package: C files only)."""
    spec = importlib.util.find_spec("kernels")
    for location in (spec.submodule_search_locations or []) if spec else []:
        if (Path(location) / "brdf.h").is_file():
            return Path(location)
    raise RuntimeError("the kernels/ folder of OpenCL sources is not installed with the package")


def kernel_source(name: str) -> str:
    """The text of ``kernels/<name>`` with every ``#include "x.h"`` inlined.

    Headers keep ordinary include guards; brdf_terms.h is meant to be included once per type.
    """
    root = kernels_dir()

    def expand(file: str, depth: int = 0) -> str:
        if depth > 16:
            raise RuntimeError(f"kernels/{file}: includes nested too deeply")
        text = (root / file).read_text()
        return _INCLUDE.sub(lambda m: expand(m.group(1), depth + 1), text)

    return expand(name)


@functools.cache
def get_program(name: str, precision: str = "float", defines: tuple[tuple[str, str], ...] = ()):
    """Build ``kernels/<name>`` once per (name, precision, defines) and cache it."""
    if precision not in ("float", "double"):
        raise ValueError(f"precision: expected 'float' or 'double', got {precision!r}")
    cl = _cl()
    rt = get_runtime()
    if precision == "double" and not rt.has_double:
        raise DeviceError(f"{rt.description} has no double precision (cl_khr_fp64)")
    options = ["-cl-std=CL1.2"]
    if precision == "double":
        options.append("-DREAL_IS_DOUBLE=1")
    options += [f"-D{k}={v}" for k, v in defines]
    source = kernel_source(name)
    try:
        return cl.Program(rt.context, source).build(options=options)
    except cl.RuntimeError as exc:  # a kernel bug, not user input: keep the build log
        raise RuntimeError(f"building kernels/{name} ({precision}) failed:\n{exc}") from exc


def real_dtype(precision: str) -> np.dtype:
    return np.dtype(np.float64 if precision == "double" else np.float32)


def padded(n: int, local: int = LOCAL_SIZE) -> int:
    """``n`` rounded up to a multiple of the work-group size."""
    return max(local, -(-n // local) * local)


def to_device(array: np.ndarray, writable: bool = False):
    """A buffer over ``array``; zero-copy (USE_HOST_PTR) where the device shares host memory.

    With USE_HOST_PTR the caller must keep ``array`` alive and contiguous while the buffer is used.
    """
    cl = _cl()
    rt = get_runtime()
    array = np.ascontiguousarray(array)
    flags = cl.mem_flags.READ_WRITE if writable else cl.mem_flags.READ_ONLY
    if array.nbytes == 0:
        array = np.zeros(1, dtype=array.dtype)
    if rt.host_unified:
        return cl.Buffer(rt.context, flags | cl.mem_flags.USE_HOST_PTR, hostbuf=array)
    return cl.Buffer(rt.context, flags | cl.mem_flags.COPY_HOST_PTR, hostbuf=array)


def empty_device(nbytes: int):
    cl = _cl()
    rt = get_runtime()
    return cl.Buffer(rt.context, cl.mem_flags.READ_WRITE, size=max(int(nbytes), 1))


def from_device(buffer, out: np.ndarray) -> np.ndarray:
    """Copy ``buffer`` into ``out`` (blocking) and return ``out``."""
    cl = _cl()
    cl.enqueue_copy(get_runtime().queue, out, buffer)
    return out
