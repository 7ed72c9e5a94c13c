"""Training on random crops of whole renders (reconstruct/crops.py, ``crop`` in the training config)
and the network's windowed channel attention (TLC) that goes with it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import tiny_training
import torch
import torch.nn.functional as F
from tiny_training import TINY_NET

from reconstruct import load_model, training
from reconstruct.crops import crop_positions, crop_windows, take_crops
from reconstruct.network import SVBRDFNet, local_mean
from svbrdf_base.errors import InputError


def tiny_config(out: Path, steps: int, **kw) -> training.TrainConfig:
    return tiny_training.tiny_config(out, steps, **{"size": 32, "crop": 16, "critic": False, **kw})


def test_windows_are_a_function_of_seed_step_and_rank_and_reach_every_placement():
    a = crop_windows(0, 5, 0, 4, 32, 16)
    assert np.array_equal(a, crop_windows(0, 5, 0, 4, 32, 16))
    assert not np.array_equal(a, crop_windows(0, 6, 0, 4, 32, 16))
    assert not np.array_equal(a, crop_windows(0, 5, 1, 4, 32, 16))
    many = np.concatenate([crop_windows(0, s, 0, 8, 20, 16) for s in range(200)])
    assert many.min() == 0 and many.max() == 20 - 16  # both edges, nothing outside
    assert len({tuple(w) for w in many}) == 25  # all 5 x 5 placements
    with pytest.raises(ValueError):
        crop_windows(0, 0, 0, 1, 16, 17)


def test_a_crop_gets_the_positions_of_its_pixels_in_the_whole_render():
    size, crop = 24, 8
    windows = np.array([[0, 0], [16, 3], [5, 16]])
    pos = crop_positions(windows, size, crop)
    assert pos.shape == (3, 2, crop, crop)
    for b, (r, c) in enumerate(windows):
        cols = c + np.arange(crop)
        rows = r + np.arange(crop)
        # CONVENTIONS s.2: x = 2 (j + 0.5) / W - 1 grows with the column, y = 1 - 2 (i + 0.5) / H
        expect_x = np.broadcast_to(2 * (cols + 0.5) / size - 1, (crop, crop))
        expect_y = np.broadcast_to((1 - 2 * (rows + 0.5) / size)[:, None], (crop, crop))
        np.testing.assert_allclose(pos[b, 0].numpy(), expect_x, atol=1e-6)
        np.testing.assert_allclose(pos[b, 1].numpy(), expect_y, atol=1e-6)
    image = torch.arange(2 * 3 * size * size, dtype=torch.float32).view(2, 3, size, size)
    cut = take_crops(image, windows[:2], crop)
    assert torch.equal(cut[1], image[1, :, 16:24, 3:11])


def test_local_mean_is_the_box_mean_held_at_the_edges():
    x = torch.randn(2, 3, 9, 11, dtype=torch.float64)
    m = local_mean(x, 3)
    torch.testing.assert_close(m[..., 1:-1, 1:-1], F.avg_pool2d(x, 3, stride=1))
    torch.testing.assert_close(m[..., 0, 1:-1], m[..., 1, 1:-1])  # the first row takes its neighbour's box
    torch.testing.assert_close(local_mean(x, 50), x.mean(dim=(2, 3), keepdim=True).expand_as(x))


def test_windowed_attention_equals_global_on_frames_no_larger_and_differs_on_larger_ones():
    torch.manual_seed(0)
    plain = SVBRDFNet(**TINY_NET)
    for name, p in plain.named_parameters():
        if name.endswith(("beta", "gamma")):
            torch.nn.init.normal_(p)  # fresh blocks are the identity: give the attention a say
    windowed = SVBRDFNet(**TINY_NET, attention_window=16)
    windowed.load_state_dict(plain.state_dict())
    small, large = torch.rand(1, 3, 16, 16), torch.rand(1, 3, 48, 48)
    assert torch.equal(plain(small), windowed(small))
    assert (plain(large) - windowed(large)).abs().max() > 1e-4
    with pytest.raises(ValueError, match="attention_window"):
        SVBRDFNet(attention_window=-1)


def test_the_network_trains_on_the_step_s_windows_with_their_positions(tmp_path):
    trainer = training.Trainer(tiny_config(tmp_path, 2))
    seen = []
    trainer.net.register_forward_pre_hook(lambda module, args: seen.append(args))
    trainer.train_step()
    image, positions = seen[-1]
    assert image.shape == (2, 3, 16, 16)
    torch.testing.assert_close(positions, crop_positions(crop_windows(0, 0, 0, 2, 32, 16), 32, 16))


def test_a_cropped_run_trains_on_windows_validates_whole_and_resumes_exactly(tmp_path):
    straight = training.train(tiny_config(tmp_path / "straight", 4))
    assert straight.net.config()["attention_window"] == 16
    model = load_model(tmp_path / "straight" / "model.pt")
    assert model.net.config()["attention_window"] == 16
    assert model.predict(torch.rand(1, 3, 32, 32)).shape == (1, 10, 32, 32)
    training.train(tiny_config(tmp_path / "resumed", 2))
    resumed = training.train(tiny_config(tmp_path / "resumed", 4), resume=True)
    for key, value in straight.net.state_dict().items():
        assert torch.equal(value, resumed.net.state_dict()[key]), key
    whole = training.train(tiny_config(tmp_path / "whole", 2, crop=0))
    assert whole.net.config()["attention_window"] == 0


@pytest.mark.parametrize("bad, message", [
    ({"crop": 32}, "crop"), ({"crop": 8}, "crop"),
    ({"network": {**TINY_NET, "attention_window": 8}}, "attention_window"),
    ({"render_loss_weight": 1.0}, "crop"), ({"relight_loss_weight": 1.0}, "crop"),
])
def test_bad_crop_settings_are_input_errors(tmp_path, bad, message):
    with pytest.raises(InputError, match=message):
        tiny_config(tmp_path, 1, **bad)
