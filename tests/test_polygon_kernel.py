"""kernels/polygon.h ``quad_cosine_integral``: the clamped-cosine integral E and the form factor
vector of a one-sided quad, against

* ``ltcrender.validation.polygon_cosine_integral`` (Lambert's formula written again in numpy),
* brute force: stratified area sampling of the quad (E = int cos / pi, F = int w / pi over the
  part above the horizon) and, for two quads, a grid of directions on the hemisphere with a
  ray-quad hit test,
* closed forms: the form factor of a rectangle seen from a point below one corner, a huge quad
  close above the point (E -> 1), and a small patch (E ~ cos cos' A / (pi d^2)),

including quads partly below the horizon (clipped to 3 or 5 vertices), entirely below, and
facing away (one-sided: E = 0 while the form factor vector flips sign).
"""

from __future__ import annotations

import math

import kernel_probes as kp
import numpy as np
import pytest

from ltcrender import validation


# ------------------------------------------------------------------ helpers
def unit(x):
    return x / np.linalg.norm(x, axis=-1, keepdims=True)


def rect(center, e1, e2):
    """Corners of the parallelogram center +- e1 +- e2, counter-clockwise seen from the side
    e1 x e2 points to."""
    c, e1, e2 = (np.asarray(a, float) for a in (center, e1, e2))
    return np.array([c - e1 - e2, c + e1 - e2, c + e1 + e2, c - e1 + e2])


def facing(corners):
    """True where the quad's front (the side its CCW normal points to) faces the origin."""
    normal = np.cross(corners[1] - corners[0], corners[3] - corners[0])
    return float(normal @ corners.mean(axis=0)) < 0


def area_sampled(corners, n=768, seed=0):
    """(E, F) of the quad's part above the horizon, whichever way it faces: stratified jittered
    area sampling of its two triangles, integrand (w.z, w) [w.z > 0] |cos'| / (pi d^2)."""
    rng = np.random.default_rng(seed)
    total_e, total_f = 0.0, np.zeros(3)
    for a, b, c in ((corners[0], corners[1], corners[2]), (corners[0], corners[2], corners[3])):
        normal = np.cross(b - a, c - a)
        area = np.linalg.norm(normal) / 2
        normal /= 2 * area
        u1 = (np.arange(n)[:, None] + rng.random((n, n))) / n
        u2 = (np.arange(n)[None, :] + rng.random((n, n))) / n
        s = np.sqrt(u1)[..., None]
        p = (1 - s) * a + s * (1 - u2[..., None]) * b + s * u2[..., None] * c  # uniform on the triangle
        d2 = np.sum(p * p, axis=-1)
        w = p / np.sqrt(d2)[..., None]
        weight = np.abs(w @ normal) / d2 * (w[..., 2] > 0) * area / np.pi
        total_e += np.mean(weight * w[..., 2])
        total_f += np.mean(weight[..., None] * w, axis=(0, 1))
    return total_e, total_f


def direction_sampled(corners, spacing=1e-3):
    """E of the quad's part above the horizon as the fraction of cosine-distributed directions
    that hit it (Malley: a uniform point (x, y) of the unit disk lifted to the hemisphere has
    density cos / pi), on a midpoint grid of the disk over the box that holds the quad's
    projection; each direction is tested against the quad (ray-plane hit, inside all edges)."""
    edge_t = np.linspace(0, 1, 2001)[:, None]
    outline = unit(np.concatenate([a + edge_t * (b - a) for a, b in zip(corners, np.roll(corners, -1, 0),
                                                                        strict=True)]))
    outline = outline[outline[:, 2] >= 0]
    # where the quad crosses the horizon its visible part is also bounded by an arc of the unit
    # circle, which bulges out of the edges' box: add the horizon directions that hit the quad
    phi = np.linspace(0, 2 * np.pi, 20001)
    circle = np.stack([np.cos(phi), np.sin(phi), np.zeros_like(phi)], -1)
    outline = np.concatenate([outline, circle[_hits(corners, circle)]])
    lo = np.maximum(outline[:, :2].min(axis=0) - 4 * spacing, -1)
    hi = np.minimum(outline[:, :2].max(axis=0) + 4 * spacing, 1)
    xs = np.arange(lo[0], hi[0], spacing) + spacing / 2
    ys = np.arange(lo[1], hi[1], spacing) + spacing / 2
    x, y = np.meshgrid(xs, ys, indexing="ij")
    r2 = x * x + y * y
    disk = r2 < 1
    w = np.stack([x[disk], y[disk], np.sqrt(1 - r2[disk])], -1)
    return float(_hits(corners, w).sum() * spacing * spacing / np.pi)


