#pragma once
// Input checks of the query calls. Private to the compiled library.
#include <cmath>
#include <span>
#include <sstream>
#include <string>
#include <vector>

#include "trailbvh/error.hpp"
#include "trailbvh/geometry/box.hpp"
#include "trailbvh/parallel.hpp"
#include "trailbvh/traversal/select.hpp"
#include "trailbvh/traversal/stats.hpp"

namespace trailbvh::detail {

/// Throws InvalidInput saying that q, named by `what` ("query 12"), is not finite.
[[noreturn]] inline void throw_not_finite(const Vec3& q, const std::string& what) {
  std::ostringstream s;
  s << what << " is not finite (" << q.x() << ", " << q.y() << ", " << q.z() << ")";
  throw InvalidInput(s.str());
}

/// Throws InvalidInput unless q is finite (the name is only made into a string on error).
inline void check_query_point(const Vec3& q, const char* what) {
  if (!q.allFinite()) throw_not_finite(q, what);
}

/// Throws InvalidInput naming the first non-finite point of `points`, called `what` ("query").
inline void check_query_points(std::span<const Vec3> points, const char* what = "query") {
  for (std::size_t i = 0; i < points.size(); ++i)
    if (!points[i].allFinite()) throw_not_finite(points[i], std::string(what) + " " + std::to_string(i));
}

/// Throws InvalidInput unless a closest-point query's max_distance is >= 0.
inline void check_max_distance(double d) {
  if (std::isnan(d) || d < 0.0)
    throw InvalidInput("closest point: max_distance must be >= 0 (got " + std::to_string(d) + ")");
}

/// Throws InvalidInput unless a batch's output has `expected` entries.
inline void check_output_size(std::size_t got, std::size_t expected, const char* what) {
  if (got != expected)
    throw InvalidInput(std::string(what) + ": the output has " + std::to_string(got) + " entries, expected " +
                       std::to_string(expected));
}

}  // namespace trailbvh::detail
