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
// triangles, stored four to a TriangleBlock, have their edge weights computed a block at a time
// (SSE, candidate_triangles()), lane by lane the same floats as the one-triangle test, so only
// the few triangles whose weights pass the sign test go on to the plane.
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

/// A triangle by its three vertices: what block_triangle() returns.
struct LeafTriangle {
  Vec3 v0,  ///< first vertex
      v1,   ///< second vertex
      v2;   ///< third vertex
};

/// Four triangles structure-of-arrays, as the traversal reads them: v[vertex][axis][lane], each
/// row of four lanes 16-byte aligned (144 bytes a block). A mesh index stores its leaf positions
/// in blocks: position i is lane i % 4 of block i / 4, and its leaves are laid out so that a leaf
/// of at most four triangles lies in one block (pack_leaves()). The triangles of a leaf are then
/// weighed in one go (candidate_triangles()), without the transposes and per-lane loads that
/// triangles stored one after another need.
struct alignas(16) TriangleBlock {
  float v[3][3][4];  ///< v[vertex][axis][lane]

  /// The triangle in lane `lane` (0 to 3).
  [[nodiscard]] LeafTriangle triangle(int lane) const {
    return {Vec3(v[0][0][lane], v[0][1][lane], v[0][2][lane]), Vec3(v[1][0][lane], v[1][1][lane], v[1][2][lane]),
            Vec3(v[2][0][lane], v[2][1][lane], v[2][2][lane])};
  }
  /// Sets lane `lane` (0 to 3) to triangle t.
  void set(int lane, const LeafTriangle& t) {
    const Vec3* p[3] = {&t.v0, &t.v1, &t.v2};
    for (int k = 0; k < 3; ++k)
      for (int a = 0; a < 3; ++a) v[k][a][lane] = (*p[k])[a];
  }
};
static_assert(sizeof(TriangleBlock) == 144, "three vertices by three axes by four lanes");

/// The lanes of block b that hold leaf positions [first, end) (b * 4 < end): a mask of 4 bits.
inline unsigned block_lanes(std::uint32_t b, std::uint32_t first, std::uint32_t end) {
  const std::uint32_t base = b * 4u;
  const std::uint32_t lo = first > base ? first - base : 0u, hi = end - base < 4u ? end - base : 4u;
  return (0xfu >> (4u - hi)) & (0xfu << lo);
}

/// The triangle at leaf position i of `blocks` (lane i % 4 of block i / 4).
[[nodiscard]] inline LeafTriangle block_triangle(const TriangleBlock* blocks, std::uint32_t i) {
  return blocks[i >> 2].triangle(static_cast<int>(i & 3u));
}

