"""The LTC renderer's OpenCL host side: the pattern pyramid, the forward pass, the backward passes
to the pattern and to the maps.

Kernels: ``kernels/pyramid.cl`` (the filtered pyramid and its adjoint) and
``kernels/ltc_render.cl`` (forward, the fetches' backward, and the backward to the maps, whose
adjoint maths is ``kernels/ltc_adjoint_terms.h``). ``ltcrender.render`` wraps these in a
``torch.autograd.Function``; ``ltcrender.torch_ltc`` is the same renderer in torch.

Speed: the forward kernel renders LANES (16 or 8) pixels per work-item in SIMD (PoCL does not
vectorise the float3 code of one pixel per work-item); the per-pixel maths is written once for a
scalar and a vector type (``kernels/vec3.h``, ``polygon_terms.h``, ``ltc_shade_terms.h``,
``ltc_table_terms.h``, ``pyramid_taps_terms.h``), with selections instead of branches. Its records
for the backward are planes of ``batch * plane_pad`` values (each image's pixels padded to a
multiple of LANES). The backward adds fetch gradients into one private pyramid per part (pixel
ranges in order, no atomics) and one kernel per level sums the parts and applies the pyramid's
adjoint, clearing the parts for the next call. Device buffers are reused between calls
(``BufferPool``): first-touch page faults of fresh scratch buffers cost more than the kernels.
Where the maps' gradient is wanted (``forward(..., maps_grad=True)``), the forward also records
each fetch's colour, its derivatives in (u, v, lod) and its argmax choice (the same texel
gathers), and ``backward_maps`` recomputes each pixel's shading and runs its adjoint, MAPS_LANES
pixels per work-item.
"""

from __future__ import annotations

import functools
import threading
import weakref
from dataclasses import dataclass

import numpy as np

from . import runtime
from .geometry import CaptureSetup
from .kernel_interface import FETCH_RECORD_STRIDE, FETCHES, RECORD_STRIDE, pack_scene
from .tables import LTCTable

# Pixels per work-item of the forward kernel and of the backward's steps, one per SIMD lane
# (BRDF_VECTOR_WIDTH of kernels/ltc_render.cl), per precision: 16 floats fill the AVX-512
# registers PoCL targets here (a little faster than 8); the double build (tests) keeps 8.
LANES = {"float": 16, "double": 8}
# Pixels per work-item of the backward to the maps (kernels/ltc_render.cl
# ltc_render_maps_backward), a divisor of both LANES: its per-pixel state is several times the
# forward's, and on this machine (AVX2, no AVX-512) 8 float lanes ran it 1.3x faster than 16 and
# 3x faster than 4 (8 x 128^2 maps, the kernels timed interleaved).
MAPS_LANES = 8
# The forward kernel's work-group size (global sizes are padded to a multiple of it).
RENDER_LOCAL_SIZE = 32
# Eq. 6's constants: Delta = sigmoid(2 (a cos theta + b)); b = -0.5 because the calibration's
# optimum darkens bumpy rough metals of the test set (BENCHMARKS.md, "Calibration history").
DELTA_A, DELTA_B = 6.0, -0.5
# Level of detail = log2(k * d * max(Hp, Wp)), d the light plane's distance over the light's size
# in LTC space (the lobe's footprint on the plane). The specular fetch's k is linear in the
# roughness, from LOD_SCALE at r = 0 to LOD_SCALE_ROUGH at r = 1 (a glossy lobe's transformed quad
# is stretched and the isotropic filter wants a wider footprint; a rough lobe is nearly the clamped
# cosine); the diffuse fetch (M = I) covers most of the screen and has its own scale. Values from
# benchmarks/calibrate_ltc.py (BENCHMARKS.md, "Calibration history").
LOD_SCALE = 1.5
LOD_SCALE_ROUGH = 0.6
LOD_SCALE_DIFFUSE = 0.75
# b_max of Eq. 5, in texture units: a p5 clamped this far uses the coarsest level (the objective is
# flat beyond 1 with the peak fetch).
BIAS_MAX = 2.5
# The fetch backward uses one private pyramid buffer per part (see fetch_backward_parts);
# at most this many bytes for all of them.
PARTS_MAX_BYTES = 256 << 20
# Device buffers are reused between calls (see BufferPool); at most this many bytes wait unused.
POOL_MAX_BYTES = 256 << 20


