"""svbrdf-train: a few steps on tiny sizes, exact resume, checkpoints, configs and their errors."""

from __future__ import annotations

import csv
import math
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from tiny_training import TINY_NET, tiny_config

from reconstruct import load_model, training
from svbrdf_base.errors import InputError

ROOT = Path(__file__).resolve().parents[1]


def read_log(out: Path) -> list[list[str]]:
    with open(out / "log.csv", newline="") as f:
        return list(csv.reader(f))[1:]


def test_a_few_steps_write_everything_and_learn_the_pattern(tmp_path):
    trainer = training.train(tiny_config(tmp_path, 3))
    assert trainer.step == 3
    for name in ("checkpoint.pt", "model.pt", "pattern.png", "pattern.exr", "log.csv", "validation.csv",
                 "config.toml"):
        assert (tmp_path / name).is_file(), name
    assert [int(r[0]) for r in read_log(tmp_path)] == [1, 2, 3]
    assert all(float(r[1]) > 0 for r in read_log(tmp_path))
    pattern = trainer.current_pattern()
    assert pattern.shape == (3, 8, 8)
    assert not torch.allclose(pattern, torch.full_like(pattern, 0.5)), "the pattern received no update"
    model = load_model(tmp_path / "model.pt")
    assert torch.equal(model.pattern, pattern)
    pred = model.predict(torch.rand(2, 3, 16, 16))
    assert pred.shape == (2, 10, 16, 16)
    assert torch.allclose(pred[:, 0:3].norm(dim=1), torch.ones(2, 16, 16), atol=1e-4)
    assert model.setup.same_geometry(trainer.setup)
    split = training.timing_split(trainer)
    assert set(split) == {"data", "render", "staging", "network", "critic"}
    assert split["staging"] == 0.0  # on the CPU nothing is copied


def test_pattern_lr_zero_holds_the_resumed_pattern_while_the_network_learns(tmp_path):
    first = training.train(tiny_config(tmp_path, 2))
    pattern, weights = first.current_pattern(), [p.detach().clone() for p in first.net.parameters()]
    held = training.train(tiny_config(tmp_path, 4, pattern_lr=0.0), resume=True)
    assert held.step == 4
    assert torch.equal(held.current_pattern(), pattern)
    assert not held.pattern_module.logits.requires_grad  # no gradient is computed for a held pattern
    assert torch.equal(load_model(tmp_path / "model.pt").pattern, pattern)
    assert any(not torch.equal(a, b.detach()) for a, b in zip(weights, held.net.parameters(), strict=True))
    with pytest.raises(InputError, match="pattern_lr"):
        tiny_config(tmp_path, 1, pattern_lr=-0.1)


def test_ema_averages_the_weights_step_by_step_and_is_what_ships(tmp_path):
    decay = 0.75
    trainer = training.Trainer(tiny_config(tmp_path, 3, ema=decay))
    expected = [p.detach().clone() for p in trainer.net.parameters()]
    for _ in range(3):
        trainer.train_step()
        expected = [decay * e + (1 - decay) * p.detach() for e, p in zip(expected, trainer.net.parameters(),
                                                                           strict=True)]
    trainer.close()
    averaged = list(trainer.ema_net.parameters())
    for e, a in zip(expected, averaged, strict=True):
        torch.testing.assert_close(a, e, rtol=1e-5, atol=1e-7)
    assert any(not torch.equal(a, p) for a, p in zip(averaged, trainer.net.parameters(), strict=True))
    trainer.export_model(tmp_path / "ema_model.pt")
    shipped = load_model(tmp_path / "ema_model.pt")
    assert shipped.info["ema"] == decay
    for a, b in zip(shipped.net.parameters(), averaged, strict=True):
        assert torch.equal(a, b)


