"""The training device and the renderer's host: device choice and explicit, differentiable staging.

The online renderer (``ltcrender.render``) is an OpenCL op on host (CPU) tensors. When the network
lives on a CUDA device, the tensors the renderer reads (maps, pattern) are copied to the host and its
image back to the device, once each way per step, and the gradients cross the other way in the
backward pass. :class:`Staging` is the one place that does it: host-bound copies land in pinned
memory and device-bound copies start from pinned memory with ``non_blocking``, and the host wall time
of every copy (forward and backward) is counted in :attr:`Staging.seconds`. On CUDA that time also
holds the wait for the GPU work queued before a device-to-host copy (which must finish first).
When the training device is the CPU, no copy is made and nothing is counted, so the CPU path is
bitwise the unstaged one; ``force=True`` makes the copies anyway (a same-device clone), which is how
the CPU tests exercise the staged path's autograd.
"""

from __future__ import annotations

import re
import time

import torch

from svbrdf_base.errors import InputError

DEVICE_PATTERN = re.compile(r"auto|cpu|cuda(:\d+)?")


def check_device_name(name: str) -> None:
    """InputError unless ``name`` is ``auto``, ``cpu``, ``cuda`` or ``cuda:N`` (syntax only)."""
    if not isinstance(name, str) or not DEVICE_PATTERN.fullmatch(name):
        raise InputError(f"config: device must be auto, cpu, cuda or cuda:N, got {name!r}")


def resolve_device(name: str, local_rank: int = 0) -> torch.device:
    """The ``torch.device`` of a device name: ``auto`` is CUDA where ``torch.cuda.is_available()``,
    else the CPU; plain ``cuda`` is ``cuda:local_rank`` (torchrun's ``LOCAL_RANK``, one GPU a rank).
    Asking for CUDA where there is none, or for a GPU index the machine lacks, is an InputError."""
    check_device_name(name)
    if name == "cpu" or (name == "auto" and not torch.cuda.is_available()):
        return torch.device("cpu")
    if not torch.cuda.is_available():
        raise InputError(f"device {name!r}: CUDA is not available on this machine (torch {torch.__version__}, "
                         f"built {'with' if torch.version.cuda else 'without'} CUDA); use device = \"cpu\" or \"auto\"")
    index = int(name.split(":")[1]) if ":" in name else local_rank
    count = torch.cuda.device_count()
    if index >= count:
        raise InputError(f"device {name!r}: GPU {index} requested, this machine has {count}")
    return torch.device("cuda", index)


def _copy(x: torch.Tensor, device: torch.device) -> torch.Tensor:
    if x.device == device:  # forced staging on one device: a real copy all the same
        return x.clone()
    if device.type == "cpu" and x.device.type == "cuda":
        out = torch.empty(x.shape, dtype=x.dtype, pin_memory=True)
        return out.copy_(x)  # synchronous: the renderer reads it right away
    if device.type == "cuda" and x.device.type == "cpu":
        return (x if x.is_pinned() else x.pin_memory()).to(device, non_blocking=True)
    return x.to(device)


class _Move(torch.autograd.Function):
    """``x`` copied to ``device``; the gradient copied back to ``x``'s device. Both timed."""

    @staticmethod
    def forward(ctx, x: torch.Tensor, device: torch.device, staging: Staging) -> torch.Tensor:
        ctx.source, ctx.staging = x.device, staging
        t = time.perf_counter()
        out = _copy(x, device)
        staging.seconds += time.perf_counter() - t
        return out

    @staticmethod
    def backward(ctx, grad: torch.Tensor):
        t = time.perf_counter()
        out = _copy(grad, ctx.source)
        ctx.staging.seconds += time.perf_counter() - t
        return out, None, None


class Staging:
    """Differentiable copies between the training ``device`` and the renderer's host (module docstring)."""

    def __init__(self, device: torch.device | str, force: bool = False) -> None:
        self.device = torch.device(device)
        self.host = torch.device("cpu")
        self.force = force
        self.seconds = 0.0  # host wall time of every copy so far, forward and backward

    @property
    def active(self) -> bool:
        return self.force or self.device.type != "cpu"

    def _move(self, x: torch.Tensor, device: torch.device) -> torch.Tensor:
        if not self.active or (x.device == device and not self.force):
            return x
        if x.requires_grad:
            return _Move.apply(x, device, self)
        return _Move.forward(_NoContext(), x, device, self)

    def to_host(self, x: torch.Tensor) -> torch.Tensor:
        """``x`` on the CPU for the OpenCL renderer (pinned when it comes from CUDA)."""
        return self._move(x, self.host)

    def to_device(self, x: torch.Tensor) -> torch.Tensor:
        """``x`` on the training device."""
        return self._move(x, self.device)


class _NoContext:
    """Stands in for autograd's context when a tensor without gradient is moved."""


__all__ = ["Staging", "resolve_device", "check_device_name"]
