"""A trained model: network, light pattern and capture geometry, saved and loaded safely.

Files are written with ``torch.save`` and read with ``torch.load(weights_only=True)``: plain
tensors, numbers, strings, lists and dicts only, so loading a file never runs code from it.
"""

from __future__ import annotations

import importlib.resources
import os
from pathlib import Path

import torch

from ltcrender.errors import InputError
from ltcrender.geometry import CaptureSetup

from .imageio import atomic_write
from .network import SVBRDFNet

MODEL_FORMAT = "svbrdf-model/1"
CHECKPOINT_FORMAT = "svbrdf-train/1"
DEFAULT_MODEL = "model.pt"


def safe_load(path: str | os.PathLike, expected_format: str) -> dict:
    """``torch.load(weights_only=True)`` with every failure turned into one-line InputError."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # pickle errors, zip errors, refused globals: all a bad file
        detail = str(exc).strip().splitlines()[0][:160] if str(exc).strip() else type(exc).__name__
        raise InputError(f"{path}: not a readable {expected_format} file ({detail})") from None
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
        self.net = net.eval()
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
        ``svbrdf [B, 10, H, W]`` float32 (CONVENTIONS section 2)."""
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
        try:
            net = SVBRDFNet(**data["net_config"])
            net.load_state_dict(data["net"])
            pattern = data["pattern"]
            setup = CaptureSetup.from_dict(data["setup"])
        except (KeyError, TypeError, ValueError, RuntimeError) as exc:
            detail = str(exc).strip().splitlines()[0][:160]
            raise InputError(f"{path}: model file is incomplete or inconsistent ({detail})") from None
        if not isinstance(pattern, torch.Tensor) or pattern.dim() != 3 or pattern.shape[0] != 3:
            raise InputError(f"{path}: model file has no [3, H, W] pattern")
        return cls(net, pattern.float(), setup, data.get("info", {}))


def default_model_path() -> Path:
    return Path(str(importlib.resources.files("reconstruct") / "data" / DEFAULT_MODEL))


def load_model(path: str | os.PathLike | None = None) -> ReconstructionModel:
    """The model at ``path``, or the one shipped with the package when ``path`` is None."""
    path = default_model_path() if path is None else Path(path)
    return ReconstructionModel.from_dict(safe_load(path, MODEL_FORMAT), path)
