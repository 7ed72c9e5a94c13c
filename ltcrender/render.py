"""``ltcrender.render``: the differentiable online renderer and the exact reference, one entry point.

Modelled on nvdiffrast's ops: a private ``autograd.Function`` whose forward and backward only
call kernels (``ltcrender.ltc``), and a public function that documents every tensor, checks its
inputs and picks the kernel.
"""

from __future__ import annotations

import functools

import numpy as np
import torch

from . import ltc
from .geometry import CaptureSetup
from .tables import LTCTable

NORMAL_TOLERANCE = 1e-3  # |n| must be 1 within this


@functools.cache
def default_table() -> LTCTable:
    """The table shipped with the package (loaded once)."""
    return LTCTable.load()


class _LTCRender(torch.autograd.Function):
    """Forward and backward of the LTC renderer; gradients reach the pattern only."""

    @staticmethod
    def forward(ctx, pattern, svbrdf, setup, table, opts):  # type: ignore[override]
        image, state = ltc.forward(svbrdf.detach().numpy(), pattern.detach().numpy(), setup, table, opts)
        ctx.state = state
        return torch.from_numpy(image)

    @staticmethod
    def backward(ctx, grad_image):  # type: ignore[override]
        grad = ltc.backward(ctx.state, grad_image.detach().contiguous().numpy())
        return torch.from_numpy(grad), None, None, None, None


def _as_numpy(t: torch.Tensor) -> np.ndarray | None:
    """A CPU float tensor's array (no copy), else None."""
    if t.device.type != "cpu" or t.dtype not in (torch.float32, torch.float64):
        return None
    return t.detach().numpy()


def _svbrdf_surely_valid(svbrdf: torch.Tensor) -> bool:
    """A fast single pass of numpy reductions that only says True where the full checks of
    check_svbrdf must pass: channels 3:10 in [0, 1] and squared normal lengths well inside the
    tolerance (a margin of 1e-6 of it covers the rounding of the lengths). NaN propagates through
    the minima and maxima, and infinities leave the ranges, so both fail here too."""
    a = _as_numpy(svbrdf)
    if a is None:
        return False
    rest = a[:, 3:10]
    if not (rest.min() >= 0 and rest.max() <= 1):
        return False
    n = a[:, 0:3]
    sq = n[:, 0] * n[:, 0] + n[:, 1] * n[:, 1] + n[:, 2] * n[:, 2]
    tol = NORMAL_TOLERANCE * (1 - 1e-6)
    return bool((1 - tol) ** 2 <= sq.min() and sq.max() <= (1 + tol) ** 2)


def check_svbrdf(svbrdf: torch.Tensor, name: str = "svbrdf") -> None:
    """Raise ValueError unless ``svbrdf`` is a finite [B, 10, H, W] map stack with unit normals
    and albedos and roughness in [0, 1]."""
    if not isinstance(svbrdf, torch.Tensor):
        raise ValueError(f"{name}: expected a torch.Tensor, got {type(svbrdf).__name__}")
    if svbrdf.dim() != 4 or svbrdf.shape[1] != 10:
        raise ValueError(f"{name}: expected shape [B, 10, H, W], got {list(svbrdf.shape)}")
    if svbrdf.numel() == 0:
        raise ValueError(f"{name}: is empty ({list(svbrdf.shape)})")
    if not svbrdf.dtype.is_floating_point:
        raise ValueError(f"{name}: expected a floating-point tensor, got {svbrdf.dtype}")
    if _svbrdf_surely_valid(svbrdf):  # the common case, without the passes below
        return
    if not torch.isfinite(svbrdf).all():
        raise ValueError(f"{name}: contains NaN or infinite values")
    length = svbrdf[:, 0:3].norm(dim=1)
    if (length - 1).abs().max() > NORMAL_TOLERANCE:
        raise ValueError(f"{name}: normals (channels 0:3) must have unit length, found lengths "
                         f"from {length.min().item():.4g} to {length.max().item():.4g}")
    rest = svbrdf[:, 3:10]
    if rest.min() < 0 or rest.max() > 1:
        raise ValueError(f"{name}: albedos and roughness (channels 3:10) must lie in [0, 1]")


