/* Reverse-mode derivatives (adjoints) of the per-pixel maths of the LTC renderer: of the
 * horizon-clipped polygon integral (polygon_terms.h), of the shading frame, and of the fetch point
 * (ltc_shade_terms.h). Written once for an arithmetic type (vec3.h: T, V3, M, FN) like the
 * forward; ltc_render.cl includes it for realv. No include guard.
 *
 * Each adjoint takes the forward's inputs (and, for the fetch, the state the forward kept), the
 * gradient of the loss with respect to the forward's output, and ADDS the gradients with respect
 * to the inputs to its accumulators; the polygon integral, a scalar function of the quad, returns
 * its value and gradient together instead. They are piecewise: every discrete choice of the forward
 * (which corners are above the horizon, the fetch's argmax among p1..p5, the clamps, the frame's
 * fallback) is held as the forward made it, so each is the derivative of the smooth piece the
 * inputs lie on. */

/* Below this sine, the edge integral's d(theta / sin)/d sin (which cancels) is taken from its
 * series. */
#if REAL_IS_DOUBLE
#define EDGE_SERIES ((real)1e-2)
#else
#define EDGE_SERIES ((real)3e-2)
#endif

/* The gradient with respect to a of u = a / |a| (inv_len = 1 / |a|) from the gradient g of u. */
inline V3 FN(normalize_adjoint)(V3 u, T inv_len, V3 g)
{
    return FN(v3_scale)(FN(v3_sub)(g, FN(v3_scale)(u, FN(v3_dot)(u, g))), inv_len);
}

/* The z component of edge_integral(a, b) (a, b unit) and its gradient: adds E_z to *ez and
 * d E_z / d a, d E_z / d b to *ga, *gb. E = c theta / s with c = b x a, s = |c|,
 * theta = atan2(s, a . b): d theta / d s = cos, d theta / d cos = -s (s^2 + cos^2 = 1 for unit a,
 * b), and d(theta / s)/ds / s = (s cos - theta) / s^3 = -2/3 - s^2/5 - 3 s^4/28 - ... for short
 * edges (cos > 0), whose direct form cancels. An edge shorter than REAL_EPS is c (theta / s = 1),
 * as in the forward. */
inline void FN(edge_integral_z_grad)(V3 a, V3 b, T *ez, V3 *ga, V3 *gb)
{
    V3 c;
    T s;
    T theta = FN(edge_arc)(a, b, &c, &s);
    T cth = FN(v3_dot)(a, b);
    M long_edge = s > REAL_EPS;
    T inv_s = long_edge ? (real)1 / s : (T)1;
    T f = long_edge ? theta * inv_s : (T)1;
    T s2 = s * s;
    T h = (s * cth - theta) * (inv_s * inv_s * inv_s);
    h = (s < EDGE_SERIES && cth > (real)0) ? (real)(-2.0 / 3.0) - s2 * ((real)0.2 + s2 * (real)(3.0 / 28.0)) : h;
    h = long_edge ? h : (T)0;
    T gcth = long_edge ? -c.z : (T)0;
    V3 gc = FN(v3_scale)(c, c.z * h);
    gc.z += f;
    *ez += c.z * f;
    /* c = b x a: d(gc . c)/da = gc x b, d(gc . c)/db = a x gc */
    *ga = FN(v3_add)(*ga, FN(v3_add)(FN(v3_cross)(gc, b), FN(v3_scale)(b, gcth)));
    *gb = FN(v3_add)(*gb, FN(v3_add)(FN(v3_cross)(a, gc), FN(v3_scale)(a, gcth)));
}

/* quad_form_factor(q).z and its gradient with respect to the corners, dq[4] (overwritten), in one
 * pass. Which corners lie above the horizon is held; the points where the edges cross it move with
 * the corners. The same terms as the forward, in the same order; its normalisations as rsqrt. */
