"""The identifiability study's library (reconstruct.identifiability): fits that recover what is
identifiable, integrable normals, and the per-pixel Jacobian against finite differences."""

import numpy as np
import pytest
import torch

from ltcrender import CaptureSetup
from reconstruct import identifiability as idf
from reconstruct import procedural
from reconstruct.metrics import map_rmse


def random_maps(b: int, size: int, seed: int, tilt: float = 0.0, dtype=torch.float32) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    maps = torch.zeros(b, 10, size, size, dtype=dtype)
    sx = tilt * (torch.rand(b, size, size, generator=g, dtype=dtype) - 0.5)
    sy = tilt * (torch.rand(b, size, size, generator=g, dtype=dtype) - 0.5)
    maps[:, 0:3] = idf.normals_from_slopes(sx, sy)
    maps[:, 3:6] = 0.05 + 0.8 * torch.rand(b, 3, size, size, generator=g, dtype=dtype)
    maps[:, 6] = 0.2 + 0.6 * torch.rand(b, size, size, generator=g, dtype=dtype)
    maps[:, 7:10] = 0.04 + 0.5 * torch.rand(b, 3, size, size, generator=g, dtype=dtype)
    return maps


CONSTANT = idf.Oracle(torch.ones(3, 8, 8), CaptureSetup())


def test_diffuse_alone_on_a_flat_surface_is_recovered_exactly():
    truth = random_maps(2, 6, seed=0)
    oracle = idf.Oracle(idf.ramp_pattern(8), CaptureSetup())
    image = oracle.render(truth)
    start = truth.clone()
    start[:, 3:6] = 0.2
    assert map_rmse(start, truth)["diffuse"] > 0.1
    fit = idf.fit_maps(image, start, oracle, ["diffuse"], steps=0, refine=10)
    assert map_rmse(fit.maps, truth)["diffuse"] < 1e-4
    assert torch.equal(fit.maps[:, 6:], truth[:, 6:]) and torch.equal(fit.maps[:, :3], truth[:, :3])
    assert float(fit.image_error.max()) < 1e-5


def test_roughness_alone_under_a_constant_screen_is_recovered_exactly():
    truth = random_maps(2, 6, seed=1)
    image = CONSTANT.render(truth)
    start = truth.clone()
    start[:, 6] = 0.5
    fit = idf.fit_maps(image, start, CONSTANT, ["roughness"], steps=0, refine=12)
    assert map_rmse(fit.maps, truth)["roughness"] < 1e-3


def test_adam_alone_gets_close_on_specular():
    truth = random_maps(1, 4, seed=2)
    image = CONSTANT.render(truth)
    start = truth.clone()
    start[:, 7:10] = 0.1
    before = map_rmse(start, truth)["specular"]
    fit = idf.fit_maps(image, start, CONSTANT, ["specular"], steps=40, lr=0.1)
    assert map_rmse(fit.maps, truth)["specular"] < 0.1 * before


def test_a_prior_pulls_an_undetermined_map_towards_it():
    # all maps free from a wrong start: the image leaves most directions open, and with the truth as
    # the prior the fit lands nearer the truth than without it
    truth = random_maps(1, 4, seed=3)
    image = CONSTANT.render(truth)
    start = truth.clone()
    start[:, 3:6], start[:, 6], start[:, 7:10] = 0.3, 0.5, 0.2
    free = idf.fit_maps(image, start, CONSTANT, idf.MAPS, steps=0, refine=16)
    pulled = idf.fit_maps(image, start, CONSTANT, idf.MAPS, steps=0, refine=16, prior=truth, prior_sigma=0.05)
    assert map_rmse(pulled.maps, truth)["average"] < 0.5 * map_rmse(free.maps, truth)["average"]
    assert float(free.image_error.max()) < 0.01  # both explain the image
    assert float(pulled.image_error.max()) < 0.02