def test_ema_resumes_exactly_and_starts_from_a_checkpoint_without_one(tmp_path):
    straight, resumed, late = tmp_path / "straight", tmp_path / "resumed", tmp_path / "late"
    a = training.train(tiny_config(straight, 4, ema=0.9))
    training.train(tiny_config(resumed, 2, ema=0.9))
    b = training.train(tiny_config(resumed, 4, ema=0.9), resume=True)
    for x, y in zip(a.ema_net.parameters(), b.ema_net.parameters(), strict=True):
        assert torch.equal(x, y)
    before = training.train(tiny_config(late, 2))  # no average in this checkpoint
    start = [p.detach().clone() for p in before.net.parameters()]
    switched = training.Trainer(tiny_config(late, 4, ema=0.9))
    switched.load_checkpoint(late / "checkpoint.pt")
    for x, y in zip(switched.ema_net.parameters(), start, strict=True):
        assert torch.equal(x, y)
    for bad in (1.0, -0.1):
        with pytest.raises(InputError, match="ema"):
            tiny_config(tmp_path, 1, ema=bad)


def read_csv(path: Path) -> list[list[str]]:
    with open(path, newline="") as f:
        return list(csv.reader(f))


def test_resume_repeats_the_uninterrupted_run(tmp_path):
    straight, resumed = tmp_path / "straight", tmp_path / "resumed"
    a = training.train(tiny_config(straight, 4))
    training.train(tiny_config(resumed, 2))
    # A run killed after its last checkpoint (step 2) has logged a step the resume repeats.
    with open(resumed / "log.csv", "a", newline="") as f:
        csv.writer(f).writerow(["3", "9.9", "9.9", "0", "0", "1.0"])
    b = training.train(tiny_config(resumed, 4), resume=True)
    straight_log, resumed_log = read_csv(straight / "log.csv"), read_csv(resumed / "log.csv")
    assert straight_log[0] == resumed_log[0] == list(training.CSV_FIELDS)
    assert [int(r[0]) for r in resumed_log[1:]] == [1, 2, 3, 4]  # every step once, the stale row dropped
    # Row for row the same numbers; only the wall-clock column may differ.
    seconds = training.CSV_FIELDS.index("seconds")
    assert [r[:seconds] + r[seconds + 1:] for r in straight_log] == [r[:seconds] + r[seconds + 1:] for r in resumed_log]
    assert all(float(r[seconds]) >= 0 for r in resumed_log[1:])
    assert read_csv(straight / "validation.csv") == read_csv(resumed / "validation.csv")
    for key, value in a.net.state_dict().items():
        assert torch.equal(value, b.net.state_dict()[key]), key
    assert torch.equal(a.current_pattern(), b.current_pattern())


def test_resume_is_exact_with_the_relighting_loss(tmp_path):
    """Its lights are drawn from (seed, step, rank): a resumed run repeats the straight one."""
    a = training.train(tiny_config(tmp_path / "straight", 4, relight_loss_weight=0.5, critic=False))
    training.train(tiny_config(tmp_path / "resumed", 2, relight_loss_weight=0.5, critic=False))
    b = training.train(tiny_config(tmp_path / "resumed", 4, relight_loss_weight=0.5, critic=False), resume=True)
    for key, value in a.net.state_dict().items():
        assert torch.equal(value, b.net.state_dict()[key]), key
    without = training.train(tiny_config(tmp_path / "without", 4, critic=False))
    assert any(not torch.equal(v, without.net.state_dict()[k]) for k, v in a.net.state_dict().items())