inline T FN(quad_form_factor_z_grad)(const V3 *q, V3 *dq)
{
    M in[4];
    V3 u[4], gu[4];
    T inv[4];
    V3 zero = FN(v3_make)((T)0, (T)0, (T)0);
    T fz = (T)0;
    for (int i = 0; i < 4; ++i) {
        in[i] = q[i].z >= (real)0;
        inv[i] = rsqrt(FN(v3_dot)(q[i], q[i]));
        u[i] = FN(v3_scale)(q[i], inv[i]);
        gu[i] = dq[i] = zero;
    }
    if (FN(all_lanes)(in[0] && in[1] && in[2] && in[3])) {
        for (int i = 0; i < 4; ++i)
            FN(edge_integral_z_grad)(u[i], u[(i + 1) & 3], &fz, &gu[i], &gu[(i + 1) & 3]);
    } else {
        V3 up[4], gup[4];
        T t[4], pinv[4];
        M crosses[4], from_leave[4], from_enter[4];
        V3 leave = FN(v3_make)((T)0, (T)0, (T)1), enter = leave;
        for (int i = 0; i < 4; ++i) {
            int j = (i + 1) & 3;
            crosses[i] = in[i] != in[j];
            V3 p = FN(horizon_point)(q[i], q[j], crosses[i], &t[i]);
            pinv[i] = rsqrt(FN(v3_dot)(p, p));
            up[i] = FN(v3_select)(crosses[i], FN(v3_scale)(p, pinv[i]), u[i]);
            V3 ga = zero, gb = zero;
            FN(edge_integral_z_grad)(FN(v3_select)(in[i], u[i], up[i]), FN(v3_select)(in[j], u[j], up[i]), &fz, &ga,
                                     &gb);
            /* each end is a corner (inside) or the horizon point up[i] */
            gu[i] = FN(v3_add)(gu[i], FN(v3_select)(in[i], ga, zero));
            gu[j] = FN(v3_add)(gu[j], FN(v3_select)(in[j], gb, zero));
            gup[i] = FN(v3_add)(FN(v3_select)(in[i], zero, ga), FN(v3_select)(in[j], zero, gb));
            leave = FN(v3_select)(in[i] && !in[j], up[i], leave);
            enter = FN(v3_select)(!in[i] && in[j], up[i], enter);
        }
        /* the forward keeps the last edge that leaves (enters) the upper half-space */
        M taken_l = (M)0, taken_e = (M)0;
        for (int i = 3; i >= 0; --i) {
            int j = (i + 1) & 3;
            M l = in[i] && !in[j], e = !in[i] && in[j];
            from_leave[i] = l && !taken_l;
            from_enter[i] = e && !taken_e;
            taken_l = taken_l || l;
            taken_e = taken_e || e;
        }
        V3 gl = zero, ge = zero;
        FN(edge_integral_z_grad)(leave, enter, &fz, &gl, &ge);
        for (int i = 0; i < 4; ++i) {
            int j = (i + 1) & 3;
            gup[i] = FN(v3_add)(gup[i], FN(v3_add)(FN(v3_select)(from_leave[i], gl, zero),
                                                   FN(v3_select)(from_enter[i], ge, zero)));
            /* up = p / |p| with p = a + (b - a) t, p.z = 0 (held), t = a.z / (a.z - b.z) */
            V3 gp = FN(normalize_adjoint)(up[i], pinv[i], gup[i]);
            V3 a = q[i], b = q[j];
            T dz = crosses[i] ? a.z - b.z : (T)1;
            T gt = gp.x * (b.x - a.x) + gp.y * (b.y - a.y);
            T one_t = (real)1 - t[i];
            V3 ga = FN(v3_make)(one_t * gp.x, one_t * gp.y, -gt * b.z / (dz * dz));
            V3 gb = FN(v3_make)(t[i] * gp.x, t[i] * gp.y, gt * a.z / (dz * dz));
            dq[i] = FN(v3_add)(dq[i], FN(v3_select)(crosses[i], ga, zero));
            dq[j] = FN(v3_add)(dq[j], FN(v3_select)(crosses[i], gb, zero));
            gu[i] = FN(v3_add)(gu[i], FN(v3_select)(crosses[i], zero, gup[i])); /* up = u: not crossing */
        }
    }
    for (int i = 0; i < 4; ++i)
        dq[i] = FN(v3_scale)(FN(v3_add)(dq[i], FN(normalize_adjoint)(u[i], inv[i], gu[i])), (T)INV_TWO_PI_R);
    return fz * (T)INV_TWO_PI_R;
}

