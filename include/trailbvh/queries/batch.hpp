#pragma once
// Running many independent queries on several threads, with counters summed afterwards.
#include <cmath>
#include <span>
#include <sstream>
#include <string>
#include <vector>

#include "trailbvh/error.hpp"
#include "trailbvh/geometry/box.hpp"
#include "trailbvh/parallel.hpp"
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

/// results[i] = one(queries[i], stats_of_this_worker) on `threads` threads; the stats, when
/// asked for, are summed into *stats.
template <class Result, class Query, class One>
std::vector<Result> run_batch(std::span<const Query> queries, int threads, TraversalStats* stats,
                              One&& one) {
  std::vector<Result> results(queries.size());
  std::vector<TraversalStats> per(static_cast<std::size_t>(resolve_threads(threads)));
  parallel_for(queries.size(), threads, [&](std::size_t b, std::size_t e, int worker) {
    TraversalStats* s = stats ? &per[static_cast<std::size_t>(worker)] : nullptr;
    for (std::size_t i = b; i < e; ++i) results[i] = one(queries[i], s);
  });
  if (stats)
    for (const auto& s : per) *stats += s;
  return results;
}

}  // namespace trailbvh::detail
