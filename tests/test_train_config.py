"""reconstruct/train_config.py: one check for every config, loaded or built in Python, and the
shipped_v2 run's config still loads as the run was started with it."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import torch

from reconstruct import train_config, training
from svbrdf_base.errors import InputError

ROOT = Path(__file__).resolve().parents[1]
TINY_NET = {"width": 4, "enc_blocks": [1], "middle_blocks": 1, "dec_blocks": [1]}


def test_training_reexports_the_config():
    assert training.TrainConfig is train_config.TrainConfig and training.load_config is train_config.load_config


@pytest.mark.parametrize(("change", "message"), [
    ({"batch": 0}, "batch must be a positive integer"), ({"lr": "fast"}, "lr must be a number"),
    ({"critic": 1}, "critic must be true or false"), ({"steps": 2.0}, "steps must be an integer"),
    ({"network": {"bogus": 1}}, r"unknown key\(s\) bogus in \[network\]"), ({"pattern": "rainbow"}, "pattern must be"),
])
def test_a_config_built_in_python_gets_the_checks_of_a_loaded_one(tmp_path, change, message):
    config = dataclasses.replace(training.load_config(None, {"out": str(tmp_path), "network": TINY_NET}), **change)
    with pytest.raises(InputError, match=message):
        config.validate()
    with pytest.raises(InputError, match=message):
        training.Trainer(config)
    path = tmp_path / "c.toml"
    key, value = next(iter(change.items()))
    path.write_text(f"[{key}]\nbogus = 1\n" if key == "network" else f"{key} = {train_config._toml_value(value)}\n")
    with pytest.raises(InputError, match=message):
        training.load_config(path)


def test_an_int_stands_for_a_float_and_the_round_trip_is_exact(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text("lr = 1\n")
    config = training.load_config(path)
    assert config.lr == 1.0 and isinstance(config.lr, float)
    path.write_text(config.to_toml())
    assert training.load_config(path) == config
    assert training.TrainConfig(lr=1).validate() is None  # built in Python, an int passes too


def test_the_shipped_v2_config_loads_and_its_checkpoint_resumes(tmp_path):
    """The run under runs/shipped_v2 resumes from this config: it must load (data_workers, its
    former key, included), equal the config.toml the run wrote, and its checkpoint must load into a
    trainer of it (read only; the trainer's own folder is tmp_path)."""
    config = training.load_config(ROOT / "configs" / "shipped_v2.toml")
    assert (config.out, config.workers, config.families, config.threads) == ("runs/shipped_v2", 1, "v2", 2)
    written = ROOT / "runs" / "shipped_v2" / "config.toml"
    if written.exists():
        assert training.load_config(written) == config
    checkpoint = ROOT / "runs" / "shipped_v2" / "checkpoint.pt"
    if not checkpoint.exists():
        return
    from reconstruct.model import CHECKPOINT_FORMAT, safe_load

    data = safe_load(checkpoint, CHECKPOINT_FORMAT)
    # the config it records (of the code that wrote it) reads as keys of today's config
    assert set(train_config._canonical_keys(data["config"])) <= {f.name for f in dataclasses.fields(config)}
    trainer = training.Trainer(dataclasses.replace(config, out=str(tmp_path)))
    trainer.load_checkpoint(checkpoint)
    assert trainer.step == data["step"] > 0
    for key, value in trainer.net.state_dict().items():
        assert torch.equal(value, data["net"][key]), key
    assert torch.equal(trainer.pattern_module.logits.detach(), data["pattern_logits"])
    assert not any(tmp_path.iterdir())  # a trainer writes nothing until train() runs


def test_a_refused_resume_leaves_the_runs_config_and_logs(tmp_path):
    values = {"out": str(tmp_path), "steps": 1, "size": 16, "batch": 2, "pattern_size": 8, "val_count": 2,
              "val_every": 1, "checkpoint_every": 1, "network": TINY_NET}
    training.train(training.load_config(None, values))
    before = {name: (tmp_path / name).read_bytes() for name in ("config.toml", "log.csv", "validation.csv")}
    other = training.load_config(None, {**values, "steps": 2, "network": {**TINY_NET, "width": 8}})
    with pytest.raises(InputError, match="checkpoint does not match"):
        training.train(other, resume=True)
    assert {name: (tmp_path / name).read_bytes() for name in before} == before
    assert torch.load(tmp_path / "checkpoint.pt", weights_only=True)["step"] == 1


def test_every_config_in_the_repository_loads():
    # the experiment configs are how arms are started and repeated: a typo in one must fail here
    root = Path(__file__).resolve().parents[1] / "configs"
    paths = sorted(root.glob("*.toml")) + sorted((root / "experiments").glob("*.toml"))
    assert len(paths) > 10
    for path in paths:
        config = training.load_config(path)
        assert config.steps > 0, path
