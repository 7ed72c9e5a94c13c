"""The exact and point-light kernels under the oclgrind simulator (slow: ``pytest -m oclgrind``).

``oclgrind CMD`` preloads its own OpenCL runtime, so inside CMD the only platform is
"Oclgrind" (``LTCRENDER_DEVICE=Oclgrind`` is set as well, so that a run which somehow still saw
PoCL fails instead of checking nothing). The script renders a tiny case (2 x 2 maps, batch 2,
2 x 2 pattern; supersample 1 and 3, the latter exercising the zero-padded vector lanes) with
``render_exact``, ``render_exact_scalar`` and ``render_point_light`` in float and double, and
``render_exact_adaptive`` (image and parts) on a 16 x 16 pattern at block levels 1 and 2.

Checks: oclgrind's memory checker (every out-of-bounds or invalid access is reported), its API
checker and its data-race detector report nothing; the results equal the PoCL ones, so every
output texel was written and computed correctly. Uninitialised values: ``--uninitialized`` is
run too; oclgrind 21.10 (Debian) crashes in that plugin on any vec3 / undef-lane shufflevector
code (a bug of that build, shown by a four-line float3 probe kernel), in which case that test is
skipped with the reason, and it fails on any reported uninitialised value otherwise.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap

import numpy as np
import pytest

pytestmark = [
    pytest.mark.oclgrind,
    pytest.mark.skipif(shutil.which("oclgrind") is None, reason="oclgrind is not installed"),
]

TIMEOUT_S = 900

SCRIPT = textwrap.dedent(
    """
    import json
    import sys

    import torch

    from ltcrender import runtime
    from ltcrender.exact import render_exact, render_exact_adaptive, render_exact_scalar, render_point_light

    def case():
        svbrdf = torch.zeros(2, 10, 2, 2, dtype=torch.float64)
        n = torch.tensor([[0.1, -0.2, 1.0], [0.0, 0.0, 1.0], [-0.3, 0.1, 1.0], [0.2, 0.2, 1.0]], dtype=torch.float64)
        n = n / n.norm(dim=1, keepdim=True)
        svbrdf[:, 0:3] = n.T.reshape(3, 2, 2)
        svbrdf[:, 3:6] = torch.linspace(0.1, 0.9, 12, dtype=torch.float64).reshape(3, 2, 2)
        svbrdf[0, 6] = torch.tensor([[0.0, 0.2], [0.5, 1.0]], dtype=torch.float64)
        svbrdf[1, 6] = 0.3
        svbrdf[:, 7:10] = torch.linspace(0.02, 0.8, 12, dtype=torch.float64).reshape(3, 2, 2)
        svbrdf[1, 3:6] *= 0.5
        pattern = torch.linspace(0, 1, 12, dtype=torch.float64).reshape(3, 2, 2)
        return svbrdf, pattern

    def run():
        svbrdf, pattern = case()
        out = {"device": runtime.get_runtime().description}
        for precision in ("float", "double"):
            for ss in (1, 3):
                out[f"exact_{precision}_{ss}"] = render_exact(
                    svbrdf, pattern, supersample=ss, precision=precision).double().flatten().tolist()
            out[f"scalar_{precision}"] = render_exact_scalar(
                svbrdf, pattern, supersample=3, precision=precision).double().flatten().tolist()
            out[f"point_{precision}"] = render_point_light(
                svbrdf, (0.1, -0.2, 0.9), 2.0, precision=precision).double().flatten().tolist()
            # the adaptive form on a 16 x 16 pattern: levels 1 and 2, windows and holes
            fine = torch.linspace(0, 1, 3 * 16 * 16, dtype=torch.float64).reshape(3, 16, 16).roll(37)
            for level in (1, 2):
                for parts in (False, True):
                    out[f"adaptive_{precision}_{level}_{int(parts)}"] = render_exact_adaptive(
                        svbrdf, fine, supersample=2, precision=precision, parts=parts,
                        max_level=level).double().flatten().tolist()
        return out

    if __name__ == "__main__":
        print("RESULT " + json.dumps(run()))
    """
)

# A float3 kernel that oclgrind 21.10's --uninitialized plugin crashes on (vec3 shufflevector).
PROBE_SCRIPT = textwrap.dedent(
    """
    import numpy as np
    import pyopencl as cl
    ctx = cl.Context([cl.get_platforms()[0].get_devices()[0]])
    queue = cl.CommandQueue(ctx)
    src = '''__kernel void k(__global const float *a, __global float *out) {
        int g = get_global_id(0);
        float3 t = (float3)(a[3 * g], a[3 * g + 1], a[3 * g + 2]);
        float3 u = t * t;
        out[g] = u.x + u.z;
    }'''
    prg = cl.Program(ctx, src).build()
    a = np.arange(12, dtype=np.float32)
    mf = cl.mem_flags
    buf = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=a)
    out = cl.Buffer(ctx, mf.WRITE_ONLY, size=16)
    prg.k(queue, (4,), (4,), buf, out)
    res = np.empty(4, np.float32)
    cl.enqueue_copy(queue, res, out)
    print("PROBE", res.tolist())
    """
)


def _run_under_oclgrind(tmp_path, flags: list[str], script: str) -> tuple[subprocess.CompletedProcess, str]:
    log = tmp_path / "oclgrind.log"
    path = tmp_path / "script.py"
    path.write_text(script)
    env = dict(os.environ, LTCRENDER_DEVICE="Oclgrind")
    proc = subprocess.run(["oclgrind", "--log", str(log), *flags, sys.executable, str(path)],
                          capture_output=True, text=True, timeout=TIMEOUT_S, env=env,
                          cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    return proc, log.read_text() if log.exists() else ""


def _reports(log: str) -> list[str]:
    """oclgrind's messages (blank-line separated blocks), less the runtime's device-info probes.

    pyopencl and ltcrender.runtime query device properties that oclgrind's OpenCL 1.2 device
    does not know (CL_INVALID_VALUE from clGetDeviceInfo, reported by --check-api): not a
    kernel problem, so those blocks are left out; every other message counts.
    """
    blocks = [b.strip() for b in log.split("\n\n") if b.strip()]
    return [b for b in blocks if "Function: clGetDeviceInfo" not in b]


def _result(proc: subprocess.CompletedProcess) -> dict:
    lines = [line for line in proc.stdout.splitlines() if line.startswith("RESULT ")]
    assert lines, f"no result (rc {proc.returncode}):\n{proc.stdout[-2000:]}\n{proc.stderr[-4000:]}"
    return json.loads(lines[-1][len("RESULT "):])


def _pocl_reference() -> dict:
    namespace: dict = {}
    exec(compile(SCRIPT, "oclgrind_script", "exec"), namespace)  # same inputs, this process's device
    return namespace["run"]()


def test_kernels_clean_under_oclgrind_memory_api_and_race_checks(tmp_path):
    proc, log = _run_under_oclgrind(tmp_path, ["--check-api", "--data-races"], SCRIPT)
    result = _result(proc)
    assert proc.returncode == 0, proc.stderr[-4000:]
    assert "Oclgrind" in result["device"], result["device"]
    reports = _reports(log + "\n\n" + proc.stderr)
    reports = [r for r in reports if any(w in r.lower() for w in ("invalid", "uninitiali", "race", "error"))]
    assert not reports, "\n\n".join(reports)
    reference = _pocl_reference()
    assert "Oclgrind" not in reference["device"]
    for key, values in reference.items():
        if key == "device":
            continue
        tol = 1e-12 if "double" in key else 2e-5
        if key.startswith("adaptive_float"):
            # float rounding of the mirror point may move a window's edge by a block: another valid
            # sum, within the adaptive form's own discretisation error (BENCHMARKS.md exact-adaptive)
            tol = 1e-3
        ours, ref = np.array(result[key]), np.array(values)
        assert ref.max() > 0
        assert np.allclose(ours, ref, rtol=tol, atol=tol * ref.max()), key


def test_kernels_report_no_uninitialized_values_under_oclgrind(tmp_path):
    proc, log = _run_under_oclgrind(tmp_path, ["--uninitialized"], SCRIPT)
    if proc.returncode != 0 and "RESULT " not in proc.stdout:
        probe, _ = _run_under_oclgrind(tmp_path, ["--uninitialized"], PROBE_SCRIPT)
        if probe.returncode != 0 and "PROBE" not in probe.stdout:
            pytest.skip("this oclgrind's --uninitialized plugin crashes on any float3 kernel (known bug of "
                        f"oclgrind 21.10: probe rc {probe.returncode}); memory checks run in the other test")
    result = _result(proc)
    assert proc.returncode == 0, proc.stderr[-4000:]
    assert "Oclgrind" in result["device"]
    reports = [r for r in _reports(log + "\n\n" + proc.stderr) if "uninitiali" in r.lower() or "invalid" in r.lower()]
    assert not reports, "\n\n".join(reports)
