/* Test-only kernel (tests/test_polygon_kernel.py): the SIMD version of polygon.h,
 * quad_cosine_integral_v, one work-item per block of BRDF_VECTOR_WIDTH quads. */
#ifndef BRDF_VECTOR_WIDTH
#define BRDF_VECTOR_WIDTH 8
#endif
#include "polygon.h"

/* quads [blocks * width, 4, 3] -> out [blocks * width, 4] = (E, form factor vector). */
__kernel void probe_quad_integral_v(int blocks, __global const real *quads, __global real *out)
{
    int g = get_global_id(0);
    if (g >= blocks)
        return;
    real c[4][3][BRDF_VECTOR_WIDTH];
    for (int l = 0; l < BRDF_VECTOR_WIDTH; ++l)
        for (int i = 0; i < 4; ++i)
            for (int k = 0; k < 3; ++k)
                c[i][k][l] = quads[((size_t)(g * BRDF_VECTOR_WIDTH + l) * 4 + i) * 3 + k];
    realv3 q[4], ff;
    for (int i = 0; i < 4; ++i)
        q[i] = v3_make_v(vloadv(0, c[i][0]), vloadv(0, c[i][1]), vloadv(0, c[i][2]));
    realv e = quad_cosine_integral_v(q, &ff);
    real r[4][BRDF_VECTOR_WIDTH];
    vstorev(e, 0, r[0]);
    vstorev(ff.x, 0, r[1]);
    vstorev(ff.y, 0, r[2]);
    vstorev(ff.z, 0, r[3]);
    for (int l = 0; l < BRDF_VECTOR_WIDTH; ++l)
        for (int k = 0; k < 4; ++k)
            out[(size_t)(g * BRDF_VECTOR_WIDTH + l) * 4 + k] = r[k][l];
}

/* arc_angle (scalar) and arc_angle_v of (s, c) [blocks * width] -> out [2, blocks * width]. */
__kernel void probe_arc_angle(int blocks, __global const real *s, __global const real *c, __global real *out)
{
    int g = get_global_id(0);
    if (g >= blocks)
        return;
    int count = blocks * BRDF_VECTOR_WIDTH;
    vstorev(arc_angle_v(vloadv(g, s), vloadv(g, c)), g, out);
    for (int l = 0; l < BRDF_VECTOR_WIDTH; ++l) {
        int i = g * BRDF_VECTOR_WIDTH + l;
        out[count + i] = arc_angle(s[i], c[i]);
    }
}
