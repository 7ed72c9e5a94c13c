/* The clamped-cosine polygon integral of a quad clipped to the horizon, written once and included
 * by polygon.h for each arithmetic type (vec3.h: T, V3, M, FN). No include guard.
 *
 * Branch-free, so that SIMD lanes with different clipping cases run together: the boundary of the
 * quad's part above the horizon (z >= 0) is each of the four edges clipped to z >= 0 (an edge
 * entirely below shrinks to a point and contributes zero) plus, where the quad crosses the
 * horizon, the arc along the horizon from the point where the boundary leaves the upper
 * half-space to the point where it comes back. These are the edges of the Sutherland-Hodgman
 * polygon (3, 4 or 5 vertices), so the sum is the same; its terms are added in a fixed order
 * (edges 0..3, then the horizon arc). */

/* The shading frame of unit normal n with the view direction v in its xz-plane (x >= 0),
 * the frame every polygon is integrated in: x and y axes (the z axis is n). A view along n
 * takes any tangent (the lobe is isotropic). */
inline void FN(view_frame)(V3 n, V3 v, V3 *x_axis, V3 *y_axis)
{
    V3 t = FN(v3_sub)(v, FN(v3_scale)(n, FN(v3_dot)(n, v)));
    T len = FN(v3_length)(t);
    M tilted = len > (real)1e-6;
    if (FN(all_lanes)(tilted)) {
        *x_axis = FN(v3_div)(t, len);
    } else { /* view along the normal: any tangent works, the lobe is isotropic */
        V3 a = FN(v3_select)(fabs(n.x) < (real)0.9, FN(v3_make)((T)1, (T)0, (T)0), FN(v3_make)((T)0, (T)1, (T)0));
        *x_axis = FN(v3_select)(tilted, FN(v3_div)(t, len), FN(v3_normalize)(FN(v3_cross)(a, n)));
    }
    *y_axis = FN(v3_cross)(n, *x_axis);
}

/* The angle atan2(s, c) in [0, pi] for s >= 0 (s, c: sine and cosine of an arc, not both zero).
 * The float build evaluates it inline (Cephes' atanf polynomial on [0, tan(pi/8)] after the usual
 * reductions, within a few ulp, branch-free), cheaper than the library's atan2 with its special
 * cases; the double build uses atan2. */
inline T FN(arc_angle)(T s, T c)
{
#if REAL_IS_DOUBLE
    return atan2(s, c);
#else
    T ac = fabs(c);
    T t = fmin(s, ac) / fmax(s, ac); /* in [0, 1] */
    M reduce = t > (real)0.414213562373095048802f;
    T x = reduce ? (t - (real)1) / (t + (real)1) : t;
    T z = x * x;
    T r = (((8.05374449538e-2f * z - 1.38776856032e-1f) * z + 1.99777106478e-1f) * z - 3.33329491539e-1f) * z * x + x;
    r = reduce ? r + (real)0.785398163397448309616f : r;
    r = s > ac ? (real)1.57079632679489661923f - r : r;
    return c < (real)0 ? (real)3.14159265358979323846f - r : r;
#endif
}

/* The arc a -> b (a, b unit): *c = b x a, *s = |c| (its sine), and its angle. */
inline T FN(edge_arc)(V3 a, V3 b, V3 *c, T *s)
{
    *c = FN(v3_cross)(b, a);
    *s = FN(v3_length)(*c);
    return FN(arc_angle)(*s, FN(v3_dot)(a, b));
}

/* Integral over the great-circle arc a -> b of the edge term, as a vector:
 * theta * normalize(b x a) (b x a so that counter-clockwise polygons seen from the origin
 * come out positive). a, b unit; zero for a == b. */
inline V3 FN(edge_integral)(V3 a, V3 b)
{
    V3 c;
    T s;
    T theta = FN(edge_arc)(a, b, &c, &s);
    /* theta / sin(theta) -> 1 as the edge shrinks */
    return FN(v3_scale)(c, s > REAL_EPS ? theta / s : (T)1);
}

/* Where the edge a -> b meets the horizon z = 0 (z set to exactly 0), and its parameter t along
 * the edge, for an edge that crosses it (`crosses`; elsewhere a finite point, of no use). */
inline V3 FN(horizon_point)(V3 a, V3 b, M crosses, T *t)
{
    *t = a.z / (crosses ? a.z - b.z : (T)1);
    V3 p = FN(v3_add)(a, FN(v3_scale)(FN(v3_sub)(b, a), *t));
    p.z = (T)0;
    return p;
}

/* Form factor vector of the part of the quad q (shading point at the origin, normal +z, vertices
 * need not be unit) above the horizon: its z component is the clamped-cosine integral (before
 * the one-sided clamp), its direction the average direction of the cosine distribution; zero
 * when the quad is entirely below the horizon. */
inline V3 FN(quad_form_factor)(const V3 *q)
{
    M in[4];
    V3 u[4];
    for (int i = 0; i < 4; ++i) {
        in[i] = q[i].z >= (real)0;
        u[i] = FN(v3_normalize)(q[i]);
    }
    V3 f = FN(v3_make)((T)0, (T)0, (T)0);
    if (FN(all_lanes)(in[0] && in[1] && in[2] && in[3])) { /* nothing to clip (the general case
                                                             * adds the same terms and a zero) */
        for (int i = 0; i < 4; ++i)
            f = FN(v3_add)(f, FN(edge_integral)(u[i], u[(i + 1) & 3]));
        return FN(v3_div)(f, (T)TWO_PI_R);
    }
    /* where the boundary leaves and re-enters z >= 0 (the same point when it never does) */
    V3 leave = FN(v3_make)((T)0, (T)0, (T)1), enter = leave;
    for (int i = 0; i < 4; ++i) {
        int j = (i + 1) & 3;
        V3 a = q[i], b = q[j];
        M crosses = in[i] != in[j];
        T t;
        V3 p = FN(horizon_point)(a, b, crosses, &t);
        V3 up = FN(v3_select)(crosses, FN(v3_normalize)(p), u[i]);
        /* the edge clipped to z >= 0: a -> b, a -> p, p -> b or (below) the point p -> p */
        f = FN(v3_add)(f, FN(edge_integral)(FN(v3_select)(in[i], u[i], up), FN(v3_select)(in[j], u[j], up)));
        leave = FN(v3_select)(in[i] && !in[j], up, leave);
        enter = FN(v3_select)(!in[i] && in[j], up, enter);
    }
    f = FN(v3_add)(f, FN(edge_integral)(leave, enter));
    return FN(v3_div)(f, (T)TWO_PI_R);
}

/* Clamped-cosine integral of a quad, one-sided; the form factor vector through *ff. */
inline T FN(quad_cosine_integral)(const V3 *q, V3 *ff)
{
    V3 f = FN(quad_form_factor)(q);
    *ff = f;
    return fmax(f.z, (T)0);
}
