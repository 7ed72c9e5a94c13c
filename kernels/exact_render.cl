/* The brute-force reference of Eq. 1 and the point-light baseline (host side: ltcrender/exact.py).
 *
 * render_exact: every pattern texel of the screen is a small emitting patch, sampled at the
 * centres of an SS x SS grid of sub-cells (stratified, deterministic). For the map texel at the
 * world point x with shading normal n and view v = normalize(camera - x):
 *     pixel = sum over screen samples p of brdf_cos(n, v, l) intensity pattern(p) cos_light / d^2 dA
 *     d = p - x, l = d / |d|, cos_light = dot(n_light, -l) (one-sided), dA = texel area / SS^2.
 * The screen is planar, so dot(n_light, x - p) = dot(n_light, x - corner0) = h_x is the same for
 * every sample: cos_light / d^2 = h_x / |d|^3, and a pixel on the back side (h_x <= 0) is black.
 * The BRDF is brdf.h's, taken apart as brdf_cos composes it,
 *     brdf_cos = kd / pi cos_l + (ks + (1 - ks) S) spec,  S = schlick_weight(v.h), spec = spec_cos,
 * so three scalar sums per sample (cos_l w, spec w, spec S w; w = 1 / |d|^3), each weighted by the
 * sample's RGB emission, give the colour once kd and ks are applied at the end.
 * Samples are taken BRDF_VECTOR_WIDTH at a time along a screen row as explicit vectors (PoCL does
 * not vectorise float3 code across work-items), and the SS sub-rows of a pattern row are summed
 * before the emission is applied (the emission is constant down a texel). Row sums are added to
 * the pixel's totals with Kahan compensation, so float renders of 4M+ samples stay accurate.
 * render_exact_parts writes the three sums' images apart (the pixel is affine in kd and ks).
 * render_exact_scalar is the same sum written directly with brdf_cos, one sample at a time (slow;
 * for tests of the vector form).
 *
 * Buffers: svbrdf [B, 10, H, W] (CONVENTIONS section 2), points [H, W, 3] (the texels' world
 * points), geom [16] = corner0 (3), e1 = corner1 - corner0 (3), e2 = corner3 - corner0 (3),
 * camera (3), n_light (3, unit, the emitting direction), scale = intensity * dA;
 * emission [Hp, 3, wpad]: pattern[c, i, J / SS] at sub-column J < Wp SS, zero beyond (wpad is a
 * multiple of BRDF_VECTOR_WIDTH); out [B, 3, H, W]. One work-item per (batch item, pixel); the
 * global size is padded to a multiple of the work-group size and the extra work-items return. */
#ifndef BRDF_VECTOR_WIDTH
#define BRDF_VECTOR_WIDTH 8
#endif
#include "brdf.h"

#if BRDF_VECTOR_WIDTH == 4
#define LANE_INDEX ((realv)(0, 1, 2, 3))
#elif BRDF_VECTOR_WIDTH == 8
#define LANE_INDEX ((realv)(0, 1, 2, 3, 4, 5, 6, 7))
#else
#define LANE_INDEX ((realv)(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15))
#endif

/* Kahan-compensated total += value. */
inline void kahan_add(real *total, real *comp, real value)
{
    real y = value - *comp;
    real t = *total + y;
    *comp = (t - *total) - y;
    *total = t;
}

/* The material of pixel p (flat index y * W + x) of batch item b. */
typedef struct {
    real3 n, kd, ks;
    real alpha;
} Texel;

inline Texel load_texel(__global const real *svbrdf, int b, int p, int hw)
{
    __global const real *s = svbrdf + (size_t)b * 10 * hw + p;
    Texel t;
    t.n = (real3)(s[0], s[hw], s[2 * hw]);
    t.kd = (real3)(s[3 * hw], s[4 * hw], s[5 * hw]);
    t.alpha = roughness_to_alpha(s[6 * hw]);
    t.ks = (real3)(s[7 * hw], s[8 * hw], s[9 * hw]);
    return t;
}

