"""Tests of reconstruct.network: the NAFNet SVBRDF network and the patch critic."""

from __future__ import annotations

import json

import pytest
import torch

from reconstruct.encoding import DIFFUSE, NORMAL, ROUGHNESS, SPECULAR
from reconstruct.losses import pixel_loss
from reconstruct.network import (
    DEFAULT_NET_CONFIG,
    NAFBlock,
    PatchCritic,
    SVBRDFNet,
    position_grid,
    raw_to_svbrdf,
    transform_input,
)

SMALL = {"width": 8, "enc_blocks": [1, 1], "middle_blocks": 1, "dec_blocks": [1, 1]}


def hdr_image(b, h, w, seed=0):
    """Linear radiance with a large dynamic range (log-normal, up to ~1e3)."""
    g = torch.Generator().manual_seed(seed)
    return torch.exp(torch.randn(b, 3, h, w, generator=g) * 2.5 - 2.0)


def assert_valid_svbrdf(out):
    assert torch.isfinite(out).all()
    n = out[:, NORMAL]
    assert torch.allclose(n.norm(dim=1), torch.ones_like(n[:, 0]), atol=1e-5)
    assert (n[:, 2] > 0).all()
    for sl in (DIFFUSE, ROUGHNESS, SPECULAR):
        assert out[:, sl].min() >= 0.0 and out[:, sl].max() <= 1.0


@pytest.mark.parametrize("size", [(32, 32), (37, 50), (19, 7)])
@pytest.mark.parametrize("position", [True, False])
def test_output_shape_and_valid_ranges(size, position):
    torch.manual_seed(0)
    cfg = dict(DEFAULT_NET_CONFIG, position_channels=position)
    net = SVBRDFNet(**cfg)
    h, w = size
    with torch.no_grad():
        out = net(hdr_image(2, h, w))
        assert out.shape == (2, 10, h, w)
        assert_valid_svbrdf(out)
        # Push the raw outputs to extremes: ranges must still hold.
        net.ending.weight.mul_(1e3)
        net.ending.bias.normal_(0.0, 50.0)
        assert_valid_svbrdf(net(hdr_image(2, h, w, seed=1)))


def test_raw_to_svbrdf_limits_and_flat_default():
    raw = torch.zeros(1, 10, 2, 2)
    out = raw_to_svbrdf(raw)
    assert torch.allclose(out[:, NORMAL], torch.tensor([0.0, 0.0, 1.0])[None, :, None, None])
    assert torch.allclose(out[:, 3:], torch.full_like(out[:, 3:], 0.5))
    raw = torch.tensor([1e6, -1e6, -1e6, 1e3, -1e3, 0, 0, 0, 0, 0], dtype=torch.float32)[None, :, None, None]
    out = raw_to_svbrdf(raw)
    assert out[0, 2].item() > 0.0 and abs(out[0, NORMAL].norm().item() - 1.0) < 1e-6
    assert out[0, 3].item() == 1.0 and out[0, 4].item() == 0.0


def test_normal_slopes_have_no_free_scale():
    # The normal depends on the two slopes only, and at the flat normal its x, y follow them 1:1:
    # no raw channel can shrink the slopes' gradient (module docstring of reconstruct.network).
    raw = torch.randn(1, 10, 3, 3, generator=torch.Generator().manual_seed(0))
    other = raw.clone()
    other[:, 2] = 40.0
    assert torch.equal(raw_to_svbrdf(raw)[:, NORMAL], raw_to_svbrdf(other)[:, NORMAL])
    flat = torch.zeros(1, 10, 1, 1, dtype=torch.float64)
    jac = torch.autograd.functional.jacobian(lambda r: raw_to_svbrdf(r)[0, 0:2, 0, 0], flat)[:, 0, 0:2, 0, 0]
    torch.testing.assert_close(jac, torch.eye(2, dtype=torch.float64))
    slopes = torch.tensor([0.3, -0.2], dtype=torch.float64)
    flat[0, 0:2, 0, 0] = slopes
    n = raw_to_svbrdf(flat)[0, NORMAL, 0, 0]
    torch.testing.assert_close(n[:2] / n[2], slopes)


