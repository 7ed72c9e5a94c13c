/* The online renderer of the paper (section 3.2): Cook-Torrance under a textured rectangular
 * light with LTCs (Heitz et al. 2016), the paper's fetch strategy, and its backward pass to the
 * light pattern.
 *
 * Per pixel: specular = intensity Delta(theta_v) (k_s norm + (1 - k_s) fresnel) E(M^-1 P) T_s,
 *            diffuse  = intensity k_d E(P) T_d,
 * with E the clamped-cosine polygon integral (polygon.h), T_s and T_d trilinear fetches of the
 * filtered pattern pyramid (pyramid.h), Delta the grazing-angle correction of Eq. 6.
 * FETCH_MODE 0 is the paper's fetch (the largest weight of Eq. 4 among the four transformed
 * corners and p5, with the LOD bias of Eq. 5); FETCH_MODE 2 the same with p5 at the exact peak
 * of Eq. 4's weight on the light plane; FETCH_MODE 1 the original TPR-LTC fetch (the
 * orthogonal projection of the shading point on the light plane). */
#ifndef BRDF_VECTOR_WIDTH
#define BRDF_VECTOR_WIDTH 8
#endif
/* Pixels per work-item: one per SIMD lane (ltcrender/ltc.py LANES). */
#define LANES BRDF_VECTOR_WIDTH
#include "polygon.h"
#include "ltc_table.h"
#include "pyramid.h"
#include "brdf.h"

#define FETCH_PAPER 0
/* A corner replaces p5 (or an earlier corner) only if its weight is larger by this fraction:
 * when p5 is clamped onto a corner the two weights tie, and rounding must not decide. */
#define FETCH_TIE ((real)1e-5)
#define FETCH_ORIGINAL 1
/* The paper's fetch with p5 from the exact peak of Eq. 4's weight on the light plane instead of
 * the average direction's intersection (ltc_shade_terms.h fetch_point). */
#define FETCH_PEAK 2
/* Floor of the peak's denominator: a plane facing away from +z puts its peak at infinity. */
#define PEAK_EPS 1e-6
/* Per pixel, the forward pass records what its backward needs:
 * (u, v, lod) of the specular and diffuse fetches, then the RGB factors multiplying them.
 * Stored as RECORD_STRIDE planes of batch * plane_pad reals (structure of arrays). */
#define RECORD_STRIDE 12

#define T realv
#define V3 realv3
#define M maskv
#define FN(name) name##_v
#include "ltc_shade_terms.h"
#undef T
#undef V3
#undef M
#undef FN

typedef struct {
    real3 corners[4];
    real3 camera;
    real s, intensity, delta_a, delta_b, lod_scale, bias_max, lod_scale_diffuse, lod_scale_rough;
} Scene;

inline Scene load_scene(__global const real *p)
{
    Scene sc;
    for (int k = 0; k < 4; ++k)
        sc.corners[k] = (real3)(p[3 * k], p[3 * k + 1], p[3 * k + 2]);
    sc.camera = (real3)(p[12], p[13], p[14]);
    sc.s = p[15];
    sc.intensity = p[16];
    sc.delta_a = p[17];
    sc.delta_b = p[18];
    sc.lod_scale = p[19];
    sc.bias_max = p[20];
    sc.lod_scale_diffuse = p[21];
    sc.lod_scale_rough = p[22];
    return sc;
}

/* Forward pass. Work-item g renders the LANES pixels p0 .. p0 + LANES - 1 of image b, one per
 * SIMD lane; each image's H * W pixels are padded to plane_pad (a multiple of LANES), and lanes
 * past the image's end compute a copy of its last pixel and store only records. Every per-pixel
 * choice is a selection (ltc_shade_terms.h, polygon_terms.h), the table lookup and the texel
 * loads are gathers. svbrdf: [B, 10, H, W]; image: [B, 3, H, W];
 * records: [RECORD_STRIDE, B, plane_pad]. */
