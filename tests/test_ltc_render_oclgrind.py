"""The LTC renderer's kernels (kernels/pyramid.cl, kernels/ltc_render.cl) under the oclgrind
simulator: ``pytest -m oclgrind`` (excluded from the default run).

``oclgrind CMD`` preloads its own OpenCL runtime, so inside CMD the only platform is "Oclgrind";
``LTCRENDER_DEVICE=Oclgrind`` is set too, so that a run which somehow still saw PoCL fails
instead of checking nothing. The script builds pyramids and runs the forward and backward passes
(``ltc.read_pyramid``, ``ltc.forward``, ``ltc.backward``) on tiny inputs: 1 x 10 x 2 x 2 maps
(one texel facing away from the camera, the black path; 4 pixels, so one partly filled block of
the forward kernel's 8 lanes), 3 x 2 x 2, 3 x 3 x 5 and 3 x 5 x 41 patterns (the last wide enough
for the SIMD blocks of the pyramid kernels), both fetches, with the diffuse gradient, float and
double builds.

Two runs:

- oclgrind's memory checker (always on: any out-of-bounds or invalid access), ``--check-api``
  and ``--data-races``, on the kernels as the project builds them;
- ``--uninitialized``, with ``--build-options -cl-opt-disable``: oclgrind 21.10's
  uninitialised-value plugin aborts on LLVM's ``freeze`` instruction, which the optimiser emits
  (e.g. for ``g / plane`` next to ``g % plane``); unoptimised code has none.

Either run fails on any oclgrind report (log file), and the results must equal the PoCL ones.
``PYOPENCL_NO_CACHE=1``: pyopencl's binary cache would reuse optimised binaries (ignoring
``--build-options``). oclgrind's API and fatal errors go to stderr whatever ``--log`` says, so
both are read. One API report is left out: ``clGetDeviceInfo`` / ``CL_INVALID_VALUE``, made by
pyopencl itself whenever it creates a ``cl.Kernel`` (a device property oclgrind's OpenCL 1.2
device does not know; not a problem of the code under test).

A work-around inside the script, for an oclgrind limitation rather than a project problem: a
host write (``enqueue_copy``) that fills only the start of a buffer makes oclgrind's shadow
memory for that buffer as long as the write, so values a kernel later stores beyond it are still
reported uninitialised (``build_pyramid`` copies level 0 into a buffer holding every level).
The script routes such partial host writes through a copy kernel (a full-size temporary buffer,
copied on the device), after which oclgrind tracks the whole buffer: bytes never written stay
uninitialised and are reported, bytes written by any kernel are clean. The script also keeps
every buffer alive (a wrapper around ``runtime.empty_device`` / ``runtime.to_device``): oclgrind
hands a released buffer's shadow memory, stale, to the next buffer given the same id. ``test_checker_*`` shows
both that the plain sequence is misreported and that real errors are still caught (an
out-of-bounds write, an uninitialised read, an API error).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

pytestmark = [
    pytest.mark.oclgrind,
    pytest.mark.skipif(shutil.which("oclgrind") is None, reason="oclgrind is not installed"),
]

ROOT = Path(__file__).resolve().parent.parent
TIMEOUT_S = 600
MEMCHECK_FLAGS = ["--check-api", "--data-races"]
UNINIT_FLAGS = ["--uninitialized", "--build-options", "-cl-opt-disable"]

SHIM = textwrap.dedent(
    '''
    import numpy as np
    import pyopencl as cl

    _enqueue_copy = cl.enqueue_copy
    _copy_kernels = {}
    _kept = []


    def keep(buffer):
        """Never release a buffer: oclgrind keeps the shadow memory of a released buffer and hands
        it, stale (its size, its initialised bytes), to the next buffer given the same id."""
        _kept.append(buffer)
        return buffer


    def _partial_host_write(queue, dest, src):
        """Host -> device copy of the first src.nbytes bytes of dest, done on the device."""
        ctx = queue.context
        if ctx not in _copy_kernels:
            prg = cl.Program(ctx, """__kernel void copy_bytes(__global const uchar *s, __global uchar *d, int n)
                                   { int g = get_global_id(0); if (g < n) d[g] = s[g]; }""").build()
            _copy_kernels[ctx] = cl.Kernel(prg, "copy_bytes")
        host = np.ascontiguousarray(src)
        tmp = keep(cl.Buffer(ctx, cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR, hostbuf=host))
        _copy_kernels[ctx](queue, (host.nbytes,), None, tmp, dest, np.int32(host.nbytes))
        queue.finish()

    def enqueue_copy(queue, dest, src, **kwargs):
        if (isinstance(dest, cl.Buffer) and isinstance(src, np.ndarray) and not kwargs
                and 0 < src.nbytes < dest.size):
            return _partial_host_write(queue, dest, src)
        return _enqueue_copy(queue, dest, src, **kwargs)

    cl.enqueue_copy = enqueue_copy
    try:
        from ltcrender import runtime as _runtime
    except ImportError:  # the checker probes run without the project
        pass
    else:
        _empty_device, _to_device = _runtime.empty_device, _runtime.to_device
        _runtime.empty_device = lambda *a, **k: keep(_empty_device(*a, **k))
        _runtime.to_device = lambda *a, **k: keep(_to_device(*a, **k))
        _share = _runtime.Submission.share
        _runtime.Submission.share = lambda self, *a, **k: keep(_share(self, *a, **k))
    '''
)

BODY = textwrap.dedent(
    '''
    import json
    import math

    import numpy as np

    from ltcrender import CaptureSetup, ltc, runtime
    from ltcrender.render import default_table


    def maps():
        """1 x 10 x 2 x 2: varied normals (one 80 degrees towards +x: it faces away from the
        camera), albedos and roughness."""
        m = np.zeros((1, 10, 2, 2))
        t = math.radians(80)
        n = np.array([[0.1, -0.2, 1.0], [math.sin(t), 0.0, math.cos(t)], [-0.3, 0.1, 1.0], [0.0, 0.0, 1.0]])
        m[0, 0:3] = (n / np.linalg.norm(n, axis=1, keepdims=True)).T.reshape(3, 2, 2)
        m[0, 3:6] = np.linspace(0.1, 0.9, 12).reshape(3, 2, 2)
        m[0, 6] = [[0.05, 0.3], [0.6, 1.0]]
        m[0, 7:10] = np.linspace(0.02, 0.9, 12).reshape(3, 2, 2)
        return m


    def patterns():
        return {"2x2": np.linspace(0.0, 1.0, 12).reshape(3, 2, 2),
                "3x5": (np.arange(45).reshape(3, 3, 5) % 7) / 6.0,
                # wide enough for the SIMD blocks of the pyramid kernels
                "5x41": (np.arange(615).reshape(3, 5, 41) % 11) / 10.0}


    def run():
        out = {"device": runtime.get_runtime().description}
        setup = CaptureSetup(light_shift=(0.05, -0.03), light_tilt=(0.05, -0.08), intensity=1.3)
        table = default_table()
        svbrdf = maps()
        for precision in ("float", "double"):
            for name, pattern in patterns().items():
                out[f"pyramid-{precision}-{name}"] = np.concatenate(
                    [lv.ravel() for lv in ltc.read_pyramid(pattern, precision)]).astype(float).tolist()
                for fetch in ltc.FETCHES:
                    opts = ltc.LTCOptions(fetch=fetch, diffuse_gradient=True, precision=precision)
                    image, state = ltc.forward(svbrdf, pattern, setup, table, opts)
                    weights = np.linspace(-1.0, 2.0, image.size).reshape(image.shape)
                    grad = ltc.backward(state, weights)
                    key = f"{precision}-{name}-{fetch}"
                    out["image-" + key] = image.astype(float).ravel().tolist()
                    out["grad-" + key] = grad.astype(float).ravel().tolist()
        return out


    if __name__ == "__main__":
        print("RESULT " + json.dumps(run()))
    '''
)

SCRIPT = SHIM + BODY

# For the checker self-tests: an out-of-bounds write, an uninitialised read, and the partial
# host write followed by a kernel store (misreported without the shim).
PROBE = textwrap.dedent(
    '''
    import sys
    import numpy as np
    import pyopencl as cl

    mode = sys.argv[1]
    if mode in ("partial", "gap"):
        exec(open(sys.argv[2]).read())  # the shim
    ctx = cl.Context([cl.get_platforms()[0].get_devices()[0]])
    queue = cl.CommandQueue(ctx)
    prg = cl.Program(ctx, """
        __kernel void oob(__global float *x) { x[get_global_id(0) + 1] = 1.0f; }
        __kernel void fill_tail(__global float *x) { int g = get_global_id(0); if (g < 3) x[12 + g] = g; }
        __kernel void read_all(__global const float *x, __global float *y) { int g = get_global_id(0); y[g] = x[g]; }
    """).build()
    x = cl.Buffer(ctx, cl.mem_flags.READ_WRITE, 15 * 4)
    y = cl.Buffer(ctx, cl.mem_flags.READ_WRITE, 15 * 4)
    if mode == "oob":
        cl.Kernel(prg, "oob")(queue, (15,), None, x)
    elif mode == "api":  # a global size that is not a multiple of the work-group size
        try:
            cl.Kernel(prg, "oob")(queue, (3,), (2,), x)
        except cl.Error:
            pass
    elif mode in ("plain", "partial"):  # 12 floats from the host, 3 from a kernel: all initialised
        cl.enqueue_copy(queue, x, np.ones(12, np.float32))
        cl.Kernel(prg, "fill_tail")(queue, (3,), None, x)
        cl.Kernel(prg, "read_all")(queue, (15,), None, x, y)
    elif mode == "gap":  # 12 from the host, only 2 of the last 3 from a kernel: x[14] is uninitialised
        cl.enqueue_copy(queue, x, np.ones(12, np.float32))
        cl.Kernel(prg, "fill_tail")(queue, (2,), None, x)
        cl.Kernel(prg, "read_all")(queue, (15,), None, x, y)
    queue.finish()
    print("DONE")
    '''
)


def run_oclgrind(tmp_path: Path, flags: list[str] | None, script: str,
                 *args: str) -> tuple[subprocess.CompletedProcess, str]:
    """Run ``script`` with this Python under oclgrind (``flags=None``: without it, on the default
    device), importing the project from this source tree; returns the process and oclgrind's log."""
    tag = f"{len(list(tmp_path.iterdir()))}"
    path, log = tmp_path / f"script{tag}.py", tmp_path / f"oclgrind{tag}.log"
    path.write_text(script)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]))
    if flags is None:
        env.pop("LTCRENDER_DEVICE", None)
        command = [sys.executable, str(path), *args]
    else:
        env.update(LTCRENDER_DEVICE="Oclgrind", PYOPENCL_NO_CACHE="1")
        command = ["oclgrind", "--log", str(log), *flags, sys.executable, str(path), *args]
    proc = subprocess.run(command, capture_output=True, text=True, timeout=TIMEOUT_S, env=env, cwd=ROOT)
    return proc, log.read_text() if log.exists() else ""