def test_height_normals_are_the_finite_difference_gradient_of_the_height():
    g = torch.Generator().manual_seed(4)
    h, w = 7, 9
    height = 0.05 * torch.rand(2, h, w, generator=g, dtype=torch.float64)
    sx, sy = idf.height_slopes(height)
    # central differences inside, one-sided at the edges, per sample width; y runs against the rows
    i, j = 3, 4
    assert float(sx[0, i, j]) == pytest.approx(float(height[0, i, j + 1] - height[0, i, j - 1]) / 2 * w)
    assert float(sy[0, i, j]) == pytest.approx(-float(height[0, i + 1, j] - height[0, i - 1, j]) / 2 * h)
    assert float(sx[1, 2, 0]) == pytest.approx(float(height[1, 2, 1] - height[1, 2, 0]) * w)
    assert float(sy[1, h - 1, 5]) == pytest.approx(-float(height[1, h - 1, 5] - height[1, h - 2, 5]) * h)
    n = idf.height_normals(height)
    assert torch.allclose(n.norm(dim=1), torch.ones(2, h, w, dtype=torch.float64))
    assert torch.allclose(n[:, 0] / n[:, 2], -sx) and torch.allclose(n[:, 1] / n[:, 2], -sy)
    # the procedural generator's own height-to-normal convention agrees
    ref = procedural.height_to_normal(height[0].float())
    assert torch.allclose(n[0].float(), ref, atol=1e-5)


def test_integrated_slopes_give_back_the_normals():
    g = torch.Generator().manual_seed(5)
    height = torch.nn.functional.avg_pool2d(torch.rand(1, 1, 12, 12, generator=g, dtype=torch.float64), 3,
                                            stride=1, padding=1)[:, 0] * 0.1
    sx, sy = idf.height_slopes(height)
    back = idf.integrate_slopes(sx, sy)
    assert torch.allclose(idf.height_normals(back), idf.height_normals(height), atol=1e-8)
    assert abs(float(back.mean())) < 1e-10


def test_map_parameters_start_at_the_start():
    start = random_maps(2, 5, seed=6, tilt=0.6)
    flat = start.clone()
    flat[:, 0:3] = torch.tensor([0.0, 0.0, 1.0])[None, :, None, None]
    for normals in ("slopes", "height"):
        params = idf.MapParameters(start, ["normal", "diffuse", "roughness", "specular"], normals)
        enc = map_rmse(params.maps().detach(), start)
        assert enc["diffuse"] < 1e-5 and enc["roughness"] < 1e-5 and enc["specular"] < 1e-5
        if normals == "slopes":
            assert enc["normal"] < 1e-5
        else:  # random per-pixel tilts are not integrable: the least-squares height keeps only a part
            assert 1e-3 < enc["normal"] < map_rmse(flat, start)["normal"]


def test_jacobian_matches_finite_differences_of_the_oracle():
    maps = random_maps(1, 4, seed=7, tilt=0.5, dtype=torch.float64)
    g = torch.Generator().manual_seed(8)
    pattern = (0.1 + 0.9 * torch.rand(3, 8, 8, generator=g)).double()
    oracle = idf.Oracle(pattern, CaptureSetup())
    jac = idf.local_jacobian(maps, oracle)
    assert jac.shape == (1, 4, 4, 3, 9)
    eps = 1e-6
    for k in range(9):
        offsets = torch.zeros(1, 9, 4, 4, dtype=torch.float64)
        offsets[:, k] = eps
        plus = oracle.render(idf.perturbed_maps(maps, offsets))
        minus = oracle.render(idf.perturbed_maps(maps, -offsets))
        fd = ((plus - minus) / (2 * eps)).permute(0, 2, 3, 1)
        scale = float(jac[..., k].abs().max()) + 1e-12
        assert float((fd - jac[..., k]).abs().max()) < 1e-5 * scale + 1e-9, k
    # one pixel's maps move only that pixel: the per-pixel Jacobian is the whole story
    offsets = torch.zeros(1, 9, 4, 4, dtype=torch.float64)
    offsets[0, 2, 1, 2] = 1e-3
    base = oracle.render(idf.perturbed_maps(maps, torch.zeros_like(offsets)))
    diff = (oracle.render(idf.perturbed_maps(maps, offsets)) - base).abs().sum(1)[0]
    assert float(diff[1, 2]) > 0 and float(diff.sum() - diff[1, 2]) == 0