#if defined(TRAILBVH_USE_SSE)
namespace detail {

// candidate_triangles() with SSE: each block's lanes at once, the same float operations as
// edge_weights() lane by lane (a = v - origin per axis, then the shear), rows picked by the
// ray's axis permutation straight from the block.
template <class F>
TRAILBVH_HOT inline std::uint32_t candidate_triangles_sse(const RayData& r, const TriangleBlock* blocks,
                                                          std::uint32_t first, std::uint32_t count, F&& f) {
  const __m128 ox = _mm_set1_ps(r.origin[r.kx]), oy = _mm_set1_ps(r.origin[r.ky]), oz = _mm_set1_ps(r.origin[r.kz]);
  const __m128 sx = _mm_set1_ps(r.sx), sy = _mm_set1_ps(r.sy), zero = _mm_setzero_ps();
  const std::uint32_t end = first + count;
  for (std::uint32_t b = first >> 2; b <= (end - 1) >> 2; ++b) {
    const TriangleBlock& t = blocks[b];
    const unsigned lanes = block_lanes(b, first, end);
    const __m128 az = _mm_sub_ps(_mm_load_ps(t.v[0][r.kz]), oz), bz = _mm_sub_ps(_mm_load_ps(t.v[1][r.kz]), oz),
                 cz = _mm_sub_ps(_mm_load_ps(t.v[2][r.kz]), oz);
    const __m128 ax = _mm_sub_ps(_mm_sub_ps(_mm_load_ps(t.v[0][r.kx]), ox), _mm_mul_ps(sx, az));
    const __m128 ay = _mm_sub_ps(_mm_sub_ps(_mm_load_ps(t.v[0][r.ky]), oy), _mm_mul_ps(sy, az));
    const __m128 bx = _mm_sub_ps(_mm_sub_ps(_mm_load_ps(t.v[1][r.kx]), ox), _mm_mul_ps(sx, bz));
    const __m128 by = _mm_sub_ps(_mm_sub_ps(_mm_load_ps(t.v[1][r.ky]), oy), _mm_mul_ps(sy, bz));
    const __m128 cx = _mm_sub_ps(_mm_sub_ps(_mm_load_ps(t.v[2][r.kx]), ox), _mm_mul_ps(sx, cz));
    const __m128 cy = _mm_sub_ps(_mm_sub_ps(_mm_load_ps(t.v[2][r.ky]), oy), _mm_mul_ps(sy, cz));
    __m128 e0 = _mm_sub_ps(_mm_mul_ps(cx, by), _mm_mul_ps(cy, bx));
    __m128 e1 = _mm_sub_ps(_mm_mul_ps(ax, cy), _mm_mul_ps(ay, cx));
    __m128 e2 = _mm_sub_ps(_mm_mul_ps(bx, ay), _mm_mul_ps(by, ax));
    alignas(16) float w[3][4];
    unsigned zeros = static_cast<unsigned>(_mm_movemask_ps(_mm_or_ps(
                         _mm_or_ps(_mm_cmpeq_ps(e0, zero), _mm_cmpeq_ps(e1, zero)), _mm_cmpeq_ps(e2, zero)))) &
                     lanes;
    if (zeros != 0) [[unlikely]] {  // on an edge in float: the one-triangle test's double fallback
      _mm_store_ps(w[0], e0);
      _mm_store_ps(w[1], e1);
      _mm_store_ps(w[2], e2);
      for (; zeros != 0; zeros &= zeros - 1) {
        const int j = std::countr_zero(zeros);
        const LeafTriangle tri = t.triangle(j);
        const EdgeWeights e = edge_weights(r, tri.v0, tri.v1, tri.v2);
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
    unsigned m = static_cast<unsigned>(_mm_movemask_ps(pass)) & lanes;
    if (m == 0) continue;
    _mm_store_ps(w[0], e0);
    _mm_store_ps(w[1], e1);
    _mm_store_ps(w[2], e2);
    for (; m != 0; m &= m - 1) {
      const int j = std::countr_zero(m);
      const std::uint32_t i = b * 4u + static_cast<std::uint32_t>(j) - first;
      if (f(i, EdgeWeights{w[0][j], w[1][j], w[2][j]})) return i;
    }
  }
  return count;
}

}  // namespace detail
#endif

/// Calls f(i, weights) for each triangle at leaf position first + i, for i in [0, count), whose
/// edge weights pass the sign test (edges_pass()), in ascending i, until f returns true; returns
/// the i it stopped at, or count. The weights are those edge_weights() gives. With SSE a block's
/// lanes are weighed at once, with the same float operations lane by lane; a lane with a zero
/// weight is weighed again by edge_weights() (the double fallback). Any range works; one that
/// lies in one block (every leaf of up to four triangles, after pack_leaves()) takes one pass.
template <class F>
TRAILBVH_HOT inline std::uint32_t candidate_triangles(const RayData& r, const TriangleBlock* blocks,
                                                      std::uint32_t first, std::uint32_t count, F&& f) {
  if (count == 0) return 0;
#if defined(TRAILBVH_USE_SSE)
  return detail::candidate_triangles_sse(r, blocks, first, count, f);
#else
  for (std::uint32_t i = 0; i < count; ++i) {
    const LeafTriangle t = block_triangle(blocks, first + i);
    const EdgeWeights e = edge_weights(r, t.v0, t.v1, t.v2);
    if (edges_pass(e) && f(i, e)) return i;
  }
  return count;
#endif
}

}  // namespace trailbvh
