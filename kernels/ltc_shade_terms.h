/* The per-pixel maths of the LTC renderer (ltc_render.cl), written once for an arithmetic type
 * (vec3.h: T, V3, M, FN; the kernel includes it for realv, one pixel per SIMD lane). No include
 * guard. Every per-lane choice is a selection, so that lanes never branch apart (branches only
 * skip work that no lane needs). */

/* Texture coordinates (u along e1 = q1 - q0, v along e2 = q3 - q0) of a point p of the
 * quad's plane, through *u and *v. */
inline void FN(plane_uv)(const V3 *q, V3 p, T *u, T *v)
{
    V3 e1 = FN(v3_sub)(q[1], q[0]), e2 = FN(v3_sub)(q[3], q[0]), d = FN(v3_sub)(p, q[0]);
    T a = FN(v3_dot)(e1, e1), b = FN(v3_dot)(e1, e2), c = FN(v3_dot)(e2, e2);
    T r1 = FN(v3_dot)(d, e1), r2 = FN(v3_dot)(d, e2);
    T det = a * c - b * b;
    *u = (c * r1 - b * r2) / det;
    *v = (a * r2 - b * r1) / det;
}

/* Weight of Eq. 4 (up to the common normalisation) of a point p on the light plane with unit
 * normal np: C(w) |np . w| / d^2 with w = p / |p|, C the clamped cosine about +z. */
inline T FN(fetch_weight)(V3 p, V3 np)
{
    T d2 = FN(v3_dot)(p, p);
    return fmax(p.z, (T)0) * fabs(FN(v3_dot)(np, p)) / (d2 * d2);
}

/* What fetch_point computes on the way, kept for its adjoint (ltc_adjoint_terms.h
 * fetch_point_adjoint). */
typedef struct {
    V3 e1, e2, np;   /* the quad's edges q1 - q0, q3 - q0 and unit plane normal */
    T area, offset;  /* |e1 x e2|; the plane is np . p = offset */
    T lod_arg, lod;  /* the LOD's argument (lod_scale D / sqrt(area) texels) and the clamped LOD */
    V3 p_it;         /* the point whose (u, v) are fetched, before the clamp */
    T u_it, v_it;    /* its texture coordinates */
    T grow, peak_den; /* FETCH_PEAK: how far p_it is from the foot point, and its denominator */
    M hit;           /* FETCH_PAPER: the average direction meets the plane in front */
    M chose_p5;      /* p5 (not a corner) is fetched */
    T u, v, flod;    /* the fetch */
} FN(FetchState);

/* Where to fetch the filtered pattern for the (transformed) quad q: (u, v, lod) in st->u, st->v,
 * st->flod, and the intermediate values. mode (FETCH_PAPER, FETCH_ORIGINAL or FETCH_PEAK) is the
 * same for every lane. Given chose_p5 (not null: the argmax as the forward made it, for the
 * backward), the argmax among p1..p5 is not made again and st->u, st->v, st->flod are left
 * unset. */
