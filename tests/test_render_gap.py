"""The render gap model (reconstruct/render_gap.py, svbrdf-fit-gap) and training with it."""

from __future__ import annotations

import pytest
import torch
from tiny_training import record_inputs, tiny_config

from cli import fit_gap as fit_gap_cli
from ltcrender import render
from ltcrender.geometry import CaptureSetup
from reconstruct import exact_pool, procedural, render_gap, training
from reconstruct.identifiability import relative_image_error
from svbrdf_base.errors import InputError

SIZE = 16


def small_pattern(seed: int = 0) -> torch.Tensor:
    return torch.rand(3, 32, 32, generator=torch.Generator().manual_seed(seed))


def materials(count: int, start: int = 700_000_000) -> torch.Tensor:
    return procedural.generate_batch(list(range(start, start + count)), SIZE, "v2")


def test_the_probes_are_the_render_and_its_parts():
    maps, pattern, setup = materials(3), small_pattern(), CaptureSetup()
    probes = render_gap.probe_images(maps, pattern, setup)
    assert probes.shape == (3, render_gap.PROBE_CHANNELS, SIZE, SIZE)
    torch.testing.assert_close(probes[:, :3], render(maps, pattern, setup))
    # the render is affine in the albedos (Schlick's Fresnel reflects at grazing angles with a zero
    # specular albedo): the two parts add up to it less the render with both albedos zero
    black = maps.clone()
    black[:, 3:6] = 0
    black[:, 7:10] = 0
    torch.testing.assert_close(probes[:, 3:6] + probes[:, 6:9] - render(black, pattern, setup), probes[:, :3],
                               rtol=1e-4, atol=1e-6)
    # a sharper lobe is a different image (the probes at other roughness carry information)
    assert float((probes[:, 9:12] - probes[:, 3:6]).abs().max()) > 1e-3


def test_an_unfitted_model_is_the_identity():
    maps, pattern, setup = materials(2), small_pattern(), CaptureSetup()
    model = render_gap.RenderGapModel(capture=render_gap.capture_key(pattern, setup))
    torch.testing.assert_close(model.apply_to(maps, pattern, setup), render(maps, pattern, setup).clamp_min(0),
                               rtol=1e-5, atol=1e-7)


def test_the_fit_learns_a_known_gap_on_materials_it_did_not_see():
    # "exact" renders: the LTC render times a known smooth function of position and roughness
    maps, pattern, setup = materials(12), small_pattern(), CaptureSetup()
    ys, xs = torch.meshgrid(torch.linspace(-1, 1, SIZE), torch.linspace(-1, 1, SIZE), indexing="ij")
    gain = torch.exp(0.05 * xs - 0.03 * ys)[None, None] * (1 + 0.04 * maps[:, 6:7])
    exact = render(maps, pattern, setup) * gain
    model = render_gap.fit_render_gap(maps[:9], exact[:9], pattern, setup, steps=800, batch=4, lr=5e-3)
    probes = render_gap.probe_images(maps[9:], pattern, setup)
    before = relative_image_error(probes[:, :3], exact[9:])
    after = relative_image_error(model.correct(maps[9:], probes).detach(), exact[9:])
    assert float(after.max()) < 0.3 * float(before.min())


def test_a_saved_model_loads_and_refuses_another_capture(tmp_path):
    maps, pattern, setup = materials(2), small_pattern(), CaptureSetup()
    model = render_gap.RenderGapModel(capture=render_gap.capture_key(pattern, setup))
    torch.nn.init.normal_(model.mlp[-1].weight, std=0.01)
    render_gap.save_render_gap(model, tmp_path / "gap.pt", {"note": 1})
    loaded = render_gap.load_render_gap(tmp_path / "gap.pt")
    assert loaded.info == {"note": 1}
    torch.testing.assert_close(loaded.apply_to(maps, pattern, setup), model.apply_to(maps, pattern, setup))
    with pytest.raises(InputError, match="another pattern"):
        loaded.apply_to(maps, small_pattern(1), setup)
    torch.save({"format": "other"}, tmp_path / "bad.pt")
    with pytest.raises(InputError, match="not a"):
        render_gap.load_render_gap(tmp_path / "bad.pt")
    with pytest.raises(InputError, match="not found"):
        render_gap.load_render_gap(tmp_path / "none.pt")


def test_training_corrects_its_online_renders_with_the_gap_model(tmp_path):
    config = tiny_config(tmp_path / "run", 1, pattern="constant", noise=0.0, render_gap=str(tmp_path / "gap.pt"))
    trainer = training.Trainer(config)
    pattern = trainer.current_pattern()
    model = render_gap.RenderGapModel(capture=render_gap.capture_key(pattern, trainer.setup))
    with torch.no_grad():
        model.mlp[-1].bias.fill_(0.1)  # every pixel times exp(0.1), whatever the inputs
    render_gap.save_render_gap(model, config.render_gap)
    inputs = record_inputs(trainer)
    trainer.train_step()
    plain = render(trainer.batches.materials(0), pattern, trainer.setup)
    expected = ((plain + render_gap.GAP_EPS) * torch.exp(torch.tensor(0.1)) - render_gap.GAP_EPS).clamp_min(0)
    torch.testing.assert_close(inputs[0], expected, rtol=1e-5, atol=1e-7)
    trainer.close()


def test_render_gap_refuses_a_changing_pattern_and_a_foreign_capture(tmp_path):
    with pytest.raises(InputError, match="pattern_lr = 0"):
        tiny_config(tmp_path, 1, render_gap="g.pt")  # a learned pattern that trains
    with pytest.raises(InputError, match="perturb"):
        tiny_config(tmp_path, 1, render_gap="g.pt", pattern="constant", perturb=True)
    config = tiny_config(tmp_path / "run", 1, pattern="constant", render_gap=str(tmp_path / "gap.pt"))
    render_gap.save_render_gap(render_gap.RenderGapModel(capture="another"), config.render_gap)
    trainer = training.Trainer(config)
    with pytest.raises(InputError, match="another pattern"):
        trainer.train_step()
    trainer.close()


def test_the_command_fits_a_pool_and_reports_its_held_out_part(tmp_path, capsys):
    pattern, setup = small_pattern(), CaptureSetup()
    exact_pool.extend_pool(tmp_path / "pool", pattern, setup, range(700_000_000, 700_000_004), 8, "v2")
    out = tmp_path / "gap.pt"
    assert fit_gap_cli.main(["--pool", str(tmp_path / "pool"), "--out", str(out), "--steps", "5",
                             "--holdout", "1"]) == 0
    assert "1 held-out pool materials" in capsys.readouterr().out
    model = render_gap.load_render_gap(out)
    assert model.info["fitted_on"] == 3 and model.capture == render_gap.capture_key(pattern, setup)
    assert fit_gap_cli.main(["--pool", str(tmp_path / "pool"), "--out", str(out), "--holdout", "4"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "none left to fit" in err[0]
