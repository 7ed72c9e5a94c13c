/* LTC table lookup, as ltcrender/tables.py LTCTable.lookup does it: bilinear on the grid
 * corners in (r, u = sqrt(1 - cos theta_v)), clamped, on each stored entry. A table is
 * [N * N, 6] reals, row-major in (r, u): m_inv 00, 02, 20, 22 (m_inv 11 = 1), norm, fresnel. */
#ifndef LTC_TABLE_H
#define LTC_TABLE_H
#include "common.h"

#define TABLE_STRIDE 6

typedef struct {
    real m00, m02, m20, m22; /* M^-1 = [[m00, 0, m02], [0, 1, 0], [m20, 0, m22]] */
    real norm, fresnel;
} LTCEntry;

inline LTCEntry ltc_lookup(__global const real *table, int n, real roughness, real cos_theta)
{
    real fr = clamp(roughness, (real)0, (real)1) * (real)(n - 1);
    real fu = sqrt(clamp((real)1 - cos_theta, (real)0, (real)1)) * (real)(n - 1);
    int i0 = min((int)floor(fr), n - 2);
    int j0 = min((int)floor(fu), n - 2);
    real tr = fr - (real)i0, tu = fu - (real)j0;
    real w[4] = {((real)1 - tr) * ((real)1 - tu), ((real)1 - tr) * tu, tr * ((real)1 - tu), tr * tu};
    int idx[4] = {i0 * n + j0, i0 * n + j0 + 1, (i0 + 1) * n + j0, (i0 + 1) * n + j0 + 1};
    real v[TABLE_STRIDE] = {0, 0, 0, 0, 0, 0};
    for (int k = 0; k < 4; ++k)
        for (int e = 0; e < TABLE_STRIDE; ++e)
            v[e] += w[k] * table[TABLE_STRIDE * idx[k] + e];
    LTCEntry r = {v[0], v[1], v[2], v[3], v[4], v[5]};
    return r;
}

inline real3 ltc_apply_inverse(LTCEntry e, real3 w)
{
    return (real3)(e.m00 * w.x + e.m02 * w.z, w.y, e.m20 * w.x + e.m22 * w.z);
}

#endif
