"""The torch point-light render (ltcrender.torch_point) against the kernel's, its gradient against
finite differences of the kernel, and the relighting loss built on it (reconstruct.losses)."""

import math

import numpy as np
import pytest
import torch

from ltcrender.exact import render_point_light
from ltcrender.geometry import CaptureSetup
from ltcrender.torch_point import render_point_lights_torch
from reconstruct import losses, procedural


def tilted_maps(seed: int, size: int = 12, batch: int = 2) -> torch.Tensor:
    """Random float64 materials whose normals lean up to about 60 degrees (some texels then face
    away from a low light: the horizon's cut is in the test)."""
    g = torch.Generator().manual_seed(seed)
    n = torch.randn(batch, 3, size, size, generator=g, dtype=torch.float64) * 0.6
    n[:, 2] = n[:, 2].abs() + 0.6
    n = n / n.norm(dim=1, keepdim=True)
    rest = torch.rand(batch, 7, size, size, generator=g, dtype=torch.float64) * 0.96 + 0.02
    return torch.cat([n, rest], dim=1)


LIGHTS = torch.tensor([[0.0, 0.0, 1.0], [-0.6, 0.4, 0.8], [0.9, -0.2, 0.15]], dtype=torch.float64)
INTENSITIES = torch.tensor([0.6, 0.9, 2.0], dtype=torch.float64)


def test_it_equals_the_kernels_point_light_render():
    setup = CaptureSetup()
    for maps in (tilted_maps(0), procedural.generate_batch(procedural.test_seeds(2), 16).double()):
        ours = render_point_lights_torch(maps, LIGHTS, INTENSITIES, setup)
        assert ours.shape == (len(maps), 3, 3, *maps.shape[2:])
        for k in range(len(LIGHTS)):
            kernel = render_point_light(maps, LIGHTS[k].numpy(), float(INTENSITIES[k]), setup, precision="double")
            assert torch.allclose(ours[:, k], kernel, rtol=1e-10, atol=1e-12), k
    # per-material lights: material b under its own light equals that light alone
    per = render_point_lights_torch(maps, LIGHTS[[1, 2]].view(2, 1, 3), INTENSITIES[[1, 2]].view(2, 1), setup)
    assert torch.allclose(per[1, 0], ours[1, 2]) and torch.allclose(per[0, 0], ours[0, 1])


def test_a_white_lambertian_at_the_centre_shows_the_irradiance_over_pi():
    """Analytic: flat, kd = 1, ks = 0; the light straight above the centre at distance d with
    intensity I gives I cos / d^2 / pi at a texel next to the centre."""
    setup = CaptureSetup()
    size = 64
    maps = torch.zeros(1, 10, size, size, dtype=torch.float64)
    maps[:, 2] = 1.0
    maps[:, 3:6] = 1.0
    maps[:, 6] = 0.5
    points = setup.surface_points(size, size)
    i, j = size // 2, size // 2
    light = np.array([0.0, 0.0, 0.8])
    d = light - points[i, j]
    expect = 1.5 * d[2] / np.linalg.norm(d) ** 3 / math.pi
    got = render_point_lights_torch(maps, torch.from_numpy(light[None]), torch.tensor([1.5]), setup)[0, 0, :, i, j]
    assert torch.allclose(got, torch.full((3,), expect, dtype=torch.float64), rtol=1e-12)


def test_its_gradient_matches_central_differences_of_the_kernel():
    """One integral two ways: autograd through the torch twin against central differences of the
    OpenCL kernel's double build, for every channel of a few texels."""
    setup = CaptureSetup()
    maps = tilted_maps(3, size=6, batch=1)
    light, intensity = LIGHTS[1], float(INTENSITIES[1])
    weights = torch.rand(1, 3, 6, 6, generator=torch.Generator().manual_seed(1), dtype=torch.float64)
    x = maps.clone().requires_grad_(True)
    (render_point_lights_torch(x, light.view(1, 3), torch.tensor([intensity]), setup)[:, 0] * weights).sum().backward()
    h = 1e-6
    for c in range(10):
        for (i, j) in ((1, 1), (4, 2), (3, 5)):
            plus, minus = maps.clone(), maps.clone()
            plus[0, c, i, j] += h
            minus[0, c, i, j] -= h
            f = [float((render_point_light(m, light.numpy(), intensity, setup, precision="double") * weights).sum())
                 for m in (plus, minus)]
            fd = (f[0] - f[1]) / (2 * h)
            assert x.grad[0, c, i, j].item() == pytest.approx(fd, rel=1e-5, abs=1e-8), (c, i, j)


