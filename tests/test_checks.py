"""One SVBRDF validator and one pattern validator for every renderer (ltcrender.checks)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import ltcrender
from ltcrender.checks import NORMAL_TOLERANCE, _surely_valid, check_pattern, check_svbrdf


def _valid(b: int = 1, size: int = 3) -> torch.Tensor:
    maps = torch.rand(b, 10, size, size, generator=torch.Generator().manual_seed(0))
    maps[:, 0:3] = torch.nn.functional.normalize(maps[:, 0:3] + torch.tensor([0, 0, 1.0])[None, :, None, None], dim=1)
    return maps


BAD = [
    (lambda m: m.__setitem__((0, 4, 1, 2), float("nan")), "NaN or infinite"),
    (lambda m: m.__setitem__((0, 8, 0, 0), float("inf")), "NaN or infinite"),
    (lambda m: m[0, 0:3, 2, 1].zero_(), r"zero length at batch 0, pixel \(2, 1\)"),
    (lambda m: m[0, 0:3, 1, 0].mul_(1 + 3 * NORMAL_TOLERANCE), r"unit length .* pixel \(1, 0\)"),
    (lambda m: m.__setitem__((0, 3, 0, 0), -0.01), "diffuse albedo must lie in"),
    (lambda m: m.__setitem__((0, 6, 0, 0), 1.01), "roughness must lie in"),
    (lambda m: m.__setitem__((0, 9, 0, 0), 1.5), "specular albedo must lie in"),
]


@pytest.mark.parametrize("spoil,message", BAD)
def test_every_renderer_refuses_bad_maps_with_the_same_message(spoil, message):
    maps = _valid()
    spoil(maps)
    pattern = torch.full((3, 2, 2), 0.5)
    calls = [lambda: check_svbrdf(maps), lambda: check_svbrdf(maps.numpy()),
             lambda: ltcrender.render(maps, pattern),
             lambda: ltcrender.render(maps, pattern, method="exact", supersample=1),
             lambda: ltcrender.render_exact(maps, pattern, supersample=1),
             lambda: ltcrender.render_point_light(maps, (0.0, 0.0, 1.0))]
    messages = set()
    for call in calls:
        with pytest.raises(ValueError, match=rf"^svbrdf: .*{message}") as info:
            call()
        messages.add(str(info.value))
    assert len(messages) == 1


def test_within_the_tolerance_is_accepted_and_the_fast_path_agrees_with_the_full_checks():
    rng = np.random.default_rng(1)
    for trial in range(200):
        maps = _valid(2, 4).numpy().astype(np.float64 if trial % 2 else np.float32)
        scale = 1 + rng.uniform(-2, 2) * NORMAL_TOLERANCE  # half the trials outside the tolerance
        maps[1, 0:3, 2, 3] *= scale
        maps[0, 3 + trial % 7, 1, 1] = rng.uniform(-0.05, 1.05)
        try:
            check_svbrdf(maps)
            accepted = True
        except ValueError:
            accepted = False
        if _surely_valid(maps):
            assert accepted  # the fast path never lets a map through that the full checks refuse
        inside = abs(scale - 1) < NORMAL_TOLERANCE * 0.999 and 0 <= maps[0, 3 + trial % 7, 1, 1] <= 1
        assert accepted == inside or abs(abs(scale - 1) - NORMAL_TOLERANCE) < 1e-6


@pytest.mark.parametrize("pattern,message", [
    (torch.rand(2, 4, 4), r"shape \[3, Hp, Wp\]"), (torch.rand(3, 4), "3 dimensions"),
    (torch.full((3, 2, 2), 1.5), r"in \[0, 1\]"), (torch.full((3, 2, 2), float("nan")), "NaN"),
    (torch.zeros(3, 2, 2, dtype=torch.int32), "floating-point"),
])
def test_bad_patterns_are_refused_by_every_renderer(pattern, message):
    maps = _valid()
    for call in (lambda: check_pattern(pattern), lambda: ltcrender.render(maps, pattern),
                 lambda: ltcrender.render_exact(maps, pattern, supersample=1)):
        with pytest.raises(ValueError, match=rf"^pattern: .*{message}"):
            call()


def test_the_package_exports_what_users_need():
    for name in ("render", "CaptureSetup", "LTCOptions", "LTCTable", "render_exact", "render_point_light",
                 "check_svbrdf"):
        assert hasattr(ltcrender, name) and name in ltcrender.__all__
    table = ltcrender.LTCTable.load()
    assert table.size > 1 and ltcrender.LTCOptions().fetch == "peak"


def test_exact_render_refuses_a_table_instead_of_ignoring_it():
    maps, pattern = _valid(), torch.full((3, 2, 2), 0.5)
    with pytest.raises(ValueError, match="^table: used by method='ltc' only"):
        ltcrender.render(maps, pattern, method="exact", table=ltcrender.LTCTable.load(), supersample=1)
