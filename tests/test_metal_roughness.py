"""benchmarks/metal_roughness.py's bins on cases with a known answer."""

import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

from metal_roughness import roughness_bins  # noqa: E402


def uniform_metal(roughness: float, size: int = 8) -> torch.Tensor:
    maps = torch.zeros(1, 10, size, size)
    maps[:, 2] = 1.0
    maps[:, 6] = roughness
    maps[:, 7:10] = torch.tensor([0.9, 0.7, 0.3]).view(1, 3, 1, 1)  # gold-like, no diffuse
    return maps


def test_a_correct_prediction_has_no_error_and_is_taken_for_a_metal():
    maps = torch.cat([uniform_metal(0.2), uniform_metal(0.8)])
    rows = roughness_bins(maps.clone() + torch.cat([torch.zeros(1, 10, 8, 8), 1e-3 * torch.ones(1, 10, 8, 8)]), maps)
    assert [r["bin"] for r in rows] == [(0.0, 0.3), (0.7, 0.85)]
    assert all(r["share"] == 0.5 and r["taken"] == 1.0 for r in rows)
    assert rows[0]["error_share"] == 0.0 and rows[1]["error_share"] == 1.0


def test_a_metal_taken_for_a_dielectric_counts_as_not_taken_and_holds_the_error():
    maps = torch.cat([uniform_metal(0.2), uniform_metal(0.8)])
    pred = maps.clone()
    pred[1, 3:6], pred[1, 7:10] = maps[1, 7:10], 0.04  # the second as a dielectric of the same colour
    rows = roughness_bins(pred, maps)
    assert rows[0]["taken"] == 1.0 and rows[1]["taken"] == 0.0
    assert rows[1]["error_share"] == 1.0 and rows[1]["diffuse"] > 0.5 and rows[1]["specular"] > 0.3
