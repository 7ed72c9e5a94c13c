"""Refinement of predicted maps against the photo (issue 16 item 2): inverse rendering through the
online renderer's OpenCL backward to the maps (``ltcrender.render`` with maps that require grad).

Starting from the network's maps, :func:`refine` makes their render under the capture's pattern
and setup match the rectified photo, as a MAP estimate:

- **Unknowns.** The maps, through ``reconstruct.identifiability.MapParameters`` (normals as two
  slopes per pixel, albedos and roughness as logits of their encoded values: every step gives
  valid maps), and, for a real photo, one gain per colour channel (``gains``): the exposure and
  white balance the capture leaves unknown, ``photo ~ gain * render(maps)``.
- **Data term.** ``((gain render - photo) / sigma)^2`` per unmasked pixel and channel, sigma
  ``image_sigma`` relative to the photo (with the floor of ``identifiability.noise_sigma``): the
  online renderer's own error against the exact one (1.5 to 8 %, BENCHMARKS.md) is what limits
  the match, more than sensor noise.
- **Prior.** The network's maps: ``((e - e_net) / prior_sigma)^2`` per encoded channel (the
  encoding of the RMSE figures; one width per map, :data:`PRIOR_SIGMA`: tight for the albedos,
  which a loose width let the fit trade against roughness and lighting, looser for the normal and
  the roughness), and
  ``((gain - 1) / gain_sigma)^2`` per channel. The gains are solved in closed form at every step
  (weighted least squares with that prior as a ridge: variable projection), the maps by Adam.
- **Coherence.** The correction ``e - e_net`` is smooth: ``smoothness`` times a Charbonnier total
  variation of it (in units of ``prior_sigma``), so that the prediction's own detail stays and the
  correction does not turn into per-pixel noise. One RGB value per pixel leaves about 9 unknowns
  per pixel open; the prior and the coherence term are what decide the rest.
- **Mask.** Pixels clipped in the photo (:func:`clip_mask`) or not finite carry no data term.
- **Coarse to fine.** The fit runs on ``levels`` resolutions (halving, area-averaged photo and
  maps), each starting from the previous one's correction upsampled: at the coarse levels the
  level of detail is coarser too and a tilt's gradient reaches the pattern's broad structure.
  The render of averaged maps is not the average of the render, so each coarse level fits the
  averaged photo plus the start's own difference between the two (the full approximation scheme
  of multigrid): a start that matches the photo is left where it is at every level.
- **Budget.** ``steps`` Adam steps in all (a half-cosine decay per level) or until
  ``time_limit`` seconds, which each level shares as it shares the steps (a level cut short by
  its share hands on to the next, so that the finest level is always reached).

``refine(..., steps=0)`` returns the start unchanged.

:func:`refine_tiled` refines a sample on the tiles the network's tiled prediction ran on
(``reconstruct.inference.tile_layout``), each rendered at its place in the capture
(:func:`window_setup`) and fitting the blended maps of its window, with the whole sample's gains:
bounded memory, the same objective; at 512 x 512 the whole sample at once fitted the photo better
in the same time (BENCHMARKS.md, refine), so ``svbrdf-run`` tiles only above
:data:`WHOLE_MAX_PIXELS`.

What it cannot do (BENCHMARKS.md, refine, the study): lower the average map RMSE much. One RGB
value per pixel sees 7 to 24 % of the network's error (the row space of the pixel's Jacobian), and
the renderer's response to the rest is far from linear; every prior width, noise level, smoothness,
set of free maps and low-resolution correction tried on tuning materials stayed between 0.99 and
1.14 times the network's average map RMSE. The widths nearest 0.99 (today's :data:`PRIOR_SIGMA`)
fit the photo 2.5 to 3.6 times less closely than looser ones, which made the maps worse. Against
LTC-rendered photos, where its renderer is exact, it does no better (``bench_refine --part
limits``), nor does adapting the network's own weights to the photo, nor a shared-material prior
(k-means regions of the network's maps sharing one roughness correction: 0.986x on the tuning
materials, 1.001x and 1.011x on the held-out and outside sets with the step-31633 model, whose
linearised bound is 0.886x).
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import numpy as np
import torch

from ltcrender import render
from ltcrender.geometry import CaptureSetup
from ltcrender.ltc import LTCOptions

from .encoding import MAP_SLICES, NORMAL
from .identifiability import MAPS, NOISE_RELATIVE, MapParameters, encoded_parts, noise_sigma
from .inference import Tile, TileBlend, tile_layout

REFINE_STEPS = 200  # svbrdf-run --refine without a number
TIME_LIMIT_S = 30.0
# svbrdf-run refines a sample of at most this many pixels at once, a larger one on the inference's
# tiles: at 512 x 512 the whole sample fitted the photo twice as closely in the same 30 s
# (BENCHMARKS.md, refine), in 650 MiB against the tiles' 190 MiB; its memory grows with the pixels
WHOLE_MAX_PIXELS = 1024 * 1024
LR = 0.05  # Adam's rate on the slopes and logits
# per encoded channel of normal, diffuse, roughness, specular: chosen on the tuning materials
# (bench_refine --part study and limits), where (0.05, 0.3, 0.1, 0.03), loose on the diffuse albedo,
# matched the photo 3x closer but made the maps 1.04 to 1.06x worse; these leave them 0.99 to 1.00x
PRIOR_SIGMA = (0.045, 0.03, 0.08, 0.03)
IMAGE_SIGMA = 0.05  # relative: the online renderer's own error against the exact one
SMOOTHNESS = 1.0
GAIN_SIGMA = 0.3  # the exposure and white balance of a real capture are that uncertain
LEVELS = 3
MIN_LEVEL_SIZE = 16  # no coarse level below this many pixels a side
CLIP_LEVEL = 0.99  # a rectified 8/16-bit photo's pixel at or above this is taken as clipped
CHARBONNIER_EPS = 1e-3
# Adam's epsilon, for an objective summed over pixels (a pixel's gradient is of order one where
# it misfits the photo by a few per cent): a pixel that already matches to rounding gets no step,
# where the default 1e-8 moves every parameter by the full rate whatever its gradient's size
# (from the truth, 200 steps drifted to 0.007 map RMSE with it).
ADAM_EPS = 1e-2
WHITENING_LOADING = 0.01  # prior_whitening's ridge, relative to the error's mean variance
ProgressFunction = Callable[[int, int, float], None]  # (step done, steps, current re-render error)


@dataclass(frozen=True)
class RefineOptions:
    """The budget and the weights of :func:`refine` (module docstring)."""

    steps: int = REFINE_STEPS
    time_limit: float | None = TIME_LIMIT_S
    lr: float = LR
    prior_sigma: tuple[float, float, float, float] = PRIOR_SIGMA
    image_sigma: float = IMAGE_SIGMA
    smoothness: float = SMOOTHNESS
    gains: bool = True
    gain_sigma: float = GAIN_SIGMA
    levels: int = LEVELS
    free: tuple[str, ...] = MAPS  # the maps refined; the others stay the network's
    render_options: LTCOptions = field(default_factory=LTCOptions)
    # None: the prior is per map, (e - e_net) / prior_sigma. Else a C x C matrix W over the free
    # maps' encoded channels (MAPS order: normal 3, diffuse 3, roughness 1, specular 3), the prior
    # W (e - e_net) per pixel: W = L^-1 for the network's error covariance L L^T
    # (:func:`prior_whitening`), so that a correction along the errors the network makes together
    # (a metal's light put in its diffuse) costs what their spread says.
    prior_whitening: tuple[tuple[float, ...], ...] | None = None

    def __post_init__(self) -> None:
        if self.steps < 0:
            raise ValueError(f"steps: expected a non-negative integer, got {self.steps}")
        if self.time_limit is not None and not self.time_limit > 0:
            raise ValueError(f"time_limit: expected a positive number of seconds, got {self.time_limit}")
        if len(self.prior_sigma) != 4:
            raise ValueError(f"prior_sigma: expected 4 values (normal, diffuse, roughness, specular), got "
                             f"{self.prior_sigma}")
        if not (self.lr > 0 and min(self.prior_sigma) > 0 and self.image_sigma > 0 and self.gain_sigma > 0):
            raise ValueError("lr, prior_sigma, image_sigma and gain_sigma: must be positive")
        if not self.free or any(m not in MAPS for m in self.free):
            raise ValueError(f"free: expected a non-empty subset of {MAPS}, got {self.free}")
        object.__setattr__(self, "free", tuple(m for m in MAPS if m in self.free))
        if self.smoothness < 0 or self.levels < 1:
            raise ValueError("smoothness: must be >= 0; levels: must be >= 1")
        if self.prior_whitening is not None:
            channels = _encoded_channels(self.free)
            w = torch.tensor(self.prior_whitening, dtype=torch.float64)
            if w.shape != (channels, channels) or not bool(torch.isfinite(w).all()):
                raise ValueError(f"prior_whitening: expected a finite {channels} x {channels} matrix over the free "
                                 f"maps' encoded channels, got shape {tuple(w.shape)}")


@dataclass
class RefineResult:
    svbrdf: torch.Tensor  # [B, 10, H, W] the refined maps
    gains: torch.Tensor  # [B, 3] the colour gains (ones where not free)
    error_before: torch.Tensor  # [B] re-render error of the start (rerender_error, gains 1)
    error_after: torch.Tensor  # [B] of the result, with its gains
    steps: int  # Adam steps taken
    seconds: float
    stopped: str  # "steps" or "time"
    losses: list[float] = field(default_factory=list)
    tiles: int = 1  # refined tile by tile (refine_tiled): how many tiles


def _encoded_channels(maps: tuple[str, ...]) -> int:
    """How many encoded channels ``maps`` have together (an encoded map has its map's channels)."""
    return sum(MAP_SLICES[m].stop - MAP_SLICES[m].start for m in maps)


def prior_whitening(pred: torch.Tensor, truth: torch.Tensor, free: tuple[str, ...] = MAPS,
                    loading: float = WHITENING_LOADING) -> tuple[tuple[float, ...], ...]:
    """:attr:`RefineOptions.prior_whitening` from the network's maps ``pred [B, 10, H, W]`` of
    materials whose truth ``truth`` is known (materials apart from any the refinement is judged
    on): the inverse Cholesky factor of the second moment of the encoded error ``e_true - e_net``
    over all pixels, with ``loading`` times its mean diagonal added to the diagonal (the encoded
    normal's three channels are tied by its unit length: without it the matrix is near singular)."""
    ep, et = encoded_parts(pred.double()), encoded_parts(truth.double())
    e = torch.cat([et[m] - ep[m] for m in free], 1).transpose(0, 1).reshape(_encoded_channels(free), -1)
    second = e @ e.T / e.shape[1]
    if not second.diagonal().mean() > 0:
        raise ValueError("prior_whitening: the maps equal their truth; there is no error to take the spread of")
    second += loading * second.diagonal().mean() * torch.eye(len(second), dtype=second.dtype)
    w = torch.linalg.inv(torch.linalg.cholesky(second))
    return tuple(tuple(float(v) for v in row) for row in w)


def clip_mask(crop: torch.Tensor, level: float = CLIP_LEVEL) -> torch.Tensor:
    """``[B, 1, H, W]`` True where the rectified photo ``crop [B, 3, H, W]`` (in the photo's own
    units, before exposure and white balance) is usable: finite, and below ``level`` in every
    channel (an 8/16-bit photo clips at 1)."""
    return (torch.isfinite(crop) & (crop < level)).all(dim=1, keepdim=True)


def rerender_error(svbrdf: torch.Tensor, photo: torch.Tensor, pattern: torch.Tensor, setup: CaptureSetup,
                   gains: torch.Tensor | None = None, mask: torch.Tensor | None = None,
                   options: LTCOptions | None = None) -> torch.Tensor:
    """``[B]`` relative re-render error over the unmasked pixels:
    ``sqrt(sum (gain render - photo)^2) / sqrt(sum photo^2)``."""
    with torch.no_grad():
        image = render(svbrdf.detach(), pattern.detach(), setup, options=options)
        return _relative_error(_apply_gains(image, gains), photo, mask)


def _relative_error(image: torch.Tensor, photo: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
    m = torch.ones_like(photo[:, :1]) if mask is None else mask.to(photo.dtype)
    photo = torch.nan_to_num(photo) * m
    num = ((image * m - photo) ** 2).sum(dim=(1, 2, 3))
    return num.sqrt() / (photo ** 2).sum(dim=(1, 2, 3)).sqrt().clamp_min(1e-30)


def _apply_gains(image: torch.Tensor, gains: torch.Tensor | None) -> torch.Tensor:
    return image if gains is None else image * gains[:, :, None, None]


GainSums = tuple[torch.Tensor, torch.Tensor]  # ([B, 3] sum weight image photo, [B, 3] sum weight image^2)


def _gain_sums(image: torch.Tensor, photo: torch.Tensor, weight: torch.Tensor) -> GainSums:
    """The two sums over pixels that the gains' least squares needs."""
    with torch.no_grad():
        return (weight * image * photo).sum(dim=(2, 3)), (weight * image * image).sum(dim=(2, 3))


def _best_gains(image: torch.Tensor, photo: torch.Tensor, weight: torch.Tensor, gain_sigma: float,
                context: GainSums | None = None) -> torch.Tensor:
    """``[B, 3]`` the gains g minimising ``sum weight (g image - photo)^2 + ((g - 1) / gain_sigma)^2``,
    with ``context``'s sums (the rest of the sample, when ``image`` is a tile of it) added in."""
    ridge = 1 / gain_sigma ** 2
    num, den = _gain_sums(image, photo, weight)
    if context is not None:
        num, den = num + context[0], den + context[1]
    return (num + ridge) / (den + ridge)


def _area_half(x: torch.Tensor) -> torch.Tensor:
    return torch.nn.functional.avg_pool2d(x, 2)


def _downsample_maps(svbrdf: torch.Tensor) -> torch.Tensor:
    """Area-averaged maps at half the resolution, normals renormalised."""
    out = _area_half(svbrdf)
    out[:, NORMAL] = torch.nn.functional.normalize(out[:, NORMAL], dim=1)
    return out


def _levels(size: tuple[int, int], levels: int) -> int:
    """How many resolutions (halving) fit: sizes divisible by 2 and at least MIN_LEVEL_SIZE."""
    h, w = size
    n = 1
    while n < levels and h % 2 == 0 and w % 2 == 0 and min(h, w) // 2 >= MIN_LEVEL_SIZE:
        h, w, n = h // 2, w // 2, n + 1
    return n


def _charbonnier_tv(x: torch.Tensor) -> torch.Tensor:
    """``[B]`` the Charbonnier total variation of ``x [B, C, H, W]``, summed over pixels and
    channels."""
    dx = x[..., :, 1:] - x[..., :, :-1]
    dy = x[..., 1:, :] - x[..., :-1, :]
    eps2 = CHARBONNIER_EPS ** 2
    return ((dx * dx + eps2).sqrt() - CHARBONNIER_EPS).sum(dim=(1, 2, 3)) + \
        ((dy * dy + eps2).sqrt() - CHARBONNIER_EPS).sum(dim=(1, 2, 3))


@contextlib.contextmanager
def _one_torch_thread() -> Iterator[None]:
    """torch on one thread for the duration: the refinement's elementwise work is small, and a
    second torch thread contends with PoCL's for the cores (10 to 25 times slower per step on
    this 2-core machine, measured at 128 x 128)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(threads)


def _fit_inputs(svbrdf: torch.Tensor, photo: torch.Tensor, mask: torch.Tensor | None,
                pattern: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Detached float32 copies of the start maps, the photo (non-finite pixels zeroed) and the
    pattern, and the data mask: ``mask`` (all pixels if ``None``) less the non-finite pixels."""
    photo = photo.detach().float()
    mask = torch.ones_like(photo[:, :1], dtype=torch.bool) if mask is None else mask.bool()
    mask = mask & torch.isfinite(photo).all(dim=1, keepdim=True)
    return svbrdf.detach().float().contiguous(), torch.nan_to_num(photo), mask, pattern.detach().float()


def refine(svbrdf: torch.Tensor, photo: torch.Tensor, pattern: torch.Tensor, setup: CaptureSetup,
           options: RefineOptions | None = None, mask: torch.Tensor | None = None,
           progress: ProgressFunction | None = None) -> RefineResult:
    """Refine ``svbrdf [B, 10, H, W]`` (the network's maps: start and prior) so that its render
    under ``pattern [3, Hp, Wp]`` and ``setup`` matches ``photo [B, 3, H, W]`` (rectified, in
    the renderer's radiance units up to the unknown gains); ``mask [B, 1, H, W]`` marks the usable
    pixels (all when None). ``progress(step, steps, error)`` is called after every step. The whole
    sample at once; :func:`refine_tiled` refines it tile by tile."""
    with _one_torch_thread():
        return _refine(svbrdf, photo, pattern, setup, options or RefineOptions(), mask, progress)[0]


@dataclass
class _Blend:
    """A tile's part in the blended maps (``refine_tiled``): the maps rendered and fitted are
    ``weight x + rest`` (normals renormalised), ``x`` the tile's own maps, ``weight [1, 1, H, W]``
    its blending weights, ``rest [B, 10, H, W]`` the other tiles' weighted maps as they stand."""

    weight: torch.Tensor
    rest: torch.Tensor

    def half(self) -> _Blend:
        return _Blend(_area_half(self.weight), _area_half(self.rest))

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        m = self.weight * x + self.rest
        return torch.cat([torch.nn.functional.normalize(m[:, NORMAL], dim=1), m[:, 3:]], 1)


def _refine(svbrdf: torch.Tensor, photo: torch.Tensor, pattern: torch.Tensor, setup: CaptureSetup,
            options: RefineOptions, mask: torch.Tensor | None, progress: ProgressFunction | None,
            gain_context: GainSums | None = None, blend: _Blend | None = None) -> tuple[RefineResult, torch.Tensor]:
    """:func:`refine`, and the refined ``x`` (the result's maps unless ``blend``). For a tile of
    ``refine_tiled``: ``gain_context``, the gains' sums over the rest of the sample, so that the
    tile's gains are those of the whole sample; ``blend``, the blended maps the tile's ``x`` is part
    of (the maps rendered, fitted, held to the prior ``svbrdf`` and returned are ``blend(x)``;
    ``x`` starts at ``svbrdf``)."""
    if svbrdf.dim() != 4 or svbrdf.shape[1] != 10 or photo.shape != (svbrdf.shape[0], 3, *svbrdf.shape[2:]):
        raise ValueError(f"refine: expected svbrdf [B, 10, H, W] and photo [B, 3, H, W] of the same size, got "
                         f"{list(svbrdf.shape)} and {list(photo.shape)}")
    start_time = time.perf_counter()
    net, photo, mask, pattern = _fit_inputs(svbrdf, photo, mask, pattern)
    opts = options.render_options
    b = net.shape[0]
    blends = [blend]
    compose = (lambda x, level: x) if blend is None else (lambda x, level: blends[level](x))
    error_before = rerender_error(compose(net, 0), photo, pattern, setup, mask=mask, options=opts)
    gains = torch.ones(b, 3)
    if options.steps == 0:
        return RefineResult(compose(net, 0).clone(), torch.ones(b, 3), error_before, error_before.clone(), 0,
                            time.perf_counter() - start_time, "steps"), net.clone()

    # the pyramid of the problem: finest first
    n_levels = _levels(tuple(net.shape[2:]), options.levels)
    nets, photos, masks = [net], [photo], [mask]
    offsets = [torch.zeros_like(photo)]  # each level's render minus the start's averaged fine one
    with torch.no_grad():
        averaged = render(compose(net, 0), pattern, setup, options=opts)
        for level in range(1, n_levels):
            nets.append(_downsample_maps(nets[-1]))
            photos.append(_area_half(photos[-1]))
            masks.append(-torch.nn.functional.max_pool2d(-masks[-1].float(), 2) > 0.5)  # all four usable
            blends.append(None if blend is None else blends[-1].half())
            averaged = _area_half(averaged)
            offsets.append(render(compose(nets[-1], level), pattern, setup, options=opts) - averaged)
    free = options.free
    widths = dict(zip(MAPS, options.prior_sigma, strict=True))
    whitening = None if options.prior_whitening is None else torch.tensor(options.prior_whitening)
    bases = [MapParameters(n, free).pixel.detach() for n in nets]  # the network's parameters per level
    # steps per level: a quarter of the budget to each coarser level, the rest to the finest
    per_level = [options.steps // (4 if k else 1) for k in range(n_levels)]
    per_level[0] = options.steps - sum(per_level[1:])
    # each level's share of the time left after the set-up, as of the steps: a level its share cuts
    # short hands on to the next, so that a time-limited fit still reaches the full resolution. The
    # first Adam of a process imports torch._dynamo (5 s here): off the top, not out of a share.
    torch.optim.Adam([torch.zeros(1, requires_grad=True)])
    ready = time.perf_counter() - start_time
    deadlines = [None if options.time_limit is None else
                 ready + (options.time_limit - ready) * sum(per_level[k:]) / options.steps for k in range(n_levels)]
    correction = torch.zeros_like(bases[-1])
    losses: list[float] = []
    done, stopped, error = 0, "steps", float("nan")
    def objective(params: MapParameters, level: int, sigma: torch.Tensor, prior: dict) -> tuple:
        """(image, per-pixel data + prior [B, H, W], coherence [B]) of the current parameters."""
        maps = compose(params.maps(), level)
        if maps.requires_grad:  # a non-finite gradient (a degenerate view frame) drops that pixel's step
            maps.register_hook(lambda g: torch.nan_to_num(g, nan=0.0, posinf=0.0, neginf=0.0))
        image = render(maps, pattern, setup, options=opts) - offsets[level]
        if options.gains:  # the best gains for this image (no gradient through them)
            # a coarse level's pixel stands for 4^level fine ones: the rest of the sample counts as many
            context = None if gain_context is None else tuple(c / 4 ** level for c in gain_context)
            gains.copy_(_best_gains(image.detach(), photos[level], masks[level] / sigma ** 2, options.gain_sigma,
                                    context))
        image = _apply_gains(image, gains)
        data = (((image - photos[level]) / sigma) ** 2 * masks[level]).sum(1)
        enc = encoded_parts(maps)
        if whitening is None:
            delta = torch.cat([(enc[m] - prior[m]) / widths[m] for m in free], 1)
        else:
            delta = torch.einsum("dc,bchw->bdhw", whitening, torch.cat([enc[m] - prior[m] for m in free], 1))
        return image, data + (delta ** 2).sum(1), options.smoothness * _charbonnier_tv(delta)

    for level in range(n_levels - 1, -1, -1):
        params = MapParameters(nets[level], free)
        prior = {k: v.detach() for k, v in encoded_parts(nets[level]).items()}  # the network's maps
        sigma = (noise_sigma(photos[level]) * (options.image_sigma / NOISE_RELATIVE)).detach()
        if level == 0:
            # each pixel keeps the best parameters its own objective (data and prior) has seen,
            # starting from the network's: a pixel only changes where its fit improved
            with torch.no_grad():
                _, best_objective, _ = objective(params, 0, sigma, prior)
            best = params.pixel.detach().clone()
        with torch.no_grad():
            params.pixel.copy_(bases[level] + correction)
        adam = torch.optim.Adam([params.pixel], lr=options.lr, eps=ADAM_EPS)
        n_steps = per_level[level]
        for step in range(n_steps + (level == 0)):  # the finest level evaluates its last step's result
            cut = deadlines[level] is not None and time.perf_counter() - start_time >= deadlines[level]
            stopped = "time" if cut else stopped
            if cut and level:
                break
            last = step == n_steps or cut
            with torch.set_grad_enabled(not last):
                image, per_pixel, coherence = objective(params, level, sigma, prior)
            if level == 0:
                better = per_pixel.detach() < best_objective
                best = torch.where(better[:, None], params.pixel.detach(), best)
                best_objective = torch.where(better, per_pixel.detach(), best_objective)
            if last:
                break
            for group in adam.param_groups:
                group["lr"] = options.lr * 0.5 * (1 + math.cos(math.pi * step / n_steps))
            loss = per_pixel.sum(dim=(1, 2)) + coherence
            adam.zero_grad()
            loss.sum().backward()
            adam.step()
            done += 1
            losses.append(float(loss.detach().sum()))
            if progress is not None:
                error = float(_relative_error(image.detach(), photos[level], masks[level]).mean())
                progress(done, options.steps, error)
        correction = (best if level == 0 else params.pixel.detach()) - bases[level]
        if level:
            correction = torch.nn.functional.interpolate(correction, scale_factor=2, mode="bilinear",
                                                         align_corners=False)
    final = MapParameters(net, free)
    with torch.no_grad():
        final.pixel.copy_(bases[0] + correction)
        x = final.maps().detach().contiguous()
        maps = compose(x, 0).contiguous()
    if options.gains:  # those of the final maps
        with torch.no_grad():
            sigma = noise_sigma(photo) * (options.image_sigma / NOISE_RELATIVE)
            gains = _best_gains(render(maps, pattern, setup, options=opts), photo, mask / sigma ** 2,
                                options.gain_sigma, gain_context)
    error_after = rerender_error(maps, photo, pattern, setup, gains, mask, opts)
    return RefineResult(maps, gains, error_before, error_after, done, time.perf_counter() - start_time, stopped,
                        losses), x


@dataclass(frozen=True)
class _SampleWindow(CaptureSetup):
    """The capture seen from a square window of the sample, in a world frame moved by ``-centre``
    so that the window's centre is the origin: the renderer places a ``t x t`` map's texels on
    ``|x|, |y| <= s/2`` around the origin (kernels/ltc_render.cl load_block), so a tile renders at
    its true place when the camera and the screen move the other way and ``s`` is the tile's
    extent."""

    centre: tuple[float, float] = (0.0, 0.0)

    def camera_position(self) -> np.ndarray:
        return super().camera_position() - np.array([*self.centre, 0.0])

    def light_center(self) -> np.ndarray:  # light_corners() follows it
        return super().light_center() - np.array([*self.centre, 0.0])


def window_setup(setup: CaptureSetup, size: int, tile: Tile) -> CaptureSetup:
    """The capture geometry of the square ``tile`` of an ``size x size`` map of the sample
    (``setup.surface_points`` of the tile's texels, in a frame centred on the tile): its render
    is the tile's window of the whole sample's render."""
    if not (0 <= tile.top and 0 <= tile.left and tile.top + tile.size <= size and tile.left + tile.size <= size):
        raise ValueError(f"tile: window {tile.top, tile.left, tile.size} is outside the {size} x {size} map")
    pitch = setup.s / size
    centre = ((tile.left + tile.size / 2) * pitch - setup.s / 2, setup.s / 2 - (tile.top + tile.size / 2) * pitch)
    fields = {f.name: getattr(setup, f.name) for f in dataclasses.fields(CaptureSetup)}
    return _SampleWindow(**{**fields, "s": tile.size * pitch}, centre=centre)


TileProgressFunction = Callable[[int, int, float, int, int], None]  # (step, steps, tile's error, tile, tiles)


def refine_tiled(svbrdf: torch.Tensor, photo: torch.Tensor, pattern: torch.Tensor, setup: CaptureSetup,
                 tile: int, options: RefineOptions | None = None, mask: torch.Tensor | None = None,
                 progress: TileProgressFunction | None = None, overlap: int | None = None) -> RefineResult:
    """:func:`refine` of a square ``svbrdf [B, 10, S, S]`` tile by tile, on the tiles of
    ``reconstruct.inference.tile_layout(S, tile, overlap)`` (those the network's tiled prediction
    ran on), each rendered at its true place in the capture (:func:`window_setup`); the result is
    the tiles' maps blended with the same weights (normals renormalised).

    Each tile fits *the blended maps* in its window, ``weight x + rest`` (``x`` the tile's maps,
    ``rest`` the other tiles' weighted maps as they stand), under the whole sample's objective
    (data, prior on the blended maps, coherence inside the window), and the colour gains are the
    whole sample's (each tile's closed form adds the sums over the rest of the sample as it
    stands): block coordinate descent on the whole sample's objective, tile after tile in the
    layout's order, so what a tile fits is what is returned (fitting each tile alone and blending
    the results afterwards averaged different fits in the overlaps, three quarters of the pixels
    at a quarter's overlap, and lost most of the match there). The budget is the whole sample's:
    ``options.steps`` in all, split evenly across the tiles, and ``options.time_limit`` for all
    of them (each tile gets the time left over the tiles left). ``error_before`` and
    ``error_after`` are the whole sample's. ``progress(step, steps, error, tile, tiles)`` after
    every step, ``error`` that of the tile's window. An image no larger than ``tile`` is
    :func:`refine` itself."""
    options = options or RefineOptions()
    if svbrdf.dim() != 4 or svbrdf.shape[1] != 10 or svbrdf.shape[-2] != svbrdf.shape[-1]:
        raise ValueError(f"refine_tiled: expected a square svbrdf [B, 10, S, S], got {list(svbrdf.shape)}")
    layout = tile_layout(svbrdf.shape[-1], tile, overlap)
    if len(layout) == 1:
        whole = (lambda done, total, error: progress(done, total, error, 1, 1)) if progress else None
        return refine(svbrdf, photo, pattern, setup, options, mask, whole)
    with _one_torch_thread():
        return _refine_tiled(svbrdf, photo, pattern, setup, layout, options, mask, progress)


def _refine_tiled(svbrdf: torch.Tensor, photo: torch.Tensor, pattern: torch.Tensor, setup: CaptureSetup,
                  layout: list[Tile], options: RefineOptions, mask: torch.Tensor | None,
                  progress: TileProgressFunction | None) -> RefineResult:
    if photo.shape != (svbrdf.shape[0], 3, *svbrdf.shape[2:]):
        raise ValueError(f"refine: expected svbrdf [B, 10, H, W] and photo [B, 3, H, W] of the same size, got "
                         f"{list(svbrdf.shape)} and {list(photo.shape)}")
    start_time = time.perf_counter()
    size = svbrdf.shape[-1]
    net, photo, mask, pattern = _fit_inputs(svbrdf, photo, mask, pattern)
    opts = options.render_options
    b = net.shape[0]
    with torch.no_grad():
        current = render(net, pattern, setup, options=opts)  # the blended maps' render as they stand
    error_before = _relative_error(current, photo, mask)
    if options.steps == 0:
        return RefineResult(net.clone(), torch.ones(b, 3), error_before, error_before.clone(), 0,
                            time.perf_counter() - start_time, "steps", tiles=len(layout))
    # the one-time costs now (the backward's kernels are built, torch.optim's first Adam imports
    # torch._dynamo: 5 s here), so that the first tile's share of the time is not spent on them
    corner = net[..., :1, :1].clone().requires_grad_(True)
    render(corner, pattern, setup, options=opts).sum().backward()
    torch.optim.Adam([corner])
    weight = mask / (noise_sigma(photo) * (options.image_sigma / NOISE_RELATIVE)) ** 2
    n = len(layout)
    shares = [options.steps // n + (k < options.steps % n) for k in range(n)]
    blended = net.double()  # sum of weight x over the tiles, x = the network's maps until refined
    parts = [net[..., rows, cols] for rows, cols in (t.window for t in layout)]  # each tile's x
    done, stopped, losses = 0, "steps", []
    for k, t in enumerate(layout):
        rows, cols = t.window
        left = None if options.time_limit is None else options.time_limit - (time.perf_counter() - start_time)
        if shares[k] == 0 or (left is not None and left <= 0):
            stopped = "time" if shares[k] else stopped
            continue
        context = None
        if options.gains:
            outside = torch.ones(size, size)
            outside[rows, cols] = 0
            context = _gain_sums(current, photo, weight * outside)
        own = net[..., rows, cols]
        part = _Blend(t.weight.float()[None, None], (blended[..., rows, cols] - t.weight * own.double()).float())
        tile_options = dataclasses.replace(options, steps=shares[k],
                                           time_limit=None if left is None else left / (n - k))
        tile_progress = None if progress is None else \
            (lambda step, _, error, k=k, offset=done: progress(offset + step, options.steps, error, k + 1, n))
        window = window_setup(setup, size, t)
        result, x = _refine(own.contiguous(), photo[..., rows, cols], pattern, window, tile_options,
                            mask[..., rows, cols], tile_progress, context, part)
        done += result.steps
        losses += result.losses
        stopped = "time" if result.stopped == "time" else stopped
        blended[..., rows, cols] += t.weight * (x.double() - own.double())
        parts[k] = x
        with torch.no_grad():  # each pixel's render is its own maps': the window's is the whole's there
            current[..., rows, cols] = render(result.svbrdf, pattern, window, options=opts)
    final = TileBlend(size)  # the inference's blend of the tiles' maps
    for t, x in zip(layout, parts, strict=True):
        final.add(t, x)
    out = final.result(torch.float32)
    out[:, NORMAL] = torch.nn.functional.normalize(out[:, NORMAL], dim=1)
    out = out.contiguous()
    with torch.no_grad():
        image = render(out, pattern, setup, options=opts)
    gains = _best_gains(image, photo, weight, options.gain_sigma) if options.gains else torch.ones(b, 3)
    error_after = _relative_error(_apply_gains(image, gains), photo, mask)
    return RefineResult(out, gains, error_before, error_after, done, time.perf_counter() - start_time, stopped,
                        losses, tiles=n)


__all__ = ["RefineOptions", "RefineResult", "refine", "refine_tiled", "window_setup", "rerender_error", "clip_mask",
           "prior_whitening", "REFINE_STEPS", "TIME_LIMIT_S", "WHOLE_MAX_PIXELS"]