inline real3 load3(__global const real *a) { return (real3)(a[0], a[1], a[2]); }

inline void store_rgb(__global real *out, int b, int p, int hw, real3 c)
{
    __global real *o = out + (size_t)b * 3 * hw + p;
    o[0] = c.x;
    o[hw] = c.y;
    o[2 * hw] = c.z;
}

/* The module comment's samples at texel n (world point x, view v) over pattern rows [i0, i1) and
 * sub-columns [s0, s1) (lanes outside are masked), added to the nine totals tot / comp:
 * sum w cos_l E_c, sum w spec E_c, sum w spec S E_c. */
inline void screen_sums(real3 n, real3 x, real3 v, realv alpha_v, realv cos_v_v, __global const real *geom,
                        __global const real *emission, int hp, int wp, int ss, int wpad, int i0, int i1, int s0,
                        int s1, real *tot, real *comp)
{
    real3 c0 = load3(geom), e1 = load3(geom + 3), e2 = load3(geom + 6);
    real ne = dot(n, e1), ve = dot(v, e1);
    real inv_cols = (real)1 / (real)(wp * ss), inv_rows = (real)1 / (real)(hp * ss);
    int q0 = s0 / BRDF_VECTOR_WIDTH, q1 = (s1 + BRDF_VECTOR_WIDTH - 1) / BRDF_VECTOR_WIDTH;
    for (int i = i0; i < i1; ++i) {
        __global const real *row = emission + (size_t)i * 3 * wpad;
        realv rd_r = 0, rd_g = 0, rd_b = 0, rs_r = 0, rs_g = 0, rs_b = 0, rw_r = 0, rw_g = 0, rw_b = 0;
        for (int q = q0; q < q1; ++q) {
            realv col = LANE_INDEX + (real)(q * BRDF_VECTOR_WIDTH);
            realv keep = (col >= (real)s0 && col < (real)s1) ? (realv)(1) : (realv)(0);
            realv u = (LANE_INDEX + ((real)(q * BRDF_VECTOR_WIDTH) + (real)0.5)) * inv_cols;
            realv gd = 0, gs = 0, gw = 0;
            for (int sb = 0; sb < ss; ++sb) {
                real vrow = ((real)(i * ss + sb) + (real)0.5) * inv_rows;
                real3 base = c0 + vrow * e2 - x; /* d = base + u e1 */
                real nb = dot(n, base), vb = dot(v, base);
                realv dx = base.x + u * e1.x, dy = base.y + u * e1.y, dz = base.z + u * e1.z;
                realv inv_d = rsqrt(dx * dx + dy * dy + dz * dz);
                realv cos_l = (nb + u * ne) * inv_d;
                realv v_dot_l = (vb + u * ve) * inv_d;
                realv w = inv_d * inv_d * inv_d;
                realv spec_w = spec_cos_v(alpha_v, cos_v_v, cos_l, v_dot_l) * w;
                realv schlick = schlick_weight_v(sqrt(fmax(((real)1 + v_dot_l) * (real)0.5, (real)0)));
                gd += cos_l > (real)0 ? cos_l * w : (realv)(0);
                gs += spec_w;
                gw += spec_w * schlick;
            }
            /* masked lanes: no emission (x 1 leaves the others exact) */
            realv er = vloadv(q, row) * keep, eg = vloadv(q, row + wpad) * keep, eb = vloadv(q, row + 2 * wpad) * keep;
            rd_r += gd * er; rd_g += gd * eg; rd_b += gd * eb;
            rs_r += gs * er; rs_g += gs * eg; rs_b += gs * eb;
            rw_r += gw * er; rw_g += gw * eg; rw_b += gw * eb;
        }
        kahan_add(&tot[0], &comp[0], sum_lanes(rd_r));
        kahan_add(&tot[1], &comp[1], sum_lanes(rd_g));
        kahan_add(&tot[2], &comp[2], sum_lanes(rd_b));
        kahan_add(&tot[3], &comp[3], sum_lanes(rs_r));
        kahan_add(&tot[4], &comp[4], sum_lanes(rs_g));
        kahan_add(&tot[5], &comp[5], sum_lanes(rs_b));
        kahan_add(&tot[6], &comp[6], sum_lanes(rw_r));
        kahan_add(&tot[7], &comp[7], sum_lanes(rw_g));
        kahan_add(&tot[8], &comp[8], sum_lanes(rw_b));
    }
}

