"""Training losses of the paper's Eq. 7: ``L = lambda_pix L_pix + lambda_cadv L_cadv``.

All functions take SVBRDFs as the network returns them and the datasets hold them
(linear, ``[B, 10, H, W]``, CONVENTIONS s.2) and encode them with
:func:`reconstruct.encoding.encode_svbrdf` themselves.

Pixel loss on encoded maps
    ``L_pix`` is the L1 distance of the *encoded* maps (normal ``n*0.5+0.5``, albedos
    sRGB, roughness linear), averaged per map and then over the four maps. Encoded,
    because that is the space in which the paper reports its per-map RMSE (and in which
    maps are stored), every channel then lies in [0, 1] on a common scale, and sRGB puts
    perceptual weight on dark albedos. Per map, so roughness (one channel) counts as much
    as the three-channel maps, as it does in the paper's tables.

Conditional Wasserstein loss (Arjovsky et al. 2017) with gradient penalty
    The critic's value for a sample is the mean of its patch score map. The critic
    minimises ``E[D(fake)] - E[D(real)] + GP_WEIGHT * E[(|grad D(x_hat)| - 1)^2]``
    (WGAN-GP, Gulrajani et al. 2017), ``x_hat`` a random per-sample interpolation of the
    real and fake encoded maps, the gradient taken with respect to the maps only (the
    conditioning image is the same for both). The generator minimises ``-E[D(fake)]``.

Balancing the maps' terms (``loss_balance``, off by default)
    ``"log"`` minimises the mean of ``log(term + LOG_BALANCE_FLOOR)`` instead of the mean of the
    terms: each map's gradient is divided by its current error, so a map whose error is already
    small (the normals under the flat hedge) counts as much as one whose error is large. It is
    the homoscedastic-uncertainty weighting of Kendall et al. 2018 (``term / b + log b`` per map)
    at its optimum ``b = term``, with no weights to learn or to checkpoint.

Rendering loss (``render_loss_weight`` in the trainer, 0 by default)
    The predicted and the true maps rendered under the capture pattern by one differentiable
    renderer (:func:`render_for_loss`), compared as the network sees images: the mean absolute
    difference of ``transform_input`` (the log transform of :mod:`reconstruct.network`), so the
    screen's mirror highlight does not outweigh the diffuse level. It asks the prediction to
    explain the input, where the map terms ask it to match the maps.

Relighting loss (``relight_loss_weight`` in the trainer, 0 by default)
    The predicted and the true maps under a few random point lights (:func:`random_point_lights`,
    rendered by ``ltcrender.torch_point``, seen from the capture camera), compared as the
    rendering loss compares them. The capture pattern lights the sample from one fixed screen; a
    map error that this light hides (a tilt along the screen's edge, a roughness traded against a
    specular level) shows under a light from elsewhere, which is what a renderer using the maps
    will do. It is the rendering loss of Deschaintre et al. 2018 (random lights; the view stays
    the capture's).
"""

from __future__ import annotations

import numpy as np
import torch

from ltcrender.geometry import CaptureSetup
from reconstruct.encoding import MAP_SLICES, encode_svbrdf
from reconstruct.network import DEFAULT_INPUT_SCALE, transform_input