inline void FN(fetch_point_state)(const V3 *q, int mode, int n_levels, int texels, T lod_scale, real bias_max,
                                  const M *chose_p5_given, FN(FetchState) *st)
{
    V3 e1 = FN(v3_sub)(q[1], q[0]), e2 = FN(v3_sub)(q[3], q[0]);
    V3 nrm = FN(v3_cross)(e1, e2);
    T area = FN(v3_length)(nrm);
    V3 np = FN(v3_div)(nrm, area);
    T offset = FN(v3_dot)(np, q[0]); /* the plane is np . p = offset */
    T plane_dist = fabs(offset);
    real lod_max = (real)(n_levels - 1);
    /* the filter footprint: the cosine lobe's spread on the light plane ~ its distance, in units
     * of the light's size */
    T lod_arg = lod_scale * plane_dist / sqrt(area) * (real)texels;
    T lod = clamp(log2(fmax(lod_arg, (T)1)), (T)0, (T)lod_max);
    st->e1 = e1;
    st->e2 = e2;
    st->np = np;
    st->area = area;
    st->offset = offset;
    st->lod_arg = lod_arg;
    st->lod = lod;
    st->grow = st->peak_den = (T)0;
    st->hit = (M)0;
    V3 foot = FN(v3_scale)(np, offset); /* orthogonal projection of the shading point */
    if (mode == FETCH_ORIGINAL) {
        T u, v;
        FN(plane_uv)(q, foot, &u, &v);
        st->p_it = foot;
        st->u_it = u;
        st->v_it = v;
        st->chose_p5 = (M)0;
        st->u = clamp(u, (T)0, (T)1);
        st->v = clamp(v, (T)0, (T)1);
        st->flod = lod;
        return;
    }
    V3 p_it;
    if (mode == FETCH_PEAK) {
        /* The weight's own peak on the plane: with n the plane's normal facing away from the
         * point, D its distance and c = n.z, the weight along foot + s e (e the unit projection
         * of +z onto the plane, sin = |z - c n|) is (D c + s sin) / (D^2 + s^2)^2, largest at
         * s = D sin / (sqrt(4 c^2 + 3 sin^2) + 2 c): between the foot point and the paper's p_it
         * (a quarter of the way for small tilts). */
        V3 n_out = FN(v3_scale)(np, offset < (T)0 ? (T)-1 : (T)1);
        T c = n_out.z;
        V3 e = FN(v3_sub)(FN(v3_make)((T)0, (T)0, (T)1), FN(v3_scale)(n_out, c));
        T sin2 = fmax(FN(v3_dot)(e, e), (T)0);
        T den = sqrt((real)4 * c * c + (real)3 * sin2) + (real)2 * c;
        T grow = plane_dist / fmax(den, (T)PEAK_EPS);
        st->grow = grow;
        st->peak_den = den;
        p_it = FN(v3_add)(foot, FN(v3_scale)(e, grow));
    } else {
        /* p_it: the clamped cosine's average direction (+z in LTC space) met with the light
         * plane; a plane the axis does not meet in front of the point falls back to the foot */
        T den = np.z;
        T hit = offset / den;
        st->hit = fabs(den) > REAL_EPS && hit > (real)0;
        p_it = FN(v3_select)(st->hit, FN(v3_make)((T)0, (T)0, hit), foot);
    }
    T u_it, v_it;
    FN(plane_uv)(q, p_it, &u_it, &v_it);
    st->p_it = p_it;
    st->u_it = u_it;
    st->v_it = v_it;
    if (chose_p5_given) {
        st->chose_p5 = *chose_p5_given;
        return;
    }
    T u5 = clamp(u_it, (T)0, (T)1), v5 = clamp(v_it, (T)0, (T)1);
    V3 p5 = FN(v3_add)(FN(v3_add)(q[0], FN(v3_scale)(e1, u5)), FN(v3_scale)(e2, v5));
    T best = FN(fetch_weight)(p5, np);
    T u = u5, v = v5;
    M chose_p5 = (M)-1; /* true */
    for (int k = 0; k < 4; ++k) {
        T w = FN(fetch_weight)(q[k], np);
        M larger = w > best * ((real)1 + (real)FETCH_TIE);
        best = larger ? w : best;
        u = larger ? (T)(k == 1 || k == 2) : u;
        v = larger ? (T)(k >= 2) : v;
        chose_p5 = larger ? (M)0 : chose_p5;
    }
    /* Eq. 5: widen the filter with the distance the clamp moved p_it */
    T du = u_it - u5, dv = v_it - v5;
    T dist = sqrt(du * du + dv * dv);
    T bias = dist * lod_max / (bias_max * fmax(lod, (T)1e-3)) * (lod_max - lod);
    st->chose_p5 = chose_p5;
    st->u = u;
    st->v = v;
    st->flod = chose_p5 ? fmin(lod + bias, (T)lod_max) : lod;
}

/* Where to fetch the filtered pattern for the (transformed) quad q: (u, v, lod) through *fu,
 * *fv, *flod (fetch_point_state). */
inline void FN(fetch_point)(const V3 *q, int mode, int n_levels, int texels, T lod_scale, real bias_max,
                            T *fu, T *fv, T *flod)
{
    FN(FetchState) st;
    FN(fetch_point_state)(q, mode, n_levels, texels, lod_scale, bias_max, 0, &st);
    *fu = st.u;
    *fv = st.v;
    *flod = st.flod;
}

/* Eq. 6: Delta = e^x / (e^x + e^-x), x = a cos theta + b. */
inline T FN(grazing_correction)(T cos_theta, real a, real b)
{
    return (real)1 / ((real)1 + exp((real)-2 * (a * cos_theta + b)));
}
