/* LTC fit for the Cook-Torrance specular lobe (Heitz et al. 2016, with a 4-parameter LTC).
 *
 * A cell is (roughness r, u = sqrt(1 - cos theta_v)); the view is v = (sin theta_v, 0, cos theta_v).
 * An LTC candidate is a matrix of the form [[a, 0, b], [0, c, 0], [d, 0, e]]; the host turns
 * its parameters into M and M^-1 (ltcrender/fitting.py) and passes LTC_STRIDE reals:
 *     (M00, M02, M11, M20, M22, Mi00, Mi02, Mi11, Mi20, Mi22, det(M^-1)).
 * Samples: a stratified S x S grid, used both to sample the LTC and the BRDF (MIS). The error
 * kernels take BRDF_VECTOR_WIDTH samples per work-item as explicit vectors (PoCL does not
 * vectorise float3 code across work-items); every global size is a multiple of the local size
 * (the host pads). */
#ifndef BRDF_VECTOR_WIDTH
#define BRDF_VECTOR_WIDTH 8
#endif
#include "brdf.h"

/* COS_THETA_V_MIN: cos theta_v is kept above grazing, the lobe at exactly 90 degrees is degenerate.
 * LTC_STRIDE (11): the reals per candidate, as above. */
#ifndef COS_THETA_V_MIN
#error "COS_THETA_V_MIN: passed by ltcrender/kernel_interface.py"
#endif
#ifndef LTC_STRIDE
#error "LTC_STRIDE: passed by ltcrender/kernel_interface.py"
#endif
/* Exponent p of the objective integral |f cos - norm D_ltc|^p (the host passes
 * FitOptions.error_power: 1, the L1 distance, by default; the reference fitter uses 3). */
#ifndef ERROR_POWER
#define ERROR_POWER 1
#endif
/* F0 (in thousandths) of the Schlick part of the objective; 0 fits the F = 1 lobe only. */
#ifndef FIT_F0_PERMILLE
#define FIT_F0_PERMILLE 0
#endif
/* Weight (in thousandths) of that Schlick part against the F = 1 part. */
#ifndef FIT_FRESNEL_WEIGHT_PERMILLE
#define FIT_FRESNEL_WEIGHT_PERMILLE 1000
#endif

inline real3 cell_view(real u)
{
    real ct = fmax((real)1 - u * u, (real)COS_THETA_V_MIN);
    return (real3)(sqrt(fmax((real)1 - ct * ct, (real)0)), 0, ct);
}

/* Stratified sample position (u1, u2) of sample s on an S x S grid. */
inline real2 grid_sample(int s, int samples)
{
    int j = s / samples;
    return (real2)(((real)(s - j * samples) + (real)0.5) / (real)samples,
                   ((real)j + (real)0.5) / (real)samples);
}

/* The BRDF's samples of every cell, fixed during the fit, structure of arrays [6][total]:
 * l.x, l.y, l.z, f cos, pdf, Schlick weight (f cos / pdf is the VNDF weight G2 / G1).
 * total = cells * S * S. */
__kernel void brdf_samples(__global const real *cell_r, __global const real *cell_u, int samples,
                           __global real *out)
{
    int g = get_global_id(0);
    int total = get_global_size(0);
    int n2 = samples * samples;
    int c = g / n2;
    real alpha = roughness_to_alpha(cell_r[c]);
    real3 v = cell_view(cell_u[c]);
    real2 u = grid_sample(g - c * n2, samples);
    real3 l = spec_sample_local(v, alpha, u.x, u.y);
    out[g] = l.x;
    out[total + g] = l.y;
    out[2 * total + g] = l.z;
    out[3 * total + g] = spec_cos_local(v, l, alpha);
    out[4 * total + g] = spec_pdf_local(v, l, alpha);
    out[5 * total + g] = schlick_weight(sqrt(fmax(((real)1 + dot(v, l)) * (real)0.5, (real)0)));
}

/* Cosine-distributed samples (the LTC's original distribution) shared by every cell,
 * structure of arrays [4][S * S]: w.x, w.y, w.z, pdf. */
__kernel void cosine_samples(int samples, __global real *out)
{
    int g = get_global_id(0);
    int total = get_global_size(0);
    real2 u = grid_sample(g, samples);
    real rad = sqrt(u.x), phi = TWO_PI_R * u.y;
    real wz = sqrt(fmax((real)1 - u.x, (real)0));
    out[g] = rad * cos(phi);
    out[total + g] = rad * sin(phi);
    out[2 * total + g] = wz;
    out[3 * total + g] = wz * INV_PI_R;
}