def _hits(corners, w):
    """Whether the rays from the origin along unit w [k, 3] hit the convex planar quad."""
    normal = np.cross(corners[1] - corners[0], corners[3] - corners[0])
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (corners[0] @ normal) / (w @ normal)
    p = w * t[:, None]
    inside = t > 0
    for i in range(4):  # convex: on the inner side of every edge
        a, b = corners[i], corners[(i + 1) % 4]
        inside &= np.cross(b - a, p - a) @ normal >= 0
    return inside


def corner_form_factor(x, y):
    """Point form factor of an x by y rectangle at unit height, the point below one corner, both
    parallel (the classic closed form, e.g. Howell's catalogue C-11)."""
    a, b = math.sqrt(1 + x * x), math.sqrt(1 + y * y)
    return (x / a * math.atan(y / a) + y / b * math.atan(x / b)) / (2 * math.pi)


def random_quads(count, seed):
    """Random parallelograms of random size and orientation, around and across the horizon."""
    rng = np.random.default_rng(seed)
    quads = []
    for _ in range(count):
        center = unit(rng.normal(size=3)) * rng.uniform(0.5, 3)
        center[2] = rng.uniform(-0.5, 2.5)
        e1, e2 = rng.normal(size=3) * rng.uniform(0.1, 1.0), rng.normal(size=3) * rng.uniform(0.1, 1.0)
        quads.append(rect(center, e1, e2))
    return np.array(quads)


def clipped_vertex_count(corners):
    return len(validation.clip_polygon_to_horizon(corners))


# ------------------------------------------------------------------ against Lambert's formula in numpy
@pytest.mark.parametrize("precision", ["double", "float"])
def test_matches_numpy_lambert(precision):
    quads = random_quads(3000, seed=1)
    e, f = kp.quad_integral(quads, precision)
    ref = np.array([validation.polygon_cosine_integral(validation.clip_polygon_to_horizon(q)) for q in quads])
    counts = {clipped_vertex_count(q) for q in quads}
    assert {0, 3, 4, 5} <= counts  # entirely below, clipped to a triangle, unclipped, clipped to a pentagon
    tol = 1e-12 if precision == "double" else 2e-6
    np.testing.assert_allclose(f[:, 2], ref, atol=tol)  # the signed integral
    np.testing.assert_allclose(e, np.maximum(ref, 0), atol=tol)  # one-sided
    assert (e >= 0).all() and (e <= 1 + tol).all()
    assert (e > 0.01).sum() > 500 and (ref < -0.01).sum() > 500  # both orientations are exercised


def test_float_equals_double():
    quads = random_quads(2000, seed=2)
    e_d, f_d = kp.quad_integral(quads, "double")
    e_f, f_f = kp.quad_integral(quads, "float")
    assert np.abs(e_f - e_d).max() < 2e-6
    assert np.abs(f_f - f_d).max() < 2e-6


# ------------------------------------------------------------------ brute force
BRUTE_FORCE_QUADS = {
    "overhead": rect([0.2, -0.1, 1.0], [0.4, 0.1, 0.0], [0.0, 0.5, 0.1]),
    "oblique": rect([1.5, 0.8, 0.6], [0.3, -0.4, 0.2], [0.0, 0.2, 0.5]),
    "across_horizon_4": rect([1.0, 0.0, 0.1], [0.0, 0.6, 0.0], [-0.3, 0.0, 0.4]),  # two corners below
    "one_corner_below_5": rect([0.8, 0.3, 0.45], [0.0, 0.5, 0.3], [0.3, 0.0, 0.35]),
    "one_corner_above_3": rect([0.8, 0.3, -0.2], [0.0, 0.5, 0.3], [0.3, 0.0, 0.35]),
    "tilted_large": rect([0.0, 0.0, 0.8], [1.5, 0.0, 0.5], [0.0, 1.2, -0.3]),
}