def test_a_time_limit_stops_on_a_scored_checkpoint_and_resume_finishes_the_same_run(tmp_path):
    straight, limited = tmp_path / "straight", tmp_path / "limited"
    a = training.train(tiny_config(straight, 4, val_every=10, checkpoint_every=10))
    # a limit every step passes: the run stops after step 1, validated and checkpointed there
    stopped = training.train(tiny_config(limited, 4, val_every=10, checkpoint_every=10), time_limit=1e-9)
    assert stopped.step == 1
    assert [int(r[0]) for r in read_csv(limited / "validation.csv")[1:]] == [1]
    assert torch.load(limited / "checkpoint.pt", weights_only=False)["step"] == 1
    b = training.train(tiny_config(limited, 4, val_every=10, checkpoint_every=10), resume=True)
    assert b.step == 4
    for key, value in a.net.state_dict().items():
        assert torch.equal(value, b.net.state_dict()[key]), key
    with pytest.raises(InputError, match="time limit"):
        training.train(tiny_config(tmp_path / "zero", 4), time_limit=0)


def test_fixed_patterns_train_without_a_pattern_parameter(tmp_path):
    trainer = training.train(tiny_config(tmp_path, 1, pattern="step", critic=False))
    assert trainer.pattern_module is None
    assert torch.equal(trainer.current_pattern()[:, :, -1], torch.ones(3, 8))


def test_cosine_schedule_decays_to_zero_and_resumes_exactly(tmp_path):
    config = tiny_config(tmp_path / "a", 10, lr_schedule="cosine", lr_decay_from=4)
    assert [training.lr_factor(config, s) for s in (0, 3, 4)] == [1.0, 1.0, 1.0]
    assert training.lr_factor(config, 7) == pytest.approx(0.5)
    assert training.lr_factor(config, 10) == pytest.approx(0.0, abs=1e-12)
    assert training.lr_factor(tiny_config(tmp_path, 10), 9) == 1.0  # constant by default
    straight = training.train(tiny_config(tmp_path / "a", 6, lr_schedule="cosine", lr_decay_from=2))
    expected = 0.5 * (1 + math.cos(math.pi * 3 / 4))  # the factor of the last (6th) step
    assert straight.opt_net.param_groups[0]["lr"] == pytest.approx(straight.config.lr * expected)
    assert straight.opt_pattern.param_groups[0]["lr"] == pytest.approx(straight.config.pattern_lr * expected)
    training.train(tiny_config(tmp_path / "b", 3, lr_schedule="cosine", lr_decay_from=2))
    resumed = training.train(tiny_config(tmp_path / "b", 6, lr_schedule="cosine", lr_decay_from=2), resume=True)
    assert [r[:5] for r in read_log(tmp_path / "a")] == [r[:5] for r in read_log(tmp_path / "b")]
    for key, value in straight.net.state_dict().items():
        assert torch.equal(value, resumed.net.state_dict()[key]), key


def test_config_round_trip_and_errors(tmp_path):
    config = tiny_config(tmp_path, 5)
    path = tmp_path / "c.toml"
    path.write_text(config.to_toml())
    assert training.load_config(path) == config
    for bad, message in ((("batch = 0\n"), "batch"), ("unknown_key = 1\n", "unknown key"),
                         ("lr = \"fast\"\n", "lr"), ("[network]\nwidth = -1\n", "network"),
                         ("pattern = \"rainbow\"\n", "pattern"), ("steps = [\n", "TOML"),
                         ("lr_schedule = \"step\"\n", "lr_schedule"),
                         ("steps = 10\nlr_decay_from = 10\n", "lr_decay_from")):
        path.write_text(bad)
        with pytest.raises(InputError, match=message):
            training.load_config(path)


def test_garbage_or_foreign_checkpoint_is_a_clear_error(tmp_path):
    trainer = training.Trainer(tiny_config(tmp_path, 1))
    garbage = tmp_path / "checkpoint.pt"
    garbage.write_bytes(b"not a checkpoint at all" * 10)
    with pytest.raises(InputError, match="checkpoint.pt"):
        trainer.load_checkpoint(garbage)
    torch.save({"format": "something-else"}, garbage)
    with pytest.raises(InputError, match="format"):
        trainer.load_checkpoint(garbage)
    with pytest.raises(InputError, match="no such file"):
        load_model(tmp_path / "missing.pt")


