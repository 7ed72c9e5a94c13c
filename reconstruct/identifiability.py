"""What one image under a planar light pattern can tell about the maps: fits by inverse rendering and a
local linearisation, both through the torch oracle (``ltcrender.torch_ltc.render_torch``), which is
differentiable in the maps.

Fits (:func:`fit_maps`)
    Adam on parameters that keep every map valid whatever the step: normals from two slopes per pixel
    (``n = normalize(-sx, -sy, 1)``, so ``z > 0``) or from a height field (integrable, with the slopes
    of :func:`height_slopes`, parametrised as a sum of a few upsampled resolutions so that low
    frequencies move as fast as high ones); diffuse and specular albedos as sigmoids of their *encoded*
    (sRGB) values, roughness as a sigmoid. Any subset of the maps is free, the others are held at given
    values. The objective is the negative log-likelihood under :func:`noise_sigma` (noise of
    :data:`NOISE_RELATIVE` of each pixel's radiance, floored at that of the material's mean), plus,
    with a prior, ``((e - e_prior) / prior_sigma)^2`` summed over the free encoded channels, per
    pixel: a MAP estimate. Materials of a
    batch are independent (each parameter's gradient comes from its own material only, and Adam is
    per parameter), so one batched fit is the same as one fit per material.

Local linearisation (:func:`local_jacobian`, :func:`cramer_rao`)
    Each output pixel depends only on its own pixel's maps, so the gradient of ``sum(image[:, c])``
    with respect to per-pixel parameters is, pixel by pixel, row ``c`` of that pixel's Jacobian: three
    backward passes give the ``3 x 9`` Jacobian of every pixel at once. The parameters are in encoded
    units: for the normal, two offsets along an orthonormal tangent basis scaled so that a unit offset
    moves the encoded normal ``n * 0.5 + 0.5`` by a unit distance; then the encoded diffuse (3), the
    roughness (1) and the encoded specular (3). Whitened by the noise, the Jacobian's singular values say
    how many directions of the pixel's 9 unknowns the image pins down (at most 3: one RGB value per
    pixel), and the Cramer-Rao bound of a subset of maps, the others known, is the inverse of its
    Fisher information (the noise of :func:`noise_sigma`). A weak Gaussian prior of
    :data:`BOUND_PRIOR_STD` per encoded parameter (the spread of a uniform on [0, 1]) is added to the
    information (the Bayesian, van Trees form), so an undetermined direction reads as that spread,
    not infinity.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import torch

from ltcrender.geometry import CaptureSetup
from ltcrender.ltc import LTCOptions
from ltcrender.tables import LTCTable
from ltcrender.torch_ltc import render_torch

from .encoding import DIFFUSE, MAP_SLICES, NORMAL, ROUGHNESS, SPECULAR, linear_to_srgb, srgb_to_linear
from .patterns import ramp_pattern  # the study's third screen; re-exported for its callers

MAPS = ("normal", "diffuse", "roughness", "specular")
PARAMETER_SLICES = {"normal": slice(0, 2), "diffuse": slice(2, 5), "roughness": slice(5, 6), "specular": slice(6, 9)}
NOISE_RELATIVE = 0.01  # sensor noise: 1 % of the pixel's radiance per channel ...
# ... but never below 1 % of the material's mean radiance (a read-noise floor). Without it the
# darkest channel rules the fits: under the shipped (yellow) pattern the blue channel is 7x darker
# than the red one, and there the oracle is ~19 % off the exact render (red ~2 %), so a 1e-4 floor
# made the truth itself score ~125 noise variances per pixel, almost all of it blue.
NOISE_FLOOR = 1.0
BOUND_PRIOR_STD = 1 / math.sqrt(12)  # std of a uniform on [0, 1]: what "not determined" reads as
DETERMINED = 0.02  # a map is locally determined where its bound is below this (encoded RMSE)
PRIOR_SIGMA = 0.15  # the network prior's spread per encoded channel (about its held-out map RMSE)
ENCODED_EPS = 1e-3  # starts are kept this far inside (0, 1) so that their logits are finite
HEIGHT_LEVELS = 4  # resolutions of the height parametrisation: full, 1/2, 1/4, 1/8
HEIGHT_LR_SCALE = 0.4  # the height's Adam rate against the logits' (tried 1 and 0.4 on 6 materials)
FIT_STEPS = 150
ROUGHNESS_CANDIDATES = 20  # levels of the roughness search (search_start)
SLOPE_CANDIDATES = 11  # slopes per axis of the normal search
RECOVERED_PIXEL = 0.05  # a fitted pixel is "recovered" below this encoded RMS error ...
MATCH_SLACK = 0.02  # ... and "explains the image" within 2 % (twice the noise) of the truth's residual
FIT_LR = 0.05


@dataclass(frozen=True)
class Oracle:
    """The rendering the fits invert: the torch oracle under ``pattern [3, Hp, Wp]`` and ``setup``."""

    pattern: torch.Tensor
    setup: CaptureSetup
    table: LTCTable | None = None
    options: LTCOptions | None = None

    def render(self, maps: torch.Tensor) -> torch.Tensor:
        if maps.requires_grad:
            # the oracle's view frame divides by |v - n (n.v)|, whose float32 gradient overflows where a
            # normal meets the view vector; such a pixel's step is dropped rather than poisoning Adam
            maps = maps.clone()
            maps.register_hook(lambda g: torch.nan_to_num(g, nan=0.0, posinf=0.0, neginf=0.0))
        return render_torch(maps, self.pattern.to(maps.dtype), self.setup, self.table, self.options)


def noise_sigma(image: torch.Tensor) -> torch.Tensor:
    """Per-pixel, per-channel noise std of ``image [B, 3, H, W]``: :data:`NOISE_RELATIVE` of the larger of
    the radiance and :data:`NOISE_FLOOR` times the material's mean radiance (over pixels and channels)."""
    floor = NOISE_FLOOR * image.mean(dim=(1, 2, 3), keepdim=True)
    return NOISE_RELATIVE * torch.maximum(image, floor)


