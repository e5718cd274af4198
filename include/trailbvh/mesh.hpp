#pragma once
/// @file
/// Triangle meshes: vertices and index triples, as the user gives them.
#include <array>
#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "trailbvh/eigen.hpp"
#include "trailbvh/geometry/box.hpp"

namespace trailbvh {

/// A triangle soup or mesh. Triangle i is the i-th entry of `triangles`; every query reports
/// primitives by this index. Degenerate (zero-area) triangles are allowed: they are kept (so the
/// indices stay the caller's) but no ray ever hits them.
struct TriangleMesh {
  std::vector<Vec3> vertices;                           ///< vertex positions
  std::vector<std::array<std::uint32_t, 3>> triangles;  ///< per triangle, its three indices into `vertices`

  /// Number of triangles.
  [[nodiscard]] std::size_t size() const { return triangles.size(); }
  /// Whether there are no triangles.
  [[nodiscard]] bool empty() const { return triangles.empty(); }

  /// Throws InvalidInput naming the first non-finite vertex (used or not), or the first triangle
  /// whose index is out of range.
  void validate() const;

  /// From an Eigen vertex matrix (float or double, V x 3 or 3 x V) and a face matrix (any integer
  /// type, F x 3 or 3 x F), in either storage order or as maps over caller memory; a 3 x 3 matrix
  /// holds one item per row unless its type fixes 3 rows only (items_by_column in eigen.hpp).
  /// Throws InvalidInput for any other shape (naming it) and for a negative face index.
  template <class V, class F>
  static TriangleMesh from_eigen(const Eigen::MatrixBase<V>& vertices, const Eigen::MatrixBase<F>& faces) {
    TriangleMesh m;
    m.vertices = points_from_matrix(vertices, "vertices");
    m.triangles = triangles_from_matrix(faces);
    return m;
  }
};

}  // namespace trailbvh
