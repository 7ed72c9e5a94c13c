"""The reference predictors of reconstruct.baselines: optimality of the mean maps, exactness of the probe."""

import pytest
import torch

from reconstruct import baselines, procedural
from reconstruct.encoding import DIFFUSE, ROUGHNESS, decode_svbrdf, encode_svbrdf
from reconstruct.metrics import map_rmse
from reconstruct.network import position_grid, transform_input


def test_mean_maps_is_the_encoded_rmse_minimising_constant():
    maps = procedural.generate_batch([procedural.train_seed(i) for i in range(6)], 16)
    mean = baselines.mean_maps(maps)
    best = map_rmse(baselines.predict_mean_maps(mean, maps), maps)
    encoded = encode_svbrdf(mean[:, None, None])
    for sl, name in ((DIFFUSE, "diffuse"), (ROUGHNESS, "roughness")):
        for shift in (-0.02, 0.02):
            moved = encoded.clone()
            moved[sl] += shift
            other = map_rmse(baselines.predict_mean_maps(decode_svbrdf(moved)[:, 0, 0], maps), maps)
            assert other[name] > best[name]
    # the mean of linear albedos is a different constant, and worse in the encoded metric
    linear_mean = mean.clone()
    linear_mean[DIFFUSE] = maps[:, DIFFUSE].mean(dim=(0, 2, 3))
    worse = map_rmse(baselines.predict_mean_maps(linear_mean, maps), maps)
    assert worse["diffuse"] > best["diffuse"] + 1e-3


def test_probe_recovers_maps_that_are_linear_in_its_features():
    g = torch.Generator().manual_seed(0)
    images = torch.rand(5, 3, 12, 10, generator=g) * 0.5
    log_image = transform_input(images)
    x = position_grid(12, 10)[0]
    # every value inside (0, 1), and normals tilted little, so that decoding (which renormalises
    # them) and encoding again gives back these maps to first order
    encoded = torch.ones(5, 10, 12, 10)
    encoded[:, 0:2] = 0.5 + 0.02 * log_image[:, 0:2] * x
    encoded[:, 3:6] = 0.2 + 0.1 * log_image ** 2
    encoded[:, 6] = 0.4 + 0.2 * log_image.mean(dim=(2, 3))[:, 1, None, None] - 0.1 * x
    encoded[:, 7:10] = 0.1 + 0.2 * log_image.flip(1)
    maps = decode_svbrdf(encoded)
    weights = baselines.fit_probe(images, maps)
    pred = baselines.predict_probe(weights, images)
    rmse = map_rmse(pred, maps)
    assert rmse["diffuse"] < 1e-3 and rmse["roughness"] < 1e-3 and rmse["specular"] < 1e-3
    assert rmse["normal"] < 1e-3
    # a probe fitted on unrelated maps does not
    other = baselines.predict_probe(baselines.fit_probe(images, maps.flip(0)), images)
    assert map_rmse(other, maps)["diffuse"] > 0.02


def test_baselines_check_shapes():
    with pytest.raises(ValueError):
        baselines.mean_maps(torch.zeros(2, 9, 4, 4))
    with pytest.raises(ValueError):
        baselines.probe_features(torch.zeros(2, 4, 4, 4))
    with pytest.raises(ValueError):
        baselines.fit_probe(torch.zeros(2, 3, 4, 4), torch.zeros(3, 10, 4, 4))
