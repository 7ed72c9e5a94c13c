"""``reconstruct.refine``: maps refined against a photo through the OpenCL backward to the maps,
on synthetic cases with a known answer (32 x 32 procedural materials, LTC-rendered photos)."""

from __future__ import annotations

import pytest
import torch

from ltcrender import CaptureSetup, render
from reconstruct.identifiability import encoded_parts
from reconstruct.metrics import map_rmse
from reconstruct.procedural import generate_batch
from reconstruct.refine import RefineOptions, clip_mask, prior_whitening, refine, rerender_error

SETUP = CaptureSetup()


def pattern() -> torch.Tensor:
    y, x = torch.meshgrid(torch.linspace(0, 1, 32), torch.linspace(0, 1, 32), indexing="ij")
    return torch.stack([0.2 + 0.7 * x, 0.9 - 0.6 * y, 0.5 + 0.4 * torch.sin(6 * x * y)]).contiguous()


def truth(seeds=(3, 8)) -> torch.Tensor:
    maps = generate_batch(list(seeds), 32)
    maps[:, 3:10] = maps[:, 3:10].clamp(0.02, 0.98)
    return maps


def perturbed(maps: torch.Tensor) -> torch.Tensor:
    """A wrong start: diffuse too dark, roughness shifted, normals flattened."""
    start = maps.clone()
    start[:, 3:6] *= 0.6
    start[:, 6] = (start[:, 6] + 0.15).clamp(0.05, 0.95)
    start[:, 0:3] = torch.nn.functional.normalize(start[:, 0:3] * torch.tensor([0.5, 0.5, 1.0])[None, :, None, None],
                                                  dim=1)
    return start


def test_refinement_lowers_the_rerender_error_and_moves_towards_the_answer():
    gt = truth()
    photo = render(gt, pattern(), SETUP)
    start = perturbed(gt)
    result = refine(start, photo, pattern(), SETUP, RefineOptions(steps=80, time_limit=None, gains=False))
    assert result.svbrdf.shape == gt.shape and result.steps == 80 and result.stopped == "steps"
    assert (result.error_after < 0.5 * result.error_before).all()
    assert torch.allclose(result.error_before, rerender_error(start, photo, pattern(), SETUP))
    before, after = map_rmse(start, gt), map_rmse(result.svbrdf, gt)
    assert after["average"] < before["average"]
    # the darkened albedo comes back where the prior lets it move that far (the default widths,
    # chosen on network predictions, hold the albedos tight)
    loose = refine(start, photo, pattern(), SETUP, RefineOptions(steps=80, time_limit=None, gains=False,
                                                                   prior_sigma=(0.05, 0.3, 0.1, 0.03)))
    assert map_rmse(loose.svbrdf, gt)["diffuse"] < 0.7 * before["diffuse"]
    # valid maps: unit normals, albedos and roughness in [0, 1]
    assert torch.allclose(result.svbrdf[:, 0:3].norm(dim=1), torch.ones(1), atol=1e-5)
    assert result.svbrdf[:, 3:10].min() >= 0 and result.svbrdf[:, 3:10].max() <= 1


@pytest.mark.parametrize("gains", [False, True])
def test_refinement_from_the_truth_stays_there(gains):
    """Starting from the truth on LTC-rendered inputs (the issue: within 0.01 RMSE): every pixel
    keeps the best parameters its own objective has seen, and the gains are solved in closed form,
    so nothing moves."""
    gt = truth()
    photo = render(gt, pattern(), SETUP)
    result = refine(gt, photo, pattern(), SETUP, RefineOptions(steps=60, time_limit=None, gains=gains))
    assert map_rmse(result.svbrdf, gt)["average"] <= 0.01
    assert torch.allclose(result.gains, torch.ones(2, 3), atol=1e-3)
    assert (result.error_after <= 1e-3).all()


def test_unknown_gains_are_recovered():
    gt = truth()
    true_gains = torch.tensor([1.25, 1.0, 0.8])
    photo = render(gt, pattern(), SETUP) * true_gains[None, :, None, None]
    result = refine(gt, photo, pattern(), SETUP, RefineOptions(steps=20, time_limit=None))
    assert torch.allclose(result.gains, true_gains.expand(2, 3), rtol=2e-3)
    assert map_rmse(result.svbrdf, gt)["average"] <= 0.01
    assert (result.error_before > 0.1).all() and (result.error_after < 1e-3).all()


def test_masked_pixels_carry_no_data():
    """A clipped block of the photo, masked by clip_mask, leaves a refinement from the truth where
    it is; unmasked, the same block pulls the maps away."""
    gt = truth()
    photo = render(gt, pattern(), SETUP)
    photo[:, :, 4:12, 4:12] = 1.0  # clipped
    mask = clip_mask(photo)
    assert not mask[:, :, 4:12, 4:12].any() and mask.float().mean() > 0.9
    opts = RefineOptions(steps=30, time_limit=None, gains=False)
    masked = refine(gt, photo, pattern(), SETUP, opts, mask=mask)
    unmasked = refine(gt, photo, pattern(), SETUP, opts)
    assert map_rmse(masked.svbrdf, gt)["average"] <= 0.01
    assert map_rmse(unmasked.svbrdf, gt)["average"] > 2 * map_rmse(masked.svbrdf, gt)["average"] + 1e-3


