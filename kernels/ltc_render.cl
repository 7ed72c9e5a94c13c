/* The online renderer of the paper (section 3.2): Cook-Torrance under a textured rectangular
 * light with LTCs (Heitz et al. 2016), the paper's fetch strategy, and its backward pass to the
 * light pattern.
 *
 * Per pixel: specular = intensity Delta(theta_v) (k_s norm + (1 - k_s) fresnel) E(M^-1 P) T_s,
 *            diffuse  = intensity k_d E(P) T_d,
 * with E the clamped-cosine polygon integral (polygon.h), T_s and T_d trilinear fetches of the
 * filtered pattern pyramid (pyramid.h), Delta the grazing-angle correction of Eq. 6.
 * FETCH_MODE 0 is the paper's fetch (the largest weight of Eq. 4 among the four transformed
 * corners and p5, with the LOD bias of Eq. 5); FETCH_MODE 1 the original TPR-LTC fetch (the
 * orthogonal projection of the shading point on the light plane). */
#include "polygon.h"
#include "ltc_table.h"
#include "pyramid.h"
#include "brdf.h"

#define FETCH_PAPER 0
/* A corner replaces p5 (or an earlier corner) only if its weight is larger by this fraction:
 * when p5 is clamped onto a corner the two weights tie, and rounding must not decide. */
#define FETCH_TIE ((real)1e-5)
#define FETCH_ORIGINAL 1
/* Per pixel, the forward pass records what its backward needs:
 * (u, v, lod) of the specular and diffuse fetches, then the RGB factors multiplying them. */
#define RECORD_STRIDE 12

/* The scene, passed as SCENE_STRIDE reals (ltcrender/ltc.py packs it): light corners (world,
 * counter-clockwise seen from the sample, pattern order) 4 x 3, camera 3, sample side s,
 * intensity, Eq. 6's a and b, lod_scale (level of detail = log2(lod_scale d max(W, H)) with d
 * the light plane's distance over the light's size, both in LTC space), and b_max of Eq. 5 (in
 * texture units). */
#define SCENE_STRIDE 21

typedef struct {
    real3 corners[4];
    real3 camera;
    real s, intensity, delta_a, delta_b, lod_scale, bias_max;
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
    return sc;
}

/* Texture coordinates (u along e1 = q1 - q0, v along e2 = q3 - q0) of a point p of the
 * quad's plane. */
inline real2 plane_uv(const real3 *q, real3 p)
{
    real3 e1 = q[1] - q[0], e2 = q[3] - q[0], d = p - q[0];
    real a = dot(e1, e1), b = dot(e1, e2), c = dot(e2, e2);
    real r1 = dot(d, e1), r2 = dot(d, e2);
    real det = a * c - b * b;
    return (real2)((c * r1 - b * r2) / det, (a * r2 - b * r1) / det);
}

/* Weight of Eq. 4 (up to the common normalisation) of a point p on the light plane with unit
 * normal np: C(w) |np . w| / d^2 with w = p / |p|, C the clamped cosine about +z. */
inline real fetch_weight(real3 p, real3 np)
{
    real d2 = dot(p, p);
    return fmax(p.z, (real)0) * fabs(dot(np, p)) / (d2 * d2);
}