@pytest.mark.parametrize("name", list(BRUTE_FORCE_QUADS))
def test_matches_area_sampling(name):
    q = BRUTE_FORCE_QUADS[name]
    if not facing(q):
        q = q[::-1].copy()  # every brute-force quad faces the point
    e, f = kp.quad_integral(q[None])
    e_ref, f_ref = area_sampled(q)
    assert e_ref > 1e-3
    # measured: |dE| < 2e-6, |dF| < 4e-6 (the sampled integrands jump where the quad crosses the
    # horizon)
    assert abs(e[0] - e_ref) < 1e-5, (e[0], e_ref)
    np.testing.assert_allclose(f[0], f_ref, atol=2e-5)
    expected_vertices = {"across_horizon_4": 4, "one_corner_below_5": 5, "one_corner_above_3": 3}
    if name in expected_vertices:
        assert clipped_vertex_count(q) == expected_vertices[name]


@pytest.mark.parametrize("name", ["oblique", "across_horizon_4", "one_corner_below_5", "one_corner_above_3"])
def test_matches_direction_sampling(name):
    q = BRUTE_FORCE_QUADS[name]
    if not facing(q):
        q = q[::-1].copy()
    e, _ = kp.quad_integral(q[None])
    e_ref = direction_sampled(q)
    assert abs(e[0] - e_ref) < 2e-5, (e[0], e_ref)  # measured: < 3e-6


# ------------------------------------------------------------------ special configurations
def test_entirely_below_horizon_is_zero():
    quads = np.array([rect([0.3, 0.1, -0.5], [0.4, 0, 0.1], [0, 0.3, 0]),
                      rect([0.3, 0.1, -0.5], [0, 0.3, 0], [0.4, 0, 0.1]),  # both orientations
                      rect([5, 0, -1e-6], [1, 0, 0], [0, 1, 0])])
    e, f = kp.quad_integral(quads)
    assert (e == 0).all() and (f == 0).all()


@pytest.mark.parametrize("precision", ["double", "float"])
def test_facing_away_is_zero_and_flips_the_vector(precision):
    front = rect([0.3, 0.2, 1.0], [0.5, 0, 0], [0, 0.4, 0])  # its e1 x e2 = +z: facing away
    assert not facing(front)
    e_away, f_away = kp.quad_integral(front[None], precision)
    e_front, f_front = kp.quad_integral(front[::-1][None].copy(), precision)
    assert e_away[0] == 0 and e_front[0] > 0.05
    np.testing.assert_allclose(f_away[0], -f_front[0], atol=1e-6 if precision == "float" else 1e-14)


def test_vertex_order_and_rotation_invariance():
    quads = random_quads(200, seed=3)
    e0, f0 = kp.quad_integral(quads)
    for shift in (1, 2, 3):
        e, f = kp.quad_integral(np.roll(quads, shift, axis=1))
        np.testing.assert_allclose(e, e0, atol=1e-13)
        np.testing.assert_allclose(f, f0, atol=1e-13)
    angle = 0.7  # a rotation about the normal turns the vector and keeps E
    rz = np.array([[math.cos(angle), -math.sin(angle), 0], [math.sin(angle), math.cos(angle), 0], [0, 0, 1]])
    e, f = kp.quad_integral(quads @ rz.T)
    np.testing.assert_allclose(e, e0, atol=1e-13)
    np.testing.assert_allclose(f, f0 @ rz.T, atol=1e-13)
    # a uniform scale of the quad about the point changes nothing (only directions matter)
    e, f = kp.quad_integral(quads * 7.5)
    np.testing.assert_allclose(e, e0, atol=1e-13)


@pytest.mark.parametrize("precision", ["double", "float"])
@pytest.mark.parametrize("x,y", [(0.5, 0.5), (1.0, 2.0), (3.0, 0.25), (20.0, 20.0)])
def test_rectangle_corner_form_factor(precision, x, y):
    """A rectangle [0, x] x [0, y] at height 1, parallel, facing down: the corner closed form;
    the same rectangle centred on the zenith: four corner pieces."""
    corner = np.array([[0, 0, 1], [0, y, 1], [x, y, 1], [x, 0, 1]], float)  # CCW seen from below
    centred = np.array([[-x, -y, 1], [-x, y, 1], [x, y, 1], [x, -y, 1]], float)
    e, f = kp.quad_integral(np.array([corner, centred]), precision)
    tol = 1e-12 if precision == "double" else 2e-6
    assert abs(e[0] - corner_form_factor(x, y)) < tol
    assert abs(e[1] - 4 * corner_form_factor(x, y)) < tol
    assert abs(f[1, 0]) < tol and abs(f[1, 1]) < tol  # symmetric: the vector points up


