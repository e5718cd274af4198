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
inline std::optional<TriangleHit> intersect_triangle(const RayData& r, const Vec3& v0, const Vec3& v1, const Vec3& v2,
                                                     float tmax) {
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
  const float az = r.sz * a[r.kz], bz = r.sz * b[r.kz], cz = r.sz * c[r.kz];
  const float tscaled = e0 * az + e1 * bz + e2 * cz;
  const float inv_det = 1.0f / det;
  const float t = tscaled * inv_det;
  if (!(t >= r.tmin && t <= tmax)) return std::nullopt;
  return TriangleHit{t, e1 * inv_det, e2 * inv_det};
}

}  // namespace trailbvh
