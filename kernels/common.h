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
#define INV_TWO_PI_R ((real)0.15915494309189533577)

inline real sqr(real x) { return x * x; }
inline real clamp01(real x) { return clamp(x, (real)0, (real)1); }

/* 3x3 matrices are stored row-major as 9 reals. */
inline real3 mat3_mul(const real *m, real3 v)
{
    return (real3)(m[0] * v.x + m[1] * v.y + m[2] * v.z,
                   m[3] * v.x + m[4] * v.y + m[5] * v.z,
                   m[6] * v.x + m[7] * v.y + m[8] * v.z);
}

#endif
