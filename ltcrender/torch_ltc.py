"""The LTC renderer of ``kernels/ltc_render.cl`` written again in torch, differentiated by autograd.

This is the oracle the OpenCL forward and backward are tested against, and the baseline the
benchmark compares with: what a user would otherwise write. It follows the kernels step by step
(same frames, table lookup, horizon clipping, fetch strategy, pyramid and trilinear fetch), so the
two agree to float rounding; the maths is only shared through the formulas, not the code.

It reads the capture geometry from :class:`CaptureSetup` itself, not from the scene vector the
kernels get (``ltc.scene_params``): that packing is part of what it checks. The plain constants
(the pyramid's taps, ``FETCH_TIE``, ``PEAK_EPS``, the fetch modes, the table's stride) come from
``ltcrender.kernel_interface``, the one definition the kernels are built with: a copy here would
only test that two literals are equal, while the oracle is there to check the maths.
"""

from __future__ import annotations

import math

import torch

from .geometry import CaptureSetup
from .kernel_interface import FETCH_TIE, FETCHES, PEAK_EPS, PYRAMID_TAPS, TABLE_STRIDE
from .ltc import LTCOptions, pyramid_layout
from .tables import LTCTable


def _down_matrix(size: int, out: int, dtype, device=None) -> torch.Tensor:
    """[out, size] the renormalised 4-tap decimation along one axis."""
    m = torch.zeros(out, size, dtype=dtype, device=device)
    for o in range(out):
        for t, w in enumerate(PYRAMID_TAPS):
            x = 2 * o - 1 + t
            if 0 <= x < size:
                m[o, x] = w
    return m / m.sum(dim=1, keepdim=True)


def pyramid(pattern: torch.Tensor) -> list[torch.Tensor]:
    """Levels ``[3, H_k, W_k]`` of the filtered pyramid (kernels/pyramid.cl), differentiable."""
    layout = pyramid_layout(pattern.shape[1], pattern.shape[2])
    levels = [pattern]
    for (w0, h0, _), (w1, h1, _) in zip(layout[:-1], layout[1:], strict=True):
        dy = _down_matrix(int(h0), int(h1), pattern.dtype, pattern.device)
        dx = _down_matrix(int(w0), int(w1), pattern.dtype, pattern.device)
        levels.append(dy @ levels[-1] @ dx.T)
    return levels


def _lookup(table: LTCTable, r: torch.Tensor, cos_t: torch.Tensor):
    n = table.size
    packed = torch.from_numpy(table.packed()).to(r.device, r.dtype)
    fr = r.clamp(0, 1) * (n - 1)
    fu = torch.sqrt((1 - cos_t).clamp(0, 1)) * (n - 1)
    i0 = torch.clamp(torch.floor(fr), max=n - 2).long()
    j0 = torch.clamp(torch.floor(fu), max=n - 2).long()
    tr, tu = (fr - i0)[:, None], (fu - j0)[:, None]
    v = ((1 - tr) * (1 - tu) * packed[i0 * n + j0] + (1 - tr) * tu * packed[i0 * n + j0 + 1]
         + tr * (1 - tu) * packed[(i0 + 1) * n + j0] + tr * tu * packed[(i0 + 1) * n + j0 + 1])
    assert v.shape[1] == TABLE_STRIDE
    return v


def _view_frame(n: torch.Tensor, v: torch.Tensor):
    t = v - n * (n * v).sum(-1, keepdim=True)
    length = t.norm(dim=-1, keepdim=True)
    a = torch.where((n[:, 0].abs() < 0.9)[:, None], torch.tensor([1.0, 0, 0], dtype=n.dtype, device=n.device),
                    torch.tensor([0, 1.0, 0], dtype=n.dtype, device=n.device))
    fallback = torch.nn.functional.normalize(torch.cross(a, n, dim=-1), dim=-1)
    x_axis = torch.where(length > 1e-6, t / length.clamp_min(1e-30), fallback)
    y_axis = torch.cross(n, x_axis, dim=-1)
    return x_axis, y_axis


