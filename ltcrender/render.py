"""``ltcrender.render``: the differentiable online renderer and the exact reference, one entry point.

Modelled on nvdiffrast's ops: a private ``autograd.Function`` whose forward and backward only
call kernels (``ltcrender.ltc``), and a public function that documents every tensor, checks its
inputs and picks the kernel.
"""

from __future__ import annotations

import functools

import torch

from . import ltc
from .checks import check_pattern, check_svbrdf
from .geometry import CaptureSetup
from .tables import LTCTable


@functools.cache
def default_table() -> LTCTable:
    """The table shipped with the package (loaded once)."""
    return LTCTable.load()


class _LTCRender(torch.autograd.Function):
    """Forward and backward of the LTC renderer; gradients reach the pattern and, where
    ``maps_grad`` (decided by ``render``: the forward records more for it), the maps."""

    @staticmethod
    def forward(ctx, pattern, svbrdf, setup, table, opts, maps_grad):  # type: ignore[override]
        image, state = ltc.forward(svbrdf.detach().numpy(), pattern.detach().numpy(), setup, table, opts,
                                   maps_grad=maps_grad)
        ctx.state = state
        if maps_grad:
            ctx.save_for_backward(svbrdf)  # refuses a backward after svbrdf was changed in place
        return torch.from_numpy(image)

    @staticmethod
    def backward(ctx, grad_image):  # type: ignore[override]
        grad = grad_image.detach().contiguous().numpy()
        grad_pattern = grad_maps = None
        if ctx.needs_input_grad[0]:
            grad_pattern = torch.from_numpy(ltc.backward(ctx.state, grad))
        if ctx.needs_input_grad[1]:
            (svbrdf,) = ctx.saved_tensors
            grad_maps = torch.from_numpy(ltc.backward_maps(ctx.state, grad, svbrdf.detach().numpy()))
        return grad_pattern, grad_maps, None, None, None, None


def render(svbrdf: torch.Tensor, pattern: torch.Tensor, setup: CaptureSetup | None = None,
           method: str = "ltc", table: LTCTable | None = None, *, options: ltc.LTCOptions | None = None,
           supersample: int | None = None) -> torch.Tensor:
    """Render the photograph of SVBRDFs lit by a patterned screen (linear radiance at the camera).

    Args:
        svbrdf: ``[B, 10, H, W]`` float32 (float64 with ``options.precision="double"``), CPU, in
            the layout of docs/conventions.md section 2: unit normals, albedos and roughness in [0, 1].
            With ``method="ltc"`` the result is differentiable in it (all 10 channels; the normal's
            gradient is with respect to the 3 raw channels, which the renderer uses as given):
            analytic and per pixel, deterministic, piecewise where the renderer is (the fetch's
            choice among p1..p5 and the lit test are discontinuities the gradient does not see;
            ``ltcrender.ltc.backward_maps``). ``method="exact"`` refuses maps that require grad.
        pattern: ``[3, Hp, Wp]`` float, CPU, values in [0, 1]; row 0 is the screen's +y edge,
            column 0 its -x edge. With ``method="ltc"`` the result is differentiable in it;
            ``method="exact"`` is not, and refuses a pattern that requires grad.
        setup: the capture geometry (``CaptureSetup()`` when None).
        method: ``"ltc"``, the online renderer of the paper (OpenCL); ``"exact"``, Eq. 1 by
            brute force over every screen texel (OpenCL, ``ltcrender.exact``).
        table: the LTC table (the shipped one when None); ``method="ltc"`` only: the exact renderer
            uses the BRDF's default masking (``kernels/brdf.h``), so a table is refused there
            rather than silently ignored (a table fitted for another masking term would otherwise
            compare two different BRDFs).
        options: ``ltc.LTCOptions`` (fetch strategy, diffuse-gradient truncation, precision).
        supersample: screen sub-samples per axis for ``method="exact"`` (automatic when None).

    Returns:
        ``[B, 3, H, W]`` linear radiance, float32 (float64 for the double build).
    """
    setup = setup or CaptureSetup()
    for name, value in (("svbrdf", svbrdf), ("pattern", pattern)):
        if not isinstance(value, torch.Tensor):
            raise ValueError(f"{name}: expected a torch.Tensor, got {type(value).__name__}")
    check_svbrdf(svbrdf)
    check_pattern(pattern)
    if method == "exact":
        if table is not None:
            raise ValueError("table: used by method='ltc' only; method='exact' integrates the BRDF itself "
                             "(default masking)")
        from .exact import render_exact

        if svbrdf.requires_grad:
            raise ValueError("svbrdf: requires grad, but method='exact' is not differentiable; use "
                             "method='ltc', or pass svbrdf.detach() to render it as data")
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
    maps_grad = svbrdf.requires_grad and torch.is_grad_enabled()
    return _LTCRender.apply(pattern.to(dtype).contiguous(), svbrdf.to(dtype).contiguous(), setup, table, options,
                            maps_grad)


__all__ = ["render", "check_svbrdf", "check_pattern", "default_table"]
