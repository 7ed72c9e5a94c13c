"""benchmarks/tilt_probe.py's features: exposure-free, and the window ratios albedo-free."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

from tilt_probe import NEIGHBOURHOOD, explained, features  # noqa: E402


def test_features_ignore_exposure_and_their_ratios_ignore_a_channel_gain():
    image = torch.rand(2, 3, 12, 10, generator=torch.Generator().manual_seed(0)) + 0.1
    f = features(image)
    window = 3 * NEIGHBOURHOOD ** 2
    assert f.shape == (2, 2 * window + 6, 12 * 10)
    assert torch.allclose(features(4.0 * image), f, rtol=1e-5, atol=1e-6)
    tinted = image.clone()
    tinted[:, 0] *= 3.0
    g = features(tinted)
    assert torch.allclose(g[:, window:2 * window], f[:, window:2 * window], rtol=1e-5, atol=1e-6)
    assert not torch.allclose(g[:, :window], f[:, :window])
    assert torch.equal(f[:, -1], torch.ones(2, 120))


def test_explained_is_one_for_the_truth_and_zero_for_the_flat_normal():
    target = torch.randn(50, 2, generator=torch.Generator().manual_seed(1)).double()
    assert explained(target, target) == [1.0, 1.0]
    assert explained(torch.zeros_like(target), target) == pytest.approx([0.0, 0.0], abs=1e-12)