def _clipped_integral(q: torch.Tensor, eps: float):
    """Form factor vectors of quads ``q [N, 4, 3]`` clipped to z >= 0 (polygon.h)."""
    slots, valid = [], []
    for i in range(4):
        a, b = q[:, i], q[:, (i + 1) % 4]
        a_in, b_in = a[:, 2] >= 0, b[:, 2] >= 0
        t = (a[:, 2] / (a[:, 2] - b[:, 2]).where(a_in != b_in, torch.ones_like(a[:, 2])))[:, None]
        p = a + t * (b - a)
        p = torch.cat([p[:, :2], torch.zeros_like(p[:, 2:])], dim=1)
        slots += [a, p]
        valid += [a_in, a_in != b_in]
    slots = torch.stack(slots, 1)  # [N, 8, 3]
    valid = torch.stack(valid, 1)  # [N, 8]
    count = valid.sum(1)
    unit = torch.nn.functional.normalize(slots, dim=-1)
    ff = torch.zeros_like(q[:, 0])
    # each valid slot connects to the next valid one (cyclically)
    for i in range(8):
        nxt = torch.full_like(count, -1)
        for k in range(7, 0, -1):
            j = (i + k) % 8
            nxt = torch.where(valid[:, j], torch.full_like(nxt, j), nxt)
        a = unit[:, i]
        b = unit[torch.arange(len(q), device=q.device), nxt.clamp_min(0)]
        c = torch.cross(b, a, dim=-1)
        s = c.norm(dim=-1, keepdim=True)
        theta = torch.atan2(s, (a * b).sum(-1, keepdim=True))
        edge = torch.where(s > eps, c * theta / s.clamp_min(1e-30), c)
        ff = ff + torch.where((valid[:, i] & (nxt >= 0) & (count >= 3))[:, None], edge, torch.zeros_like(edge))
    return ff / (2 * math.pi)


def _plane_uv(q: torch.Tensor, p: torch.Tensor) -> torch.Tensor:
    e1, e2, d = q[:, 1] - q[:, 0], q[:, 3] - q[:, 0], p - q[:, 0]
    a, b, c = (e1 * e1).sum(-1), (e1 * e2).sum(-1), (e2 * e2).sum(-1)
    r1, r2 = (d * e1).sum(-1), (d * e2).sum(-1)
    det = a * c - b * b
    return torch.stack([(c * r1 - b * r2) / det, (a * r2 - b * r1) / det], -1)


def weight_peak(plane_normal: torch.Tensor, plane_offset: torch.Tensor) -> torch.Tensor:
    """``[N, 3]`` points where the fetch weight of Eq. 4, ``max(p.z, 0) |n.p| / |p|^4``, peaks on
    the planes ``n.p = offset`` (``plane_normal [N, 3]`` unit, ``plane_offset [N]``): the foot point
    moved towards +z by ``D sin / (sqrt(4 c^2 + 3 sin^2) + 2 c)`` (kernels/ltc_shade_terms.h)."""
    n_out = plane_normal * torch.where(plane_offset < 0, -1.0, 1.0).to(plane_normal.dtype)[:, None]
    c = n_out[:, 2]
    e = -n_out * c[:, None]
    e[:, 2] += 1
    sin2 = (e * e).sum(-1).clamp_min(0)
    grow = plane_offset.abs() / (torch.sqrt(4 * c * c + 3 * sin2) + 2 * c).clamp_min(PEAK_EPS)
    return plane_normal * plane_offset[:, None] + e * grow[:, None]


