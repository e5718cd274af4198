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
#include <cstring>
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

/// The closest points of a query on the four triangles of a block, lane by lane
/// (block_closest_points()): what closest_point_on_triangle() returns for each, structure-of-arrays.
struct alignas(32) BlockPoints {
  double distance_squared[4];  ///< squared distance from the query to each lane's closest point
  double x[4],                 ///< the closest points' x
      y[4],                    ///< the closest points' y
      z[4];                    ///< the closest points' z
  double u[4],                 ///< barycentric weight of each triangle's second vertex
      v[4];                    ///< barycentric weight of each triangle's third vertex
};

// Where block_closest_points() measures four lanes at once: AVX, with GCC or Clang (vector types).
#if defined(TRAILBVH_USE_AVX) && defined(__GNUC__)
#define TRAILBVH_BLOCK_CLOSEST_POINTS 1
#endif

#if defined(TRAILBVH_BLOCK_CLOSEST_POINTS)
namespace detail {

// block_closest_points() with AVX: the four lanes in one vector of doubles (GCC / Clang vector
// types). Every region of Ericson's test is computed in every lane and the first that holds is
// selected, in closest_point_on_triangle()'s order and with its operations (one division a lane,
// of the winning region's quotient), so each lane's value is that function's, bit for bit.
// Returns the lanes whose triangle has zero area, which that function measures by its edges
// (none tested, 0, when `zero_areas` is false: the caller knows there are none).
using Double4 = double __attribute__((vector_size(32)));
using Mask4 = long long __attribute__((vector_size(32)));

TRAILBVH_HOT inline unsigned block_points_lanes(const Eigen::Vector3d& p, const TriangleBlock& t, BlockPoints& out,
                                                bool zero_areas) {
  // One vcvtps2pd a row: GCC 12 lowered __builtin_convertvector() of a four-float vector to two
  // halves through the stack (about 45 instructions a block against 9; docs/RESULTS.md).
  Double4 v[3][3];
  for (int k = 0; k < 3; ++k)
    for (int a = 0; a < 3; ++a) v[k][a] = reinterpret_cast<Double4>(_mm256_cvtps_pd(_mm_load_ps(t.v[k][a])));
  const Double4 zero = {}, one = zero + 1.0;
  const Double4 px = p.x() + zero, py = p.y() + zero, pz = p.z() + zero;
  const Double4 abx = v[1][0] - v[0][0], aby = v[1][1] - v[0][1], abz = v[1][2] - v[0][2];
  const Double4 acx = v[2][0] - v[0][0], acy = v[2][1] - v[0][1], acz = v[2][2] - v[0][2];
  const Double4 apx = px - v[0][0], apy = py - v[0][1], apz = pz - v[0][2];
  // The zero-area lanes, by zero_area()'s test (about 17 instructions a block): only where the
  // caller says the blocks may hold one.
  unsigned flat = 0;
  if (zero_areas) {
    const Double4 nx = aby * acz - abz * acy, ny = abz * acx - abx * acz, nz = abx * acy - aby * acx;
    const Mask4 zero_lanes = (nx * nx + ny * ny) + nz * nz == 0.0;
    flat = static_cast<unsigned>(_mm256_movemask_pd(reinterpret_cast<__m256d>(zero_lanes)));  // a lane's sign bit
  }
  const Double4 d1 = (abx * apx + aby * apy) + abz * apz, d2 = (acx * apx + acy * apy) + acz * apz;
  const Double4 bpx = px - v[1][0], bpy = py - v[1][1], bpz = pz - v[1][2];
  const Double4 d3 = (abx * bpx + aby * bpy) + abz * bpz, d4 = (acx * bpx + acy * bpy) + acz * bpz;
  const Double4 vc = d1 * d4 - d3 * d2;
  const Double4 cpx = px - v[2][0], cpy = py - v[2][1], cpz = pz - v[2][2];
  const Double4 d5 = (abx * cpx + aby * cpy) + abz * cpz, d6 = (acx * cpx + acy * cpy) + acz * cpz;
  const Double4 vb = d5 * d2 - d1 * d6;
  const Double4 va = d3 * d6 - d5 * d4;
  const Double4 e = d4 - d3, f = d5 - d6;
  const Mask4 r1 = (d1 <= 0.0) & (d2 <= 0.0), r2 = (d3 >= 0.0) & (d4 <= d3),
              r3 = (vc <= 0.0) & (d1 >= 0.0) & (d3 <= 0.0);
  const Mask4 r4 = (d6 >= 0.0) & (d5 <= d6), r5 = (vb <= 0.0) & (d2 >= 0.0) & (d6 <= 0.0);
  const Mask4 r6 = (va <= 0.0) & (e >= 0.0) & (f >= 0.0);
  // One division a lane, of the region that wins: an edge's parameter, or the face's reciprocal
  // (the first region to hold wins, so the selects go from the last to the first).
  Double4 num = one, den = (va + vb) + vc;
  num = r6 ? e : num;
  den = r6 ? e + f : den;
  num = r5 ? d2 : num;
  den = r5 ? d2 - d6 : den;
  num = r3 ? d1 : num;
  den = r3 ? d1 - d3 : den;
  const Double4 q = num / den;
  // The barycentrics: the face's, then each region's where it holds, from the last region to the
  // first, so the first to hold wins; then one point from them, as closest_point_on_triangle()
  // makes every region's.
  Double4 u = vb * q, w = vc * q;
  auto take = [&](Mask4 r, Double4 ru, Double4 rw) {
    u = r ? ru : u;
    w = r ? rw : w;
  };
  take(r6, one - q, q);
  take(r5, zero, q);
  take(r4, zero, one);
  take(r3, q, zero);
  take(r2, one, zero);
  take(r1, zero, zero);
  const Double4 x = (v[0][0] + abx * u) + acx * w, y = (v[0][1] + aby * u) + acy * w, z = (v[0][2] + abz * u) + acz * w;
  const Double4 dx = px - x, dy = py - y, dz = pz - z;
  const Double4 d = (dx * dx + dy * dy) + dz * dz;
  std::memcpy(out.distance_squared, &d, sizeof(d));
  std::memcpy(out.x, &x, sizeof(x));
  std::memcpy(out.y, &y, sizeof(y));
  std::memcpy(out.z, &z, sizeof(z));
  std::memcpy(out.u, &u, sizeof(u));
  std::memcpy(out.v, &w, sizeof(w));
  return flat;
}

}  // namespace detail
#endif

