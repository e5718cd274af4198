#include <cmath>
#include <type_traits>
#include <vector>

#include "batch.hpp"
#include "dispatch.hpp"
#include "trailbvh/error.hpp"
#include "trailbvh/mesh_bvh.hpp"

namespace trailbvh {

MeshBvh::MeshBvh(const TriangleMesh& mesh, const BuildOptions& options) : triangles_(mesh.size()) {
  check_primitive_count(mesh.size(), "triangles");
  mesh.validate();
  Trees::check(options);
  // Each triangle's area, from which the wide tree's children are ordered for any-hit queries
  // (BuildOptions::occlusion_order).
  std::vector<float> area;
  if (options.occlusion_order && options.arity > 2) {
    area.resize(mesh.size());
    for (std::size_t i = 0; i < mesh.size(); ++i) {
      const auto& t = mesh.triangles[i];
      const Eigen::Vector3d a = mesh.vertices[t[0]].cast<double>(), b = mesh.vertices[t[1]].cast<double>(),
                            c = mesh.vertices[t[2]].cast<double>();
      area[i] = static_cast<float>(0.5 * (b - a).cross(c - a).norm());
    }
  }
  trees_ = Trees(build_triangle_bvh(mesh.vertices, mesh.triangles, options), options, area);
  references_ = bvh().prim_index.size();
  // Leaves of up to four triangles each in one TriangleBlock (docs/RESULTS.md, "Triangles four
  // to a block": 1.05-1.2x on rays against triangles stored one after another).
  trees_.pack_leaves(4);
  // One copy of each triangle per leaf position: with spatial splits a triangle has several. The
  // gaps between packed leaves repeat a neighbour (prim_index does), so every lane is a finite
  // triangle, though no query reads a gap.
  const auto& order = bvh().prim_index;
  blocks_.resize(order.size() / 4);
  zero_areas_ = false;
  for (std::size_t i = 0; i < order.size(); ++i) {
    const auto& t = mesh.triangles[order[i]];
    const Vec3 &a = mesh.vertices[t[0]], &b = mesh.vertices[t[1]], &c = mesh.vertices[t[2]];
    blocks_[i / 4].set(static_cast<int>(i % 4), LeafTriangle{a, b, c});
    // A mesh without zero-area triangles saves each closest-point block that test.
    zero_areas_ = zero_areas_ || zero_area(a.cast<double>(), b.cast<double>(), c.cast<double>());
  }
}

void MeshBvh::check_closest_point(const Vec3& q, const ClosestPointOptions& o) {
  detail::check_query_point(q, "closest-point query");
  detail::check_max_distance(o.max_distance);
}

// RayOptions::incoherent goes into the visitor as a constant: only the traversal that can take
// children in octant order (8-wide, full stack) is compiled twice, with it on and off, and every
// other traversal once, with it off. Read from the visitor at each node instead, the flag kept
// both descents in the loop, and 8-wide camera rays took 1.02-1.09x the time they take now
// (docs/RESULTS.md, "The single-ray call").
Hit MeshBvh::intersect(const Ray& ray, const RayOptions& o) const {
  return detail::dispatch(trees_, o.traversal, o.stats, [&](const auto& tree, auto& p, auto& obs) TRAILBVH_HOT_LAMBDA {
    using Tree = std::remove_cvref_t<decltype(tree)>;
    using Policy = std::remove_cvref_t<decltype(p)>;
    using Observer = std::remove_cvref_t<decltype(obs)>;
    if constexpr (detail::kOctantDescent<Tree, ClosestHitVisitor, Policy, Observer>)
      if (o.incoherent) return intersect_on<true>(tree, ray, p, obs);
    return intersect_on<false>(tree, ray, p, obs);
  });
}

bool MeshBvh::occluded(const Ray& ray, const RayOptions& o) const {
  return detail::dispatch(trees_, o.traversal, o.stats, [&](const auto& tree, auto& p, auto& obs) TRAILBVH_HOT_LAMBDA {
    return occluded_on(tree, ray, p, obs);
  });
}

ClosestPoint MeshBvh::closest_point(const Vec3& q, const ClosestPointOptions& o) const {
  check_closest_point(q, o);
  return detail::dispatch(trees_, o.traversal, o.stats, [&](const auto& tree, auto& p, auto& obs) TRAILBVH_HOT_LAMBDA {
    return closest_point_on(tree, q, o, p, obs);
  });
}

}  // namespace trailbvh
