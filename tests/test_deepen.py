"""Growing a training checkpoint's network (reconstruct/deepen.py, svbrdf-deepen): identity blocks
or wider blocks, the same outputs and the same next step."""

from __future__ import annotations

import pytest
import torch
from tiny_training import TINY_NET, tiny_config

from cli import deepen as deepen_cli
from reconstruct import training
from reconstruct.deepen import grown_checkpoint
from reconstruct.model import CHECKPOINT_FORMAT, safe_load, safe_save
from svbrdf_base.errors import InputError

DEEPER = {**TINY_NET, "enc_blocks": [2], "middle_blocks": 3}
WIDER = {**TINY_NET, "dw_expand": 3, "ffn_expand": 4}


def trained(tmp_path, network=TINY_NET, steps=2):
    trainer = training.Trainer(tiny_config(tmp_path, steps, pattern="constant", critic=False, network=network))
    for _ in range(steps):
        trainer.train_step()
        trainer.step += 1
    trainer.save_checkpoint()
    return trainer


def test_a_deepened_checkpoint_computes_the_same_maps_and_takes_the_same_next_step(tmp_path):
    base = trained(tmp_path / "base")
    data = safe_load(tmp_path / "base" / "checkpoint.pt", CHECKPOINT_FORMAT)
    deep_data = grown_checkpoint(data, DEEPER)
    assert deep_data["net_config"]["middle_blocks"] == 3 and deep_data["step"] == data["step"]
    (tmp_path / "deep").mkdir()
    safe_save(deep_data, tmp_path / "deep" / "checkpoint.pt")
    deep = training.Trainer(tiny_config(tmp_path / "deep", 4, pattern="constant", critic=False, network=DEEPER))
    deep.load_checkpoint(tmp_path / "deep" / "checkpoint.pt")
    assert sum(p.numel() for p in deep.net.parameters()) > sum(p.numel() for p in base.net.parameters())
    image = torch.rand(2, 3, 16, 16, generator=torch.Generator().manual_seed(0))
    base.net.eval(), deep.net.eval()
    with torch.no_grad():
        torch.testing.assert_close(deep.net(image), base.net(image), rtol=0, atol=0)
        torch.testing.assert_close(deep.shipped_net()(image), base.shipped_net()(image), rtol=0, atol=0)
    base.net.train(), deep.net.train()
    # the next step: the same loss, the same update of every old weight (the new blocks pass the
    # gradient through unchanged while their scales are zero), and the new blocks start to move
    logs_base, logs_deep = base.train_step(), deep.train_step()
    assert logs_deep["loss"] == pytest.approx(logs_base["loss"], rel=1e-6)
    deep_params = dict(deep.net.named_parameters())
    for name, p in base.net.named_parameters():
        torch.testing.assert_close(deep_params[name], p, rtol=1e-5, atol=1e-7)
    assert float(deep_params["middle.2.beta"].detach().abs().max()) > 0
    base.close(), deep.close()


def test_a_widened_checkpoint_computes_the_same_maps_and_its_old_weights_take_the_same_next_step(tmp_path):
    base = trained(tmp_path / "base")
    data = safe_load(tmp_path / "base" / "checkpoint.pt", CHECKPOINT_FORMAT)
    (tmp_path / "wide").mkdir()
    safe_save(grown_checkpoint(data, WIDER), tmp_path / "wide" / "checkpoint.pt")
    wide = training.Trainer(tiny_config(tmp_path / "wide", 4, pattern="constant", critic=False, network=WIDER))
    wide.load_checkpoint(tmp_path / "wide" / "checkpoint.pt")
    old = dict(base.net.named_parameters())
    new = dict(wide.net.named_parameters())
    # the middle runs at 8 channels: its attention branch had 8 hidden channels in two gated halves of
    # 4, now 12 in halves of 6; its feed-forward branch 16 in halves of 8, now 32 in halves of 16
    assert new["middle.0.conv1.weight"].shape[0] == 24 and new["middle.0.conv4.weight"].shape[0] == 32
    image = torch.rand(2, 3, 16, 16, generator=torch.Generator().manual_seed(0))
    base.net.eval(), wide.net.eval()
    with torch.no_grad():
        torch.testing.assert_close(wide.net(image), base.net(image), rtol=1e-6, atol=1e-7)
        torch.testing.assert_close(wide.shipped_net()(image), base.shipped_net()(image), rtol=1e-6, atol=1e-7)
    base.net.train(), wide.net.train()
    logs_base, logs_wide = base.train_step(), wide.train_step()
    assert logs_wide["loss"] == pytest.approx(logs_base["loss"], rel=1e-6)

    def close(a, b):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-7)

    for name, p in old.items():  # every weight whose shape stayed takes the same step
        if new[name].shape == p.shape:
            close(new[name], p)
    gated = lambda w, half_old, half_new: torch.cat([w[:half_old], w[half_new:half_new + half_old]])  # noqa: E731
    close(gated(new["middle.0.conv1.weight"], 8, 12), old["middle.0.conv1.weight"])
    close(gated(new["middle.0.conv2.weight"], 8, 12), old["middle.0.conv2.weight"])
    close(gated(new["middle.0.conv4.bias"], 8, 16), old["middle.0.conv4.bias"])
    close(new["middle.0.sca.1.weight"][:8, :8], old["middle.0.sca.1.weight"])
    close(new["middle.0.conv3.weight"][:, :8], old["middle.0.conv3.weight"])
    close(new["middle.0.conv5.weight"][:, :8], old["middle.0.conv5.weight"])
    # the layers reading the new hidden channels start at zero weight for them, and move
    assert float(new["middle.0.conv3.weight"][:, 8:].detach().abs().max()) > 0
    assert float(new["middle.0.conv5.weight"][:, 8:].detach().abs().max()) > 0
    base.close(), wide.close()


def test_only_block_counts_and_expansions_may_grow(tmp_path):
    trained(tmp_path, steps=1).close()
    data = safe_load(tmp_path / "checkpoint.pt", CHECKPOINT_FORMAT)
    with pytest.raises(InputError, match="width"):
        grown_checkpoint(data, {**TINY_NET, "width": 8})
    with pytest.raises(InputError, match="middle_blocks"):
        grown_checkpoint(data, {**TINY_NET, "middle_blocks": 0})
    with pytest.raises(InputError, match="enc_blocks"):
        grown_checkpoint(data, {**TINY_NET, "enc_blocks": [1, 1], "dec_blocks": [1, 1]})
    with pytest.raises(InputError, match="ffn_expand"):
        grown_checkpoint(data, {**TINY_NET, "ffn_expand": 1})


def test_the_command_writes_the_checkpoint_and_refuses_bad_input_with_one_line(tmp_path, capsys):
    trained(tmp_path / "base", steps=1).close()
    config = tmp_path / "deeper.toml"
    config.write_text('out = "x"\nsize = 16\npattern = "constant"\ncritic = false\n[network]\nwidth = 4\n'
                      'enc_blocks = [2]\nmiddle_blocks = 3\ndec_blocks = [1]\n')
    out = tmp_path / "deep.pt"
    assert deepen_cli.main(["--checkpoint", str(tmp_path / "base" / "checkpoint.pt"), "--config", str(config),
                            "--out", str(out)]) == 0
    assert "weights" in capsys.readouterr().out
    assert safe_load(out, CHECKPOINT_FORMAT)["net_config"]["enc_blocks"] == [2]
    config.write_text('out = "x"\n[network]\nwidth = 8\n')
    assert deepen_cli.main(["--checkpoint", str(tmp_path / "base" / "checkpoint.pt"), "--config", str(config),
                            "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "width" in err[0]