GP_WEIGHT = 10.0
# The paper's section 4.1 weights of Eq. 7.
PIXEL_WEIGHT = 1.0
ADVERSARIAL_WEIGHT = 1e-3
# normal_loss="l2": the normal term becomes NORMAL_L2_WEIGHT * mean(encoded error^2). With the L1
# term the joint fit of 8 materials kept predicting flat normals for 400 steps while the other maps
# fell; with this term it left that plateau within 300 steps (README, the pattern ablation).
NORMAL_LOSSES = ("l1", "l2")
NORMAL_L2_WEIGHT = 10.0
# map_loss="l2": the diffuse, roughness and specular terms become MAP_L2_WEIGHT * mean(encoded
# error^2). L1's optimum is the median of what the image leaves open, so where one image cannot
# tell a metal from a dielectric the network picks one side and pays double when it is wrong; the
# squared error's optimum is the mean, the hedge that the RMSE figures reward. The weight gives the
# squared term L1's slope at the error these maps have after a few thousand steps (about 0.15:
# 2 * 3.0 * 0.15 ~ 1), as NORMAL_L2_WEIGHT does for the normals' 0.05.
MAP_LOSSES = ("l1", "l2")
MAP_L2_WEIGHT = 3.0
LOSS_BALANCES = ("none", "log")
# Below an error of this size a map's weight under "log" stops growing (1/floor at most).
LOG_BALANCE_FLOOR = 1e-3
# The relighting loss's lights: elevation above the sample's plane (uniform in degrees), distance
# from its centre in units of the screen's height h, and the irradiance they give at that centre
# (a white Lambertian surface there then shows 1 / pi). From grazing enough to show the normals'
# relief to overhead; bench_model's novel lights (40 to 90 degrees) and svbrdf-run's relit views
# (20 to 90) lie inside.
RELIGHT_ELEVATION_DEG = (15.0, 90.0)
RELIGHT_DISTANCE = (0.7, 1.4)
RELIGHT_IRRADIANCE = 1.0


def map_terms(pred: torch.Tensor, target: torch.Tensor, normal_loss: str = "l1",
              map_loss: str = "l1") -> dict[str, torch.Tensor]:
    """Per-map error of the encoded maps, ``{"normal", "diffuse", "roughness", "specular"}``: the mean
    absolute error, except the normal map's ``NORMAL_L2_WEIGHT * mean squared error`` with
    ``normal_loss="l2"`` and the other three maps' ``MAP_L2_WEIGHT * mean squared error`` with
    ``map_loss="l2"``. The maps are encoded once for all four."""
    if pred.shape != target.shape:
        raise ValueError(f"pred {tuple(pred.shape)} and target {tuple(target.shape)} differ in shape")
    if normal_loss not in NORMAL_LOSSES:
        raise ValueError(f"normal_loss: expected one of {', '.join(NORMAL_LOSSES)}, got {normal_loss!r}")
    if map_loss not in MAP_LOSSES:
        raise ValueError(f"map_loss: expected one of {', '.join(MAP_LOSSES)}, got {map_loss!r}")
    diff = encode_svbrdf(pred) - encode_svbrdf(target)
    terms = {name: diff[..., sl, :, :].abs().mean() for name, sl in MAP_SLICES.items()}
    if normal_loss == "l2":
        terms["normal"] = NORMAL_L2_WEIGHT * (diff[..., MAP_SLICES["normal"], :, :] ** 2).mean()
    if map_loss == "l2":
        for name in ("diffuse", "roughness", "specular"):
            terms[name] = MAP_L2_WEIGHT * (diff[..., MAP_SLICES[name], :, :] ** 2).mean()
    return terms


def combine_terms(terms: dict[str, torch.Tensor], loss_balance: str = "none") -> torch.Tensor:
    """The pixel loss from :func:`map_terms`: their mean, or with ``loss_balance="log"`` the mean of
    ``log(term + LOG_BALANCE_FLOOR)`` (module docstring)."""
    if loss_balance == "none":
        return sum(terms.values()) / len(terms)
    if loss_balance == "log":
        return sum(torch.log(t + LOG_BALANCE_FLOOR) for t in terms.values()) / len(terms)
    raise ValueError(f"loss_balance: expected one of {', '.join(LOSS_BALANCES)}, got {loss_balance!r}")


def render_for_loss(maps: torch.Tensor, pattern: torch.Tensor, setup: CaptureSetup) -> torch.Tensor:
    """The rendering loss's renderer: ``[B, 10, H, W]`` maps under ``pattern [3, Hp, Wp]`` ->
    ``[B, 3, H, W]``, differentiable in the maps: the online renderer's OpenCL op
    (``ltcrender.render``, whose backward to the maps keeps ``sqrt(1 - cos theta_v)``'s derivative
    finite at normal incidence, where the torch oracle's is infinite).

    It stays this op whatever the trainer's ``renderer``: with ``renderer = "oracle"`` the training
    images come from the oracle on the device, but this loss differentiates in the *predicted*
    maps, whose normals can face the camera exactly, and one infinite gradient there would end the
    run (tests/test_losses.py shows the oracle's blowing up where this one stays finite). On a CUDA
    device it is staged (``rendering_loss``'s ``staging``) and its time counted as ``"staging"``
    and ``"network"``."""
    from ltcrender import render

    return render(maps, pattern, setup)