/* The three sums at texel t (world point x) over the whole screen, each per colour channel, and
 * the pixel's scale intensity dA h_x: *diffuse = sum w cos_l E, *spec = sum w spec E,
 * *spec_s = sum w spec S E. Returns 0 (sums unset) below the shading horizon or behind the screen,
 * where the pixel is black. */
inline int exact_sums(const Texel *t, real3 x, __global const real *geom, __global const real *emission,
                      int hp, int wp, int ss, int wpad, real3 *diffuse, real3 *spec, real3 *spec_s,
                      real *scale)
{
    real3 c0 = load3(geom);
    real3 v = normalize(load3(geom + 9) - x);
    real h_x = dot(load3(geom + 12), x - c0);
    real cos_v = dot(t->n, v);
    if (!(cos_v > (real)0 && h_x > (real)0))
        return 0;
    real tot[9] = {0, 0, 0, 0, 0, 0, 0, 0, 0}, comp[9] = {0, 0, 0, 0, 0, 0, 0, 0, 0};
    screen_sums(t->n, x, v, (realv)(t->alpha), (realv)(cos_v), geom, emission, hp, wp, ss, wpad, 0, hp, 0, wp * ss,
                tot, comp);
    *diffuse = (real3)(tot[0], tot[1], tot[2]);
    *spec = (real3)(tot[3], tot[4], tot[5]);
    *spec_s = (real3)(tot[6], tot[7], tot[8]);
    *scale = geom[15] * h_x;
    return 1;
}

/* A pixel's output from its sums: the image (parts = 0, out [B, 3, H, W]) or the albedo parts
 * (parts = 1, out [B, 9, H, W] = [3 B, 3, H, W]: item b's images are store_rgb's items 3 b + k);
 * black where lit = 0. */
inline void store_sums(__global real *out, int b, int p, int hw, const Texel *t, int lit, real3 diffuse,
                       real3 spec, real3 spec_s, real scale, int parts)
{
    real3 black = (real3)(0, 0, 0);
    if (parts) {
        store_rgb(out, 3 * b, p, hw, lit ? diffuse * (INV_PI_R * scale) : black);
        store_rgb(out, 3 * b + 1, p, hw, lit ? (spec - spec_s) * scale : black);
        store_rgb(out, 3 * b + 2, p, hw, lit ? spec_s * scale : black);
    } else {
        real3 c = t->kd * INV_PI_R * diffuse + t->ks * spec + ((real)1 - t->ks) * spec_s;
        store_rgb(out, b, p, hw, lit ? c * scale : black);
    }
}

__kernel void render_exact(__global const real *svbrdf, __global const real *points,
                           __global const real *geom, __global const real *emission, int batch,
                           int height, int width, int hp, int wp, int ss, int wpad,
                           __global real *out)
{
    int g = get_global_id(0);
    int hw = height * width;
    if (g >= batch * hw)
        return;
    int b = g / hw, p = g - b * hw;
    Texel t = load_texel(svbrdf, b, p, hw);
    real3 diffuse = 0, spec = 0, spec_s = 0;
    real scale = 0;
    int lit = exact_sums(&t, load3(points + 3 * p), geom, emission, hp, wp, ss, wpad, &diffuse, &spec, &spec_s,
                         &scale);
    store_sums(out, b, p, hw, &t, lit, diffuse, spec, spec_s, scale, 0);
}

