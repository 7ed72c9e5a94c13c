/* The one definition of the clamped-cosine polygon integral (Lambert / Baum et al. 1989) with
 * horizon clipping, shared by the LTC renderers and the probes (polygon_terms.h, included here
 * once for `real` and, where BRDF_VECTOR_WIDTH is set, once for `realv`: quad_cosine_integral_v
 * integrates BRDF_VECTOR_WIDTH quads per call, one per SIMD lane).
 *
 * Orientation: a polygon whose vertices run counter-clockwise as seen from the shading point
 * (the origin) has a positive integral; one-sided emitters clamp at zero. The result is
 * normalised so that the whole upper hemisphere integrates to 1 (cosine / pi). */
#ifndef POLYGON_H
#define POLYGON_H
#include "vec3.h"

#define T real
#define V3 real3
#define M int
#define FN(name) name
#include "polygon_terms.h"
#undef T
#undef V3
#undef M
#undef FN

#ifdef BRDF_VECTOR_WIDTH
#define T realv
#define V3 realv3
#define M maskv
#define FN(name) name##_v
#include "polygon_terms.h"
#undef T
#undef V3
#undef M
#undef FN
#endif

#endif
