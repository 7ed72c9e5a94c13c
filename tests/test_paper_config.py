"""configs/paper.toml: the paper's schedule (section 5) with NAFNet-width32 and its optimiser settings."""

from __future__ import annotations

from pathlib import Path

import pytest

from reconstruct import training
from reconstruct.encoding import SVBRDF_CHANNELS
from reconstruct.network import IMAGE_CHANNELS, POSITION_CHANNELS, SVBRDFNet

ROOT = Path(__file__).resolve().parents[1]


def nafblock_parameters(c: int) -> int:
    """One NAFBlock of Chen et al. 2022 at c channels (DW and FFN expansion 2), counted from its
    definition: conv1 c->2c, depthwise 3x3 on 2c, conv3 c->c, SCA c->c, conv4 c->2c, conv5 c->c (all
    with bias), two layer norms (weight, bias) and beta, gamma."""
    return (2 * c * c + 2 * c) + (2 * c * 9 + 2 * c) + (c * c + c) + (c * c + c) + (2 * c * c + 2 * c) \
        + (c * c + c) + 2 * 2 * c + 2 * c


def nafnet_parameters(width: int, enc: list[int], middle: int, dec: list[int], channels_in: int,
                      channels_out: int) -> int:
    """NAFNet's U-Net: 3x3 intro and ending convs, 2x2 stride-2 downs, bias-free 1x1 + PixelShuffle ups."""
    n = (channels_in * width * 9 + width) + (width * channels_out * 9 + channels_out)
    c = width
    for k in enc:
        n += k * nafblock_parameters(c) + (c * 2 * c * 4 + 2 * c)
        c *= 2
    n += middle * nafblock_parameters(c)
    for k in dec:
        n += c * 2 * c
        c //= 2
        n += k * nafblock_parameters(c)
    return n


def test_nafnet_width32_count_is_the_published_size():
    # NAFNet-width32 on RGB in / RGB out: Chen et al. 2022 give it as 29.1M parameters
    assert nafnet_parameters(32, [2, 2, 4, 8], 12, [2, 2, 2, 2], 3, 3) == pytest.approx(29.1e6, rel=0.005)


def test_paper_config_loads_with_the_papers_values(tmp_path):
    config = training.load_config(ROOT / "configs" / "paper.toml", {"out": str(tmp_path)})
    assert (config.steps, config.batch, config.size) == (400_000, 6, 256)
    assert (config.pixel_weight, config.adversarial_weight, config.critic) == (1.0, 1e-3, True)
    assert (config.pattern, config.pattern_size, config.pattern_grid, config.pattern_parametrization) == \
        ("learned", 1024, 0, "sigmoid")
    assert (config.lr, config.lr_schedule, config.lr_decay_from, config.lr_min) == (1e-3, "cosine", 0, 1e-7)
    assert (config.device, config.amp) == ("auto", False)
    assert training.lr_factor(config, 0) == 1.0
    assert training.lr_factor(config, config.steps) * config.lr == pytest.approx(1e-7)
    trainer = training.Trainer(config)
    # uniform grey at the start
    assert trainer.current_pattern().shape == (3, 1024, 1024)
    assert trainer.current_pattern().eq(0.5).all()
    group = trainer.opt_net.param_groups[0]
    assert group["betas"] == (0.9, 0.9) and group["weight_decay"] == 0
    net = trainer.net
    assert isinstance(net, SVBRDFNet)
    c = config.network
    assert (c["width"], c["enc_blocks"], c["middle_blocks"], c["dec_blocks"]) == (32, [2, 2, 4, 8], 12, [2, 2, 2, 2])
    assert net.count_parameters() == nafnet_parameters(32, [2, 2, 4, 8], 12, [2, 2, 2, 2],
                                                       IMAGE_CHANNELS + POSITION_CHANNELS, SVBRDF_CHANNELS)
    trainer.close()


def test_every_paper_value_carries_a_comment():
    text = (ROOT / "configs" / "paper.toml").read_text()
    lines = {line.split("=")[0].strip(): line for line in text.split("[network]")[0].splitlines()
             if "=" in line and not line.lstrip().startswith("#")}
    for key in ("steps", "batch", "size", "pattern_size", "pattern_parametrization", "lr", "lr_schedule", "lr_min",
                "pixel_weight", "adversarial_weight", "critic", "pattern_lr", "critic_lr"):
        assert "#" in lines[key], lines[key]
    assert "NAFNet-width32" in text.split("[network]")[1]
