#pragma once
// Ray casting on a triangle mesh: the BVH, the triangles in leaf order, and the queries.
#include <cstdint>
#include <limits>
#include <span>
#include <vector>

#include "trailbvh/bvh/build.hpp"
#include "trailbvh/bvh/trees.hpp"
#include "trailbvh/mesh.hpp"
#include "trailbvh/queries/point_queries.hpp"
#include "trailbvh/queries/ray_queries.hpp"
#include "trailbvh/traversal/engine.hpp"
#include "trailbvh/traversal/select.hpp"

namespace trailbvh {

struct ClosestPointOptions {
  double max_distance = std::numeric_limits<double>::infinity();  ///< inclusive
  Traversal traversal = Traversal::trail;
  TraversalStats* stats = nullptr;  ///< added to when given (batch calls: summed over queries)
};

/// A BVH over a triangle mesh. The triangles are copied into leaf order, so the mesh need not
/// outlive it. Building validates the mesh (InvalidInput names the first non-finite vertex); an
/// empty mesh builds an empty tree that every ray misses.
class MeshBvh {
 public:
  MeshBvh() = default;
  explicit MeshBvh(const TriangleMesh& mesh, const BuildOptions& options = {});

  /// The binary tree (always built), and all trees.
  [[nodiscard]] const Bvh& bvh() const { return trees_.binary(); }
  [[nodiscard]] const Trees& trees() const { return trees_; }
  [[nodiscard]] int arity() const { return trees_.arity(); }
  [[nodiscard]] std::size_t size() const { return tris_.size(); }

  /// Closest hit under the chosen traversal, on the tree of the built arity. Stats, when given,
  /// are added to. trail2 on a wide tree throws InvalidInput.
  [[nodiscard]] Hit intersect(const Ray& ray, Traversal traversal = Traversal::trail,
                              TraversalStats* stats = nullptr) const {
    return trees_.query(traversal, stats, [&](const auto& tree, auto& p, auto& o) { return intersect_on(tree, ray, p, o); });
  }
  /// Any hit in [tmin, tmax] under the chosen traversal.
  [[nodiscard]] bool occluded(const Ray& ray, Traversal traversal = Traversal::trail,
                              TraversalStats* stats = nullptr) const {
    return trees_.query(traversal, stats, [&](const auto& tree, auto& p, auto& o) { return occluded_on(tree, ray, p, o); });
  }
  /// Batch forms, on `threads` threads (0: all); entry i equals the single query on rays[i].
  /// Rays are checked when constructed, so these do not throw.
  [[nodiscard]] std::vector<Hit> intersect_batch(std::span<const Ray> rays, Traversal traversal = Traversal::trail,
                                                 int threads = 0, TraversalStats* stats = nullptr) const;
  [[nodiscard]] std::vector<std::uint8_t> occluded_batch(std::span<const Ray> rays,
                                                         Traversal traversal = Traversal::trail,
                                                         int threads = 0, TraversalStats* stats = nullptr) const;
  /// The closest point of the mesh to q within max_distance (inclusive; +inf: no limit).
  /// Throws InvalidInput for a non-finite query or a negative or NaN max_distance.
  [[nodiscard]] ClosestPoint closest_point(const Vec3& q, const ClosestPointOptions& options = {}) const;
  /// One closest point per query, on `threads` threads (0: all); the same as one call each.
  [[nodiscard]] std::vector<ClosestPoint> closest_points(std::span<const Vec3> queries,
                                                         const ClosestPointOptions& options = {},
                                                         int threads = 0) const;

  /// The same with a policy type of your own and an observer (see traversal/stats.hpp), on the
  /// tree of the policy's arity (InvalidInput when that tree was not built).
  template <class Policy, class Observer>
  [[nodiscard]] Hit intersect(const Ray& ray, Policy& policy, Observer& obs) const {
    return intersect_on(trees_.get<Policy::kArity>(), ray, policy, obs);
  }
  template <class Policy, class Observer>
  [[nodiscard]] bool occluded(const Ray& ray, Policy& policy, Observer& obs) const {
    return occluded_on(trees_.get<Policy::kArity>(), ray, policy, obs);
  }
  template <class Policy, class Observer>
  [[nodiscard]] ClosestPoint closest_point(const Vec3& q, double max_distance, Policy& policy,
                                           Observer& obs) const {
    return closest_point_on(trees_.get<Policy::kArity>(), q, max_distance, policy, obs);
  }

  /// The queries on a given tree of this index.
  template <class Tree, class Policy, class Observer>
  [[nodiscard]] Hit intersect_on(const Tree& tree, const Ray& ray, Policy& policy, Observer& obs) const {
    ClosestHitVisitor v(RayData(ray), tris_.data(), bvh().prim_index.data());
    traverse(tree, v, policy, obs);
    return v.hit();
  }
  template <class Tree, class Policy, class Observer>
  [[nodiscard]] bool occluded_on(const Tree& tree, const Ray& ray, Policy& policy, Observer& obs) const {
    AnyHitVisitor v(RayData(ray), tris_.data());
    traverse(tree, v, policy, obs);
    return v.found();
  }
  template <class Tree, class Policy, class Observer>
  [[nodiscard]] ClosestPoint closest_point_on(const Tree& tree, const Vec3& q, double max_distance,
                                              Policy& policy, Observer& obs) const {
    ClosestPointVisitor v(q, max_distance * max_distance, tris_.data(), bvh().prim_index.data());
    traverse(tree, v, policy, obs);
    return v.result();
  }

  /// Triangles in leaf order (what visitors read), and the original index of each.
  [[nodiscard]] const std::vector<LeafTriangle>& leaf_triangles() const { return tris_; }

 private:
  Trees trees_;
  std::vector<LeafTriangle> tris_;
};

}  // namespace trailbvh