/* Where to fetch the filtered pattern for the (transformed) quad q: returns (u, v, lod). */
inline real3 fetch_point(const real3 *q, int mode, int n_levels, int texels, real lod_scale,
                         real bias_max)
{
    real3 e1 = q[1] - q[0], e2 = q[3] - q[0];
    real3 nrm = cross(e1, e2);
    real area = length(nrm);
    real3 np = nrm / area;
    real plane_dist = fabs(dot(np, q[0]));
    real lod_max = (real)(n_levels - 1);
    /* the filter footprint: the cosine lobe's spread on the light plane ~ its distance, in units
     * of the light's size */
    real lod = clamp(log2(fmax(lod_scale * plane_dist / sqrt(area) * (real)texels, (real)1)), (real)0, lod_max);
    real3 foot = np * dot(np, q[0]); /* orthogonal projection of the shading point */
    if (mode == FETCH_ORIGINAL) {
        real2 uv = clamp(plane_uv(q, foot), (real)0, (real)1);
        return (real3)(uv.x, uv.y, lod);
    }
    /* p_it: the clamped cosine's average direction (+z in LTC space) met with the light plane;
     * a plane the axis does not meet in front of the point falls back to the foot point */
    real den = np.z;
    real3 p_it = fabs(den) > REAL_EPS && dot(np, q[0]) / den > (real)0 ?
                 (real3)(0, 0, dot(np, q[0]) / den) : foot;
    real2 uv_it = plane_uv(q, p_it);
    real2 uv5 = clamp(uv_it, (real)0, (real)1);
    real3 p5 = q[0] + uv5.x * e1 + uv5.y * e2;
    const real2 corner_uv[4] = {(real2)(0, 0), (real2)(1, 0), (real2)(1, 1), (real2)(0, 1)};
    real best = fetch_weight(p5, np);
    real2 uv = uv5;
    int chose_p5 = 1;
    for (int k = 0; k < 4; ++k) {
        real w = fetch_weight(q[k], np);
        if (w > best * ((real)1 + FETCH_TIE)) {
            best = w;
            uv = corner_uv[k];
            chose_p5 = 0;
        }
    }
    if (chose_p5) { /* Eq. 5: widen the filter with the distance the clamp moved p_it */
        real dist = length(uv_it - uv5);
        real bias = dist * lod_max / (bias_max * fmax(lod, (real)1e-3)) * (lod_max - lod);
        lod = fmin(lod + bias, lod_max);
    }
    return (real3)(uv.x, uv.y, lod);
}

/* Eq. 6: Delta = e^x / (e^x + e^-x), x = a cos theta + b. */
inline real grazing_correction(real cos_theta, real a, real b)
{
    return (real)1 / ((real)1 + exp((real)-2 * (a * cos_theta + b)));
}

/* Forward pass, one work-item per pixel of [B, H, W]. svbrdf: [B, 10, H, W]; image: [B, 3, H, W];
 * records: [B * H * W, RECORD_STRIDE]. */
__kernel void ltc_render(__global const real *svbrdf, int batch, int height, int width,
                         __global const real *pyr, __global const int *levels, int n_levels,
                         int texels, __global const real *table, int table_size,
                         __global const real *scene_params, int fetch_mode,
                         __global real *image, __global real *records)
{
    Scene scene = load_scene(scene_params);
    int g = get_global_id(0);
    int plane = height * width;
    if (g >= batch * plane)
        return;
    int b = g / plane, p = g % plane, i = p / width, j = p % width;
    __global const real *m = svbrdf + (size_t)b * 10 * plane + p;
    real3 n = (real3)(m[0], m[plane], m[2 * plane]);
    real3 kd = (real3)(m[3 * plane], m[4 * plane], m[5 * plane]);
    real r = m[6 * plane];
    real3 ks = (real3)(m[7 * plane], m[8 * plane], m[9 * plane]);
    real3 x = (real3)(((real)-0.5 + ((real)j + (real)0.5) / (real)width) * scene.s,
                      ((real)0.5 - ((real)i + (real)0.5) / (real)height) * scene.s, 0);
    real3 v = normalize(scene.camera - x);
    real cos_v = dot(n, v);
    __global real *rec = records + (size_t)g * RECORD_STRIDE;
    __global real *out = image + (size_t)b * 3 * plane + p;
    if (cos_v <= (real)0) { /* seen from below its shading horizon: black */
        for (int k = 0; k < RECORD_STRIDE; ++k)
            rec[k] = 0;
        out[0] = out[plane] = out[2 * plane] = 0;
        return;
    }
    real3 q[4], qt[4], ff;
    LTCEntry e = ltc_lookup(table, table_size, r, cos_v);
    for (int k = 0; k < 4; ++k) {
        q[k] = to_view_frame(n, v, scene.corners[k] - x);
        qt[k] = ltc_apply_inverse(e, q[k]);
    }
    /* specular: LTC-transformed quad */
    real e_spec = quad_cosine_integral(qt, &ff);
    real3 fs = fetch_point(qt, fetch_mode, n_levels, texels, scene.lod_scale, scene.bias_max);
    real3 spec_w = scene.intensity * grazing_correction(cos_v, scene.delta_a, scene.delta_b) * e_spec *
                   (ks * e.norm + ((real)1 - ks) * e.fresnel);
    /* diffuse: the clamped cosine itself (M = I) */
    real e_diff = quad_cosine_integral(q, &ff);
    real3 fd = fetch_point(q, fetch_mode, n_levels, texels, scene.lod_scale, scene.bias_max);
    real3 diff_w = scene.intensity * e_diff * kd;
    real3 t_spec = pyramid_fetch(pyr, levels, n_levels, fs.x, fs.y, fs.z);
    real3 t_diff = pyramid_fetch(pyr, levels, n_levels, fd.x, fd.y, fd.z);
    real3 color = spec_w * t_spec + diff_w * t_diff;
    out[0] = color.x;
    out[plane] = color.y;
    out[2 * plane] = color.z;
    rec[0] = fs.x; rec[1] = fs.y; rec[2] = fs.z;
    rec[3] = fd.x; rec[4] = fd.y; rec[5] = fd.z;
    rec[6] = spec_w.x; rec[7] = spec_w.y; rec[8] = spec_w.z;
    rec[9] = diff_w.x; rec[10] = diff_w.y; rec[11] = diff_w.z;
}

