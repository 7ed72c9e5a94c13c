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
 * orthogonal projection of the shading point on the light plane).
 *
 * Backward passes: to the pattern (fetch_backward_parts, then pyramid.cl's adjoint), and to the
 * maps (ltc_render_maps_backward: per pixel, the forward recomputed and its adjoint,
 * ltc_adjoint_terms.h). */
#ifndef BRDF_VECTOR_WIDTH
#define BRDF_VECTOR_WIDTH 8
#endif
/* Pixels per work-item: one per SIMD lane (ltcrender/ltc.py LANES). */
#define LANES BRDF_VECTOR_WIDTH
#include "polygon.h"
#include "ltc_table.h"
#include "pyramid.h"
#include "brdf.h"

/* The host passes these (ltcrender/kernel_interface.py, the one definition of each):
 * FETCH_PAPER, FETCH_ORIGINAL, FETCH_PEAK: the fetch strategies (fetch_mode; FETCH_PEAK is the
 *   paper's fetch with p5 from the exact peak of Eq. 4's weight on the light plane instead of the
 *   average direction's intersection, ltc_shade_terms.h fetch_point);
 * FETCH_TIE: a corner replaces p5 (or an earlier corner) only if its weight is larger by this
 *   fraction: when p5 is clamped onto a corner the two weights tie, and rounding must not decide;
 * PEAK_EPS: the floor of the peak's denominator (a plane facing away from +z puts its peak at
 *   infinity);
 * SCENE_<FIELD>: the offsets of the scene vector's fields (load_scene);
 * RECORD_STRIDE: per pixel, the forward pass records what its backward needs: (u, v, lod) of the
 *   specular and diffuse fetches, then the RGB factors multiplying them; stored as RECORD_STRIDE
 *   planes of batch * plane_pad reals (structure of arrays);
 * FETCH_RECORD_STRIDE: below. */
#ifndef FETCH_PAPER
#error "FETCH_PAPER: passed by ltcrender/kernel_interface.py"
#endif
#ifndef FETCH_ORIGINAL
#error "FETCH_ORIGINAL: passed by ltcrender/kernel_interface.py"
#endif
#ifndef FETCH_PEAK
#error "FETCH_PEAK: passed by ltcrender/kernel_interface.py"
#endif
#ifndef FETCH_TIE
#error "FETCH_TIE: passed by ltcrender/kernel_interface.py"
#endif
#ifndef PEAK_EPS
#error "PEAK_EPS: passed by ltcrender/kernel_interface.py"
#endif
#ifndef RECORD_STRIDE
#error "RECORD_STRIDE: passed by ltcrender/kernel_interface.py"
#endif
#ifndef FETCH_RECORD_STRIDE
#error "FETCH_RECORD_STRIDE: passed by ltcrender/kernel_interface.py"
#endif
#if !defined(SCENE_CORNERS) || !defined(SCENE_CAMERA) || !defined(SCENE_S) || !defined(SCENE_INTENSITY) || \
    !defined(SCENE_DELTA_A) || !defined(SCENE_DELTA_B) || !defined(SCENE_LOD_SCALE) || !defined(SCENE_BIAS_MAX) || \
    !defined(SCENE_LOD_SCALE_DIFFUSE) || !defined(SCENE_LOD_SCALE_ROUGH)
#error "SCENE_<FIELD>: passed by ltcrender/kernel_interface.py"
#endif
/* Where the maps' gradient is wanted, the forward also records the fetched colours and their
 * derivatives in u, v and lod (the same gathers; cheaper than fetching again in the backward):
 * for the specular then the diffuse fetch, T[3], dT/du[3], dT/dv[3], dT/dlod[3]; then whether
 * each fetch chose p5 (1) or a corner (0), so that the backward need not make the argmax again.
 * Each block of the forward's LANES pixels keeps its FETCH_RECORD_STRIDE x LANES values together
 * ([B * plane_pad / LANES, FETCH_RECORD_STRIDE, LANES]): one contiguous write per work-item,
 * which ran both passes faster here than planes (18 % for the backward). FETCH_RECORD_STRIDE
 * values per pixel. */

#define T realv
#define V3 realv3
#define M maskv
#define FN(name) name##_v
#include "ltc_shade_terms.h"
#include "ltc_adjoint_terms.h"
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
        sc.corners[k] = (real3)(p[SCENE_CORNERS + 3 * k], p[SCENE_CORNERS + 3 * k + 1], p[SCENE_CORNERS + 3 * k + 2]);
    sc.camera = (real3)(p[SCENE_CAMERA], p[SCENE_CAMERA + 1], p[SCENE_CAMERA + 2]);
    sc.s = p[SCENE_S];
    sc.intensity = p[SCENE_INTENSITY];
    sc.delta_a = p[SCENE_DELTA_A];
    sc.delta_b = p[SCENE_DELTA_B];
    sc.lod_scale = p[SCENE_LOD_SCALE];
    sc.bias_max = p[SCENE_BIAS_MAX];
    sc.lod_scale_diffuse = p[SCENE_LOD_SCALE_DIFFUSE];
    sc.lod_scale_rough = p[SCENE_LOD_SCALE_ROUGH];
    return sc;
}