def test_step_count_time_limit_and_progress():
    gt = truth()
    photo = render(gt, pattern(), SETUP)
    start = perturbed(gt)
    calls = []
    result = refine(start, photo, pattern(), SETUP, RefineOptions(steps=7, time_limit=None),
                    progress=lambda done, total, error: calls.append((done, total, error)))
    assert result.steps == 7 and result.stopped == "steps"
    assert [c[:2] for c in calls] == [(k, 7) for k in range(1, 8)] and all(c[2] > 0 for c in calls)
    # a time limit shorter than one step: stops at once, still full-resolution valid maps
    quick = refine(start, photo, pattern(), SETUP, RefineOptions(steps=500, time_limit=1e-6))
    assert quick.stopped == "time" and quick.steps < 500 and quick.seconds < 30
    assert quick.svbrdf.shape == gt.shape and torch.isfinite(quick.svbrdf).all()
    assert (quick.error_after <= quick.error_before + 1e-6).all()


def test_zero_steps_return_the_start():
    gt = truth()
    start = perturbed(gt)
    result = refine(start, render(gt, pattern(), SETUP), pattern(), SETUP, RefineOptions(steps=0))
    assert torch.equal(result.svbrdf, start) and result.steps == 0
    assert torch.equal(result.error_after, result.error_before)


def test_bad_arguments_raise():
    with pytest.raises(ValueError, match="steps"):
        RefineOptions(steps=-1)
    with pytest.raises(ValueError, match="time_limit"):
        RefineOptions(time_limit=0)
    with pytest.raises(ValueError, match="prior_sigma"):
        RefineOptions(prior_sigma=(0.1, 0.1))
    gt = truth()
    with pytest.raises(ValueError, match="same size"):
        refine(gt, torch.zeros(2, 3, 16, 16), pattern(), SETUP)


# --- tile by tile (refine_tiled): 64 x 64 maps on 32 x 32 tiles (3 x 3 tiles, 8 pixels' overlap) ---

def test_a_window_renders_as_its_part_of_the_whole_sample():
    from reconstruct.inference import tile_layout
    from reconstruct.refine import window_setup

    maps = truth((5,))
    maps = torch.nn.functional.interpolate(maps, scale_factor=2, mode="bilinear", align_corners=False)
    maps[:, 0:3] = torch.nn.functional.normalize(maps[:, 0:3], dim=1)
    whole = render(maps, pattern(), SETUP)
    layout = tile_layout(64, 32)
    assert len(layout) == 9
    for t in layout:
        rows, cols = t.window
        part = render(maps[..., rows, cols].contiguous(), pattern(), window_setup(SETUP, 64, t))
        assert torch.allclose(part, whole[..., rows, cols], atol=1e-6, rtol=1e-5), (t.top, t.left)
    # a window in the wrong place renders differently (the test can fail)
    wrong = layout[0]._replace(left=32)
    assert not torch.allclose(render(maps[..., :32, :32].contiguous(), pattern(), window_setup(SETUP, 64, wrong)),
                              whole[..., :32, :32], atol=1e-3)


def big(seeds=(3,)) -> torch.Tensor:
    maps = generate_batch(list(seeds), 64)
    maps[:, 3:10] = maps[:, 3:10].clamp(0.02, 0.98)
    return maps


def test_tiled_refinement_lowers_the_whole_rerender_error_within_its_budget():
    from reconstruct.refine import refine_tiled

    gt = big()
    photo = render(gt, pattern(), SETUP) * torch.tensor([1.1, 1.0, 0.9])[None, :, None, None]
    start = perturbed(gt)
    calls = []
    result = refine_tiled(start, photo, pattern(), SETUP, 32, RefineOptions(steps=180, time_limit=None),
                          progress=lambda *c: calls.append(c))
    assert result.tiles == 9 and result.steps == 180 and result.stopped == "steps"
    assert [c[0] for c in calls] == list(range(1, 181)) and {c[1] for c in calls} == {180}
    assert [c[3] for c in calls] == sorted(c[3] for c in calls) and {c[3] for c in calls} == set(range(1, 10))
    assert torch.allclose(result.error_before, rerender_error(start, photo, pattern(), SETUP))
    assert (result.error_after < 0.5 * result.error_before).all()
    # the whole sample's error of the returned maps, with its gains (what the tiles fitted, blended)
    assert torch.allclose(result.error_after, rerender_error(result.svbrdf, photo, pattern(), SETUP, result.gains),
                          rtol=1e-4)
    assert map_rmse(result.svbrdf, gt)["diffuse"] < map_rmse(start, gt)["diffuse"]
    assert torch.allclose(result.svbrdf[:, 0:3].norm(dim=1), torch.ones(1), atol=1e-5)
    # a time limit: every tile shares it, and the whole call keeps to it (a tile's last evaluation and
    # the final render and gains come after it)
    limit = 1.5
    quick = refine_tiled(start, photo, pattern(), SETUP, 32, RefineOptions(steps=100_000, time_limit=limit))
    assert quick.stopped == "time" and 0 < quick.steps < 100_000 and quick.seconds < limit + 1.5
    assert (quick.error_after < quick.error_before).all()


