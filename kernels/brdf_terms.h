/* The Cook-Torrance terms, written once and included by brdf.h for each arithmetic type:
 * T is `real` (FN(x) = x) and, where BRDF_VECTOR_WIDTH is set, a vector of reals
 * (FN(x) = x##_v) so that a kernel can evaluate several samples per work-item in SIMD.
 * Every direction enters through cosines: cos_v = n.v, cos_l = n.l, v_dot_l = v.l, from which
 * h = (v + l) / |v + l|, |v + l| = sqrt(2 (1 + v.l)), n.h = (cos_v + cos_l) / |v + l| and
 * v.h = sqrt((1 + v.l) / 2). No include guard: included once per type. */

inline T FN(ggx_D)(T alpha, T cos_h)
{
    T a2 = alpha * alpha;
    T d = cos_h * cos_h * (a2 - (real)1) + (real)1;
    return a2 / (PI_R * d * d);
}

/* Smith Lambda for GGX: (-1 + sqrt(1 + alpha^2 tan^2 theta)) / 2. */
inline T FN(ggx_lambda)(T alpha, T cos_w)
{
    T c2 = fmax(cos_w * cos_w, COS_MIN * COS_MIN);
    T tan2 = fmax((real)1 - c2, (real)0) / c2;
    return (sqrt((real)1 + alpha * alpha * tan2) - (real)1) * (real)0.5;
}

inline T FN(ggx_G1)(T alpha, T cos_w) { return (real)1 / ((real)1 + FN(ggx_lambda)(alpha, cos_w)); }

inline T FN(masking_G)(T alpha, T cos_v, T cos_l)
{
#if MASKING == MASKING_HEIGHT_CORRELATED
    return (real)1 / ((real)1 + FN(ggx_lambda)(alpha, cos_v) + FN(ggx_lambda)(alpha, cos_l));
#elif MASKING == MASKING_UNCORRELATED
    return FN(ggx_G1)(alpha, cos_v) * FN(ggx_G1)(alpha, cos_l);
#elif MASKING == MASKING_SCHLICK_GGX
    T k = alpha * (real)0.5;
    return cos_v / (cos_v * ((real)1 - k) + k) * cos_l / (cos_l * ((real)1 - k) + k);
#else
#error "unknown MASKING"
#endif
}

/* Schlick's (1 - v.h)^5. */
inline T FN(schlick_weight)(T v_dot_h)
{
    T x = (real)1 - fmin(fmax(v_dot_h, (real)0), (real)1);
    T x2 = x * x;
    return x2 * x2 * x;
}

inline T FN(half_vector_cos)(T cos_v, T cos_l, T v_dot_l)
{
    return (cos_v + cos_l) * rsqrt(fmax((real)2 * ((real)1 + v_dot_l), REAL_EPS));
}

/* Specular lobe times cosine with F = 1: D G / (4 n.v); zero below either horizon. */
inline T FN(spec_cos)(T alpha, T cos_v, T cos_l, T v_dot_l)
{
    T cv = fmax(cos_v, COS_MIN);
    T value = FN(ggx_D)(alpha, FN(half_vector_cos)(cos_v, cos_l, v_dot_l)) *
              FN(masking_G)(alpha, cv, fmax(cos_l, COS_MIN)) / ((real)4 * cv);
    return (cos_l > (real)0 && cos_v > (real)0) ? value : (T)0;
}

/* Density (solid angle) of l when sampled through the GGX visible normals of v:
 * G1(v) D(h) / (4 n.v). The sampling always uses Smith's G1, whatever MASKING is. */
inline T FN(spec_pdf)(T alpha, T cos_v, T cos_l, T v_dot_l)
{
    T cv = fmax(cos_v, COS_MIN);
    T value = FN(ggx_G1)(alpha, cv) *
              FN(ggx_D)(alpha, FN(half_vector_cos)(cos_v, cos_l, v_dot_l)) / ((real)4 * cv);
    /* below the horizon too: the sampler does produce such directions (where f = 0), and MIS
     * estimates need its true density there */
    return (cos_v > (real)0 && FN(half_vector_cos)(cos_v, cos_l, v_dot_l) > (real)0) ? value : (T)0;
}