/* render_exact taken apart in the albedos: the pixel is affine in kd and ks at a fixed normal and
 * roughness, pixel = kd P_d + ks P_a + P_b (per colour channel), with P_d = diffuse / pi,
 * P_a = spec - spec_s, P_b = spec_s (times the scale). out [B, 9, H, W]: P_d (3), P_a (3), P_b (3).
 * The maps' own albedos are not used. */
__kernel void render_exact_parts(__global const real *svbrdf, __global const real *points,
                                 __global const real *geom, __global const real *emission, int batch,
                                 int height, int width, int hp, int wp, int ss, int wpad,
                                 __global real *out)
{
    int g = get_global_id(0);
    int hw = height * width;
    if (g >= batch * hw)
        return;
    int b = g / hw, p = g - b * hw;
    Texel t = load_texel(svbrdf, b, p, hw);
    real3 diffuse = 0, spec = 0, spec_s = 0;
    real scale = 0;
    int lit = exact_sums(&t, load3(points + 3 * p), geom, emission, hp, wp, ss, wpad, &diffuse, &spec, &spec_s,
                         &scale);
    store_sums(out, b, p, hw, &t, lit, diffuse, spec, spec_s, scale, 1);
}

/* The adaptive form (render_exact_adaptive). The screen is summed in blocks of 2^L x 2^L pattern
 * texels (L = 0: texels with SS x SS sub-samples, as exact_sums), each block's colour channel
 * evaluated once at that channel's emission-weighted centroid (so the midpoint rule's first-order
 * term vanishes for any pattern inside the block) with the block's summed emission. A block may
 * be as coarse as the BRDF's variation allows where it lies: the supersampling rule keeps a sample's
 * angle within `spacing` (a third) of the lobe's width alpha, and at angle delta from the mirror
 * direction the GGX lobe varies on the scale delta / 4, so level L is allowed where
 *     2^L theta <= spacing max(alpha, delta / 4),
 * theta = texel edge / h_x (a screen texel's angle from the texel at its distance to the screen's
 * plane; no screen point is nearer). L0, the level allowed at the peak, is the texel's finest; the
 * levels L0 + 1 .. max_level each start outside a window around the mirror point (radius
 * 4 2^L theta / spacing + alpha in angle, a rectangle on the screen aligned to level L's blocks and
 * holding the finer windows), so each screen texel is summed once, at the coarsest level allowed
 * there. A texel whose mirror ray misses the screen's plane sums the whole screen at L0.
 * levels: for each L = 1..max_level, at level_info[3 L] (offset), rows level_info[3 L + 1] and
 * padded columns level_info[3 L + 2]: [rows, 9, cols] = summed emission E_c (3), centroid u_c (3),
 * centroid v_c (3) in the screen's (e1, e2) parameters; padding lanes have E = 0. */

/* The three sums' terms of screen directions d = (dx, dy, dz) (unnormalised, from the texel). */
inline void direction_terms(realv dx, realv dy, realv dz, real3 n, real3 v, realv alpha_v, realv cos_v_v,
                            realv *gd, realv *gs, realv *gw)
{
    realv inv_d = rsqrt(dx * dx + dy * dy + dz * dz);
    realv cos_l = (n.x * dx + n.y * dy + n.z * dz) * inv_d;
    realv v_dot_l = (v.x * dx + v.y * dy + v.z * dz) * inv_d;
    realv w = inv_d * inv_d * inv_d;
    realv spec_w = spec_cos_v(alpha_v, cos_v_v, cos_l, v_dot_l) * w;
    *gd = cos_l > (real)0 ? cos_l * w : (realv)(0);
    *gs = spec_w;
    *gw = spec_w * schlick_weight_v(sqrt(fmax(((real)1 + v_dot_l) * (real)0.5, (real)0)));
}

