"""benchmarks/ablation.py: which runs are trained again."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
import torch

from ltcrender import CaptureSetup
from reconstruct.model import ReconstructionModel
from reconstruct.network import SVBRDFNet

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import ablation  # noqa: E402


@pytest.fixture
def run(tmp_path):
    torch.manual_seed(0)
    net = SVBRDFNet(width=4, enc_blocks=[1], middle_blocks=1, dec_blocks=[1])
    ReconstructionModel(net, torch.full((3, 8, 8), 0.5), CaptureSetup(), {"size": 16, "steps": 7}).save(
        tmp_path / "model.pt")
    return tmp_path


def test_finished_steps_reads_the_exported_model(run, tmp_path):
    assert ablation.finished_steps(run) == 7
    assert ablation.finished_steps(tmp_path / "not_started") == 0


def test_a_model_file_that_does_not_load_stops_instead_of_retraining(run):
    path = run / "model.pt"
    path.write_bytes(path.read_bytes()[:200])
    with pytest.raises(SystemExit) as info:
        ablation.finished_steps(run)
    assert str(path) in str(info.value.code) and "delete" in str(info.value.code)


def test_a_bug_while_loading_is_not_taken_for_a_missing_run(run, monkeypatch):
    def broken(path):
        raise TypeError("a bug in the code")

    monkeypatch.setattr(ablation, "load_model", broken)
    with pytest.raises(TypeError, match="a bug in the code"):
        ablation.finished_steps(run)
