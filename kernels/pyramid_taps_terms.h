/* The taps of a trilinear fetch of the pattern pyramid, written once and included by pyramid.h for
 * each arithmetic type (vec3.h: T, I, FN; level_of / level_of_v read a level's size). No include
 * guard. */

/* The bilinear cell of (u, v) in [0,1]^2 at a level (width, height, offset): 4 texel indices
 * (channel 0) and the position (tx, ty) in the cell. */
inline void FN(bilinear_cell)(I width, I height, I offset, T u, T v, I *index, T *tx, T *ty)
{
    T x = clamp(u, (T)0, (T)1) * FN(to_real)(width) - (real)0.5;
    T y = clamp(v, (T)0, (T)1) * FN(to_real)(height) - (real)0.5;
    T fx = floor(x), fy = floor(y);
    *tx = x - fx;
    *ty = y - fy;
    I ix = FN(to_int)(fx), iy = FN(to_int)(fy);
    I x0 = clamp(ix, (I)0, width - 1), x1 = clamp(ix + 1, (I)0, width - 1);
    I y0 = clamp(iy, (I)0, height - 1), y1 = clamp(iy + 1, (I)0, height - 1);
    index[0] = offset + y0 * width + x0;
    index[1] = offset + y0 * width + x1;
    index[2] = offset + y1 * width + x0;
    index[3] = offset + y1 * width + x1;
}

/* Bilinear taps of (u, v) in [0,1]^2 at a level (width, height, offset): 4 texel indices
 * (channel 0) and weights. */
inline void FN(bilinear_taps)(I width, I height, I offset, T u, T v, I *index, T *weight)
{
    T tx, ty;
    FN(bilinear_cell)(width, height, offset, u, v, index, &tx, &ty);
    weight[0] = ((real)1 - tx) * ((real)1 - ty);
    weight[1] = tx * ((real)1 - ty);
    weight[2] = ((real)1 - tx) * ty;
    weight[3] = tx * ty;
}

/* The two levels of a trilinear fetch at level of detail lod, and their blend weights. */
inline void FN(trilinear_levels)(T lod, int n_levels, I *k0, I *k1, T *w1)
{
    T l = clamp(lod, (T)0, (T)(n_levels - 1));
    *k0 = min(FN(to_int)(floor(l)), (I)(n_levels - 1));
    *k1 = min(*k0 + 1, (I)(n_levels - 1));
    *w1 = l - FN(to_real)(*k0);
}

/* The 8 taps of a trilinear fetch (4 bilinear taps on each of two levels): channel-0 indices,
 * weights, and each tap's channel stride (its level's plane size). */
inline void FN(trilinear_taps)(__global const int *levels, int n_levels, T u, T v, T lod, I *index,
                               T *weight, I *plane)
{
    I k0, k1;
    T w1;
    FN(trilinear_levels)(lod, n_levels, &k0, &k1, &w1);
    for (int s = 0; s < 2; ++s) {
        I width, height, offset;
        FN(level_of)(levels, s ? k1 : k0, &width, &height, &offset);
        T wl = s ? w1 : (real)1 - w1;
        FN(bilinear_taps)(width, height, offset, u, v, index + 4 * s, weight + 4 * s);
        for (int t = 4 * s; t < 4 * s + 4; ++t) {
            weight[t] *= wl;
            plane[t] = width * height;
        }
    }
}

/* The taps of trilinear_taps (index, weight, plane) and the derivatives of each tap's weight with
 * respect to the fetch position u, v and the level of detail: d/du of the fetched value is
 * sum_t du[t] texel_t, and so on. Piecewise: the bilinear and linear interpolants' slopes (they
 * jump where u, v cross a texel centre or lod an integer); zero across a clamp (u, v outside
 * [0, 1], lod outside [0, n_levels - 1]; at the clamp's end point the slope is kept, as torch's
 * clamp does) and across the clamped border texels (the two taps are the same texel). */
inline void FN(trilinear_taps_d)(__global const int *levels, int n_levels, T u, T v, T lod, I *index,
                                 T *weight, I *plane, T *du, T *dv, T *dlod)
{
    I k0, k1;
    T w1;
    FN(trilinear_levels)(lod, n_levels, &k0, &k1, &w1);
    T in_u = (u >= (real)0 && u <= (real)1) ? (T)1 : (T)0;
    T in_v = (v >= (real)0 && v <= (real)1) ? (T)1 : (T)0;
    T in_lod = (lod >= (real)0 && lod <= (real)(n_levels - 1)) ? (T)1 : (T)0;
    for (int s = 0; s < 2; ++s) {
        I width, height, offset;
        FN(level_of)(levels, s ? k1 : k0, &width, &height, &offset);
        T wl = s ? w1 : (real)1 - w1;
        T tx, ty;
        FN(bilinear_cell)(width, height, offset, u, v, index + 4 * s, &tx, &ty);
        T bw[4] = {((real)1 - tx) * ((real)1 - ty), tx * ((real)1 - ty), ((real)1 - tx) * ty, tx * ty};
        T su = wl * in_u * FN(to_real)(width), sv = wl * in_v * FN(to_real)(height);
        T dx[4] = {-((real)1 - ty), (real)1 - ty, -ty, ty}, dy[4] = {-((real)1 - tx), -tx, (real)1 - tx, tx};
        T sl = s ? in_lod : -in_lod;
        for (int t = 0; t < 4; ++t) {
            weight[4 * s + t] = bw[t] * wl;
            plane[4 * s + t] = width * height;
            du[4 * s + t] = su * dx[t];
            dv[4 * s + t] = sv * dy[t];
            dlod[4 * s + t] = sl * bw[t];
        }
    }
}