def test_gradcheck_in_float64():
    maps = tilted_maps(5, size=4, batch=1).requires_grad_(True)
    lights, intensity = LIGHTS[:2], INTENSITIES[:2]
    assert torch.autograd.gradcheck(lambda m: render_point_lights_torch(m, lights, intensity), (maps,))


def test_bad_lights_are_value_errors():
    maps = tilted_maps(0)
    with pytest.raises(ValueError, match="positions"):
        render_point_lights_torch(maps, torch.zeros(3), torch.ones(1))
    with pytest.raises(ValueError, match="intensities"):
        render_point_lights_torch(maps, LIGHTS, torch.ones(2))
    with pytest.raises(ValueError, match="intensities"):
        render_point_lights_torch(maps, LIGHTS, -INTENSITIES)
    with pytest.raises(ValueError, match="positions"):
        render_point_lights_torch(maps, LIGHTS * float("nan"), INTENSITIES)
    bad = maps.clone()
    bad[:, 6] = 1.5
    with pytest.raises(ValueError, match="roughness"):
        render_point_lights_torch(bad, LIGHTS, INTENSITIES)


def test_random_lights_keep_their_ranges_and_give_the_set_irradiance():
    setup = CaptureSetup()
    positions, intensities = losses.random_point_lights(np.random.default_rng(4), 64, 5, setup)
    assert positions.shape == (64, 5, 3) and intensities.shape == (64, 5)
    distance = positions.norm(dim=-1)
    elevation = torch.rad2deg(torch.asin(positions[..., 2] / distance))
    lo, hi = losses.RELIGHT_ELEVATION_DEG
    assert lo <= elevation.min() and elevation.max() <= hi and elevation.max() - elevation.min() > 0.8 * (hi - lo)
    near, far = (r * setup.h for r in losses.RELIGHT_DISTANCE)
    assert (near <= distance).all() and (distance <= far).all()
    # E = I sin(elevation) / d^2 at the sample's centre
    irradiance = intensities * positions[..., 2] / distance ** 3
    assert torch.allclose(irradiance, torch.full_like(irradiance, losses.RELIGHT_IRRADIANCE))
    again = losses.random_point_lights(np.random.default_rng(4), 64, 5, setup)
    assert torch.equal(again[0], positions) and torch.equal(again[1], intensities)
    other = losses.random_point_lights(np.random.default_rng(5), 64, 5, setup)
    assert not torch.equal(other[0], positions)


def test_the_relighting_loss_is_zero_for_the_truth_and_grows_with_any_map_off():
    setup = CaptureSetup()
    truth = procedural.generate_batch(procedural.test_seeds(2), 16)
    positions, intensities = losses.random_point_lights(np.random.default_rng(0), 2, 3, setup)
    assert losses.relight_loss(truth, truth, positions, intensities, setup).item() == 0.0
    tilted = truth.clone()
    tilted[:, 0:3] = torch.nn.functional.normalize(tilted[:, 0:3] + torch.tensor([0.2, 0.0, 0.0]).view(1, 3, 1, 1),
                                                   dim=1)
    changes = {"normal": tilted}
    for name, channels, value in (("diffuse", slice(3, 6), 0.1), ("roughness", slice(6, 7), 0.1),
                                  ("specular", slice(7, 10), 0.1)):
        off = truth.clone()
        off[:, channels] = (off[:, channels] + value).clamp(0, 1)
        changes[name] = off
    for name, off in changes.items():
        pred = off.clone().requires_grad_(True)
        loss = losses.relight_loss(pred, truth, positions, intensities, setup)
        assert loss.item() > 1e-3, name
        loss.backward()
        assert torch.isfinite(pred.grad).all() and pred.grad.abs().sum() > 0, name
