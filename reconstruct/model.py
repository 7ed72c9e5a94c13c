"""A trained model: network, light pattern and capture geometry, saved and loaded safely.

Files are written with ``torch.save`` and read with ``torch.load(weights_only=True)``: plain
tensors, numbers, strings, lists and dicts only, so loading a file never runs code from it.
"""

from __future__ import annotations

import copy
import importlib.resources
import inspect
import os
import pickle
import zipfile
from pathlib import Path

import torch

from ltcrender.geometry import CaptureSetup
from svbrdf_base.errors import InputError

from .imageio import atomic_write
from .network import SVBRDFNet

MODEL_FORMAT = "svbrdf-model/1"
CHECKPOINT_FORMAT = "svbrdf-train/1"
DEFAULT_MODEL = "model.pt"


# What torch.load(weights_only=True) raises on a damaged file, found by feeding it truncated and
# overwritten model files: miniz's RuntimeError for a broken archive, and from a damaged pickle
# inside it the refusals of the weights-only unpickler and whatever its half-read records make the
# rebuild raise. The call is the only code inside the try: an error of ours is never among them.
TORCH_LOAD_ERRORS = (OSError, EOFError, RuntimeError, ValueError, pickle.UnpicklingError, KeyError, IndexError,
                     AttributeError, TypeError, AssertionError)


def _one_line(exc: BaseException) -> str:
    """An exception's message on one line (torch's span several), at most 200 characters."""
    text = " ".join(str(exc).split())
    return (text[:197] + "...") if len(text) > 200 else text or type(exc).__name__


def safe_load(path: str | os.PathLike, expected_format: str) -> dict:
    """``torch.load(weights_only=True)`` of a file :func:`safe_save` wrote; a bad file (missing,
    not a torch zip archive, damaged, another format) raises one-line InputError naming it."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    if not zipfile.is_zipfile(path):  # torch.save writes a zip archive; a cut one has no directory
        raise InputError(f"{path}: not a readable {expected_format} file (not a torch zip archive: "
                         "truncated, or another kind of file)")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except TORCH_LOAD_ERRORS as exc:
        raise InputError(f"{path}: not a readable {expected_format} file ({_one_line(exc)})") from exc
    if not isinstance(data, dict) or data.get("format") != expected_format:
        found = data.get("format") if isinstance(data, dict) else type(data).__name__
        raise InputError(f"{path}: not a {expected_format} file (format {found!r})")
    return data


def safe_save(data: dict, path: str | os.PathLike) -> None:
    with atomic_write(path) as tmp:
        torch.save(data, tmp)


class ReconstructionModel:
    """``predict(image) -> svbrdf`` with the light ``pattern`` and the ``setup`` it was trained for."""

    def __init__(self, net: SVBRDFNet, pattern: torch.Tensor, setup: CaptureSetup, info: dict | None = None):
        """``net`` is copied: the model predicts with its own copy in eval mode and leaves the
        caller's network (its mode, its weights) as it was."""
        self.net = copy.deepcopy(net).eval()
        self.pattern = pattern
        self.setup = setup
        self.info = info or {}

    @property
    def pattern_kind(self) -> str:
        """What lit the training images: ``"learned"``, a fixed kind of ``patterns.FIXED_PATTERNS``
        (``"point"``: the point light, ``pattern`` is then black) or ``"picked:PATH"``."""
        return str(self.info.get("pattern_kind", "learned"))

    @torch.no_grad()
    def predict(self, image: torch.Tensor) -> torch.Tensor:
        """``image [B, 3, H, W]`` linear radiance as ``ltcrender.render`` returns it ->
        ``svbrdf [B, 10, H, W]`` float32 (docs/conventions.md section 2)."""
        if not isinstance(image, torch.Tensor) or image.dim() != 4 or image.shape[1] != 3:
            shape = list(image.shape) if isinstance(image, torch.Tensor) else type(image).__name__
            raise ValueError(f"image: expected a tensor [B, 3, H, W], got {shape}")
        if not torch.isfinite(image).all():
            raise ValueError("image: contains NaN or infinite values")
        return self.net(image.float())

    def check_setup(self, setup: CaptureSetup, force: bool = False) -> None:
        """Refuse a capture geometry the model was not trained for (unless ``force``)."""
        if not force and not self.setup.same_geometry(setup):
            raise InputError(
                f"capture geometry {setup.to_dict()} differs from the one this model was trained for "
                f"{self.setup.to_dict()}; retrain or pass --force")

    def to_dict(self) -> dict:
        return {"format": MODEL_FORMAT, "net_config": self.net.config(), "net": self.net.state_dict(),
                "pattern": self.pattern.detach().float().contiguous(), "setup": self.setup.to_dict(),
                "info": self.info}

    def save(self, path: str | os.PathLike) -> None:
        safe_save(self.to_dict(), path)

    @classmethod
    def from_dict(cls, data: dict, path: str | os.PathLike = "<model>") -> ReconstructionModel:
        """The model of a :meth:`to_dict` dict; InputError naming ``path`` when an entry is missing,
        of the wrong type or inconsistent (the entries' types are checked first, so only the
        value checks of the constructors are caught and an error of the code propagates)."""
        def bad(what: str) -> InputError:
            return InputError(f"{path}: model file is incomplete or inconsistent ({what})")

        def entry(key: str, kind: type, what: str):
            if key not in data:
                raise bad(f"no {key!r}")
            if not isinstance(data[key], kind):
                raise bad(f"{key!r} is {type(data[key]).__name__}, expected {what}")
            return data[key]

        config = entry("net_config", dict, "a dict")
        for key, value in config.items():
            if key not in _NET_ARGUMENTS:
                raise bad(f"unknown net_config entry {key!r}")
            if not _has_type(value, _NET_ARGUMENTS[key]):
                raise bad(f"net_config {key!r} = {value!r} is not {_type_name(_NET_ARGUMENTS[key])}")
        state = entry("net", dict, "a dict of tensors")
        if not all(isinstance(k, str) and isinstance(v, torch.Tensor) for k, v in state.items()):
            raise bad("'net' is not a dict of named tensors")
        pattern = entry("pattern", torch.Tensor, "a tensor")
        if pattern.dim() != 3 or pattern.shape[0] != 3:
            raise InputError(f"{path}: model file has no [3, H, W] pattern (found {list(pattern.shape)})")
        setup_dict = entry("setup", dict, "a dict")
        for key, like in _SETUP_TYPES.items():
            if key not in setup_dict:
                if key in _SETUP_REQUIRED:
                    raise bad(f"setup has no {key!r}")
            elif not _has_type(setup_dict[key], like):
                raise bad(f"setup {key!r} = {setup_dict[key]!r} is not {_type_name(like)}")
        info = data.get("info", {})
        if not isinstance(info, dict):
            raise bad(f"'info' is {type(info).__name__}, expected a dict")
        try:  # the types are right: what is left are the constructors' checks of the values
            net = SVBRDFNet(**config)
            setup = CaptureSetup.from_dict(setup_dict)
        except (ValueError, RuntimeError) as exc:  # RuntimeError: torch refusing a layer's size
            raise bad(_one_line(exc)) from exc
        try:
            net.load_state_dict(state)
        except RuntimeError as exc:  # missing or unexpected weights, other shapes
            raise bad(_one_line(exc)) from exc
        return cls(net, pattern.float(), setup, info)


