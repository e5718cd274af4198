#pragma once
// Watertight ray/triangle intersection (Woop, Benthin and Wald, JCGT 2013).
//
// Edge behaviour: a ray through an edge or a vertex shared by two or more triangles hits at least
// one of them, never none (the test is watertight). A ray exactly on a shared edge reports a hit on
// every triangle sharing it, at the same t; the closest-hit query then keeps the lowest primitive
// index, so the answer is deterministic. Both faces hit (no back-face culling). Degenerate
// (zero-area) triangles are never hit. A ray lying in the triangle's plane does not hit it.
//
// The test is in two parts: the edge weights (where the ray's line crosses the triangle's
// projection), and the hit from them (the sign test, then t from the triangle's plane). A leaf's
// triangles have their edge weights computed four at a time (SSE, candidate_triangles()), lane by
// lane the same floats as the one-triangle test, so only the few triangles whose weights pass
// the sign test go on to the plane.
#include <bit>
#include <cmath>
#include <cstdint>
#include <optional>

#include "trailbvh/geometry/ray.hpp"
#include "trailbvh/geometry/wide_box.hpp"

namespace trailbvh {

/// Where a ray meets a triangle: t along the ray, and barycentrics u (weight of v1) and v
/// (weight of v2): the point is (1 - u - v) v0 + u v1 + v v2.
struct TriangleHit {
  /// @var t
  /// Where along the ray, in units of its direction.

  /// @var u
  /// Barycentric weight of v1.

  /// @var v
  /// Barycentric weight of v2.
  float t, u, v;
};

/// The edge weights of the watertight test: e0 weighs v0, e1 v1, e2 v2 (unnormalised barycentrics
/// of where the ray's line crosses the triangle, in the ray's sheared frame).
struct EdgeWeights {
  /// @var e0
  /// Weight of v0.

  /// @var e1
  /// Weight of v1.

