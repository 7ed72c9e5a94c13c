"""The paired ship test (benchmarks/ship_test.py), ``metrics.paired_difference`` and bench_model's
capture re-render error on cases with a known answer."""

import sys
from pathlib import Path

import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

from ship_test import (  # noqa: E402
    HELD_OUT,
    OUTSIDE,
    OUTSIDE_B,
    map_rows,
    paired_rows,
    per_material_relight,
    per_material_rows,
    ship_decision,
)

from reconstruct.metrics import paired_difference  # noqa: E402


def test_paired_difference_is_the_mean_difference_with_its_standard_error():
    reference = torch.tensor([0.2, 0.1, 0.3, 0.25])
    shift = torch.tensor([-0.01, -0.03, 0.01, -0.01])  # mean -0.01, sample std sqrt(0.0008 / 3)
    mean, half, n = paired_difference(reference, reference + shift)
    assert n == 4 and mean == pytest.approx(-0.01, abs=1e-7)
    assert half == pytest.approx(1.96 * (0.0008 / 3) ** 0.5 / 2, rel=1e-5)
    assert paired_difference(reference, reference + shift, z=2.0)[1] == pytest.approx(half * 2 / 1.96, rel=1e-6)


def test_paired_difference_drops_nan_pairs_and_needs_two_for_an_interval():
    a = torch.tensor([0.1, float("nan"), 0.3])
    b = torch.tensor([0.2, 0.5, float("nan")])
    mean, half, n = paired_difference(a, b)
    assert n == 1 and mean == pytest.approx(0.1) and half != half


def test_pairing_removes_the_spread_between_materials():
    # materials differ by far more than the models do: unpaired, no difference shows; paired, it does
    generator = torch.Generator().manual_seed(0)
    shipped = 0.05 + 0.2 * torch.rand(48, generator=generator, dtype=torch.float64)
    candidate = shipped - 0.002 + 0.001 * torch.randn(48, generator=generator, dtype=torch.float64)
    mean, half, _ = paired_difference(shipped, candidate)
    assert mean + half < 0
    unpaired_se = float((shipped.var() / 48 + candidate.var() / 48).sqrt())
    assert abs(mean) < 1.96 * unpaired_se


def decision(held_v1, held_v2, outside):
    return ship_decision({HELD_OUT[0]: torch.tensor(held_v1, dtype=torch.float64),
                          HELD_OUT[1]: torch.tensor(held_v2, dtype=torch.float64),
                          OUTSIDE: torch.tensor(outside, dtype=torch.float64)})


def test_a_candidate_better_everywhere_ships():
    ships, why = decision([-0.01, -0.02, -0.005], [-0.01, 0.0], [-0.003, -0.001, 0.001])
    assert ships and "held-out -0.0090" in why  # the pooled mean of five


def test_a_candidate_worse_on_the_outside_set_does_not_ship():
    ships, _ = decision([-0.01, -0.02, -0.005], [-0.01, 0.0], [0.003, -0.001, 0.001])
    assert not ships


def test_a_candidate_worse_on_one_generator_beyond_its_interval_does_not_ship():
    # the pooled held-out mean is better, but v2 is worse on every material
    ships, why = decision([-0.05, -0.04, -0.06, -0.05], [0.010, 0.011, 0.012], [-0.01, -0.02])
    assert not ships and HELD_OUT[1] in why


def test_the_capture_re_render_error_is_zero_for_the_images_own_maps_and_grows_with_a_wrong_map():
    from types import SimpleNamespace

    from bench_model import capture_rerender_error

    from ltcrender.geometry import CaptureSetup
    from reconstruct import procedural
    from reconstruct.evaluation import render_images

    maps = procedural.generate_batch([700_000_000, 700_000_001], 16)
    model = SimpleNamespace(pattern=torch.rand(3, 16, 16, generator=torch.Generator().manual_seed(0)),
                            setup=CaptureSetup(), pattern_kind="learned")
    images = render_images(maps, model.pattern, model.setup, "ltc", kind="learned")
    assert capture_rerender_error(maps, images, model) < 1e-6
    darker = maps.clone()
    darker[:, 3:6] *= 0.5
    darker[:, 7:10] *= 0.5
    assert capture_rerender_error(darker, images, model) > 0.1


