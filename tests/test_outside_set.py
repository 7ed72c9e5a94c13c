"""The frozen outside set (reconstruct.outside_set): pinned bytes, valid maps, each material's promise,
and the best constant material of reconstruct.baselines."""

import hashlib
import math

import pytest
import torch

from ltcrender.render import check_svbrdf
from reconstruct import baselines, outside_set
from reconstruct.encoding import MAP_SLICES, NORMAL, decode_svbrdf, encode_svbrdf
from reconstruct.metrics import map_rmse

# The set is data: change this only together with a deliberate change of the set (and say so
# beside every figure measured on it).
FROZEN_SHA256_64 = "9f35fd909812ab4167d71dfb7235accbf8e9c43fa559975918138fee7bf4e55f"
FROZEN_NAMES = ['painted_plaster', 'glazed_ceramic', 'lacquered_wood', 'satin_plastic', 'partial_metal_gold',
                'partial_metal_copper', 'tinted_coating', 'coating_ramp', 'roughness_ramp', 'sand_dunes',
                'hammered_coating', 'matte_rubber', 'anodised_gradient', 'mix_paint_steel', 'mix_tile_grout',
                'mix_gold_inlay', 'mix_two_paints']


@pytest.fixture(scope="module")
def set64():
    return outside_set.outside_materials(64)


def by_name(set64, name):
    names, maps = set64
    return maps[names.index(name)]


def neighbour_jump(encoded: torch.Tensor) -> float:
    """Largest difference between horizontally or vertically adjacent pixels, any channel."""
    return max(float((encoded[:, 1:] - encoded[:, :-1]).abs().max()),
               float((encoded[:, :, 1:] - encoded[:, :, :-1]).abs().max()))


def test_the_set_is_frozen(set64):
    names, maps = set64
    assert names == FROZEN_NAMES
    assert maps.dtype == torch.float32 and maps.shape == (len(FROZEN_NAMES), 10, 64, 64)
    assert hashlib.sha256(maps.numpy().tobytes()).hexdigest() == FROZEN_SHA256_64


def test_materials_are_pure_functions_of_size(set64):
    again = outside_set.outside_materials(64)[1]
    assert torch.equal(again, set64[1])
    small = outside_set.outside_materials(17)[1]
    assert small.shape == (len(FROZEN_NAMES), 10, 17, 17)
    # fields are functions of the world position: a smooth material at 32 matches 64 pooled 2 x 2
    k = FROZEN_NAMES.index("painted_plaster")
    m32 = outside_set.outside_materials(32)[1][k]
    pooled = torch.nn.functional.avg_pool2d(set64[1][k][None], 2)[0]
    assert float((m32[3:] - pooled[3:]).abs().max()) < 1e-3


def test_every_material_is_a_valid_svbrdf(set64):
    names, maps = set64
    check_svbrdf(maps)  # unit normals, channels 3:10 in [0, 1], finite
    assert float((maps[:, NORMAL].norm(dim=1) - 1).abs().max()) < 1e-6
    assert float(maps[:, 2].min()) > 0.5  # gentle bumps: no normal tilted past 60 degrees
    assert float(maps[:, 6].min()) >= outside_set.ROUGHNESS_FLOOR - 1e-6
    for name, m in zip(names, maps, strict=True):
        # every specular between a dielectric's and a metal's, never below water's 0.02
        assert float(m[7:10].min()) >= 0.02, name


def test_partial_metals_blend_with_m_strictly_inside(set64):
    for name, fields in outside_set.PARTIAL_METAL_FIELDS.items():
        base, m = fields(64)
        assert 0.1 < m.min() and m.max() < 0.9, name
        assert m.max() - m.min() > 0.3, name  # metalness really varies, not a constant
        maps = by_name(set64, name)
        base, m = torch.from_numpy(base), torch.from_numpy(m)
        assert torch.allclose(maps[3:6].double(), base * (1 - m), atol=1e-6), name
        assert torch.allclose(maps[7:10].double(), 0.04 + (base - 0.04) * m, atol=1e-6), name
        # in between a dielectric and a metal: spec above 0.04, diffuse below the base, both not at an end
        assert float(maps[7:10].min()) > 0.05 and float((maps[3:6] / base).max()) < 0.9, name


