"""benchmarks/gpu_check.py (scripts/gpu_check.sh): its no-GPU line, and its figures and report
measured on the CPU with a tiny configuration: the step, and the renderer's paths timed alone (the
OpenCL op in this process and in a child that LTCRENDER_DEVICE points at a device, the oracle)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

import gpu_check  # noqa: E402

from reconstruct import training  # noqa: E402

TINY_NET = {"width": 4, "enc_blocks": [1], "middle_blocks": 1, "dec_blocks": [1]}


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has CUDA")
def test_script_without_a_gpu_prints_one_line_and_exits_0():
    result = subprocess.run(["bash", str(ROOT / "scripts" / "gpu_check.sh"), "--steps", "1"], cwd=ROOT,
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip().splitlines() == [gpu_check.NO_GPU_LINE]


def test_no_gpu_branch_of_main(monkeypatch, capsys):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    assert gpu_check.main(["--steps", "3"]) == 0
    assert capsys.readouterr().out.strip() == gpu_check.NO_GPU_LINE


def test_tiny_cpu_measurement_and_its_report(tmp_path):
    config = training.load_config(None, {"out": str(tmp_path), "steps": 1000, "size": 16, "batch": 2,
                                         "pattern_size": 8, "device": "cpu", "network": TINY_NET})
    figures = gpu_check.measure(config, steps=3, warmup=1, minutes=5)
    assert figures["steps"] == 3 and figures["device"] == "CPU" and figures["peak_gpu_bytes"] is None
    assert set(figures["split"]) == set(gpu_check.PHASES)
    assert figures["split"]["staging"] == 0.0  # nothing crosses on the CPU
    per_step = figures["seconds_per_step"]
    assert figures["samples_per_second"] == pytest.approx(2 / per_step)
    assert figures["projected_seconds"] == pytest.approx(1000 * per_step)
    # the phases are the step's parts: together no more than the step, most of it
    assert 0.5 * per_step < sum(figures["split"].values()) <= per_step * 1.001
    report = gpu_check.format_report(figures)
    for text in ("samples/s", "data", "render", "staging", "network", "critic", "peak GPU memory: n/a",
                 "projected wall time of 1000 steps"):
        assert text in report, text
    gpu = dict(figures, device="NVIDIA Test", peak_gpu_bytes=3 * 2 ** 30, projected_seconds=17 * 86400.0)
    lines = gpu_check.format_report(gpu).splitlines()
    assert lines[0] == "device: NVIDIA Test, renderer opencl"
    assert "3.00 GiB" in lines[3] and "17.0 days" in lines[4]
    share = 100 * (figures["split"]["render"] + figures["split"]["staging"]) / per_step
    assert f"renderer + staging {share:.1f} % of a step" in lines[5]


def test_renderer_paths_on_the_cpu_and_their_report(tmp_path):
    config = training.load_config(None, {"out": str(tmp_path), "steps": 1000, "size": 16, "batch": 2,
                                         "pattern_size": 8, "device": "cpu", "network": TINY_NET})
    rows = gpu_check.measure_paths(config, repeats=2)
    here, oracle = rows[0], rows[-1]
    assert here["own"] and not oracle["own"] and oracle["label"] == "torch oracle on cpu"
    assert "no copies on the CPU" in here["label"]
    for row in (here, oracle):
        assert len(row["times"]) == 2 and all(t > 0 for t in row["times"])
    devices = gpu_check.opencl_devices()
    if not any(d["gpu"] for d in devices):
        assert [r for r in rows if r["times"] is None] == [
            {"label": "OpenCL on the GPU", "times": None, "note": "pyopencl lists no GPU device"}]
    # a made-up step of 1 s: the oracle's share is its time over the step with the OpenCL op swapped for it
    report = gpu_check.paths_report(rows, {"seconds_per_step": 1.0})
    t_here, t_oracle = (sorted(r["times"])[0] + sorted(r["times"])[1] for r in (here, oracle))
    share = 100 * (t_oracle / 2) / (1.0 - t_here / 2 + t_oracle / 2)
    assert f"torch oracle on cpu: {t_oracle / 2:.4f} s" in report and f"{share:.1f} % of a step" in report
    assert "<- the step's renderer" in report.splitlines()[1]
    assert report.splitlines()[-1].startswith("fastest renderer path: OpenCL on the host")
    # the OpenCL path of another device runs in a child process that LTCRENDER_DEVICE points at it
    child = gpu_check.child_times(config, devices[0]["select"], repeats=1)
    assert child["device"] == devices[0]["name"] and len(child["times"]) == 1 and child["times"][0] > 0
    with pytest.raises(RuntimeError, match="LTCRENDER_DEVICE=no such device"):
        gpu_check.child_times(config, "no such device", repeats=1)