def run_cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "cli.svbrdf_train", *args], cwd=cwd, capture_output=True,
                          text=True, timeout=300, env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})


@pytest.mark.parametrize("args, text", [
    (["--config", "bad.toml"], "unknown key"),
    (["--config", "badvalue.toml"], "batch"),
    (["--out", "/proc/forbidden/run", "--steps", "1"], "/proc/forbidden/run"),
    (["--steps", "0"], "positive"),
    (["--workers", "-1"], "argument --workers: expected an integer >= 0"),
    (["--time-limit", "0", "--print-config"], "argument --time-limit: expected a positive number"),
    (["--renderer", "gpu", "--print-config"], "renderer must be one of opencl, oracle"),
    (["--renderer", "oracle", "--pattern", "point", "--print-config"], "has no oracle"),
])
def test_cli_bad_input_exits_2_with_one_line(tmp_path, args, text):
    (tmp_path / "bad.toml").write_text("nonsense = 3\n")
    (tmp_path / "badvalue.toml").write_text("batch = -4\n")
    result = run_cli(*args, cwd=tmp_path)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and text in lines[0], result.stderr
    assert "Traceback" not in result.stderr


def test_cli_print_config_is_loadable(tmp_path):
    result = run_cli("--print-config", "--steps", "7", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    (tmp_path / "printed.toml").write_text(result.stdout)
    assert training.load_config(tmp_path / "printed.toml").steps == 7


def test_cli_renderer_and_workers_reach_the_config(tmp_path):
    result = run_cli("--print-config", "--renderer", "oracle", "--workers", "3", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    (tmp_path / "printed.toml").write_text(result.stdout)
    config = training.load_config(tmp_path / "printed.toml")
    assert (config.renderer, config.workers) == ("oracle", 3)
    result = run_cli("--print-config", "--config", str(ROOT / "configs" / "shipped_v2.toml"), "--workers", "0",
                     cwd=tmp_path)  # that file says data_workers = 1: the flag wins
    assert result.returncode == 0, result.stderr
    assert "workers = 0\n" in result.stdout and 'renderer = "opencl"' in result.stdout


# --------------------------------------------------------------------- levers (all off by default)

def test_shipped_and_ablation_configs_keep_every_lever_off(tmp_path):
    defaults = training.TrainConfig()
    for name in ("shipped.toml", "ablation.toml"):
        config = training.load_config(ROOT / "configs" / name, {"out": str(tmp_path)})
        for key in ("loss_balance", "map_loss", "render_loss_weight", "channels_last", "compile",
                    "workers"):
            assert getattr(config, key) == getattr(defaults, key), (name, key)
        for key in ("normal_output", "upsample_init", "global_track"):
            assert config.network[key] == defaults.network[key], (name, key)
    assert (defaults.loss_balance, defaults.render_loss_weight, defaults.channels_last, defaults.compile,
            defaults.workers) == ("none", 0.0, False, False, 0)


class _StopAt(Exception):
    pass


def _stop_at(step: int):
    def progress(done: int, total: int, row: dict) -> None:
        if done == step:
            raise _StopAt(step)
    return progress


def test_zero_and_two_workers_give_the_same_batches_from_any_step(tmp_path):
    from reconstruct.data_loading import BatchLoader, BatchSpec

    for data in ("procedural", str(_strip_folder(tmp_path, 24))):
        spec = BatchSpec(data, 16, 0, 4, rank=1, world=2, families="v2")
        loader = BatchLoader(spec, 12, workers=2)
        try:
            # 5..8 from the loader's start, then a jump back (as a benchmark or a resume asks), then
            # the run's last step and one past it (made in this process)
            for step in (5, 6, 7, 8, 2, 3, 11, 12):
                batch = loader.get(step)
                assert batch.shape == (2, 10, 16, 16)
                assert torch.equal(batch, training.batch_materials(data, 16, 0, step, 4, 1, 2, "v2")), (data, step)
            workers = loader.loader._iterator._workers
            assert len(workers) == 2 and all(w.is_alive() for w in workers)
        finally:
            loader.close()
        assert not any(w.is_alive() for w in workers)
    assert not torch.equal(training.batch_materials("procedural", 16, 0, 5, 4, 0, 2, "v2"),
                           training.batch_materials("procedural", 16, 0, 5, 4, 1, 2, "v2"))  # ranks differ


def test_closing_the_loader_while_a_worker_makes_a_batch_is_clean():
    from reconstruct.data_loading import BatchLoader, BatchSpec

    loader = BatchLoader(BatchSpec("procedural", 128, 0, 8), 50, workers=1)
    loader.get(0)  # the worker goes on to make steps 1 and 2
    workers = loader.loader._iterator._workers
    # shut down mid-batch, the worker aborts (exit code -6), and the loader may raise "killed by signal"
    loader.close()
    assert loader.loader._iterator is None
    assert [w.exitcode for w in workers] == [0]


def _strip_folder(tmp_path: Path, size: int) -> Path:
    from reconstruct import procedural
    from reconstruct.deschaintre import write_strip

    folder = tmp_path / "strips"
    folder.mkdir()
    for k in range(3):
        write_strip(folder / f"{k:03d}.png", torch.full((3, size, size), 0.5), procedural.generate(k, size))
    return folder


def test_resume_stays_exact_with_two_workers_stopped_inside_the_loader(tmp_path):
    plain = training.train(tiny_config(tmp_path / "plain", 4))
    # stopped after step 3 (checkpoint at 2) with the last step's batch queued in the workers, resumed at 2
    with pytest.raises(_StopAt):
        training.train(tiny_config(tmp_path / "resumed", 4, workers=2), progress=_stop_at(3))
    resumed = training.train(tiny_config(tmp_path / "resumed", 4, workers=2), resume=True)
    assert resumed.loader is None  # closed at the end of train()
    logs = [[r[:5] for r in read_log(tmp_path / name)] for name in ("plain", "resumed")]
    assert logs[0] == logs[1] and [int(r[0]) for r in logs[1]] == [1, 2, 3, 4]
    for key, value in plain.net.state_dict().items():
        assert torch.equal(value, resumed.net.state_dict()[key]), key
    assert torch.equal(plain.current_pattern(), resumed.current_pattern())


def test_data_workers_is_the_former_name_of_workers(tmp_path):
    path = tmp_path / "old.toml"
    path.write_text("data_workers = 3\n")
    config = training.load_config(path)
    assert config.workers == 3 and "data_workers" not in config.to_toml()
    assert training.load_config(path, {"workers": 1}).workers == 1  # an override wins over the file
    assert training.load_config(None, {"data_workers": 2}).workers == 2
    path.write_text("data_workers = 3\nworkers = 3\n")
    with pytest.raises(InputError, match="former name"):
        training.load_config(path)
    shipped_v2 = training.load_config(ROOT / "configs" / "shipped_v2.toml")  # says data_workers = 1
    assert shipped_v2.workers == 1


def test_every_lever_on_trains_and_logs_the_rendering_loss(tmp_path):
    network = {**TINY_NET, "normal_output": "height", "upsample_init": "icnr", "global_track": True}
    config = tiny_config(tmp_path, 2, network=network, channels_last=True, loss_balance="log",
                         map_loss="l2", render_loss_weight=0.5, relight_loss_weight=0.5, critic=False)
    trainer = training.Trainer(config)
    before = {k: v.clone() for k, v in trainer.net.state_dict().items()}
    assert trainer.net.intro.weight.is_contiguous(memory_format=torch.channels_last)
    rows = [trainer.train_step() for _ in range(2)]
    assert all(math.isfinite(r["loss"]) and r["render"] > 0 for r in rows)
    assert all(r["relight"] > 0 for r in rows)
    assert all(not torch.equal(before[k], v) for k, v in trainer.net.state_dict().items()
               if k.startswith(("global_in", "intro", "ending")))
    assert math.isfinite(trainer.validate()["average"])
    trainer.save_checkpoint()
    again = training.Trainer(config)
    again.load_checkpoint(tmp_path / "checkpoint.pt")
    image = torch.rand(1, 3, 16, 16, generator=torch.Generator().manual_seed(0)) * 0.2
    with torch.no_grad():
        assert torch.equal(again.net(image), trainer.net(image))
    model = load_model(tmp_path / "model.pt")
    assert model.net.config()["normal_output"] == "height" and model.net.global_in is not None


def test_families_choose_the_training_materials(tmp_path):
    from reconstruct import procedural

    seeds = training.batch_seeds(3, 6)
    v1 = training.batch_materials("procedural", 16, 0, 3, 6)
    v2 = training.batch_materials("procedural", 16, 0, 3, 6, families="v2")
    assert torch.equal(v1, procedural.generate_batch(seeds, 16, "v1"))
    assert torch.equal(v2, procedural.generate_batch(seeds, 16, "v2"))
    # the v2 mix keeps v1's material wherever a seed draws the classic family, and only there
    same = [torch.equal(a, b) for a, b in zip(v1, v2, strict=True)]
    assert same == [procedural.draw_family(s, "v2") == "classic" for s in seeds] and not all(same)
    trainer = training.Trainer(tiny_config(tmp_path, 1, families="v2"))
    assert torch.equal(trainer.batch_materials(0), training.batch_materials("procedural", 16, 0, 0, 2, families="v2"))


@pytest.mark.parametrize("bad, message", [
    ({"families": "v3"}, "families"),
    ({"workers": -1}, "workers"), ({"data_workers": -1}, "workers"),
    ({"render_loss_weight": -1.0}, "render_loss_weight"),
    ({"render_loss_weight": 1.0, "pattern": "point"}, "render_loss_weight"),
    ({"relight_loss_weight": -1.0}, "relight_loss_weight"), ({"relight_lights": 0}, "relight_lights"),
    ({"loss_balance": "equal"}, "loss_balance"), ({"network": {"normal_output": "free"}}, "normal_output"),
    ({"map_loss": "huber"}, "map_loss"),
])
def test_bad_lever_values_are_input_errors(tmp_path, bad, message):
    with pytest.raises(InputError, match=message):
        tiny_config(tmp_path, 1, **bad)


@pytest.mark.slow
def test_compiled_training_step_matches_eager(tmp_path):
    eager = training.Trainer(tiny_config(tmp_path / "eager", 2, critic=False))
    compiled = training.Trainer(tiny_config(tmp_path / "compiled", 2, critic=False, compile=True))
    for _ in range(2):
        a, b = eager.train_step(), compiled.train_step()
        assert a["loss"] == pytest.approx(b["loss"], rel=1e-4)


@pytest.mark.parametrize("channels_last", [False, True])
def test_the_shipped_model_is_a_step_of_its_config_and_its_run_resumes(tmp_path, channels_last):
    # the shipped model is runs/shipped_v2 at one step: its network and pattern are exactly the
    # trainer's of that config, and the run's committed checkpoint resumes into the config
    config = training.load_config(ROOT / "configs" / "shipped_v2.toml",
                                  {"out": str(tmp_path), "channels_last": channels_last})
    trainer = training.Trainer(config)
    model = load_model()
    trainer.net.load_state_dict(model.net.state_dict())  # strict: the same network, key for key
    assert model.info["size"] == config.size and model.info["pattern_kind"] == config.pattern
    assert model.pattern.shape == trainer.current_pattern().shape
    assert model.setup.same_geometry(trainer.setup)
    trainer.load_checkpoint(ROOT / "runs" / "shipped_v2" / "checkpoint.pt")
    assert trainer.step >= model.info["steps"]