@pytest.mark.parametrize("precision", ["double", "float"])
def test_huge_quad_close_above_covers_the_hemisphere(precision):
    """A 2e4-wide quad at height 1e-2: E = 1 - O(h / a) (closed form to 1e-12 in double) and the
    form factor vector -> (0, 0, 1)."""
    a, h = 1e4, 1e-2
    q = np.array([[-a, -a, h], [-a, a, h], [a, a, h], [a, -a, h]])
    e, f = kp.quad_integral(q[None], precision)
    exact = 4 * corner_form_factor(a / h, a / h)
    assert 1 - exact < 1e-5
    if precision == "double":
        assert abs(e[0] - exact) < 1e-12
    else:
        assert abs(e[0] - 1) < 2e-5
    np.testing.assert_allclose(f[0], [0, 0, 1], atol=2e-5)


@pytest.mark.parametrize("tilt_deg,elevation_deg", [(0.0, 90.0), (30.0, 60.0), (60.0, 20.0), (10.0, 5.0)])
def test_small_patch_point_form_factor(tilt_deg, elevation_deg):
    """E ~ cos(theta) cos(theta') A / (pi d^2) for a patch of side 1e-2 d; relative error O(1e-4)."""
    d, side = 2.0, 0.02
    el = math.radians(elevation_deg)
    direction = np.array([math.cos(el), 0.0, math.sin(el)])
    # the patch's normal points back at the origin, tilted by tilt_deg about the y axis
    t = math.radians(tilt_deg)
    back = -direction
    side_axis = np.array([0.0, 1.0, 0.0])
    up = np.cross(side_axis, back)
    normal = math.cos(t) * back + math.sin(t) * up
    e1 = unit(np.cross(normal, side_axis)) * side / 2
    e2 = side_axis * side / 2
    q = rect(d * direction, e1, e2)
    if not facing(q):
        q = q[::-1].copy()
    e, f = kp.quad_integral(q[None])
    expected = math.sin(el) * math.cos(t) * side**2 / (math.pi * d * d)
    assert abs(e[0] / expected - 1) < 3e-4, (e[0], expected)
    # the vector points at the patch, with length cos(theta') A / (pi d^2)
    np.testing.assert_allclose(f[0], direction * math.cos(t) * side**2 / (math.pi * d * d), rtol=3e-4, atol=1e-12)


def test_vertices_on_the_horizon():
    """Corners exactly at z = 0 (kept by the clip), a quad in the tangent plane (E = 0), and a
    quad standing on the horizon: half of the closed form of the centred rectangle turned up."""
    on_plane = rect([2.0, 0.5, 0.0], [0.3, 0, 0], [0, 0.4, 0])
    e, f = kp.quad_integral(np.array([on_plane, on_plane[::-1]]))
    assert np.abs(e).max() < 1e-13 and np.abs(f[:, 2]).max() < 1e-13
    # a wall x = 1, y in [-w, w], z in [0, H] facing the point: by symmetry it is the lower half of
    # the wall's full (z in [-H, H]) integral of w.x, i.e. of a rectangle centred on the x axis
    w_half, height = 0.7, 1.3
    wall = np.array([[1, -w_half, 0], [1, w_half, 0], [1, w_half, height], [1, -w_half, height]], float)
    if not facing(wall):
        wall = wall[::-1].copy()
    e, f = kp.quad_integral(wall[None])
    full = np.array([[1, -w_half, -height], [1, w_half, -height], [1, w_half, height], [1, -w_half, height]], float)
    if not facing(full):
        full = full[::-1].copy()
    # rotate the full wall so that its normal is +z: its E is then the x component we want
    rot = np.array([[0, 0, -1], [0, 1, 0], [1, 0, 0]], float)  # x -> z
    e_full, _ = kp.quad_integral((full @ rot.T)[None])
    assert abs(f[0, 0] - e_full[0] / 2) < 1e-12
    assert abs(e[0] - validation.polygon_cosine_integral(wall)) < 1e-12