/// Whether block_closest_points() measures a block's four lanes at once in this build (AVX, with
/// GCC or Clang), and the closest-point visitor therefore measures triangles a block at a time.
#if defined(TRAILBVH_BLOCK_CLOSEST_POINTS)
inline constexpr bool kBlockClosestPoints = true;
#else
inline constexpr bool kBlockClosestPoints = false;
#endif

/// The closest points of p on the triangles of block t in the lanes of mask `lanes` (bit l: lane
/// l), into `out`: equal, bit for bit, to closest_point_on_triangle(p, ...) of each lane's
/// triangle in double (what the closest-point visitor ranks triangles by). With AVX all four
/// lanes are measured together, without the region test's branches (a lane whose triangle has
/// zero area is measured by that function); otherwise each lane in `lanes` is measured by that
/// function. (Two SSE2 lanes of doubles, which have no blend instruction, ran 0.6-1.1x as fast as
/// that function's branches: docs/RESULTS.md, "Closest points four at once".) `zero_areas` false
/// promises that no lane in `lanes` has zero area (zero_area()), and skips that test; the answers
/// are the same.
TRAILBVH_HOT inline void block_closest_points(const Eigen::Vector3d& p, const TriangleBlock& t, unsigned lanes,
                                              BlockPoints& out, [[maybe_unused]] bool zero_areas = true) {
  auto one_lane = [&](int l) {
    const LeafTriangle tri = t.triangle(l);
    const TrianglePoint c =
        closest_point_on_triangle(p, tri.v0.cast<double>(), tri.v1.cast<double>(), tri.v2.cast<double>());
    out.distance_squared[l] = c.distance_squared;
    out.x[l] = c.point.x();
    out.y[l] = c.point.y();
    out.z[l] = c.point.z();
    out.u[l] = c.u;
    out.v[l] = c.v;
  };
#if defined(TRAILBVH_BLOCK_CLOSEST_POINTS)
  for (unsigned flat = detail::block_points_lanes(p, t, out, zero_areas) & lanes; flat != 0; flat &= flat - 1)
    one_lane(std::countr_zero(flat));
#else
  for (; lanes != 0; lanes &= lanes - 1) one_lane(std::countr_zero(lanes));
#endif
}

}  // namespace trailbvh
