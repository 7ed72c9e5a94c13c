"""Joint training of the reconstruction network and the light pattern (the paper's Eq. 3).

Each step renders ground-truth SVBRDFs under the current pattern with the online renderer
(``ltcrender.render``), predicts maps from the images, and updates the network by Eq. 7
(``lambda_pix`` L1 + ``lambda_cadv`` conditional WGAN-GP) and the pattern by the renderer's
backward pass. Everything random is drawn from (seed, step), so a resumed run repeats the
uninterrupted one exactly. Runs under ``torchrun`` with DistributedDataParallel (gloo on CPU),
the pattern a parameter shared by all ranks.

Throughput options (off by default; none changes what is computed, only how):
``channels_last`` keeps the network's weights and activations in NHWC memory (the layer norms
then normalise a contiguous last axis and the convolutions skip their layout conversions);
``compile`` runs the network's training forward through ``torch.compile`` (the first step then
takes minutes; validation stays eager); ``workers = N`` (also spelt ``data_workers``) makes the
next batches' materials in N ``torch.utils.data`` worker processes while the current step runs
(``reconstruct.data_loading``). A batch is the pure function :func:`batch_materials` of (config,
step, rank), so the worker path gives bitwise the batches of the in-process one and a resumed run
stays exact.

Devices: ``device = "auto" | "cpu" | "cuda" | "cuda:N"`` places the network, the critic, the
losses and the pattern's logits (``auto``: CUDA where available, else the CPU; under torchrun plain
``cuda`` is the rank's ``LOCAL_RANK`` GPU). The materials are made on the host and the OpenCL
renderer runs on the host (PoCL, or the device ``LTCRENDER_DEVICE`` picks); ``reconstruct.staging``
moves the maps and pattern to it and the image back, once each way per step, counted as
``"staging"`` in :func:`timing_split`. On the CPU nothing is copied: ``device = "cpu"`` is bitwise
the run it was before devices existed. Checkpoints hold CPU tensors and load on any device; a
resume is exact on the device that wrote the checkpoint (another device's arithmetic differs in
the last bits). Distributed runs use NCCL on CUDA and gloo on the CPU.

``amp = true`` runs the reconstruction network's forward passes under bf16 autocast on CUDA; its
prediction is cast back to float32 before the losses, and the critic, the losses, the renderer and
the pattern's logits stay float32. On the CPU ``amp`` is refused (an InputError): no gain there has
been measured. Off by default.
"""

from __future__ import annotations

import contextlib
import copy
import csv
import dataclasses
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import tomllib
import torch
import torch.distributed as dist

from ltcrender.geometry import CaptureSetup
from svbrdf_base.errors import InputError
from svbrdf_base.fileio import output_folder

from . import losses, patterns, procedural
from .data_loading import BatchLoader, BatchSpec, batch_materials, batch_seeds
from .metrics import map_rmse
from .model import CHECKPOINT_FORMAT, ReconstructionModel, safe_load, safe_save
from .network import DEFAULT_NET_CONFIG, PatchCritic, SVBRDFNet
from .staging import Staging, check_device_name, resolve_device

CSV_FIELDS = ("step", "loss", "pixel", "adversarial", "critic", "seconds")
VALIDATION_FIELDS = ("step", "normal", "diffuse", "roughness", "specular", "average")


LR_SCHEDULES = ("constant", "cosine")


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