@dataclass(frozen=True)
class LTCOptions:
    """Choices of the online renderer; the defaults are the paper's method (with p5 at the fetch
    weight's exact peak) and the constants calibrated against the exact renderer."""

    # "peak" (default): the paper's fetch (Eq. 4-5) with p5 at the exact peak of Eq. 4's weight on
    # the light plane (kernels/ltc_shade_terms.h); "paper": p5 where the average direction meets
    # the plane, as the paper prints it; "original": Heitz et al. 2016's fetch.
    fetch: str = "peak"
    diffuse_gradient: bool = False  # the paper truncates the diffuse term's gradient
    delta_a: float = DELTA_A
    delta_b: float = DELTA_B
    lod_scale: float = LOD_SCALE  # of the specular fetch at roughness 0 ...
    lod_scale_rough: float = LOD_SCALE_ROUGH  # ... and at roughness 1, linear in between
    bias_max: float = BIAS_MAX
    lod_scale_diffuse: float = LOD_SCALE_DIFFUSE
    precision: str = "float"

    def __post_init__(self) -> None:
        if self.fetch not in FETCHES:
            raise ValueError(f"fetch: expected one of {', '.join(FETCHES)}, got {self.fetch!r}")
        if self.precision not in ("float", "double"):
            raise ValueError(f"precision: expected 'float' or 'double', got {self.precision!r}")
        if not (self.lod_scale > 0 and self.lod_scale_rough > 0 and self.bias_max > 0 and self.lod_scale_diffuse > 0):
            raise ValueError("lod_scale, lod_scale_rough, lod_scale_diffuse and bias_max: must be positive")


