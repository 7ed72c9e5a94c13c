"""The LTC fit kernels (kernels/ltc_fit.cl) and the header probes (kernels/probes.cl) under the
oclgrind simulator: ``pytest -m oclgrind`` (excluded from the default run; 1-2 minutes).

How it runs here (oclgrind 21.10, Debian package): ``oclgrind [flags] python script.py``
preloads oclgrind's OpenCL runtime, so the script sees one platform, "Oclgrind" (pyopencl's
bundled ICD loader resolves to the preloaded library); ``LTCRENDER_DEVICE=Oclgrind`` is set as
well, so that a run which still saw PoCL fails with a DeviceError instead of checking nothing.
The script runs, on tiny inputs (3 cells, padded to a work-group of 64; 8 x 8 samples):
``_Kernels``' cosine_samples, brdf_samples, lobe_moments, fit_error (plain and with the
Schlick term, FIT_F0_PERMILLE > 0) and lobe_l1_error for every masking, in float and double, a
whole 2 x 2 fit (with 8 x 8 samples for its moments instead of 64 x 64, which would take
minutes here), and every probe kernel on 5 inputs (padded to 64).

Two runs, each failing the test on any oclgrind report:

- the memory checker (always on: invalid reads and writes), ``--check-api`` and
  ``--data-races`` on the kernels as the project builds them;
- ``--uninitialized`` with ``--build-options -cl-opt-disable``: oclgrind 21.10's
  uninitialised-value plugin crashes (SIGSEGV) on optimised code of these kernels (LLVM's
  ``freeze`` instruction, also e.g. on ``a.s0 + a.s7`` of a vload8); unoptimised code works.

Reports come from two places: kernel diagnostics go to the ``--log`` file, API errors to stderr.
One API report is expected and ignored: ``clGetDeviceInfo`` / ``CL_INVALID_VALUE`` for
``param_name``, pyopencl probing a device property oclgrind does not know (it happens for any
program build, without project code). ``PYOPENCL_NO_CACHE=1`` keeps pyopencl from reusing
binaries built without ``--build-options``.

Buffers are kept alive for the whole run (a shim around ``runtime.empty_device`` and
``runtime.to_device``): oclgrind reuses the shadow memory of a released buffer, stale, for the
next buffer with the same id. Results must match those of the same script on PoCL.
``test_checker_*`` show that the setup reports real errors (an out-of-bounds read in vector
code, an uninitialised read, an API error).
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
    pytest.mark.skipif(shutil.which("oclgrind") is None, reason="oclgrind is not installed (apt-get install oclgrind)"),
]

ROOT = Path(__file__).resolve().parent.parent
TIMEOUT_S = 900
MEMCHECK_FLAGS = ["--check-api", "--data-races"]
UNINIT_FLAGS = ["--uninitialized", "--build-options", "-cl-opt-disable"]
API_HEADER = "Oclgrind - OpenCL runtime error detected"
EXPECTED_API_REPORT = ("Function: clGetDeviceInfo", "Error:    CL_INVALID_VALUE", "For argument 'param_name'")

SHIM = textwrap.dedent(
    '''
    from ltcrender import runtime as _runtime

    _kept = []
    _empty_device, _to_device = _runtime.empty_device, _runtime.to_device


    def _keep(buffer):
        _kept.append(buffer)
        return buffer


    _runtime.empty_device = lambda *a, **k: _keep(_empty_device(*a, **k))
    _runtime.to_device = lambda *a, **k: _keep(_to_device(*a, **k))
    _share = _runtime.Submission.share
    _runtime.Submission.share = lambda self, *a, **k: _keep(_share(self, *a, **k))
    '''
)

BODY = textwrap.dedent(
    '''
    import json
    import sys

    import numpy as np

    sys.path.insert(0, "tests")
    import kernel_probes as kp  # noqa: E402
    from ltcrender import fitting, runtime  # noqa: E402


    def fit_kernels(out, precision):
        cell_r = np.array([0.15, 0.35, 1.0])  # r = 0 in float: the error sums are ill-conditioned
        cell_u = np.array([0.0, 0.6, 1.0])
        params = np.array([[0.0, -1.0, -1.0, 0.0], [0.3, -0.5, -0.8, 0.1], [0.8, 0.0, -0.2, -0.3],
                           [0.1, -2.0, -1.5, 0.2], [0.5, -0.1, -0.1, 0.0]])
        cells = np.array([0, 1, 2, 1, 2])
        for masking in fitting.MASKINGS:
            for f0 in (0.0, 0.04):
                if f0 and masking != "height-correlated":
                    continue
                opts = fitting.FitOptions(size=2, samples=8, masking=masking, precision=precision, fresnel_f0=f0)
                k = fitting._Kernels(opts, cell_r, cell_u)
                key = f"{precision}-{masking}-{f0}"
                out["moments-" + key] = k.moments(4).ravel().tolist()
                out["error-" + key] = k.error(params, cells).tolist()
                out["lobe-" + key] = k.lobe_error(params[[0, 1, 2]]).tolist()
        fitting.MOMENT_SAMPLES = 8  # the fit's moments: 64 x 64 per cell would take minutes here
        result = fitting.fit(fitting.FitOptions(size=2, samples=4, precision=precision))
        out["fit-finite-" + precision] = bool(np.isfinite(result.m_inv).all() and np.isfinite(result.lobe_error).all())


    def probes(out, precision):
        rng = np.random.default_rng(0)
        k = 5
        n = rng.normal(size=(k, 3)) + [0, 0, 2]
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        v = rng.normal(size=(k, 3)) + [0, 0, 1]
        v /= np.linalg.norm(v, axis=1, keepdims=True)
        l = rng.normal(size=(k, 3)) + [0, 0, 1]
        l /= np.linalg.norm(l, axis=1, keepdims=True)
        alpha = np.array([0.0025, 0.05, 0.2, 0.6, 1.0])
        for masking in fitting.MASKINGS:
            key = f"{precision}-{masking}"
            out["brdf-" + key] = kp.brdf_cos(n, v, l, rng.random((k, 3)), rng.random((k, 3)), alpha, precision,
                                             masking).ravel().tolist()
            out["spec-" + key] = np.concatenate(kp.spec_local(v, l, alpha, precision, masking)).tolist()
            vdl = np.sum(v * l, 1)
            out["vector-" + key] = kp.spec_vector(alpha, v[:, 2], l[:, 2], vdl, np.sqrt((1 + vdl) / 2), precision,
                                                  masking).ravel().tolist()
            out["terms-" + key] = np.concatenate(list(kp.terms(alpha, l[:, 2], v[:, 2], l[:, 2], precision,
                                                               masking).values())).tolist()
        out["vndf-" + precision] = np.concatenate(kp.vndf_sample(v, alpha, rng.random(k), rng.random(k),
                                                                 precision)).ravel().tolist()
        quads = np.array([[[-1, -1, 1], [-1, 1, 1], [1, 1, 1], [1, -1, 1]],  # overhead
                          [[0.5, -0.5, 0.3], [0.5, 0.5, 0.3], [0.5, 0.5, -0.4], [0.5, -0.5, -0.4]],  # across
                          [[1, 0, -1], [1, 1, -1], [0, 1, -1], [0, 0, -1]],  # below
                          [[-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]],  # facing away
                          [[0.8, 0.2, 0.5], [0.9, 0.2, 0.5], [0.9, 0.3, 0.52], [0.8, 0.3, 0.52]]], float)
        out["quad-" + precision] = np.concatenate([a.ravel() for a in kp.quad_integral(quads, precision)]).tolist()
        out["frame-" + precision] = kp.view_frame(n, v, l, precision).ravel().tolist()


    out = {"device": runtime.get_runtime().description}
    for precision in ("float", "double"):
        fit_kernels(out, precision)
        probes(out, precision)
    print("RESULT " + json.dumps(out))
    '''
)

# The checker's own tests: an out-of-bounds read in vector code, an uninitialised read, an API error.
CHECKER = textwrap.dedent(
    '''
    import sys
    import numpy as np
    import pyopencl as cl

    mode = sys.argv[1]
    ctx = cl.Context([cl.get_platforms()[0].get_devices()[0]])
    queue = cl.CommandQueue(ctx)
    prg = cl.Program(ctx, """
        __kernel void oob(__global const float *x, __global float *y)
        { int g = get_global_id(0); float8 a = vload8(g + 1, x); y[g] = a.s0 + a.s7; }
        __kernel void copy(__global const float *x, __global float *y) { int g = get_global_id(0); y[g] = 2 * x[g]; }
    """).build()
    x = cl.Buffer(ctx, cl.mem_flags.READ_WRITE, 64 * 8 * 4)
    y = cl.Buffer(ctx, cl.mem_flags.READ_WRITE, 64 * 4)
    if mode == "oob":
        cl.enqueue_copy(queue, x, np.ones(64 * 8, np.float32))
        cl.Kernel(prg, "oob")(queue, (64,), (64,), x, y)
    elif mode == "uninit":  # x never written
        cl.Kernel(prg, "copy")(queue, (64,), (64,), x, y)
    elif mode == "api":  # a work-group larger than the global size
        cl.enqueue_copy(queue, x, np.ones(64 * 8, np.float32))
        try:
            cl.Kernel(prg, "copy")(queue, (64,), (128,), x, y)
        except cl.Error:
            pass
    queue.finish()
    print("DONE")
    '''
)


def run(tmp_path: Path, flags: list[str] | None, script: str, *args: str):
    """``script`` with this Python under oclgrind (``flags=None``: on the default device, no
    oclgrind); returns the process and oclgrind's reports (log file and stderr)."""
    tag = str(len(list(tmp_path.iterdir())))
    path, log = tmp_path / f"script{tag}.py", tmp_path / f"oclgrind{tag}.log"
    path.write_text(script)
    if flags is None:
        env = {k: v for k, v in os.environ.items() if k != "LTCRENDER_DEVICE"}
        command = [sys.executable, str(path), *args]
    else:
        env = dict(os.environ, LTCRENDER_DEVICE="Oclgrind", PYOPENCL_NO_CACHE="1")
        command = ["oclgrind", "--log", str(log), *flags, sys.executable, str(path), *args]
    proc = subprocess.run(command, capture_output=True, text=True, timeout=TIMEOUT_S, env=env, cwd=ROOT)
    return proc, reports(log.read_text() if log.exists() else "", proc.stderr)


