#pragma once
// Ray casting on a triangle mesh: the BVH, the triangles in leaf order, and the queries.
#include <cstdint>
#include <vector>

#include "trailbvh/bvh/build.hpp"
#include "trailbvh/mesh.hpp"
#include "trailbvh/queries/ray_queries.hpp"
#include "trailbvh/traversal/engine.hpp"
#include "trailbvh/traversal/select.hpp"

namespace trailbvh {

/// A BVH over a triangle mesh. The triangles are copied into leaf order, so the mesh need not
/// outlive it. Building validates the mesh (InvalidInput names the first non-finite vertex); an
/// empty mesh builds an empty tree that every ray misses.
class MeshBvh {
 public:
  MeshBvh() = default;
  explicit MeshBvh(const TriangleMesh& mesh, const BuildOptions& options = {});

  [[nodiscard]] const Bvh& bvh() const { return bvh_; }
  [[nodiscard]] std::size_t size() const { return tris_.size(); }

  /// Closest hit under the chosen traversal. Stats, when given, are added to.
  [[nodiscard]] Hit intersect(const Ray& ray, Traversal traversal = Traversal::trail,
                              TraversalStats* stats = nullptr) const {
    return with_policy<2>(traversal, [&](auto policy) { return dispatch_intersect(ray, policy, stats); });
  }
  /// Any hit in [tmin, tmax] under the chosen traversal.
  [[nodiscard]] bool occluded(const Ray& ray, Traversal traversal = Traversal::trail,
                              TraversalStats* stats = nullptr) const {
    return with_policy<2>(traversal, [&](auto policy) { return dispatch_occluded(ray, policy, stats); });
  }

  /// The same with a policy type of your own and an observer (see traversal/stats.hpp).
  template <class Policy, class Observer>
  [[nodiscard]] Hit intersect(const Ray& ray, Policy& policy, Observer& obs) const {
    ClosestHitVisitor v(RayData(ray), tris_.data(), bvh_.prim_index.data());
    traverse(bvh_, v, policy, obs);
    return v.hit();
  }
  template <class Policy, class Observer>
  [[nodiscard]] bool occluded(const Ray& ray, Policy& policy, Observer& obs) const {
    AnyHitVisitor v(RayData(ray), tris_.data());
    traverse(bvh_, v, policy, obs);
    return v.found();
  }

  /// Triangles in leaf order (what visitors read), and the original index of each.
  [[nodiscard]] const std::vector<LeafTriangle>& leaf_triangles() const { return tris_; }

 private:
  template <class Policy>
  Hit dispatch_intersect(const Ray& ray, Policy& policy, TraversalStats* stats) const {
    if (stats) {
      Stats s;
      const Hit h = intersect(ray, policy, s);
      s.s.queries = 1;
      *stats += s.s;
      return h;
    }
    NoStats none;
    return intersect(ray, policy, none);
  }
  template <class Policy>
  bool dispatch_occluded(const Ray& ray, Policy& policy, TraversalStats* stats) const {
    if (stats) {
      Stats s;
      const bool h = occluded(ray, policy, s);
      s.s.queries = 1;
      *stats += s.s;
      return h;
    }
    NoStats none;
    return occluded(ray, policy, none);
  }

  Bvh bvh_;
  std::vector<LeafTriangle> tris_;
};

}  // namespace trailbvh