def pyramid_layout(height: int, width: int) -> np.ndarray:
    """``[levels, 3]`` int32: (width, height, offset) of each level of a [3, H, W] pattern's
    pyramid in one buffer; each level halves (rounding up) down to 1 x 1."""
    rows, offset = [], 0
    w, h = width, height
    while True:
        rows.append((w, h, offset))
        offset += 3 * w * h
        if w == 1 and h == 1:
            break
        w, h = max(1, (w + 1) // 2), max(1, (h + 1) // 2)
    return np.array(rows, np.int32)


def pyramid_size(layout: np.ndarray) -> int:
    w, h, off = layout[-1]
    return int(off + 3 * w * h)


def scene_params(setup: CaptureSetup, opts: LTCOptions) -> np.ndarray:
    """The scene vector ``[SCENE_STRIDE]`` of ``kernels/ltc_render.cl`` load_scene, packed by field
    name (kernel_interface.SCENE_FIELDS)."""
    return pack_scene({"corners": setup.light_corners(), "camera": setup.camera_position(), "s": setup.s,
                       "intensity": setup.intensity, "delta_a": opts.delta_a, "delta_b": opts.delta_b,
                       "lod_scale": opts.lod_scale, "bias_max": opts.bias_max,
                       "lod_scale_diffuse": opts.lod_scale_diffuse, "lod_scale_rough": opts.lod_scale_rough})


@functools.cache
def _kernels(precision: str) -> dict:
    import pyopencl as cl

    names = [("pyramid.cl", (), ("pyramid_down", "pyramid_down_adjoint", "pyramid_adjoint_parts", "clear_words")),
             ("ltc_render.cl", (("BRDF_VECTOR_WIDTH", str(LANES[precision])),),
              ("ltc_render", "ltc_render_for_maps", "fetch_backward_parts")),
             ("ltc_render.cl", (("BRDF_VECTOR_WIDTH", str(MAPS_LANES)),), ("ltc_render_maps_backward",))]
    out = {}
    for file, defines, kernels in names:
        program = runtime.get_program(file, precision, defines)
        out.update({k: cl.Kernel(program, k) for k in kernels})
    return out


class BufferPool:
    """Device buffers kept for reuse between calls. A freshly allocated buffer pays for the page
    faults of its memory on first use, which for the backward's pyramid-sized scratch buffers (one
    per part) cost more than the kernels themselves. ``take`` hands out a free buffer of that exact
    size (or a new one), ``give`` puts one back once nothing queued uses it any more; the oldest
    free buffers are released beyond ``max_bytes``."""

    def __init__(self, max_bytes: int = POOL_MAX_BYTES) -> None:
        self.max_bytes = max_bytes
        self._free: list = []  # oldest first
        self._lock = threading.Lock()

    def take(self, nbytes: int, init=None):
        """A buffer of nbytes; ``init(buffer)`` is called on a new one (not on a reused one)."""
        nbytes = max(int(nbytes), 1)
        with self._lock:
            for i in range(len(self._free) - 1, -1, -1):
                if self._free[i].size == nbytes:
                    return self._free.pop(i)
        buffer = runtime.empty_device(nbytes)
        if init is not None:
            init(buffer)
        return buffer

    def give(self, *buffers) -> None:
        with self._lock:
            self._free.extend(buffers)
            total = sum(b.size for b in self._free)
            while self._free and total > self.max_bytes:
                total -= self._free.pop(0).size


POOL = BufferPool()
# The backward's per-part buffers: zero when taken, zero again when given back (the last kernel
# that reads them, pyramid_adjoint_parts, clears what it reads).
ZEROED_POOL = BufferPool()


def _launch(kernel, global_size: int, *args, local: int = runtime.LOCAL_SIZE) -> None:
    rt = runtime.get_runtime()
    kernel(rt.queue, (runtime.padded(global_size, local),), (local,), *args)


def _clear(buffer, precision: str) -> None:
    """Set a device buffer (a whole number of 32-bit words) to zero."""
    words = buffer.size // 4
    _launch(_kernels(precision)["clear_words"], words, buffer, np.int32(words))


@dataclass
class ForwardState:
    """What the forward pass leaves for its backward (device buffers)."""

    records: object
    levels: object
    layout: np.ndarray
    batch: int
    plane: int
    plane_pad: int  # each image's pixels padded to a multiple of LANES (the records' layout)
    pattern_shape: tuple[int, int, int]
    opts: LTCOptions
    # forward(..., maps_grad=True) only: the fetch records of ltc_render_maps_backward, and the
    # scene it renders again
    fetch_records: object = None
    setup: CaptureSetup | None = None
    table: LTCTable | None = None


def build_pyramid(pattern: np.ndarray, precision: str = "float") -> tuple[object, object, np.ndarray]:
    """The filtered pyramid of ``pattern [3, H, W]`` on the device: (buffer, levels buffer, layout).

    Call it inside a :class:`runtime.Submission` (its kernels are still queued when it returns)."""
    import pyopencl as cl

    rt = runtime.get_runtime()
    real = runtime.real_dtype(precision)
    layout = pyramid_layout(pattern.shape[1], pattern.shape[2])
    pyr = POOL.take(pyramid_size(layout) * real.itemsize)
    cl.enqueue_copy(rt.queue, pyr, np.ascontiguousarray(pattern, real))
    levels = runtime.to_device(layout)
    k = _kernels(precision)
    for level in range(len(layout) - 1):
        w, h, _ = layout[level + 1]
        _launch(k["pyramid_down"], 3 * int(h), pyr, levels, np.int32(level))  # one work-item per row
    return pyr, levels, layout


def read_pyramid(pattern: np.ndarray, precision: str = "float") -> list[np.ndarray]:
    """Each level of the filtered pyramid of ``pattern`` as ``[3, H_k, W_k]`` arrays (for tests)."""
    with runtime.Submission():
        pyr, _, layout = build_pyramid(pattern, precision)
        flat = np.empty(pyramid_size(layout), runtime.real_dtype(precision))
        runtime.from_device(pyr, flat)
    POOL.give(pyr)
    return [flat[off:off + 3 * w * h].reshape(3, h, w) for w, h, off in layout]


def forward(svbrdf: np.ndarray, pattern: np.ndarray, setup: CaptureSetup, table: LTCTable,
            opts: LTCOptions, maps_grad: bool = False) -> tuple[np.ndarray, ForwardState]:
    """Render ``svbrdf [B, 10, H, W]`` under ``pattern [3, Hp, Wp]``: ``image [B, 3, H, W]``.
    ``maps_grad``: also record what :func:`backward_maps` needs (the same image)."""
    real = runtime.real_dtype(opts.precision)
    b, _, h, w = svbrdf.shape
    image = np.empty((b, 3, h, w), real)
    lanes = LANES[opts.precision]
    assert lanes % MAPS_LANES == 0
    plane_pad = -(-h * w // lanes) * lanes
    k = _kernels(opts.precision)
    with runtime.Submission() as sub:
        pyr, levels, layout = build_pyramid(pattern, opts.precision)
        image_buf = POOL.take(image.nbytes)
        records = POOL.take(b * plane_pad * RECORD_STRIDE * real.itemsize)
        fetch_records = POOL.take(b * plane_pad * FETCH_RECORD_STRIDE * real.itemsize) if maps_grad else None
        _launch(k["ltc_render_for_maps" if maps_grad else "ltc_render"], b * plane_pad // lanes,
                sub.share(np.ascontiguousarray(svbrdf, real)), np.int32(b), np.int32(h), np.int32(w),
                np.int32(plane_pad), pyr, levels, np.int32(len(layout)), np.int32(max(pattern.shape[1:])),
                table.device_buffer(opts.precision), np.int32(table.size),
                runtime.to_device(scene_params(setup, opts).astype(real)), np.int32(FETCHES[opts.fetch]),
                image_buf, records, *([fetch_records] if maps_grad else []), local=RENDER_LOCAL_SIZE)
        runtime.from_device(image_buf, image)
    POOL.give(pyr, image_buf)
    state = ForwardState(records, levels, layout, b, h * w, plane_pad, tuple(pattern.shape), opts,
                         fetch_records, setup if maps_grad else None, table if maps_grad else None)
    weakref.finalize(state, POOL.give, records, *([fetch_records] if maps_grad else []))
    return image, state


def backward(state: ForwardState, grad_image: np.ndarray) -> np.ndarray:
    """The gradient of the loss with respect to the pattern, ``[3, Hp, Wp]``, from ``dL/dimage``."""
    opts = state.opts
    real = runtime.real_dtype(opts.precision)
    k = _kernels(opts.precision)
    layout = state.layout
    size = pyramid_size(layout)
    rt = runtime.get_runtime()
    parts = max(1, min(2 * rt.device.max_compute_units, PARTS_MAX_BYTES // (size * real.itemsize)))
    _, hp, wp = state.pattern_shape
    with runtime.Submission() as sub:
        partial = ZEROED_POOL.take(parts * size * real.itemsize, functools.partial(_clear, precision=opts.precision))
        grad = POOL.take(size * real.itemsize)
        _launch(k["fetch_backward_parts"], parts, sub.share(np.ascontiguousarray(grad_image, real)),
                state.records, np.int32(state.batch), np.int32(state.plane), np.int32(state.plane_pad),
                state.levels, np.int32(len(layout)), np.int32(size), np.int32(opts.diffuse_gradient),
                np.int32(parts), partial, local=1)  # one part per work-group, so that parts run on different cores
        for level in range(len(layout) - 1, -1, -1):  # from the coarsest level down to the pattern
            w, h, _ = layout[level]
            _launch(k["pyramid_adjoint_parts"], 3 * int(h), grad, partial, np.int32(parts), np.int32(size),
                    state.levels, np.int32(len(layout)), np.int32(level))
        out = runtime.from_device(grad, np.empty((3, hp, wp), real))  # level 0 leads the buffer
    ZEROED_POOL.give(partial)  # every level was read, so all of it is zero again
    POOL.give(grad)
    return out


def backward_maps(state: ForwardState, grad_image: np.ndarray, svbrdf: np.ndarray) -> np.ndarray:
    """The gradient of the loss with respect to the maps, ``[B, 10, H, W]`` (normal 0:3 as the 3 raw
    channels, diffuse 3:6, roughness 6, specular 7:10), from ``dL/dimage``; ``state`` from
    ``forward(svbrdf, ..., maps_grad=True)`` of the same ``svbrdf``.

    Per pixel (each pixel's colour depends on its own maps only: no sums across pixels, so the
    result is deterministic), ``ltc_render_maps_backward`` recomputes the shading and runs its
    analytic adjoint (kernels/ltc_adjoint_terms.h), with the fetched pattern's derivatives in
    (u, v, lod) that the forward recorded. Piecewise: the fetch's argmax among p1..p5, the clamps of
    the fetch, the table and the LOD, the horizon clipping's case, the frame's fallback and the
    lit test are held where the forward made them (the renderer is discontinuous across the
    argmax and the lit test, only kinked across the rest); d sqrt(1 - cos theta) / d cos theta is
    bounded at normal incidence (LTC_U_MIN, kernels/ltc_table.h)."""
    if state.fetch_records is None:
        raise ValueError("backward_maps: the forward pass was run without maps_grad=True")
    opts = state.opts
    real = runtime.real_dtype(opts.precision)
    b, _, h, w = svbrdf.shape
    if (b, h * w) != (state.batch, state.plane):
        raise ValueError(f"backward_maps: svbrdf {list(svbrdf.shape)} is not the one rendered")
    out = np.empty((b, 10, h, w), real)
    with runtime.Submission() as sub:
        grad = POOL.take(out.nbytes)
        _launch(_kernels(opts.precision)["ltc_render_maps_backward"], b * state.plane_pad // MAPS_LANES,
                sub.share(np.ascontiguousarray(svbrdf, real)), np.int32(b), np.int32(h), np.int32(w),
                np.int32(state.plane_pad), state.fetch_records, np.int32(LANES[opts.precision]),
                np.int32(len(state.layout)), np.int32(max(state.pattern_shape[1:])),
                state.table.device_buffer(opts.precision), np.int32(state.table.size),
                runtime.to_device(scene_params(state.setup, opts).astype(real)), np.int32(FETCHES[opts.fetch]),
                sub.share(np.ascontiguousarray(grad_image, real)), grad, local=RENDER_LOCAL_SIZE)
        runtime.from_device(grad, out)
    POOL.give(grad)
    return out
