#pragma once
// Distances for point queries.
//
// The restart trail needs a box's key never to exceed the distance of anything inside it, in
// floating point too (docs/TRAILS.md, point 2). point_box_distance_squared and distance_squared use the
// same operations in the same order (with FMA contraction off): for a point inside the box each
// per-axis difference rounds to at least the box's, squares and sums are monotone, so the box's key
// is never larger than the point's distance.
#include <algorithm>
#include <Eigen/Core>

#include "trailbvh/geometry/box.hpp"

namespace trailbvh {

/// Squared Euclidean distance between two points, in float.
inline float distance_squared(const Vec3& a, const Vec3& b) {
  const float dx = a.x() - b.x(), dy = a.y() - b.y(), dz = a.z() - b.z();
  return dx * dx + dy * dy + dz * dz;
}

/// The gap between q and [lo, hi] along one axis: lo - q below the box, q - hi above it, +0
/// inside, written like distance_squared's differences; +inf for an empty slot (lo = +inf,
/// hi = -inf). It is written max(max(lo - q, q - hi), +0) with max(a, b) = a > b ? a : b, which
/// is exactly what one SSE/AVX max instruction computes, so the SIMD tests (wide_box.hpp) get the
/// same float with no compare-and-select: below the box lo - q > 0 > q - hi; above it
/// q - hi > 0 >= lo - q; inside both are <= 0 and the max with +0 gives +0.
TRAILBVH_HOT inline float axis_gap(float q, float lo, float hi) {
  const float a = lo - q, b = q - hi;
  const float m = a > b ? a : b;
  return m > 0.0f ? m : 0.0f;
}

/// Squared distance from q to the box [lo, hi] (0 inside).
TRAILBVH_HOT inline float point_box_distance_squared(const Vec3& q, const Vec3& lo, const Vec3& hi) {
  const float gx = axis_gap(q.x(), lo.x(), hi.x()), gy = axis_gap(q.y(), lo.y(), hi.y()),
              gz = axis_gap(q.z(), lo.z(), hi.z());
  return gx * gx + gy * gy + gz * gz;
}

/// The closest point of a triangle to a query point, computed in double (single precision gets
/// long thin triangles wrong). u and v are the weights of the second and third vertex.
struct TrianglePoint {
  Eigen::Vector3d point;  ///< the closest point
  /// @var u
  /// Barycentric weight of the second vertex.

  /// @var v
  /// Barycentric weight of the third vertex.
  double u, v;
  double distance_squared;  ///< squared distance from the query point to `point`
};

/// The closest point of segment [a, b] to p, in double; u is its parameter along a -> b (0 to 1) and v is 0.
/// A zero-length segment gives a.
inline TrianglePoint closest_point_on_segment(const Eigen::Vector3d& p, const Eigen::Vector3d& a,
                                              const Eigen::Vector3d& b) {
  const Eigen::Vector3d ab = b - a;
  const double len2 = ab.squaredNorm();
  const double t = len2 > 0.0 ? std::clamp((p - a).dot(ab) / len2, 0.0, 1.0) : 0.0;
  const Eigen::Vector3d c = a + t * ab;
  return {c, t, 0.0, (p - c).squaredNorm()};
}

/// Whether closest_point_on_triangle() measures triangle (a, b, c) by its three edges: its edge
/// vectors' cross product is zero in double (a zero-area triangle).
inline bool zero_area(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
  return (b - a).cross(c - a).squaredNorm() == 0.0;
}

/// Ericson's region test (Real-Time Collision Detection, 5.1.5); a zero-area triangle (zero_area())
/// falls back to its three edges.
inline TrianglePoint closest_point_on_triangle(const Eigen::Vector3d& p, const Eigen::Vector3d& a,
                                               const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
  const Eigen::Vector3d ab = b - a, ac = c - a, ap = p - a;
  if (zero_area(a, b, c)) {
    TrianglePoint e0 = closest_point_on_segment(p, a, b);  // u = t
    TrianglePoint e1 = closest_point_on_segment(p, a, c);  // v = t
    TrianglePoint e2 = closest_point_on_segment(p, b, c);  // b -> c: u = 1 - t, v = t
    e1 = {e1.point, 0.0, e1.u, e1.distance_squared};
    e2 = {e2.point, 1.0 - e2.u, e2.u, e2.distance_squared};
    TrianglePoint best = e0;
    if (e1.distance_squared < best.distance_squared) best = e1;
    if (e2.distance_squared < best.distance_squared) best = e2;
    return best;
  }
  // Every region's point is made by one formula from its barycentrics, a + ab u + ac v (a vertex
  // or an edge is the face's formula at those weights), so that block_closest_points() can select
  // the weights alone and make one point a lane: the same bits as here.
  auto make = [&](double u, double v) {
    const Eigen::Vector3d x = a + ab * u + ac * v;
    return TrianglePoint{x, u, v, (p - x).squaredNorm()};
  };
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0.0 && d2 <= 0.0) return make(0.0, 0.0);
  const Eigen::Vector3d bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0.0 && d4 <= d3) return make(1.0, 0.0);
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0) return make(d1 / (d1 - d3), 0.0);
  const Eigen::Vector3d cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0.0 && d5 <= d6) return make(0.0, 1.0);
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0) return make(0.0, d2 / (d2 - d6));
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0) {
    const double w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
    return make(1.0 - w, w);
  }
  const double denom = 1.0 / (va + vb + vc);
  return make(vb * denom, vc * denom);
}

}  // namespace trailbvh