  /// @var e2
  /// Weight of v2.
  float e0, e1, e2;
};

/// The edge weights of triangle (v0, v1, v2) for ray r: in float, or in double when float gives a
/// zero weight (the ray is on an edge in float: double decides, so that neighbours agree).
TRAILBVH_HOT inline EdgeWeights edge_weights(const RayData& r, const Vec3& v0, const Vec3& v1, const Vec3& v2) {
  const Vec3 a = v0 - r.origin, b = v1 - r.origin, c = v2 - r.origin;
  const float ax = a[r.kx] - r.sx * a[r.kz], ay = a[r.ky] - r.sy * a[r.kz];
  const float bx = b[r.kx] - r.sx * b[r.kz], by = b[r.ky] - r.sy * b[r.kz];
  const float cx = c[r.kx] - r.sx * c[r.kz], cy = c[r.ky] - r.sy * c[r.kz];
  EdgeWeights e{cx * by - cy * bx, ax * cy - ay * cx, bx * ay - by * ax};
  if (e.e0 == 0.0f || e.e1 == 0.0f || e.e2 == 0.0f) {
    // On an edge in float: decide in double so that neighbours agree (the paper's fallback).
    e.e0 = static_cast<float>(double(cx) * double(by) - double(cy) * double(bx));
    e.e1 = static_cast<float>(double(ax) * double(cy) - double(ay) * double(cx));
    e.e2 = static_cast<float>(double(bx) * double(ay) - double(by) * double(ax));
  }
  return e;
}

/// Whether edge weights `e` can be a hit: all of one sign (zeros allowed) and not all zero.
TRAILBVH_HOT inline bool edges_pass(const EdgeWeights& e) {
  if ((e.e0 < 0.0f || e.e1 < 0.0f || e.e2 < 0.0f) && (e.e0 > 0.0f || e.e1 > 0.0f || e.e2 > 0.0f)) return false;
  return e.e0 + e.e1 + e.e2 != 0.0f;
}

/// The hit of ray r on triangle (v0, v1, v2) with t in [r.tmin, tmax], if any, from the
/// triangle's edge weights `e` (edge_weights()), which must pass edges_pass(): what
/// candidate_triangles() hands on, and what intersect_triangle() checks first.
TRAILBVH_HOT inline std::optional<TriangleHit> hit_from_edges(const RayData& r, const Vec3& v0, const Vec3& v1,
                                                              const Vec3& v2, const EdgeWeights& e, float tmax) {
  const float det = e.e0 + e.e1 + e.e2;
  // t from the triangle's plane, in double. The paper's t, sum(e_i z_i) / det in float, cancels
  // badly when the vertices are far from the hit compared with t: on Conference it came out
  // 1.3e-5 (relative) short of the plane, below the entry of the triangle's own box by more than
  // widen_bound() allows, so a box holding a nearer hit was culled (and the trail's invariant that
  // the box holding the current best is never culled did not hold). In double the error is far
  // below float's rounding, so a hit's t is its plane's t rounded once.
  const double ux = double(v1.x()) - double(v0.x()), uy = double(v1.y()) - double(v0.y()),
               uz = double(v1.z()) - double(v0.z());
  const double wx = double(v2.x()) - double(v0.x()), wy = double(v2.y()) - double(v0.y()),
               wz = double(v2.z()) - double(v0.z());
  const double nx = uy * wz - uz * wy, ny = uz * wx - ux * wz, nz = ux * wy - uy * wx;
  const double num = (double(v0.x()) - double(r.origin.x())) * nx + (double(v0.y()) - double(r.origin.y())) * ny +
                     (double(v0.z()) - double(r.origin.z())) * nz;
  const double den = double(r.direction.x()) * nx + double(r.direction.y()) * ny + double(r.direction.z()) * nz;
  const auto t = static_cast<float>(num / den);
  if (!(t >= r.tmin && t <= tmax)) return std::nullopt;
  const float inv_det = 1.0f / det;
  return TriangleHit{t, e.e1 * inv_det, e.e2 * inv_det};
}

/// The hit of ray r on triangle (v0, v1, v2) with t in [r.tmin, tmax], if any.
TRAILBVH_HOT inline std::optional<TriangleHit> intersect_triangle(const RayData& r, const Vec3& v0, const Vec3& v1,
                                                                  const Vec3& v2, float tmax) {
  const EdgeWeights e = edge_weights(r, v0, v1, v2);
  if (!edges_pass(e)) return std::nullopt;
  return hit_from_edges(r, v0, v1, v2, e, tmax);
}

/// A triangle as the traversal reads it: the three vertices, in leaf order, as 9 packed floats
/// (candidate_triangles() reads them so).
struct LeafTriangle {
  Vec3 v0,  ///< first vertex
      v1,   ///< second vertex
      v2;   ///< third vertex
};
static_assert(sizeof(LeafTriangle) == 9 * sizeof(float), "candidate_triangles() reads 9 packed floats a triangle");

#if defined(TRAILBVH_USE_SSE)
namespace detail {

// candidate_triangles() for two or more triangles: four at a time.
template <class F>
TRAILBVH_HOT inline std::uint32_t candidate_triangles_sse(const RayData& r, const LeafTriangle* tris,
                                                          std::uint32_t count, F&& f) {
  const __m128 o = _mm_setr_ps(r.origin.x(), r.origin.y(), r.origin.z(), 0.0f);
  const __m128 sx = _mm_set1_ps(r.sx), sy = _mm_set1_ps(r.sy), zero = _mm_setzero_ps();
  for (std::uint32_t g = 0; g < count; g += 4) {
    const std::uint32_t n = count - g < 4 ? count - g : 4;
    // Lane j: triangle g + j (lanes past the end repeat the first, and are masked off).
    __m128 a[4], b[4], c[4];
    for (std::uint32_t j = 0; j < 4; ++j) {
      const float* p = tris[g + (j < n ? j : 0)].v0.data();
      a[j] = _mm_sub_ps(_mm_loadu_ps(p), o);      // x0 y0 z0 (x1)
      b[j] = _mm_sub_ps(_mm_loadu_ps(p + 3), o);  // x1 y1 z1 (x2)
      const __m128 q = _mm_loadu_ps(p + 5);       // z1 x2 y2 z2: the last four floats, never past them
      c[j] = _mm_sub_ps(_mm_shuffle_ps(q, q, _MM_SHUFFLE(0, 3, 2, 1)), o);
    }
    // Structure of arrays: axis rows over the four lanes, picked by the ray's permutation.
    _MM_TRANSPOSE4_PS(a[0], a[1], a[2], a[3]);
    _MM_TRANSPOSE4_PS(b[0], b[1], b[2], b[3]);
    _MM_TRANSPOSE4_PS(c[0], c[1], c[2], c[3]);
    const __m128 ax = _mm_sub_ps(a[r.kx], _mm_mul_ps(sx, a[r.kz])), ay = _mm_sub_ps(a[r.ky], _mm_mul_ps(sy, a[r.kz]));
    const __m128 bx = _mm_sub_ps(b[r.kx], _mm_mul_ps(sx, b[r.kz])), by = _mm_sub_ps(b[r.ky], _mm_mul_ps(sy, b[r.kz]));
    const __m128 cx = _mm_sub_ps(c[r.kx], _mm_mul_ps(sx, c[r.kz])), cy = _mm_sub_ps(c[r.ky], _mm_mul_ps(sy, c[r.kz]));
    __m128 e0 = _mm_sub_ps(_mm_mul_ps(cx, by), _mm_mul_ps(cy, bx));
    __m128 e1 = _mm_sub_ps(_mm_mul_ps(ax, cy), _mm_mul_ps(ay, cx));
    __m128 e2 = _mm_sub_ps(_mm_mul_ps(bx, ay), _mm_mul_ps(by, ax));
    const unsigned lanes = (1u << n) - 1u;
    alignas(16) float w[3][4];
    _mm_store_ps(w[0], e0);
    _mm_store_ps(w[1], e1);
    _mm_store_ps(w[2], e2);
    unsigned zeros = static_cast<unsigned>(_mm_movemask_ps(_mm_or_ps(
                         _mm_or_ps(_mm_cmpeq_ps(e0, zero), _mm_cmpeq_ps(e1, zero)), _mm_cmpeq_ps(e2, zero)))) &
                     lanes;
    if (zeros != 0) {  // on an edge in float: the one-triangle test's double fallback
      for (; zeros != 0; zeros &= zeros - 1) {
        const int j = std::countr_zero(zeros);
        const LeafTriangle& t = tris[g + static_cast<std::uint32_t>(j)];
        const EdgeWeights e = edge_weights(r, t.v0, t.v1, t.v2);
        w[0][j] = e.e0;
        w[1][j] = e.e1;
        w[2][j] = e.e2;
      }
      e0 = _mm_load_ps(w[0]);
      e1 = _mm_load_ps(w[1]);
      e2 = _mm_load_ps(w[2]);
    }
    // edges_pass(), lane by lane: not (some negative and some positive), and a non-zero sum.
    const __m128 neg = _mm_or_ps(_mm_or_ps(_mm_cmplt_ps(e0, zero), _mm_cmplt_ps(e1, zero)), _mm_cmplt_ps(e2, zero));
    const __m128 pos = _mm_or_ps(_mm_or_ps(_mm_cmpgt_ps(e0, zero), _mm_cmpgt_ps(e1, zero)), _mm_cmpgt_ps(e2, zero));
    const __m128 det = _mm_add_ps(_mm_add_ps(e0, e1), e2);
    const __m128 pass = _mm_andnot_ps(_mm_and_ps(neg, pos), _mm_cmpneq_ps(det, zero));
    for (unsigned m = static_cast<unsigned>(_mm_movemask_ps(pass)) & lanes; m != 0; m &= m - 1) {
      const int j = std::countr_zero(m);
      const std::uint32_t i = g + static_cast<std::uint32_t>(j);
      if (f(i, EdgeWeights{w[0][j], w[1][j], w[2][j]})) return i;
    }
  }
  return count;
}

}  // namespace detail
#endif

/// Calls f(i, weights) for each triangle i of tris[0, count) whose edge weights pass the sign test
/// (edges_pass()), in ascending i, until f returns true; returns the i it stopped at, or count.
/// The weights are those edge_weights() gives. Two or more triangles are weighed four at a time
/// with SSE, with the same float operations lane by lane; a lane with a zero weight is weighed
/// again by edge_weights() (the double fallback). A single triangle is weighed alone: four lanes
/// for it too cost primary rays (coherent, whose branches the one-triangle test predicts well)
/// about 3 % on the architectural scenes (docs/RESULTS.md, "Any hit").
template <class F>
TRAILBVH_HOT inline std::uint32_t candidate_triangles(const RayData& r, const LeafTriangle* tris, std::uint32_t count,
                                                      F&& f) {
#if defined(TRAILBVH_USE_SSE)
  if (count >= 2) return detail::candidate_triangles_sse(r, tris, count, f);
#endif
  for (std::uint32_t i = 0; i < count; ++i) {
    const LeafTriangle& t = tris[i];
    const EdgeWeights e = edge_weights(r, t.v0, t.v1, t.v2);
    if (edges_pass(e) && f(i, e)) return i;
  }
  return count;
}

}  // namespace trailbvh