def test_input_transform_handles_raw_render_output():
    x = torch.tensor([-1.0, 0.0, 0.01, 1.0, 1e3, 1e8])
    y = transform_input(x, 10.0)
    assert y[0] == 0 and y[1] == 0
    assert torch.isfinite(y).all() and (y[2:].diff() > 0).all()
    assert torch.allclose(y[2], torch.tensor(0.01 * 10.0), rtol=0.06)  # ~linear near zero
    torch.manual_seed(0)
    net = SVBRDFNet(**SMALL)
    img = hdr_image(1, 16, 16) * 1e4
    img[..., :4, :] = -img[..., :4, :]
    with torch.no_grad():
        out = net(img)
        assert torch.equal(out, net(img.clamp_min(0.0)))  # negatives are clamped, not amplified
    assert_valid_svbrdf(out)


def test_position_grid_follows_conventions():
    g = position_grid(4, 8)
    assert g.shape == (2, 4, 8)
    # Column 0 is the -x edge, row 0 the +y edge; pixel centres, symmetric about zero.
    assert torch.allclose(g[0, 0], (torch.arange(8) + 0.5) / 4 - 1)
    assert torch.allclose(g[1, :, 0], 1 - (torch.arange(4) + 0.5) / 2)
    assert g.abs().max() < 1 and torch.allclose(g.sum(dim=(1, 2)), torch.zeros(2), atol=1e-6)


def test_position_channels_are_used():
    torch.manual_seed(0)
    with_pos = SVBRDFNet(**SMALL, position_channels=True)
    without = SVBRDFNet(**SMALL, position_channels=False)
    assert with_pos.intro.in_channels == 5 and without.intro.in_channels == 3
    img = hdr_image(1, 20, 24)
    with torch.no_grad():
        before = with_pos(img)
        with_pos.intro.weight[:, 3:] = 0.0
        after = with_pos(img)
    assert not torch.allclose(before, after)


def test_config_round_trip_rebuilds_identical_network():
    torch.manual_seed(0)
    net = SVBRDFNet(width=8, enc_blocks=[1, 2], middle_blocks=2, dec_blocks=[2, 1], input_scale=5.0)
    cfg = json.loads(json.dumps(net.config()))  # plain data only
    assert cfg == net.config()
    assert cfg["enc_blocks"] == [1, 2] and cfg["input_scale"] == 5.0
    cfg["enc_blocks"].append(3)  # a copy: the model's own config is untouched
    assert net.config()["enc_blocks"] == [1, 2]
    cfg["enc_blocks"].pop()
    torch.manual_seed(1)
    rebuilt = SVBRDFNet(**cfg)
    sd = net.state_dict()
    assert list(rebuilt.state_dict()) == list(sd)
    assert all(rebuilt.state_dict()[k].shape == v.shape for k, v in sd.items())
    img = hdr_image(1, 24, 20)
    with torch.no_grad():
        assert not torch.allclose(rebuilt(img), net(img))
        rebuilt.load_state_dict(sd)
        assert torch.equal(rebuilt(img), net(img))


def test_default_config_is_the_constructor_default():
    assert SVBRDFNet().config() == DEFAULT_NET_CONFIG
    assert SVBRDFNet(**DEFAULT_NET_CONFIG).config() == DEFAULT_NET_CONFIG


def test_fresh_block_is_identity():
    torch.manual_seed(0)
    block = NAFBlock(8)
    assert (block.beta == 0).all() and (block.gamma == 0).all()
    x = torch.randn(2, 8, 9, 11)
    assert torch.equal(block(x), x)
    with torch.no_grad():
        block.beta.fill_(1.0)
        block.gamma.fill_(1.0)
    assert not torch.allclose(block(x), x)  # the residual branches are live once scaled