/* The LANES pixels p0 .. p0 + LANES - 1 of image b (lanes past the image's end, `valid` and
 * on, copy its last pixel): the 10 map channels ch[10] and the surface points *x. */
inline void load_block(__global const real *svbrdf, const Scene *scene, int b, int p0, int valid, int height,
                       int width, realv *ch, realv3 *x)
{
    int plane = height * width;
    __global const real *m = svbrdf + (size_t)b * 10 * plane + p0;
    real lane[LANES];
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
    *x = v3_make_v(((real)-0.5 + (vloadv(0, col) + (real)0.5) / (real)width) * scene->s,
                   ((real)0.5 - (vloadv(0, row) + (real)0.5) / (real)height) * scene->s, (realv)0);
}

/* One plane of image b's `valid` pixels from p0 on, as LANES lanes (the last pixel repeated). */
inline realv load_plane(__global const real *p, int valid)
{
    if (valid == LANES)
        return vloadv(0, p);
    real lane[LANES];
    for (int l = 0; l < LANES; ++l)
        lane[l] = p[min(l, valid - 1)];
    return vloadv(0, lane);
}

/* Everything the renderer computes for a block of pixels before the pattern is fetched. */
typedef struct {
    realv3 n, v, x_axis, y_axis;
    realv3 q[4], qt[4];  /* the light's corners in the shading frame; transformed by M^-1 */
    realv cos_v;
    maskv lit;           /* cos_v > 0, else seen from below its shading horizon: black */
    realv entry[TABLE_STRIDE]; /* M^-1 00, 02, 20, 22, norm, fresnel */
    realv ff_spec, ff_diff; /* the form factors' z components (before the one-sided clamp) */
    realv3 dff_spec[4], dff_diff[4]; /* their gradients with respect to qt and q (derivatives only) */
    realv spec_scale;    /* the specular fetch's LOD scale */
    realv delta;         /* Eq. 6 */
    realv spec, diff;    /* intensity Delta E(M^-1 P) and intensity E(P) */
    FetchState_v fs, fd; /* the specular and diffuse fetches */
} Shading;

/* The renderer's per-pixel maths up to the fetches, for the maps ch[10] at the surface points x.
 * Where d_entry_r and d_entry_cos are given (not null), the table lookup's derivatives with
 * respect to the roughness and cos theta_v go there, and the form factors come with their
 * gradients (s->dff_spec, s->dff_diff). */