/* Kahan-adds the nine accumulators' lanes to the totals. */
inline void add_row(real *tot, real *comp, const realv *acc)
{
    for (int k = 0; k < 9; ++k)
        kahan_add(&tot[k], &comp[k], sum_lanes(acc[k]));
}

/* Block sums over a level's block rows [r0, r1) and columns [c0, c1), leaving out the hole of
 * rows [hi0, hi1) and columns [hj0, hj1) (an empty hole: hi0 = hi1). Adds to tot / comp. */
inline void block_sums(real3 n, real3 x, real3 v, realv alpha_v, realv cos_v_v, __global const real *geom,
                       __global const real *levels, int cols, int r0, int r1, int c0, int c1, int hi0, int hi1,
                       int hj0, int hj1, real *tot, real *comp)
{
    real3 s0 = load3(geom), e1 = load3(geom + 3), e2 = load3(geom + 6);
    real3 b0 = s0 - x; /* d = b0 + u e1 + w e2 */
    int q0 = c0 / BRDF_VECTOR_WIDTH, q1 = (c1 + BRDF_VECTOR_WIDTH - 1) / BRDF_VECTOR_WIDTH;
    for (int i = r0; i < r1; ++i) {
        __global const real *row = levels + (size_t)i * 9 * cols;
        int holed = i >= hi0 && i < hi1;
        realv acc[9];
        for (int k = 0; k < 9; ++k)
            acc[k] = (realv)(0);
        for (int q = q0; q < q1; ++q) {
            realv col = LANE_INDEX + (real)(q * BRDF_VECTOR_WIDTH);
            realv keep = (col >= (real)c0 && col < (real)c1) ? (realv)(1) : (realv)(0);
            if (holed)
                keep = (col >= (real)hj0 && col < (real)hj1) ? (realv)(0) : keep;
            for (int c = 0; c < 3; ++c) {
                realv e = vloadv(q, row + c * cols) * keep;
                realv u = vloadv(q, row + (3 + c) * cols), w2 = vloadv(q, row + (6 + c) * cols);
                realv gd, gs, gw;
                direction_terms(b0.x + u * e1.x + w2 * e2.x, b0.y + u * e1.y + w2 * e2.y,
                                b0.z + u * e1.z + w2 * e2.z, n, v, alpha_v, cos_v_v, &gd, &gs, &gw);
                acc[c] += gd * e;
                acc[3 + c] += gs * e;
                acc[6 + c] += gw * e;
            }
        }
        add_row(tot, comp, acc);
    }
}

/* A window around the mirror point (mu, mv) in the screen's parameters, half-widths (du, dv), as
 * block indices [*i0, *i1) x [*j0, *j1) of the level with `bsize` texels a block, clamped to the
 * screen, and grown to hold the finer window [fi0, fi1) x [fj0, fj1) given in half-size blocks. */
inline void mirror_window(real mu, real mv, real du, real dv, int bsize, int hp, int wp, int fi0, int fi1,
                          int fj0, int fj1, int *i0, int *i1, int *j0, int *j1)
{
    int rows = (hp + bsize - 1) / bsize, cols = (wp + bsize - 1) / bsize;
    *i0 = clamp((int)floor((mv - dv) * (real)hp / (real)bsize), 0, rows);
    *i1 = clamp((int)ceil((mv + dv) * (real)hp / (real)bsize), 0, rows);
    *j0 = clamp((int)floor((mu - du) * (real)wp / (real)bsize), 0, cols);
    *j1 = clamp((int)ceil((mu + du) * (real)wp / (real)bsize), 0, cols);
    if (fi1 > fi0 && fj1 > fj0) {
        *i0 = min(*i0, fi0 / 2); *i1 = max(*i1, (fi1 + 1) / 2);
        *j0 = min(*j0, fj0 / 2); *j1 = max(*j1, (fj1 + 1) / 2);
    }
    if (!(*i1 > *i0 && *j1 > *j0))
        *i0 = *i1 = *j0 = *j1 = 0;
}