/* Adjoint of view_frame(n, v) (v held): adds to *gn the gradient with respect to the normal from
 * gx, gy, those of the x and y axes. y = n x x; x = t / |t| with t = v - n (n . v), or, where
 * |t| <= 1e-6 (the forward's fallback, held), x = normalize(a x n) with the same fixed axis a. */
inline void FN(view_frame_adjoint)(V3 n, V3 v, V3 gx, V3 gy, V3 *gn)
{
    V3 x_axis, y_axis;
    FN(view_frame)(n, v, &x_axis, &y_axis);
    /* y = n x x: d(gy . y)/dn = x x gy, d/dx = gy x n */
    *gn = FN(v3_add)(*gn, FN(v3_cross)(x_axis, gy));
    gx = FN(v3_add)(gx, FN(v3_cross)(gy, n));
    T n_v = FN(v3_dot)(n, v);
    V3 t = FN(v3_sub)(v, FN(v3_scale)(n, n_v));
    T len = FN(v3_length)(t);
    M tilted = len > (real)1e-6;
    V3 gt = FN(normalize_adjoint)(x_axis, (real)1 / len, gx);
    /* t = v - n (n . v): d(gt . t)/dn = -(n . v) gt - (gt . n) v */
    V3 g_tilted = FN(v3_add)(FN(v3_scale)(gt, -n_v), FN(v3_scale)(v, -FN(v3_dot)(gt, n)));
    V3 g_flat = g_tilted;
    if (!FN(all_lanes)(tilted)) {
        V3 a = FN(v3_select)(fabs(n.x) < (real)0.9, FN(v3_make)((T)1, (T)0, (T)0), FN(v3_make)((T)0, (T)1, (T)0));
        V3 w = FN(v3_cross)(a, n);
        V3 gw = FN(normalize_adjoint)(x_axis, rsqrt(FN(v3_dot)(w, w)), gx);
        g_flat = FN(v3_cross)(gw, a); /* d(gw . (a x n))/dn = gw x a */
    }
    *gn = FN(v3_add)(*gn, FN(v3_select)(tilted, g_tilted, g_flat));
}

/* Adjoint of plane_uv(q, p): adds the gradients with respect to q[0], q[1], q[3] and p from
 * gu, gv, those of u and v. With a = e1.e1, b = e1.e2, c = e2.e2, r1 = d.e1, r2 = d.e2, d = p - q0:
 * u = (c r1 - b r2) / det, v = (a r2 - b r1) / det, det = a c - b^2. */
inline void FN(plane_uv_adjoint)(const V3 *q, V3 p, T gu, T gv, V3 *gq, V3 *gp)
{
    V3 e1 = FN(v3_sub)(q[1], q[0]), e2 = FN(v3_sub)(q[3], q[0]), d = FN(v3_sub)(p, q[0]);
    T a = FN(v3_dot)(e1, e1), b = FN(v3_dot)(e1, e2), c = FN(v3_dot)(e2, e2);
    T r1 = FN(v3_dot)(d, e1), r2 = FN(v3_dot)(d, e2);
    T inv = (real)1 / (a * c - b * b);
    T u = (c * r1 - b * r2) * inv, v = (a * r2 - b * r1) * inv;
    T gdet = -(gu * u + gv * v) * inv; /* d(u, v)/d det = -(u, v) / det */
    T ga = gv * r2 * inv + gdet * c;
    T gb = (-gu * r2 - gv * r1) * inv - (real)2 * b * gdet;
    T gc = gu * r1 * inv + gdet * a;
    T gr1 = (gu * c - gv * b) * inv, gr2 = (gv * a - gu * b) * inv;
    V3 ge1 = FN(v3_add)(FN(v3_add)(FN(v3_scale)(e1, (real)2 * ga), FN(v3_scale)(e2, gb)), FN(v3_scale)(d, gr1));
    V3 ge2 = FN(v3_add)(FN(v3_add)(FN(v3_scale)(e1, gb), FN(v3_scale)(e2, (real)2 * gc)), FN(v3_scale)(d, gr2));
    V3 gd = FN(v3_add)(FN(v3_scale)(e1, gr1), FN(v3_scale)(e2, gr2));
    *gp = FN(v3_add)(*gp, gd);
    gq[0] = FN(v3_sub)(gq[0], FN(v3_add)(gd, FN(v3_add)(ge1, ge2)));
    gq[1] = FN(v3_add)(gq[1], ge1);
    gq[3] = FN(v3_add)(gq[3], ge2);
}