def test_smooth_materials_vary_slowly_and_bumps_are_gentle(set64):
    names, maps = set64
    enc = encode_svbrdf(maps)
    for material in outside_set.OUTSIDE_MATERIALS:
        k = names.index(material.name)
        slopes = -maps[k, 0:2] / maps[k, 2:3]
        rms_slope = float(slopes.pow(2).sum(0).mean().sqrt())
        assert rms_slope < 0.2, material.name
        if outside_set.SMOOTH in material.tags:
            # at 64 x 64 no encoded value changes by more than 0.03 between neighbours
            assert neighbour_jump(enc[k]) < 0.03, material.name


def test_mixes_have_the_boundaries_they_promise(set64):
    names, maps = set64
    enc = encode_svbrdf(maps)
    sharp = [m.name for m in outside_set.OUTSIDE_MATERIALS if outside_set.MIX_SHARP in m.tags]
    smooth = [m.name for m in outside_set.OUTSIDE_MATERIALS if outside_set.MIX_SMOOTH in m.tags]
    assert len(sharp) >= 2 and len(smooth) >= 2
    for name in sharp + smooth:
        e = enc[names.index(name)]
        spread = float((e[3:10].amax(dim=(1, 2)) - e[3:10].amin(dim=(1, 2))).max())
        assert spread > 0.3, name  # two different materials, not a tint
        jump = neighbour_jump(e[3:10])
        assert (jump > 0.3) if name in sharp else (jump < 0.1), name


def test_speculars_cover_dielectric_to_glossy_coating(set64):
    names, maps = set64
    spec = maps[:, 7:10].mean(dim=(1, 2, 3))
    grey_coats = [float(s) for s, m in zip(spec, maps, strict=True)
                  if float((m[7:10].amax(0) - m[7:10].amin(0)).max()) < 1e-6]
    assert min(grey_coats) == pytest.approx(0.04, abs=1e-6)
    assert any(0.15 < s < 0.5 for s in grey_coats)
    assert float(by_name(set64, "coating_ramp")[7].min()) < 0.05 < 0.45 < float(by_name(set64, "coating_ramp")[7].max())


def test_best_constant_material_beats_nearby_constants(set64):
    maps = set64[1]
    best = baselines.best_constant_material(maps)
    assert best.shape == (10,)
    assert float(best[0:3].norm()) == pytest.approx(1.0, abs=1e-6)
    score = map_rmse(baselines.predict_mean_maps(best, maps), maps)
    encoded = encode_svbrdf(best[:, None, None])[:, 0, 0]
    for name, sl in MAP_SLICES.items():
        if name == "normal":
            continue
        for c in range(sl.start, sl.stop):
            for shift in (-0.01, 0.01):
                moved = encoded.clone()
                moved[c] += shift
                other = decode_svbrdf(moved[:, None, None])[:, 0, 0]
                assert map_rmse(baselines.predict_mean_maps(other, maps), maps)["average"] > score["average"]
    # the normal: every tilt of the best one by 1 degree is worse
    n = best[0:3].double()
    a = torch.nn.functional.normalize(torch.linalg.cross(n, torch.tensor([1.0, 0, 0], dtype=n.dtype)), dim=0)
    b = torch.linalg.cross(n, a)
    for k in range(8):
        phi = 2 * math.pi * k / 8
        axis = math.cos(phi) * a + math.sin(phi) * b
        tilted = math.cos(math.radians(1)) * n + math.sin(math.radians(1)) * axis
        other = best.clone()
        other[0:3] = tilted.float()
        assert map_rmse(baselines.predict_mean_maps(other, maps), maps)["normal"] > score["normal"]
