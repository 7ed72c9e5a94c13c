"""OpenCL runtime: device choice, program build cache, buffers over host memory.

The device is chosen once per process: ``LTCRENDER_DEVICE="platform substring[:device index]"``
overrides; otherwise a PoCL platform is preferred, then any CPU, then anything, among the devices
that can build a one-line kernel (a listed device may have no working compiler). Programs are
built once per (source, precision) and cached. ``precision="double"`` builds the same kernel
source with ``real`` = ``double`` for gradient and precision checks. Work is enqueued inside a
:class:`Submission`, which serialises threads and keeps zero-copy host memory alive.
"""

from __future__ import annotations

import functools
import importlib.util
import os
import re
import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from svbrdf_base.errors import DeviceError

from . import kernel_interface

DEVICE_ENV = "LTCRENDER_DEVICE"
INSTALL_HINT = (
    "no OpenCL platform found; install one: `apt-get install pocl-opencl-icd` (Debian/Ubuntu) "
    "or `pip install 'planar-svbrdf[pocl]'` (or `pip install '.[pocl]'` in the source tree)"
)
_INCLUDE = re.compile(r'^\s*#\s*include\s+"([^"]+)"\s*$', re.MULTILINE)
# Work-group size used for every 1-D launch; global sizes are padded up to a multiple of it
# (PoCL 3.1 has no non-uniform work-groups).
LOCAL_SIZE = 64

# Every host call that enqueues work holds this lock from its first enqueue to its last read: the
# cached cl.Kernel objects set their arguments and then enqueue, so two threads sharing one kernel
# would race, and the one in-order queue is shared by all of them.
_QUEUE_LOCK = threading.RLock()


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
        device = matches[int(index) if index else 0][1]
        reason = _build_failure(cl, device)
        if reason is not None:
            raise DeviceError(
                f"{DEVICE_ENV}={wanted!r} picks {device.name.strip()}, which cannot build a kernel: {reason}"
            )
        return device

    def rank(pd):
        p, d = pd
        return ("portable computing language" not in p.name.lower(), not (d.type & cl.device_type.CPU))

    failures = []
    for p, d in sorted(candidates, key=rank):
        reason = _build_failure(cl, d)
        if reason is None:
            return d
        failures.append(f"{p.name.strip()} {p.version.strip()} / {d.name.strip()}: {reason}")
    raise DeviceError(
        "no OpenCL device here can build a kernel (" + "; ".join(failures) + "). PyPI's PoCL 3.0 fails "
        "with 'unknown target CPU' on CPUs its LLVM does not know; Debian's `apt-get install "
        "pocl-opencl-icd` picks a kernel library per CPU and works there"
    )


_PROBE_SOURCE = "__kernel void probe(__global float *x) { x[get_global_id(0)] = 1.0f; }"


def _build_failure(cl, device) -> str | None:
    """None when ``device`` compiles a one-line kernel, else the compiler's complaint.

    A device can be listed and still have no working compiler (PyPI's PoCL 3.0 on a CPU whose
    model its LLVM does not know), so the pick tries a build instead of trusting the list.
    """
    try:
        cl.Program(cl.Context([device]), _PROBE_SOURCE).build()
    except cl.Error as exc:
        lines = [line.strip() for line in str(exc).splitlines() if "error" in line.lower()]
        return (lines[-1] if lines else str(exc).strip().splitlines()[0])[:200]
    return None


def get_runtime() -> Runtime:
    """The process-wide runtime (created on first use, once even when threads race to it)."""
    with _RUNTIME_LOCK:
        return _make_runtime()


_RUNTIME_LOCK = threading.Lock()


@functools.cache
def _make_runtime() -> Runtime:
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


def get_program(name: str, precision: str = "float", defines: tuple[tuple[str, str], ...] = ()):
    """Build ``kernels/<name>`` once per (name, precision, defines) and cache it. Every build also
    gets :func:`build_options`: the precision and the host-kernel interface's defines."""
    with _QUEUE_LOCK:  # built once even when threads race to it
        return _build_program(name, precision, defines)


