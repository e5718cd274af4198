#pragma once
// Axis-aligned boxes over Eigen vectors.
#include <Eigen/Core>
#include <Eigen/Geometry>  // cross products
#include <limits>

namespace trailbvh {

using Vec3 = Eigen::Vector3f;

/// An axis-aligned box. Default-constructed it is empty (min = +inf, max = -inf), so extending it
/// by anything gives that thing's bounds.
struct Box {
  Vec3 min = Vec3::Constant(std::numeric_limits<float>::infinity());
  Vec3 max = Vec3::Constant(-std::numeric_limits<float>::infinity());

  Box() = default;
  Box(const Vec3& lo, const Vec3& hi) : min(lo), max(hi) {}

  void extend(const Vec3& p) {
    min = min.cwiseMin(p);
    max = max.cwiseMax(p);
  }
  void extend(const Box& b) {
    min = min.cwiseMin(b.min);
    max = max.cwiseMax(b.max);
  }
  [[nodiscard]] bool empty() const { return (min.array() > max.array()).any(); }
  [[nodiscard]] Vec3 extent() const { return max - min; }
  [[nodiscard]] Vec3 center() const { return 0.5f * (min + max); }
  /// Half the surface area: what the SAH compares. 0 for an empty box.
  [[nodiscard]] float half_area() const {
    if (empty()) return 0.0f;
    const Vec3 e = extent();
    return e.x() * e.y() + e.y() * e.z() + e.z() * e.x();
  }
  [[nodiscard]] int largest_axis() const {
    const Vec3 e = extent();
    return e.x() >= e.y() ? (e.x() >= e.z() ? 0 : 2) : (e.y() >= e.z() ? 1 : 2);
  }
};

}  // namespace trailbvh