def _fetch_point(q: torch.Tensor, mode: int, n_levels: int, texels: int,
                 opts: LTCOptions, lod_scale: float | torch.Tensor, eps: float) -> torch.Tensor:
    e1, e2 = q[:, 1] - q[:, 0], q[:, 3] - q[:, 0]
    nrm = torch.cross(e1, e2, dim=-1)
    area = nrm.norm(dim=-1)
    np_ = nrm / area[:, None]
    signed = (np_ * q[:, 0]).sum(-1)
    lod_max = float(n_levels - 1)
    lod = torch.log2((lod_scale * signed.abs() / area.sqrt() * texels).clamp_min(1.0)).clamp(0, lod_max)
    foot = np_ * signed[:, None]
    if mode == FETCHES["original"]:
        uv = _plane_uv(q, foot).clamp(0, 1)
        return torch.cat([uv, lod[:, None]], -1)
    if mode == FETCHES["peak"]:
        p_it = weight_peak(np_, signed)
    else:
        den = np_[:, 2]  # the cosine's average direction, +z, met with the light plane
        ok = (den.abs() > eps) & (signed / torch.where(den == 0, torch.ones_like(den), den) > 0)
        z_axis = torch.zeros_like(foot)
        z_axis[:, 2] = signed / torch.where(ok, den, torch.ones_like(den))
        p_it = torch.where(ok[:, None], z_axis, foot)
    uv_it = _plane_uv(q, p_it)
    uv5 = uv_it.clamp(0, 1)
    p5 = q[:, 0] + uv5[:, :1] * e1 + uv5[:, 1:] * e2

    def weight(p):
        d2 = (p * p).sum(-1)
        return p[:, 2].clamp_min(0) * (np_ * p).sum(-1).abs() / (d2 * d2)

    best = weight(p5)
    choice = torch.zeros(len(q), dtype=torch.long, device=q.device)
    for k in range(4):  # a corner wins only by more than FETCH_TIE (kernels/ltc_shade_terms.h)
        w = weight(q[:, k])
        better = w > best * (1 + FETCH_TIE)
        best = torch.where(better, w, best)
        choice = torch.where(better, torch.full_like(choice, k + 1), choice)
    corner_uv = torch.tensor([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=q.dtype, device=q.device)
    uv = torch.where((choice == 0)[:, None], uv5, corner_uv[(choice - 1).clamp_min(0)])
    dist = (uv_it - uv5).norm(dim=-1)
    bias = dist * lod_max / (opts.bias_max * lod.clamp_min(1e-3)) * (lod_max - lod)
    lod = torch.where(choice == 0, torch.minimum(lod + bias, torch.full_like(lod, lod_max)), lod)
    return torch.cat([uv, lod[:, None]], -1)


def _trilinear(levels: list[torch.Tensor], f: torch.Tensor) -> torch.Tensor:
    """RGB ``[N, 3]`` at fetches ``f [N, 3] = (u, v, lod)`` (pyramid.h pyramid_fetch)."""
    n_levels = len(levels)
    lod = f[:, 2].clamp(0, n_levels - 1)
    k0 = torch.clamp(torch.floor(lod), max=n_levels - 1).long()
    k1 = torch.clamp(k0 + 1, max=n_levels - 1)
    w1 = lod - k0
    out = torch.zeros(len(f), 3, dtype=f.dtype, device=f.device)
    u, v = f[:, 0].clamp(0, 1), f[:, 1].clamp(0, 1)
    for k, level in enumerate(levels):
        wl = (k0 == k) * (1 - w1) + (k1 == k) * w1
        if not bool((wl != 0).any()):
            continue
        _, h, w = level.shape
        x, y = u * w - 0.5, v * h - 0.5
        fx, fy = torch.floor(x), torch.floor(y)
        tx, ty = x - fx, y - fy
        x0, x1 = fx.long().clamp(0, w - 1), (fx.long() + 1).clamp(0, w - 1)
        y0, y1 = fy.long().clamp(0, h - 1), (fy.long() + 1).clamp(0, h - 1)
        flat = level.reshape(3, -1)
        for xi, yi, wt in ((x0, y0, (1 - tx) * (1 - ty)), (x1, y0, tx * (1 - ty)),
                           (x0, y1, (1 - tx) * ty), (x1, y1, tx * ty)):
            out = out + (wl * wt)[:, None] * flat[:, yi * w + xi].T
    return out


def render_torch(svbrdf: torch.Tensor, pattern: torch.Tensor, setup: CaptureSetup | None = None,
                 table: LTCTable | None = None, options: LTCOptions | None = None) -> torch.Tensor:
    """``[B, 3, H, W]`` image of ``svbrdf [B, 10, H, W]`` under ``pattern [3, Hp, Wp]``; autograd
    gives its gradient with respect to ``pattern`` (and, unlike the OpenCL op, the maps)."""
    from .render import default_table

    setup = setup or CaptureSetup()
    table = table or default_table()
    opts = options or LTCOptions()
    dtype = pattern.dtype
    device = pattern.device  # every tensor it makes lives there: the oracle runs on a GPU as it is
    eps = 1e-12 if dtype == torch.float64 else 1e-7
    b, _, h, w = svbrdf.shape
    maps = svbrdf.permute(0, 2, 3, 1).reshape(-1, 10).to(device, dtype)
    n, kd, r, ks = maps[:, 0:3], maps[:, 3:6], maps[:, 6], maps[:, 7:10]
    pts = torch.from_numpy(setup.surface_points(h, w)).to(device, dtype).reshape(1, -1, 3)
    pts = pts.expand(b, -1, -1).reshape(-1, 3)
    cam = torch.from_numpy(setup.camera_position()).to(device, dtype)
    v = torch.nn.functional.normalize(cam - pts, dim=-1)
    cos_v = (n * v).sum(-1)
    x_axis, y_axis = _view_frame(n, v)
    corners = torch.from_numpy(setup.light_corners()).to(device, dtype)
    rel = corners[None] - pts[:, None]  # [N, 4, 3]
    q = torch.stack([(rel * x_axis[:, None]).sum(-1), (rel * y_axis[:, None]).sum(-1),
                     (rel * n[:, None]).sum(-1)], -1)
    e = _lookup(table, r, cos_v)
    qt = torch.stack([e[:, None, 0] * q[..., 0] + e[:, None, 1] * q[..., 2], q[..., 1],
                      e[:, None, 2] * q[..., 0] + e[:, None, 3] * q[..., 2]], -1)
    layout = pyramid_layout(pattern.shape[1], pattern.shape[2])
    texels = max(pattern.shape[1:])
    mode = FETCHES[opts.fetch]
    levels = pyramid(pattern)
    diffuse_levels = levels if opts.diffuse_gradient else [lv.detach() for lv in levels]
    ff_s = _clipped_integral(qt, eps)
    e_spec = ff_s[:, 2].clamp_min(0)
    spec_scale = opts.lod_scale + (opts.lod_scale_rough - opts.lod_scale) * r  # linear in the roughness
    fs = _fetch_point(qt, mode, len(layout), texels, opts, spec_scale, eps)
    delta = 1 / (1 + torch.exp(-2 * (opts.delta_a * cos_v + opts.delta_b)))
    spec_w = setup.intensity * (delta * e_spec)[:, None] * (ks * e[:, 4:5] + (1 - ks) * e[:, 5:6])
    ff_d = _clipped_integral(q, eps)
    e_diff = ff_d[:, 2].clamp_min(0)
    fd = _fetch_point(q, mode, len(layout), texels, opts, opts.lod_scale_diffuse, eps)
    diff_w = setup.intensity * e_diff[:, None] * kd
    color = spec_w * _trilinear(levels, fs) + diff_w * _trilinear(diffuse_levels, fd)
    color = torch.where((cos_v > 0)[:, None], color, torch.zeros_like(color))
    return color.reshape(b, h, w, 3).permute(0, 3, 1, 2).contiguous()


__all__ = ["render_torch", "pyramid", "weight_peak"]
