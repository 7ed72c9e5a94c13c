"""The exact-render pool (reconstruct/exact_pool.py, svbrdf-exact-pool) and training on it."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from tiny_training import record_inputs, tiny_config

from cli import exact_pool as exact_pool_cli
from ltcrender import render
from ltcrender.exact import render_exact
from ltcrender.geometry import CaptureSetup
from reconstruct import exact_pool, procedural, training
from reconstruct.metrics import map_rmse
from svbrdf_base.errors import InputError

SIZE, SEEDS = 8, [700_000_000, 700_000_001, 700_000_002]


def small_pattern(seed: int = 0) -> torch.Tensor:
    # texels of the shipped pattern's order of size (1/64 of the screen; it has 1/256), where the
    # pool's supersampling clamp costs a small fraction of the LTC renderer's error
    return torch.rand(3, 64, 64, generator=torch.Generator().manual_seed(seed))


def relative_rmse(a: torch.Tensor, b: torch.Tensor) -> float:
    return float((a - b).pow(2).mean().sqrt() / b.pow(2).mean().sqrt())


def test_the_pool_holds_each_materials_exact_render_and_resumes_where_it_stopped(tmp_path):
    pattern, setup = small_pattern(), CaptureSetup()
    seen = []
    made = exact_pool.extend_pool(tmp_path, pattern, setup, SEEDS[:2], SIZE, "v2",
                                  lambda done, total, seed, s: seen.append((done, total, seed)))
    assert made == 2 and seen == [(1, 2, SEEDS[0]), (2, 2, SEEDS[1])]
    assert exact_pool.extend_pool(tmp_path, pattern, setup, SEEDS, SIZE, "v2") == 1  # only the missing one
    pool = exact_pool.load_pool(tmp_path, pattern, setup, SIZE, "v2")
    assert pool.seeds == SEEDS and pool.maps.shape == (3, 10, SIZE, SIZE) and pool.images.shape == (3, 3, SIZE, SIZE)
    for k, seed in enumerate(SEEDS):
        maps = procedural.generate(seed, SIZE, "v2")
        assert torch.equal(pool.maps[k], maps)
        # the exact renderer at a finer supersampling than the pool's clamp: the same image to the
        # midpoint rule's error (relative RMSE), unlike the online renderer's approximation
        fine = render_exact(maps[None], pattern, setup, supersample=8)[0]
        assert relative_rmse(pool.images[k], fine) < 1e-3
    assert relative_rmse(render(pool.maps, pattern, setup), pool.images) > 3e-3


def test_a_pool_is_never_mixed_with_another_capture(tmp_path):
    pattern, setup = small_pattern(), CaptureSetup()
    exact_pool.extend_pool(tmp_path, pattern, setup, SEEDS[:1], SIZE, "v2")
    with pytest.raises(InputError, match="another pattern"):
        exact_pool.load_pool(tmp_path, small_pattern(1), setup, SIZE, "v2")
    with pytest.raises(InputError, match="another pattern"):
        exact_pool.extend_pool(tmp_path, small_pattern(1), setup, SEEDS[1:2], SIZE, "v2")
    with pytest.raises(InputError, match="size"):
        exact_pool.load_pool(tmp_path, pattern, setup, 16, "v2")
    with pytest.raises(InputError, match="families"):
        exact_pool.load_pool(tmp_path, pattern, setup, SIZE, "v1")
    with pytest.raises(InputError, match="setup"):
        exact_pool.load_pool(tmp_path, pattern, CaptureSetup(h=0.9), SIZE, "v2")
    with pytest.raises(InputError, match="not found"):
        exact_pool.load_pool(tmp_path / "none", pattern, setup, SIZE, "v2")
    with pytest.raises(ValueError, match="train index"):  # a held-out seed is never rendered into a pool
        exact_pool.extend_pool(tmp_path, pattern, setup, procedural.test_seeds(1), SIZE, "v2")


def test_pool_indices_are_a_pure_function_of_seed_step_and_rank():
    a = exact_pool.pool_indices(0, 5, 0, 8, 0.5, 100)
    assert len(a) == 4 and int(a.max()) < 100
    assert torch.equal(a, exact_pool.pool_indices(0, 5, 0, 8, 0.5, 100))
    assert not torch.equal(a, exact_pool.pool_indices(0, 6, 0, 8, 0.5, 100))
    assert len(exact_pool.pool_indices(0, 5, 0, 8, 0.0, 100)) == 0


def test_training_takes_a_share_of_each_batch_from_the_pool(tmp_path):
    config = tiny_config(tmp_path / "run", 2, pattern="constant", noise=0.0, exact_fraction=0.5,
                         exact_pool=str(tmp_path / "pool"), families="v2")
    trainer = training.Trainer(config)
    exact_pool.extend_pool(tmp_path / "pool", trainer.current_pattern(), trainer.setup, SEEDS, 16, "v2")
    inputs = record_inputs(trainer)
    trainer.train_step()
    picked = exact_pool.pool_indices(config.seed, 0, 0, 2, 0.5, 3)
    assert len(picked) == 1
    pool = trainer.exact_pool
    torch.testing.assert_close(inputs[0][:1], pool.images[picked], rtol=0, atol=0)
    # the other sample is the online render of the step's own material
    own = trainer.batches.materials(0)[1:]
    torch.testing.assert_close(inputs[0][1:], render(own, trainer.current_pattern(), trainer.setup))
    trainer.close()


def test_exact_fraction_refuses_a_changing_pattern_or_a_missing_pool(tmp_path):
    with pytest.raises(InputError, match="exact_pool"):
        tiny_config(tmp_path, 1, exact_fraction=0.5, pattern="constant")
    with pytest.raises(InputError, match="pattern_lr = 0"):
        tiny_config(tmp_path, 1, exact_fraction=0.5, exact_pool="p")  # a learned pattern that trains
    with pytest.raises(InputError, match="perturb"):
        tiny_config(tmp_path, 1, exact_fraction=0.5, exact_pool="p", pattern="constant", perturb=True)
    with pytest.raises(InputError, match="exact_fraction"):
        tiny_config(tmp_path, 1, exact_fraction=1.5, exact_pool="p", pattern="constant")
    trainer = training.Trainer(tiny_config(tmp_path, 1, exact_fraction=0.5, exact_pool=str(tmp_path / "none"),
                                           pattern="learned", pattern_lr=0.0))
    with pytest.raises(InputError, match="not found"):
        trainer.train_step()


def test_the_command_refuses_bad_input_with_one_line(tmp_path, capsys):
    assert exact_pool_cli.main(["--out", str(tmp_path), "--count", "1", "--families", "v9"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "families" in err[0]
    last = str(procedural.TRAIN_SEED_LIMIT - 2)
    assert exact_pool_cli.main(["--out", str(tmp_path), "--count", "5", "--start", last]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "training range" in err[0]


def test_val_exact_validates_on_exact_renders_made_once(tmp_path):
    config = tiny_config(tmp_path, 2, pattern="constant", val_exact=True, pattern_size=64)
    trainer = training.train(config)
    inputs = tmp_path / "validation_exact_inputs.pt"
    stored = torch.load(inputs, weights_only=True)
    maps = procedural.generate_batch(procedural.test_seeds(config.val_count), config.size)
    assert torch.equal(stored["maps"], maps)
    fine = render_exact(maps, trainer.current_pattern(), trainer.setup, supersample=8)
    assert relative_rmse(stored["images"], fine) < 1e-3
    rows = (tmp_path / "validation_exact.csv").read_text().splitlines()
    assert rows[0] == "step,normal,diffuse,roughness,specular,average" and rows[1].startswith("2,")
    assert rows[1] != (tmp_path / "validation.csv").read_text().splitlines()[1]  # the online inputs' row
    made = inputs.stat().st_mtime_ns
    training.train(tiny_config(tmp_path, 4, pattern="constant", val_exact=True, pattern_size=64), resume=True)
    assert inputs.stat().st_mtime_ns == made  # reused, not rendered again
    assert [r.split(",")[0] for r in (tmp_path / "validation_exact.csv").read_text().splitlines()[1:]] == ["2", "4"]
    with pytest.raises(InputError, match="val_exact"):
        tiny_config(tmp_path, 1, val_exact=True)  # a learned pattern that trains


def test_a_mix_of_two_materials_renders_exactly_to_the_mix_of_their_renders():
    # the exact renderer is a sum per texel: two materials joined by a mask render, exactly, to their
    # images joined by that mask, which is what lets exact_mix make new exact samples from a pool
    pattern, setup = small_pattern(), CaptureSetup()
    maps = torch.stack([procedural.generate(seed, SIZE, "v2") for seed in SEEDS[:2]])
    images = render_exact(maps, pattern, setup, supersample=2)
    pool = exact_pool.ExactPool(SEEDS[:2], maps, images)
    g = torch.Generator().manual_seed(3)
    mask = exact_pool.mix_mask(g, SIZE)[None, None]
    mixed_maps, mixed_images = exact_pool.mixed_samples(pool, torch.tensor([0]), torch.tensor([1]), mask)
    direct = render_exact(mixed_maps, pattern, setup, supersample=2)
    torch.testing.assert_close(mixed_images, direct, rtol=1e-6, atol=1e-7)
    assert torch.equal(mixed_maps[0][:, ~mask[0, 0]], maps[0][:, ~mask[0, 0]])
    assert torch.equal(mixed_maps[0][:, mask[0, 0]], maps[1][:, mask[0, 0]])
    # the LTC renderer is per texel too, but it is not the image the pool holds
    assert relative_rmse(render(mixed_maps, pattern, setup), direct) > 3e-3


def test_mix_masks_take_both_materials_and_mixes_are_a_pure_function_of_seed_step_and_rank():
    g = torch.Generator().manual_seed(0)
    shares = []
    for _ in range(200):
        mask = exact_pool.mix_mask(g, 32)
        assert mask.dtype == torch.bool and mask.shape == (32, 32)
        shares.append(float(mask.float().mean()))
    assert min(shares) > 0 and max(shares) < 1
    assert 0.35 < sum(shares) / len(shares) < 0.65
    pooled = torch.arange(8)
    partners, masks = exact_pool.pool_mixes(0, 5, 0, pooled, 100, 16, 0.5)
    again = exact_pool.pool_mixes(0, 5, 0, pooled, 100, 16, 0.5)
    assert torch.equal(partners, again[0]) and torch.equal(masks, again[1])
    assert not torch.equal(masks, exact_pool.pool_mixes(0, 6, 0, pooled, 100, 16, 0.5)[1])
    mixed = masks.flatten(1).any(1)
    assert torch.equal(partners[~mixed], pooled[~mixed])  # an unmixed sample is itself
    none = exact_pool.pool_mixes(0, 5, 0, pooled, 100, 16, 0.0)
    assert torch.equal(none[0], pooled) and not none[1].any()
    every = exact_pool.pool_mixes(0, 5, 0, pooled, 100, 16, 1.0)[1]
    assert every.flatten(1).any(1).all()
    # one sample's draw does not depend on the probability of mixing the others
    assert torch.equal(every[mixed], masks[mixed])


def test_training_with_exact_mix_takes_mixed_pool_samples(tmp_path):
    config = tiny_config(tmp_path / "run", 2, pattern="constant", noise=0.0, exact_fraction=1.0, exact_mix=1.0,
                         exact_pool=str(tmp_path / "pool"), families="v2")
    trainer = training.Trainer(config)
    exact_pool.extend_pool(tmp_path / "pool", trainer.current_pattern(), trainer.setup, SEEDS, 16, "v2")
    inputs = record_inputs(trainer)
    trainer.train_step()
    pool = trainer.exact_pool
    picked = exact_pool.pool_indices(config.seed, 0, 0, 2, 1.0, 3)
    partners, masks = exact_pool.pool_mixes(config.seed, 0, 0, picked, 3, 16, 1.0)
    _, want = exact_pool.mixed_samples(pool, picked, partners, masks)
    torch.testing.assert_close(inputs[0], want, rtol=0, atol=0)
    trainer.close()


def test_exact_mix_needs_the_pool_and_a_probability():
    with pytest.raises(InputError, match="exact_mix"):
        tiny_config("unused", 1, exact_mix=0.5, pattern="constant")
    with pytest.raises(InputError, match="exact_mix"):
        tiny_config("unused", 1, exact_mix=1.5, exact_fraction=0.5, exact_pool="p", pattern="constant")


def test_the_pool_stores_each_materials_albedo_parts_and_adds_them_to_older_materials(tmp_path):
    pattern, setup = small_pattern(), CaptureSetup()
    exact_pool.extend_pool(tmp_path, pattern, setup, SEEDS[:2], SIZE, "v2")
    pool = exact_pool.load_pool(tmp_path, pattern, setup, SIZE, "v2")
    assert pool.parts.shape == (2, 9, SIZE, SIZE) and pool.has_parts.all()
    direct = torch.cat([exact_pool.render_material(pool.maps[k:k + 1], pattern, setup) for k in range(2)])
    torch.testing.assert_close(pool.images, direct, rtol=1e-5, atol=1e-7)
    # a material made before the parts existed: its file without them
    path = exact_pool.material_path(tmp_path, SEEDS[0])
    entry = torch.load(path, weights_only=True)
    torch.save({k: v for k, v in entry.items() if k != "parts"}, path)
    partial = exact_pool.load_pool(tmp_path, pattern, setup, SIZE, "v2")
    assert partial.has_parts.tolist() == [False, True] and not partial.parts[0].any()
    assert exact_pool.add_parts(tmp_path) == 1 and exact_pool.add_parts(tmp_path) == 0
    torch.testing.assert_close(torch.load(path, weights_only=True)["parts"], entry["parts"], rtol=0, atol=0)
    # an image from another pattern is refused, not paired with parts it does not match
    other = torch.load(exact_pool.material_path(tmp_path, SEEDS[1]), weights_only=True)
    wrong = exact_pool.render_material(other["maps"][None], small_pattern(1), setup)[0]
    torch.save({"seed": other["seed"], "maps": other["maps"], "image": wrong},
               exact_pool.material_path(tmp_path, SEEDS[1]))
    with pytest.raises(InputError, match="do not compose"):
        exact_pool.add_parts(tmp_path)


def test_recoloured_samples_are_exact_renders_of_new_albedos_over_the_same_normals_and_roughness():
    pattern, setup = small_pattern(), CaptureSetup()
    maps = torch.stack([procedural.generate(seed, SIZE, "v2") for seed in SEEDS])
    parts = torch.cat([exact_pool.render_material_parts(maps[k:k + 1], pattern, setup) for k in range(3)])
    has = torch.tensor([True, True, False])
    new, images, picked = exact_pool.recolour(0, 4, 0, maps, parts, has, 1.0)
    assert picked.tolist() == [True, True, False]
    assert torch.equal(new[2], maps[2])  # no parts: never recoloured
    for k in (0, 1):
        assert torch.equal(new[k, 0:3], maps[k, 0:3]) and torch.equal(new[k, 6], maps[k, 6])
        assert not torch.equal(new[k, 3:6], maps[k, 3:6])
        assert float(new[k, 3:10].min()) >= 0 and float(new[k, 3:10].max()) <= 1
        # the composed image is the exact renderer's image of the recoloured maps
        direct = exact_pool.render_material(new[k:k + 1], pattern, setup)
        torch.testing.assert_close(images[k:k + 1], direct, rtol=1e-5, atol=1e-7)
    again = exact_pool.recolour(0, 4, 0, maps, parts, has, 1.0)
    assert torch.equal(again[0], new) and torch.equal(again[1], images)
    assert not exact_pool.recolour(0, 4, 0, maps, parts, has, 0.0)[2].any()
    # over many draws: metals (F0 >= 0.5 on average, a dark diffuse) and dielectrics (grey F0 in the
    # generator's range), about half each
    rng_maps = maps[0]
    kinds = []
    for k in range(60):
        out = exact_pool.recoloured_albedos(np.random.default_rng(k), rng_maps)
        ks, kd = out[7:10], out[3:6]
        if float(ks.mean()) >= 0.4:
            assert float(kd.max()) <= 0.03 + 1e-6
            kinds.append("metal")
        else:
            assert 0.02 - 1e-6 <= float(ks.min()) and float(ks.max()) <= 0.08 + 1e-6
            assert torch.equal(ks[0], ks[1]) and torch.equal(ks[1], ks[2])
            kinds.append("dielectric")
    assert 15 <= kinds.count("metal") <= 45


def test_training_with_exact_recolour_takes_recoloured_pool_samples(tmp_path):
    config = tiny_config(tmp_path / "run", 2, pattern="constant", noise=0.0, exact_fraction=1.0,
                         exact_recolour=1.0, exact_pool=str(tmp_path / "pool"), families="v2")
    trainer = training.Trainer(config)
    exact_pool.extend_pool(tmp_path / "pool", trainer.current_pattern(), trainer.setup, SEEDS, 16, "v2")
    inputs = record_inputs(trainer)
    trainer.train_step()
    pool = trainer.exact_pool
    picked = exact_pool.pool_indices(config.seed, 0, 0, 2, 1.0, 3)
    _, want, recoloured = exact_pool.recolour(config.seed, 0, 0, pool.maps[picked], pool.parts[picked],
                                              pool.has_parts[picked], 1.0)
    assert recoloured.all()
    torch.testing.assert_close(inputs[0], want, rtol=0, atol=0)
    assert not torch.allclose(inputs[0], pool.images[picked])
    trainer.close()
    with pytest.raises(InputError, match="exact_recolour"):
        tiny_config(tmp_path, 1, exact_recolour=0.5, pattern="constant")


def test_the_parts_are_loaded_only_when_asked_for(tmp_path):
    pattern, setup = small_pattern(), CaptureSetup()
    exact_pool.extend_pool(tmp_path, pattern, setup, SEEDS[:1], SIZE, "v2")
    assert exact_pool.load_pool(tmp_path, pattern, setup, SIZE, "v2", with_parts=False).parts is None
    assert exact_pool.load_pool(tmp_path, pattern, setup, SIZE, "v2").parts.shape == (1, 9, SIZE, SIZE)


def test_a_lazily_loaded_pool_reads_the_same_tensors_as_the_eager_one(tmp_path):
    pattern, setup = small_pattern(), CaptureSetup()
    exact_pool.extend_pool(tmp_path, pattern, setup, SEEDS, SIZE, "v2")
    path = exact_pool.material_path(tmp_path, SEEDS[1])  # one material without parts
    entry = torch.load(path, weights_only=True)
    torch.save({k: v for k, v in entry.items() if k != "parts"}, path)
    eager = exact_pool.load_pool(tmp_path, pattern, setup, SIZE, "v2")
    lazy = exact_pool.load_pool(tmp_path, pattern, setup, SIZE, "v2", lazy=True)
    assert lazy.seeds == eager.seeds and len(lazy) == 3 and lazy.maps.shape == eager.maps.shape
    for index in (torch.tensor([2, 0, 2]), [1], slice(1, 3), 0):
        for field in ("maps", "images", "parts", "has_parts"):
            assert torch.equal(getattr(lazy, field)[index], getattr(eager, field)[index])
    assert exact_pool.load_pool(tmp_path, pattern, setup, SIZE, "v2", with_parts=False, lazy=True).parts is None


def test_val_holdout_validates_on_a_held_apart_pool(tmp_path):
    config = tiny_config(tmp_path / "run", 2, pattern="constant", val_holdout=str(tmp_path / "held"),
                         val_holdout_count=2, families="v2")
    trainer = training.Trainer(config)
    exact_pool.extend_pool(tmp_path / "held", trainer.current_pattern(), trainer.setup, SEEDS, 16, "v2")
    trainer.close()
    trainer = training.train(config)
    rows = (tmp_path / "run" / "validation_holdout.csv").read_text().splitlines()
    assert rows[0] == "step,normal,diffuse,roughness,specular,average" and rows[1].startswith("2,")
    held = exact_pool.load_pool(tmp_path / "held", trainer.current_pattern(), trainer.setup, 16, "v2")
    with torch.no_grad():
        want = map_rmse(trainer.shipped_net()(held.images[:2]), held.maps[:2])
    assert float(rows[1].split(",")[-1]) == pytest.approx(want["average"], abs=1e-5)
    training.train(tiny_config(tmp_path / "run", 4, pattern="constant", val_holdout=str(tmp_path / "held"),
                               val_holdout_count=2, families="v2"), resume=True)
    rows = (tmp_path / "run" / "validation_holdout.csv").read_text().splitlines()
    assert [r.split(",")[0] for r in rows[1:]] == ["2", "4"]
    with pytest.raises(InputError, match="val_holdout"):
        tiny_config(tmp_path, 1, pattern="constant", val_holdout="p", exact_pool="p", exact_fraction=0.5)
    with pytest.raises(InputError, match="val_holdout"):
        tiny_config(tmp_path, 1, val_holdout="p")  # a learned pattern that trains