def test_overfit_one_sample_decreases_l1():
    torch.manual_seed(0)
    net = SVBRDFNet(**SMALL)
    img = hdr_image(1, 32, 32) * 0.1
    smooth = torch.nn.functional.interpolate(torch.randn(1, 10, 4, 4), size=(32, 32), mode="bilinear")
    target = raw_to_svbrdf(smooth * 2.0)
    opt = torch.optim.Adam(net.parameters(), lr=1e-2)
    losses = []
    for _ in range(40):
        opt.zero_grad()
        loss = pixel_loss(net(img), target)
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert losses[-1] < 0.6 * losses[0], losses


def test_default_parameter_counts():
    net = SVBRDFNet(**DEFAULT_NET_CONFIG)
    assert 1_000_000 <= net.count_parameters() <= 1_300_000, net.count_parameters()
    assert net.count_parameters() == sum(p.numel() for p in net.parameters())
    critic = PatchCritic()
    assert 200_000 <= critic.count_parameters() <= 500_000, critic.count_parameters()


def test_bad_arguments_raise():
    with pytest.raises(ValueError):
        SVBRDFNet(enc_blocks=[1, 1], dec_blocks=[1])
    with pytest.raises(ValueError):
        SVBRDFNet(**SMALL)(torch.rand(1, 4, 16, 16))
    with pytest.raises(ValueError):
        PatchCritic()(torch.rand(1, 3, 16, 16), torch.rand(1, 9, 16, 16))


@pytest.mark.parametrize("size,expected", [((64, 64), (8, 8)), ((37, 50), (4, 6))])
def test_critic_patch_map_shape_and_config(size, expected):
    torch.manual_seed(0)
    critic = PatchCritic(base_channels=8, n_layers=3, input_scale=4.0)
    assert not any(isinstance(m, torch.nn.modules.batchnorm._BatchNorm) for m in critic.modules())
    out = critic(hdr_image(2, *size), torch.rand(2, 10, *size))
    assert out.shape == (2, 1, *expected)
    rebuilt = PatchCritic(**json.loads(json.dumps(critic.config())))
    rebuilt.load_state_dict(critic.state_dict())
    x, m = hdr_image(1, 32, 32), torch.rand(1, 10, 32, 32)
    assert torch.equal(rebuilt(x, m), critic(x, m))


# --------------------------------------------------------------------- levers (all off by default)

def test_layer_norm2d_is_channel_normalisation_in_either_memory_format():
    from reconstruct.network import LayerNorm2d

    torch.manual_seed(0)
    norm = LayerNorm2d(6)
    with torch.no_grad():
        norm.weight.uniform_(0.5, 2.0)
        norm.bias.uniform_(-1.0, 1.0)
    x = torch.randn(2, 6, 5, 7, dtype=torch.float64) * 3 + 1
    mu = x.mean(dim=1, keepdim=True)
    var = ((x - mu) ** 2).mean(dim=1, keepdim=True)
    by_hand = (x - mu) / torch.sqrt(var + norm.eps) * norm.weight.double()[:, None, None] \
        + norm.bias.double()[:, None, None]
    norm = norm.double()
    torch.testing.assert_close(norm(x), by_hand)
    torch.testing.assert_close(norm(x.contiguous(memory_format=torch.channels_last)), by_hand)
    group = torch.nn.GroupNorm(1, 6, eps=norm.eps).double()
    group.load_state_dict(norm.state_dict())
    assert not torch.allclose(group(x), by_hand)  # GroupNorm(1) pools over H, W too: not the same


def test_channels_last_network_computes_the_same_maps():
    torch.manual_seed(0)
    net = SVBRDFNet(**SMALL)
    img = hdr_image(2, 24, 20)
    with torch.no_grad():
        ref = net(img)
        net.to(memory_format=torch.channels_last)
        fast = net(img.contiguous(memory_format=torch.channels_last))
    torch.testing.assert_close(fast, ref, atol=2e-5, rtol=1e-4)


