#pragma once
// Watertight ray/triangle intersection (Woop, Benthin and Wald, JCGT 2013).
//
// Edge behaviour: a ray through an edge or a vertex shared by two or more triangles hits at least
// one of them, never none (the test is watertight). A ray exactly on a shared edge reports a hit on
// every triangle sharing it, at the same t; the closest-hit query then keeps the lowest primitive
// index, so the answer is deterministic. Both faces hit (no back-face culling). Degenerate
// (zero-area) triangles are never hit. A ray lying in the triangle's plane does not hit it.
#include <cmath>
#include <optional>

#include "trailbvh/geometry/ray.hpp"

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

/// The hit of ray r on triangle (v0, v1, v2) with t in [r.tmin, tmax], if any.
TRAILBVH_HOT inline std::optional<TriangleHit> intersect_triangle(const RayData& r, const Vec3& v0, const Vec3& v1,
                                                                  const Vec3& v2, float tmax) {
  const Vec3 a = v0 - r.origin, b = v1 - r.origin, c = v2 - r.origin;
  const float ax = a[r.kx] - r.sx * a[r.kz], ay = a[r.ky] - r.sy * a[r.kz];
  const float bx = b[r.kx] - r.sx * b[r.kz], by = b[r.ky] - r.sy * b[r.kz];
  const float cx = c[r.kx] - r.sx * c[r.kz], cy = c[r.ky] - r.sy * c[r.kz];
  float e0 = cx * by - cy * bx;  // weight of v0
  float e1 = ax * cy - ay * cx;  // weight of v1
  float e2 = bx * ay - by * ax;  // weight of v2
  if (e0 == 0.0f || e1 == 0.0f || e2 == 0.0f) {
    // On an edge in float: decide in double so that neighbours agree (the paper's fallback).
    e0 = static_cast<float>(double(cx) * double(by) - double(cy) * double(bx));
    e1 = static_cast<float>(double(ax) * double(cy) - double(ay) * double(cx));
    e2 = static_cast<float>(double(bx) * double(ay) - double(by) * double(ax));
  }
  if ((e0 < 0.0f || e1 < 0.0f || e2 < 0.0f) && (e0 > 0.0f || e1 > 0.0f || e2 > 0.0f)) return std::nullopt;
  const float det = e0 + e1 + e2;
  if (det == 0.0f) return std::nullopt;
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
  return TriangleHit{t, e1 * inv_det, e2 * inv_det};
}

}  // namespace trailbvh