/* One texel of the adaptive render: its three sums and scale, as exact_sums (0: black). */
inline int adaptive_sums(const Texel *t, real3 x, __global const real *geom, __global const real *emission,
                         __global const real *levels, __global const int *level_info, int max_level,
                         real texel_edge, real spacing, int hp, int wp, int ss, int wpad, real3 *diffuse,
                         real3 *spec, real3 *spec_s, real *scale)
{
    real3 c0 = load3(geom), e1 = load3(geom + 3), e2 = load3(geom + 6), n_light = load3(geom + 12);
    real3 v = normalize(load3(geom + 9) - x);
    real h_x = dot(n_light, x - c0);
    real3 n = t->n;
    real cos_v = dot(n, v);
    if (!(cos_v > (real)0 && h_x > (real)0))
        return 0;
    real theta = texel_edge / h_x;
    int base = 0; /* the finest level the texel needs: allowed at the lobe's peak */
    while (base < max_level && (real)(2 << base) * theta <= spacing * t->alpha)
        ++base;
    real3 r = (real)2 * cos_v * n - v; /* the mirror direction */
    real toward = -dot(n_light, r); /* > 0: the mirror ray meets the screen's plane */
    int hierarchy = toward > (real)0 && base < max_level;
    if (base == 0 && !hierarchy)
        return exact_sums(t, x, geom, emission, hp, wp, ss, wpad, diffuse, spec, spec_s, scale);
    realv alpha_v = (realv)(t->alpha), cos_v_v = (realv)(cos_v);
    real tot[9] = {0, 0, 0, 0, 0, 0, 0, 0, 0}, comp[9] = {0, 0, 0, 0, 0, 0, 0, 0, 0};
    real mu = 0, mv = 0, slant = 1;
    if (hierarchy) {
        real dist = h_x / toward;
        real3 mirror = x + dist * r - c0;
        mu = dot(mirror, e1) / dot(e1, e1);
        mv = dot(mirror, e2) / dot(e2, e2);
        slant = dist / toward; /* angle to distance on the screen's plane */
    }
    /* level k sums its region (the window where level k + 1 is not yet allowed, or the whole screen
     * at the top level) less the hole the finer levels summed; windows are kept in the next
     * level's blocks, so the hole of level k is the window of level k - 1 as it stands */
    int wi0 = 0, wi1 = 0, wj0 = 0, wj1 = 0;
    int top = hierarchy ? max_level : base;
    for (int level = base; level <= top; ++level) {
        int bsize = 1 << level;
        int rows = (hp + bsize - 1) / bsize, cols = (wp + bsize - 1) / bsize;
        int hi0 = wi0, hi1 = wi1, hj0 = wj0, hj1 = wj1; /* empty at the base level */
        int i0 = 0, i1 = rows, j0 = 0, j1 = cols;
        if (level < top) {
            real radius = ((real)4 * (real)(2 << level) * theta / spacing + t->alpha) * slant;
            mirror_window(mu, mv, radius / length(e1), radius / length(e2), 2 * bsize, hp, wp, wi0, wi1, wj0, wj1,
                          &wi0, &wi1, &wj0, &wj1);
            i0 = 2 * wi0; i1 = min(2 * wi1, rows); j0 = 2 * wj0; j1 = min(2 * wj1, cols);
        }
        if (!(i1 > i0 && j1 > j0))
            continue;
        if (level == 0)
            screen_sums(n, x, v, alpha_v, cos_v_v, geom, emission, hp, wp, ss, wpad, i0, i1, j0 * ss, j1 * ss,
                        tot, comp);
        else
            block_sums(n, x, v, alpha_v, cos_v_v, geom, levels + level_info[3 * level], level_info[3 * level + 2],
                       i0, i1, j0, j1, hi0, hi1, hj0, hj1, tot, comp);
    }
    *diffuse = (real3)(tot[0], tot[1], tot[2]);
    *spec = (real3)(tot[3], tot[4], tot[5]);
    *spec_s = (real3)(tot[6], tot[7], tot[8]);
    *scale = geom[15] * h_x;
    return 1;
}