def test_height_output_normals_are_the_height_fields_finite_differences():
    from reconstruct import procedural
    from reconstruct.network import height_to_normal

    g = torch.Generator().manual_seed(3)
    h = torch.randn(2, 9, 9, generator=g, dtype=torch.float64)
    raw = torch.cat([h[:, None], torch.randn(2, 9, 9, 9, generator=g, dtype=torch.float64)], dim=1)
    n = raw_to_svbrdf(raw, "height")[:, NORMAL]
    # By hand, inside: central differences; x grows with the column, y with the row's decrease.
    dh_dx = (h[:, 1:-1, 2:] - h[:, 1:-1, :-2]) / 2
    dh_dy = (h[:, :-2, 1:-1] - h[:, 2:, 1:-1]) / 2  # row i - 1 lies at larger y
    expected = torch.stack([-dh_dx, -dh_dy, torch.ones_like(dh_dx)], dim=1)
    expected = expected / expected.norm(dim=1, keepdim=True)
    torch.testing.assert_close(n[:, :, 1:-1, 1:-1], expected)
    # The generator's height-to-normal (heights in sample widths) agrees everywhere, edges included.
    for b in range(2):
        torch.testing.assert_close(n[b].float(), procedural.height_to_normal(h[b].numpy() / 9), atol=1e-6, rtol=0)
    # A plane rising towards +x and +y (towards column W-1 and row 0) tilts its normal to -x, -y.
    i, j = torch.meshgrid(torch.arange(6.0), torch.arange(6.0), indexing="ij")
    plane = (0.5 * j - 0.25 * i)[None]
    torch.testing.assert_close(height_to_normal(plane)[0, :, 3, 3],
                               torch.tensor([-0.5, -0.25, 1.0]) / (1 + 0.25 + 0.0625) ** 0.5)
    assert torch.equal(raw_to_svbrdf(raw, "height")[:, 3:], raw_to_svbrdf(raw)[:, 3:])
    with pytest.raises(ValueError, match="normal_output"):
        raw_to_svbrdf(raw, "free")


def test_height_output_network_gives_integrable_normals():
    torch.manual_seed(0)
    nets = {kind: SVBRDFNet(**SMALL, normal_output=kind) for kind in ("slopes", "height")}
    img = hdr_image(1, 16, 16)
    for net in nets.values():
        with torch.no_grad():
            net.ending.weight.normal_(0.0, 0.3)  # a fresh ending predicts nearly flat normals
    curls = {}
    for kind, net in nets.items():
        with torch.no_grad():
            n = net(img)[:, NORMAL].double()
        p, q = -n[:, 0] / n[:, 2], -n[:, 1] / n[:, 2]  # dh/dx and dh/dy implied by the normals
        # Discrete curl with the same central differences: zero iff (p, q) is a gradient field.
        dp_dy = (p[:, :-2, 1:-1] - p[:, 2:, 1:-1]) / 2
        dq_dx = (q[:, 1:-1, 2:] - q[:, 1:-1, :-2]) / 2
        curls[kind] = (dp_dy - dq_dx).abs().max().item() / p.abs().max().item()
    assert curls["height"] < 1e-5 < 0.01 < curls["slopes"], curls


def test_icnr_upsampler_is_nearest_neighbour_at_init():
    from torch.nn.functional import interpolate

    torch.manual_seed(0)
    icnr = SVBRDFNet(**SMALL, upsample_init="icnr")
    torch.manual_seed(0)
    plain = SVBRDFNet(**SMALL)
    fan_in = icnr.ups[0][0].in_channels
    x = torch.randn(2, fan_in, 5, 6)
    with torch.no_grad():
        up = icnr.ups[0](x)
        conv = torch.nn.functional.conv2d(x, icnr.ups[0][0].weight[::4])
        torch.testing.assert_close(up, interpolate(conv, scale_factor=2, mode="nearest"))
        rough = plain.ups[0](x)
        assert not torch.allclose(rough, interpolate(rough[..., ::2, ::2], scale_factor=2, mode="nearest"))
    # Only the upsamplers' weights differ; the weights are drawn at Conv2d's scale.
    for (name, a), b in zip(icnr.state_dict().items(), plain.state_dict().values(), strict=True):
        assert torch.equal(a, b) == (not name.startswith("ups.")), name
    assert icnr.ups[0][0].weight.abs().max() <= fan_in ** -0.5 + 1e-6


