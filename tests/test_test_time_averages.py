"""benchmarks/test_time_averages.py: the mirrored pass, the pattern's y-asymmetry and the maps' mean."""

from __future__ import annotations

import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

from test_time_averages import mean_maps, mirrored_prediction, pattern_y_asymmetry  # noqa: E402

SIZE = 8


class _FakeModel:
    """Maps from an image: diffuse the image, and a normal tilted along y by ``tilt(rows)``."""

    def __init__(self, tilt):
        self.tilt = tilt

    def predict(self, image: torch.Tensor) -> torch.Tensor:
        b, _, h, w = image.shape
        maps = torch.zeros(b, 10, h, w)
        maps[:, 1] = self.tilt(h)[:, None].expand(h, w)
        maps[:, 2] = 1.0
        maps[:, :3] /= maps[:, :3].norm(dim=1, keepdim=True)
        maps[:, 3:6] = image
        maps[:, 6] = image.mean(dim=1)
        maps[:, 7:10] = 0.04
        return maps


def _images() -> torch.Tensor:
    return torch.rand(2, 3, SIZE, SIZE, generator=torch.Generator().manual_seed(1))


def test_a_mirror_equivariant_model_gives_its_own_maps_back():
    # normal y = the row's y (row 0 the +y edge): the mirrored photo's maps, mirrored back with y negated,
    # are the photo's own
    model = _FakeModel(lambda h: torch.linspace(1.0, -1.0, h))
    images = _images()
    assert torch.allclose(mirrored_prediction(model, images), model.predict(images), atol=1e-6)


def test_the_mirrored_pass_negates_a_tilt_the_photo_does_not_carry():
    model = _FakeModel(lambda h: torch.full((h,), 0.5))  # the same +y tilt whatever the image
    images = _images()
    mirrored, direct = mirrored_prediction(model, images), model.predict(images)
    assert torch.allclose(mirrored[:, 1], -direct[:, 1])
    assert torch.allclose(mirrored[:, 3:6], direct[:, 3:6])  # per-pixel maps: mirrored there and back
    assert torch.allclose(mean_maps([direct, mirrored])[:, :3], torch.tensor([0.0, 0.0, 1.0])[None, :, None, None]
                          .expand(2, 3, SIZE, SIZE))


def test_pattern_y_asymmetry_is_zero_only_for_a_y_symmetric_pattern():
    x_ramp = torch.linspace(0, 1, 16)[None, None, :].expand(3, 16, 16)
    assert pattern_y_asymmetry(x_ramp) == 0.0
    y_ramp = torch.linspace(0, 1, 16)[None, :, None].expand(3, 16, 16)
    assert pattern_y_asymmetry(y_ramp) > 0.5


def test_mean_maps_renormalises_the_normal_and_averages_the_rest():
    a, b = torch.zeros(1, 10, 2, 2), torch.zeros(1, 10, 2, 2)
    a[:, 0], b[:, 2] = 1.0, 1.0
    a[:, 3:], b[:, 3:] = 0.2, 0.6
    out = mean_maps([a, b])
    assert torch.allclose(out[:, :3].norm(dim=1), torch.ones(1, 2, 2))
    assert torch.allclose(out[:, 0], out[:, 2])
    assert torch.allclose(out[:, 3:], torch.full((1, 7, 2, 2), 0.4))