inline void shade(const Scene *scene, __global const real *table, int table_size, const realv *ch, realv3 x,
                  int fetch_mode, int n_levels, int texels, realv *d_entry_r, realv *d_entry_cos,
                  const maskv *chose_p5, Shading *s)
{
    realv3 n = v3_make_v(ch[0], ch[1], ch[2]);
    realv3 v = v3_normalize_v(v3_sub_v(v3_splat_v(scene->camera), x));
    realv cos_v = v3_dot_v(n, v);
    s->n = n;
    s->v = v;
    s->cos_v = cos_v;
    s->lit = cos_v > (real)0;
    if (d_entry_r)
        ltc_lookup_entries_d_v(table, table_size, ch[6], cos_v, s->entry, d_entry_r, d_entry_cos);
    else
        ltc_lookup_entries_v(table, table_size, ch[6], cos_v, s->entry);
    realv m00 = s->entry[0], m02 = s->entry[1], m20 = s->entry[2], m22 = s->entry[3];
    view_frame_v(n, v, &s->x_axis, &s->y_axis);
    for (int k = 0; k < 4; ++k) {
        realv3 w = v3_sub_v(v3_splat_v(scene->corners[k]), x);
        realv3 qk = v3_make_v(v3_dot_v(w, s->x_axis), v3_dot_v(w, s->y_axis), v3_dot_v(w, n));
        s->q[k] = qk;
        s->qt[k] = v3_make_v(m00 * qk.x + m02 * qk.z, qk.y, m20 * qk.x + m22 * qk.z);
    }
    realv3 ff;
    /* specular: LTC-transformed quad */
    if (d_entry_r) {
        s->ff_spec = quad_form_factor_z_grad_v(s->qt, s->dff_spec);
    } else {
        quad_cosine_integral_v(s->qt, &ff);
        s->ff_spec = ff.z;
    }
    realv e_spec = fmax(s->ff_spec, (realv)0); /* one-sided */
    /* the specular footprint's scale, linear in the roughness (ltcrender/ltc.py LOD_SCALE_ROUGH) */
    s->spec_scale = (realv)scene->lod_scale + (scene->lod_scale_rough - scene->lod_scale) * ch[6];
    fetch_point_state_v(s->qt, fetch_mode, n_levels, texels, s->spec_scale, scene->bias_max, chose_p5, &s->fs);
    s->delta = grazing_correction_v(cos_v, scene->delta_a, scene->delta_b);
    s->spec = scene->intensity * s->delta * e_spec;
    /* diffuse: the clamped cosine itself (M = I) */
    if (d_entry_r) {
        s->ff_diff = quad_form_factor_z_grad_v(s->q, s->dff_diff);
    } else {
        quad_cosine_integral_v(s->q, &ff);
        s->ff_diff = ff.z;
    }
    realv e_diff = fmax(s->ff_diff, (realv)0);
    fetch_point_state_v(s->q, fetch_mode, n_levels, texels, (realv)scene->lod_scale_diffuse, scene->bias_max,
                        chose_p5 ? chose_p5 + 1 : 0, &s->fd);
    s->diff = scene->intensity * e_diff;
}

/* Forward pass (ltc_render, ltc_render_for_maps). Work-item g renders the LANES pixels
 * p0 .. p0 + LANES - 1 of image b, one per SIMD lane; each image's H * W pixels are padded to
 * plane_pad (a multiple of LANES), and lanes
 * past the image's end compute a copy of its last pixel and store only records. Every per-pixel
 * choice is a selection (ltc_shade_terms.h, polygon_terms.h), the table lookup and the texel
 * loads are gathers. svbrdf: [B, 10, H, W]; image: [B, 3, H, W];
 * records: [RECORD_STRIDE, B, plane_pad]. */