def test_cramer_rao_bounds_read_what_the_jacobian_says():
    white = torch.zeros(1, 1, 2, 3, 9, dtype=torch.float64)
    white[..., 0, 2] = 1e3  # pixel 0 and 1: the diffuse red channel is seen at 1000 noise units per unit
    white[..., 1, 3] = 1e3
    white[..., 2, 4] = 1e3
    white[0, 0, 1, 2, 4] = 0.0  # pixel 1: the blue channel sees nothing
    bound = idf.cramer_rao(white, ["diffuse"])["diffuse"][0, 0]
    assert float(bound[0]) == pytest.approx(1e-3, rel=1e-3)
    # an unseen channel keeps the prior's spread: sqrt((2 * 1e-6 + 1/12) / 3)
    assert float(bound[1]) == pytest.approx(np.sqrt((2e-6 + 1 / 12) / 3), rel=1e-3)
    # roughness, unseen by this Jacobian, is not determined anywhere
    assert torch.allclose(idf.cramer_rao(white, ["roughness"])["roughness"].double(),
                          torch.full((1, 1, 2), idf.BOUND_PRIOR_STD, dtype=torch.float64), rtol=1e-6)


def test_ramp_pattern_encodes_screen_position():
    p = idf.ramp_pattern(16)
    assert p.shape == (3, 16, 16) and float(p.min()) > 0 and float(p.max()) <= 1
    assert float(p[0, 0, -1]) > float(p[0, 0, 0])  # red rises with the column (+x)
    assert float(p[1, 0, 0]) > float(p[1, -1, 0])  # green rises towards row 0 (+y)
    assert torch.equal(p[2], torch.full((16, 16), 0.5))


def test_pixel_outcomes_tell_ambiguity_from_a_local_minimum():
    # under a screen without blue, the blue diffuse channel does not reach the image: changing it
    # leaves the image as it is (ambiguous); changing the red one does not (stuck)
    pattern = torch.ones(3, 8, 8)
    pattern[2] = 0.0
    oracle = idf.Oracle(pattern, CaptureSetup())
    truth = random_maps(1, 4, seed=9)
    truth[0, 5, 0, 0] = truth[0, 3, 1, 1] = 0.8
    image = oracle.render(truth)
    fit = truth.clone()
    fit[0, 5, 0, 0] = 0.01  # blue diffuse of pixel (0, 0)
    fit[0, 3, 1, 1] = 0.01  # red diffuse of pixel (1, 1)
    out = idf.pixel_outcomes(fit, truth, image, oracle, ["diffuse"])
    assert bool(out["ambiguous"][0, 0, 0]) and not bool(out["stuck"][0, 0, 0])
    assert bool(out["stuck"][0, 1, 1]) and not bool(out["ambiguous"][0, 1, 1])
    assert int(out["recovered"].sum()) == 14
    total = out["recovered"].int() + out["ambiguous"].int() + out["stuck"].int()
    assert torch.equal(total, torch.ones_like(total))


def test_search_start_finds_the_grid_value_that_explains_each_pixel():
    truth = random_maps(1, 4, seed=10)
    grid = idf.candidate_values("roughness")
    g = torch.Generator().manual_seed(11)
    truth[:, 6] = grid[torch.randint(0, len(grid), (1, 4, 4), generator=g), 0]
    image = CONSTANT.render(truth)
    start = truth.clone()
    start[:, 6] = 0.5
    found = idf.search_start(image, start, CONSTANT, "roughness")
    assert torch.equal(found[:, 6], truth[:, 6])
    assert torch.equal(found[:, :6], truth[:, :6]) and torch.equal(found[:, 7:], truth[:, 7:])
    normals = idf.candidate_values("normal")
    assert normals.shape == (idf.SLOPE_CANDIDATES ** 2, 3)
    assert torch.allclose(normals.norm(dim=1), torch.ones(len(normals)))
    assert float(normals[:, 2].min()) == pytest.approx(1 / np.sqrt(3), rel=1e-5)  # slopes (+-1, +-1)