__kernel void ltc_render(__global const real *svbrdf, int batch, int height, int width, int plane_pad,
                         __global const real *pyr, __global const int *levels, int n_levels,
                         int texels, __global const real *table, int table_size,
                         __global const real *scene_params, int fetch_mode,
                         __global real *image, __global real *records)
{
    int g = get_global_id(0);
    int blocks = plane_pad / LANES;
    if (g >= batch * blocks)
        return;
    Scene scene = load_scene(scene_params);
    int plane = height * width;
    int b = g / blocks, p0 = (g - b * blocks) * LANES;
    int valid = min(LANES, plane - p0); /* lanes holding pixels */
    __global const real *m = svbrdf + (size_t)b * 10 * plane + p0;
    real lane[LANES];
    realv ch[10];
    for (int c = 0; c < 10; ++c) {
        if (valid == LANES) {
            ch[c] = vloadv(0, m + c * plane);
        } else {
            for (int l = 0; l < LANES; ++l)
                lane[l] = m[c * plane + min(l, valid - 1)];
            ch[c] = vloadv(0, lane);
        }
    }
    real col[LANES], row[LANES]; /* of each lane's pixel */
    int i = p0 / width, j = p0 - i * width;
    for (int l = 0; l < LANES; ++l) {
        col[l] = (real)j;
        row[l] = (real)i;
        if (l + 1 < valid && ++j == width) {
            j = 0;
            ++i;
        }
    }
    realv3 n = v3_make_v(ch[0], ch[1], ch[2]);
    realv3 x = v3_make_v(((real)-0.5 + (vloadv(0, col) + (real)0.5) / (real)width) * scene.s,
                         ((real)0.5 - (vloadv(0, row) + (real)0.5) / (real)height) * scene.s, (realv)0);
    realv3 v = v3_normalize_v(v3_sub_v(v3_splat_v(scene.camera), x));
    realv cos_v = v3_dot_v(n, v);
    maskv lit = cos_v > (real)0; /* else seen from below its shading horizon: black */

    realv entry[TABLE_STRIDE]; /* M^-1 00, 02, 20, 22, norm, fresnel */
    ltc_lookup_entries_v(table, table_size, ch[6], cos_v, entry);
    realv m00 = entry[0], m02 = entry[1], m20 = entry[2], m22 = entry[3], norm = entry[4], fresnel = entry[5];

    realv3 x_axis, y_axis, q[4], qt[4], ff;
    view_frame_v(n, v, &x_axis, &y_axis);
    for (int k = 0; k < 4; ++k) {
        realv3 w = v3_sub_v(v3_splat_v(scene.corners[k]), x);
        q[k] = v3_make_v(v3_dot_v(w, x_axis), v3_dot_v(w, y_axis), v3_dot_v(w, n));
        qt[k] = v3_make_v(m00 * q[k].x + m02 * q[k].z, q[k].y, m20 * q[k].x + m22 * q[k].z);
    }
    /* specular: LTC-transformed quad */
    realv rec[RECORD_STRIDE];
    realv e_spec = quad_cosine_integral_v(qt, &ff);
    /* the specular footprint's scale, linear in the roughness (ltcrender/ltc.py LOD_SCALE_ROUGH) */
    realv spec_scale = (realv)scene.lod_scale + (scene.lod_scale_rough - scene.lod_scale) * ch[6];
    fetch_point_v(qt, fetch_mode, n_levels, texels, spec_scale, scene.bias_max, &rec[0], &rec[1], &rec[2]);
    realv spec = scene.intensity * grazing_correction_v(cos_v, scene.delta_a, scene.delta_b) * e_spec;
    /* diffuse: the clamped cosine itself (M = I) */
    realv e_diff = quad_cosine_integral_v(q, &ff);
    fetch_point_v(q, fetch_mode, n_levels, texels, (realv)scene.lod_scale_diffuse, scene.bias_max, &rec[3], &rec[4],
                  &rec[5]);
    realv diff = scene.intensity * e_diff;
    for (int c = 0; c < 3; ++c) {
        realv ks = ch[7 + c];
        rec[6 + c] = spec * (ks * norm + ((real)1 - ks) * fresnel);
        rec[9 + c] = diff * ch[3 + c];
    }
    for (int k = 0; k < RECORD_STRIDE; ++k)
        rec[k] = lit ? rec[k] : (realv)0;

    /* the pattern fetches (unlit lanes fetch at (0, 0, 0), with zero weights) */
    realv ts[3], td[3];
    pyramid_fetch_v(pyr, levels, n_levels, rec[0], rec[1], rec[2], ts);
    pyramid_fetch_v(pyr, levels, n_levels, rec[3], rec[4], rec[5], td);
    __global real *out = image + (size_t)b * 3 * plane + p0;
    for (int c = 0; c < 3; ++c) {
        realv color = rec[6 + c] * ts[c] + rec[9 + c] * td[c];
        if (valid == LANES) {
            vstorev(color, 0, out + c * plane);
        } else {
            vstorev(color, 0, lane);
            for (int l = 0; l < valid; ++l)
                out[c * plane + l] = lane[l];
        }
    }
    size_t n_rec = (size_t)batch * plane_pad, r0 = (size_t)b * plane_pad + p0;
    for (int k = 0; k < RECORD_STRIDE; ++k)
        vstorev(rec[k], 0, records + k * n_rec + r0);
}