def rendering_loss(pred: torch.Tensor, target: torch.Tensor, pattern: torch.Tensor, setup: CaptureSetup,
                   input_scale: float = DEFAULT_INPUT_SCALE, staging=None) -> torch.Tensor:
    """Mean absolute difference of ``transform_input`` of the predicted and the true maps rendered
    under ``pattern`` (module docstring). The pattern is held fixed (detached): this term trains the
    network to explain its input, not the pattern to make that easy. ``staging`` (a
    ``reconstruct.staging.Staging``) moves device tensors to the renderer's host and the loss back."""
    if pred.shape != target.shape:
        raise ValueError(f"pred {tuple(pred.shape)} and target {tuple(target.shape)} differ in shape")
    pattern = pattern.detach()
    if staging is not None:
        pred, target, pattern = staging.to_host(pred), staging.to_host(target), staging.to_host(pattern)
    with torch.no_grad():
        reference = transform_input(render_for_loss(target, pattern, setup), input_scale)
    image = transform_input(render_for_loss(pred, pattern, setup), input_scale)
    loss = (image - reference).abs().mean()
    return loss if staging is None else staging.to_device(loss)


def random_point_lights(rng: np.random.Generator, batch: int, count: int,
                        setup: CaptureSetup) -> tuple[torch.Tensor, torch.Tensor]:
    """``count`` random point lights for each of ``batch`` materials, drawn from ``rng``:
    ``(positions [batch, count, 3], intensities [batch, count])``, float64. Azimuth uniform,
    elevation uniform in :data:`RELIGHT_ELEVATION_DEG`, distance from the sample's centre
    uniform in :data:`RELIGHT_DISTANCE` times ``setup.h``; each intensity gives the irradiance
    :data:`RELIGHT_IRRADIANCE` at the centre (``E = I sin(elevation) / d^2``)."""
    azimuth = rng.uniform(0.0, 2.0 * np.pi, (batch, count))
    elevation = np.radians(rng.uniform(*RELIGHT_ELEVATION_DEG, (batch, count)))
    distance = rng.uniform(*RELIGHT_DISTANCE, (batch, count)) * float(setup.h)
    direction = np.stack([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth),
                          np.sin(elevation)], axis=-1)
    intensity = RELIGHT_IRRADIANCE * distance ** 2 / direction[..., 2]
    return torch.from_numpy(distance[..., None] * direction), torch.from_numpy(intensity)


def relight_loss(pred: torch.Tensor, target: torch.Tensor, positions: torch.Tensor, intensities: torch.Tensor,
                 setup: CaptureSetup, input_scale: float = DEFAULT_INPUT_SCALE) -> torch.Tensor:
    """Mean absolute difference of ``transform_input`` of ``pred`` and ``target`` (``[B, 10, H,
    W]``) rendered under point lights (``positions [B, K, 3]``, ``intensities [B, K]``, as
    :func:`random_point_lights` draws them) by ``ltcrender.torch_point`` on their device
    (module docstring); differentiable in ``pred``."""
    from ltcrender.torch_point import render_point_lights_torch

    if pred.shape != target.shape:
        raise ValueError(f"pred {tuple(pred.shape)} and target {tuple(target.shape)} differ in shape")
    with torch.no_grad():
        reference = transform_input(render_point_lights_torch(target, positions, intensities, setup), input_scale)
    image = transform_input(render_point_lights_torch(pred, positions, intensities, setup), input_scale)
    return (image - reference).abs().mean()


def map_l1(pred: torch.Tensor, target: torch.Tensor) -> dict[str, torch.Tensor]:
    """Mean absolute error of each encoded map: ``{"normal", "diffuse", "roughness", "specular"}``."""
    return map_terms(pred, target)


def pixel_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """``L_pix``: the L1 distance of the encoded maps, the mean of the four per-map means."""
    terms = map_l1(pred, target)
    return sum(terms.values()) / len(terms)


