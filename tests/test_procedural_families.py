"""The widened generator (``families="v2"``): each new family draws what it promises, all outputs
are valid SVBRDFs, bitwise deterministic per seed, the classic families are unchanged, and the
family proportions follow the configured mix."""

from __future__ import annotations

import colorsys
import math

import numpy as np
import pytest
import torch

from reconstruct import procedural as P
from reconstruct.encoding import DIFFUSE, NORMAL, ROUGHNESS, SPECULAR, linear_to_srgb
from reconstruct.procedural.generator import generate_with_fields

SIZE = 48
SEEDS = range(400)
# Finite-difference gradient bounds per sample width (change per map width): the smooth family
# stays far below what sharp structures have (a grout line or a tile edge is ~SIZE per width).
SMOOTH_ALBEDO_GRADIENT_MAX = 4.0
SMOOTH_NORMAL_GRADIENT_MAX = 16.0


@pytest.fixture(scope="module")
def widened():
    """400 seeds under v2 at size 48 with descriptions and the fields behind them (about 2 s)."""
    return [generate_with_fields(seed, SIZE, "v2") for seed in SEEDS]


def of_family(widened, family):
    got = [(out, info, fields) for out, info, fields in widened if info["family"] == family]
    assert len(got) >= 30, (family, len(got))  # 15 % of 400 is 60
    return got


def max_gradient(x: torch.Tensor) -> float:
    """Largest finite difference between neighbouring pixels, per sample width."""
    x = x.numpy()
    size = x.shape[-1]
    return float(max(np.abs(np.diff(x, axis=-1)).max(), np.abs(np.diff(x, axis=-2)).max()) * size)


def saturation(linear_rgb) -> float:
    srgb = linear_to_srgb(torch.as_tensor(np.asarray(linear_rgb, np.float32))).numpy()
    return colorsys.rgb_to_hsv(*(float(c) for c in srgb))[1]


# --- the classic families and the default --------------------------------------------------------
def test_default_is_v1_and_v2_classic_draws_are_the_v1_materials():
    assert P.DEFAULT_FAMILIES == "v1"
    classic_in_v2 = 0
    for seed in list(range(40)) + P.test_seeds(10):
        old, info = P.generate_with_info(seed, 32)  # the default: the old code path
        assert info["family"] == "classic" and info["kind"] in P.KINDS
        assert P.generate(seed, 32, "v1").numpy().tobytes() == old.numpy().tobytes()
        assert P.generate(seed, 32, {"classic": 3.0}).numpy().tobytes() == old.numpy().tobytes()
        new, new_info = P.generate_with_info(seed, 32, "v2")
        if new_info["family"] == "classic":
            classic_in_v2 += 1
            assert new.numpy().tobytes() == old.numpy().tobytes(), seed
            assert new_info == info
        else:
            assert not torch.equal(new, old)
    assert 10 <= classic_in_v2 <= 35


def test_classic_unaffected_by_generating_other_families_first():
    before = [P.generate(seed, 40).numpy().tobytes() for seed in range(8)]
    for seed in range(30):
        P.generate(seed, 40, "v2")
        P.generate(seed, 40, {"mix": 1.0})
    assert [P.generate(seed, 40).numpy().tobytes() for seed in range(8)] == before


# --- determinism and validity --------------------------------------------------------------------
@pytest.mark.parametrize("family", ["partial_metal", "coated", "smooth", "mix"])
def test_each_family_bitwise_deterministic(family):
    for seed in range(6):
        np.random.seed(seed)
        torch.manual_seed(seed)
        a = P.generate(seed, 37, {family: 1.0})
        np.random.seed(seed + 100)
        b = P.generate(seed, 37, {family: 1.0})
        assert a.numpy().tobytes() == b.numpy().tobytes(), (family, seed)
        assert P.generate_with_info(seed, 37, {family: 1.0})[1]["family"] == family
    maps = [P.generate(seed, 24, {family: 1.0}) for seed in range(6)]
    assert all(not torch.equal(maps[i], maps[j]) for i in range(6) for j in range(i + 1, 6))


def test_v2_recipe_does_not_depend_on_size():
    for seed in range(60):
        assert P.generate_with_info(seed, 32, "v2")[1] == P.generate_with_info(seed, 80, "v2")[1], seed