inline void render_block(__global const real *svbrdf, int batch, int height, int width, int plane_pad,
                         __global const real *pyr, __global const int *levels, int n_levels, int texels,
                         __global const real *table, int table_size, __global const real *scene_params,
                         int fetch_mode, __global real *image, __global real *records,
                         __global real *fetch_records)
{
    int g = get_global_id(0);
    int blocks = plane_pad / LANES;
    if (g >= batch * blocks)
        return;
    Scene scene = load_scene(scene_params);
    int plane = height * width;
    int b = g / blocks, p0 = (g - b * blocks) * LANES;
    int valid = min(LANES, plane - p0); /* lanes holding pixels */
    realv ch[10];
    realv3 x;
    load_block(svbrdf, &scene, b, p0, valid, height, width, ch, &x);
    Shading s;
    shade(&scene, table, table_size, ch, x, fetch_mode, n_levels, texels, 0, 0, 0, &s);
    realv rec[RECORD_STRIDE];
    rec[0] = s.fs.u;
    rec[1] = s.fs.v;
    rec[2] = s.fs.flod;
    rec[3] = s.fd.u;
    rec[4] = s.fd.v;
    rec[5] = s.fd.flod;
    for (int c = 0; c < 3; ++c) {
        realv ks = ch[7 + c];
        rec[6 + c] = s.spec * (ks * s.entry[4] + ((real)1 - ks) * s.entry[5]);
        rec[9 + c] = s.diff * ch[3 + c];
    }
    for (int k = 0; k < RECORD_STRIDE; ++k)
        rec[k] = s.lit ? rec[k] : (realv)0;

    /* the pattern fetches (unlit lanes fetch at (0, 0, 0), with zero weights) */
    realv ts[3], td[3];
    size_t n_rec = (size_t)batch * plane_pad, r0 = (size_t)b * plane_pad + p0;
    if (fetch_records) { /* null unless the maps' gradient is wanted */
        realv fd[FETCH_RECORD_STRIDE];
        pyramid_fetch_d_v(pyr, levels, n_levels, rec[0], rec[1], rec[2], fd, fd + 3, fd + 6, fd + 9);
        pyramid_fetch_d_v(pyr, levels, n_levels, rec[3], rec[4], rec[5], fd + 12, fd + 15, fd + 18, fd + 21);
        fd[24] = s.fs.chose_p5 ? (realv)1 : (realv)0;
        fd[25] = s.fd.chose_p5 ? (realv)1 : (realv)0;
        __global real *frec = fetch_records + r0 * FETCH_RECORD_STRIDE; /* r0: a multiple of LANES */
        for (int k = 0; k < FETCH_RECORD_STRIDE; ++k)
            vstorev(fd[k], 0, frec + k * LANES);
        for (int c = 0; c < 3; ++c) {
            ts[c] = fd[c];
            td[c] = fd[12 + c];
        }
    } else {
        pyramid_fetch_v(pyr, levels, n_levels, rec[0], rec[1], rec[2], ts);
        pyramid_fetch_v(pyr, levels, n_levels, rec[3], rec[4], rec[5], td);
    }
    __global real *out = image + (size_t)b * 3 * plane + p0;
    real lane[LANES];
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
    for (int k = 0; k < RECORD_STRIDE; ++k)
        vstorev(rec[k], 0, records + k * n_rec + r0);
}

__kernel void ltc_render(__global const real *svbrdf, int batch, int height, int width, int plane_pad,
                         __global const real *pyr, __global const int *levels, int n_levels,
                         int texels, __global const real *table, int table_size,
                         __global const real *scene_params, int fetch_mode,
                         __global real *image, __global real *records)
{
    render_block(svbrdf, batch, height, width, plane_pad, pyr, levels, n_levels, texels, table, table_size,
                 scene_params, fetch_mode, image, records, 0);
}

/* The forward pass where the maps' gradient is wanted: ltc_render, and the fetch records
 * ([B * plane_pad / LANES, FETCH_RECORD_STRIDE, LANES]) for ltc_render_maps_backward. */
__kernel void ltc_render_for_maps(__global const real *svbrdf, int batch, int height, int width, int plane_pad,
                                  __global const real *pyr, __global const int *levels, int n_levels,
                                  int texels, __global const real *table, int table_size,
                                  __global const real *scene_params, int fetch_mode,
                                  __global real *image, __global real *records, __global real *fetch_records)
{
    render_block(svbrdf, batch, height, width, plane_pad, pyr, levels, n_levels, texels, table, table_size,
                 scene_params, fetch_mode, image, records, fetch_records);
}

/* Backward pass to the maps: grad_svbrdf [B, 10, H, W] (overwritten) from grad_image
 * [B, 3, H, W] = dL/d image and the forward's fetch records (in blocks of record_lanes pixels, the
 * forward's LANES: a multiple of this kernel's).
 * Each pixel's colour depends on its own maps only, so this is a pure per-pixel computation, in
 * blocks of LANES pixels (deterministic; no sums across pixels): the forward is recomputed up to
 * the fetches (shade) and run backwards. The derivative of the fetched pattern with respect to
 * the fetch position (u, v) and the level of detail (trilinear_taps_d) is what ties a tilt or a
 * roughness to the image; the fetch's argmax among p1..p5 and its clamps are held (piecewise,
 * ltc_adjoint_terms.h), as are the lit test (cos theta_v > 0), the horizon clipping's case and
 * the frame's fallback. The normal's gradient is the one with respect to the 3 raw channels, which
 * the renderer uses as given. The diffuse term is differentiated whatever the pattern gradient's
 * truncation. */
