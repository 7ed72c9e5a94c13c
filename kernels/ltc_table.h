/* LTC table lookup, as ltcrender/tables.py LTCTable.lookup does it: bilinear on the grid
 * corners in (r, u = sqrt(1 - cos theta_v)), clamped, on each stored entry. A table is
 * [N * N, TABLE_STRIDE] reals, row-major in (r, u): m_inv 00, 02, 20, 22 (m_inv 11 = 1), norm, fresnel.
 * The interpolation is ltc_table_terms.h, for one lookup (ltc_lookup) or, where
 * BRDF_VECTOR_WIDTH is set, one per SIMD lane (ltc_lookup_entries_v). */
#ifndef LTC_TABLE_H
#define LTC_TABLE_H
#include "vec3.h"

/* TABLE_STRIDE (6): the reals per table entry */
#ifndef TABLE_STRIDE
#error "TABLE_STRIDE: passed by ltcrender/kernel_interface.py"
#endif
/* The smallest sqrt(1 - cos theta) the lookup's derivative in cos theta uses (ltc_table_terms.h
 * ltc_lookup_entries_d): below it, within 0.081 degrees of normal incidence, d/d cos is that at
 * sqrt(1 - cos) = LTC_U_MIN, at most (N - 1) / (2 LTC_U_MIN) times the cell's slope in u. */
#define LTC_U_MIN ((real)1e-3)

typedef struct {
    real m00, m02, m20, m22; /* M^-1 = [[m00, 0, m02], [0, 1, 0], [m20, 0, m22]] */
    real norm, fresnel;
} LTCEntry;

inline real table_at(__global const real *table, int i) { return table[i]; }

#define T real
#define I int
#define FN(name) name
#include "ltc_table_terms.h"
#undef T
#undef I
#undef FN

#ifdef BRDF_VECTOR_WIDTH
inline realv table_at_v(__global const real *table, intv i) { return gather_v(table, i); }

#define T realv
#define I intv
#define FN(name) name##_v
#include "ltc_table_terms.h"
#undef T
#undef I
#undef FN
#endif

inline LTCEntry ltc_lookup(__global const real *table, int n, real roughness, real cos_theta)
{
    real v[TABLE_STRIDE];
    ltc_lookup_entries(table, n, roughness, cos_theta, v);
    LTCEntry r = {v[0], v[1], v[2], v[3], v[4], v[5]};
    return r;
}

inline real3 ltc_apply_inverse(LTCEntry e, real3 w)
{
    return (real3)(e.m00 * w.x + e.m02 * w.z, w.y, e.m20 * w.x + e.m22 * w.z);
}

#endif