/* Adjoint of fetch_point_state (st: what the forward kept): adds to gq[4] and *g_lod_scale the
 * gradients with respect to the quad and the LOD scale from gu, gv, glod, those of the fetch
 * (u, v, lod). Piecewise, the fetch's discrete choices held: the argmax among p1..p5 (a corner's
 * (u, v) is a constant; only its LOD moves), the clamps of (u, v) to [0, 1] and of the LOD to
 * [0, n_levels - 1], Eq. 5's cap at the coarsest level, FETCH_PAPER's fallback to the foot point.
 * The weights of Eq. 4 only choose, so q[2] enters through the LOD's plane alone. */
inline void FN(fetch_point_adjoint)(const V3 *q, int mode, int n_levels, T lod_scale, real bias_max,
                                    const FN(FetchState) *st, T gu, T gv, T glod, V3 *gq, T *g_lod_scale)
{
    V3 zero = FN(v3_make)((T)0, (T)0, (T)0);
    real lod_max = (real)(n_levels - 1);
    T lod = st->lod;
    T in_u = (st->u_it >= (real)0 && st->u_it <= (real)1) ? (T)1 : (T)0;
    T in_v = (st->v_it >= (real)0 && st->v_it <= (real)1) ? (T)1 : (T)0;
    T gu_it, gv_it, g_lod;
    if (mode == FETCH_ORIGINAL) {
        gu_it = gu * in_u;
        gv_it = gv * in_v;
        g_lod = glod;
    } else {
        /* flod = min(lod + bias, lod_max) where p5 is chosen, else lod; the corners' (u, v) are
         * constants */
        T u5 = clamp(st->u_it, (T)0, (T)1), v5 = clamp(st->v_it, (T)0, (T)1);
        T du = st->u_it - u5, dv = st->v_it - v5;
        T dist = sqrt(du * du + dv * dv);
        T lodm = fmax(lod, (T)1e-3);
        real k = lod_max / bias_max;
        T bias = dist * k / lodm * (lod_max - lod);
        T g_sum = st->chose_p5 ? (lod + bias <= lod_max ? glod : (T)0) : (T)0;
        T g_dist = g_sum * k * (lod_max - lod) / lodm;
        /* bias = dist k (lod_max - lod) / max(lod, 1e-3) */
        T d_inv = lod > (real)1e-3 ? (lod_max - lod) / (lodm * lodm) : (T)0; /* of 1 / max(lod, 1e-3) */
        T g_lod_bias = -g_sum * dist * k * ((real)1 / lodm + d_inv);
        g_lod = (st->chose_p5 ? g_sum : glod) + g_lod_bias;
        /* |(du, dv)| at (0, 0) (p_it inside): the zero subgradient */
        T inv = dist > (real)0 ? (real)1 / dist : (T)0;
        gu_it = st->chose_p5 ? gu * in_u + g_dist * du * inv * ((real)1 - in_u) : (T)0;
        gv_it = st->chose_p5 ? gv * in_v + g_dist * dv * inv * ((real)1 - in_v) : (T)0;
    }
    /* (u_it, v_it) = plane_uv(q, p_it) */
    V3 gp = zero;
    FN(plane_uv_adjoint)(q, st->p_it, gu_it, gv_it, gq, &gp);
    /* p_it from the plane (np, offset) */
    V3 np = st->np;
    T offset = st->offset;
    V3 g_np = zero;
    T g_off = (T)0;
    V3 g_foot = gp;
    if (mode == FETCH_PEAK) {
        /* p_it = foot + e grow, e = z - n_out c, c = n_out.z, n_out = np sign(offset),
         * grow = |offset| / max(sqrt(4 c^2 + 3 e.e) + 2 c, PEAK_EPS) */
        T sgn = offset < (T)0 ? (T)-1 : (T)1;
        V3 n_out = FN(v3_scale)(np, sgn);
        T c = n_out.z;
        V3 e = FN(v3_sub)(FN(v3_make)((T)0, (T)0, (T)1), FN(v3_scale)(n_out, c));
        T den = st->peak_den, grow = st->grow;
        T den_c = fmax(den, (T)PEAK_EPS);
        V3 g_e = FN(v3_scale)(gp, grow);
        T g_grow = FN(v3_dot)(gp, e);
        T g_dist = g_grow / den_c;
        T g_den = den > (real)PEAK_EPS ? -g_grow * grow / den_c : (T)0;
        T sq = den - (real)2 * c; /* sqrt(4 c^2 + 3 sin^2) */
        T g_c = g_den * ((real)4 * c / sq + (real)2);
        T g_sin2 = g_den * (real)1.5 / sq;
        g_e = FN(v3_add)(g_e, FN(v3_scale)(e, (real)2 * g_sin2));
        V3 g_nout = FN(v3_scale)(g_e, -c);
        g_c -= FN(v3_dot)(g_e, n_out);
        g_nout.z += g_c;
        g_np = FN(v3_add)(g_np, FN(v3_scale)(g_nout, sgn));
        g_off += g_dist * sgn; /* |offset| */
    } else if (mode == FETCH_PAPER) {
        /* p_it = (0, 0, offset / np.z) where the axis meets the plane in front, else the foot */
        T den = np.z;
        T hit = offset / den;
        T g_hit = st->hit ? gp.z : (T)0;
        g_off += g_hit / den;
        g_np.z -= g_hit * hit / den;
        g_foot = FN(v3_select)(st->hit, zero, gp);
    }
    /* foot = np offset */
    g_np = FN(v3_add)(g_np, FN(v3_scale)(g_foot, offset));
    g_off += FN(v3_dot)(g_foot, np);
    /* lod = clamp(log2(max(lod_arg, 1)), 0, lod_max), lod_arg = lod_scale |offset| / sqrt(area) texels */
    T arg = st->lod_arg;
    M unclamped = arg >= (real)1 && log2(arg) <= lod_max;
    /* d lod / d log(lod_arg), zero where clamped (and no division by a zero distance there) */
    T g_log = unclamped ? g_lod / (real)0.693147180559945309417 : (T)0;
    *g_lod_scale += g_log / lod_scale;
    g_off += unclamped ? g_log / offset : (T)0;
    T g_area = -(real)0.5 * g_log / st->area;
    /* offset = np . q0 */
    g_np = FN(v3_add)(g_np, FN(v3_scale)(q[0], g_off));
    gq[0] = FN(v3_add)(gq[0], FN(v3_scale)(np, g_off));
    /* np = nrm / area, area = |nrm|, nrm = e1 x e2 */
    V3 g_nrm = FN(v3_add)(FN(normalize_adjoint)(np, (real)1 / st->area, g_np), FN(v3_scale)(np, g_area));
    V3 ge1 = FN(v3_cross)(st->e2, g_nrm), ge2 = FN(v3_cross)(g_nrm, st->e1);
    gq[0] = FN(v3_sub)(gq[0], FN(v3_add)(ge1, ge2));
    gq[1] = FN(v3_add)(gq[1], ge1);
    gq[3] = FN(v3_add)(gq[3], ge2);
}

/* d Delta / d cos theta of Eq. 6 (grazing_correction): 2 a Delta (1 - Delta). */
inline T FN(grazing_correction_d)(T cos_theta, real a, real b)
{
    T delta = FN(grazing_correction)(cos_theta, a, b);
    return (real)2 * a * delta * ((real)1 - delta);
}
