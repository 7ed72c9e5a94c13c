"""The tiny training configs the training tests run (a few steps at 16 x 16 in seconds)."""

from __future__ import annotations

from pathlib import Path

from reconstruct import training

TINY_NET = {"width": 4, "enc_blocks": [1], "middle_blocks": 1, "dec_blocks": [1]}


def tiny_config(out: Path, steps: int, **kw) -> training.TrainConfig:
    """A loaded config of ``steps`` steps writing to ``out``; ``kw`` overrides any setting."""
    values = {"out": str(out), "steps": steps, "size": 16, "batch": 2, "pattern_size": 8, "val_count": 2,
              "val_every": 2, "checkpoint_every": 2, "log_every": 1, "image_every": 2, "network": TINY_NET}
    values.update(kw)
    return training.load_config(None, values)


def record_inputs(trainer: training.Trainer) -> list:
    """The list every later training step of ``trainer`` appends its network input to (a copy)."""
    inputs: list = []
    forward = trainer.net_train
    trainer.net_train = lambda image, positions=None: (inputs.append(image.detach().clone()),
                                                       forward(image, positions))[1]
    return inputs
