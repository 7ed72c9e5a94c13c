/* The one definition of the Cook-Torrance BRDF (CONVENTIONS section 3) and its sampling.
 *   f = k_d / pi + D G F / (4 (n.l) (n.v)),  D = GGX with alpha = max(r^2, ALPHA_MIN),
 *   F = Schlick.  G is chosen at compile time by MASKING:
 *     MASKING_HEIGHT_CORRELATED (0, default): G = 1 / (1 + Lambda(v) + Lambda(l))
 *     MASKING_UNCORRELATED      (1): G = G1(v) G1(l), G1 = 1 / (1 + Lambda)
 *     MASKING_SCHLICK_GGX       (2): G1(w) = n.w / (n.w (1 - k) + k), k = alpha / 2
 *                                    (the renderer of the Deschaintre et al. 2018 dataset)
 * The terms themselves are in brdf_terms.h; functions ending in _local take directions in a
 * frame with the normal along +z. */
#ifndef BRDF_H
#define BRDF_H
#include "common.h"

#define MASKING_HEIGHT_CORRELATED 0
#define MASKING_UNCORRELATED 1
#define MASKING_SCHLICK_GGX 2
#ifndef MASKING
#define MASKING MASKING_HEIGHT_CORRELATED
#endif

/* alpha = r^2 is clamped to ALPHA_MIN (r = 0.05): below it the lobe is narrower than any
 * fetch or sample can resolve and float precision degrades. */
#ifndef ALPHA_MIN
#error "ALPHA_MIN: passed by ltcrender/kernel_interface.py"
#endif
/* Cosines are clamped to COS_MIN so that grazing directions stay finite. */
#define COS_MIN ((real)1e-4)

inline real roughness_to_alpha(real r) { return fmax(r * r, (real)ALPHA_MIN); }

#define T real
#define FN(name) name
#include "brdf_terms.h"
#undef T
#undef FN

#ifdef BRDF_VECTOR_WIDTH
#if BRDF_VECTOR_WIDTH == 4
typedef real4 realv;
#define vloadv vload4
#define vstorev vstore4
#elif BRDF_VECTOR_WIDTH == 8
typedef real8 realv;
#define vloadv vload8
#define vstorev vstore8
#elif BRDF_VECTOR_WIDTH == 16
typedef real16 realv;
#define vloadv vload16
#define vstorev vstore16
#else
#error "BRDF_VECTOR_WIDTH must be 4, 8 or 16"
#endif
#define T realv
#define FN(name) name##_v
#include "brdf_terms.h"
#undef T
#undef FN

/* The sum of a vector's lanes. */
inline real sum_lanes(realv x)
{
#if BRDF_VECTOR_WIDTH == 16
    real8 h8 = x.lo + x.hi;
    real4 h = h8.lo + h8.hi;
#elif BRDF_VECTOR_WIDTH == 8
    real4 h = x.lo + x.hi;
#else
    real4 h = x;
#endif
    return h.x + h.y + h.z + h.w;
}
#endif

/* Specular lobe times cosine (F = 1) and its sampling density for unit local-frame v, l. */
inline real spec_cos_local(real3 v, real3 l, real alpha) { return spec_cos(alpha, v.z, l.z, dot(v, l)); }
inline real spec_pdf_local(real3 v, real3 l, real alpha) { return spec_pdf(alpha, v.z, l.z, dot(v, l)); }

/* Full BRDF times cosine, world directions: n, v, l unit; kd, ks linear RGB. */
inline real3 brdf_cos(real3 n, real3 v, real3 l, real3 kd, real3 ks, real alpha)
{
    real cos_l = dot(n, l), cos_v = dot(n, v), v_dot_l = dot(v, l);
    real spec = spec_cos(alpha, cos_v, cos_l, v_dot_l);
    real v_dot_h = sqrt(fmax(((real)1 + v_dot_l) * (real)0.5, (real)0));
    real3 F = ks + ((real)1 - ks) * schlick_weight(v_dot_h);
    return cos_l > (real)0 && cos_v > (real)0 ? kd * (INV_PI_R * cos_l) + F * spec : (real3)(0, 0, 0);
}

/* Sample a GGX visible normal (Heitz 2018) for unit v (local frame) from u1, u2 in [0,1). */
inline real3 ggx_sample_vndf_local(real3 v, real alpha, real u1, real u2)
{
    real3 vh = normalize((real3)(alpha * v.x, alpha * v.y, v.z));
    real lensq = vh.x * vh.x + vh.y * vh.y;
    real3 t1 = lensq > (real)0 ? (real3)(-vh.y, vh.x, 0) / sqrt(lensq) : (real3)(1, 0, 0);
    real3 t2 = cross(vh, t1);
    real rad = sqrt(u1);
    real phi = TWO_PI_R * u2;
    real p1 = rad * cos(phi);
    real p2 = rad * sin(phi);
    real s = (real)0.5 * ((real)1 + vh.z);
    p2 = ((real)1 - s) * sqrt(fmax((real)1 - p1 * p1, (real)0)) + s * p2;
    real3 nh = p1 * t1 + p2 * t2 + sqrt(fmax((real)1 - p1 * p1 - p2 * p2, (real)0)) * vh;
    return normalize((real3)(alpha * nh.x, alpha * nh.y, fmax(nh.z, (real)0)));
}

/* Reflected direction sampled through the visible normals (density: spec_pdf). */
inline real3 spec_sample_local(real3 v, real alpha, real u1, real u2)
{
    real3 h = ggx_sample_vndf_local(v, alpha, u1, u2);
    return (real)2 * dot(v, h) * h - v;
}

#endif
