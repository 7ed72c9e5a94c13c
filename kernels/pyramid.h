/* The filtered pyramid of a light pattern ("filtering in mipmapping", paper section 3.2): level
 * k+1 is level k filtered by a separable 4-tap kernel (binomial 1 3 3 1, a discrete Gaussian of
 * sigma ~0.87 texels) and decimated by 2, so every level is built from the filtered level below
 * and gradients reach level 0 through all of them. Taps that fall outside the screen are dropped
 * and the rest renormalised (the renormalised texture-space Gaussian of Heitz et al. 2016): the
 * screen's edge is not darkened by the black around it. Fetches are clamped to the screen.
 *
 * A pyramid is one buffer of levels [3, H_k, W_k] back to back; `level` describes one. */
#ifndef PYRAMID_H
#define PYRAMID_H
#include "vec3.h"

#define PYRAMID_MAX_LEVELS 16

typedef struct {
    int width, height, offset; /* offset of channel 0 in the pyramid buffer */
} Level;

inline Level get_level(__global const int *levels, int k)
{
    Level l = {levels[3 * k], levels[3 * k + 1], levels[3 * k + 2]};
    return l;
}

#ifndef PYRAMID_TAP_OUTER
#error "PYRAMID_TAP_OUTER: passed by ltcrender/kernel_interface.py"
#endif
#ifndef PYRAMID_TAP_INNER
#error "PYRAMID_TAP_INNER: passed by ltcrender/kernel_interface.py"
#endif

/* Weight of tap t (0..3) of the decimation filter (symmetric: outer, inner, inner, outer). */
inline real pyramid_tap(int t) { return (t == 0 || t == 3) ? (real)PYRAMID_TAP_OUTER : (real)PYRAMID_TAP_INNER; }

/* (width, height, offset) of level k (per lane for the vector version). */
inline void level_of(__global const int *levels, int k, int *width, int *height, int *offset)
{
    *width = levels[3 * k];
    *height = levels[3 * k + 1];
    *offset = levels[3 * k + 2];
}

#define T real
#define I int
#define FN(name) name
#include "pyramid_taps_terms.h"
#undef T
#undef I
#undef FN

#ifdef BRDF_VECTOR_WIDTH
inline void level_of_v(__global const int *levels, intv k, intv *width, intv *height, intv *offset)
{
    intv k3 = (intv)3 * k;
    *width = gather_int_v(levels, k3);
    *height = gather_int_v(levels, k3 + (intv)1);
    *offset = gather_int_v(levels, k3 + (intv)2);
}

#define T realv
#define I intv
#define FN(name) name##_v
#include "pyramid_taps_terms.h"
#undef T
#undef I
#undef FN
#endif

/* Trilinear fetch of the RGB pattern pyramid. */
inline real3 pyramid_fetch(__global const real *pyr, __global const int *levels, int n_levels,
                           real u, real v, real lod)
{
    int index[8], plane[8];
    real weight[8];
    trilinear_taps(levels, n_levels, u, v, lod, index, weight, plane);
    real3 out = (real3)(0, 0, 0);
    for (int t = 0; t < 8; ++t)
        out += weight[t] * (real3)(pyr[index[t]], pyr[index[t] + plane[t]], pyr[index[t] + 2 * plane[t]]);
    return out;
}

#ifdef BRDF_VECTOR_WIDTH
/* Trilinear fetches at BRDF_VECTOR_WIDTH (u, v, lod), one per lane (texel loads as gathers); sums
 * in the order of pyramid_fetch. rgb[3]: the colours. */
inline void pyramid_fetch_v(__global const real *pyr, __global const int *levels, int n_levels, realv u,
                            realv v, realv lod, realv *rgb)
{
    intv index[8], plane[8];
    realv weight[8];
    trilinear_taps_v(levels, n_levels, u, v, lod, index, weight, plane);
    rgb[0] = rgb[1] = rgb[2] = (realv)0;
    for (int t = 0; t < 8; ++t)
        for (int c = 0; c < 3; ++c)
            rgb[c] += weight[t] * gather_v(pyr, index[t] + (intv)c * plane[t]);
}

/* pyramid_fetch_v and the fetched colours' derivatives with respect to u, v and lod
 * (trilinear_taps_d: piecewise, zero across the clamps): rgb[3], d_u[3], d_v[3], d_lod[3]. */
inline void pyramid_fetch_d_v(__global const real *pyr, __global const int *levels, int n_levels, realv u,
                              realv v, realv lod, realv *rgb, realv *d_u, realv *d_v, realv *d_lod)
{
    intv index[8], plane[8];
    realv weight[8], du[8], dv[8], dlod[8];
    trilinear_taps_d_v(levels, n_levels, u, v, lod, index, weight, plane, du, dv, dlod);
    for (int c = 0; c < 3; ++c)
        rgb[c] = d_u[c] = d_v[c] = d_lod[c] = (realv)0;
    for (int t = 0; t < 8; ++t)
        for (int c = 0; c < 3; ++c) {
            realv texel = gather_v(pyr, index[t] + (intv)c * plane[t]);
            rgb[c] += weight[t] * texel;
            d_u[c] += du[t] * texel;
            d_v[c] += dv[t] * texel;
            d_lod[c] += dlod[t] * texel;
        }
}
#endif

#endif
