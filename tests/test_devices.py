"""svbrdf-train's devices: the device choice, the staged renderer path, amp, checkpoints across
devices and the distributed backend. Runs on the CPU; the ``gpu`` tests skip without CUDA."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import torch

import ltcrender
from reconstruct import procedural, training
from reconstruct.staging import Staging, resolve_device
from svbrdf_base.errors import InputError

ROOT = Path(__file__).resolve().parents[1]
TINY_NET = {"width": 4, "enc_blocks": [1], "middle_blocks": 1, "dec_blocks": [1]}
CUDA = torch.cuda.is_available()
needs_cuda = pytest.mark.skipif(not CUDA, reason="no CUDA device")
without_cuda = pytest.mark.skipif(CUDA, reason="this machine has CUDA")


def tiny_config(out: Path, steps: int, **kw) -> training.TrainConfig:
    values = {"out": str(out), "steps": steps, "size": 16, "batch": 2, "pattern_size": 8, "val_count": 2,
              "val_every": 2, "checkpoint_every": 2, "log_every": 1, "image_every": 2, "network": TINY_NET}
    values.update(kw)
    return training.load_config(None, values)


def test_device_names_resolve_and_bad_ones_are_input_errors(tmp_path):
    assert resolve_device("cpu") == torch.device("cpu")
    assert resolve_device("auto") == (torch.device("cuda", 0) if CUDA else torch.device("cpu"))
    for bad in ("gpu", "cuda:", "cuda:x", "CPU", "cuda:0:1"):
        with pytest.raises(InputError, match="device"):
            tiny_config(tmp_path, 1, device=bad)
    assert tiny_config(tmp_path, 1).device == "auto"


@without_cuda
def test_cuda_without_cuda_is_an_input_error(tmp_path):
    for name in ("cuda", "cuda:1"):
        with pytest.raises(InputError, match="CUDA is not available"):
            resolve_device(name)
        with pytest.raises(InputError, match="CUDA is not available"):
            training.Trainer(tiny_config(tmp_path, 1, device=name))


@without_cuda
def test_cli_device_cuda_without_cuda_exits_2_with_one_line(tmp_path):
    result = subprocess.run([sys.executable, "-m", "cli.svbrdf_train", "--device", "cuda", "--out", str(tmp_path),
                             "--steps", "1"], cwd=tmp_path, capture_output=True, text=True, timeout=300,
                            env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "CUDA is not available" in lines[0], result.stderr
    assert not (tmp_path / "log.csv").exists()


def test_amp_is_refused_on_the_cpu(tmp_path):
    with pytest.raises(InputError, match="amp"):
        training.Trainer(tiny_config(tmp_path, 1, amp=True, device="cpu"))


def test_backend_follows_the_device():
    assert training.process_group_backend(torch.device("cpu")) == "gloo"
    assert training.process_group_backend(torch.device("cuda", 3)) == "nccl"


def test_staged_render_gives_the_zero_copy_images_and_gradients():
    maps = procedural.generate_batch([procedural.train_seed(k) for k in range(2)], 16)
    pattern = torch.rand(3, 8, 8, generator=torch.Generator().manual_seed(1))
    setup = ltcrender.CaptureSetup()
    weights = torch.rand(2, 3, 16, 16, generator=torch.Generator().manual_seed(2))
    results = []
    for staging in (None, Staging("cpu", force=True)):
        m, p = maps.clone().requires_grad_(True), pattern.clone().requires_grad_(True)
        if staging is None:
            image = ltcrender.render(m, p, setup)
        else:
            host_m, host_p = staging.to_host(m), staging.to_host(p)
            assert host_m.data_ptr() != m.data_ptr()  # a real copy, as across PCIe
            image = staging.to_device(ltcrender.render(host_m, host_p, setup))
        (image * weights).sum().backward()
        results.append((image.detach(), m.grad, p.grad))
        if staging is not None:
            assert staging.seconds > 0
    (image_a, maps_a, pattern_a), (image_b, maps_b, pattern_b) = results
    assert torch.equal(image_a, image_b)
    assert torch.equal(pattern_a, pattern_b) and pattern_a.abs().sum() > 0
    assert torch.equal(maps_a, maps_b) and maps_a.abs().sum() > 0


def test_unforced_staging_on_the_cpu_copies_nothing():
    staging = Staging("cpu")
    x = torch.rand(4, requires_grad=True)
    assert staging.to_host(x) is x and staging.to_device(x) is x and staging.seconds == 0.0


def test_forced_staging_trains_bitwise_like_the_cpu_path(tmp_path):
    # critic and rendering loss on: every crossing of the step (pattern, image, maps, the
    # rendering loss's prediction, and their gradients) goes through the staged copies
    config = tiny_config(tmp_path, 2, device="cpu", render_loss_weight=0.5)
    plain, staged = training.Trainer(config), training.Trainer(config)
    staged.staging = Staging("cpu", force=True)
    for _ in range(2):
        assert plain.train_step() == staged.train_step()
    for key, value in plain.net.state_dict().items():
        assert torch.equal(value, staged.net.state_dict()[key]), key
    assert torch.equal(plain.current_pattern(), staged.current_pattern())
    assert not torch.equal(plain.current_pattern(), torch.full_like(plain.current_pattern(), 0.5))
    assert training.timing_split(plain)["staging"] == 0.0
    assert training.timing_split(staged)["staging"] > 0.0
    assert plain.validate() == staged.validate()


def test_checkpoint_holds_cpu_tensors_and_loads_through_map_location(tmp_path, monkeypatch):
    trainer = training.train(tiny_config(tmp_path, 2, device="cpu"))
    seen = []
    for value in _tensors(trainer.state()):
        seen.append(value.device.type)
    assert seen and set(seen) == {"cpu"}
    calls = []
    load = torch.load

    def spy(*args, **kwargs):
        calls.append(kwargs.get("map_location"))
        return load(*args, **kwargs)

    monkeypatch.setattr(torch, "load", spy)
    again = training.Trainer(tiny_config(tmp_path, 2, device="cpu"))
    again.load_checkpoint(tmp_path / "checkpoint.pt")
    assert calls == ["cpu"]
    assert again.step == 2
    for key, value in trainer.net.state_dict().items():
        assert torch.equal(value, again.net.state_dict()[key]), key
    assert torch.equal(again.current_pattern(), trainer.current_pattern())


def _tensors(value):
    if isinstance(value, torch.Tensor):
        yield value
    elif isinstance(value, dict):
        for v in value.values():
            yield from _tensors(v)
    elif isinstance(value, list | tuple):
        for v in value:
            yield from _tensors(v)


def test_lr_min_sets_the_cosine_floor(tmp_path):
    config = tiny_config(tmp_path, 10, lr=1e-3, lr_min=1e-7, lr_schedule="cosine")
    assert training.lr_factor(config, 0) == 1.0
    assert training.lr_factor(config, 10) * config.lr == pytest.approx(1e-7, rel=1e-9)
    half = training.lr_factor(config, 5)
    assert half == pytest.approx(1e-4 + (1 - 1e-4) * 0.5)
    with pytest.raises(InputError, match="lr_min"):
        tiny_config(tmp_path, 10, lr=1e-3, lr_min=1e-3)


# ----------------------------------------------------------------- on a CUDA device (skipped here)

# bf16 keeps 8 bits of mantissa: relative error ~4e-3 per rounding; through the tiny network's few
# layers the first step's pixel loss stays within 5 % of float32's (a bound, not a measured figure).
AMP_LOSS_BOUND = 0.05


@pytest.mark.gpu
@needs_cuda
def test_cuda_training_matches_the_cpu_and_bf16_stays_close(tmp_path):
    rows = {}
    for name, kw in (("cpu", {"device": "cpu"}), ("cuda", {"device": "cuda"}),
                     ("bf16", {"device": "cuda", "amp": True})):
        trainer = training.Trainer(tiny_config(tmp_path / name, 2, **kw))
        rows[name] = [trainer.train_step() for _ in range(2)]
        if name != "cpu":
            assert trainer.net.intro.weight.is_cuda and trainer.pattern_module.logits.is_cuda
            assert trainer.pattern_module.logits.dtype == torch.float32
            assert training.timing_split(trainer)["staging"] > 0
    for a, b in zip(rows["cpu"], rows["cuda"], strict=True):
        assert a["pixel"] == pytest.approx(b["pixel"], rel=1e-4)
    for a, b in zip(rows["cuda"], rows["bf16"], strict=True):
        assert a["pixel"] == pytest.approx(b["pixel"], rel=AMP_LOSS_BOUND)


@pytest.mark.gpu
@needs_cuda
def test_checkpoint_written_on_cuda_loads_on_the_cpu_and_resumes_exactly_on_cuda(tmp_path):
    straight = training.train(tiny_config(tmp_path / "a", 4, device="cuda"))
    training.train(tiny_config(tmp_path / "b", 2, device="cuda"))
    resumed = training.train(tiny_config(tmp_path / "b", 4, device="cuda"), resume=True)
    for key, value in straight.net.state_dict().items():
        assert torch.equal(value, resumed.net.state_dict()[key]), key
    on_cpu = training.Trainer(tiny_config(tmp_path / "b", 4, device="cpu"))
    on_cpu.load_checkpoint(tmp_path / "b" / "checkpoint.pt")
    for key, value in resumed.net.state_dict().items():
        assert torch.equal(value.cpu(), on_cpu.net.state_dict()[key]), key


@pytest.mark.gpu
@needs_cuda
def test_data_workers_on_cuda_hand_over_pinned_batches_equal_to_the_in_process_ones(tmp_path):
    plain = training.Trainer(tiny_config(tmp_path / "a", 4, device="cuda"))
    loaded = training.Trainer(tiny_config(tmp_path / "b", 4, device="cuda", workers=2))
    try:
        for step in (0, 1, 2, 0):
            batch = loaded.batch_materials(step)
            assert batch.is_pinned() and torch.equal(batch, plain.batch_materials(step)), step
        row = loaded.train_step()  # step 0 again, from a pinned batch through the staging
        assert row["loss"] > 0
    finally:
        loaded.close()