def test_paired_rows_count_where_the_candidate_is_lower():
    scores = {"a": {"shipped": torch.tensor([0.2, 0.1, 0.3], dtype=torch.float64),
                    "candidate": torch.tensor([0.1, 0.2, 0.25], dtype=torch.float64)}}
    (row,) = paired_rows(scores)
    assert row.startswith("| a | 3 | 0.2000 | 0.1833 | -0.0167 +- ") and row.endswith("| 2 of 3 |")


def test_map_rows_give_the_truth_no_error_and_a_flat_normal_no_tilt_explained():
    from reconstruct import procedural

    maps = procedural.generate_batch(procedural.test_seeds(2), 16)
    flat = maps.clone()
    flat[:, 0:3] = torch.tensor([0.0, 0.0, 1.0]).view(1, 3, 1, 1)
    truth_row, flat_row = map_rows("s", {"truth": maps, "flat": flat}, maps)
    assert truth_row == "| s | truth | 0.0000 | 0.0000 | 0.0000 | 0.0000 | 0.0000 | 100 % | 100 % |"
    cells = flat_row.split(" | ")
    assert float(cells[2]) > 0 and cells[3:6] == ["0.0000"] * 3 and flat_row.endswith("| 0 % | 0 % |")
    assert float(cells[6]) == pytest.approx(float(cells[2]) / 4, abs=1e-4)  # the average of the four


def test_novel_light_errors_per_material_are_zero_for_the_truth_and_positive_for_a_wrong_one():
    from ltcrender.geometry import CaptureSetup
    from reconstruct import procedural

    maps = procedural.generate_batch(procedural.test_seeds(2), 16)
    wrong = maps.clone()
    wrong[1, 3:6] = (wrong[1, 3:6] * 0.5).clamp(0, 1)
    errors = per_material_relight(wrong, maps, CaptureSetup())
    assert errors.shape == (2,) and errors[0] == 0 and errors[1] > 0.01


def test_per_material_rows_show_which_map_of_which_material_moved():
    from reconstruct import procedural

    maps = procedural.generate_batch([700_000_000, 700_000_001], 16)
    maps[1, 6] = 0.4
    candidate = maps.clone()
    candidate[1, 6] = 0.5  # the second material's roughness (stored linear) off by 0.1, nothing else
    rows = per_material_rows(["a", "b"], {"shipped": maps, "candidate": candidate}, maps)
    cells = [[c.strip() for c in row.strip("|").split("|")] for row in rows]
    assert cells[0] == ["a", "0.0000", "0.0000", "+0.0000", "+0.0000", "+0.0000", "+0.0000", "+0.0000"]
    assert cells[1][0] == "b" and cells[1][6] == "+0.1000" and cells[1][4:6] + cells[1][7:] == ["+0.0000"] * 3
    assert float(cells[1][3]) == pytest.approx(0.025, abs=2e-4)  # the average of the four maps' RMSE


def test_the_second_outside_set_is_reported_but_not_part_of_the_decision():
    differences = {HELD_OUT[0]: torch.tensor([-0.01, -0.02, -0.005], dtype=torch.float64),
                   HELD_OUT[1]: torch.tensor([-0.01, 0.0], dtype=torch.float64),
                   OUTSIDE: torch.tensor([-0.003, -0.001, 0.001], dtype=torch.float64)}
    ships, why = ship_decision(differences)
    worse_b = {**differences, OUTSIDE_B: torch.tensor([0.05, 0.06, 0.05], dtype=torch.float64)}
    assert ship_decision(worse_b) == (ships, why) and ships