@dataclass
class TrainConfig:
    """Every setting of a run (``svbrdf-train --print-config`` prints them as TOML)."""

    out: str = "runs/train"
    steps: int = 20000
    size: int = 128  # map resolution
    batch: int = 8  # global batch (split over ranks)
    seed: int = 0
    data: str = "procedural"  # or a folder of Deschaintre et al. 2018 strips
    # procedural families: "v1" (the original eleven structures) or "v2" (v1 widened with partial
    # metalness, coatings, smooth variation and mixes; procedural.FAMILY_MIXES). Validation stays
    # on the v1 held-out set, so the curves of runs on either compare.
    families: str = "v1"
    pattern: str = "learned"  # learned | constant | linear | step | point | picked:PATH
    pattern_size: int = 256
    lr: float = 5e-4  # network (Adam)
    pattern_lr: float = 0.02  # pattern logits (Adam)
    pattern_parametrization: str = "sigmoid"  # or "centred": each channel's gain fixed (patterns.py)
    pattern_grid: int = 0  # 0: one logit per texel; N: N x N logits upsampled bilinearly (patterns.py)
    critic_lr: float = 1e-4
    lr_schedule: str = "constant"  # or "cosine": every learning rate decays to 0 at `steps` ...
    lr_decay_from: int = 0  # ... along a half cosine starting at this step
    lr_min: float = 0.0  # the network's learning rate at the cosine's end (the others scale alike)
    pixel_weight: float = losses.PIXEL_WEIGHT
    adversarial_weight: float = losses.ADVERSARIAL_WEIGHT
    normal_loss: str = "l1"  # or "l2" (losses.NORMAL_L2_WEIGHT * squared error of the normal map)
    map_loss: str = "l1"  # or "l2" (losses.MAP_L2_WEIGHT * squared error of diffuse, roughness, specular)
    loss_balance: str = "none"  # or "log": each map's term divided by its current size (losses.py)
    render_loss_weight: float = 0.0  # > 0: add the rendering loss under the capture pattern (losses.py)
    critic: bool = True
    noise: float = 0.01  # sensor noise, relative standard deviation of the input image
    perturb: bool = False  # capture-perturbation augmentation (paper Fig. 5)
    perturb_shift: float = 0.02  # std of the screen shift, fraction of l
    perturb_tilt: float = 0.02  # std of the screen tilt, radians
    perturb_intensity: float = 0.05  # std of the relative intensity error
    log_every: int = 25
    image_every: int = 500
    val_every: int = 500
    val_count: int = 16
    checkpoint_every: int = 500
    checkpoint_minutes: float = 5.0
    threads: int = 0  # torch threads per rank (0: torch's default)
    channels_last: bool = False  # NHWC memory for the network (module docstring)
    compile: bool = False  # torch.compile the network's training forward
    workers: int = 0  # torch.utils.data processes making the next batches (0: in the training process)
    device: str = "auto"  # auto | cpu | cuda | cuda:N (module docstring)
    amp: bool = False  # bf16 autocast of the network's forward, CUDA only (module docstring)
    network: dict = field(default_factory=lambda: dict(DEFAULT_NET_CONFIG))
    setup: dict = field(default_factory=lambda: CaptureSetup().to_dict())

    def validate(self) -> None:
        positive = ("steps", "size", "batch", "pattern_size", "log_every", "image_every", "val_every",
                    "val_count", "checkpoint_every")
        for name in positive:
            if not isinstance(getattr(self, name), int) or getattr(self, name) <= 0:
                raise InputError(f"config: {name} must be a positive integer, got {getattr(self, name)!r}")
        for name in ("lr", "pattern_lr", "critic_lr", "checkpoint_minutes"):
            if not getattr(self, name) > 0:
                raise InputError(f"config: {name} must be positive, got {getattr(self, name)!r}")
        for name in ("pixel_weight", "adversarial_weight", "noise", "perturb_shift", "perturb_tilt",
                     "perturb_intensity"):
            if not getattr(self, name) >= 0:
                raise InputError(f"config: {name} must be >= 0, got {getattr(self, name)!r}")
        if self.pattern_parametrization not in patterns.PATTERN_PARAMETRIZATIONS:
            raise InputError(f"config: pattern_parametrization must be one of "
                             f"{', '.join(patterns.PATTERN_PARAMETRIZATIONS)}, got {self.pattern_parametrization!r}")
        if not (isinstance(self.pattern_grid, int) and 0 <= self.pattern_grid <= self.pattern_size):
            raise InputError(f"config: pattern_grid must be an integer in [0, pattern_size], got {self.pattern_grid!r}")
        if self.families not in procedural.FAMILY_MIXES:
            raise InputError(f"config: families must be one of {', '.join(sorted(procedural.FAMILY_MIXES))}, "
                             f"got {self.families!r}")
        if not (isinstance(self.workers, int) and self.workers >= 0):
            raise InputError(f"config: workers must be an integer >= 0, got {self.workers!r}")
        check_device_name(self.device)
        if not 0 <= self.lr_min < self.lr:
            raise InputError(f"config: lr_min must be in [0, lr), got {self.lr_min!r}")
        if not self.render_loss_weight >= 0:
            raise InputError(f"config: render_loss_weight must be >= 0, got {self.render_loss_weight!r}")
        if self.render_loss_weight and self.pattern == "point":
            raise InputError("config: render_loss_weight needs a screen pattern; the point light is rendered "
                             "by a renderer without map gradients")
        if self.loss_balance not in losses.LOSS_BALANCES:
            raise InputError(f"config: loss_balance must be one of {', '.join(losses.LOSS_BALANCES)}, "
                             f"got {self.loss_balance!r}")
        if self.map_loss not in losses.MAP_LOSSES:
            raise InputError(f"config: map_loss must be one of {', '.join(losses.MAP_LOSSES)}, "
                             f"got {self.map_loss!r}")
        if self.normal_loss not in losses.NORMAL_LOSSES:
            raise InputError(f"config: normal_loss must be one of {', '.join(losses.NORMAL_LOSSES)}, "
                             f"got {self.normal_loss!r}")
        if self.lr_schedule not in LR_SCHEDULES:
            raise InputError(f"config: lr_schedule must be one of {', '.join(LR_SCHEDULES)}, got {self.lr_schedule!r}")
        if not (isinstance(self.lr_decay_from, int) and 0 <= self.lr_decay_from < self.steps):
            raise InputError(f"config: lr_decay_from must be an integer in [0, steps), got {self.lr_decay_from!r}")
        if self.pattern not in ("learned", *patterns.FIXED_PATTERNS) and not self.pattern.startswith("picked:"):
            raise InputError(f"config: pattern must be learned, {', '.join(patterns.FIXED_PATTERNS)} "
                             f"or picked:PATH, got {self.pattern!r}")
        try:
            SVBRDFNet(**self.network)
        except (TypeError, ValueError) as exc:
            raise InputError(f"config: [network] {exc}") from None
        try:
            CaptureSetup.from_dict({**CaptureSetup().to_dict(), **self.setup})
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"config: [setup] {exc}") from None

    def capture_setup(self) -> CaptureSetup:
        return CaptureSetup.from_dict({**CaptureSetup().to_dict(), **self.setup})

    def to_toml(self) -> str:
        lines = []
        tables = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, dict):
                tables[f.name] = value
            else:
                lines.append(f"{f.name} = {_toml_value(value)}")
        for name, table in tables.items():
            lines.append(f"\n[{name}]")
            lines += [f"{k} = {_toml_value(v)}" for k, v in table.items()]
        return "\n".join(lines) + "\n"


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if v is None:
        return '""'
    return repr(v)