def relative_image_error(pred: torch.Tensor, image: torch.Tensor) -> torch.Tensor:
    """``[B]``: ``sqrt(mean((pred - image)^2)) / sqrt(mean(image^2))`` per material."""
    return (pred - image).pow(2).mean(dim=(1, 2, 3)).sqrt() / image.pow(2).mean(dim=(1, 2, 3)).sqrt()


# --- normals ---------------------------------------------------------------------------------------


def normals_from_slopes(sx: torch.Tensor, sy: torch.Tensor) -> torch.Tensor:
    """Unit normals ``(-sx, -sy, 1) / norm`` ``[B, 3, H, W]`` of slopes ``[B, H, W]`` (dh/dx, dh/dy per
    sample width)."""
    inv = torch.rsqrt(sx * sx + sy * sy + 1)
    return torch.stack([-sx * inv, -sy * inv, inv], dim=1)


def slopes_from_normals(normal: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The inverse of :func:`normals_from_slopes` for normals with ``z > 0``."""
    z = normal[:, 2].clamp_min(1e-3)
    return -normal[:, 0] / z, -normal[:, 1] / z


def height_slopes(height: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``(dh/dx, dh/dy)`` per sample width of heights ``[B, H, W]`` in sample widths (the map spans
    width 1): central differences inside, one-sided at the edges (numpy's ``gradient``), ``x`` growing
    with the column and ``y`` decreasing with the row (row 0 is the ``+y`` edge), as the procedural
    generator's height fields are turned into normals."""
    _, h, w = height.shape
    # torch.gradient: the same differences as the network's height output (network.height_to_normal)
    return torch.gradient(height, dim=2)[0] * w, -torch.gradient(height, dim=1)[0] * h


def height_normals(height: torch.Tensor) -> torch.Tensor:
    """Unit normals ``[B, 3, H, W]`` of heights ``[B, H, W]`` (:func:`height_slopes`)."""
    return normals_from_slopes(*height_slopes(height))


def integrate_slopes(sx: torch.Tensor, sy: torch.Tensor) -> torch.Tensor:
    """The least-squares height ``[B, H, W]`` (zero mean) whose :func:`height_slopes` are nearest to
    ``(sx, sy)``: a start for height-field fits from a given normal map."""
    b, h, w = sx.shape
    basis = torch.eye(h * w, dtype=torch.float64).reshape(h * w, h, w)
    dx, dy = height_slopes(basis)
    op = torch.cat([dx.reshape(h * w, -1), dy.reshape(h * w, -1)], dim=1).T  # [2 HW, HW]
    op = torch.cat([op, torch.ones(1, h * w, dtype=torch.float64)])  # pins the mean to zero
    rhs = torch.cat([sx.reshape(b, -1), sy.reshape(b, -1), torch.zeros(b, 1, dtype=sx.dtype)], dim=1)
    sol = torch.linalg.lstsq(op, rhs.double().T).solution.T
    return sol.reshape(b, h, w).to(sx.dtype)


# --- map parameters --------------------------------------------------------------------------------


def _logit(e: torch.Tensor) -> torch.Tensor:
    e = e.clamp(ENCODED_EPS, 1 - ENCODED_EPS)
    return torch.log(e) - torch.log1p(-e)


class MapParameters:
    """The free parameters of a fit and the SVBRDF they give (module docstring).

    ``start [B, 10, H, W]`` gives the initial value of the free maps and the fixed value of the others;
    ``free`` names the free maps; ``normals`` is ``"slopes"`` or ``"height"``. Per-pixel parameters
    (slopes, logits) live in one tensor ``pixel [B, K, H, W]`` (:attr:`layout` says which channels are
    which map's), the height field's resolutions in :attr:`levels`."""

    def __init__(self, start: torch.Tensor, free: Sequence[str], normals: str = "slopes") -> None:
        unknown = [m for m in free if m not in MAPS]
        if unknown or not free:
            raise ValueError(f"free: expected a non-empty subset of {MAPS}, got {list(free)}")
        if normals not in ("slopes", "height"):
            raise ValueError(f"normals: expected 'slopes' or 'height', got {normals!r}")
        self.fixed = start.detach().clone()
        self.free = tuple(m for m in MAPS if m in free)
        self.normals = normals
        b, _, h, w = start.shape
        parts, self.layout, at = [], {}, 0
        self.levels: list[torch.Tensor] = []
        if "normal" in self.free:
            sx, sy = slopes_from_normals(self.fixed[:, NORMAL])
            if normals == "slopes":
                parts.append(torch.stack([sx, sy], 1))
                self.layout["normal"], at = slice(0, 2), 2
            else:
                # levels hold the height in pixels (times the width), so that a step of the learning
                # rate's size tilts a pixel by about that slope, at any resolution
                self.levels = [integrate_slopes(sx, sy) * w]
                self.levels += [torch.zeros(b, h >> k, w >> k, dtype=start.dtype)
                                for k in range(1, HEIGHT_LEVELS) if min(h >> k, w >> k) >= 2]
        for name in ("diffuse", "roughness", "specular"):
            if name in self.free:
                value = self.fixed[:, MAP_SLICES[name]]
                parts.append(_logit(value if name == "roughness" else linear_to_srgb(value)))
                self.layout[name] = slice(at, at + parts[-1].shape[1])
                at += parts[-1].shape[1]
        self.pixel = torch.cat(parts, 1) if parts else torch.zeros(b, 0, h, w, dtype=start.dtype)
        for t in [self.pixel, *self.levels]:
            t.requires_grad_(True)

    def parameters(self) -> list[torch.Tensor]:
        return [t for t in [self.pixel, *self.levels] if t.numel()]

    def height(self) -> torch.Tensor:
        """The fit's height field ``[B, H, W]`` in sample widths (``normals == "height"`` only)."""
        h, w = self.levels[0].shape[1:]
        up = [torch.nn.functional.interpolate(t[:, None], size=(h, w), mode="bilinear", align_corners=False)[:, 0]
              for t in self.levels[1:]]
        return (self.levels[0] + sum(up, torch.zeros_like(self.levels[0]))) / w

    def maps(self, pixel: torch.Tensor | None = None) -> torch.Tensor:
        """The SVBRDF ``[B, 10, H, W]`` of the current parameters (or of per-pixel ones ``pixel``)."""
        pixel = self.pixel if pixel is None else pixel
        parts = {"normal": self.fixed[:, NORMAL], "diffuse": self.fixed[:, DIFFUSE],
                 "roughness": self.fixed[:, ROUGHNESS], "specular": self.fixed[:, SPECULAR]}
        if "normal" in self.free:
            if self.normals == "slopes":
                s = pixel[:, self.layout["normal"]]
                parts["normal"] = normals_from_slopes(s[:, 0], s[:, 1])
            else:
                parts["normal"] = height_normals(self.height())
        for name in ("diffuse", "specular"):
            if name in self.free:
                parts[name] = srgb_to_linear(torch.sigmoid(pixel[:, self.layout[name]]))
        if "roughness" in self.free:
            parts["roughness"] = torch.sigmoid(pixel[:, self.layout["roughness"]])
        return torch.cat([parts[m] for m in MAPS], dim=1)


def encoded_parts(maps: torch.Tensor) -> dict[str, torch.Tensor]:
    """Each map of ``maps [B, 10, H, W]`` in the encoding the RMSE figures use, differentiably."""
    return {"normal": maps[:, NORMAL] * 0.5 + 0.5, "diffuse": linear_to_srgb(maps[:, DIFFUSE]),
            "roughness": maps[:, ROUGHNESS], "specular": linear_to_srgb(maps[:, SPECULAR])}


@dataclass
class FitResult:
    maps: torch.Tensor  # [B, 10, H, W] the fitted SVBRDF (fixed maps as given)
    image_error: torch.Tensor  # [B] relative image RMSE reached (relative_image_error)
    loss: list[float]  # the objective per Adam step then per refinement step (sum over the batch)


class _Objective:
    """Per-pixel residuals of a fit: the image's, whitened by the noise (3 channels), then the
    prior's over the free encoded channels (none without a prior)."""

    def __init__(self, image: torch.Tensor, oracle: Oracle, params: MapParameters,
                 prior: torch.Tensor | None, prior_sigma: float) -> None:
        self.image, self.oracle, self.params = image, oracle, params
        self.sigma = noise_sigma(image).detach()
        self.prior = None if prior is None else {k: v.detach() for k, v in encoded_parts(prior).items()}
        self.prior_sigma = prior_sigma

    def residuals(self, pixel: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """``(image residuals [B, 3, H, W], prior residuals [B, P, H, W])``."""
        maps = self.params.maps(pixel)
        r_image = (self.oracle.render(maps) - self.image) / self.sigma
        if self.prior is None:
            return r_image, r_image[:, :0]
        enc = encoded_parts(maps)
        r_prior = torch.cat([(enc[m] - self.prior[m]) / self.prior_sigma for m in self.params.free], 1)
        return r_image, r_prior

    def per_pixel(self, pixel: torch.Tensor | None = None) -> torch.Tensor:
        """``[B, H, W]`` the objective of each pixel (sum of squared residuals)."""
        r_image, r_prior = self.residuals(pixel)
        return r_image.pow(2).sum(1) + r_prior.pow(2).sum(1)


def _refine(objective: _Objective, iterations: int, losses: list[float]) -> None:
    """Levenberg-Marquardt on the per-pixel parameters, every pixel its own small problem (each
    residual depends on its own pixel's parameters only, so one backward pass per residual channel
    gives every pixel's Jacobian). A pixel's step is kept only where it lowers that pixel's objective;
    its damping shrinks after a kept step and grows after a refused one."""
    params = objective.params
    pixel = params.pixel.detach().clone()
    k = pixel.shape[1]
    damping = None
    with torch.no_grad():
        cost = objective.per_pixel(pixel)
    for _ in range(iterations):
        x = pixel.clone().requires_grad_(True)
        r_image, r_prior = objective.residuals(x)
        res = torch.cat([r_image, r_prior], 1)
        rows = [torch.autograd.grad(res[:, c].sum(), x, retain_graph=c < res.shape[1] - 1)[0]
                for c in range(res.shape[1])]
        jac = torch.stack(rows, 1).permute(0, 3, 4, 1, 2).double()  # [B, H, W, M, K]
        r = res.detach().permute(0, 2, 3, 1).double()[..., None]  # [B, H, W, M, 1]
        jtj = jac.transpose(-1, -2) @ jac
        jtr = (jac.transpose(-1, -2) @ r)[..., 0]
        if damping is None:
            damping = 1e-3 * jtj.diagonal(dim1=-2, dim2=-1).mean(-1) + 1e-9
        eye = torch.eye(k, dtype=jtj.dtype)
        step = torch.linalg.solve(jtj + damping[..., None, None] * eye, -jtr[..., None])[..., 0]
        trial = pixel + step.permute(0, 3, 1, 2).to(pixel.dtype)
        with torch.no_grad():
            trial_cost = objective.per_pixel(trial)
        better = trial_cost < cost
        pixel = torch.where(better[:, None], trial, pixel)
        cost = torch.where(better, trial_cost, cost)
        damping = torch.where(better, damping * 0.3, damping * 10).clamp(1e-12, 1e12)
        losses.append(float(cost.mean(dim=(1, 2)).sum()))
    with torch.no_grad():
        params.pixel.copy_(pixel)


def fit_maps(image: torch.Tensor, start: torch.Tensor, oracle: Oracle, free: Sequence[str],
             normals: str = "slopes", steps: int = FIT_STEPS, lr: float = FIT_LR, refine: int = 0,
             prior: torch.Tensor | None = None, prior_sigma: float = PRIOR_SIGMA) -> FitResult:
    """Fit the ``free`` maps of ``start [B, 10, H, W]`` (the others held) to ``image [B, 3, H, W]``
    under ``oracle``: Adam for ``steps`` steps, learning rate ``lr`` (the height field's
    ``HEIGHT_LR_SCALE`` times that) decayed to 0 along a half cosine, then ``refine``
    Levenberg-Marquardt steps on the per-pixel parameters (a height field stays as Adam left it);
    with ``prior [B, 10, H, W]``, a Gaussian prior of ``prior_sigma`` per encoded channel towards it."""
    params = MapParameters(start, free, normals)
    objective = _Objective(image, oracle, params, prior, prior_sigma)
    losses: list[float] = []
    if steps:
        groups = [{"params": [params.pixel], "base": lr}] if params.pixel.shape[1] else []
        if params.levels:
            groups.append({"params": params.levels, "base": lr * HEIGHT_LR_SCALE})
        opt = torch.optim.Adam(groups, lr=lr)
        for step in range(steps):
            for group in opt.param_groups:
                group["lr"] = group["base"] * 0.5 * (1 + math.cos(math.pi * step / steps))
            opt.zero_grad()
            total = objective.per_pixel().mean(dim=(1, 2)).sum()
            total.backward()
            opt.step()
            losses.append(float(total.detach()))
    if refine and params.pixel.shape[1]:
        _refine(objective, refine, losses)
    with torch.no_grad():
        maps = params.maps()
        err = relative_image_error(oracle.render(maps), image)
    return FitResult(maps.detach(), err, losses)


def candidate_values(name: str) -> torch.Tensor:
    """``[K, C]`` per-pixel-constant values of one map for :func:`search_start`: roughness on
    :data:`ROUGHNESS_CANDIDATES` levels from 0.05 to 1; normals from a
    :data:`SLOPE_CANDIDATES` x :data:`SLOPE_CANDIDATES` grid of slopes in [-1, 1] (up to 45 degrees
    along each axis)."""
    if name == "roughness":
        return torch.linspace(0.05, 1.0, ROUGHNESS_CANDIDATES)[:, None]
    if name == "normal":
        t = torch.linspace(-1.0, 1.0, SLOPE_CANDIDATES)
        sx, sy = torch.meshgrid(t, t, indexing="ij")
        return normals_from_slopes(sx.reshape(1, -1, 1), sy.reshape(1, -1, 1))[0, :, :, 0].T.contiguous()
    raise ValueError(f"no candidate grid for {name!r} (only the one- and two-parameter maps: roughness, normal)")


def search_start(image: torch.Tensor, start: torch.Tensor, oracle: Oracle, name: str,
                 candidates: torch.Tensor | None = None) -> torch.Tensor:
    """``start [B, 10, H, W]`` with map ``name`` replaced, pixel by pixel, by whichever of its start
    value and the ``candidates [K, C]`` (:func:`candidate_values` by default) explains that pixel of
    ``image`` best, the other maps as in ``start``: an exhaustive search over a grid, which a local
    fit started from it cannot get stuck short of (for the one- and two-parameter maps)."""
    sl = MAP_SLICES[name]
    candidates = candidate_values(name) if candidates is None else candidates
    sigma = noise_sigma(image)
    best = start.detach().clone()
    with torch.no_grad():
        best_cost = ((oracle.render(best) - image) / sigma).pow(2).sum(1)
        for value in candidates:
            trial = best.clone()
            trial[:, sl] = value.to(trial.dtype)[None, :, None, None]
            cost = ((oracle.render(trial) - image) / sigma).pow(2).sum(1)
            better = cost < best_cost
            best[:, sl] = torch.where(better[:, None], trial[:, sl], best[:, sl])
            best_cost = torch.minimum(cost, best_cost)
    return best


def pixel_outcomes(fit: torch.Tensor, truth: torch.Tensor, image: torch.Tensor, oracle: Oracle,
                   free: Sequence[str], tolerance: float = RECOVERED_PIXEL,
                   slack: float = MATCH_SLACK) -> dict[str, torch.Tensor]:
    """Each pixel of a fit ``fit [B, 10, H, W]`` of ``truth`` to ``image`` sorted into one of three
    ``[B, H, W]`` masks: ``"recovered"`` (the RMS error of the free maps' encoded channels below
    ``tolerance``), else ``"ambiguous"`` (the fit explains the pixel as well as the truth does under
    the oracle, within ``slack`` of its radiance: the image does not tell the two apart), else
    ``"stuck"`` (the fit explains the pixel worse: an optimiser's local minimum, not the image's
    limit)."""
    enc_fit, enc_truth = encoded_parts(fit), encoded_parts(truth)
    err = torch.cat([(enc_fit[m] - enc_truth[m]) for m in free], 1).pow(2).mean(1).sqrt()
    with torch.no_grad():
        norm = image.norm(dim=1).clamp_min(1e-12)
        r_fit = (oracle.render(fit) - image).norm(dim=1) / norm
        r_truth = (oracle.render(truth) - image).norm(dim=1) / norm
    recovered = err < tolerance
    matched = r_fit <= r_truth + slack
    return {"recovered": recovered, "ambiguous": ~recovered & matched, "stuck": ~recovered & ~matched}


# --- local linearisation ----------------------------------------------------------------------------


def _tangent_basis(normal: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Two unit tangents ``[B, 3, H, W]`` orthogonal to ``normal`` and to each other."""
    helper = torch.zeros_like(normal)
    use_y = normal[:, 0].abs() > 0.9
    helper[:, 0] = (~use_y).to(normal.dtype)
    helper[:, 1] = use_y.to(normal.dtype)
    t1 = torch.nn.functional.normalize(torch.linalg.cross(normal, helper, dim=1), dim=1)
    return t1, torch.linalg.cross(normal, t1, dim=1)


def perturbed_maps(maps: torch.Tensor, offsets: torch.Tensor) -> torch.Tensor:
    """``maps [B, 10, H, W]`` moved by per-pixel ``offsets [B, 9, H, W]`` in the Jacobian's encoded
    parameters (module docstring); zero offsets give ``maps`` back."""
    t1, t2 = _tangent_basis(maps[:, NORMAL])
    # d(encoded normal) = 0.5 dn: an offset u moves the normal by 2 u, the encoded normal by u
    n = maps[:, NORMAL] + 2 * (offsets[:, 0:1] * t1 + offsets[:, 1:2] * t2)
    n = n / n.norm(dim=1, keepdim=True)
    enc = encoded_parts(maps)
    diffuse = srgb_to_linear(enc["diffuse"] + offsets[:, PARAMETER_SLICES["diffuse"]])
    rough = maps[:, ROUGHNESS] + offsets[:, PARAMETER_SLICES["roughness"]]
    spec = srgb_to_linear(enc["specular"] + offsets[:, PARAMETER_SLICES["specular"]])
    return torch.cat([n, diffuse, rough, spec], dim=1)


def local_jacobian(maps: torch.Tensor, oracle: Oracle) -> torch.Tensor:
    """``[B, H, W, 3, 9]``: each pixel's Jacobian of its RGB radiance with respect to its own encoded
    parameters at ``maps [B, 10, H, W]`` (three backward passes for all pixels, module docstring)."""
    offsets = torch.zeros(maps.shape[0], 9, *maps.shape[2:], dtype=maps.dtype, requires_grad=True)
    image = oracle.render(perturbed_maps(maps.detach(), offsets))
    rows = [torch.autograd.grad(image[:, c].sum(), offsets, retain_graph=c < 2)[0] for c in range(3)]
    return torch.stack(rows, dim=1).permute(0, 3, 4, 1, 2).contiguous()


def whitened(jacobian: torch.Tensor, image: torch.Tensor) -> torch.Tensor:
    """The Jacobian ``[B, H, W, 3, 9]`` in units of the noise of ``image [B, 3, H, W]``."""
    return jacobian / noise_sigma(image).permute(0, 2, 3, 1)[..., None]


def bound_covariance(white: torch.Tensor, subset: Sequence[str]) -> torch.Tensor:
    """Per-pixel covariance bound ``[B, H, W, P, P]`` float64 of the parameters of the maps of
    ``subset`` (in :data:`MAPS` order, each map's :data:`PARAMETER_SLICES`), the other maps known,
    from the whitened Jacobian ``[B, H, W, 3, 9]`` with the weak prior of :data:`BOUND_PRIOR_STD`."""
    cols = [i for m in MAPS if m in subset for i in range(PARAMETER_SLICES[m].start, PARAMETER_SLICES[m].stop)]
    j = white[..., cols].double()
    info = j.transpose(-1, -2) @ j + torch.eye(len(cols), dtype=j.dtype) / BOUND_PRIOR_STD ** 2
    return torch.linalg.inv(info)


def cramer_rao(white: torch.Tensor, subset: Sequence[str]) -> dict[str, torch.Tensor]:
    """Per-pixel bound ``[B, H, W]`` on the encoded RMSE (per channel) of each map of ``subset``, the
    other maps known, from the whitened Jacobian ``[B, H, W, 3, 9]`` (with the weak prior of
    :data:`BOUND_PRIOR_STD`, module docstring)."""
    cov = bound_covariance(white, subset)
    out, at = {}, 0
    for m in MAPS:
        if m not in subset:
            continue
        k = PARAMETER_SLICES[m].stop - PARAMETER_SLICES[m].start
        block = cov[..., at:at + k, at:at + k].diagonal(dim1=-2, dim2=-1).sum(-1)
        channels = MAP_SLICES[m].stop - MAP_SLICES[m].start
        # the normal's 2 offsets spread over its 3 encoded channels; a normal's undetermined spread
        # is that of 2 parameters, reported per channel like the RMSE figures
        out[m] = (block / channels).sqrt().float()
        at += k
    return out


def map_subsets() -> list[tuple[str, ...]]:
    """Every non-empty subset of :data:`MAPS`, smallest first."""
    return [s for k in range(1, len(MAPS) + 1) for s in itertools.combinations(MAPS, k)]


def parameter_count(subset: Sequence[str]) -> int:
    return sum(PARAMETER_SLICES[m].stop - PARAMETER_SLICES[m].start for m in subset)


__all__ = ["Oracle", "MapParameters", "FitResult", "fit_maps", "search_start", "candidate_values",
           "local_jacobian", "bound_covariance", "cramer_rao", "whitened", "pixel_outcomes", "height_slopes",
           "height_normals",
           "integrate_slopes", "normals_from_slopes", "slopes_from_normals", "perturbed_maps", "noise_sigma",
           "relative_image_error", "ramp_pattern", "map_subsets", "parameter_count", "encoded_parts", "MAPS",
           "PARAMETER_SLICES"]
