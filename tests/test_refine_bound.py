"""benchmarks/refine_bound.py's row: the Wiener averages as ratios of the network's, the shares seen."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

from bench_refine import SEEN_ROW, wiener_row  # noqa: E402
from refine_bound import bound_row  # noqa: E402


def _maps(values: tuple[float, float, float, float], average: float | None = None) -> dict[str, float]:
    out = dict(zip(("normal", "diffuse", "roughness", "specular"), values, strict=True))
    if average is not None:
        out["average"] = average
    return out


def test_bound_row_gives_each_wiener_average_over_the_networks():
    rows = [("network", _maps((0.0744, 0.0748, 0.1517, 0.0970), 0.0995)),
            (SEEN_ROW, _maps((0.11, 0.24, 0.07, 0.09))),
            (wiener_row("linearised image"), _maps((0.0699, 0.0645, 0.1182, 0.0923), 0.0863)),
            (wiener_row("actual residual"), _maps((0.0727, 0.0699, 0.1644, 0.0972), 0.1011))]
    cells = [c.strip() for c in bound_row("shipped", rows).strip("|").split("|")]
    assert cells[0] == "shipped"
    assert cells[1:6] == ["0.0744", "0.0748", "0.1517", "0.0970", "0.0995"]
    assert cells[6] == "11 / 24 / 7 / 9 %"
    assert cells[7:] == [f"{0.0863 / 0.0995:.3f}x", f"{0.1011 / 0.0995:.3f}x"] == ["0.867x", "1.016x"]