def reports(log: str, stderr: str) -> list[str]:
    """oclgrind's messages: the log's blank-line separated blocks, and the API error blocks of
    stderr, less the expected pyopencl property probe."""
    found = [b.strip() for b in log.split("\n\n") if b.strip()]
    for block in stderr.split(API_HEADER)[1:]:
        block = block.strip().split("\n\n")[0]
        if not all(line in block for line in EXPECTED_API_REPORT):
            found.append(API_HEADER + "\n" + block)
    return found


def result_of(proc) -> dict:
    lines = [line for line in proc.stdout.splitlines() if line.startswith("RESULT ")]
    assert lines, f"no result (rc {proc.returncode}):\n{proc.stdout[-2000:]}\n{proc.stderr[-4000:]}"
    return json.loads(lines[-1][len("RESULT "):])


@pytest.fixture(scope="module")
def pocl_reference(tmp_path_factory) -> dict:
    """The script's results on the default (PoCL) device (in a subprocess, like the oclgrind runs)."""
    proc, _ = run(tmp_path_factory.mktemp("reference"), None, BODY)
    assert proc.returncode == 0, proc.stderr[-4000:]
    out = result_of(proc)
    assert "Oclgrind" not in out["device"]
    return out


def compare(result: dict, reference: dict) -> None:
    assert "Oclgrind" in result["device"], result["device"]
    assert set(result) == set(reference)
    for key, ref in reference.items():
        if key == "device":
            continue
        if key.startswith("fit-finite"):
            assert result[key] is True and ref is True, key
            continue
        ours, ref = np.array(result[key], float), np.array(ref, float)
        assert np.isfinite(ours).all(), key
        scale = np.abs(ref).max()
        assert scale > 0, key
        tol = 1e-9 if key.split("-")[1] == "double" else 2e-4
        # the fit's error sums are large numbers of terms: compare each relative to itself
        np.testing.assert_allclose(ours, ref, rtol=tol, atol=tol * scale * 1e-3, err_msg=key)


