"""Joint training of the reconstruction network and the light pattern (the paper's Eq. 3).

Each step renders ground-truth SVBRDFs under the current pattern with the online renderer
(``ltcrender.render``), predicts maps from the images, and updates the network by Eq. 7
(``lambda_pix`` L1 + ``lambda_cadv`` conditional WGAN-GP) and the pattern by the renderer's
backward pass. Everything random is drawn from (seed, step), so a resumed run repeats the
uninterrupted one exactly. Runs under ``torchrun`` with DistributedDataParallel (gloo on CPU),
the pattern a parameter shared by all ranks. The settings are :mod:`reconstruct.train_config`'s
``TrainConfig`` (re-exported here), the run's logs :mod:`reconstruct.run_log`'s ``RunLog``.

Throughput options (off by default; none changes what is computed, only how):
``channels_last`` keeps the network's weights and activations in NHWC memory (the layer norms
then normalise a contiguous last axis and the convolutions skip their layout conversions);
``compile`` runs the network's training forward through ``torch.compile`` (the first step then
takes minutes; validation stays eager); ``workers = N`` (also spelt ``data_workers``) makes the
next batches' materials in N ``torch.utils.data`` worker processes while the current step runs
(``reconstruct.data_loading``). A batch is the pure function :func:`batch_materials` of (config,
step, rank), so the worker path gives bitwise the batches of the in-process one and a resumed run
stays exact.

Crops (``crop = N``, off by default): the materials are made and rendered whole at ``size`` and the
network trains on one ``N x N`` window of each, with the positions of its pixels in the whole
render (:mod:`reconstruct.crops`); its channel attention pools over ``N x N`` boxes
(``attention_window``), so that on a whole sample at validation and test it sees the statistics it
trained on.

Exact renders (``exact_fraction = F``, ``exact_pool = "FOLDER"``; off by default): the first
``round(F * batch)`` samples of each batch are training materials of a pool ``svbrdf-exact-pool``
made, with their *exact* renders under this run's pattern (:mod:`reconstruct.exact_pool`), instead
of being rendered online; which ones is a pure function of (seed, step, rank, the pool's size), so a
resume against the same pool repeats the run. The pool is loaded at the first step (after a
resume's pattern is in place) and refused if it was made under another pattern, setup, size or
generator mix; the pattern must not change (``pattern_lr = 0`` or a fixed pattern), nor the setup
(no ``perturb``). ``exact_mix = P`` joins each pooled sample, with probability P, to a second pool
material by a random mask, maps and exact images alike (still exact: the exact render is per
texel; exact_pool.pool_mixes, also a pure function of seed, step and rank). ``exact_recolour = P``
gives a pooled sample, with probability P, new albedos (a metal or a dielectric, colours along the
old diffuse's tone) over its normals and roughness, with the exact image composed from the pool's
parts (``ltcrender.exact.render_exact_parts``' form; samples without parts keep theirs). The noise and the
losses treat pooled samples as any other. ``val_exact = true``
validates on the validation materials' exact renders as well (rendered once into the run folder,
``validation_exact.csv``): the online inputs' validation cannot see what the pool is for. ``val_holdout
= "FOLDER"`` validates on an exact pool no run trains on as well (``validation_holdout.csv``): the
pool's own materials are learned by heart, so generalisation on the training distribution with
exact inputs shows there.

The render gap (``render_gap = "FILE"``, off by default): every online render is corrected towards
the exact renderer's by a model fitted to an exact pool's pairs (``svbrdf-fit-gap``,
:mod:`reconstruct.render_gap`), so that the samples the pool cannot supply look like exact renders
too. The model is loaded at the first online render and refused if fitted under another pattern or
setup; as with the pool, the pattern and the setup must not change.

Devices: ``device = "auto" | "cpu" | "cuda" | "cuda:N"`` places the network, the critic, the
losses and the pattern's logits (``auto``: CUDA where available, else the CPU; under torchrun plain
``cuda`` is the rank's ``LOCAL_RANK`` GPU). The materials are made on the host and the OpenCL
renderer runs on the host (PoCL, or the device ``LTCRENDER_DEVICE`` picks); ``reconstruct.staging``
moves the maps and pattern to it and the image back, once each way per step, counted as
``"staging"`` in :func:`timing_split`. On the CPU nothing is copied: ``device = "cpu"`` is bitwise
the run it was before devices existed. Checkpoints hold CPU tensors and load on any device; a
resume is exact on the device that wrote the checkpoint (another device's arithmetic differs in
the last bits). Distributed runs use NCCL on CUDA and gloo on the CPU.

The renderer (``renderer``): ``"opencl"`` (the default) is the OpenCL op above, on the host's
OpenCL device, which is PoCL or the one ``LTCRENDER_DEVICE`` names (a GPU's own OpenCL driver
among them), staged from a CUDA device. ``"oracle"`` is the torch oracle
(``ltcrender.torch_ltc.render_torch``, the same maths, tested against the kernels) on the training
device itself: the maps cross to it once (``"staging"``), the pattern stays where it is, the image
is made there, and autograd gives the pattern's gradient. Training and validation renders follow
the setting; the rendering loss (``render_loss_weight``) keeps the OpenCL op, staged, because the
oracle's gradient to the maps is infinite at normal incidence (``losses.render_for_loss``). The
point light has no oracle (refused). ``timing_split``'s ``"render"`` is the forward render (on CUDA
the oracle's queued work is waited for there, so it is not charged to the next phase); the
renderer's backward runs inside ``"network"``'s ``backward()`` on either path.

``amp = true`` runs the reconstruction network's forward passes under bf16 autocast on CUDA; its
prediction is cast back to float32 before the losses, and the critic, the losses, the renderer and
the pattern's logits stay float32. On the CPU ``amp`` is refused (an InputError): no gain there has
been measured. Off by default.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import math
import os
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
import torch.distributed as dist

from ltcrender.geometry import CaptureSetup
from ltcrender.torch_ltc import render_torch
from svbrdf_base.errors import InputError
from svbrdf_base.fileio import output_folder

from . import losses, patterns, procedural
from .crops import crop_positions, crop_windows, take_crops
from .data_loading import BatchLoader, BatchSpec, batch_materials, batch_seeds
from .exact_pool import load_pool, mixed_parts, mixed_samples, pool_indices, pool_mixes, recolour, render_material
from .metrics import map_rmse
from .model import CHECKPOINT_FORMAT, ReconstructionModel, safe_load, safe_save
from .network import PatchCritic, SVBRDFNet
from .render_gap import capture_key, load_render_gap, probe_images
from .run_log import CSV_FIELDS, VALIDATION_FIELDS, RunLog
from .staging import Staging, resolve_device

# The config and its TOML file live in train_config; importable from here as before.
from .train_config import CONFIG_ALIASES, LR_SCHEDULES, RENDERERS, TrainConfig, load_config


def lr_factor(config: TrainConfig, step: int) -> float:
    """Multiplier of every base learning rate for the step that follows ``step`` steps: 1, or
    with ``lr_schedule = "cosine"`` a half cosine from 1 at ``lr_decay_from`` to 0 at ``steps``
    (a function of the step alone, so a resumed run follows the same schedule). With ``lr_min`` > 0
    the cosine ends at ``lr_min / lr`` instead of 0 (NAFNet's ``eta_min``), for every learning rate."""
    if config.lr_schedule == "constant" or step < config.lr_decay_from:
        return 1.0
    t = min(1.0, (step - config.lr_decay_from) / (config.steps - config.lr_decay_from))
    floor = config.lr_min / config.lr
    return floor + (1.0 - floor) * (0.5 * (1.0 + math.cos(math.pi * t)))


class PatternParameter(torch.nn.Module):
    """The learnable ``[3, size, size]`` pattern, ``sigmoid(logits)`` or its centred form
    (``patterns``), at the start uniform grey 0.5 or the RGB ramp (``patterns.start_logits``);
    with ``grid`` > 0 the logits are a ``grid x grid`` array upsampled bilinearly to ``size``
    (``patterns.upsample_logits``)."""

    def __init__(self, size: int, parametrization: str = "sigmoid", grid: int = 0, start: str = "grey") -> None:
        super().__init__()
        self.size = size
        self.parametrization = parametrization
        cells = grid or size
        self.logits = torch.nn.Parameter(patterns.start_logits(start, cells, parametrization))

    def forward(self) -> torch.Tensor:
        logits = patterns.upsample_logits(self.logits, self.size)
        return patterns.pattern_from_logits(logits, self.parametrization)


def _world() -> tuple[int, int]:
    if dist.is_available() and dist.is_initialized():
        return dist.get_rank(), dist.get_world_size()
    return 0, 1


class Trainer:
    """One run: models, optimisers, data, checkpoints and logs."""

    def __init__(self, config: TrainConfig) -> None:
        config.validate()  # the one check, also for a config built in Python rather than loaded
        self.config = config
        self.rank, self.world = _world()
        if config.batch % self.world:
            raise InputError(f"config: batch {config.batch} is not divisible by the {self.world} ranks")
        self.out = Path(config.out)
        self.setup = config.capture_setup()
        self.device = resolve_device(config.device, int(os.environ.get("LOCAL_RANK", "0")))
        if config.amp and self.device.type != "cuda":
            raise InputError(f"config: amp (bf16 autocast) needs a CUDA device, this run is on {self.device}")
        if self.device.type == "cuda":
            torch.cuda.set_device(self.device)
        self.staging = Staging(self.device)
        self.oracle = config.renderer == "oracle"
        torch.manual_seed(config.seed)  # initial weights: the same on every rank (drawn on the CPU)
        self.net = SVBRDFNet(**config.network_config())
        self.memory_format = torch.channels_last if config.channels_last else torch.contiguous_format
        self.net.to(device=self.device, memory_format=self.memory_format)
        self.critic = PatchCritic().to(self.device) if config.critic and config.adversarial_weight > 0 else None
        self.learned = config.pattern == "learned"
        self.pattern_module = (PatternParameter(config.pattern_size, config.pattern_parametrization,
                                                config.pattern_grid, config.pattern_start).to(self.device)
                               if self.learned else None)
        self.pattern_trained = self.learned and config.pattern_lr > 0
        if self.learned and not self.pattern_trained:  # held: no gradient is computed for it, none applied
            self.pattern_module.logits.requires_grad_(False)
        if config.pattern.startswith("picked:"):
            self.fixed = patterns.read_pattern(config.pattern.split(":", 1)[1], config.pattern_size)
        elif not self.learned:
            self.fixed = patterns.fixed_pattern(config.pattern, config.pattern_size)
        self.net_ddp, self.critic_ddp, self.pattern_ddp = self.net, self.critic, self.pattern_module
        if self.world > 1:
            from torch.nn.parallel import DistributedDataParallel as DDP

            ids = [self.device.index] if self.device.type == "cuda" else None
            self.net_ddp = DDP(self.net, device_ids=ids)
            self.critic_ddp = DDP(self.critic, device_ids=ids) if self.critic else None
            # DDP refuses a module with nothing to train: a held pattern stays unwrapped
            self.pattern_ddp = DDP(self.pattern_module, device_ids=ids) if self.pattern_trained else self.pattern_module
        self.net_train = torch.compile(self.net_ddp) if config.compile else self.net_ddp
        # the weights validated and exported with `ema` > 0 (average_weights)
        self.ema_net = copy.deepcopy(self.net).requires_grad_(False) if config.ema else None
        self.batches = BatchSpec(config.data, config.size, config.seed, config.batch, self.rank, self.world,
                                 config.families)
        self.loader = None  # the data workers' BatchLoader, started by the first batch
        self.opt_net = torch.optim.Adam(self.net.parameters(), lr=config.lr, betas=(0.9, 0.9))
        self.opt_pattern = (torch.optim.Adam(self.pattern_module.parameters(), lr=config.pattern_lr)
                            if self.learned else None)
        self.opt_critic = (torch.optim.Adam(self.critic.parameters(), lr=config.critic_lr, betas=(0.5, 0.9))
                           if self.critic else None)
        self.step = 0
        self.timing = {"data": 0.0, "render": 0.0, "staging": 0.0, "network": 0.0, "critic": 0.0}
        self.val_images = None
        self.exact_pool = None  # exact_pool.ExactPool, loaded by the first step (after a resume's pattern)
        self.gap_model = None  # render_gap.RenderGapModel, loaded by the first online render
        self.val_exact_images = None  # validate_exact's inputs, made or loaded by its first call
        self.holdout = None  # validate_holdout's (images, maps), loaded by its first call

    # ----------------------------------------------------------------- pieces
    def pattern(self) -> torch.Tensor:
        return self.pattern_ddp() if self.learned else self.fixed

    def current_pattern(self) -> torch.Tensor:
        """The pattern now, a CPU tensor whatever the device."""
        with torch.no_grad():
            return self.pattern_module().detach().cpu().clone() if self.learned else self.fixed.clone()

    def batch_materials(self, step: int) -> torch.Tensor:
        """The host materials of ``step`` (:func:`batch_materials`), from the data workers if any."""
        if not self.config.workers:
            return self.batches.materials(step)
        if self.loader is None:
            self.loader = BatchLoader(self.batches, self.config.steps, self.config.workers,
                                      pin_memory=self.device.type == "cuda")
        return self.loader.get(step)

    def close(self) -> None:
        """Stop the data workers, if any (a later step starts them again)."""
        if self.loader is not None:
            self.loader.close()
            self.loader = None

    def net_input(self, image: torch.Tensor) -> torch.Tensor:
        return image.contiguous(memory_format=self.memory_format)

    def step_setup(self, step: int) -> CaptureSetup:
        c = self.config
        if not c.perturb:
            return self.setup
        rng = np.random.default_rng((c.seed, step, 7))
        s = self.setup
        return dataclasses.replace(
            s, light_shift=tuple(rng.normal(0, c.perturb_shift * s.l, 2)),
            light_tilt=tuple(np.clip(rng.normal(0, c.perturb_tilt, 2), -0.5, 0.5)),
            intensity=float(s.intensity * max(0.2, 1 + rng.normal(0, c.perturb_intensity))))

    def render(self, maps: torch.Tensor, pattern: torch.Tensor, setup: CaptureSetup) -> torch.Tensor:
        """The capture of ``maps`` under ``pattern`` (either on the device or the host). OpenCL: on
        the host, the pattern crossing to the renderer through ``self.staging`` (a no-op on the CPU).
        Oracle: ``render_torch`` on the training device, host maps crossing through ``self.staging``
        and the pattern moved there as it is (a learned one is there already)."""
        if not self.oracle:
            return patterns.render_under(maps, self.staging.to_host(pattern), setup, self.config.pattern)
        if maps.device != self.device:
            maps = self.staging.to_device(maps)
        image = render_torch(maps, pattern.to(self.device), setup)
        if self.device.type == "cuda":  # the queued GPU work counts as the render (timing_split)
            torch.cuda.synchronize(self.device)
        return image

    def render_online(self, maps: torch.Tensor, pattern: torch.Tensor, setup: CaptureSetup) -> torch.Tensor:
        """:meth:`render`, or with ``render_gap`` the LTC render corrected towards the exact one by the
        gap model (loaded and checked against this run's capture on the first call, once: the pattern
        and the setup are held, so the image carries no gradient to the pattern either)."""
        if not self.config.render_gap:
            return self.render(maps, pattern, setup)
        if self.gap_model is None:
            self.gap_model = load_render_gap(self.config.render_gap)
            if self.gap_model.capture != capture_key(self.current_pattern(), self.setup):
                raise InputError(f"render_gap {self.config.render_gap}: fitted under another pattern or setup")
        with torch.no_grad():
            return self.gap_model.correct(maps, probe_images(maps, self.staging.to_host(pattern), setup))

    def autocast(self):
        """bf16 autocast around the network's forward when ``amp`` is on (CUDA only), else nothing."""
        if not self.config.amp:
            return contextlib.nullcontext()
        return torch.autocast(device_type="cuda", dtype=torch.bfloat16)

    def add_noise(self, image: torch.Tensor, step: int) -> torch.Tensor:
        if not self.config.noise:
            return image
        g = torch.Generator().manual_seed(hash((self.config.seed, step, self.rank, 11)) & 0x7FFFFFFF)
        noise = torch.randn(image.shape, generator=g).to(image.device)  # drawn on the host on either renderer
        return (image * (1 + self.config.noise * noise)).clamp_min(0)

    def pool_indices(self, step: int, batch: int) -> torch.Tensor:
        """The exact pool's materials that stand for the first samples of ``step``'s batch (none
        without ``exact_fraction``)."""
        c = self.config
        if not c.exact_fraction:
            return torch.zeros(0, dtype=torch.long)
        if self.exact_pool is None:
            # read lazily: a batch's files a step, so that pools of thousands of materials fit in memory
            self.exact_pool = load_pool(c.exact_pool, self.current_pattern(), self.setup, c.size, c.families,
                                        with_parts=c.exact_recolour > 0, lazy=True)
        return pool_indices(c.seed, step, self.rank, batch, c.exact_fraction, len(self.exact_pool))

    def pool_samples(self, step: int, pooled: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(maps, exact images)`` of the pool materials ``pooled`` at ``step``, mixed in pairs by
        ``exact_mix`` (exact_pool.pool_mixes), then given new albedos by ``exact_recolour`` where the
        pool holds their parts (exact_pool.recolour)."""
        c, pool = self.config, self.exact_pool
        if not (c.exact_mix or c.exact_recolour):
            return pool.maps[pooled], pool.images[pooled]
        if c.exact_mix:
            partners, masks = pool_mixes(c.seed, step, self.rank, pooled, len(pool), c.size, c.exact_mix)
            maps, images = mixed_samples(pool, pooled, partners, masks)
        else:  # what pool_mixes gives at probability 0, without drawing its masks
            partners, masks = pooled, torch.zeros(len(pooled), 1, c.size, c.size, dtype=torch.bool)
            maps, images = pool.maps[pooled], pool.images[pooled]
        if c.exact_recolour:
            parts, has = mixed_parts(pool, pooled, partners, masks)
            new_maps, new_images, picked = recolour(c.seed, step, self.rank, maps, parts, has, c.exact_recolour)
            maps = torch.where(picked[:, None, None, None], new_maps, maps)
            images = torch.where(picked[:, None, None, None], new_images, images)
        return maps, images

    def set_learning_rates(self, step: int) -> None:
        factor = lr_factor(self.config, step)
        for opt, base in ((self.opt_net, self.config.lr), (self.opt_pattern, self.config.pattern_lr),
                          (self.opt_critic, self.config.critic_lr)):
            for group in opt.param_groups if opt else ():
                group["lr"] = base * factor

    # ----------------------------------------------------------------- one step
    def train_step(self) -> dict[str, float]:
        c = self.config
        step = self.step
        t0 = time.perf_counter()
        self.set_learning_rates(step)
        host_maps = self.batch_materials(step)
        t1 = time.perf_counter()
        staged = self.staging.seconds
        pattern = self.pattern()
        pooled = self.pool_indices(step, len(host_maps))
        n_pool = len(pooled)
        if n_pool:  # the batch's first samples: pool materials with their exact renders
            pool_maps, exact = self.pool_samples(step, pooled)
            host_maps = torch.cat([pool_maps, host_maps[n_pool:]])
        # the oracle renders on the device, so its maps cross first; the OpenCL op renders host maps
        maps = self.staging.to_device(host_maps) if self.oracle else None
        rendered = (self.render_online((host_maps if maps is None else maps)[n_pool:], pattern, self.step_setup(step))
                    if n_pool < len(host_maps) else None)
        if n_pool:
            rendered = exact if rendered is None else torch.cat([exact.to(rendered.device), rendered])
        # noise where the image is made, so that it crosses to the device once at most
        image = self.add_noise(rendered, step)
        positions = None
        if c.crop:  # whole renders, then one window of each (reconstruct/crops.py)
            windows = crop_windows(c.seed, step, self.rank, len(host_maps), c.size, c.crop)
            image, host_maps = take_crops(image, windows, c.crop), take_crops(host_maps, windows, c.crop)
            maps = None if maps is None else take_crops(maps, windows, c.crop)
            positions = self.staging.to_device(crop_positions(windows, c.size, c.crop))
        image = self.staging.to_device(image)  # the oracle's image is there already
        maps = self.staging.to_device(host_maps) if maps is None else maps
        t2 = time.perf_counter()
        staged_render = self.staging.seconds - staged
        logs = {"critic": 0.0}
        if self.critic is not None:
            with torch.no_grad(), self.autocast():
                fake = self.net(image.detach(), positions).float()
            g = torch.Generator(device=self.device).manual_seed(hash((c.seed, step, self.rank, 3)) & 0x7FFFFFFF)
            loss_c = losses.critic_loss(self.critic_ddp, image.detach(), maps, fake, generator=g)
            self.opt_critic.zero_grad(set_to_none=True)
            loss_c.backward()
            self.opt_critic.step()
            logs["critic"] = loss_c.item()
        t3 = time.perf_counter()
        staged = self.staging.seconds
        with self.autocast():
            pred = self.net_train(self.net_input(image), positions)
        pred = pred.float()  # the losses in float32 (a no-op without amp)
        if self.critic is not None:
            for p in self.critic.parameters():
                p.requires_grad_(False)
        total, terms = losses.generator_loss(self.critic_ddp, image, pred, maps, c.pixel_weight,
                                             c.adversarial_weight if self.critic is not None else 0.0,
                                             c.normal_loss, c.loss_balance, c.map_loss)
        if c.render_loss_weight:
            rendering = losses.rendering_loss(pred, host_maps, pattern, self.step_setup(step), self.net.input_scale,
                                              staging=self.staging)
            total = total + c.render_loss_weight * rendering
            terms["render"] = rendering.item()
            terms["total"] = total.item()
        if c.relight_loss_weight:
            setup = self.step_setup(step)  # lights a pure function of (seed, step, rank): resume stays exact
            lights = losses.random_point_lights(np.random.default_rng((c.seed, step, self.rank, 13)), len(pred),
                                                c.relight_lights, setup)
            relighting = losses.relight_loss(pred, maps, *lights, setup, self.net.input_scale)
            total = total + c.relight_loss_weight * relighting
            terms["relight"] = relighting.item()
            terms["total"] = total.item()
        self.opt_net.zero_grad(set_to_none=True)
        if self.opt_pattern:
            self.opt_pattern.zero_grad(set_to_none=True)
        total.backward()
        if self.critic is not None:
            for p in self.critic.parameters():
                p.requires_grad_(True)
        self.opt_net.step()
        self.average_weights()
        if self.opt_pattern:  # a held pattern has no gradient: Adam leaves it and its moments as they are
            self.opt_pattern.step()
        t4 = time.perf_counter()
        staged_network = self.staging.seconds - staged  # the gradients' way back, and the rendering loss's
        self.timing["data"] += t1 - t0
        self.timing["render"] += t2 - t1 - staged_render
        self.timing["staging"] += staged_render + staged_network
        self.timing["critic"] += t3 - t2
        self.timing["network"] += t4 - t3 - staged_network
        self.step += 1
        return {"step": self.step, "loss": terms["total"], "pixel": terms["pixel"],
                "adversarial": terms.get("adversarial", 0.0), "critic": logs["critic"],
                "render": terms.get("render", 0.0), "relight": terms.get("relight", 0.0)}

    @torch.no_grad()
    def average_weights(self) -> None:
        """With ``ema`` > 0: ``ema_net = ema * ema_net + (1 - ema) * net``, weights and buffers."""
        if self.ema_net is None:
            return
        averaged = [*self.ema_net.parameters(), *self.ema_net.buffers()]
        current = [*self.net.parameters(), *self.net.buffers()]
        torch._foreach_lerp_(averaged, current, 1.0 - self.config.ema)

    def shipped_net(self) -> SVBRDFNet:
        """The network validated and exported: the weights' average with ``ema`` > 0, else the net."""
        return self.net if self.ema_net is None else self.ema_net

    # ----------------------------------------------------------------- validation
    @torch.no_grad()
    def validate(self) -> dict[str, float]:
        c = self.config
        if self.val_images is None:
            seeds = procedural.test_seeds(c.val_count)
            self.val_maps = procedural.generate_batch(seeds, c.size)
        image = self.render(self.val_maps, self.current_pattern(), self.setup)
        self.val_images = image.cpu()  # the oracle's are on the device
        return self._validation_rmse(image)

    def _validation_rmse(self, images: torch.Tensor, maps: torch.Tensor | None = None) -> dict[str, float]:
        """Map RMSE of the shipped network's maps from ``images`` of ``maps`` (default: the
        validation materials)."""
        preds = []
        for i in range(0, len(images), 8):
            with self.autocast():
                preds.append(self.shipped_net()(self.net_input(self.staging.to_device(images[i:i + 8]))).float().cpu())
        return map_rmse(torch.cat(preds), self.val_maps if maps is None else maps)

    @torch.no_grad()
    def validate_holdout(self) -> dict[str, float]:
        """Map RMSE on the first ``val_holdout_count`` materials of the held-apart exact pool
        ``val_holdout`` (checked against this run's capture as any pool), from their exact images."""
        c = self.config
        if self.holdout is None:
            pool = load_pool(c.val_holdout, self.current_pattern(), self.setup, c.size, c.families, with_parts=False,
                             lazy=True)
            index = list(range(min(c.val_holdout_count, len(pool))))
            self.holdout = (pool.images[index], pool.maps[index])
        return self._validation_rmse(*self.holdout)

    @torch.no_grad()
    def validate_exact(self) -> dict[str, float]:
        """:meth:`validate` on the validation materials' exact renders (``val_exact``), made once
        (``exact_pool.render_material``) into ``validation_exact_inputs.pt`` in the run folder and
        reused while the pattern, setup and materials are the same. Runs after :meth:`validate`,
        whose materials it takes."""
        if self.val_exact_images is None:
            maps, pattern = self.val_maps, self.current_pattern()
            key = {"pattern": pattern, "setup": self.setup.to_dict(), "maps": maps}
            path = self.out / "validation_exact_inputs.pt"
            cached = torch.load(path, weights_only=True) if path.exists() else None
            if cached is not None and cached["setup"] == key["setup"] and all(
                    torch.equal(cached[k], key[k]) for k in ("pattern", "maps")):
                self.val_exact_images = cached["images"]
            else:
                self.val_exact_images = torch.cat([render_material(maps[k:k + 1], pattern, self.setup)
                                                   for k in range(len(maps))])
                if self.rank == 0:
                    safe_save({**key, "images": self.val_exact_images}, path)
        return self._validation_rmse(self.val_exact_images)

    # ----------------------------------------------------------------- checkpoints
    def state(self) -> dict:
        """Everything a resume needs, as CPU tensors (so the file loads on any device)."""
        return _on_cpu({
            "format": CHECKPOINT_FORMAT, "step": self.step, "config": dataclasses.asdict(self.config),
            "net_config": self.net.config(), "net": self.net.state_dict(), "opt_net": self.opt_net.state_dict(),
            "ema_net": self.ema_net.state_dict() if self.ema_net is not None else {},
            "critic": self.critic.state_dict() if self.critic else {},
            "opt_critic": self.opt_critic.state_dict() if self.critic else {},
            "pattern_logits": self.pattern_module.logits.detach().clone() if self.learned else torch.empty(0),
            "opt_pattern": self.opt_pattern.state_dict() if self.opt_pattern else {},
            "pattern": self.current_pattern(), "setup": self.setup.to_dict(),
        })

    def save_checkpoint(self) -> None:
        if self.rank != 0:
            return
        self.out.mkdir(parents=True, exist_ok=True)
        safe_save(self.state(), self.out / "checkpoint.pt")
        self.export_model(self.out / "model.pt")
        from .encoding import linear_to_srgb
        from .imageio import write_exr, write_png

        pattern = self.current_pattern()
        write_png(self.out / "pattern.png", linear_to_srgb(pattern).permute(1, 2, 0).numpy(), bits=8)
        write_exr(self.out / "pattern.exr", {n: pattern[i].numpy() for i, n in enumerate("RGB")},
                  {"svbrdf_step": str(self.step)})

    def export_model(self, path: str | os.PathLike) -> None:
        info = {"steps": self.step, "pattern_kind": self.config.pattern, "size": self.config.size}
        if self.ema_net is not None:
            info["ema"] = self.config.ema
        shipped = self.shipped_net()
        net = shipped if self.device.type == "cpu" else copy.deepcopy(shipped).cpu()
        ReconstructionModel(net, self.current_pattern(), self.setup, info).save(path)
        self.net.train()

    def load_checkpoint(self, path: str | os.PathLike) -> None:
        data = safe_load(path, CHECKPOINT_FORMAT)
        try:
            self.net.load_state_dict(data["net"])
            self.opt_net.load_state_dict(data["opt_net"])
            if self.ema_net is not None:  # a checkpoint without one (ema switched on at a resume) starts it here
                self.ema_net.load_state_dict(data.get("ema_net") or data["net"])
            if self.critic:
                self.critic.load_state_dict(data["critic"])
                self.opt_critic.load_state_dict(data["opt_critic"])
            if self.learned:
                with torch.no_grad():
                    self.pattern_module.logits.copy_(data["pattern_logits"])
                self.opt_pattern.load_state_dict(data["opt_pattern"])
            self.step = int(data["step"])
        except (KeyError, RuntimeError, ValueError, TypeError) as exc:
            detail = str(exc).strip().splitlines()[0][:160]
            raise InputError(f"{path}: checkpoint does not match this configuration ({detail})") from None


def _on_cpu(value):
    """``value`` with every tensor in it (nested dicts, lists, tuples) moved to the CPU."""
    if isinstance(value, torch.Tensor):
        return value.detach().cpu()
    if isinstance(value, dict):
        return {k: _on_cpu(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return type(value)(_on_cpu(v) for v in value)
    return value


def process_group_backend(device: torch.device) -> str:
    """The torch.distributed backend of a run on ``device``: NCCL on CUDA, gloo on the CPU."""
    return "nccl" if device.type == "cuda" else "gloo"


def train(config: TrainConfig, resume: bool = False,
          progress: Callable[[int, int, dict], None] | None = None,
          time_limit: float | None = None) -> Trainer:
    """Run (or resume) a training run; returns the trainer at the end.

    ``time_limit`` (seconds of this call, None: no limit) stops the run early, after the step that
    passes it: that step is validated and checkpointed, so that runs compared at equal wall clock
    each end on a scored, resumable step. The run is not finished (``trainer.step < config.steps``).
    """
    if time_limit is not None and time_limit <= 0:
        raise InputError(f"time limit must be positive, got {time_limit!r}")
    if config.threads:
        torch.set_num_threads(config.threads)
    if "WORLD_SIZE" in os.environ and int(os.environ["WORLD_SIZE"]) > 1 and not dist.is_initialized():
        device = resolve_device(config.device, int(os.environ.get("LOCAL_RANK", "0")))
        if device.type == "cuda":
            torch.cuda.set_device(device)  # before NCCL starts, so that no rank claims another's GPU
        dist.init_process_group(process_group_backend(device))
    trainer = Trainer(config)
    out = trainer.out
    if trainer.rank == 0:
        output_folder(out)
    checkpoint = out / "checkpoint.pt"
    if resume and checkpoint.exists():
        trainer.load_checkpoint(checkpoint)
    # after the checkpoint loaded: a resume refused for a config that does not match it leaves the
    # run's config.toml and logs as they were
    log = RunLog(out, config.to_toml(), trainer.step, resume) if trainer.rank == 0 else None
    try:
        _loop(trainer, config, log, progress, time_limit)
    finally:
        trainer.close()
        if log is not None:
            log.close()
    return trainer


def _loop(trainer: Trainer, config: TrainConfig, log: RunLog | None,
          progress: Callable[[int, int, dict], None] | None, time_limit: float | None = None) -> None:
    last_save = time.perf_counter()
    start = time.perf_counter()
    while trainer.step < config.steps:
        row = trainer.train_step()
        row["seconds"] = time.perf_counter() - start
        step = trainer.step
        # every rank stops on the same step: rank 0's clock decides (every rank has the same limit,
        # so without one no rank waits on a broadcast)
        out_of_time = time_limit is not None and _agreed(row["seconds"] >= time_limit)
        if log is not None:
            log.step(row)
            if step % config.log_every == 0:
                log.scalars(step, row, trainer.opt_net.param_groups[0]["lr"], timing_split(trainer))
            if step % config.val_every == 0 or step == config.steps or out_of_time:
                val = trainer.validate()
                log.validation(step, val)
                row["validation"] = val
                if config.val_exact:
                    log.validation_exact(step, trainer.validate_exact())
                if config.val_holdout:
                    log.validation_holdout(step, trainer.validate_holdout())
            if step % config.image_every == 0 or step == config.steps:
                log.images(step, trainer.current_pattern(),
                           trainer.val_images[0] if trainer.val_images is not None else None)
        if progress:
            progress(step, config.steps, row)
        due = step % config.checkpoint_every == 0 or time.perf_counter() - last_save > 60 * config.checkpoint_minutes
        if due or step == config.steps or out_of_time:
            trainer.save_checkpoint()
            last_save = time.perf_counter()
        if out_of_time:
            return


def _agreed(flag: bool) -> bool:
    """``flag`` as rank 0 has it (itself outside a process group)."""
    if not (dist.is_available() and dist.is_initialized()):
        return flag
    value = torch.tensor([1.0 if flag else 0.0])
    dist.broadcast(value, src=0)
    return bool(value.item())


def timing_split(trainer: Trainer) -> dict[str, float]:
    """Seconds per step spent so far in data, renderer, staging (host <-> device copies; 0 on the
    CPU), network and critic."""
    steps = max(trainer.step, 1)
    return {k: v / steps for k, v in trainer.timing.items()}


__all__ = ["CONFIG_ALIASES", "CSV_FIELDS", "LR_SCHEDULES", "RENDERERS", "VALIDATION_FIELDS", "TrainConfig",
           "load_config", "train", "Trainer", "timing_split", "batch_materials", "batch_seeds", "lr_factor",
           "process_group_backend"]
