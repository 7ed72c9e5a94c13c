"""benchmarks/rough_snap.py: the what-if rule touches only rough pixels the model reads as dielectric."""

from __future__ import annotations

import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

from rough_snap import DIELECTRIC_F0, snap_rough_dielectrics  # noqa: E402


def test_the_rule_sets_a_dielectric_f0_on_rough_hedged_pixels_only():
    pred = torch.zeros(1, 10, 2, 2)
    pred[0, 2] = 1.0
    pred[0, 6] = torch.tensor([[0.9, 0.9], [0.5, 0.9]])  # three rough pixels, one glossy
    pred[0, 7:10] = torch.tensor([[0.12, 0.6], [0.12, 0.19]])  # hedged, metal, glossy hedged, hedged
    out = snap_rough_dielectrics(pred)
    expected = torch.tensor([[DIELECTRIC_F0, 0.6], [0.12, DIELECTRIC_F0]])
    assert torch.allclose(out[0, 7:10], expected.expand(3, 2, 2))
    assert torch.equal(out[:, :7], pred[:, :7])  # no other map touched
    assert torch.equal(pred[0, 7, 0, 0], torch.tensor(0.12))  # the input is left as it was
