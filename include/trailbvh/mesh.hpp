#pragma once
// Triangle meshes: vertices and index triples, as the user gives them.
#include <array>
#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "trailbvh/geometry/box.hpp"

namespace trailbvh {

/// A triangle soup or mesh. Triangle i is the i-th entry of `triangles`; every query reports
/// primitives by this index. Degenerate (zero-area) triangles are allowed: they are kept (so the
/// indices stay the caller's) but no ray ever hits them.
struct TriangleMesh {
  std::vector<Vec3> vertices;
  std::vector<std::array<std::uint32_t, 3>> triangles;

  [[nodiscard]] std::size_t size() const { return triangles.size(); }
  [[nodiscard]] bool empty() const { return triangles.empty(); }

  /// Throws InvalidInput naming the first non-finite vertex (used or not), or the first triangle
  /// whose index is out of range.
  void validate() const;

  /// From an Eigen vertex matrix (one row per vertex) and an index matrix (one row per triangle).
  static TriangleMesh from_eigen(const Eigen::Ref<const Eigen::Matrix<float, Eigen::Dynamic, 3>>& v,
                                 const Eigen::Ref<const Eigen::Matrix<int, Eigen::Dynamic, 3>>& f);
};

}  // namespace trailbvh