__kernel void ltc_render_maps_backward(__global const real *svbrdf, int batch, int height, int width, int plane_pad,
                                       __global const real *fetch_records, int record_lanes, int n_levels,
                                       int texels, __global const real *table, int table_size,
                                       __global const real *scene_params, int fetch_mode,
                                       __global const real *grad_image, __global real *grad_svbrdf)
{
    int gid = get_global_id(0);
    int blocks = plane_pad / LANES;
    if (gid >= batch * blocks)
        return;
    Scene scene = load_scene(scene_params);
    int plane = height * width;
    int b = gid / blocks, p0 = (gid - b * blocks) * LANES;
    int valid = min(LANES, plane - p0);
    realv ch[10];
    realv3 x;
    load_block(svbrdf, &scene, b, p0, valid, height, width, ch, &x);
    /* the fetched colours, their derivatives and the fetches' choices, as the forward recorded them */
    realv fd[FETCH_RECORD_STRIDE];
    size_t r0 = (size_t)b * plane_pad + p0, lane0 = r0 % record_lanes;
    __global const real *frec = fetch_records + (r0 - lane0) * FETCH_RECORD_STRIDE + lane0;
    for (int k = 0; k < FETCH_RECORD_STRIDE; ++k)
        fd[k] = vloadv(0, frec + k * record_lanes);
    maskv chose_p5[2] = {fd[24] != (real)0, fd[25] != (real)0};
    Shading s;
    realv d_entry_r[TABLE_STRIDE], d_entry_cos[TABLE_STRIDE];
    shade(&scene, table, table_size, ch, x, fetch_mode, n_levels, texels, d_entry_r, d_entry_cos, chose_p5, &s);
    maskv lit = s.lit;
    realv zero = (realv)0;
    const realv *ts = fd, *ts_u = fd + 3, *ts_v = fd + 6, *ts_l = fd + 9;
    const realv *td = fd + 12, *td_u = fd + 15, *td_v = fd + 18, *td_l = fd + 21;

    /* colour_c = spec F_c T_s,c + diff k_d,c T_d,c, F_c = k_s,c norm + (1 - k_s,c) fresnel */
    __global const real *gi = grad_image + (size_t)b * 3 * plane + p0;
    realv norm = s.entry[4], fresnel = s.entry[5];
    realv g_norm = zero, g_fresnel = zero, g_spec = zero, g_diff = zero;
    realv g_us = zero, g_vs = zero, g_ls = zero, g_ud = zero, g_vd = zero, g_ld = zero;
    realv g_kd[3], g_ks[3];
    for (int c = 0; c < 3; ++c) {
        realv gc = load_plane(gi + c * plane, valid);
        gc = lit ? gc : zero;
        realv ks = ch[7 + c], kd = ch[3 + c];
        realv f = ks * norm + ((real)1 - ks) * fresnel;
        realv gs = gc * s.spec * ts[c]; /* d colour_c / d F_c */
        g_ks[c] = gs * (norm - fresnel);
        g_norm += gs * ks;
        g_fresnel += gs * ((real)1 - ks);
        g_kd[c] = gc * s.diff * td[c];
        g_spec += gc * f * ts[c];
        g_diff += gc * kd * td[c];
        realv ws = gc * s.spec * f, wd = gc * s.diff * kd; /* d colour_c / d T_s,c and d T_d,c */
        g_us += ws * ts_u[c];
        g_vs += ws * ts_v[c];
        g_ls += ws * ts_l[c];
        g_ud += wd * td_u[c];
        g_vd += wd * td_v[c];
        g_ld += wd * td_l[c];
    }
    /* spec = intensity Delta max(ff_spec, 0), diff = intensity max(ff_diff, 0) */
    realv g_cos = g_spec * scene.intensity * fmax(s.ff_spec, zero) *
                  grazing_correction_d_v(s.cos_v, scene.delta_a, scene.delta_b);
    realv g_ff_spec = g_spec * scene.intensity * s.delta, g_ff_diff = g_diff * scene.intensity;

    /* the specular quad: its fetch and its form factor */
    realv3 g_qt[4], g_q[4];
    for (int k = 0; k < 4; ++k)
        g_qt[k] = g_q[k] = v3_make_v(zero, zero, zero);
    realv g_spec_scale = zero, g_diff_scale = zero;
    fetch_point_adjoint_v(s.qt, fetch_mode, n_levels, s.spec_scale, scene.bias_max, &s.fs, g_us, g_vs, g_ls, g_qt,
                          &g_spec_scale);
    maskv spec_on = s.ff_spec > (real)0, diff_on = s.ff_diff > (real)0; /* else clamped: no gradient */
    for (int k = 0; k < 4; ++k)
        g_qt[k] = v3_select_v(spec_on, v3_add_v(g_qt[k], v3_scale_v(s.dff_spec[k], g_ff_spec)), g_qt[k]);
    realv g_r = g_spec_scale * (scene.lod_scale_rough - scene.lod_scale);
    /* the diffuse quad */
    fetch_point_adjoint_v(s.q, fetch_mode, n_levels, (realv)scene.lod_scale_diffuse, scene.bias_max, &s.fd, g_ud,
                          g_vd, g_ld, g_q, &g_diff_scale);
    for (int k = 0; k < 4; ++k)
        g_q[k] = v3_select_v(diff_on, v3_add_v(g_q[k], v3_scale_v(s.dff_diff[k], g_ff_diff)), g_q[k]);
    /* qt = M^-1 q, M^-1 = [[m00, 0, m02], [0, 1, 0], [m20, 0, m22]] */
    realv g_entry[TABLE_STRIDE] = {zero, zero, zero, zero, g_norm, g_fresnel};
    realv m00 = s.entry[0], m02 = s.entry[1], m20 = s.entry[2], m22 = s.entry[3];
    for (int k = 0; k < 4; ++k) {
        realv3 gt = g_qt[k], qk = s.q[k];
        g_q[k] = v3_add_v(g_q[k], v3_make_v(gt.x * m00 + gt.z * m20, gt.y, gt.x * m02 + gt.z * m22));
        g_entry[0] += gt.x * qk.x;
        g_entry[1] += gt.x * qk.z;
        g_entry[2] += gt.z * qk.x;
        g_entry[3] += gt.z * qk.z;
    }
    /* the table lookup at (roughness, cos theta_v) */
    for (int e = 0; e < TABLE_STRIDE; ++e) {
        g_r += g_entry[e] * d_entry_r[e];
        g_cos += g_entry[e] * d_entry_cos[e];
    }
    /* q_k = (w_k . x_axis, w_k . y_axis, w_k . n), w_k = corner_k - x */
    realv3 g_x = v3_make_v(zero, zero, zero), g_y = g_x, g_n = g_x;
    for (int k = 0; k < 4; ++k) {
        realv3 w = v3_sub_v(v3_splat_v(scene.corners[k]), x);
        g_x = v3_add_v(g_x, v3_scale_v(w, g_q[k].x));
        g_y = v3_add_v(g_y, v3_scale_v(w, g_q[k].y));
        g_n = v3_add_v(g_n, v3_scale_v(w, g_q[k].z));
    }
    view_frame_adjoint_v(s.n, s.v, g_x, g_y, &g_n);
    g_n = v3_add_v(g_n, v3_scale_v(s.v, g_cos)); /* cos_v = n . v */

    realv out[10] = {g_n.x, g_n.y, g_n.z, g_kd[0], g_kd[1], g_kd[2], g_r, g_ks[0], g_ks[1], g_ks[2]};
    __global real *dst = grad_svbrdf + (size_t)b * 10 * plane + p0;
    real lane[LANES];
    for (int c = 0; c < 10; ++c) {
        realv value = lit ? out[c] : zero; /* unlit pixels are black whatever their maps */
        if (valid == LANES) {
            vstorev(value, 0, dst + c * plane);
        } else {
            vstorev(value, 0, lane);
            for (int l = 0; l < valid; ++l)
                dst[c * plane + l] = lane[l];
        }
    }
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