# Former key names still read (configs/shipped_v2.toml and its run say data_workers).
CONFIG_ALIASES = {"data_workers": "workers"}


def _canonical_keys(values: dict) -> dict:
    """``values`` with every alias of ``CONFIG_ALIASES`` renamed; both names at once is an InputError."""
    values = dict(values)
    for alias, name in CONFIG_ALIASES.items():
        if alias in values:
            if name in values:
                raise InputError(f"config: {alias} is the former name of {name}; give one of them")
            values[name] = values.pop(alias)
    return values


def load_config(path: str | os.PathLike | None = None, overrides: dict | None = None) -> TrainConfig:
    """Defaults, then the TOML file, then ``overrides``; unknown keys and bad values are InputError."""
    values: dict = {}
    if path is not None:
        try:
            with open(path, "rb") as f:
                values = tomllib.load(f)
        except OSError as exc:
            raise InputError(f"{path}: cannot read config ({exc.strerror})") from None
        except tomllib.TOMLDecodeError as exc:
            raise InputError(f"{path}: not valid TOML ({exc})") from None
    values = _canonical_keys(values)
    values.update(_canonical_keys({k: v for k, v in (overrides or {}).items() if v is not None}))
    defaults = TrainConfig()
    known = {f.name: f for f in dataclasses.fields(TrainConfig)}
    kwargs = {}
    for key, value in values.items():
        if key not in known:
            raise InputError(f"config: unknown key {key!r} (known: {', '.join(known)})")
        default = getattr(defaults, key)
        if isinstance(default, dict):
            if not isinstance(value, dict):
                raise InputError(f"config: {key} must be a table")
            unknown = set(value) - set(default)
            if unknown:
                raise InputError(f"config: unknown key(s) {', '.join(sorted(unknown))} in [{key}]")
            value = {**default, **value}
        elif isinstance(default, bool):
            if not isinstance(value, bool):
                raise InputError(f"config: {key} must be true or false, got {value!r}")
        elif isinstance(default, int):
            if isinstance(value, bool) or not isinstance(value, int):
                raise InputError(f"config: {key} must be an integer, got {value!r}")
        elif isinstance(default, float):
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise InputError(f"config: {key} must be a number, got {value!r}")
            value = float(value)
        elif isinstance(default, str) and not isinstance(value, str):
            raise InputError(f"config: {key} must be a string, got {value!r}")
        kwargs[key] = value
    config = TrainConfig(**kwargs)
    config.validate()
    return config


