#pragma once
/// @file
/// Reading points (and mesh vertices and faces) from Eigen matrices of either orientation.
#include <array>
#include <cstdint>
#include <limits>
#include <string>
#include <type_traits>
#include <vector>

#include <Eigen/Core>

#include "trailbvh/error.hpp"
#include "trailbvh/geometry/box.hpp"

namespace trailbvh {

/// Whether a matrix holds one item per column (3 x N) rather than one per row (N x 3).
///
/// - A type that fixes 3 columns (`Eigen::Matrix<T, Eigen::Dynamic, 3>`, `Matrix3f`, ...) holds
///   one item per row; a type that fixes 3 rows and not 3 columns (`Eigen::Matrix3Xf`, Eigen's
///   usual column-per-point layout) holds one per column.
/// - A fully dynamic matrix is read by its shape: N x 3 by rows, 3 x N by columns; a 3 x 3 one
///   holds three items, one per row (numpy's and scipy's convention).
/// - Any other shape throws InvalidInput naming it; `what` names the argument ("points").
/// Storage order (row- or column-major) and maps over caller memory make no difference.
template <class Derived>
bool items_by_column(const Eigen::MatrixBase<Derived>& m, const char* what) {
  if constexpr (Derived::ColsAtCompileTime == 3) {
    return false;
  } else if constexpr (Derived::RowsAtCompileTime == 3) {
    return true;
  } else {
    if (m.cols() == 3) return false;
    if (m.rows() == 3) return true;
    throw InvalidInput(std::string(what) + " must be an N x 3 or a 3 x N matrix (got " + std::to_string(m.rows()) +
                       " x " + std::to_string(m.cols()) + ")");
  }
}

/// The points of an N x 3 or 3 x N matrix of float or double (see items_by_column), as float.
/// Non-finite values are passed on: the index that reads them names the first.
template <class Derived>
std::vector<Vec3> points_from_matrix(const Eigen::MatrixBase<Derived>& m, const char* what = "points") {
  using Scalar = typename Derived::Scalar;
  static_assert(std::is_floating_point_v<Scalar>, "points must be a float or double matrix");
  const bool by_column = items_by_column(m, what);
  const Eigen::Index n = by_column ? m.cols() : m.rows();
  std::vector<Vec3> p(static_cast<std::size_t>(n));
  for (Eigen::Index i = 0; i < n; ++i) {
    for (Eigen::Index a = 0; a < 3; ++a)
      p[static_cast<std::size_t>(i)][a] = static_cast<float>(by_column ? m(a, i) : m(i, a));
  }
  return p;
}

/// The index triples of an F x 3 or 3 x F integer matrix (see items_by_column). A negative index,
/// or one above 2^32 - 1, throws InvalidInput naming the triangle.
template <class Derived>
std::vector<std::array<std::uint32_t, 3>> triangles_from_matrix(const Eigen::MatrixBase<Derived>& m) {
  using Scalar = typename Derived::Scalar;
  static_assert(std::is_integral_v<Scalar>, "faces must be an integer matrix");
  const bool by_column = items_by_column(m, "faces");
  const Eigen::Index n = by_column ? m.cols() : m.rows();
  std::vector<std::array<std::uint32_t, 3>> t(static_cast<std::size_t>(n));
  for (Eigen::Index i = 0; i < n; ++i) {
    for (Eigen::Index a = 0; a < 3; ++a) {
      const Scalar v = by_column ? m(a, i) : m(i, a);
      if constexpr (std::is_signed_v<Scalar>) {
        if (v < 0) throw InvalidInput("mesh triangle " + std::to_string(i) + " has a negative vertex index");
      }
      if (static_cast<std::uint64_t>(v) > std::numeric_limits<std::uint32_t>::max())
        throw InvalidInput("mesh triangle " + std::to_string(i) + " has a vertex index above 2^32 - 1");
      t[static_cast<std::size_t>(i)][static_cast<std::size_t>(a)] = static_cast<std::uint32_t>(v);
    }
  }
  return t;
}

}  // namespace trailbvh
