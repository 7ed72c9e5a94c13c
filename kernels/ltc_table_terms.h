/* The LTC table lookup, written once and included by ltc_table.h for each arithmetic type
 * (vec3.h: T, I, FN; table_at / table_at_v read one table entry per lane). No include guard. */

/* The interpolated entries v[TABLE_STRIDE] at (roughness, cos_theta). */
inline void FN(ltc_lookup_entries)(__global const real *table, int n, T roughness, T cos_theta, T *v)
{
    T fr = clamp(roughness, (T)0, (T)1) * (real)(n - 1);
    T fu = sqrt(clamp((real)1 - cos_theta, (T)0, (T)1)) * (real)(n - 1);
    I i0 = min(FN(to_int)(floor(fr)), (I)(n - 2));
    I j0 = min(FN(to_int)(floor(fu)), (I)(n - 2));
    T tr = fr - FN(to_real)(i0), tu = fu - FN(to_real)(j0);
    T w[4] = {((real)1 - tr) * ((real)1 - tu), ((real)1 - tr) * tu, tr * ((real)1 - tu), tr * tu};
    I idx[4] = {i0 * n + j0, i0 * n + j0 + 1, (i0 + 1) * n + j0, (i0 + 1) * n + j0 + 1};
    for (int e = 0; e < TABLE_STRIDE; ++e)
        v[e] = (T)0;
    for (int k = 0; k < 4; ++k)
        for (int e = 0; e < TABLE_STRIDE; ++e)
            v[e] += w[k] * FN(table_at)(table, TABLE_STRIDE * idx[k] + e);
}
