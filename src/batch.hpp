#pragma once
// Input checks, and running many independent queries on several threads with counters summed
// afterwards (used by the batch calls). Private to the compiled library.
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

/// Throws InvalidInput unless a batch's output has `expected` entries.
inline void check_output_size(std::size_t got, std::size_t expected, const char* what) {
  if (got != expected)
    throw InvalidInput(std::string(what) + ": the output has " + std::to_string(got) + " entries, expected " +
                       std::to_string(expected));
}

/// Throws InvalidInput when traversal t does not run on the index's arity (trail2 on a wide tree),
/// so that a batch fails before it starts, empty or not.
inline void check_traversal(Traversal t, int arity) {
  if (!applies(t, arity))
    throw InvalidInput("traversal '" + to_string(t) + "' (the 2-bit trail) applies to binary trees only, not arity " +
                       std::to_string(arity));
}

/// one(i, stats_of_this_worker, worker) for every i in [0, n) on `threads` threads (worker in
/// [0, resolve_threads(threads)), for per-worker buffers); the stats, when asked for, are summed
/// into *stats. Allocates once per batch (the workers' counters), never per query.
template <class One>
void run_batch(std::size_t n, int threads, TraversalStats* stats, One&& one) {
  std::vector<TraversalStats> per(stats ? static_cast<std::size_t>(resolve_threads(threads)) : 0);
  parallel_for(n, threads, [&](std::size_t b, std::size_t e, int worker) {
    TraversalStats* s = stats ? &per[static_cast<std::size_t>(worker)] : nullptr;
    for (std::size_t i = b; i < e; ++i) one(i, s, worker);
  });
  if (stats)
    for (const auto& s : per) *stats += s;
}

}  // namespace trailbvh::detail
