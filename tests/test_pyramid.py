"""The filtered pattern pyramid (kernels/pyramid.cl, ltcrender.ltc.pyramid_layout / read_pyramid).

Checks: the layout's level sizes; the OpenCL levels against the torch oracle
(ltcrender.torch_ltc.pyramid); exact invariants (a constant stays constant, the mean is kept up
to the border renormalisation); and the adjoint kernel by dot-product tests, <down x, y> ==
<x, adjoint y>, level by level and through the whole chain.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from ltcrender import ltc, runtime, torch_ltc

SIZES = [(8, 8), (16, 4), (4, 16), (6, 10), (5, 7), (1, 9), (9, 1), (3, 3), (1, 1), (17, 12)]  # (H, W)
TOL = {"float": 1e-6, "double": 1e-12}


def rng(seed: int = 0) -> np.random.Generator:
    return np.random.default_rng(seed)


# ------------------------------------------------------------------------------ layout

@pytest.mark.parametrize("hw, sizes", [
    ((8, 8), [(8, 8), (4, 4), (2, 2), (1, 1)]),
    ((4, 16), [(16, 4), (8, 2), (4, 1), (2, 1), (1, 1)]),  # rows are (width, height)
    ((5, 3), [(3, 5), (2, 3), (1, 2), (1, 1)]),
    ((1, 7), [(7, 1), (4, 1), (2, 1), (1, 1)]),
    ((6, 10), [(10, 6), (5, 3), (3, 2), (2, 1), (1, 1)]),
    ((1, 1), [(1, 1)]),
    ((2, 1), [(1, 2), (1, 1)]),
])
def test_pyramid_layout_sizes(hw, sizes):
    layout = ltc.pyramid_layout(*hw)
    assert layout.dtype == np.int32 and layout.shape == (len(sizes), 3)
    assert [tuple(map(int, r[:2])) for r in layout] == sizes
    offsets = np.cumsum([0] + [3 * w * h for w, h in sizes])
    np.testing.assert_array_equal(layout[:, 2], offsets[:-1])
    assert ltc.pyramid_size(layout) == offsets[-1]


@pytest.mark.parametrize("h", range(1, 34))
def test_pyramid_layout_general(h):
    for w in (1, 2, 3, 31, 32, 33):
        layout = ltc.pyramid_layout(h, w)
        assert tuple(layout[0, :2]) == (w, h) and tuple(layout[-1, :2]) == (1, 1)
        assert len(layout) == math.ceil(math.log2(max(h, w))) + 1
        for (w0, h0, o0), (w1, h1, o1) in zip(layout[:-1], layout[1:], strict=True):
            assert (w1, h1) == (max(1, -(-w0 // 2)), max(1, -(-h0 // 2)))
            assert o1 == o0 + 3 * w0 * h0


# ------------------------------------------------------------------------------ against the oracle

@pytest.mark.parametrize("precision", ["float", "double"])
@pytest.mark.parametrize("hw", SIZES)
def test_levels_match_torch_oracle(hw, precision):
    pattern = rng(hash(hw) % 1000).random((3, *hw))
    levels = ltc.read_pyramid(pattern, precision)
    dtype = torch.float64 if precision == "double" else torch.float32
    oracle = torch_ltc.pyramid(torch.from_numpy(pattern).to(dtype))
    layout = ltc.pyramid_layout(*hw)
    assert len(levels) == len(oracle) == len(layout)
    for k, (a, b, (w, h, _)) in enumerate(zip(levels, oracle, layout, strict=True)):
        assert a.shape == (3, h, w) and a.dtype == runtime.real_dtype(precision)
        np.testing.assert_allclose(a, b.numpy(), rtol=0, atol=TOL[precision], err_msg=f"level {k}")
    np.testing.assert_array_equal(levels[0], pattern.astype(levels[0].dtype))  # level 0 is the pattern


# ------------------------------------------------------------------------------ invariants

@pytest.mark.parametrize("precision", ["float", "double"])
@pytest.mark.parametrize("hw", [(8, 8), (13, 7), (1, 5), (6, 1), (32, 20)])
def test_constant_pattern_stays_constant(hw, precision):
    """The taps dropped at the borders are renormalised away: a constant screen is not darkened at
    its edges, at any level. Values with few mantissa bits come out exactly; any value within
    rounding (four ulps per level: each level re-rounds the one below)."""
    real = runtime.real_dtype(precision)
    for c in (0.0, 0.25, 0.75, 1.0):
        for k, level in enumerate(ltc.read_pyramid(np.full((3, *hw), c), precision)):
            assert (level == real.type(c)).all(), f"c={c}, level {k}: {level.min()} .. {level.max()}"
    values = rng(1).random(3)
    pattern = np.broadcast_to(values[:, None, None], (3, *hw)).astype(real)
    for k, level in enumerate(ltc.read_pyramid(pattern, precision)):
        for ch in range(3):
            v = pattern[ch, 0, 0]
            assert np.abs(level[ch] - v).max() <= 4 * k * np.spacing(v), f"level {k}, channel {ch}"


def mean_change_bound(h: int, w: int) -> float:
    """Bound on |mean(level k+1) - mean(level k)| per unit of the level's value range.

    Away from the borders every input texel gets total weight 1/4 (1/2 per axis), so the mean is
    kept; renormalising the border outputs moves weight between the three outermost texels of
    each side: per axis, each input's weight deviates from 1/2 by (-1/14, 3/56, 1/56) on each
    side, sum of |deviation| = 2/7 per axis. The deviations sum to zero, so the mean moves by at
    most (range / 2) * sum|r_y r_x - 1| / (H W) with r = 1 + 2 deviation, i.e.
    range * (2/7 / H + 2/7 / W + (4/7)^2 / (2 H W))."""
    return 2 / 7 / h + 2 / 7 / w + (4 / 7) ** 2 / (2 * h * w)


@pytest.mark.parametrize("precision", ["float", "double"])
@pytest.mark.parametrize("hw", [(8, 8), (32, 16), (4, 64), (1, 16)])
def test_mean_preserved_within_border_effect(hw, precision):
    pattern = rng(2).random((3, *hw))
    levels = ltc.read_pyramid(pattern, precision)
    slack = 1e-6 if precision == "float" else 1e-13
    for k in range(len(levels) - 1):
        a, b = levels[k].astype(np.float64), levels[k + 1].astype(np.float64)
        for ch in range(3):
            bound = mean_change_bound(*a.shape[1:]) * (a[ch].max() - a[ch].min())
            assert abs(b[ch].mean() - a[ch].mean()) <= bound + slack, f"level {k}, channel {ch}"


@pytest.mark.parametrize("precision", ["float", "double"])
@pytest.mark.parametrize("hw", [(8, 8), (16, 32), (64, 8)])
def test_mean_preserved_exactly_away_from_borders(hw, precision):
    """A pattern that is zero on the three outermost texels of every side has the same mean at
    level 1 (to rounding): the renormalisation only touches those texels. A bright border, by
    contrast, does move the mean (the effect the bound above describes is real)."""
    pattern = np.zeros((3, *hw))
    pattern[:, 3:-3, 3:-3] = rng(3).random((3, hw[0] - 6, hw[1] - 6))
    level1 = ltc.read_pyramid(pattern, precision)[1].astype(np.float64)
    tol = 1e-6 if precision == "float" else 1e-14
    np.testing.assert_allclose(level1.mean(axis=(1, 2)), pattern.mean(axis=(1, 2)), rtol=0, atol=tol)
    border = np.zeros((3, *hw))
    border[:, :, 0] = 1.0
    level1 = ltc.read_pyramid(border, precision)[1].astype(np.float64)
    assert (np.abs(level1.mean(axis=(1, 2)) - border.mean(axis=(1, 2))) > 1e-3).all()


# ------------------------------------------------------------------------------ the adjoint

def run_level_kernel(name: str, buffer: np.ndarray, layout: np.ndarray, level: int, precision: str) -> np.ndarray:
    """Run pyramid_down or pyramid_down_adjoint for one level on a whole pyramid-shaped buffer."""
    import pyopencl as cl

    real = runtime.real_dtype(precision)
    host = np.ascontiguousarray(buffer, real)
    dev = runtime.empty_device(host.nbytes)
    cl.enqueue_copy(runtime.get_runtime().queue, dev, host)
    levels = runtime.to_device(layout)
    index = level + 1 if name == "pyramid_down" else level  # the launch covers the written level
    w, h, _ = layout[index]
    ltc._launch(ltc._kernels(precision)[name], 3 * int(w) * int(h), dev, levels, np.int32(level))
    out = np.empty_like(host)
    runtime.from_device(dev, out)
    return out.astype(np.float64)


def level_slice(layout: np.ndarray, k: int) -> slice:
    w, h, off = (int(x) for x in layout[k])
    return slice(off, off + 3 * w * h)


@pytest.mark.parametrize("precision", ["double", "float"])
@pytest.mark.parametrize("hw", [(8, 8), (6, 10), (5, 7), (1, 9), (17, 12), (2, 3)])
def test_adjoint_dot_product_per_level(hw, precision):
    """<down(x), y> == <x, adjoint(y)> for random x at level k and y at level k+1, for every level,
    with both kernels run on buffers holding random values elsewhere (the kernels must touch only
    their two levels; the adjoint adds to what level k holds)."""
    layout = ltc.pyramid_layout(*hw)
    size = ltc.pyramid_size(layout)
    tol = 1e-12 if precision == "double" else 2e-5
    g = rng(4)
    for k in range(len(layout) - 1):
        src, dst = level_slice(layout, k), level_slice(layout, k + 1)
        buf = g.random(size)
        down = run_level_kernel("pyramid_down", buf, layout, k, precision)
        untouched = np.ones(size, bool)
        untouched[dst] = False
        np.testing.assert_array_equal(down[untouched], buf.astype(runtime.real_dtype(precision))[untouched])
        x, dx = buf[src], down[dst]
        buf2 = g.standard_normal(size)
        adj = run_level_kernel("pyramid_down_adjoint", buf2, layout, k, precision)
        base = buf2.astype(runtime.real_dtype(precision)).astype(np.float64)
        untouched = np.ones(size, bool)
        untouched[src] = False
        np.testing.assert_array_equal(adj[untouched], base[untouched])
        y, aty = base[dst], adj[src] - base[src]
        lhs, rhs = float(dx @ y), float(x.astype(runtime.real_dtype(precision)) @ aty)
        assert lhs == pytest.approx(rhs, rel=tol, abs=tol), f"level {k}"
        # and against the oracle's autograd (the vector-Jacobian product of one level)
        (w0, h0, _), (w1, h1, _) = layout[k], layout[k + 1]
        xt = torch.from_numpy(x.reshape(3, h0, w0)).requires_grad_(True)
        (yt,) = torch.autograd.grad(torch_ltc.pyramid(xt)[1], xt, torch.from_numpy(y.reshape(3, h1, w1)))
        np.testing.assert_allclose(aty, yt.numpy().ravel(), rtol=0, atol=tol)


@pytest.mark.parametrize("hw", [(8, 8), (6, 10), (13, 4)])
def test_adjoint_dot_product_whole_pyramid(hw):
    """The adjoint chain the backward pass runs (coarsest level first, each level adding to the one
    below) is the adjoint of building the pyramid: sum_k <P_k x, g_k> == <x, chain(g)>, double."""
    layout = ltc.pyramid_layout(*hw)
    size = ltc.pyramid_size(layout)
    g = rng(5)
    x = g.random((3, *hw))
    pyramid = np.concatenate([lv.ravel() for lv in ltc.read_pyramid(x, "double")])
    grads = g.standard_normal(size)
    buf = grads.copy()
    for k in range(len(layout) - 2, -1, -1):
        buf = run_level_kernel("pyramid_down_adjoint", buf, layout, k, "double")
    lhs = float(pyramid @ grads)
    rhs = float(x.ravel() @ buf[level_slice(layout, 0)])
    assert lhs == pytest.approx(rhs, rel=1e-12)
    # the oracle's autograd through all levels agrees
    xt = torch.from_numpy(x).requires_grad_(True)
    levels = torch_ltc.pyramid(xt)
    total = sum((lv.reshape(-1) * torch.from_numpy(grads[level_slice(layout, k)])).sum()
                for k, lv in enumerate(levels))
    (gt,) = torch.autograd.grad(total, xt)
    np.testing.assert_allclose(buf[level_slice(layout, 0)], gt.numpy().ravel(), rtol=0, atol=1e-12)
