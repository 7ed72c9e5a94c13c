"""The second frozen outside set (reconstruct.outside_set_b): pinned bytes, valid maps, the promises
of its tags, and its independence from the generator and from the first set."""

import hashlib
import inspect

import torch

from ltcrender.render import check_svbrdf
from reconstruct import outside_set, outside_set_b
from reconstruct.encoding import encode_svbrdf

# The set is data: change this only together with a deliberate change of the set (and say so
# beside every figure measured on it).
FROZEN_SHA256_64 = "535f7e369f77581efc6d8eef89f6a077fb9d5931b55565514fcf58d7dae381db"
FROZEN_NAMES = ['raw_concrete', 'terracotta', 'felt_fabric', 'slate', 'leather', 'oiled_wood', 'polished_marble',
                'sandblasted_aluminium', 'cast_iron', 'polished_brass', 'brushed_nickel', 'rusted_steel',
                'copper_patina']


def tagged(tag):
    names, maps = outside_set_b.outside_materials_b(64)
    return [(m.name, maps[names.index(m.name)]) for m in outside_set_b.OUTSIDE_MATERIALS_B if tag in m.tags]


def test_the_set_is_frozen_and_a_pure_function_of_size():
    names, maps = outside_set_b.outside_materials_b(64)
    assert names == FROZEN_NAMES
    assert maps.dtype == torch.float32 and maps.shape == (len(FROZEN_NAMES), 10, 64, 64)
    assert hashlib.sha256(maps.numpy().tobytes()).hexdigest() == FROZEN_SHA256_64
    assert torch.equal(outside_set_b.outside_materials_b(64)[1], maps)
    assert outside_set_b.outside_materials_b(9)[1].shape == (len(FROZEN_NAMES), 10, 9, 9)


def test_it_is_written_apart_from_the_generator_and_shares_no_material_with_the_first_set():
    source = inspect.getsource(outside_set_b)
    assert "procedural" not in source.replace("``reconstruct.procedural``", "")
    assert not set(FROZEN_NAMES) & {m.name for m in outside_set.OUTSIDE_MATERIALS}


def test_every_material_is_a_valid_svbrdf_with_gentle_bumps():
    _, maps = outside_set_b.outside_materials_b(64)
    check_svbrdf(maps)
    assert float(maps[:, 2].min()) > 0.9  # no normal tilted past 25 degrees
    assert float(maps[:, 6].min()) >= outside_set.ROUGHNESS_FLOOR - 1e-6
    assert float(maps[:, 7:10].min()) >= 0.02  # no specular below water's


def test_tags_keep_their_promises():
    for name, m in tagged(outside_set_b.ROUGH_DIELECTRIC):
        assert float((m[6] >= 0.7).float().mean()) > 0.9, name
        assert torch.allclose(m[7:10], torch.full_like(m[7:10], 0.04)), name
    for name, m in tagged(outside_set_b.ROUGH_METAL):
        assert float(m[6].min()) >= 0.65 - 1e-6 and float(m[3:6].max()) == 0.0, name
    for name, m in tagged(outside_set_b.GLOSSY):
        assert float(m[6].max()) <= 0.25, name
    for name, m in tagged(outside_set_b.METAL):
        bare = m[3:6].amax(0) < 1e-6  # metalness 1 there: no diffuse left
        assert float(bare.float().mean()) > 0.05 and float(m[7:10].amax(0)[bare].min()) > 0.2, name
    enc = encode_svbrdf(torch.stack([m for _, m in tagged(outside_set.MIX_SMOOTH)]))
    for e in enc:  # two materials (a large spread) across a boundary several pixels wide
        spread = float((e[3:10].amax(dim=(1, 2)) - e[3:10].amin(dim=(1, 2))).max())
        jump = max(float((e[3:10, 1:] - e[3:10, :-1]).abs().max()),
                   float((e[3:10, :, 1:] - e[3:10, :, :-1]).abs().max()))
        assert spread > 0.3 and jump < 0.15


def test_rough_and_glossy_metals_and_dielectrics_are_all_there():
    # the balance the set was written for: rough metals beside rough dielectrics, glossy of both kinds
    tags = [m.tags for m in outside_set_b.OUTSIDE_MATERIALS_B]
    assert sum(outside_set_b.ROUGH_METAL in t for t in tags) >= 2
    assert sum(outside_set_b.ROUGH_DIELECTRIC in t for t in tags) >= 3
    assert any({outside_set_b.GLOSSY, outside_set_b.METAL} <= t for t in tags)
    assert any(outside_set_b.GLOSSY in t and outside_set_b.METAL not in t for t in tags)
