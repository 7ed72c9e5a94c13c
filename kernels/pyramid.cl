/* Building the filtered pattern pyramid and its adjoint (see pyramid.h). Each kernel runs one
 * work-item per (channel, row) of the level it writes, looping along the row: LANES outputs at a
 * time in SIMD away from the level's left and right borders (where every tap is inside the level
 * and the column normalisation is 1), one at a time near them; both compute the same sums in the
 * same order. */
#ifndef BRDF_VECTOR_WIDTH
#define BRDF_VECTOR_WIDTH 8
#endif
#define LANES BRDF_VECTOR_WIDTH
#include "pyramid.h"

#if LANES == 8 /* the SIMD blocks' strided and repeated loads as shuffles of contiguous ones */
#if REAL_IS_DOUBLE
typedef ulong8 shufv;
#else
typedef uint8 shufv;
#endif
#define LANE_SHUFFLES 1
#endif

/* Normalisation of the taps of output index o (0 <= o < (size + 1) / 2) along an axis of `size`
 * input texels: the sum of the taps 2o - 1 .. 2o + 2 that fall inside 0 .. size - 1 (2o always
 * does). Sums of eighths: exact in any order. */
inline real tap_norm(int o, int size)
{
    return (real)1 - (o == 0 ? (real)PYRAMID_TAP_OUTER : (real)0) -
           (2 * o + 1 >= size ? (real)PYRAMID_TAP_INNER : (real)0) - (2 * o + 2 >= size ? (real)PYRAMID_TAP_OUTER : (real)0);
}

/* Output j of a row of level k+1 from the four rows s[0..3] of level k (null where outside). */
inline real down_one(__global const real *const *s, int src_width, int j)
{
    real acc = 0;
    for (int a = 0; a < 4; ++a) {
        if (!s[a])
            continue;
        for (int b = 0; b < 4; ++b) {
            int x = 2 * j - 1 + b;
            if (x < 0 || x >= src_width)
                continue;
            acc += pyramid_tap(a) * pyramid_tap(b) * s[a][x];
        }
    }
    return acc;
}

/* Level k+1 (dst) from level k (src). */
__kernel void pyramid_down(__global real *pyr, __global const int *levels, int k)
{
    Level src = get_level(levels, k), dst = get_level(levels, k + 1);
    int g = get_global_id(0);
    if (g >= 3 * dst.height)
        return;
    int c = g / dst.height, i = g - c * dst.height;
    __global const real *plane = pyr + src.offset + (size_t)c * src.height * src.width;
    __global const real *s[4];
    for (int a = 0; a < 4; ++a) {
        int y = 2 * i - 1 + a;
        s[a] = (y >= 0 && y < src.height) ? plane + (size_t)y * src.width : 0;
    }
    __global real *out = pyr + dst.offset + (size_t)(c * dst.height + i) * dst.width;
    real ni = tap_norm(i, src.height);
    for (int j0 = 0; j0 < dst.width; j0 += LANES) {
        /* all taps 2 j - 1 .. 2 j + 2 of the block inside the row: tap_norm(j) = 1 */
        if (j0 >= 1 && 2 * j0 + 2 * LANES < src.width) {
            realv acc = 0;
            for (int a = 0; a < 4; ++a) {
                if (!s[a])
                    continue;
                /* tap b of output j0 + l is input 2 (j0 + l) - 1 + b */
                __global const real *row = s[a] + 2 * j0 - 1;
#ifdef LANE_SHUFFLES
                realv v0 = vloadv(0, row), v1 = vloadv(0, row + 8), v2 = vloadv(0, row + 2), v3 = vloadv(0, row + 10);
                const shufv even = (shufv)(0, 2, 4, 6, 8, 10, 12, 14), odd = even + (shufv)1;
                realv taps[4] = {shuffle2(v0, v1, even), shuffle2(v0, v1, odd), shuffle2(v2, v3, even),
                                 shuffle2(v2, v3, odd)};
#else
                realv taps[4];
                for (int b = 0; b < 4; ++b) {
                    real tap[LANES];
                    for (int l = 0; l < LANES; ++l)
                        tap[l] = row[2 * l + b];
                    taps[b] = vloadv(0, tap);
                }
#endif
                for (int b = 0; b < 4; ++b)
                    acc += pyramid_tap(a) * pyramid_tap(b) * taps[b];
            }
            vstorev(acc / (ni * (real)1), 0, out + j0);
        } else {
            for (int j = j0; j < min(j0 + LANES, dst.width); ++j)
                out[j] = down_one(s, src.width, j) / (ni * tap_norm(j, src.width));
        }
    }
}

/* The adjoint of pyramid_down at texel (c, y, x) of level k (src): the sum over the texels of level
 * k+1 (dst) whose taps cover it of their tap weight times grad[k+1]. Texel y is tap a = y - (2 i - 1)
 * (0..3) of exactly the rows i = (y + 1) / 2 - 1 and that + 1 (those inside the level), and
 * likewise for columns. */