def test_stride_energy_finds_a_checkerboard():
    from reconstruct.metrics import stride_energy

    g = torch.Generator().manual_seed(0)
    smooth = torch.nn.functional.interpolate(torch.rand(1, 2, 4, 4, generator=g), size=(32, 32), mode="bicubic",
                                             align_corners=False)
    checker = ((torch.arange(32)[:, None] + torch.arange(32)[None]) % 2).float()
    noise = torch.rand(64, 1, 32, 32, generator=g)
    assert stride_energy(smooth, 2).max() < 0.01
    torch.testing.assert_close(stride_energy(checker[None, None], 2), torch.ones(1, 1))
    assert stride_energy(smooth + 0.3 * checker, 2).min() > 0.1
    assert abs(stride_energy(noise, 2).mean().item() - 3 / 1023) < 0.002  # white noise: its share
    assert stride_energy(torch.ones(1, 1, 8, 8), 2).item() == 0.0
    with pytest.raises(ValueError, match="stride"):
        stride_energy(smooth[..., :30], 4)


def test_global_track_starts_as_the_network_without_it_and_learns():
    torch.manual_seed(0)
    plain = SVBRDFNet(**SMALL)
    torch.manual_seed(0)
    track = SVBRDFNet(**SMALL, global_track=True)
    assert track.config()["global_track"] and not plain.config()["global_track"]
    extra = set(track.state_dict()) - set(plain.state_dict())
    assert extra and all(k.startswith("global_") for k in extra)
    for k, v in plain.state_dict().items():
        assert torch.equal(v, track.state_dict()[k]), k
    img = hdr_image(2, 20, 24)
    with torch.no_grad():
        for block in (*track.decoders, *plain.decoders):
            block[0].beta.fill_(0.5)
            block[0].gamma.fill_(0.5)
    assert torch.equal(track(img), plain(img))
    out = track(img)
    out.sum().backward()
    assert all(layer.weight.grad.abs().sum() > 0 for layer in track.global_out)
    with torch.no_grad():
        for layer in track.global_out:
            layer.weight.normal_(0.0, 0.5)
        # The track sees the whole image: brightening the left half changes the right edge's maps.
        other = img.clone()
        other[..., :12] *= 4
        change_track = (track(other) - track(img))[..., -2:].abs().max()
        change_plain = (plain(other) - plain(img))[..., -2:].abs().max()
    assert change_track > 2 * change_plain, (change_track, change_plain)
    rebuilt = SVBRDFNet(**json.loads(json.dumps(track.config())))
    rebuilt.load_state_dict(track.state_dict())
    with torch.no_grad():
        assert torch.equal(rebuilt(img), track(img))


def test_shipped_model_loads_with_every_lever_off():
    from reconstruct import load_model

    model = load_model()
    config = model.net.config()
    assert (config["normal_output"], config["upsample_init"], config["global_track"]) == ("slopes", "default", False)
    assert model.net.global_in is None
    fresh = SVBRDFNet(**config)
    assert list(fresh.state_dict()) == list(model.net.state_dict())
    pred = model.predict(hdr_image(1, 32, 32) * 0.05)
    assert_valid_svbrdf(pred)


@pytest.mark.parametrize("bad", [{"normal_output": "free"}, {"upsample_init": "bilinear"},
                                 {"global_track": "yes"}])
def test_bad_lever_values_raise(bad):
    with pytest.raises(ValueError, match=next(iter(bad))):
        SVBRDFNet(**SMALL, **bad)
