"""Procedural SVBRDF generator: layout, determinism, ranges, normal convention, variety, seeds."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from reconstruct import procedural
from reconstruct.encoding import DIFFUSE, NORMAL, ROUGHNESS, SPECULAR
from reconstruct.procedural import (
    KINDS,
    ROUGHNESS_MIN,
    TEST_SEED_START,
    TRAIN_SEED_LIMIT,
    ProceduralDataset,
    generate,
    generate_batch,
    generate_with_info,
    height_to_normal,
    is_test_seed,
    structures,
    train_seed,
)
from reconstruct.procedural import test_seeds as held_out_seeds  # aliased: pytest would collect it

VARIETY_SEEDS = range(200)
VARIETY_SIZE = 64


@pytest.fixture(scope="module")
def variety():
    """200 materials at size 64 with their descriptions (about half a second)."""
    return [generate_with_info(seed, VARIETY_SIZE) for seed in VARIETY_SEEDS]


@pytest.mark.parametrize("size", [8, 37, 64, 100])
def test_shape_and_dtype(size):
    m = generate(5, size)
    assert isinstance(m, torch.Tensor)
    assert m.shape == (10, size, size)
    assert m.dtype == torch.float32
    assert m.is_contiguous()


def test_deterministic_bitwise_and_independent_of_global_rng():
    np.random.seed(1)
    torch.manual_seed(1)
    a = generate(1234, 64)
    np.random.seed(2)
    torch.manual_seed(2)
    state = np.random.get_state()[1].copy()
    torch_state = torch.get_rng_state().clone()
    b = generate(1234, 64)
    assert torch.equal(a, b)
    assert a.numpy().tobytes() == b.numpy().tobytes()
    # The generator must not consume the global random streams either.
    assert np.array_equal(np.random.get_state()[1], state)
    assert torch.equal(torch.get_rng_state(), torch_state)


def test_recipe_does_not_depend_on_size():
    for seed in range(30):
        assert generate_with_info(seed, 32)[1] == generate_with_info(seed, 80)[1]


def test_different_seeds_differ():
    maps = [generate(seed, 32) for seed in range(20)]
    for i in range(len(maps)):
        for j in range(i + 1, len(maps)):
            assert not torch.equal(maps[i], maps[j]), (i, j)


def test_batch_matches_single():
    seeds = [3, 17, 99]
    batch = generate_batch(seeds, 32)
    assert batch.shape == (3, 10, 32, 32)
    for k, seed in enumerate(seeds):
        assert torch.equal(batch[k], generate(seed, 32))
    assert generate_batch([], 16).shape == (0, 10, 16, 16)


def test_bad_arguments():
    with pytest.raises(ValueError):
        generate(0, 4)
    with pytest.raises(ValueError):
        generate(-1, 32)


def test_valid_ranges(variety):
    for m, info in variety:
        assert np.isfinite(m.numpy()).all(), info
        n = m[NORMAL]
        assert torch.allclose(n.norm(dim=0), torch.ones(VARIETY_SIZE, VARIETY_SIZE), atol=1e-4), info
        assert (n[2] > 0).all(), info
        for sl in (DIFFUSE, SPECULAR):
            assert m[sl].min() >= 0.0 and m[sl].max() <= 1.0, info
        assert m[ROUGHNESS].min() >= ROUGHNESS_MIN - 1e-7 and m[ROUGHNESS].max() <= 1.0, info


def test_normal_sign_convention_ramps():
    size = 32
    t = (torch.arange(size, dtype=torch.float64) + 0.5) / size - 0.5
    x = t[None, :].expand(size, size)  # x grows with the column
    y = -t[:, None].expand(size, size)  # y decreases with the row (row 0 is the +y edge)
    a = 0.7
    n = height_to_normal(a * x)
    expected = torch.tensor([-a, 0.0, 1.0]) / math.sqrt(1 + a * a)
    assert torch.allclose(n, expected[:, None, None].expand(3, size, size).float(), atol=1e-5)
    b = -1.3
    n = height_to_normal(b * y)
    expected = torch.tensor([0.0, -b, 1.0]) / math.sqrt(1 + b * b)
    assert torch.allclose(n, expected[:, None, None].expand(3, size, size).float(), atol=1e-5)
    # strength scales the height
    n = height_to_normal(x, strength=a)
    assert torch.allclose(n[0], torch.full((size, size), -a / math.sqrt(1 + a * a)), atol=1e-5)


def test_normals_point_away_from_a_bump():
    size = 33
    t = (np.arange(size) + 0.5) / size - 0.5
    x, y = t[None, :], -t[:, None]
    h = 0.05 * np.exp(-(x * x + y * y) / (2 * 0.1**2))
    n = height_to_normal(h)
    c = size // 2
    assert n[0, c, c + 5] > 0.05 and n[0, c, c - 5] < -0.05  # right of the peak leans to +x
    assert n[1, c - 5, c] > 0.05 and n[1, c + 5, c] < -0.05  # rows above (+y) lean to +y
    assert abs(float(n[0, c, c])) < 1e-6 and abs(float(n[1, c, c])) < 1e-6


def test_every_kind_appears(variety):
    kinds = {info["kind"] for _, info in variety}
    assert kinds == set(KINDS)


def test_roughness_spans_mirror_to_rough(variety):
    means = np.array([float(m[ROUGHNESS].mean()) for m, _ in variety])
    assert (means < 0.1).sum() >= 2
    assert (means > 0.9).sum() >= 2
    stds = np.array([float(m[ROUGHNESS].std()) for m, _ in variety])
    assert (stds > 0.05).mean() > 0.3  # a good share has spatially varying roughness
    assert (stds < 0.01).sum() >= 2  # and some are uniform


def test_metals_and_dielectrics(variety):
    metals = dielectrics = 0
    for m, _ in variety:
        spec, diff = m[SPECULAR], m[DIFFUSE]
        if spec.mean() > 0.5 and diff.mean() < 0.1:
            metals += 1
        if spec.min() >= 0.02 - 1e-6 and spec.max() <= 0.08 + 1e-6:
            dielectrics += 1
            assert torch.allclose(spec[0], spec[1]) and torch.allclose(spec[1], spec[2])  # grey F0
    assert metals >= 10
    assert dielectrics >= 50
    # Some metals are tinted (gold, copper...): channel means differ clearly.
    tinted = [m for m, _ in variety if m[SPECULAR].mean() > 0.5
              and float(m[SPECULAR].mean((1, 2)).max() - m[SPECULAR].mean((1, 2)).min()) > 0.15]
    assert len(tinted) >= 3


def test_mixtures_present(variety):
    names = [info["mixture"] for _, info in variety]
    assert sum(n is not None for n in names) >= 60
    assert {"grout", "noise", "scratches", "flakes"} <= set(names)
    # Metal next to dielectric in the same map (exposed metal, flakes in paint, metal tiles).
    both = sum(bool(m[SPECULAR].max() > 0.5 and m[SPECULAR].min() < 0.1) for m, _ in variety)
    assert both >= 10


def test_bump_strength_varies(variety):
    tilt = np.array([float(1.0 - m[2].mean()) for m, _ in variety])  # 1 - mean n_z
    assert (tilt < 1e-3).sum() >= 5  # nearly flat materials
    assert (tilt > 0.1).sum() >= 10  # strongly bumped ones


def test_structures_tie_masks_and_tone_to_height():
    """Grout is the low part of a tile field; wood colour follows the ring grooves."""
    st = structures.tile_structure(np.random.default_rng(7), 128, brick=False)
    assert isinstance(st, procedural.Structure) and st.mask_name == "grout"
    grout = st.mask > 0.5
    assert grout.any() and (~grout).any()
    assert st.height[grout].mean() < st.height[~grout].mean()
    for seed in range(5):
        st = structures.wood_structure(np.random.default_rng(seed), 64)
        tone, height = st.tone, st.height
        # Dark late-wood rings (high tone) are the grooves.
        assert height[tone > 0.6].mean() < height[tone < 0.3].mean() - 0.1, seed


def test_seed_ranges_disjoint():
    tests = held_out_seeds(1000)
    assert len(set(tests)) == 1000
    assert min(tests) >= TRAIN_SEED_LIMIT and min(tests) == TEST_SEED_START
    assert held_out_seeds(10) == tests[:10]
    assert all(is_test_seed(s) for s in tests)
    assert not any(is_test_seed(train_seed(i)) for i in (0, 1, 12345, TRAIN_SEED_LIMIT - 1))
    assert train_seed(0) == 0 and train_seed(TRAIN_SEED_LIMIT - 1) == TRAIN_SEED_LIMIT - 1
    with pytest.raises(ValueError):
        train_seed(TRAIN_SEED_LIMIT)
    with pytest.raises(ValueError):
        train_seed(-1)
    with pytest.raises(ValueError):
        held_out_seeds(-1)


def test_dataset_indexing_and_iteration():
    ds = ProceduralDataset(24, length=5, seed_offset=100)
    assert len(ds) == 5
    items = list(ds)
    assert len(items) == 5
    for i, item in enumerate(items):
        assert torch.equal(item, generate(train_seed(100 + i), 24))
        assert torch.equal(ds[i], item)
    with pytest.raises(IndexError):
        ds[5]
    infinite = ProceduralDataset(16)
    with pytest.raises(TypeError):
        len(infinite)
    it = iter(infinite)
    assert torch.equal(next(it), generate(0, 16)) and torch.equal(next(it), generate(1, 16))


def test_dataset_with_workers_covers_each_index_once():
    ds = ProceduralDataset(16, length=6)
    loader = torch.utils.data.DataLoader(ds, batch_size=None, num_workers=2)
    got = list(loader)
    assert len(got) == 6
    expected = [generate(i, 16) for i in range(6)]
    for e in expected:
        assert sum(torch.equal(e, g) for g in got) == 1