OCLGRIND_HEADERS = ("Oclgrind - OpenCL runtime error detected", "OCLGRIND FATAL ERROR")
# pyopencl's cl.Kernel(program, name) queries a device property oclgrind's OpenCL 1.2 device does
# not know (test_checker_reports_api_errors: it comes with any cl.Kernel, no project code needed):
# the one API report that is not a problem of the code under test.
PYOPENCL_PROBE = ("Function: clGetDeviceInfo", "Error:    CL_INVALID_VALUE", "For argument 'param_name'")


def reports(log: str, stderr: str = "") -> list[str]:
    """oclgrind's messages: every blank-line separated block of its log (kernel diagnostics), and
    the blocks of stderr that start with one of its headers (API and fatal errors bypass
    ``--log``), less pyopencl's device-property probe."""
    blocks = [b.strip() for b in log.split("\n\n") if b.strip()]
    blocks += [b.strip() for b in stderr.split("\n\n") if b.strip().startswith(OCLGRIND_HEADERS)]
    return [b for b in blocks if not all(line in b for line in PYOPENCL_PROBE)]


def result_of(proc: subprocess.CompletedProcess) -> dict:
    lines = [line for line in proc.stdout.splitlines() if line.startswith("RESULT ")]
    assert lines, f"no result (rc {proc.returncode}):\n{proc.stdout[-2000:]}\n{proc.stderr[-4000:]}"
    return json.loads(lines[-1][len("RESULT "):])


