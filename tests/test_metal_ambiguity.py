"""reconstruct.metal_ambiguity: the affine albedo basis against direct renders, the closed-form fits
against a brute-force search, and the oracle decision's bookkeeping."""

import pytest
import torch

from ltcrender import CaptureSetup, render
from reconstruct import procedural
from reconstruct.identifiability import ramp_pattern, relative_image_error
from reconstruct.metal_ambiguity import (
    albedo_bases,
    decided_maps,
    fit_uniform,
    metal_mask,
    roughness_grid,
    uniform_svbrdf,
)
from reconstruct.procedural.params import DIELECTRIC_F0_MAX, DIELECTRIC_F0_MIN, METAL_DIFFUSE_MAX

SIZE = 12
PATTERN = ramp_pattern(16)
ROUGHNESSES = [0.2, 0.45, 0.8]


def draw(maps: torch.Tensor) -> torch.Tensor:
    return render(maps, PATTERN, CaptureSetup(), "ltc")


@pytest.fixture(scope="module")
def bases():
    return albedo_bases(draw, SIZE, ROUGHNESSES)


def test_roughness_grid_spans_the_generator_range_on_its_step():
    grid = roughness_grid()
    assert grid[0] == 0.05 and grid[-1] == 1.0 and len(grid) == 39
    assert 0.85 in grid and 0.3 in grid


def test_the_photo_of_a_uniform_material_is_affine_in_its_albedos(bases):
    g = torch.Generator().manual_seed(1)
    for basis in bases:
        kd, ks = torch.rand(3, generator=g), torch.rand(3, generator=g)
        direct = draw(uniform_svbrdf(SIZE, kd.tolist(), basis.roughness, ks.tolist()))[0].double()
        kd, ks = kd.double().view(3, 1, 1), ks.double().view(3, 1, 1)
        composed = kd * basis.diffuse + ks * basis.specular + basis.constant
        assert float(relative_image_error(composed[None], direct[None])[0]) < 1e-5


@pytest.mark.parametrize("family, kd, ks", [("metal", (0.0, 0.0, 0.0), (0.95, 0.64, 0.54)),
                                            ("dielectric", (0.5, 0.2, 0.1), (0.05, 0.05, 0.05))])
def test_a_truth_on_the_grid_comes_back_exactly(bases, family, kd, ks):
    image = draw(uniform_svbrdf(SIZE, kd, 0.45, ks))[0]
    fit = fit_uniform(image, bases, family)
    assert fit.roughness == 0.45 and fit.relative_error < 1e-5
    assert fit.diffuse == pytest.approx(kd, abs=1e-4) and fit.specular == pytest.approx(ks, abs=1e-4)


def test_the_closed_form_fit_beats_every_candidate_of_a_random_search(bases):
    image = draw(uniform_svbrdf(SIZE, (0.0, 0.0, 0.0), 0.8, (1.0, 0.78, 0.34)))[0]
    fit = fit_uniform(image, bases, "dielectric")
    assert fit.relative_error > 1e-3  # a metal is not a dielectric: something to beat
    assert DIELECTRIC_F0_MIN <= fit.specular[0] <= DIELECTRIC_F0_MAX and max(fit.diffuse) <= 1.0
    g = torch.Generator().manual_seed(2)
    candidates = []
    for basis in bases:
        for _ in range(40):
            kd = torch.rand(3, generator=g, dtype=torch.float64)
            ks = DIELECTRIC_F0_MIN + (DIELECTRIC_F0_MAX - DIELECTRIC_F0_MIN) * torch.rand(1, generator=g,
                                                                                          dtype=torch.float64)
            composed = kd.view(3, 1, 1) * basis.diffuse + ks * basis.specular + basis.constant
            candidates.append(float(relative_image_error(composed[None], image.double()[None])[0]))
    assert fit.relative_error <= min(candidates) + 1e-9


def test_a_metal_fit_keeps_to_the_metal_box(bases):
    image = draw(uniform_svbrdf(SIZE, (0.9, 0.9, 0.9), 0.2, (0.04, 0.04, 0.04)))[0]
    fit = fit_uniform(image, bases, "metal")
    assert max(fit.diffuse) <= METAL_DIFFUSE_MAX + 1e-12 and max(fit.specular) <= 1.0
    with pytest.raises(ValueError):
        fit_uniform(image, bases, "plastic")


def test_decided_maps_moves_the_light_and_keeps_normals_and_roughness():
    maps = procedural.generate(seed=3, size=16)[None]
    pred = maps.clone()
    pred[:, 3:6], pred[:, 7:10] = 0.3, 0.2
    metal = torch.zeros(1, 1, 16, 16, dtype=torch.bool)
    metal[..., :8] = True
    out = decided_maps(pred, metal)
    assert torch.equal(out[:, :3], pred[:, :3]) and torch.equal(out[:, 6], pred[:, 6])
    assert torch.all(out[:, 3:6, :, :8] == 0) and torch.allclose(out[:, 7:10, :, :8], torch.tensor(0.5))
    assert torch.equal(out[:, 3:6, :, 8:], pred[:, 3:6, :, 8:])
    assert torch.allclose(out[:, 7:10, :, 8:], torch.tensor(0.5 * (DIELECTRIC_F0_MIN + DIELECTRIC_F0_MAX)))


def test_metal_mask_finds_the_metal_layers_of_classic_materials():
    found_metal = found_dielectric = False
    for seed in procedural.test_seeds(12):
        maps, info = procedural.generate_with_info(seed, 32)
        layers = {info["metal_a"], info["metal_b"]} - {None}
        mask = metal_mask(maps[None])
        if layers == {True}:
            found_metal = True
            assert float(mask.float().mean()) > 0.95
        if layers == {False}:
            found_dielectric = True
            assert not mask.any()
    assert found_metal and found_dielectric
