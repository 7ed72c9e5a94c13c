"""Thin host side of ``kernels/probes.cl`` (a test helper, not a test file).

Each function takes numpy arrays (any float dtype; converted to the kernel's precision),
runs one probe kernel on the ltcrender runtime's device and returns float64 numpy arrays.
``masking`` is a name of ``ltcrender.fitting.MASKINGS``; ``precision`` "float" or "double".
"""

from __future__ import annotations

import numpy as np

from ltcrender import fitting, runtime

VECTOR_WIDTH = 8  # BRDF_VECTOR_WIDTH of probes.cl (its default)


def _program(precision: str, masking: str):
    return runtime.get_program("probes.cl", precision, (("MASKING", str(fitting.MASKINGS[masking])),))


def _run(name: str, count: int, inputs: list[np.ndarray], out_shape: tuple[int, ...], precision: str,
         masking: str) -> np.ndarray:
    import pyopencl as cl

    real = runtime.real_dtype(precision)
    program = _program(precision, masking)
    kernel = cl.Kernel(program, name)
    host = [np.ascontiguousarray(a, dtype=real).reshape(-1) for a in inputs]  # kept alive (USE_HOST_PTR)
    buffers = [runtime.to_device(a) for a in host]
    out = np.empty(out_shape, real)
    out_buf = runtime.empty_device(out.nbytes)
    queue = runtime.get_runtime().queue
    kernel(queue, (runtime.padded(count),), (runtime.LOCAL_SIZE,), np.int32(count), *buffers, out_buf)
    runtime.from_device(out_buf, out)
    return out.astype(np.float64)


def _rows(a, width: int) -> np.ndarray:
    a = np.asarray(a, np.float64)
    return a.reshape(-1, width)


def brdf_cos(n, v, l, kd, ks, alpha, precision="double", masking="height-correlated") -> np.ndarray:
    """``brdf_cos`` of brdf.h: [k, 3] world directions / colours, alpha [k] -> [k, 3]."""
    n, v, l, kd, ks = (_rows(a, 3) for a in (n, v, l, kd, ks))
    alpha = np.asarray(alpha, np.float64).reshape(-1)
    k = len(alpha)
    return _run("probe_brdf", k, [n, v, l, kd, ks, alpha], (k, 3), precision, masking)


def spec_local(v, l, alpha, precision="double", masking="height-correlated") -> tuple[np.ndarray, np.ndarray]:
    """``(spec_cos_local, spec_pdf_local)`` of local-frame v, l [k, 3], alpha [k]."""
    v, l = _rows(v, 3), _rows(l, 3)
    alpha = np.asarray(alpha, np.float64).reshape(-1)
    k = len(alpha)
    out = _run("probe_spec", k, [v, l, alpha], (k, 2), precision, masking)
    return out[:, 0], out[:, 1]


def spec_vector(alpha, cos_v, cos_l, v_dot_l, v_dot_h, precision="double",
                masking="height-correlated") -> np.ndarray:
    """The SIMD versions ``(spec_cos_v, spec_pdf_v, schlick_weight_v)`` -> [3, k]; k is padded
    up to a multiple of VECTOR_WIDTH here (the padding repeats the last input)."""
    arrays = [np.asarray(a, np.float64).reshape(-1) for a in (alpha, cos_v, cos_l, v_dot_l, v_dot_h)]
    k = len(arrays[0])
    blocks = -(-k // VECTOR_WIDTH)
    total = blocks * VECTOR_WIDTH
    arrays = [np.concatenate([a, np.repeat(a[-1:], total - k)]) for a in arrays]
    out = _run("probe_spec_vector", blocks, arrays, (3, total), precision, masking)
    return out[:, :k]


def terms(alpha, cos_h, cos_v, cos_l, precision="double", masking="height-correlated") -> dict[str, np.ndarray]:
    """The scalar terms of brdf_terms.h: D(cos_h), Lambda(cos_v), G1(cos_v), G(cos_v, cos_l),
    schlick_weight(cos_h)."""
    arrays = [np.asarray(a, np.float64).reshape(-1) for a in (alpha, cos_h, cos_v, cos_l)]
    arrays = list(np.broadcast_arrays(*arrays))
    k = len(arrays[0])
    out = _run("probe_terms", k, arrays, (k, 5), precision, masking)
    return dict(zip(("D", "lambda", "G1", "G", "schlick"), out.T, strict=True))


def vndf_sample(v, alpha, u1, u2, precision="double") -> tuple[np.ndarray, np.ndarray]:
    """``(h, l)`` [k, 3] each: ggx_sample_vndf_local and spec_sample_local of local-frame v [k, 3]."""
    v = _rows(v, 3)
    alpha, u1, u2 = (np.asarray(a, np.float64).reshape(-1) for a in (alpha, u1, u2))
    k = len(alpha)
    out = _run("probe_vndf_sample", k, [v, alpha, u1, u2], (k, 2, 3), precision, "height-correlated")
    return out[:, 0], out[:, 1]


def quad_integral(quads, precision="double") -> tuple[np.ndarray, np.ndarray]:
    """``quad_cosine_integral`` of quads [k, 4, 3] -> (E [k], form factor vector [k, 3])."""
    quads = np.asarray(quads, np.float64).reshape(-1, 4, 3)
    k = len(quads)
    out = _run("probe_quad_integral", k, [quads], (k, 4), precision, "height-correlated")
    return out[:, 0], out[:, 1:]


def view_frame(n, v, w, precision="double") -> np.ndarray:
    """``w`` in ``view_frame(n, v)`` of polygon_terms.h (the renderer's shading frame): [k, 3] each ->
    local coordinates of w [k, 3]."""
    n, v, w = _rows(n, 3), _rows(v, 3), _rows(w, 3)
    k = len(n)
    return _run("probe_view_frame", k, [n, v, w], (k, 3), precision, "height-correlated")