# ------------------------------------------------------------------ the SIMD version
def quad_integral_vector(quads, precision):
    """quad_cosine_integral_v (kernels/polygon_probes.cl, 8 quads per work-item) -> (E, F)."""
    import pyopencl as cl

    from ltcrender import runtime

    width = 8
    real = runtime.real_dtype(precision)
    n = len(quads)
    blocks = -(-n // width)
    host = np.zeros((blocks * width, 4, 3), real)
    host[:n] = quads
    host[n:] = quads[0]
    out = np.empty((blocks * width, 4), real)
    out_buf = runtime.empty_device(out.nbytes)
    kernel = cl.Kernel(runtime.get_program("polygon_probes.cl", precision), "probe_quad_integral_v")
    kernel(runtime.get_runtime().queue, (runtime.padded(blocks),), (runtime.LOCAL_SIZE,), np.int32(blocks),
           runtime.to_device(host), out_buf)
    runtime.from_device(out_buf, out)
    out = out[:n].astype(np.float64)
    return out[:, 0], out[:, 1:]


@pytest.mark.parametrize("precision", ["double", "float"])
def test_vector_version_equals_scalar(precision):
    """quad_cosine_integral_v, whose lanes hold quads of every clipping case side by side (0, 3, 4
    and 5 vertices, corners on the horizon), equals the scalar version to rounding."""
    quads = random_quads(2001, seed=3)
    on_plane = rect([2.0, 0.5, 0.0], [0.3, 0, 0], [0, 0.4, 0])
    corner_on = rect([0.5, 0.2, 0.3], [0.2, 0.0, 0.3], [0.0, 0.3, 0.0])
    quads = np.concatenate([quads, [on_plane, on_plane[::-1], corner_on, corner_on[::-1]]])
    assert {0, 3, 4, 5} <= {clipped_vertex_count(q) for q in quads[:64]}
    e_s, f_s = kp.quad_integral(quads, precision)
    e_v, f_v = quad_integral_vector(quads, precision)
    tol = 1e-13 if precision == "double" else 1e-6
    np.testing.assert_allclose(e_v, e_s, rtol=0, atol=tol)
    np.testing.assert_allclose(f_v, f_s, rtol=0, atol=tol)


@pytest.mark.parametrize("precision", ["double", "float"])
def test_arc_angle(precision):
    """The arc angle atan2(s, c) of the edge integrals (s >= 0; inline in the float build), scalar
    and SIMD, against numpy: on the unit circle (as the kernels use it), near the reduction
    boundaries and at other radii."""
    import pyopencl as cl

    from ltcrender import runtime

    real = runtime.real_dtype(precision)
    rng = np.random.default_rng(4)
    phi = np.concatenate([np.linspace(0, np.pi, 4001), rng.uniform(0, np.pi, 4000),
                          np.pi / 8 + np.linspace(-1e-4, 1e-4, 64), 3 * np.pi / 8 + np.linspace(-1e-4, 1e-4, 64),
                          np.pi / 2 + np.linspace(-1e-4, 1e-4, 64), [1e-30, np.pi - 1e-7]])
    radius = np.where(np.arange(phi.size) % 3 == 0, rng.uniform(1e-3, 1e3, phi.size), 1.0)
    n = -(-phi.size // 8) * 8
    s = np.resize(np.sin(phi) * radius, n).astype(real)
    c = np.resize(np.cos(phi) * radius, n).astype(real)
    out = np.empty(2 * n, real)
    out_buf = runtime.empty_device(out.nbytes)
    kernel = cl.Kernel(runtime.get_program("polygon_probes.cl", precision), "probe_arc_angle")
    kernel(runtime.get_runtime().queue, (runtime.padded(n // 8),), (runtime.LOCAL_SIZE,), np.int32(n // 8),
           runtime.to_device(s), runtime.to_device(c), out_buf)
    runtime.from_device(out_buf, out)
    ref = np.arctan2(s.astype(np.float64), c.astype(np.float64))
    tol = 1e-15 if precision == "double" else 3e-7
    np.testing.assert_allclose(out[:n], ref, rtol=0, atol=tol)  # SIMD
    np.testing.assert_allclose(out[n:], ref, rtol=0, atol=tol)  # scalar