inline real adjoint_gather(__global const real *grad, Level src, Level dst, int c, int y, int x)
{
    real acc = 0;
    int i0 = ((y + 1) >> 1) - 1, j0 = ((x + 1) >> 1) - 1;
    for (int i = i0; i <= i0 + 1; ++i) {
        if (i < 0 || i >= dst.height)
            continue;
        int a = y - (2 * i - 1);
        real ni = tap_norm(i, src.height);
        for (int j = j0; j <= j0 + 1; ++j) {
            if (j < 0 || j >= dst.width)
                continue;
            int b = x - (2 * j - 1);
            acc += pyramid_tap(a) * pyramid_tap(b) / (ni * tap_norm(j, src.width)) *
                   grad[dst.offset + (c * dst.height + i) * dst.width + j];
        }
    }
    return acc;
}

/* Adjoint of pyramid_down, as a gather: grad[k] += d level(k+1) / d level(k) applied to
 * grad[k+1]. */
__kernel void pyramid_down_adjoint(__global real *grad, __global const int *levels, int k)
{
    Level src = get_level(levels, k), dst = get_level(levels, k + 1);
    int g = get_global_id(0);
    if (g >= 3 * src.height)
        return;
    int c = g / src.height, y = g - c * src.height;
    __global real *row = grad + src.offset + (size_t)(c * src.height + y) * src.width;
    for (int x = 0; x < src.width; ++x)
        row[x] += adjoint_gather(grad, src, dst, c, y, x);
}

/* The backward pass's last step for level k (run from the coarsest level down): grad[k] = the sum
 * of the n_parts pyramid-shaped buffers of partial (in part order) at level k, plus (below the
 * coarsest level) the adjoint of pyramid_down applied to grad[k+1]. Each value of partial read is
 * set back to zero, so that after all levels the buffers are ready for the next backward pass
 * (fetch_backward_parts adds to them). */
__kernel void pyramid_adjoint_parts(__global real *grad, __global real *partial, int n_parts,
                                    int pyramid_size, __global const int *levels, int n_levels, int k)
{
    Level src = get_level(levels, k);
    int g = get_global_id(0);
    if (g >= 3 * src.height)
        return;
    int c = g / src.height, y = g - c * src.height;
    size_t start = src.offset + (size_t)(c * src.height + y) * src.width;
    int finer = k + 1 < n_levels;
    Level dst = get_level(levels, finer ? k + 1 : k);
    for (int x0 = 0; x0 < src.width; x0 += LANES) {
        /* the block's coarse columns j = x0 / 2 - 1 .. x0 / 2 + LANES / 2 + 1 inside the coarse
         * row, with tap_norm(j) = 1 (see adjoint_gather) */
        if (x0 >= 4 && x0 + LANES + 4 < src.width) {
            realv acc = 0;
            for (int part = 0; part < n_parts; ++part) {
                __global real *at = partial + (size_t)part * pyramid_size + start + x0;
                acc += vloadv(0, at);
                vstorev((realv)0, 0, at);
            }
            if (finer) {
                realv adj = 0;
                int i0 = ((y + 1) >> 1) - 1;
                for (int i = i0; i <= i0 + 1; ++i) {
                    if (i < 0 || i >= dst.height)
                        continue;
                    real ta = pyramid_tap(y - (2 * i - 1)), ni = tap_norm(i, src.height);
                    __global const real *row = grad + dst.offset + (size_t)(c * dst.height + i) * dst.width + x0 / 2 - 1;
                    /* x = x0 + l is tap 3 (even x) or 2 (odd) of its first column, row[(l + 1) / 2],
                     * and tap 1 or 0 of the second, the next one */
                    real wf[LANES], ws[LANES];
                    for (int l = 0; l < LANES; ++l) {
                        wf[l] = ta * pyramid_tap(3 - (l & 1)) / (ni * (real)1);
                        ws[l] = ta * pyramid_tap(1 - (l & 1)) / (ni * (real)1);
                    }
#ifdef LANE_SHUFFLES
                    realv v = vloadv(0, row);
                    const shufv to_first = (shufv)(0, 1, 1, 2, 2, 3, 3, 4);
                    realv first = shuffle(v, to_first), second = shuffle(v, to_first + (shufv)1);
#else
                    real f[LANES], n[LANES];
                    for (int l = 0; l < LANES; ++l) {
                        f[l] = row[(l + 1) >> 1];
                        n[l] = row[((l + 1) >> 1) + 1];
                    }
                    realv first = vloadv(0, f), second = vloadv(0, n);
#endif
                    adj += vloadv(0, wf) * first;
                    adj += vloadv(0, ws) * second;
                }
                acc += adj;
            }
            vstorev(acc, 0, grad + start + x0);
            continue;
        }
        for (int x = x0; x < min(x0 + LANES, src.width); ++x) {
            real acc = 0;
            for (int part = 0; part < n_parts; ++part) {
                acc += partial[(size_t)part * pyramid_size + start + x];
                partial[(size_t)part * pyramid_size + start + x] = 0;
            }
            if (finer)
                acc += adjoint_gather(grad, src, dst, c, y, x);
            grad[start + x] = acc;
        }
    }
}

/* Sets n 32-bit words to zero (new scratch buffers of the backward pass). */
__kernel void clear_words(__global uint *x, int n)
{
    int g = get_global_id(0);
    if (g < n)
        x[g] = 0;
}
