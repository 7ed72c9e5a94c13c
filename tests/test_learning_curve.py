"""benchmarks/learning_curve.py: the power-law fit against curves with known parameters."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

from learning_curve import fit_power_law, samples_to  # noqa: E402


@pytest.mark.parametrize("a, b, c", [(0.0, 3.4, 0.28), (0.06, 2.0, 0.45)])
def test_the_fit_recovers_a_noiseless_power_law_and_its_samples_to_a_target(a, b, c):
    n = np.geomspace(1.6e4, 6.4e4, 25)
    err = a + b * n ** -c
    fa, fb, fc = fit_power_law(n, err)
    assert abs(fa - a) < 2e-3 and abs(fc - c) / c < 0.05
    target = a + 0.5 * (err.min() - a)  # beyond the data: an extrapolation
    assert samples_to(target, fa, fb, fc) == pytest.approx(((target - a) / b) ** (-1 / c), rel=0.1)
    assert samples_to(a - 0.01, fa, fb, fc) == float("inf")  # below the floor: never


def test_the_pure_power_law_has_no_floor():
    n = np.geomspace(1e4, 1e5, 10)
    a, b, c = fit_power_law(n, 0.05 + n ** -0.3, with_floor=False)
    assert a == 0.0 and c > 0