def check_pattern(pattern: torch.Tensor, name: str = "pattern") -> None:
    if not isinstance(pattern, torch.Tensor):
        raise ValueError(f"{name}: expected a torch.Tensor, got {type(pattern).__name__}")
    if pattern.dim() != 3 or pattern.shape[0] != 3 or min(pattern.shape[1:]) < 1:
        raise ValueError(f"{name}: expected shape [3, Hp, Wp], got {list(pattern.shape)}")
    if not pattern.dtype.is_floating_point:
        raise ValueError(f"{name}: expected a floating-point tensor, got {pattern.dtype}")
    a = _as_numpy(pattern)
    if a is not None and a.min() >= 0 and a.max() <= 1:  # also finite: NaN propagates to min and max
        return
    if not torch.isfinite(pattern).all():
        raise ValueError(f"{name}: contains NaN or infinite values")
    if pattern.min() < 0 or pattern.max() > 1:
        raise ValueError(f"{name}: values must lie in [0, 1], found {pattern.min().item():.4g} "
                         f"to {pattern.max().item():.4g}")


def render(svbrdf: torch.Tensor, pattern: torch.Tensor, setup: CaptureSetup | None = None,
           method: str = "ltc", table: LTCTable | None = None, *, options: ltc.LTCOptions | None = None,
           supersample: int | None = None) -> torch.Tensor:
    """Render the photograph of SVBRDFs lit by a patterned screen (linear radiance at the camera).

    Args:
        svbrdf: ``[B, 10, H, W]`` float32 (float64 with ``options.precision="double"``), CPU, in
            the layout of CONVENTIONS section 2: unit normals, albedos and roughness in [0, 1].
            Never differentiated: a tensor that requires grad is refused.
        pattern: ``[3, Hp, Wp]`` float, CPU, values in [0, 1]; row 0 is the screen's +y edge,
            column 0 its -x edge. With ``method="ltc"`` the result is differentiable in it;
            ``method="exact"`` is not, and refuses a pattern that requires grad.
        setup: the capture geometry (``CaptureSetup()`` when None).
        method: ``"ltc"``, the online renderer of the paper (OpenCL); ``"exact"``, Eq. 1 by
            brute force over every screen texel (OpenCL, ``ltcrender.exact``).
        table: the LTC table (the shipped one when None); ``method="ltc"`` only.
        options: ``ltc.LTCOptions`` (fetch strategy, diffuse-gradient truncation, precision).
        supersample: screen sub-samples per axis for ``method="exact"`` (automatic when None).

    Returns:
        ``[B, 3, H, W]`` linear radiance, float32 (float64 for the double build).
    """
    setup = setup or CaptureSetup()
    check_svbrdf(svbrdf)
    check_pattern(pattern)
    if svbrdf.requires_grad:
        raise ValueError("svbrdf: requires grad, but render() gives gradients with respect to the "
                         "pattern only; pass svbrdf.detach() if the maps are data")
    if method == "exact":
        from .exact import render_exact

        if pattern.requires_grad:
            raise ValueError("pattern: requires grad, but method='exact' is not differentiable; use "
                             "method='ltc', or pass pattern.detach() to render it as data")
        precision = options.precision if options else "float"
        return render_exact(svbrdf, pattern, setup, supersample=supersample, precision=precision)
    if method != "ltc":
        raise ValueError(f"method: expected 'ltc' or 'exact', got {method!r}")
    options = options or ltc.LTCOptions()
    dtype = torch.float64 if options.precision == "double" else torch.float32
    table = table or default_table()
    return _LTCRender.apply(pattern.to(dtype).contiguous(), svbrdf.to(dtype).contiguous(), setup, table, options)


__all__ = ["render", "check_svbrdf", "check_pattern", "default_table"]