# The constructor arguments a model file may carry, by their defaults (which give their types).
_NET_ARGUMENTS = {name: p.default for name, p in inspect.signature(SVBRDFNet).parameters.items()}
# A setup's entries (CaptureSetup.to_dict), by a value of their type, and those it must have.
_SETUP_TYPES = {"l": 1.0, "h": 1.0, "delta": 1.0, "s": 1.0, "intensity": 1.0, "light_shift": (0.0,),
                "light_tilt": (0.0,)}
_SETUP_REQUIRED = ("l", "h", "delta", "s")


def _has_type(value: object, like: object) -> bool:
    """Whether a file's ``value`` has the type of the default ``like``: bool, int (not bool), a
    number, a string, or a list of those (tuples come back from torch.load as lists)."""
    if isinstance(like, bool):
        return isinstance(value, bool)
    if isinstance(like, int):
        return isinstance(value, int) and not isinstance(value, bool)
    if isinstance(like, float):
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if isinstance(like, str):
        return isinstance(value, str)
    if isinstance(like, (list, tuple)):
        return isinstance(value, (list, tuple)) and all(_has_type(v, like[0] if like else 0) for v in value)
    raise TypeError(f"no type check for defaults like {like!r}")


def _type_name(like: object) -> str:
    if isinstance(like, (list, tuple)):
        return f"a list of {_type_name(like[0] if like else 0)}s"
    return {bool: "a bool", int: "an integer", str: "a string"}.get(type(like), "a number")


def default_model_path() -> Path:
    return Path(str(importlib.resources.files("reconstruct") / "data" / DEFAULT_MODEL))


def load_model(path: str | os.PathLike | None = None) -> ReconstructionModel:
    """The model at ``path``, or the one shipped with the package when ``path`` is None."""
    path = default_model_path() if path is None else Path(path)
    return ReconstructionModel.from_dict(safe_load(path, MODEL_FORMAT), path)