/* Directional albedo (F = 1), Fresnel term and average direction of each cell's lobe, from
 * VNDF samples; one work-item per (cell, sample row), rows summed on the host.
 * out: [cells * samples, 4] = (norm, fresnel, avg_dir.x, avg_dir.z) partial means. */
__kernel void lobe_moments(__global const real *cell_r, __global const real *cell_u, int samples,
                           __global real *out)
{
    int g = get_global_id(0);
    int c = g / samples, j = g - c * samples;
    real alpha = roughness_to_alpha(cell_r[c]);
    real3 v = cell_view(cell_u[c]);
    real norm = 0, fres = 0, avg_x = 0, avg_z = 0;
    real inv_s = (real)1 / (real)samples;
    real u2 = ((real)j + (real)0.5) * inv_s;
    for (int i = 0; i < samples; ++i) {
        real3 l = spec_sample_local(v, alpha, ((real)i + (real)0.5) * inv_s, u2);
        real pdf = spec_pdf_local(v, l, alpha);
        real w = pdf > (real)0 ? spec_cos_local(v, l, alpha) / fmax(pdf, REAL_EPS) : (real)0;
        norm += w;
        fres += w * schlick_weight(sqrt(fmax(((real)1 + dot(v, l)) * (real)0.5, (real)0)));
        avg_x += w * l.x;
        avg_z += w * l.z;
    }
    real n_total = (real)samples * (real)samples;
    out[4 * g + 0] = norm / n_total;
    out[4 * g + 1] = fres / n_total;
    out[4 * g + 2] = avg_x / n_total;
    out[4 * g + 3] = avg_z / n_total;
}

/* BRDF and LTC values at BRDF_VECTOR_WIDTH consecutive samples of both sample sets, for the
 * packed candidate m of one cell. *_l: at the LTC's samples, *_b: at the BRDF's samples;
 * pdf_* is the MIS denominator (sum of both densities). */
typedef struct {
    realv f_l, ltc_l, pdf_l, schlick_l, f_b, ltc_b, pdf_b, schlick_b;
} SamplePair;

inline SamplePair sample_pair(__global const real *m, real alpha, real3 v, real magnitude,
                              __global const real *cos_samp, int n2, __global const real *brdf_samp,
                              int brdf_total)
{
    SamplePair r;
    /* the LTC's samples: l = M w / |M w|, density = D_o(w) det(M^-1) |M w|^3 */
    realv wx = vloadv(0, cos_samp), wy = vloadv(0, cos_samp + n2), wz = vloadv(0, cos_samp + 2 * n2);
    realv mx = m[0] * wx + m[1] * wz, my = m[2] * wy, mz = m[3] * wx + m[4] * wz;
    realv len = sqrt(mx * mx + my * my + mz * mz);
    realv lz = mz / len;
    realv v_dot_l = (v.x * mx + v.z * mz) / len;
    realv d_ltc = vloadv(0, cos_samp + 3 * n2) * m[10] * len * len * len;
    realv cos_v = (realv)(v.z);
    realv alpha_v = (realv)(alpha);
    r.f_l = spec_cos_v(alpha_v, cos_v, lz, v_dot_l);
    r.pdf_l = d_ltc + spec_pdf_v(alpha_v, cos_v, lz, v_dot_l);
    r.ltc_l = magnitude * d_ltc;
    r.schlick_l = schlick_weight_v(sqrt(fmax(((real)1 + v_dot_l) * (real)0.5, (real)0)));
    /* the BRDF's samples: D_ltc(l) = D_o(M^-1 l / |M^-1 l|) det(M^-1) / |M^-1 l|^3 */
    realv bx = vloadv(0, brdf_samp), by = vloadv(0, brdf_samp + brdf_total);
    realv bz = vloadv(0, brdf_samp + 2 * brdf_total);
    realv ox = m[5] * bx + m[6] * bz, oy = m[7] * by, oz = m[8] * bx + m[9] * bz;
    realv olen = sqrt(ox * ox + oy * oy + oz * oz);
    realv d_b = oz > (real)0 ? INV_PI_R * (oz / olen) * m[10] / (olen * olen * olen) : (realv)(0);
    r.f_b = vloadv(0, brdf_samp + 3 * brdf_total);
    r.pdf_b = d_b + vloadv(0, brdf_samp + 4 * brdf_total);
    r.ltc_b = magnitude * d_b;
    r.schlick_b = vloadv(0, brdf_samp + 5 * brdf_total);
    return r;
}

