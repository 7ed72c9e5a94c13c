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
#include "common.h"

#define PYRAMID_MAX_LEVELS 16

typedef struct {
    int width, height, offset; /* offset of channel 0 in the pyramid buffer */
} Level;

inline Level get_level(__global const int *levels, int k)
{
    Level l = {levels[3 * k], levels[3 * k + 1], levels[3 * k + 2]};
    return l;
}

/* Weight of tap t (0..3) of the decimation filter. */
inline real pyramid_tap(int t) { return (t == 0 || t == 3) ? (real)0.125 : (real)0.375; }

/* Bilinear taps of (u, v) in [0,1]^2 at a level: 4 texel indices (channel 0) and weights. */
inline void bilinear_taps(Level l, real u, real v, int *index, real *weight)
{
    real x = clamp(u, (real)0, (real)1) * (real)l.width - (real)0.5;
    real y = clamp(v, (real)0, (real)1) * (real)l.height - (real)0.5;
    real fx = floor(x), fy = floor(y);
    real tx = x - fx, ty = y - fy;
    int x0 = clamp((int)fx, 0, l.width - 1), x1 = clamp((int)fx + 1, 0, l.width - 1);
    int y0 = clamp((int)fy, 0, l.height - 1), y1 = clamp((int)fy + 1, 0, l.height - 1);
    index[0] = l.offset + y0 * l.width + x0;
    index[1] = l.offset + y0 * l.width + x1;
    index[2] = l.offset + y1 * l.width + x0;
    index[3] = l.offset + y1 * l.width + x1;
    weight[0] = ((real)1 - tx) * ((real)1 - ty);
    weight[1] = tx * ((real)1 - ty);
    weight[2] = ((real)1 - tx) * ty;
    weight[3] = tx * ty;
}

/* The two levels of a trilinear fetch at level of detail lod, and their blend weights. */
inline void trilinear_levels(real lod, int n_levels, int *k0, int *k1, real *w1)
{
    real l = clamp(lod, (real)0, (real)(n_levels - 1));
    *k0 = min((int)floor(l), n_levels - 1);
    *k1 = min(*k0 + 1, n_levels - 1);
    *w1 = l - (real)(*k0);
}

/* The 8 taps of a trilinear fetch (4 bilinear taps on each of two levels): channel-0 indices,
 * weights, and each tap's channel stride (its level's plane size). */
inline void trilinear_taps(__global const int *levels, int n_levels, real u, real v, real lod, int *index,
                           real *weight, int *plane)
{
    int k0, k1;
    real w1;
    trilinear_levels(lod, n_levels, &k0, &k1, &w1);
    for (int s = 0; s < 2; ++s) {
        Level l = get_level(levels, s ? k1 : k0);
        real wl = s ? w1 : (real)1 - w1;
        bilinear_taps(l, u, v, index + 4 * s, weight + 4 * s);
        for (int t = 4 * s; t < 4 * s + 4; ++t) {
            weight[t] *= wl;
            plane[t] = l.width * l.height;
        }
    }
}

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

#endif
