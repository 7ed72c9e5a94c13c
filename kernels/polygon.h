/* The one definition of the clamped-cosine polygon integral (Lambert / Baum et al. 1989) with
 * horizon clipping, shared by the LTC fitter and renderers.
 *
 * Orientation: a polygon whose vertices run counter-clockwise as seen from the shading point
 * (the origin) has a positive integral; one-sided emitters clamp at zero. The result is
 * normalised so that the whole upper hemisphere integrates to 1 (cosine / pi). */
#ifndef POLYGON_H
#define POLYGON_H
#include "common.h"

#define POLY_MAX_VERTS 5

/* Integral over the great-circle arc a -> b of the edge term, as a vector:
 * theta * normalize(b x a) (b x a so that counter-clockwise polygons seen from the origin
 * come out positive). a, b unit. */
inline real3 edge_integral(real3 a, real3 b)
{
    real3 c = cross(b, a);
    real s = length(c);
    real theta = atan2(s, dot(a, b));
    /* theta / sin(theta) -> 1 as the edge shrinks */
    return s > REAL_EPS ? c * (theta / s) : c;
}

/* Sutherland-Hodgman clip of a convex quad against z >= 0: 0, 3, 4 or 5 vertices out. */
inline int clip_quad_to_horizon(const real3 *q, real3 *out)
{
    int n = 0;
    for (int i = 0; i < 4; ++i) {
        real3 a = q[i];
        real3 b = q[(i + 1) & 3];
        bool a_in = a.z >= (real)0;
        bool b_in = b.z >= (real)0;
        if (a_in && n < POLY_MAX_VERTS)
            out[n++] = a;
        if (a_in != b_in && n < POLY_MAX_VERTS) {
            real t = a.z / (a.z - b.z);
            real3 p = a + t * (b - a);
            p.z = (real)0;
            out[n++] = p;
        }
    }
    return n >= 3 ? n : 0;
}

/* Form factor vector of a polygon already above the horizon (vertices need not be unit):
 * its z component is the clamped-cosine integral, its direction the polygon's average
 * direction of the cosine distribution. */
inline real3 polygon_form_factor(const real3 *p, int n)
{
    real3 u[POLY_MAX_VERTS];
    for (int i = 0; i < n; ++i)
        u[i] = normalize(p[i]);
    real3 f = (real3)(0, 0, 0);
    for (int i = 0; i < n; ++i)
        f += edge_integral(u[i], u[(i + 1 == n) ? 0 : i + 1]);
    return f / TWO_PI_R;
}

/* Clamped-cosine integral of a quad (shading point at the origin, normal +z), one-sided.
 * Also returns the form factor vector through *ff (zero when the quad is below the horizon). */
inline real quad_cosine_integral(const real3 *q, real3 *ff)
{
    real3 clipped[POLY_MAX_VERTS];
    int n = clip_quad_to_horizon(q, clipped);
    real3 f = n ? polygon_form_factor(clipped, n) : (real3)(0, 0, 0);
    *ff = f;
    return fmax(f.z, (real)0);
}

#endif