def test_all_outputs_valid_svbrdfs(widened):
    for out, info, _ in widened:
        m = out
        assert m.shape == (10, SIZE, SIZE) and m.dtype == torch.float32 and m.is_contiguous()
        assert torch.isfinite(m).all(), info
        n = m[NORMAL]
        assert torch.allclose(n.norm(dim=0), torch.ones(SIZE, SIZE), atol=1e-4), info
        assert (n[2] > 0).all(), info
        for sl in (DIFFUSE, SPECULAR):
            assert m[sl].min() >= 0.0 and m[sl].max() <= 1.0, info
        assert m[ROUGHNESS].min() >= P.ROUGHNESS_MIN - 1e-7 and m[ROUGHNESS].max() <= 1.0, info
    for size in (8, 13):  # the smallest maps too
        for family in ("partial_metal", "coated", "smooth", "mix"):
            m = P.generate(3, size, {family: 1.0})
            assert m.shape == (10, size, size) and torch.isfinite(m).all()


# --- what each family promises -----------------------------------------------------------------
def check_metalness(out, m, mask=None):
    """The maps are the metalness workflow of some base colour in [0, 1] under ``m``."""
    m = torch.from_numpy(m)
    where = torch.ones_like(m, dtype=torch.bool) if mask is None else mask
    assert (m[where] >= P.METALNESS_MIN - 1e-6).all() and (m[where] <= P.METALNESS_MAX + 1e-6).all()
    base = out[DIFFUSE] / (1.0 - m)
    assert (base[:, where] >= 0.0).all() and (base[:, where] <= 1.0 + 1e-5).all()
    expected = P.METALNESS_DIELECTRIC_F0 + (base - P.METALNESS_DIELECTRIC_F0) * m
    assert torch.allclose(out[SPECULAR][:, where], expected[:, where], atol=2e-5)


def test_metalness_albedos_formula():
    base = np.array([0.9, 0.5, 0.1], np.float32)[:, None, None] * np.ones((3, 2, 2), np.float32)
    diffuse, spec = P.metalness_albedos(base, 0.0)
    assert np.allclose(diffuse, base) and np.allclose(spec, 0.04)
    diffuse, spec = P.metalness_albedos(base, 1.0)
    assert np.allclose(diffuse, 0.0) and np.allclose(spec, base)
    diffuse, spec = P.metalness_albedos(base, np.full((2, 2), 0.25, np.float32))
    assert np.allclose(diffuse[:, 0, 0], [0.675, 0.375, 0.075])
    assert np.allclose(spec[:, 0, 0], [0.255, 0.155, 0.055])


def test_partial_metal_strictly_inside(widened):
    constant = varying = 0
    for out, info, fields in of_family(widened, "partial_metal"):
        m = fields["metalness"]
        lo, hi = fields["layer"]["metalness"]
        assert 0.0 < P.METALNESS_MIN <= lo <= hi <= P.METALNESS_MAX < 1.0
        assert m.min() >= lo - 1e-6 and m.max() <= hi + 1e-6, info
        check_metalness(out, m)
        if lo == hi:
            constant += 1
            assert 0.1 <= lo <= 0.9 and m.min() == m.max()
        else:
            varying += 1
            assert hi - lo >= P.METALNESS_SPAN_MIN - 1e-9 and m.max() - m.min() > 0.02, info
    assert constant >= 10 and varying >= 10
    # Partial metalness shows in the maps: specular between a dielectric's and the base colour,
    # with a diffuse term left (a classic metal has at most METAL_DIFFUSE_MAX).
    diffuse = [float(out[DIFFUSE].mean()) for out, _, _ in of_family(widened, "partial_metal")]
    assert np.median(diffuse) > 2 * P.METAL_DIFFUSE_MAX


def test_coated_grey_or_tinted_over_coloured(widened):
    grey = tinted = 0
    levels = []
    for out, info, fields in of_family(widened, "coated"):
        spec = out[SPECULAR]
        assert spec.min() >= P.COAT_F0_MIN - 1e-6 and spec.max() <= P.COAT_F0_MAX + 1e-6, info
        layer = fields["layer"]
        if layer["tinted"]:
            tinted += 1
            means = spec.mean((1, 2))
            assert float(means.max() - means.min()) > 0.05 * float(means.mean()), info
        else:
            grey += 1
            assert torch.equal(spec[0], spec[1]) and torch.equal(spec[1], spec[2]), info
        levels.append(float(spec.mean()))
        assert saturation(layer["c0"]) >= 0.15, info  # a coloured diffuse, not grey
    assert grey >= 10 and tinted >= 10
    levels = np.array(levels)
    assert (levels < 0.06).sum() >= 5 and (levels > 0.25).sum() >= 5  # from dielectric to glossy coat
    assert ((levels > P.DIELECTRIC_F0_MAX) & (levels < P.METAL_F0_MIN)).mean() > 0.4  # v1 had none there