/* One MIS term of  integral |f cos - norm D_ltc|^ERROR_POWER. */
inline realv error_term(realv f, realv ltc, realv pdf_sum)
{
    realv d = fabs(f - ltc);
#if ERROR_POWER == 1
    realv e = d;
#elif ERROR_POWER == 2
    realv e = d * d;
#else
    realv e = d * d * d;
#endif
    return pdf_sum > (real)0 ? e / fmax(pdf_sum, REAL_EPS) : (realv)(0);
}

/* Fit error of K candidates, one work-item per (candidate, block of BRDF_VECTOR_WIDTH samples);
 * the host sums the blocks. ltc: [K, LTC_STRIDE]; cand_cell: [K]; out: [K * S * S / width].
 * With FIT_F0 > 0 the objective also matches the lobe with Schlick's F (F0 = FIT_F0) against
 * (F0 norm + (1 - F0) fresnel) D_ltc, each part divided by its magnitude^ERROR_POWER and the
 * Schlick part weighted by FIT_FRESNEL_WEIGHT, so one matrix serves both terms of the table's split. */
__kernel void fit_error(__global const real *ltc, __global const int *cand_cell,
                        __global const real *cell_r, __global const real *cell_u,
                        __global const real *cell_norm, __global const real *cell_fresnel, int samples,
                        __global const real *cos_samp, __global const real *brdf_samp,
                        int brdf_total, __global real *out)
{
    int g = get_global_id(0);
    int n2 = samples * samples;
    int blocks = n2 / BRDF_VECTOR_WIDTH;
    int k = g / blocks;
    int s0 = (g - k * blocks) * BRDF_VECTOR_WIDTH;
    int c = cand_cell[k];
    SamplePair p = sample_pair(ltc + LTC_STRIDE * k, roughness_to_alpha(cell_r[c]),
                               cell_view(cell_u[c]), cell_norm[c], cos_samp + s0, n2,
                               brdf_samp + c * n2 + s0, brdf_total);
    realv err = error_term(p.f_l, p.ltc_l, p.pdf_l) + error_term(p.f_b, p.ltc_b, p.pdf_b);
#if FIT_F0_PERMILLE > 0
    real f0 = (real)FIT_F0_PERMILLE * (real)0.001;
    real norm = cell_norm[c];
    real norm_f = f0 * norm + ((real)1 - f0) * cell_fresnel[c];
    real ratio = norm_f / norm;
    realv err_f = error_term(p.f_l * (f0 + ((real)1 - f0) * p.schlick_l), p.ltc_l * ratio, p.pdf_l) +
                  error_term(p.f_b * (f0 + ((real)1 - f0) * p.schlick_b), p.ltc_b * ratio, p.pdf_b);
    real scale = pown(norm / norm_f, ERROR_POWER);
    err += err_f * (scale * (real)FIT_FRESNEL_WEIGHT_PERMILLE * (real)0.001);
#endif
    out[g] = sum_lanes(err);
}

/* |f cos - norm D_ltc| / norm by the same MIS estimate, per (cell, block): once summed, the
 * relative L1 distance between lobe and LTC (0: equal, 2: disjoint). ltc: [cells, LTC_STRIDE]. */
__kernel void lobe_l1_error(__global const real *ltc, __global const real *cell_r,
                            __global const real *cell_u, __global const real *cell_norm,
                            int samples, __global const real *cos_samp,
                            __global const real *brdf_samp, int brdf_total, __global real *out)
{
    int g = get_global_id(0);
    int n2 = samples * samples;
    int blocks = n2 / BRDF_VECTOR_WIDTH;
    int c = g / blocks;
    int s0 = (g - c * blocks) * BRDF_VECTOR_WIDTH;
    real magnitude = cell_norm[c];
    SamplePair p = sample_pair(ltc + LTC_STRIDE * c, roughness_to_alpha(cell_r[c]),
                               cell_view(cell_u[c]), magnitude, cos_samp + s0, n2,
                               brdf_samp + c * n2 + s0, brdf_total);
    realv e = (p.pdf_l > (real)0 ? fabs(p.f_l - p.ltc_l) / fmax(p.pdf_l, REAL_EPS) : (realv)(0)) +
              (p.pdf_b > (real)0 ? fabs(p.f_b - p.ltc_b) / fmax(p.pdf_b, REAL_EPS) : (realv)(0));
    out[g] = sum_lanes(e) / magnitude;
}