def build_options(precision: str, defines: tuple[tuple[str, str], ...] = (),
                  interface: tuple[tuple[str, str], ...] | None = None) -> list[str]:
    """The compiler options of a build: the OpenCL version, the precision, the defines of
    ``kernel_interface`` (``interface``, all of them when None; the kernels refuse to build
    without those they use) and the caller's ``defines``."""
    interface = kernel_interface.defines() if interface is None else interface
    clash = {k for k, _ in interface} & {k for k, _ in defines}
    if clash:
        raise ValueError(f"defines {sorted(clash)} belong to ltcrender/kernel_interface.py")
    options = ["-cl-std=CL1.2"]
    if precision == "double":
        options.append("-DREAL_IS_DOUBLE=1")
    return options + [f"-D{k}={v}" for k, v in (*interface, *defines)]


@functools.cache
def _build_program(name: str, precision: str, defines: tuple[tuple[str, str], ...]):
    if precision not in ("float", "double"):
        raise ValueError(f"precision: expected 'float' or 'double', got {precision!r}")
    cl = _cl()
    rt = get_runtime()
    if precision == "double" and not rt.has_double:
        raise DeviceError(f"{rt.description} has no double precision (cl_khr_fp64)")
    options = build_options(precision, defines)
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


def _host_array(array: np.ndarray) -> np.ndarray:
    array = np.ascontiguousarray(array)
    return np.zeros(1, dtype=array.dtype) if array.nbytes == 0 else array


def to_device(array: np.ndarray, writable: bool = False):
    """A device-owned copy of ``array`` (COPY_HOST_PTR): the host array may go at once.

    For buffers that outlive one call (tables, layouts, fit constants) and small per-call inputs.
    Large per-call inputs go through :meth:`Submission.share` (zero-copy where possible).
    """
    cl = _cl()
    flags = cl.mem_flags.READ_WRITE if writable else cl.mem_flags.READ_ONLY
    return cl.Buffer(get_runtime().context, flags | cl.mem_flags.COPY_HOST_PTR, hostbuf=_host_array(array))


class Submission:
    """The commands of one host call on the shared queue, as a context manager.

    On entry it takes the queue lock (calls from several threads run one after the other). Host
    arrays behind zero-copy buffers (:meth:`share`) and any object passed to :meth:`keep` stay
    alive until the exit, which first waits for the queue to finish: a zero-copy buffer's memory
    is the numpy array's own, and the kernel reads it when it runs, not when it is enqueued. ::

        with runtime.Submission() as sub:
            kernel(queue, ..., sub.share(maps), ...)
            runtime.from_device(out_buf, out)
    """

    def __enter__(self) -> Submission:
        _QUEUE_LOCK.acquire()
        self._kept: list = []
        return self

    def share(self, array: np.ndarray, writable: bool = False):
        """A buffer over ``array``: zero-copy (USE_HOST_PTR) where the device shares host memory,
        else a copy; valid until the submission ends."""
        cl = _cl()
        rt = get_runtime()
        array = _host_array(array)
        flags = cl.mem_flags.READ_WRITE if writable else cl.mem_flags.READ_ONLY
        flags |= cl.mem_flags.USE_HOST_PTR if rt.host_unified else cl.mem_flags.COPY_HOST_PTR
        buffer = cl.Buffer(rt.context, flags, hostbuf=array)
        self._kept += [array, buffer]
        return buffer

    def keep(self, *objects) -> None:
        """Keep ``objects`` (host arrays, buffers) alive until the submission ends."""
        self._kept.extend(objects)

    def __exit__(self, *exc) -> None:
        try:
            get_runtime().queue.finish()
        finally:
            self._kept.clear()
            _QUEUE_LOCK.release()


def submitted(method):
    """Run ``method`` inside one :class:`Submission` (for objects that own cached kernels and
    device buffers reused between calls)."""

    @functools.wraps(method)
    def wrapper(*args, **kwargs):
        with Submission():
            return method(*args, **kwargs)

    return wrapper


def empty_device(nbytes: int):
    cl = _cl()
    rt = get_runtime()
    return cl.Buffer(rt.context, cl.mem_flags.READ_WRITE, size=max(int(nbytes), 1))


def from_device(buffer, out: np.ndarray) -> np.ndarray:
    """Copy ``buffer`` into ``out`` (blocking) and return ``out``."""
    cl = _cl()
    cl.enqueue_copy(get_runtime().queue, out, buffer)
    return out