/* Adds the gradient of one trilinear fetch, w_rgb = dL/d(fetched colour), to a pyramid-shaped
 * buffer. */
inline void scatter_fetch(__global real *dst, __global const int *levels, int n_levels, real u, real v,
                          real lod, real3 w_rgb)
{
    int index[8], plane[8];
    real weight[8];
    trilinear_taps(levels, n_levels, u, v, lod, index, weight, plane);
    for (int t = 0; t < 8; ++t) {
        dst[index[t]] += weight[t] * w_rgb.x;
        dst[index[t] + plane[t]] += weight[t] * w_rgb.y;
        dst[index[t] + 2 * plane[t]] += weight[t] * w_rgb.z;
    }
}

/* Backward of the fetches, deterministically: work-item `part` of n_parts owns a private
 * pyramid-sized buffer partial[part] and adds the fetch gradients of its own contiguous range of
 * pixels to it in pixel order; reduce_parts then sums the buffers in part order (a gather). No
 * atomics, so the result does not depend on scheduling. */
__kernel void fetch_backward_parts(__global const real *grad_image, __global const real *records,
                                   int batch, int plane, __global const int *levels, int n_levels,
                                   int pyramid_size, int diffuse_gradient, int n_parts,
                                   __global real *partial)
{
    int part = get_global_id(0);
    if (part >= n_parts)
        return;
    __global real *dst = partial + (size_t)part * pyramid_size;
    for (int t = 0; t < pyramid_size; ++t)
        dst[t] = 0;
    int pixels = batch * plane;
    int chunk = (pixels + n_parts - 1) / n_parts;
    int end = min(pixels, (part + 1) * chunk);
    for (int g = part * chunk; g < end; ++g) {
        int b = g / plane, p = g % plane;
        __global const real *gi = grad_image + (size_t)b * 3 * plane + p;
        real3 grad = (real3)(gi[0], gi[plane], gi[2 * plane]);
        __global const real *rec = records + (size_t)g * RECORD_STRIDE;
        real3 spec_w = (real3)(rec[6], rec[7], rec[8]);
        scatter_fetch(dst, levels, n_levels, rec[0], rec[1], rec[2], grad * spec_w);
        if (diffuse_gradient) {
            real3 diff_w = (real3)(rec[9], rec[10], rec[11]);
            scatter_fetch(dst, levels, n_levels, rec[3], rec[4], rec[5], grad * diff_w);
        }
    }
}

__kernel void reduce_parts(__global const real *partial, int pyramid_size, int n_parts, __global real *grad)
{
    int t = get_global_id(0);
    if (t >= pyramid_size)
        return;
    real acc = 0;
    for (int part = 0; part < n_parts; ++part)
        acc += partial[(size_t)part * pyramid_size + t];
    grad[t] = acc;
}
