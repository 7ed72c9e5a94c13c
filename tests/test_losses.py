"""Tests of reconstruct.losses: the pixel L1 term and the conditional WGAN-GP losses of Eq. 7."""

from __future__ import annotations

import math

import pytest
import torch
from torch import nn

from reconstruct.encoding import encode_svbrdf
from reconstruct.losses import (
    ADVERSARIAL_WEIGHT,
    GP_WEIGHT,
    critic_loss,
    generator_adversarial_loss,
    generator_loss,
    gradient_penalty,
    map_l1,
    pixel_loss,
)
from reconstruct.network import PatchCritic, SVBRDFNet, raw_to_svbrdf


def random_svbrdf(b, h, w, seed):
    g = torch.Generator().manual_seed(seed)
    return raw_to_svbrdf(torch.randn(b, 10, h, w, generator=g))


class LinearCritic(nn.Module):
    """Score map ``w . maps`` per pixel: its value (the map's mean) has gradient norm ``|w| / sqrt(HW)``."""

    def __init__(self, norm):
        super().__init__()
        w = torch.linspace(-1.0, 1.0, 10) + 0.3
        self.w = nn.Parameter(w / w.norm() * norm)

    def forward(self, image, encoded):
        return torch.einsum("c,bchw->bhw", self.w, encoded)[:, None]


def test_pixel_loss_is_encoded_per_map_l1():
    a = random_svbrdf(2, 8, 8, 0)
    assert pixel_loss(a, a).item() == 0.0
    b = a.clone()
    b[:, 6] = a[:, 6] * 0.5
    expected = (a[:, 6] * 0.5).abs().mean().item() / 4  # roughness is linear, one map of four
    assert math.isclose(pixel_loss(a, b).item(), expected, rel_tol=1e-5)
    c = a.clone()
    a[:, 3:6], c[:, 3:6] = 0.02, 0.01  # dark diffuse albedos, 0.01 apart: measured in sRGB
    terms = map_l1(a, c)
    srgb = (encode_svbrdf(a)[:, 3:6] - encode_svbrdf(c)[:, 3:6]).abs().mean()
    assert torch.isclose(terms["diffuse"], srgb)
    assert terms["diffuse"] > 0.05  # sRGB(0.02) - sRGB(0.01) = 0.055, five times the linear gap
    assert terms["normal"] == 0 and terms["specular"] == 0
    with pytest.raises(ValueError):
        pixel_loss(a, a[:, :, :4])


@pytest.mark.parametrize("k", [1.0, 2.0, 3.0])
def test_gradient_penalty_of_linear_critic_is_analytic(k):
    h, w = 6, 5
    critic = LinearCritic(k * math.sqrt(h * w))
    img = torch.rand(3, 3, h, w)
    gp = gradient_penalty(critic, img, random_svbrdf(3, h, w, 0), random_svbrdf(3, h, w, 1))
    assert math.isclose(gp.item(), GP_WEIGHT * (k - 1.0) ** 2, abs_tol=1e-4)


def test_gradient_penalty_decreases_under_its_own_optimisation():
    torch.manual_seed(0)
    critic = PatchCritic(base_channels=8, n_layers=3)
    with torch.no_grad():
        for p in critic.parameters():
            p.mul_(2.0)
    img = torch.rand(2, 3, 32, 32)
    real, fake = random_svbrdf(2, 32, 32, 0), random_svbrdf(2, 32, 32, 1)

    def gp():
        return gradient_penalty(critic, img, real, fake, generator=torch.Generator().manual_seed(0))

    start = gp()
    assert start.item() > 1.0
    opt = torch.optim.Adam(critic.parameters(), lr=1e-2)
    for _ in range(15):
        opt.zero_grad()
        loss = gp()
        loss.backward()
        opt.step()
    assert gp().item() < 0.5 * start.item()


def test_critic_loss_value_detaches_fake_and_learns():
    torch.manual_seed(0)
    net = SVBRDFNet(width=8, enc_blocks=[1], middle_blocks=1, dec_blocks=[1])
    critic = PatchCritic(base_channels=8, n_layers=2)
    img = torch.rand(2, 3, 16, 16)
    real = random_svbrdf(2, 16, 16, 0)
    fake = net(img)
    loss = critic_loss(critic, img, real, fake, gp_weight=0.0)
    manual = critic(img, encode_svbrdf(fake)).mean() - critic(img, encode_svbrdf(real)).mean()
    assert torch.isclose(loss, manual, atol=1e-6)
    critic_loss(critic, img, real, fake).backward()
    assert all(p.grad is None for p in net.parameters())
    assert all(p.grad is not None for p in critic.parameters())
    # A few critic steps separate real from fake.
    opt = torch.optim.Adam(critic.parameters(), lr=1e-3)
    fake = fake.detach()
    gap0 = -critic_loss(critic, img, real, fake, gp_weight=0.0).item()
    for _ in range(10):
        opt.zero_grad()
        critic_loss(critic, img, real, fake).backward()
        opt.step()
    assert -critic_loss(critic, img, real, fake, gp_weight=0.0).item() > gap0