def _critic_value(critic, image: torch.Tensor, encoded: torch.Tensor) -> torch.Tensor:
    """Per-sample critic value ``[B]``: the mean of the patch score map."""
    return critic(image, encoded).flatten(1).mean(1)


def gradient_penalty(
    critic,
    image: torch.Tensor,
    real_maps: torch.Tensor,
    fake_maps: torch.Tensor,
    weight: float = GP_WEIGHT,
    generator: torch.Generator | None = None,
) -> torch.Tensor:
    """WGAN-GP term ``weight * mean_b (|d D(image, x_hat_b) / d x_hat_b| - 1)^2`` (a scalar).

    ``x_hat = a * encode(real) + (1 - a) * encode(fake)``, ``a ~ U[0, 1]`` per sample; the
    graph is kept (``create_graph``) so the term can be minimised with respect to the critic.
    """
    real = encode_svbrdf(real_maps).detach()
    fake = encode_svbrdf(fake_maps).detach()
    a = torch.rand(real.shape[0], 1, 1, 1, device=real.device, dtype=real.dtype, generator=generator)
    x_hat = (a * real + (1.0 - a) * fake).requires_grad_(True)
    value = _critic_value(critic, image, x_hat)
    (grad,) = torch.autograd.grad(value.sum(), x_hat, create_graph=True)
    norm = grad.flatten(1).norm(dim=1)
    return weight * ((norm - 1.0) ** 2).mean()


def critic_loss(
    critic,
    image: torch.Tensor,
    real_maps: torch.Tensor,
    fake_maps: torch.Tensor,
    gp_weight: float = GP_WEIGHT,
    generator: torch.Generator | None = None,
) -> torch.Tensor:
    """The critic's loss ``E[D(fake)] - E[D(real)] + GP``; ``fake_maps`` is detached."""
    fake_maps = fake_maps.detach()
    d_real = _critic_value(critic, image, encode_svbrdf(real_maps)).mean()
    d_fake = _critic_value(critic, image, encode_svbrdf(fake_maps)).mean()
    loss = d_fake - d_real
    if gp_weight:
        loss = loss + gradient_penalty(critic, image, real_maps, fake_maps, gp_weight, generator)
    return loss


def generator_adversarial_loss(critic, image: torch.Tensor, fake_maps: torch.Tensor) -> torch.Tensor:
    """``L_cadv`` for the generator: ``-E[D(image, fake)]``.

    Gradients flow into ``fake_maps`` and also into the critic's parameters: zero the
    critic's gradients before its own step (or freeze it during the generator step).
    """
    return -_critic_value(critic, image, encode_svbrdf(fake_maps)).mean()


def generator_loss(
    critic,
    image: torch.Tensor,
    pred: torch.Tensor,
    target: torch.Tensor,
    pixel_weight: float = PIXEL_WEIGHT,
    adversarial_weight: float = ADVERSARIAL_WEIGHT,
    normal_loss: str = "l1",
    loss_balance: str = "none",
    map_loss: str = "l1",
) -> tuple[torch.Tensor, dict[str, float]]:
    """Eq. 7: ``pixel_weight * L_pix + adversarial_weight * L_cadv``, and the terms as floats.

    ``critic=None`` or ``adversarial_weight=0`` gives the pixel loss alone. ``normal_loss="l2"``
    replaces the normal map's L1 term by ``NORMAL_L2_WEIGHT`` times its mean squared error, and
    ``map_loss="l2"`` the other maps' by ``MAP_L2_WEIGHT`` times theirs. ``loss_balance`` combines
    the per-map terms (:func:`combine_terms`); the logged ``"pixel"`` is their plain mean whatever
    the balance, so runs stay comparable.
    """
    terms = map_terms(pred, target, normal_loss, map_loss)
    pix = sum(terms.values()) / len(terms)
    total = pixel_weight * (pix if loss_balance == "none" else combine_terms(terms, loss_balance))
    logs = {f"l1_{k}": v.item() for k, v in terms.items()}
    logs["pixel"] = pix.item()
    if critic is not None and adversarial_weight:
        adv = generator_adversarial_loss(critic, image, pred)
        total = total + adversarial_weight * adv
        logs["adversarial"] = adv.item()
    logs["total"] = total.item()
    return total, logs
