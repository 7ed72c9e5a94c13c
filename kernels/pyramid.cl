/* Building the filtered pattern pyramid and its adjoint (see pyramid.h). */
#include "pyramid.h"

/* Normalisation of the taps of output index o along an axis of `size` input texels. */
inline real tap_norm(int o, int size)
{
    real total = 0;
    for (int t = 0; t < 4; ++t) {
        int x = 2 * o - 1 + t;
        total += (x >= 0 && x < size) ? pyramid_tap(t) : (real)0;
    }
    return total;
}

/* Level k+1 (dst) from level k (src), one work-item per (channel, row, column) of dst. */
__kernel void pyramid_down(__global real *pyr, __global const int *levels, int k)
{
    Level src = get_level(levels, k), dst = get_level(levels, k + 1);
    int g = get_global_id(0);
    int plane = dst.width * dst.height;
    if (g >= 3 * plane)
        return;
    int c = g / plane, i = (g % plane) / dst.width, j = g % dst.width;
    real acc = 0;
    for (int a = 0; a < 4; ++a) {
        int y = 2 * i - 1 + a;
        if (y < 0 || y >= src.height)
            continue;
        for (int b = 0; b < 4; ++b) {
            int x = 2 * j - 1 + b;
            if (x < 0 || x >= src.width)
                continue;
            acc += pyramid_tap(a) * pyramid_tap(b) * pyr[src.offset + (c * src.height + y) * src.width + x];
        }
    }
    pyr[dst.offset + g] = acc / (tap_norm(i, src.height) * tap_norm(j, src.width));
}

/* Adjoint of pyramid_down, as a gather: grad[k] += d level(k+1) / d level(k) applied to
 * grad[k+1]. One work-item per (channel, row, column) of level k. */
__kernel void pyramid_down_adjoint(__global real *grad, __global const int *levels, int k)
{
    Level src = get_level(levels, k), dst = get_level(levels, k + 1);
    int g = get_global_id(0);
    int plane = src.width * src.height;
    if (g >= 3 * plane)
        return;
    int c = g / plane, y = (g % plane) / src.width, x = g % src.width;
    real acc = 0;
    for (int i = (y >> 1) - 1; i <= (y >> 1) + 1; ++i) {
        int a = y - (2 * i - 1);
        if (i < 0 || i >= dst.height || a < 0 || a > 3)
            continue;
        real ni = tap_norm(i, src.height);
        for (int j = (x >> 1) - 1; j <= (x >> 1) + 1; ++j) {
            int b = x - (2 * j - 1);
            if (j < 0 || j >= dst.width || b < 0 || b > 3)
                continue;
            acc += pyramid_tap(a) * pyramid_tap(b) / (ni * tap_norm(j, src.width)) *
                   grad[dst.offset + (c * dst.height + i) * dst.width + j];
        }
    }
    grad[src.offset + g] += acc;
}
