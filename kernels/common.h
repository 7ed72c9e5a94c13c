/* Scalar type and small vector helpers shared by every kernel.
 * REAL_IS_DOUBLE=1 (set by the host for gradient and precision checks) makes `real` a double. */
#ifndef COMMON_H
#define COMMON_H

#if REAL_IS_DOUBLE
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
typedef double real;
typedef double2 real2;
typedef double3 real3;
typedef double4 real4;
typedef double8 real8;
typedef double16 real16;
#define R(x) ((real)(x))
#define REAL_EPS 1e-12
#else
typedef float real;
typedef float2 real2;
typedef float3 real3;
typedef float4 real4;
typedef float8 real8;
typedef float16 real16;
#define R(x) ((real)(x##f))
#define REAL_EPS 1e-7f
#endif

#define PI_R ((real)3.14159265358979323846)
#define INV_PI_R ((real)0.31830988618379067154)
#define TWO_PI_R ((real)6.28318530717958647692)

inline real sqr(real x) { return x * x; }
inline real clamp01(real x) { return clamp(x, (real)0, (real)1); }

/* 3x3 matrices are stored row-major as 9 reals. */
inline real3 mat3_mul(const real *m, real3 v)
{
    return (real3)(m[0] * v.x + m[1] * v.y + m[2] * v.z,
                   m[3] * v.x + m[4] * v.y + m[5] * v.z,
                   m[6] * v.x + m[7] * v.y + m[8] * v.z);
}

/* Orthonormal frame around unit n with the view direction v in the xz-plane (x >= 0).
 * Returns the local coordinates of w. Used wherever the LTC local frame is needed. */
inline real3 to_view_frame(real3 n, real3 v, real3 w)
{
    real3 t = v - n * dot(n, v);
    real len = length(t);
    real3 x_axis;
    if (len > (real)1e-6) {
        x_axis = t / len;
    } else { /* view along the normal: any tangent works, the lobe is isotropic */
        real3 a = fabs(n.x) < (real)0.9 ? (real3)(1, 0, 0) : (real3)(0, 1, 0);
        x_axis = normalize(cross(a, n));
    }
    real3 y_axis = cross(n, x_axis);
    return (real3)(dot(w, x_axis), dot(w, y_axis), dot(w, n));
}

#endif