def test_tiled_refinement_from_the_truth_stays_there_and_finds_the_whole_samples_gains():
    from reconstruct.refine import refine_tiled

    gt = big()
    true_gains = torch.tensor([1.25, 1.0, 0.8])
    photo = render(gt, pattern(), SETUP) * true_gains[None, :, None, None]
    result = refine_tiled(gt, photo, pattern(), SETUP, 32, RefineOptions(steps=90, time_limit=None))
    assert map_rmse(result.svbrdf, gt)["average"] <= 0.01
    assert torch.allclose(result.gains, true_gains[None], rtol=2e-3)
    assert (result.error_after < 1e-3).all()


def test_tiled_zero_steps_and_one_tile():
    from reconstruct.refine import refine_tiled

    gt = big()
    start = perturbed(gt)
    photo = render(gt, pattern(), SETUP)
    zero = refine_tiled(start, photo, pattern(), SETUP, 32, RefineOptions(steps=0))
    assert torch.equal(zero.svbrdf, start) and zero.steps == 0 and torch.equal(zero.error_after, zero.error_before)
    # no larger than a tile: the whole-sample refinement itself
    opts = RefineOptions(steps=5, time_limit=None)
    one, whole = refine_tiled(start, photo, pattern(), SETUP, 64, opts), refine(start, photo, pattern(), SETUP, opts)
    assert one.tiles == 1 and torch.equal(one.svbrdf, whole.svbrdf)


def test_only_the_free_maps_move():
    gt = truth()
    start = perturbed(gt)
    result = refine(start, render(gt, pattern(), SETUP), pattern(), SETUP,
                    RefineOptions(steps=20, time_limit=None, free=("diffuse", "roughness")))
    assert torch.equal(result.svbrdf[:, 0:3], start[:, 0:3]) and torch.equal(result.svbrdf[:, 7:10], start[:, 7:10])
    assert not torch.equal(result.svbrdf[:, 3:7], start[:, 3:7])
    with pytest.raises(ValueError, match="free"):
        RefineOptions(free=("albedo",))


def test_prior_whitening_whitens_the_error_it_was_taken_from():
    gt = truth()
    start = perturbed(gt)
    start[:, 7:10] = (start[:, 7:10] * torch.linspace(0.6, 1.2, 32)).clamp(0.0, 1.0)  # every map off
    w = torch.tensor(prior_whitening(start, gt, loading=0.0), dtype=torch.float64)
    ep, et = encoded_parts(start.double()), encoded_parts(gt.double())
    e = torch.cat([et[m] - ep[m] for m in ("normal", "diffuse", "roughness", "specular")], 1)
    e = e.transpose(0, 1).reshape(10, -1)
    white = w @ e
    assert torch.allclose(white @ white.T / e.shape[1], torch.eye(10, dtype=torch.float64), atol=1e-6)
    assert torch.allclose(w, torch.tril(w))  # the inverse of a Cholesky factor
    with pytest.raises(ValueError, match="no error"):
        prior_whitening(gt, gt)


def test_a_diagonal_whitening_is_the_per_map_widths():
    gt = truth()
    start = perturbed(gt)
    photo = render(gt, pattern(), SETUP)
    widths = (0.05, 0.04, 0.1, 0.03)
    per_channel = [widths[0]] * 3 + [widths[1]] * 3 + [widths[2]] + [widths[3]] * 3
    diagonal = tuple(tuple((1 / per_channel[i] if i == j else 0.0) for j in range(10)) for i in range(10))
    by_widths = refine(start, photo, pattern(), SETUP, RefineOptions(steps=20, time_limit=None, prior_sigma=widths))
    by_matrix = refine(start, photo, pattern(), SETUP, RefineOptions(steps=20, time_limit=None,
                                                                     prior_sigma=widths, prior_whitening=diagonal))
    # the same objective (Adam's float32 steps apart by rounding: the losses agree to 1e-4)
    assert by_widths.losses == pytest.approx(by_matrix.losses, rel=1e-4)
    # and the maps too, but for the odd texel: Adam's normalised step turns a rounding difference
    # into a whole step where a gradient is near zero (one in 10^4 texels 7e-3 apart on PoCL 3.1's
    # AVX-512 kernels, against a mean move of 0.02 from the start)
    apart = (by_widths.svbrdf - by_matrix.svbrdf).abs()
    assert float(apart.mean()) < 1e-4
    assert float((apart > 2e-3).float().mean()) < 1e-3
    # a tighter whitening keeps the maps nearer the start
    tight = refine(start, photo, pattern(), SETUP, RefineOptions(
        steps=20, time_limit=None, prior_whitening=tuple(tuple(30 * v for v in row) for row in diagonal)))
    assert (tight.svbrdf - start).abs().mean() < (by_matrix.svbrdf - start).abs().mean()
    with pytest.raises(ValueError, match="prior_whitening"):
        RefineOptions(prior_whitening=((1.0, 0.0), (0.0, 1.0)))