_REFERENCE: dict = {}


def pocl_reference(tmp_path: Path) -> dict:
    """The same script's results on the default (PoCL) device, without the shim (in a
    subprocess: a kernel that corrupts memory fails the test instead of crashing pytest)."""
    if not _REFERENCE:
        proc, _ = run_oclgrind(tmp_path, None, BODY)
        assert proc.returncode == 0, f"the PoCL reference run failed (rc {proc.returncode}):\n{proc.stderr[-4000:]}"
        _REFERENCE.update(result_of(proc))
        assert "Oclgrind" not in _REFERENCE["device"]
    return _REFERENCE


def check_against_reference(result: dict, reference: dict) -> None:
    assert "Oclgrind" in result["device"], result["device"]
    assert set(result) == set(reference)
    for key, values in reference.items():
        if key == "device":
            continue
        ours, ref = np.array(result[key]), np.array(values)
        assert np.abs(ref).max() > 0, key
        tol = 1e-12 if "double" in key else 2e-5
        np.testing.assert_allclose(ours, ref, rtol=0, atol=tol * np.abs(ref).max(), err_msg=key)
    for key in reference:  # the texel that faces away from the camera is black, the others lit
        if key.startswith("image-"):
            img = np.array(reference[key]).reshape(3, 2, 2)
            assert (img[:, 0, 1] == 0).all() and (img.sum(0).ravel()[[0, 2, 3]] > 0).all(), key