/* render_exact's image (parts = 0) or render_exact_parts' (parts = 1) by the adaptive sums; the
 * fixed rule's arguments first, then the adaptive form's. */
__kernel void render_exact_adaptive(__global const real *svbrdf, __global const real *points,
                                    __global const real *geom, __global const real *emission, int batch,
                                    int height, int width, int hp, int wp, int ss, int wpad,
                                    __global real *out, __global const real *levels,
                                    __global const int *level_info, int max_level, real texel_edge,
                                    real spacing, int parts)
{
    int g = get_global_id(0);
    int hw = height * width;
    if (g >= batch * hw)
        return;
    int b = g / hw, p = g - b * hw;
    Texel t = load_texel(svbrdf, b, p, hw);
    real3 diffuse = 0, spec = 0, spec_s = 0;
    real scale = 0;
    int lit = adaptive_sums(&t, load3(points + 3 * p), geom, emission, levels, level_info, max_level, texel_edge,
                            spacing, hp, wp, ss, wpad, &diffuse, &spec, &spec_s, &scale);
    store_sums(out, b, p, hw, &t, lit, diffuse, spec, spec_s, scale, parts);
}

/* The same sum, one sample at a time through brdf_cos, with cos_light and d computed per sample.
 * emission as for render_exact. */
__kernel void render_exact_scalar(__global const real *svbrdf, __global const real *points,
                                  __global const real *geom, __global const real *emission,
                                  int batch, int height, int width, int hp, int wp, int ss,
                                  int wpad, __global real *out)
{
    int g = get_global_id(0);
    int hw = height * width;
    if (g >= batch * hw)
        return;
    int b = g / hw, p = g - b * hw;
    Texel t = load_texel(svbrdf, b, p, hw);
    real3 x = load3(points + 3 * p);
    real3 c0 = load3(geom), e1 = load3(geom + 3), e2 = load3(geom + 6), n_light = load3(geom + 12);
    real3 v = normalize(load3(geom + 9) - x);
    real3 total = (real3)(0, 0, 0);
    for (int I = 0; I < hp * ss; ++I) {
        __global const real *row = emission + (size_t)(I / ss) * 3 * wpad;
        for (int J = 0; J < wp * ss; ++J) {
            real3 pos = c0 + (((real)J + (real)0.5) / (real)(wp * ss)) * e1 +
                        (((real)I + (real)0.5) / (real)(hp * ss)) * e2;
            real3 d = pos - x;
            real dist = length(d);
            real3 l = d / dist;
            real cos_light = fmax(-dot(n_light, l), (real)0);
            real3 e = (real3)(row[J], row[wpad + J], row[2 * wpad + J]);
            total += brdf_cos(t.n, v, l, t.kd, t.ks, t.alpha) * e * (cos_light / (dist * dist));
        }
    }
    store_rgb(out, b, p, hw, total * geom[15]);
}

/* Point light: pixel = brdf_cos(n, v, l) I / d^2, l = normalize(light - x), d = |light - x|.
 * geom [8] = camera (3), light position (3), radiant intensity I, unused. */
__kernel void render_point(__global const real *svbrdf, __global const real *points,
                           __global const real *geom, int batch, int height, int width,
                           __global real *out)
{
    int g = get_global_id(0);
    int hw = height * width;
    if (g >= batch * hw)
        return;
    int b = g / hw, p = g - b * hw;
    Texel t = load_texel(svbrdf, b, p, hw);
    real3 x = load3(points + 3 * p);
    real3 v = normalize(load3(geom) - x);
    real3 d = load3(geom + 3) - x;
    real dist2 = dot(d, d);
    real3 l = d * rsqrt(dist2);
    store_rgb(out, b, p, hw, brdf_cos(t.n, v, l, t.kd, t.ks, t.alpha) * (geom[6] / dist2));
}
