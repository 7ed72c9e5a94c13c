/* Test-only kernels: each exposes one function of the shared headers (brdf.h, polygon.h,
 * polygon_terms.h) so that tests can compare it with independent numpy code (tests/kernel_probes.py).
 * One work-item per input; the host pads the global size to a multiple of the work-group size
 * and passes the true count n, so padded work-items return without touching memory.
 * Arrays are row-major: a [n, 3] array of directions is 3 consecutive reals per item.
 * Build with MASKING = 0 | 1 | 2 (brdf.h) in float or double. */
#ifndef BRDF_VECTOR_WIDTH
#define BRDF_VECTOR_WIDTH 8
#endif
#include "brdf.h"
#include "polygon.h"

/* brdf_cos(n, v, l, kd, ks, alpha) -> out [n, 3] (world directions). */
__kernel void probe_brdf(int count, __global const real *n, __global const real *v, __global const real *l,
                         __global const real *kd, __global const real *ks, __global const real *alpha,
                         __global real *out)
{
    int g = get_global_id(0);
    if (g >= count)
        return;
    real3 f = brdf_cos(vload3(g, n), vload3(g, v), vload3(g, l), vload3(g, kd), vload3(g, ks), alpha[g]);
    vstore3(f, g, out);
}

/* spec_cos_local, spec_pdf_local of local-frame v, l -> out [n, 2]. */
__kernel void probe_spec(int count, __global const real *v, __global const real *l,
                         __global const real *alpha, __global real *out)
{
    int g = get_global_id(0);
    if (g >= count)
        return;
    real3 vv = vload3(g, v), ll = vload3(g, l);
    out[2 * g] = spec_cos_local(vv, ll, alpha[g]);
    out[2 * g + 1] = spec_pdf_local(vv, ll, alpha[g]);
}

/* The vector (BRDF_VECTOR_WIDTH lanes) versions of spec_cos / spec_pdf / schlick_weight, on
 * cosines: one work-item per block of BRDF_VECTOR_WIDTH inputs (count = blocks * width).
 * out [3, count] = (spec_cos_v, spec_pdf_v, schlick_weight_v(v_dot_h)). */
__kernel void probe_spec_vector(int blocks, __global const real *alpha, __global const real *cos_v,
                                __global const real *cos_l, __global const real *v_dot_l,
                                __global const real *v_dot_h, __global real *out)
{
    int g = get_global_id(0);
    if (g >= blocks)
        return;
    int count = blocks * BRDF_VECTOR_WIDTH;
    realv a = vloadv(g, alpha), cv = vloadv(g, cos_v), cl = vloadv(g, cos_l), vl = vloadv(g, v_dot_l);
    vstorev(spec_cos_v(a, cv, cl, vl), g, out);
    vstorev(spec_pdf_v(a, cv, cl, vl), g, out + count);
    vstorev(schlick_weight_v(vloadv(g, v_dot_h)), g, out + 2 * count);
}

/* The scalar terms: out [n, 5] = (ggx_D(alpha, cos_h), ggx_lambda(alpha, cos_v), ggx_G1(alpha, cos_v),
 * masking_G(alpha, cos_v, cos_l), schlick_weight(cos_h)). */
__kernel void probe_terms(int count, __global const real *alpha, __global const real *cos_h,
                          __global const real *cos_v, __global const real *cos_l, __global real *out)
{
    int g = get_global_id(0);
    if (g >= count)
        return;
    real a = alpha[g];
    out[5 * g] = ggx_D(a, cos_h[g]);
    out[5 * g + 1] = ggx_lambda(a, cos_v[g]);
    out[5 * g + 2] = ggx_G1(a, cos_v[g]);
    out[5 * g + 3] = masking_G(a, cos_v[g], cos_l[g]);
    out[5 * g + 4] = schlick_weight(cos_h[g]);
}

/* ggx_sample_vndf_local and spec_sample_local (same u1, u2) -> out [n, 6] = (h, l). */
__kernel void probe_vndf_sample(int count, __global const real *v, __global const real *alpha,
                                __global const real *u1, __global const real *u2, __global real *out)
{
    int g = get_global_id(0);
    if (g >= count)
        return;
    real3 vv = vload3(g, v);
    vstore3(ggx_sample_vndf_local(vv, alpha[g], u1[g], u2[g]), 2 * g, out);
    vstore3(spec_sample_local(vv, alpha[g], u1[g], u2[g]), 2 * g + 1, out);
}

/* quad_cosine_integral of quads [n, 4, 3] -> out [n, 4] = (E, form factor vector). */
__kernel void probe_quad_integral(int count, __global const real *quads, __global real *out)
{
    int g = get_global_id(0);
    if (g >= count)
        return;
    real3 q[4];
    for (int i = 0; i < 4; ++i)
        q[i] = vload3(4 * g + i, quads);
    real3 ff;
    real e = quad_cosine_integral(q, &ff);
    out[4 * g] = e;
    out[4 * g + 1] = ff.x;
    out[4 * g + 2] = ff.y;
    out[4 * g + 3] = ff.z;
}

/* w in view_frame(n, v) -> out [n, 3] (polygon_terms.h, the renderer's shading frame). */
__kernel void probe_view_frame(int count, __global const real *n, __global const real *v,
                               __global const real *w, __global real *out)
{
    int g = get_global_id(0);
    if (g >= count)
        return;
    real3 x_axis, y_axis, normal = vload3(g, n), dir = vload3(g, w);
    view_frame(normal, vload3(g, v), &x_axis, &y_axis);
    vstore3((real3)(dot(dir, x_axis), dot(dir, y_axis), dot(dir, normal)), g, out);
}