@pytest.mark.parametrize("flags", [MEMCHECK_FLAGS, UNINIT_FLAGS], ids=["memcheck-api-races", "uninitialized"])
def test_ltc_kernels_clean_under_oclgrind(tmp_path, flags):
    proc, log = run_oclgrind(tmp_path, flags, SCRIPT)
    found = reports(log, proc.stderr)
    assert not found, "oclgrind reported:\n\n" + "\n\n".join(found[:20])
    assert proc.returncode == 0, proc.stderr[-4000:]
    check_against_reference(result_of(proc), pocl_reference(tmp_path))


def test_checker_reports_invalid_write(tmp_path):
    proc, log = run_oclgrind(tmp_path, MEMCHECK_FLAGS, PROBE, "oob")
    assert "Invalid write" in log, log[-3000:] + proc.stderr[-2000:]


def test_checker_reports_api_errors(tmp_path):
    proc, log = run_oclgrind(tmp_path, MEMCHECK_FLAGS, PROBE, "api")
    assert "DONE" in proc.stdout, proc.stderr[-3000:]
    found = reports(log, proc.stderr)
    assert len(found) == 1 and "clEnqueueNDRangeKernel" in found[0], proc.stderr[-3000:]
    # the one report left out: pyopencl's probe, made by any cl.Kernel(...)
    assert proc.stderr.count("Function: clGetDeviceInfo") >= 1


def test_checker_uninitialized_with_partial_host_writes(tmp_path):
    shim = tmp_path / "shim.py"
    shim.write_text(SHIM)
    # the oclgrind limitation the shim works around: a correct sequence, misreported
    proc, log = run_oclgrind(tmp_path, UNINIT_FLAGS, PROBE, "plain")
    assert "DONE" in proc.stdout, proc.stderr[-3000:]
    plain = [r for r in reports(log) if "Uninitialized" in r]
    if not plain:
        pytest.fail("oclgrind no longer misreports partial host writes: the shim in this file can go")
    # with the shim: the correct sequence is clean, a real gap is still reported
    proc, log = run_oclgrind(tmp_path, UNINIT_FLAGS, PROBE, "partial", str(shim))
    assert "DONE" in proc.stdout and not reports(log, proc.stderr), log[-3000:]
    proc, log = run_oclgrind(tmp_path, UNINIT_FLAGS, PROBE, "gap", str(shim))
    found = [r for r in reports(log) if "Uninitialized" in r]
    assert len(found) == 1 and "read_all" in found[0], log[-3000:]
