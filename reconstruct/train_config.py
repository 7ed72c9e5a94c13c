"""A training run's settings: :class:`TrainConfig`, its TOML file, and the one check of both.

``load_config(path, overrides)`` reads defaults, then the TOML file, then ``overrides``; every
config, whether loaded or built in Python (``TrainConfig(...)``, ``dataclasses.replace``), is
checked by :meth:`TrainConfig.validate` alone (the type of every field, then its value), which
:class:`reconstruct.training.Trainer` calls too. ``TrainConfig.to_toml`` writes the file back so
that ``load_config`` reads the same config (``svbrdf-train --print-config``, a run's config.toml).
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field
from pathlib import Path

import tomllib

from ltcrender.geometry import CaptureSetup
from svbrdf_base.errors import InputError

from . import losses, patterns, procedural
from .network import DEFAULT_NET_CONFIG, SVBRDFNet
from .staging import check_device_name

LR_SCHEDULES = ("constant", "cosine")
# The trainer's renderer (reconstruct/training.py docstring): the OpenCL op on the host's OpenCL
# device (staged from a CUDA device), or the torch oracle on the training device itself.
RENDERERS = ("opencl", "oracle")
# Former key names still read (configs/shipped_v2.toml and its run say data_workers).
CONFIG_ALIASES = {"data_workers": "workers"}


@dataclass
class TrainConfig:
    """Every setting of a run (``svbrdf-train --print-config`` prints them as TOML)."""

    out: str = "runs/train"
    steps: int = 20000
    size: int = 128  # map resolution
    crop: int = 0  # > 0: train on one crop x crop window of each whole render (reconstruct/crops.py)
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
    # pattern logits (Adam); 0 holds a learned pattern where it stands (a resumed run keeps its
    # checkpoint's): the pattern a model ships with, and the captures made for it, stay valid
    pattern_lr: float = 0.02
    pattern_parametrization: str = "sigmoid"  # or "centred": each channel's gain fixed (patterns.py)
    pattern_grid: int = 0  # 0: one logit per texel; N: N x N logits upsampled bilinearly (patterns.py)
    pattern_start: str = "grey"  # a learned pattern's first value: "grey" (0.5) or "ramp" (patterns.ramp_pattern)
    critic_lr: float = 1e-4
    lr_schedule: str = "constant"  # or "cosine": every learning rate decays to 0 at `steps` ...
    lr_decay_from: int = 0  # ... along a half cosine starting at this step
    lr_min: float = 0.0  # the network's learning rate at the cosine's end (the others scale alike)
    # > 0: an exponential moving average of the network's weights with this decay per step (0.999:
    # about the last 1000 steps) is what is validated and exported, so that a step at a constant
    # learning rate ships without the rate's noise in its weights; 0: the weights as they stand
    ema: float = 0.0
    pixel_weight: float = losses.PIXEL_WEIGHT
    adversarial_weight: float = losses.ADVERSARIAL_WEIGHT
    normal_loss: str = "l1"  # or "l2" (losses.NORMAL_L2_WEIGHT * squared error of the normal map)
    map_loss: str = "l1"  # or "l2" (losses.MAP_L2_WEIGHT * squared error of diffuse, roughness, specular)
    loss_balance: str = "none"  # or "log": each map's term divided by its current size (losses.py)
    render_loss_weight: float = 0.0  # > 0: add the rendering loss under the capture pattern (losses.py)
    relight_loss_weight: float = 0.0  # > 0: add the relighting loss under random point lights (losses.py)
    relight_lights: int = 3  # point lights per material for the relighting loss
    critic: bool = True
    noise: float = 0.01  # sensor noise, relative standard deviation of the input image
    # > 0: this share of each batch's samples are drawn from `exact_pool` (svbrdf-exact-pool's
    # folder: training materials with exact renders under this run's held pattern) instead of
    # being rendered online (reconstruct/exact_pool.py)
    exact_fraction: float = 0.0
    exact_pool: str = ""
    # > 0: each pool sample is, with this probability, two pool materials joined by a random mask,
    # with their exact images joined by the same mask (still an exact render: reconstruct/exact_pool.py)
    exact_mix: float = 0.0
    # > 0: each pool sample with parts gets, with this probability, new albedos over its normals and
    # roughness, and their exact image from the parts (reconstruct/exact_pool.py, recolour)
    exact_recolour: float = 0.0
    # a render gap model (svbrdf-fit-gap's file, reconstruct/render_gap.py): every online render is
    # corrected by it towards the exact renderer's, under the held pattern it was fitted for
    render_gap: str = ""
    # also validate on the validation materials' exact renders (made once into the run folder's
    # validation_exact_inputs.pt; the pattern must not change): validation_exact.csv
    val_exact: bool = False
    # also validate on the first val_holdout_count materials of an exact pool no run trains on (made
    # under this run's capture from seeds apart from exact_pool's, e.g. svbrdf-exact-pool --out
    # runs/exact_holdout_v2 --start 790000000 --count 200): validation_holdout.csv, the generalisation
    # that the pool's own materials, learned by heart, cannot show
    val_holdout: str = ""
    val_holdout_count: int = 64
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
    channels_last: bool = False  # NHWC memory for the network (reconstruct/training.py docstring)
    compile: bool = False  # torch.compile the network's training forward
    workers: int = 0  # torch.utils.data processes making the next batches (0: in the training process)
    device: str = "auto"  # auto | cpu | cuda | cuda:N (reconstruct/training.py docstring)
    amp: bool = False  # bf16 autocast of the network's forward, CUDA only (reconstruct/training.py docstring)
    renderer: str = "opencl"  # or "oracle": ltcrender.torch_ltc on the device (reconstruct/training.py docstring)
    network: dict = field(default_factory=lambda: dict(DEFAULT_NET_CONFIG))
    setup: dict = field(default_factory=lambda: CaptureSetup().to_dict())

    @property
    def pattern_fixed(self) -> bool:
        """Whether the run renders under one screen pattern throughout (a fixed or picked one, or a
        learned one held by ``pattern_lr = 0``), which exact renders made once need."""
        return self.pattern != "point" and not (self.pattern == "learned" and self.pattern_lr > 0)

    def validate(self) -> None:
        """InputError naming the first setting of a wrong type or value."""
        defaults = TrainConfig()
        for f in dataclasses.fields(self):
            _check_type(f.name, getattr(self, f.name), getattr(defaults, f.name))
        positive = ("steps", "size", "batch", "pattern_size", "log_every", "image_every", "val_every",
                    "val_count", "checkpoint_every")
        for name in positive:
            if getattr(self, name) <= 0:
                raise InputError(f"config: {name} must be a positive integer, got {getattr(self, name)!r}")
        for name in ("lr", "critic_lr", "checkpoint_minutes"):
            if not getattr(self, name) > 0:
                raise InputError(f"config: {name} must be positive, got {getattr(self, name)!r}")
        if not self.pattern_lr >= 0:
            raise InputError(f"config: pattern_lr must be >= 0 (0: the pattern held), got {self.pattern_lr!r}")
        for name in ("pixel_weight", "adversarial_weight", "noise", "perturb_shift", "perturb_tilt",
                     "perturb_intensity"):
            if not getattr(self, name) >= 0:
                raise InputError(f"config: {name} must be >= 0, got {getattr(self, name)!r}")
        if not 0 <= self.exact_fraction <= 1:
            raise InputError(f"config: exact_fraction must be in [0, 1], got {self.exact_fraction!r}")
        for name in ("exact_mix", "exact_recolour"):
            if not 0 <= getattr(self, name) <= 1:
                raise InputError(f"config: {name} must be in [0, 1], got {getattr(self, name)!r}")
            if getattr(self, name) and not self.exact_fraction:
                raise InputError(f"config: {name} changes the exact pool's samples: it needs exact_fraction")
        if self.exact_fraction:
            if not self.exact_pool:
                raise InputError("config: exact_fraction needs exact_pool, the folder svbrdf-exact-pool made")
            if not self.pattern_fixed:
                raise InputError("config: exact_fraction needs a screen pattern that does not change (pattern_lr = 0 "
                                 "for a learned one): the pool's exact renders are under one pattern")
            if self.perturb:
                raise InputError("config: exact_fraction does not take perturb (the pool is rendered under the "
                                 "nominal setup)")
        if self.render_gap:
            if not self.pattern_fixed:
                raise InputError("config: render_gap needs a screen pattern that does not change (pattern_lr = 0 for "
                                 "a learned one): the model is fitted under one pattern")
            if self.perturb:
                raise InputError("config: render_gap does not take perturb (the model is fitted under the nominal "
                                 "setup)")
            if self.renderer == "oracle" or self.pattern == "point":
                raise InputError("config: render_gap corrects the OpenCL renderer's screen images (not the oracle's, "
                                 "nor the point light's)")
        if self.val_holdout and not self.pattern_fixed:
            raise InputError("config: val_holdout needs a screen pattern that does not change (pattern_lr = 0 for a "
                             "learned one): the held-apart pool is rendered under one pattern")
        if self.val_holdout and self.exact_pool and Path(self.val_holdout).resolve() == Path(self.exact_pool).resolve():
            raise InputError("config: val_holdout must be a pool the run does not train on, not exact_pool")
        if self.val_holdout_count <= 0:
            raise InputError(f"config: val_holdout_count must be a positive integer, got {self.val_holdout_count!r}")
        if self.val_exact and not self.pattern_fixed:
            raise InputError("config: val_exact needs a screen pattern that does not change (pattern_lr = 0 for a "
                             "learned one): the exact validation inputs are rendered once")
        _check_choice("pattern_parametrization", self.pattern_parametrization, patterns.PATTERN_PARAMETRIZATIONS)
        _check_choice("pattern_start", self.pattern_start, patterns.PATTERN_STARTS)
        if not 0 <= self.pattern_grid <= self.pattern_size:
            raise InputError(f"config: pattern_grid must be an integer in [0, pattern_size], got {self.pattern_grid!r}")
        _check_choice("families", self.families, sorted(procedural.FAMILY_MIXES))
        if self.workers < 0:
            raise InputError(f"config: workers must be an integer >= 0, got {self.workers!r}")
        check_device_name(self.device)
        _check_choice("renderer", self.renderer, RENDERERS)
        if self.renderer == "oracle" and self.pattern == "point":
            raise InputError('config: renderer = "oracle" renders a screen pattern; the point light (pattern = '
                             '"point") has no oracle: use renderer = "opencl"')
        if not 0 <= self.lr_min < self.lr:
            raise InputError(f"config: lr_min must be in [0, lr), got {self.lr_min!r}")
        if not 0 <= self.ema < 1:
            raise InputError(f"config: ema must be in [0, 1) (0: off), got {self.ema!r}")
        if not self.render_loss_weight >= 0:
            raise InputError(f"config: render_loss_weight must be >= 0, got {self.render_loss_weight!r}")
        if self.render_loss_weight and self.pattern == "point":
            raise InputError("config: render_loss_weight needs a screen pattern; the point light is rendered "
                             "by a renderer without map gradients")
        if not self.relight_loss_weight >= 0:
            raise InputError(f"config: relight_loss_weight must be >= 0, got {self.relight_loss_weight!r}")
        if isinstance(self.relight_lights, bool) or not isinstance(self.relight_lights, int) or self.relight_lights < 1:
            raise InputError(f"config: relight_lights must be an integer >= 1, got {self.relight_lights!r}")
        _check_choice("loss_balance", self.loss_balance, losses.LOSS_BALANCES)
        _check_choice("map_loss", self.map_loss, losses.MAP_LOSSES)
        _check_choice("normal_loss", self.normal_loss, losses.NORMAL_LOSSES)
        _check_choice("lr_schedule", self.lr_schedule, LR_SCHEDULES)
        if not 0 <= self.lr_decay_from < self.steps:
            raise InputError(f"config: lr_decay_from must be an integer in [0, steps), got {self.lr_decay_from!r}")
        if self.pattern not in ("learned", *patterns.FIXED_PATTERNS) and not self.pattern.startswith("picked:"):
            raise InputError(f"config: pattern must be learned, {', '.join(patterns.FIXED_PATTERNS)} "
                             f"or picked:PATH, got {self.pattern!r}")
        if self.crop:
            if not 16 <= self.crop < self.size:
                raise InputError(f"config: crop must be 0 or an integer in [16, size), got {self.crop!r}")
            window = self.network.get("attention_window", 0)
            if window not in (0, self.crop):
                raise InputError(f"config: [network] attention_window {window!r} differs from crop {self.crop}: "
                                 "leave it out, and the trainer sets it to the crop")
            if self.render_loss_weight:
                raise InputError("config: render_loss_weight renders whole samples; it does not take crop")
            if self.relight_loss_weight:
                raise InputError("config: relight_loss_weight renders whole samples; it does not take crop")
        try:
            SVBRDFNet(**self.network)
        except (TypeError, ValueError) as exc:
            raise InputError(f"config: [network] {exc}") from None
        try:
            self.capture_setup()
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"config: [setup] {exc}") from None

    def network_config(self) -> dict:
        """``network``, with the attention window of a cropped run (``attention_window = crop``)."""
        return {**self.network, "attention_window": self.crop} if self.crop else dict(self.network)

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


def _check_choice(key: str, value: str, choices) -> None:
    """InputError unless ``value`` is one of ``choices`` (listed in the message in their order)."""
    if value not in choices:
        raise InputError(f"config: {key} must be one of {', '.join(choices)}, got {value!r}")


def _check_type(key: str, value: object, default: object) -> None:
    """InputError unless ``value`` has the type of the field's ``default`` (an int passes for a
    float; a table must hold only the default's keys)."""
    if isinstance(default, dict):
        if not isinstance(value, dict):
            raise InputError(f"config: {key} must be a table")
        unknown = set(value) - set(default)
        if unknown:
            raise InputError(f"config: unknown key(s) {', '.join(sorted(unknown))} in [{key}]")
    elif isinstance(default, bool):
        if not isinstance(value, bool):
            raise InputError(f"config: {key} must be true or false, got {value!r}")
    elif isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise InputError(f"config: {key} must be an integer, got {value!r}")
    elif isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise InputError(f"config: {key} must be a number, got {value!r}")
    elif isinstance(default, str) and not isinstance(value, str):
        raise InputError(f"config: {key} must be a string, got {value!r}")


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
    known = [f.name for f in dataclasses.fields(TrainConfig)]
    kwargs = {}
    for key, value in values.items():
        if key not in known:
            raise InputError(f"config: unknown key {key!r} (known: {', '.join(known)})")
        default = getattr(defaults, key)
        if isinstance(default, dict) and isinstance(value, dict):
            value = {**default, **value}  # a table's keys not given keep their defaults
        elif isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)  # TOML's 1 for 1.0, so that the config equals its round trip
        kwargs[key] = value
    config = TrainConfig(**kwargs)
    config.validate()
    return config


__all__ = ["CONFIG_ALIASES", "LR_SCHEDULES", "RENDERERS", "TrainConfig", "load_config"]
