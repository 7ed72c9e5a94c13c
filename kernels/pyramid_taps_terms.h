/* The taps of a trilinear fetch of the pattern pyramid, written once and included by pyramid.h for
 * each arithmetic type (vec3.h: T, I, FN; level_of / level_of_v read a level's size). No include
 * guard. */

/* Bilinear taps of (u, v) in [0,1]^2 at a level (width, height, offset): 4 texel indices
 * (channel 0) and weights. */
inline void FN(bilinear_taps)(I width, I height, I offset, T u, T v, I *index, T *weight)
{
    T x = clamp(u, (T)0, (T)1) * FN(to_real)(width) - (real)0.5;
    T y = clamp(v, (T)0, (T)1) * FN(to_real)(height) - (real)0.5;
    T fx = floor(x), fy = floor(y);
    T tx = x - fx, ty = y - fy;
    I ix = FN(to_int)(fx), iy = FN(to_int)(fy);
    I x0 = clamp(ix, (I)0, width - 1), x1 = clamp(ix + 1, (I)0, width - 1);
    I y0 = clamp(iy, (I)0, height - 1), y1 = clamp(iy + 1, (I)0, height - 1);
    index[0] = offset + y0 * width + x0;
    index[1] = offset + y0 * width + x1;
    index[2] = offset + y1 * width + x0;
    index[3] = offset + y1 * width + x1;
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
