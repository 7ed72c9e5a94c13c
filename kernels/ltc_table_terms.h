/* The LTC table lookup, written once and included by ltc_table.h for each arithmetic type
 * (vec3.h: T, I, FN; table_at / table_at_v read one table entry per lane). No include guard. */

/* The cell of (roughness, cos_theta): the table rows of its four corners idx[4] and the position
 * (tr, tu) in it, both in [0, 1]. */
inline void FN(ltc_table_cell)(int n, T roughness, T cos_theta, I *idx, T *tr, T *tu)
{
    T fr = clamp(roughness, (T)0, (T)1) * (real)(n - 1);
    T fu = sqrt(clamp((real)1 - cos_theta, (T)0, (T)1)) * (real)(n - 1);
    I i0 = min(FN(to_int)(floor(fr)), (I)(n - 2));
    I j0 = min(FN(to_int)(floor(fu)), (I)(n - 2));
    *tr = fr - FN(to_real)(i0);
    *tu = fu - FN(to_real)(j0);
    idx[0] = i0 * n + j0;
    idx[1] = i0 * n + j0 + 1;
    idx[2] = (i0 + 1) * n + j0;
    idx[3] = (i0 + 1) * n + j0 + 1;
}

/* The interpolated entries v[TABLE_STRIDE] at (roughness, cos_theta). */
inline void FN(ltc_lookup_entries)(__global const real *table, int n, T roughness, T cos_theta, T *v)
{
    I idx[4];
    T tr, tu;
    FN(ltc_table_cell)(n, roughness, cos_theta, idx, &tr, &tu);
    T w[4] = {((real)1 - tr) * ((real)1 - tu), ((real)1 - tr) * tu, tr * ((real)1 - tu), tr * tu};
    for (int e = 0; e < TABLE_STRIDE; ++e)
        v[e] = (T)0;
    for (int k = 0; k < 4; ++k)
        for (int e = 0; e < TABLE_STRIDE; ++e)
            v[e] += w[k] * FN(table_at)(table, TABLE_STRIDE * idx[k] + e);
}

/* The entries v[TABLE_STRIDE] (as ltc_lookup_entries) and their derivatives dv_dr, dv_dcos with
 * respect to the roughness and cos theta. Piecewise: the bilinear interpolant's slopes inside the
 * cell (they jump at cell edges), zero where a clamp holds (a clamp's end point keeps the slope,
 * as torch's clamp does). d sqrt(1 - cos) / d cos = -1 / (2 sqrt(1 - cos)) grows without bound at
 * normal incidence, where the interpolant in sqrt(1 - cos) is linear: sqrt(1 - cos) is taken at
 * least LTC_U_MIN there (ltc_table.h), which bounds it by 1 / (2 LTC_U_MIN). */
inline void FN(ltc_lookup_entries_d)(__global const real *table, int n, T roughness, T cos_theta, T *v, T *dv_dr,
                                     T *dv_dcos)
{
    I idx[4];
    T tr, tu;
    FN(ltc_table_cell)(n, roughness, cos_theta, idx, &tr, &tu);
    T w[4] = {((real)1 - tr) * ((real)1 - tu), ((real)1 - tr) * tu, tr * ((real)1 - tu), tr * tu};
    T one_minus = (real)1 - cos_theta;
    T scale_r = (roughness >= (real)0 && roughness <= (real)1) ? (T)(real)(n - 1) : (T)0;
    T scale_c = (one_minus >= (real)0 && one_minus <= (real)1)
                    ? (T)((real)-0.5 * (real)(n - 1)) / fmax(sqrt(clamp(one_minus, (T)0, (T)1)), (T)LTC_U_MIN)
                    : (T)0;
    for (int e = 0; e < TABLE_STRIDE; ++e) {
        T t[4];
        for (int k = 0; k < 4; ++k)
            t[k] = FN(table_at)(table, TABLE_STRIDE * idx[k] + e);
        v[e] = (T)0;
        for (int k = 0; k < 4; ++k)
            v[e] += w[k] * t[k];
        dv_dr[e] = scale_r * (((real)1 - tu) * (t[2] - t[0]) + tu * (t[3] - t[1]));
        dv_dcos[e] = scale_c * (((real)1 - tr) * (t[1] - t[0]) + tr * (t[3] - t[2]));
    }
}