def test_generator_losses():
    torch.manual_seed(0)
    critic = PatchCritic(base_channels=8, n_layers=2)
    img = torch.rand(2, 3, 16, 16)
    target = random_svbrdf(2, 16, 16, 0)
    raw = torch.randn(2, 10, 16, 16, requires_grad=True)
    pred = raw_to_svbrdf(raw)
    adv = generator_adversarial_loss(critic, img, pred)
    assert torch.isclose(adv, -critic(img, encode_svbrdf(pred)).mean())
    total, logs = generator_loss(critic, img, pred, target)
    assert math.isclose(total.item(), logs["pixel"] + ADVERSARIAL_WEIGHT * logs["adversarial"], rel_tol=1e-6)
    assert math.isclose(logs["pixel"], pixel_loss(pred, target).item(), rel_tol=1e-6)
    total.backward()
    assert raw.grad is not None and raw.grad.abs().sum() > 0
    only_pix, logs = generator_loss(None, img, pred, target)
    assert "adversarial" not in logs and torch.isclose(only_pix, pixel_loss(pred, target))


def test_l2_normal_term_is_the_weighted_squared_error_of_the_encoded_normals():
    from reconstruct.losses import NORMAL_L2_WEIGHT, generator_loss

    target = random_svbrdf(2, 8, 8, 1)
    pred = random_svbrdf(2, 8, 8, 2)
    _, l1 = generator_loss(None, torch.zeros(2, 3, 8, 8), pred, target)
    total, l2 = generator_loss(None, torch.zeros(2, 3, 8, 8), pred, target, normal_loss="l2")
    err = encode_svbrdf(pred)[:, 0:3] - encode_svbrdf(target)[:, 0:3]
    assert math.isclose(l2["l1_normal"], NORMAL_L2_WEIGHT * (err ** 2).mean().item(), rel_tol=1e-5)
    for name in ("diffuse", "roughness", "specular"):
        assert l2[f"l1_{name}"] == l1[f"l1_{name}"]
    assert math.isclose(total.item(), (l2["l1_normal"] + l2["l1_diffuse"] + l2["l1_roughness"]
                                       + l2["l1_specular"]) / 4, rel_tol=1e-5)
    with pytest.raises(ValueError, match="normal_loss"):
        generator_loss(None, torch.zeros(2, 3, 8, 8), pred, target, normal_loss="huber")


def test_l2_map_loss_squares_the_other_maps_and_its_optimum_is_the_mean_not_the_median():
    from reconstruct.encoding import MAP_SLICES, srgb_to_linear
    from reconstruct.losses import MAP_L2_WEIGHT, generator_loss, map_terms

    target = random_svbrdf(2, 8, 8, 5)
    pred = random_svbrdf(2, 8, 8, 6)
    l1 = map_terms(pred, target)
    l2 = map_terms(pred, target, map_loss="l2")
    err = encode_svbrdf(pred) - encode_svbrdf(target)
    assert l2["normal"] == l1["normal"]
    for name in ("diffuse", "roughness", "specular"):
        expected = MAP_L2_WEIGHT * (err[:, MAP_SLICES[name]] ** 2).mean()
        assert torch.isclose(l2[name], expected, rtol=1e-5)
    # A specular albedo that is 0.9 on three materials in four and 0.1 on the rest (encoded): the
    # squared error's best constant is their mean, the absolute error's their median.
    truth = target[:1].repeat(4, 1, 1, 1)
    truth[:, MAP_SLICES["specular"]] = srgb_to_linear(torch.tensor([0.9, 0.9, 0.9, 0.1])).view(4, 1, 1, 1)
    best = {}
    for loss in ("l1", "l2"):
        candidates = torch.linspace(0.05, 0.95, 91)
        values = []
        for c in candidates:
            guess = truth.clone()
            guess[:, MAP_SLICES["specular"]] = srgb_to_linear(c)
            values.append(map_terms(guess, truth, map_loss=loss)["specular"].item())
        best[loss] = float(candidates[int(torch.tensor(values).argmin())])
    assert abs(best["l2"] - 0.7) < 0.011 and abs(best["l1"] - 0.9) < 0.011
    with pytest.raises(ValueError, match="map_loss"):
        generator_loss(None, torch.zeros(2, 3, 8, 8), pred, target, map_loss="huber")


