// MeshBvh::closest_point_batch, apart from the single queries in mesh.cpp and the other batches: each
// query's batch instantiates its own traversals (every policy x arity), so the files compile side
// by side (a build on 8 cores takes the longest of them, not their sum).
#include <vector>

#include "batch.hpp"
#include "dispatch.hpp"
#include "trailbvh/mesh_bvh.hpp"

namespace trailbvh {

// Every batch runs interleaved (detail::run_batch): each thread keeps options.interleave queries
// in flight.
void MeshBvh::closest_point_batch(std::span<const Vec3> queries, std::span<ClosestPoint> out,
                                  const ClosestPointOptions& o) const {
  detail::check_output_size(out.size(), queries.size(), "closest_point_batch");
  detail::check_max_distance(o.max_distance);
  const int g = detail::resolve_interleave(o.interleave, memory_bytes());
  detail::check_query_points(queries);
  detail::run_batch(
      trees_, o.traversal, queries.size(), o.threads, g, o.stats,
      [&](std::size_t i, std::size_t) { return closest_point_visitor(queries[i], o.max_distance); },
      [&](std::size_t i, std::size_t, const ClosestPointVisitor& v) { out[i] = v.result(); });
}

std::vector<ClosestPoint> MeshBvh::closest_point_batch(std::span<const Vec3> queries,
                                                       const ClosestPointOptions& o) const {
  std::vector<ClosestPoint> out(queries.size());
  closest_point_batch(queries, out, o);
  return out;
}

}  // namespace trailbvh