class PatternParameter(torch.nn.Module):
    """The learnable ``[3, size, size]`` pattern, ``sigmoid(logits)`` or its centred form
    (``patterns``), uniform grey 0.5 at the start; with ``grid`` > 0 the logits are a
    ``grid x grid`` array upsampled bilinearly to ``size`` (``patterns.upsample_logits``)."""

    def __init__(self, size: int, parametrization: str = "sigmoid", grid: int = 0) -> None:
        super().__init__()
        self.size = size
        self.parametrization = parametrization
        cells = grid or size
        self.logits = torch.nn.Parameter(torch.zeros(3, cells, cells))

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
        torch.manual_seed(config.seed)  # initial weights: the same on every rank (drawn on the CPU)
        self.net = SVBRDFNet(**config.network)
        self.memory_format = torch.channels_last if config.channels_last else torch.contiguous_format
        self.net.to(device=self.device, memory_format=self.memory_format)
        self.critic = PatchCritic().to(self.device) if config.critic and config.adversarial_weight > 0 else None
        self.learned = config.pattern == "learned"
        self.pattern_module = (PatternParameter(config.pattern_size, config.pattern_parametrization,
                                                config.pattern_grid).to(self.device) if self.learned else None)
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
            self.pattern_ddp = DDP(self.pattern_module, device_ids=ids) if self.learned else None
        self.net_train = torch.compile(self.net_ddp) if config.compile else self.net_ddp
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
        self.writer = None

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
        """The capture of host ``maps`` under ``pattern`` (on the device or the host), on the host:
        the pattern crosses to the renderer through ``self.staging`` (a no-op on the CPU)."""
        return patterns.render_under(maps, self.staging.to_host(pattern), setup, self.config.pattern)

    def autocast(self):
        """bf16 autocast around the network's forward when ``amp`` is on (CUDA only), else nothing."""
        if not self.config.amp:
            return contextlib.nullcontext()
        return torch.autocast(device_type="cuda", dtype=torch.bfloat16)

    def add_noise(self, image: torch.Tensor, step: int) -> torch.Tensor:
        if not self.config.noise:
            return image
        g = torch.Generator().manual_seed(hash((self.config.seed, step, self.rank, 11)) & 0x7FFFFFFF)
        return (image * (1 + self.config.noise * torch.randn(image.shape, generator=g))).clamp_min(0)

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
        # noise on the host, so that the image crosses to the device once
        image = self.staging.to_device(self.add_noise(self.render(host_maps, pattern, self.step_setup(step)), step))
        maps = self.staging.to_device(host_maps)
        t2 = time.perf_counter()
        staged_render = self.staging.seconds - staged
        logs = {"critic": 0.0}
        if self.critic is not None:
            with torch.no_grad(), self.autocast():
                fake = self.net(image.detach()).float()
            g = torch.Generator(device=self.device).manual_seed(hash((c.seed, step, self.rank, 3)) & 0x7FFFFFFF)
            loss_c = losses.critic_loss(self.critic_ddp, image.detach(), maps, fake, generator=g)
            self.opt_critic.zero_grad(set_to_none=True)
            loss_c.backward()
            self.opt_critic.step()
            logs["critic"] = loss_c.item()
        t3 = time.perf_counter()
        staged = self.staging.seconds
        with self.autocast():
            pred = self.net_train(self.net_input(image))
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
        self.opt_net.zero_grad(set_to_none=True)
        if self.opt_pattern:
            self.opt_pattern.zero_grad(set_to_none=True)
        total.backward()
        if self.critic is not None:
            for p in self.critic.parameters():
                p.requires_grad_(True)
        self.opt_net.step()
        if self.opt_pattern:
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
                "render": terms.get("render", 0.0)}

    # ----------------------------------------------------------------- validation
    @torch.no_grad()
    def validate(self) -> dict[str, float]:
        c = self.config
        if self.val_images is None:
            seeds = procedural.test_seeds(c.val_count)
            self.val_maps = procedural.generate_batch(seeds, c.size)
        image = self.render(self.val_maps, self.current_pattern(), self.setup)
        preds = []
        for i in range(0, len(image), 8):
            with self.autocast():
                preds.append(self.net(self.net_input(self.staging.to_device(image[i:i + 8]))).float().cpu())
        self.val_images = image
        return map_rmse(torch.cat(preds), self.val_maps)

    # ----------------------------------------------------------------- checkpoints
    def state(self) -> dict:
        """Everything a resume needs, as CPU tensors (so the file loads on any device)."""
        return _on_cpu({
            "format": CHECKPOINT_FORMAT, "step": self.step, "config": dataclasses.asdict(self.config),
            "net_config": self.net.config(), "net": self.net.state_dict(), "opt_net": self.opt_net.state_dict(),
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
        net = self.net if self.device.type == "cpu" else copy.deepcopy(self.net).cpu()
        ReconstructionModel(net, self.current_pattern(), self.setup, info).save(path)
        self.net.train()

    def load_checkpoint(self, path: str | os.PathLike) -> None:
        data = safe_load(path, CHECKPOINT_FORMAT)
        try:
            self.net.load_state_dict(data["net"])
            self.opt_net.load_state_dict(data["opt_net"])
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


def _truncate_csv(path: Path, step: int) -> None:
    """Drop rows logged after ``step`` (a resumed run rewrites them)."""
    if not path.exists():
        return
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if not rows:
        return
    kept = [rows[0]] + [r for r in rows[1:] if r and int(r[0]) <= step]
    with open(path, "w", newline="") as f:
        csv.writer(f).writerows(kept)


def train(config: TrainConfig, resume: bool = False,
          progress: Callable[[int, int, dict], None] | None = None) -> Trainer:
    """Run (or resume) a training run; returns the trainer at the end."""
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
        (out / "config.toml").write_text(config.to_toml())
    checkpoint = out / "checkpoint.pt"
    if resume and checkpoint.exists():
        trainer.load_checkpoint(checkpoint)
    log_path, val_path = out / "log.csv", out / "validation.csv"
    if trainer.rank == 0:
        for path, fields in ((log_path, CSV_FIELDS), (val_path, VALIDATION_FIELDS)):
            if resume:
                _truncate_csv(path, trainer.step)
            if not path.exists() or not resume:
                with open(path, "w", newline="") as f:
                    csv.writer(f).writerow(fields)
        try:
            from torch.utils.tensorboard import SummaryWriter

            trainer.writer = SummaryWriter(str(out / "tensorboard"), purge_step=trainer.step or None)
        except ImportError:  # pragma: no cover - tensorboard is a dependency
            trainer.writer = None
    try:
        _loop(trainer, config, log_path, val_path, progress)
    finally:
        trainer.close()
    return trainer


def _loop(trainer: Trainer, config: TrainConfig, log_path: Path, val_path: Path,
          progress: Callable[[int, int, dict], None] | None) -> None:
    last_save = time.perf_counter()
    start = time.perf_counter()
    while trainer.step < config.steps:
        row = trainer.train_step()
        row["seconds"] = time.perf_counter() - start
        step = trainer.step
        if trainer.rank == 0:
            with open(log_path, "a", newline="") as f:
                csv.writer(f).writerow([row[k] if k != "seconds" else f"{row[k]:.3f}" for k in CSV_FIELDS])
            if trainer.writer and step % config.log_every == 0:
                for k in ("loss", "pixel", "adversarial", "critic", "render"):
                    trainer.writer.add_scalar(f"train/{k}", row[k], step)
                trainer.writer.add_scalar("train/lr", trainer.opt_net.param_groups[0]["lr"], step)
                for k, v in trainer.timing.items():
                    trainer.writer.add_scalar(f"time/{k}", v / max(step, 1), step)
            if step % config.val_every == 0 or step == config.steps:
                val = trainer.validate()
                with open(val_path, "a", newline="") as f:
                    csv.writer(f).writerow([step] + [f"{val[k]:.5f}" for k in VALIDATION_FIELDS[1:]])
                row["validation"] = val
                if trainer.writer:
                    for k, v in val.items():
                        trainer.writer.add_scalar(f"validation/rmse_{k}", v, step)
            if trainer.writer and (step % config.image_every == 0 or step == config.steps):
                from .encoding import linear_to_srgb

                trainer.writer.add_image("pattern", linear_to_srgb(trainer.current_pattern()), step)
                if trainer.val_images is not None:
                    trainer.writer.add_image("validation_input", linear_to_srgb(trainer.val_images[0]), step)
        if progress:
            progress(step, config.steps, row)
        due = step % config.checkpoint_every == 0 or time.perf_counter() - last_save > 60 * config.checkpoint_minutes
        if due or step == config.steps:
            trainer.save_checkpoint()
            last_save = time.perf_counter()
    if trainer.writer:
        trainer.writer.close()


def timing_split(trainer: Trainer) -> dict[str, float]:
    """Seconds per step spent so far in data, renderer, staging (host <-> device copies; 0 on the
    CPU), network and critic."""
    steps = max(trainer.step, 1)
    return {k: v / steps for k, v in trainer.timing.items()}


__all__ = ["TrainConfig", "load_config", "train", "Trainer", "timing_split", "batch_materials", "batch_seeds",
           "process_group_backend"]
