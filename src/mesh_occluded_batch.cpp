// MeshBvh::occluded_batch, apart from the single queries in mesh.cpp and the other batches: each
// query's batch instantiates its own traversals (every policy x arity), so the files compile side
// by side (a build on 8 cores takes the longest of them, not their sum).
#include <vector>

#include "batch.hpp"
#include "dispatch.hpp"
#include "trailbvh/mesh_bvh.hpp"

namespace trailbvh {

// Rays are checked when constructed, so the ray batches check only their output. Every batch
// runs interleaved (detail::run_batch): each thread keeps options.interleave queries in flight.
void MeshBvh::occluded_batch(std::span<const Ray> rays, std::span<std::uint8_t> out, const RayOptions& o) const {
  detail::check_output_size(out.size(), rays.size(), "occluded_batch");
  const int g = detail::resolve_interleave(o.interleave, memory_bytes(), /*rays=*/true);
  detail::run_batch(
      trees_, o.traversal, rays.size(), o.threads, g, o.stats,
      [&](std::size_t i, std::size_t) { return any_hit_visitor(rays[i]); },
      [&](std::size_t i, std::size_t, const AnyHitVisitor& v) { out[i] = static_cast<std::uint8_t>(v.found()); });
}

std::vector<std::uint8_t> MeshBvh::occluded_batch(std::span<const Ray> rays, const RayOptions& o) const {
  std::vector<std::uint8_t> out(rays.size());
  occluded_batch(rays, out, o);
  return out;
}

}  // namespace trailbvh