/* Adds the gradients of the trilinear fetches at (u, v, lod) of `valid` consecutive pixels (the
 * first lanes), w_rgb[3] = dL/d(fetched colour), to a pyramid-shaped buffer: the taps in SIMD,
 * then the additions pixel by pixel, each pixel's specular fetch (first) and diffuse fetch
 * (where `diffuse`) before the next pixel's. */
inline void scatter_fetches(__global real *dst, __global const int *levels, int n_levels, int valid,
                            const realv *spec, const realv *spec_rgb, int diffuse, const realv *diff,
                            const realv *diff_rgb)
{
    int index[2][8][LANES], plane[2][8][LANES];
    real add[2][8][3][LANES];
    for (int f = 0; f < 1 + diffuse; ++f) {
        const realv *at = f ? diff : spec, *rgb = f ? diff_rgb : spec_rgb;
        intv idx[8], pl[8];
        realv weight[8];
        trilinear_taps_v(levels, n_levels, at[0], at[1], at[2], idx, weight, pl);
        for (int t = 0; t < 8; ++t) {
            vstorev(idx[t], 0, index[f][t]);
            vstorev(pl[t], 0, plane[f][t]);
            for (int c = 0; c < 3; ++c)
                vstorev(weight[t] * rgb[c], 0, add[f][t][c]);
        }
    }
    for (int l = 0; l < valid; ++l)
        for (int f = 0; f < 1 + diffuse; ++f)
            for (int t = 0; t < 8; ++t) {
                int i = index[f][t][l], p = plane[f][t][l];
                dst[i] += add[f][t][0][l];
                dst[i + p] += add[f][t][1][l];
                dst[i + 2 * p] += add[f][t][2][l];
            }
}

/* Backward of the fetches, deterministically: work-item `part` of n_parts owns a private
 * pyramid-sized buffer partial[part] (zero on entry: pyramid_adjoint_parts leaves it so) and adds the fetch gradients of its own contiguous range of
 * blocks of LANES pixels (as the forward pass renders them) to it in pixel order;
 * pyramid_adjoint_parts (pyramid.cl) then sums the buffers in part order (a gather) and applies
 * the pyramid's adjoint. No atomics, so the result does not depend on scheduling. */
__kernel void fetch_backward_parts(__global const real *grad_image, __global const real *records,
                                   int batch, int plane, int plane_pad, __global const int *levels,
                                   int n_levels, int pyramid_size, int diffuse_gradient, int n_parts,
                                   __global real *partial)
{
    int part = get_global_id(0);
    if (part >= n_parts)
        return;
    __global real *dst = partial + (size_t)part * pyramid_size; /* zero on entry */
    int blocks = plane_pad / LANES, total = batch * blocks;
    int chunk = (total + n_parts - 1) / n_parts;
    int end = min(total, (part + 1) * chunk);
    size_t n_rec = (size_t)batch * plane_pad;
    real lane[LANES];
    for (int g = part * chunk; g < end; ++g) {
        int b = g / blocks, p0 = (g - b * blocks) * LANES;
        int valid = min(LANES, plane - p0);
        __global const real *gi = grad_image + (size_t)b * 3 * plane + p0;
        __global const real *rec = records + (size_t)b * plane_pad + p0;
        realv at[RECORD_STRIDE], grad, spec_rgb[3], diff_rgb[3];
        for (int k = 0; k < RECORD_STRIDE; ++k)
            at[k] = vloadv(0, rec + k * n_rec);
        for (int c = 0; c < 3; ++c) {
            if (valid == LANES) {
                grad = vloadv(0, gi + c * plane);
            } else {
                for (int l = 0; l < LANES; ++l)
                    lane[l] = gi[c * plane + min(l, valid - 1)];
                grad = vloadv(0, lane);
            }
            spec_rgb[c] = grad * at[6 + c];
            diff_rgb[c] = grad * at[9 + c];
        }
        scatter_fetches(dst, levels, n_levels, valid, at, spec_rgb, diffuse_gradient, at + 3, diff_rgb);
    }
}
