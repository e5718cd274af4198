// MeshBvh::intersect_batch, apart from the single queries in mesh.cpp and the other batches: each
// query's batch instantiates its own traversals (every policy x arity), so the files compile side
// by side (a build on 8 cores takes the longest of them, not their sum).
#include <vector>

#include "batch.hpp"
#include "dispatch.hpp"
#include "trailbvh/mesh_bvh.hpp"

namespace trailbvh {

// Rays are checked when constructed, so the ray batches check only their output. Every batch
// runs interleaved (detail::run_batch): each thread keeps options.interleave queries in flight.
void MeshBvh::intersect_batch(std::span<const Ray> rays, std::span<Hit> out, const RayOptions& o) const {
  detail::check_output_size(out.size(), rays.size(), "intersect_batch");
  const int g = detail::resolve_interleave(o.interleave, memory_bytes(), /*rays=*/true);
  detail::run_batch(
      trees_, o.traversal, rays.size(), o.threads, g, o.stats,
      [&](std::size_t i, std::size_t) { return hit_visitor(rays[i], o.incoherent); },
      [&](std::size_t i, std::size_t, const ClosestHitVisitor& v) { out[i] = v.hit(); });
}

std::vector<Hit> MeshBvh::intersect_batch(std::span<const Ray> rays, const RayOptions& o) const {
  std::vector<Hit> out(rays.size());
  intersect_batch(rays, out, o);
  return out;
}

}  // namespace trailbvh