def test_log_balance_weighs_each_map_by_its_inverse_error():
    from reconstruct.losses import LOG_BALANCE_FLOOR, combine_terms, map_terms

    target = random_svbrdf(2, 8, 8, 3)
    pred = random_svbrdf(2, 8, 8, 4).requires_grad_(True)
    terms = map_terms(pred, target, "l2")
    values = torch.stack(list(terms.values()))
    assert torch.isclose(combine_terms(terms), values.mean())
    grads = torch.autograd.grad(combine_terms(terms, "log"), list(terms.values()))
    torch.testing.assert_close(torch.stack(grads), 1 / (4 * (values.detach() + LOG_BALANCE_FLOOR)))
    _, none_logs = generator_loss(None, torch.zeros(2, 3, 8, 8), pred, target)
    total, logs = generator_loss(None, torch.zeros(2, 3, 8, 8), pred, target, loss_balance="log")
    assert logs["pixel"] == none_logs["pixel"]  # the logged pixel loss is the plain mean either way
    assert total.item() < 0  # logs of errors below 1
    with pytest.raises(ValueError, match="loss_balance"):
        combine_terms(terms, "softmax")


def test_rendering_loss_is_zero_for_the_truth_and_grows_with_any_map():
    from ltcrender.geometry import CaptureSetup
    from reconstruct.encoding import MAP_SLICES
    from reconstruct.losses import rendering_loss

    g = torch.Generator().manual_seed(5)
    raw = torch.randn(1, 10, 8, 8, generator=g) * 0.3
    raw[:, 7:10] -= 1.5  # dielectric-like speculars, so the diffuse is visible too
    maps = raw_to_svbrdf(raw)
    pattern = torch.rand(3, 16, 16, generator=g, requires_grad=True)
    setup = CaptureSetup()
    assert rendering_loss(maps, maps.clone(), pattern, setup).item() == 0.0
    for name, sl in MAP_SLICES.items():
        bumped = raw.clone()
        bumped[:, sl] += 0.5 if name != "normal" else torch.tensor([0.4, -0.3, 0.0])[None, :, None, None]
        pred = raw_to_svbrdf(bumped).requires_grad_(True)
        small = rendering_loss(raw_to_svbrdf(raw + (bumped - raw) * 0.2), maps, pattern, setup).item()
        loss = rendering_loss(pred, maps, pattern, setup)
        assert loss.item() > small > 0, name
        loss.backward()
        assert pred.grad[:, sl].abs().sum() > 0, name
    assert pattern.grad is None  # the pattern is held fixed by this term
    with pytest.raises(ValueError, match="shape"):
        rendering_loss(maps, maps[..., :4], pattern, setup)


def test_rendering_loss_gradient_stays_finite_where_a_normal_faces_the_camera():
    from ltcrender.geometry import CaptureSetup
    from ltcrender.torch_ltc import render_torch
    from reconstruct.losses import render_for_loss, rendering_loss

    # A uniform material whose normal at pixel (16, 0) of 32 x 32 points straight at the camera, so
    # cos theta_v = 1 there, where the oracle's sqrt(1 - cos theta_v) has an infinite derivative.
    values = torch.tensor([-0.057428762316703796, 0.007760185282677412, 0.9983194470405579, 0.3427034616470337,
                           0.14723452925682068, 0.1463104784488678, 0.6440001726150513, 0.06632062792778015,
                           0.052226025611162186, 0.04906634986400604])
    pattern, setup = torch.full((3, 16, 16), 0.5), CaptureSetup()
    grads = []
    for render in (render_torch, render_for_loss):
        maps = values[None, :, None, None].expand(1, 10, 32, 32).clone().requires_grad_(True)
        render(maps, pattern, setup).sum().backward()
        grads.append(maps.grad)
    assert not torch.isfinite(grads[0]).all()  # the oracle's gradient does blow up here ...
    assert torch.isfinite(grads[1]).all()  # ... the OpenCL op's does not
    away = torch.ones(32, 32, dtype=torch.bool)
    away[15:18, 0:2] = False  # away from the pixel at normal incidence, the two agree
    scale = grads[1].abs().max().item()  # float32 cancellation in the small entries
    torch.testing.assert_close(grads[1][..., away], grads[0][..., away], rtol=2e-3, atol=1e-4 * scale)
    target = values[None, :, None, None].expand(1, 10, 32, 32).clone()
    pred = target.clone()
    pred[:, 3:] += 0.01  # the renderer takes unit normals, as raw_to_svbrdf makes them
    pred.requires_grad_(True)
    rendering_loss(pred, target, pattern, setup).backward()
    assert torch.isfinite(pred.grad).all() and pred.grad.abs().sum() > 0
