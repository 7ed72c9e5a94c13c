"""svbrdf-train's ``renderer = "oracle"``: the torch oracle (``ltcrender.torch_ltc.render_torch``) as
the trainer's renderer. Its batches and pattern gradients against the OpenCL op's, to the tolerances
the oracle is tested to in tests/test_ltc_render.py; a run that trains, validates, checkpoints and
resumes exactly; the staged crossing forced on the CPU; and the refused combinations."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest
import torch
from test_ltc_render import BACKWARD_TOL, FORWARD_TOL, rel_err
from tiny_training import tiny_config

from reconstruct import training
from reconstruct.staging import Staging
from svbrdf_base.errors import InputError


def _spy(trainer: training.Trainer) -> tuple[list, list]:
    """What ``trainer.render`` returns and what the network's training forward is given."""
    renders, inputs = [], []
    render = trainer.render

    def recording(*args):
        renders.append(render(*args))
        return renders[-1]

    trainer.render = recording
    trainer.net.register_forward_pre_hook(
        lambda module, args: inputs.append([a if a is None else a.detach() for a in args]))
    return renders, inputs


@pytest.mark.parametrize("shape", [{}, {"size": 32, "crop": 16}], ids=["whole", "crop"])
def test_the_oracle_trainer_renders_the_opencl_batch_and_pattern_gradient(tmp_path, shape):
    # critic and sensor noise on, as trained; the logits random, so the pattern is not a constant screen
    logits = torch.randn(3, 8, 8, generator=torch.Generator().manual_seed(5))
    runs = {}
    for renderer in ("opencl", "oracle"):
        trainer = training.Trainer(tiny_config(tmp_path / renderer, 1, renderer=renderer, **shape))
        with torch.no_grad():
            trainer.pattern_module.logits.copy_(logits)
        renders, inputs = _spy(trainer)
        row = trainer.train_step()
        runs[renderer] = (renders[0].detach(), inputs[-1], trainer.pattern_module.logits.grad.clone(), row)
    (image, net_in, grad, row), (ref_image, ref_in, ref_grad, ref_row) = runs["opencl"], runs["oracle"]
    size = shape.get("size", 16)
    assert image.shape == ref_image.shape == (2, 3, size, size)
    assert ref_image.abs().max() > 1e-3  # a lit image, not a vacuous comparison
    assert rel_err(image, ref_image) <= FORWARD_TOL
    # what the network trained on: the noisy image (and with crop its windows, at the same positions)
    assert net_in[0].shape == ref_in[0].shape == (2, 3, shape.get("crop", size), shape.get("crop", size))
    assert rel_err(net_in[0], ref_in[0]) <= FORWARD_TOL
    if shape:
        assert torch.equal(net_in[1], ref_in[1])
    # the pattern's gradient of the whole step's loss, by the OpenCL backward and by autograd
    assert ref_grad.abs().max() > 0 and grad.shape == ref_grad.shape == (3, 8, 8)
    assert rel_err(grad, ref_grad) <= BACKWARD_TOL
    assert row["loss"] == pytest.approx(ref_row["loss"], rel=1e-4)


def _rows(path: Path) -> list[list[str]]:
    with open(path, newline="") as f:
        return list(csv.reader(f))


def test_an_oracle_run_trains_validates_checkpoints_and_resumes_exactly(tmp_path):
    straight = training.train(tiny_config(tmp_path / "straight", 4, renderer="oracle"))
    training.train(tiny_config(tmp_path / "resumed", 2, renderer="oracle"))
    resumed = training.train(tiny_config(tmp_path / "resumed", 4, renderer="oracle"), resume=True)
    assert resumed.step == 4 and resumed.oracle
    seconds = training.CSV_FIELDS.index("seconds")
    logs = [[r[:seconds] + r[seconds + 1:] for r in _rows(tmp_path / name / "log.csv")]
            for name in ("straight", "resumed")]
    assert logs[0] == logs[1] and [int(r[0]) for r in logs[1][1:]] == [1, 2, 3, 4]
    validation = [_rows(tmp_path / name / "validation.csv") for name in ("straight", "resumed")]
    assert validation[0] == validation[1] and len(validation[0]) == 3  # header, steps 2 and 4
    for key, value in straight.net.state_dict().items():
        assert torch.equal(value, resumed.net.state_dict()[key]), key
    pattern = straight.current_pattern()
    assert torch.equal(pattern, resumed.current_pattern())
    assert not torch.equal(pattern, torch.full_like(pattern, 0.5)), "the oracle's gradient moved no texel"
    assert 'renderer = "oracle"' in (tmp_path / "resumed" / "config.toml").read_text()
    assert straight.val_images.device.type == "cpu" and straight.val_images.shape == (2, 3, 16, 16)
    split = training.timing_split(straight)
    assert split["render"] > 0 and split["staging"] == 0.0  # nothing crosses on the CPU


def test_forced_staging_of_the_oracle_trains_bitwise_like_the_cpu_path(tmp_path):
    # the maps' crossing before the render, and the rendering loss (still the OpenCL op, staged)
    config = tiny_config(tmp_path, 2, renderer="oracle", render_loss_weight=0.5)
    plain, staged = training.Trainer(config), training.Trainer(config)
    staged.staging = Staging("cpu", force=True)
    for _ in range(2):
        row = plain.train_step()
        assert row == staged.train_step() and row["render"] > 0
    for key, value in plain.net.state_dict().items():
        assert torch.equal(value, staged.net.state_dict()[key]), key
    assert torch.equal(plain.current_pattern(), staged.current_pattern())
    assert training.timing_split(staged)["staging"] > 0.0
    assert plain.validate() == staged.validate()


def test_fixed_patterns_render_through_the_oracle(tmp_path):
    trainer = training.train(tiny_config(tmp_path, 1, renderer="oracle", pattern="step", critic=False))
    assert trainer.pattern_module is None and trainer.val_images.abs().max() > 0


@pytest.mark.parametrize("bad, message", [
    ({"renderer": "oracle", "pattern": "point"}, "point light .* has no oracle"),
    ({"renderer": "cuda"}, "renderer must be one of opencl, oracle"),
    ({"renderer": 1}, "renderer must be a string"),
])
def test_bad_renderer_settings_are_input_errors(tmp_path, bad, message):
    with pytest.raises(InputError, match=message):
        tiny_config(tmp_path, 1, **bad)
    config = tiny_config(tmp_path, 1, pattern="point")
    config.renderer = "oracle"  # built in Python: the Trainer's own check refuses it too
    with pytest.raises(InputError, match="no oracle"):
        training.Trainer(config)


def test_the_default_renderer_is_opencl_and_old_configs_load(tmp_path):
    assert training.TrainConfig().renderer == "opencl"
    root = Path(__file__).resolve().parents[1]
    for name in ("shipped.toml", "shipped_v2.toml", "paper.toml"):
        assert training.load_config(root / "configs" / name).renderer == "opencl", name
