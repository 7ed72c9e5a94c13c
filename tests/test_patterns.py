"""The ablation's fixed patterns and the one dispatch that renders a capture under any of them."""

from __future__ import annotations

import pytest
import torch

import ltcrender
from ltcrender.exact import render_point_light
from reconstruct import load_model, patterns, procedural, training
from reconstruct.evaluation import render_images

TINY_NET = {"width": 4, "enc_blocks": [1], "middle_blocks": 1, "dec_blocks": [1]}


def test_hand_picked_pattern_has_low_and_high_frequencies_per_channel():
    size = 128
    p = patterns.hand_picked_pattern(size)
    assert p.shape == (3, size, size) and p.dtype == torch.float32
    assert float(p.min()) >= 0 and float(p.max()) <= 1
    # low frequencies: red rises left to right, green top to bottom, blue falls from the centre
    assert p[0, :, size // 2:].mean() > p[0, :, :size // 2].mean() + 0.2
    assert p[1, size // 2:].mean() > p[1, :size // 2].mean() + 0.2
    centre = p[2, size // 2 - 8:size // 2 + 8, size // 2 - 8:size // 2 + 8].mean()
    assert centre > p[2, :8, :8].mean() + 0.3
    # high frequencies: stripes of PICKED_STRIPES periods, so a texel differs from its neighbour
    # half a period away by much more than the low-frequency ramps account for
    half = size // (2 * patterns.PICKED_STRIPES)
    assert (p[2, :, half:] - p[2, :, :-half]).abs().mean() > 0.1
    assert not torch.allclose(p[0], p[1])


def test_with_y_ramp_replaces_one_channel_by_a_ramp_along_y():
    base = torch.rand(3, 32, 48, generator=torch.Generator().manual_seed(0))
    out = patterns.with_y_ramp(base, channel=0)
    assert torch.equal(out[1:], base[1:]) and not torch.equal(out[0], base[0])
    assert torch.equal(out[0], out[0, :, :1].expand(32, 48))  # the same in every column
    assert (out[0, :-1, 0] > out[0, 1:, 0]).all()  # falls from row 0 (the screen's +y edge)
    assert float(out[0, 0, 0]) == pytest.approx(0.05 + 0.95 * 63 / 64) and float(out[0, -1, 0]) == pytest.approx(
        0.05 + 0.95 / 64)


def test_a_y_ramp_makes_a_glossy_pixels_red_tell_its_y_tilt():
    """A flat glossy dielectric with the normal tilted towards +y or -y: under a screen whose red is
    constant the two renders' red hardly differs; once red rises along y, the +y tilt (its mirror
    reflection lands nearer the screen's +y edge) is the redder, by a clear margin."""
    setup = ltcrender.CaptureSetup()
    size = 16
    maps = torch.zeros(2, 10, size, size)
    tilt = 0.08
    for k, sign in enumerate((1.0, -1.0)):
        maps[k, 0:3] = torch.tensor([0.0, sign * tilt, (1 - tilt * tilt) ** 0.5]).view(3, 1, 1)
    maps[:, 3:6] = 0.1
    maps[:, 6] = 0.15
    maps[:, 7:10] = 0.04
    flat_red = torch.ones(3, 64, 64)
    flat_red[1, :, :40], flat_red[2, :, 40:] = 0.0, 0.0  # the shipped pattern's kind: an x split, red at 1
    centre = slice(size // 2 - 2, size // 2 + 2)
    red = {}
    for name, pattern in (("constant", flat_red), ("y ramp", patterns.with_y_ramp(flat_red))):
        image = ltcrender.render(maps, pattern, setup)[:, 0, centre, centre].mean(dim=(1, 2))
        red[name] = float((image[0] - image[1]) / image.mean())
    assert abs(red["constant"]) < 0.02
    assert red["y ramp"] > 0.1


def test_render_under_dispatches_point_light_and_screens():
    maps = procedural.generate_batch([procedural.train_seed(3)], 16)
    setup = ltcrender.CaptureSetup()
    pattern = patterns.fixed_pattern("step", 32)
    point = patterns.render_under(maps, patterns.fixed_pattern("point", 32), setup, "point")
    expected = render_point_light(maps, setup.light_center(), patterns.POINT_LIGHT_INTENSITY * setup.intensity, setup)
    assert torch.equal(point, expected) and float(point.mean()) > 0
    assert torch.equal(patterns.render_under(maps, pattern, setup, "step"), ltcrender.render(maps, pattern, setup))
    exact = patterns.render_under(maps, pattern, setup, "step", method="exact")
    assert torch.equal(exact, ltcrender.render(maps, pattern, setup, method="exact"))


def test_a_point_light_model_is_evaluated_under_its_point_light(tmp_path):
    config = training.load_config(None, {"out": str(tmp_path), "steps": 1, "size": 16, "batch": 2,
                                         "pattern_size": 8, "val_count": 2, "pattern": "point",
                                         "critic": False, "network": TINY_NET})
    training.train(config)
    model = load_model(tmp_path / "model.pt")
    assert model.pattern_kind == "point"
    assert float(model.pattern.abs().max()) == 0  # the screen is dark: the light is the point
    maps = procedural.generate_batch(procedural.test_seeds(2), 16)
    images = render_images(maps, model.pattern, model.setup, "exact", kind=model.pattern_kind)
    assert float(images.mean()) > 0
    assert torch.equal(images, patterns.render_under(maps, model.pattern, model.setup, "point"))


def test_centred_parametrisation_fixes_each_channel_gain_and_keeps_the_structure():
    torch.manual_seed(0)
    logits = torch.randn(3, 16, 16) + torch.tensor([4.0, -3.0, 1.0])[:, None, None]
    centred = patterns.pattern_from_logits(logits, "centred")
    # a per-channel offset of the logits (a gain change) is invisible to the centred form ...
    shifted = patterns.pattern_from_logits(logits + torch.tensor([2.0, -5.0, 0.5])[:, None, None], "centred")
    assert torch.allclose(centred, shifted, atol=1e-6)
    # ... which equals the plain sigmoid of the mean-free logits, whose per-channel mean is 0
    free = logits - logits.mean(dim=(1, 2), keepdim=True)
    assert torch.allclose(centred, torch.sigmoid(free), atol=1e-7)
    assert not torch.allclose(patterns.pattern_from_logits(logits), centred, atol=1e-2)
    # the gradient reaching the logits has no per-channel mean: gains never move
    p = logits.clone().requires_grad_(True)
    (patterns.pattern_from_logits(p, "centred") * torch.rand(3, 16, 16)).sum().backward()
    assert p.grad.mean(dim=(1, 2)).abs().max() < 1e-6
    assert p.grad.abs().max() > 1e-3
    # zero logits are the uniform grey start in both forms
    assert torch.equal(patterns.pattern_from_logits(torch.zeros(3, 4, 4), "centred"), torch.full((3, 4, 4), 0.5))
    with pytest.raises(ValueError, match="parametrization"):
        patterns.pattern_from_logits(logits, "tanh")


def test_coarse_logit_grid_upsamples_bilinearly_and_pools_the_gradient():
    size, grid = 64, 8
    # a linear ramp of logits over the cell centres is reproduced exactly between the outermost
    # centres (bilinear interpolation of a linear function), and clamped outside them
    centres = (torch.arange(grid, dtype=torch.float64) + 0.5) / grid
    ramp = (2.0 * centres - 1.0).expand(3, grid, grid).clone()
    fine = patterns.upsample_logits(ramp, size)
    x = (torch.arange(size, dtype=torch.float64) + 0.5) / size
    inside = (x >= centres[0]) & (x <= centres[-1])
    assert fine.shape == (3, size, size)
    assert torch.allclose(fine[:, :, inside], (2.0 * x[inside] - 1.0).expand(3, size, -1), atol=1e-12)
    assert torch.allclose(fine[:, :, ~inside].abs(), torch.full_like(fine[:, :, ~inside], 1 - 1 / grid))
    # one logit per texel is the identity
    assert patterns.upsample_logits(ramp, grid) is ramp
    # the learned pattern on a coarse grid: uniform grey at the start, [3, size, size], and each
    # logit receives the summed gradient of the texels it covers (weights sum to 1 per texel)
    module = training.PatternParameter(size, "sigmoid", grid)
    pattern = module()
    assert module.logits.shape == (3, grid, grid) and pattern.shape == (3, size, size)
    assert torch.equal(pattern, torch.full((3, size, size), 0.5))
    pattern.sum().backward()
    assert torch.allclose(module.logits.grad.sum(), torch.tensor(3 * size * size * 0.25))
    assert torch.allclose(module.logits.grad, torch.full((3, grid, grid), (size // grid) ** 2 * 0.25))
    with pytest.raises(training.InputError, match="pattern_grid"):
        training.load_config(None, {"pattern_size": 32, "pattern_grid": 33})


@pytest.mark.parametrize("grid", [0, 8])
def test_a_ramp_start_is_the_ramp_at_the_cell_centres(grid):
    size = 32
    module = training.PatternParameter(size, "sigmoid", grid, "ramp")
    pattern, cells = module().detach(), grid or size
    ramp = patterns.ramp_pattern(cells)
    # the logits are the ramp's at the cell centres; on one logit per texel so is the pattern
    assert torch.allclose(torch.sigmoid(module.logits.detach()), ramp, atol=1e-6)
    if not grid:
        assert torch.allclose(pattern, ramp, atol=1e-6)
    # red rises along x, green along y (towards row 0), blue constant (a grid's edges clamp: >=)
    assert (pattern[0, :, 1:] >= pattern[0, :, :-1] - 1e-6).all() and (pattern[1, :-1] >= pattern[1, 1:] - 1e-6).all()
    assert pattern[0, 0, -1] - pattern[0, 0, 0] > 0.75 and pattern[1, 0, 0] - pattern[1, -1, 0] > 0.75
    assert torch.allclose(pattern[2], torch.full_like(pattern[2], 0.5), atol=1e-5)
    # centred: each channel's mean logit removed, the ramps' order kept
    centred = training.PatternParameter(size, "centred", grid, "ramp")().detach()
    assert (centred[0, :, 1:] >= centred[0, :, :-1]).all() and not torch.allclose(centred[0], pattern[0].mean())
    assert abs(float(torch.logit(centred[0].double()).mean())) < 1e-4 if not grid else True
    # the trainer takes it from the config, and an unknown start is refused
    trainer = training.Trainer(training.load_config(None, {
        "size": 16, "batch": 2, "pattern_size": size, "pattern_grid": grid, "pattern_start": "ramp",
        "val_count": 2, "network": TINY_NET}))
    assert torch.allclose(trainer.current_pattern(), module().detach(), atol=1e-6)
    with pytest.raises(training.InputError, match="pattern_start must be one of grey, ramp"):
        training.load_config(None, {"pattern_start": "rainbow"})
