"""benchmarks/rough_prior.py: pixels counted per roughness band and their specular shares."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

from rough_prior import band_rows  # noqa: E402


def cells(row: str) -> list[str]:
    return [c.strip() for c in row.strip("|").split("|")]


def test_band_rows_count_the_pixels_and_split_their_specular():
    maps = torch.zeros(2, 10, 4, 4)
    maps[:, 6] = 0.8  # every pixel rough
    maps[:, 6, 0] = 0.2  # but each material's first row glossy: a quarter of the pixels
    maps[0, 7:10] = 0.04  # a dielectric
    maps[1, 7:10] = 0.5  # a metal
    maps[1, 7:10, :, 0] = 0.1  # whose first column is in between
    low, middle, high = (cells(r) for r in band_rows("x", maps))
    # glossy: 4 pixels at 0.04, 1 at 0.1 and 3 at 0.5 of 8 (12.5 % prints as 12)
    assert low[1:] == ["0.0 to 0.4", "25 %", f"{(4 * 0.04 + 0.1 + 3 * 0.5) / 8:.3f}", "50 %", "12 %", "38 %"]
    assert middle[1:3] == ["0.4 to 0.7", "0 %"] and middle[3] == ""
    # rough: 12 dielectric pixels, 3 at 0.1 and 9 at 0.5 of 24
    assert high[1:] == ["0.7 to 1.0", "75 %", f"{(12 * 0.04 + 3 * 0.1 + 9 * 0.5) / 24:.3f}", "50 %", "12 %", "38 %"]


def test_roughness_one_falls_in_the_last_band():
    maps = torch.zeros(1, 10, 2, 2)
    maps[:, 6] = 1.0
    assert cells(band_rows("x", maps)[-1])[2] == "100 %"


def test_rough_specular_averages_over_the_truths_rough_pixels_only():
    from rough_prior import rough_specular

    maps = torch.zeros(2, 10, 2, 2)
    maps[0, 6] = torch.tensor([[0.9, 0.9], [0.1, 0.1]])  # rough top row
    maps[0, 7:10] = 0.04
    pred = maps.clone()
    pred[0, 7:10, 0] = 0.2  # wrong on the rough pixels ...
    pred[0, 7:10, 1] = 0.9  # ... and, ignored, on the glossy ones
    out = rough_specular(maps, pred)
    assert out[1] is None  # no rough pixel
    assert out[0][0] == pytest.approx(0.04) and out[0][1] == pytest.approx(0.2)