def test_smooth_has_small_gradients(widened):
    smooth = of_family(widened, "smooth")
    finishes = set()
    for out, info, fields in smooth:
        for sl in (DIFFUSE, ROUGHNESS, SPECULAR):
            assert max_gradient(out[sl]) <= SMOOTH_ALBEDO_GRADIENT_MAX, info
        assert max_gradient(out[NORMAL]) <= SMOOTH_NORMAL_GRADIENT_MAX, info
        n = out[NORMAL]
        rms = float(((n[0] ** 2 + n[1] ** 2) / n[2] ** 2).mean().sqrt())
        assert rms <= P.SMOOTH_SLOPE_MAX * 1.001 and math.isclose(rms, info["slope"], rel_tol=1e-3, abs_tol=1e-6)
        assert not info["scratches"]
        if fields["metalness"] is not None:
            check_metalness(out, fields["metalness"])
        finishes.add(info["finish_a"])
    assert finishes == set(P.SMOOTH_FINISHES)
    # Slow but not constant: colour and roughness do vary over the map in most of them.
    varied = [float(out[DIFFUSE].std((1, 2)).max()) > 0.01 or float(out[ROUGHNESS].std()) > 0.01
              for out, _, _ in smooth]
    assert np.mean(varied) > 0.8
    # Classic materials are sharp: their gradients are many times the smooth family's.
    classic = [max_gradient(out[DIFFUSE]) for out, _, _ in of_family(widened, "classic")]
    slow = [max_gradient(out[DIFFUSE]) for out, _, _ in smooth]
    assert np.median(classic) > SMOOTH_ALBEDO_GRADIENT_MAX and np.median(classic) > 10 * np.median(slow)


def test_mix_has_two_distinct_regions(widened):
    mixes = of_family(widened, "mix")
    boundaries = {"sharp": [], "smooth": []}
    sources = set()
    for out, info, fields in mixes:
        mask = torch.from_numpy(fields["mask"])
        assert mask.min() >= 0.0 and mask.max() <= 1.0
        a, b = mask < 0.1, mask > 0.9
        assert a.float().mean() >= 0.1 and b.float().mean() >= 0.1, info
        reflectance = out[3:10]
        contrast = (reflectance[:, a].mean(1) - reflectance[:, b].mean(1)).abs().max()
        assert contrast > 0.05, info
        boundaries[info["mixture"]].append(float(((mask > 0.1) & (mask < 0.9)).float().mean()))
        sources.add(info["field"])
        for m, region in ((fields["metalness"], mask == 0.0), (fields["metalness_b"], mask == 1.0)):
            if m is not None:  # the pure regions of a partial-metal layer are that layer exactly
                check_metalness(out, m, region)
    assert sources == {"noise", "structure"}
    assert len(boundaries["sharp"]) >= 5 and len(boundaries["smooth"]) >= 5
    assert max(boundaries["sharp"]) < 0.05  # a sharp boundary is a line of pixels
    assert np.median(boundaries["smooth"]) > 4 * np.median(boundaries["sharp"])
    finishes = {info["finish_a"] for _, info, _ in mixes} | {info["finish_b"] for _, info, _ in mixes}
    assert finishes == set(P.MIX_FINISHES)


# --- the mix of families ---------------------------------------------------------------------------
@pytest.mark.parametrize("families", ["v2", {"coated": 0.7, "smooth": 0.2, "classic": 0.1}])
def test_family_proportions(families):
    n = 800
    expected = P.family_mix(families)
    drawn = [P.draw_family(seed, families) for seed in range(n)]
    for family, p in expected.items():
        share = drawn.count(family) / n
        assert abs(share - p) <= 4 * math.sqrt(p * (1 - p) / n) + 1e-9, (family, share, p)


def test_draw_family_is_the_generated_family(widened):
    for seed, (_, info, _) in zip(SEEDS, widened, strict=True):
        assert info["family"] == P.draw_family(seed, "v2")


def test_family_mix_validation_and_order():
    assert P.family_mix("v1") == {"classic": 1.0, "partial_metal": 0.0, "coated": 0.0, "smooth": 0.0, "mix": 0.0}
    assert math.isclose(sum(P.family_mix("v2").values()), 1.0)
    for bad in ("v3", {"shiny": 1.0}, {"classic": -1.0}, {"mix": 0.0}, {"mix": float("nan")}):
        with pytest.raises(ValueError):
            P.generate(0, 16, bad)
    # The mix, not the order its keys are written in, picks the materials.
    a = P.generate_batch(range(5), 16, {"mix": 1.0, "smooth": 1.0})
    b = P.generate_batch(range(5), 16, {"smooth": 2.0, "mix": 2.0})
    assert torch.equal(a, b)


def test_dataset_families():
    ds = P.ProceduralDataset(16, length=4, seed_offset=10, families="v2")
    for i in range(4):
        assert torch.equal(ds[i], P.generate(10 + i, 16, "v2"))
    with pytest.raises(ValueError):
        P.ProceduralDataset(16, families="nope")
