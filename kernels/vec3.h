/* 3-vectors for the type-generic headers (polygon_terms.h, ltc_shade_terms.h), which are written
 * once and included once per arithmetic type, like brdf_terms.h:
 *   scalar:  T = real,  V3 = real3,  M = int,   I = int  (FN(x) = x),
 *   vector:  T = realv, V3 = realv3, M = maskv, I = intv (FN(x) = x##_v), where
 *            BRDF_VECTOR_WIDTH is set:
 *            realv3 holds BRDF_VECTOR_WIDTH 3-vectors as three realv (structure of arrays), so
 *            each work-item runs BRDF_VECTOR_WIDTH independent lanes in SIMD.
 * The generic code only uses the helpers below, component access (.x, .y, .z) and the
 * selection operator `c ? a : b`, which OpenCL C applies per lane when c is a vector (the
 * comparisons of realv give maskv, -1 for true). I holds integers (indices) in each lane; to_real
 * and to_int convert (to_int truncates, as a cast does); all_lanes(c) tells whether c holds in
 * every lane. */
#ifndef VEC3_H
#define VEC3_H
/* brdf.h: realv, vloadv, vstorev where BRDF_VECTOR_WIDTH is set */
#include "brdf.h"

inline real3 v3_make(real x, real y, real z) { return (real3)(x, y, z); }
inline real3 v3_add(real3 a, real3 b) { return a + b; }
inline real3 v3_sub(real3 a, real3 b) { return a - b; }
inline real3 v3_scale(real3 a, real s) { return a * s; }
inline real3 v3_div(real3 a, real s) { return a / s; }
inline real v3_dot(real3 a, real3 b) { return dot(a, b); }
inline real3 v3_cross(real3 a, real3 b) { return cross(a, b); }
inline real v3_length(real3 a) { return length(a); }
inline real3 v3_normalize(real3 a) { return normalize(a); }
inline real3 v3_select(int c, real3 a, real3 b) { return c ? a : b; }
inline int all_lanes(int c) { return c != 0; }
inline real to_real(int x) { return (real)x; }
inline int to_int(real x) { return (int)x; }

#ifdef BRDF_VECTOR_WIDTH
#if REAL_IS_DOUBLE
#if BRDF_VECTOR_WIDTH == 4
typedef long4 maskv;
#elif BRDF_VECTOR_WIDTH == 8
typedef long8 maskv;
#else
typedef long16 maskv;
#endif
#else
#if BRDF_VECTOR_WIDTH == 4
typedef int4 maskv;
#elif BRDF_VECTOR_WIDTH == 8
typedef int8 maskv;
#else
typedef int16 maskv;
#endif
#endif

/* int lanes (indices) */
#if BRDF_VECTOR_WIDTH == 4
typedef int4 intv;
#elif BRDF_VECTOR_WIDTH == 8
typedef int8 intv;
#else
typedef int16 intv;
#endif
#if REAL_IS_DOUBLE && BRDF_VECTOR_WIDTH == 4
inline realv to_real_v(intv x) { return convert_double4(x); }
inline intv to_int_v(realv x) { return convert_int4(x); }
#elif REAL_IS_DOUBLE && BRDF_VECTOR_WIDTH == 8
inline realv to_real_v(intv x) { return convert_double8(x); }
inline intv to_int_v(realv x) { return convert_int8(x); }
#elif REAL_IS_DOUBLE
inline realv to_real_v(intv x) { return convert_double16(x); }
inline intv to_int_v(realv x) { return convert_int16(x); }
#elif BRDF_VECTOR_WIDTH == 4
inline realv to_real_v(intv x) { return convert_float4(x); }
inline intv to_int_v(realv x) { return convert_int4(x); }
#elif BRDF_VECTOR_WIDTH == 8
inline realv to_real_v(intv x) { return convert_float8(x); }
inline intv to_int_v(realv x) { return convert_int8(x); }
#else
inline realv to_real_v(intv x) { return convert_float16(x); }
inline intv to_int_v(realv x) { return convert_int16(x); }
#endif

/* p[i] in each lane (a gather: the compiler may use the CPU's gather instruction). */
#if BRDF_VECTOR_WIDTH == 4
#define LANE_LIST(p, i) (p)[(i).s0], (p)[(i).s1], (p)[(i).s2], (p)[(i).s3]
#elif BRDF_VECTOR_WIDTH == 8
#define LANE_LIST(p, i) (p)[(i).s0], (p)[(i).s1], (p)[(i).s2], (p)[(i).s3], (p)[(i).s4], (p)[(i).s5], \
                        (p)[(i).s6], (p)[(i).s7]
#else
#define LANE_LIST(p, i) (p)[(i).s0], (p)[(i).s1], (p)[(i).s2], (p)[(i).s3], (p)[(i).s4], (p)[(i).s5], \
                        (p)[(i).s6], (p)[(i).s7], (p)[(i).s8], (p)[(i).s9], (p)[(i).sa], (p)[(i).sb], \
                        (p)[(i).sc], (p)[(i).sd], (p)[(i).se], (p)[(i).sf]
#endif
inline realv gather_v(__global const real *p, intv i) { return (realv)(LANE_LIST(p, i)); }
inline intv gather_int_v(__global const int *p, intv i) { return (intv)(LANE_LIST(p, i)); }

typedef struct {
    realv x, y, z;
} realv3;

inline realv3 v3_make_v(realv x, realv y, realv z)
{
    realv3 r = {x, y, z};
    return r;
}
/* The same scalar 3-vector in every lane. */
inline realv3 v3_splat_v(real3 a) { return v3_make_v((realv)a.x, (realv)a.y, (realv)a.z); }
inline realv3 v3_add_v(realv3 a, realv3 b) { return v3_make_v(a.x + b.x, a.y + b.y, a.z + b.z); }
inline realv3 v3_sub_v(realv3 a, realv3 b) { return v3_make_v(a.x - b.x, a.y - b.y, a.z - b.z); }
inline realv3 v3_scale_v(realv3 a, realv s) { return v3_make_v(a.x * s, a.y * s, a.z * s); }
inline realv3 v3_div_v(realv3 a, realv s) { return v3_make_v(a.x / s, a.y / s, a.z / s); }
inline realv v3_dot_v(realv3 a, realv3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
inline realv3 v3_cross_v(realv3 a, realv3 b)
{
    return v3_make_v(a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x);
}
inline realv v3_length_v(realv3 a) { return sqrt(v3_dot_v(a, a)); }
inline realv3 v3_normalize_v(realv3 a) { return v3_scale_v(a, rsqrt(v3_dot_v(a, a))); }
/* Whether c holds in every lane (uniform branches). */
inline int all_lanes_v(maskv c) { return all(c); }
inline realv3 v3_select_v(maskv c, realv3 a, realv3 b)
{
    return v3_make_v(c ? a.x : b.x, c ? a.y : b.y, c ? a.z : b.z);
}
#endif

#endif