@pytest.mark.parametrize("flags", [MEMCHECK_FLAGS, UNINIT_FLAGS], ids=["memcheck-api-races", "uninitialized"])
def test_fit_kernels_and_probes_clean_under_oclgrind(tmp_path, flags, pocl_reference):
    proc, found = run(tmp_path, flags, SHIM + BODY)
    assert not found, "oclgrind reported:\n\n" + "\n\n".join(found[:20])
    assert proc.returncode == 0, proc.stderr[-4000:]
    compare(result_of(proc), pocl_reference)


def test_checker_reports_invalid_read_in_vector_code(tmp_path):
    proc, found = run(tmp_path, MEMCHECK_FLAGS, CHECKER, "oob")
    assert proc.returncode == 0 and "DONE" in proc.stdout, proc.stderr[-2000:]
    assert any("Invalid read" in f for f in found), found


def test_checker_reports_uninitialised_values(tmp_path):
    proc, found = run(tmp_path, UNINIT_FLAGS, CHECKER, "uninit")
    assert proc.returncode == 0 and "DONE" in proc.stdout, proc.stderr[-2000:]
    assert any("Uninitialized value" in f for f in found), found


def test_checker_reports_api_errors(tmp_path):
    proc, found = run(tmp_path, MEMCHECK_FLAGS, CHECKER, "api")
    assert proc.returncode == 0 and "DONE" in proc.stdout, proc.stderr[-2000:]
    assert any("clEnqueueNDRangeKernel" in f for f in found), found
