#pragma once
/// @file
/// Ray casting and closest points on a triangle mesh: the BVH, the triangles in leaf order, and
/// the queries.
#include <cstdint>
#include <span>
#include <vector>

#include "trailbvh/bvh/build.hpp"
#include "trailbvh/index.hpp"
#include "trailbvh/mesh.hpp"
#include "trailbvh/options.hpp"
#include "trailbvh/queries/point_queries.hpp"
#include "trailbvh/queries/ray_queries.hpp"
#include "trailbvh/traversal/engine.hpp"

namespace trailbvh {

/// A BVH over a triangle mesh. The triangles are copied into leaf order, so the mesh need not
/// outlive it. Building validates the mesh (InvalidInput names the first non-finite vertex); an
/// empty mesh builds an empty tree that every ray misses.
///
/// Every query has two forms: the everyday one, `query(args..., options)`, which runs under the
/// options' traversal on the tree of the built arity (compiled in the library), and a generic one,
/// `query(args..., policy, observer)`, for a policy and observer of your own, on the tree of the
/// policy's arity. Batch forms are named `..._batch` and write into caller memory; the forms that
/// return a std::vector allocate it.
class MeshBvh : public IndexTrees {
 public:
  /// Arity 8 (the fastest for rays in docs/RESULTS.md, within 5 % of arity 4 for closest points),
  /// leaves of up to 4 triangles.
  static BuildOptions default_build_options() {
    BuildOptions o;
    o.arity = 8;
    return o;
  }

  MeshBvh() = default;
  /// Builds the BVH over mesh, validating it first; throws InvalidInput for a bad mesh or bad options.
  explicit MeshBvh(const TriangleMesh& mesh, const BuildOptions& options = default_build_options());

  /// Number of triangles (of the mesh; with spatial splits the leaves hold more references).
  [[nodiscard]] std::size_t size() const { return triangles_; }
  /// Number of triangle references the leaves hold: size(), or more with spatial splits.
  [[nodiscard]] std::size_t references() const { return references_; }
  /// Heap bytes the index holds: the trees and the triangles in leaf order (a 144-byte
  /// TriangleBlock for every four leaf positions, gaps between packed leaves included).
  [[nodiscard]] std::size_t memory_bytes() const {
    return trees_.memory_bytes() + blocks_.capacity() * sizeof(TriangleBlock);
  }

  /// The closest hit in [ray.tmin, ray.tmax]; `prim = -1` for a miss.
  [[nodiscard]] Hit intersect(const Ray& ray, const RayOptions& options = {}) const;
  /// Whether anything is hit in [ray.tmin, ray.tmax].
  [[nodiscard]] bool occluded(const Ray& ray, const RayOptions& options = {}) const;
  /// The closest point of the mesh to q within options.max_distance (inclusive); `prim = -1`
  /// when there is none. Throws InvalidInput for a non-finite q or a negative or NaN max_distance.
  [[nodiscard]] ClosestPoint closest_point(const Vec3& q, const ClosestPointOptions& options = {}) const;

  /// out[i] = intersect(rays[i]), on options.threads threads; out.size() must equal rays.size().
  /// Allocates nothing per ray.
  void intersect_batch(std::span<const Ray> rays, std::span<Hit> out, const RayOptions& options = {}) const;
  /// out[i] = occluded(rays[i]) (1 or 0); out.size() must equal rays.size().
  void occluded_batch(std::span<const Ray> rays, std::span<std::uint8_t> out, const RayOptions& options = {}) const;
  /// out[i] = closest_point(queries[i]); out.size() must equal queries.size(). All queries are
  /// checked before any runs (InvalidInput names the first bad one).
  void closest_point_batch(std::span<const Vec3> queries, std::span<ClosestPoint> out,
                           const ClosestPointOptions& options = {}) const;
  /// The batch forms into a new vector.
  [[nodiscard]] std::vector<Hit> intersect_batch(std::span<const Ray> rays, const RayOptions& options = {}) const;
  /// The batch form into a new vector.
  [[nodiscard]] std::vector<std::uint8_t> occluded_batch(std::span<const Ray> rays,
                                                         const RayOptions& options = {}) const;
  /// The batch form into a new vector.
  [[nodiscard]] std::vector<ClosestPoint> closest_point_batch(std::span<const Vec3> queries,
                                                              const ClosestPointOptions& options = {}) const;

  /// intersect() with your own policy and observer (traversal/concepts.hpp, traversal/stats.hpp),
  /// on the tree of the policy's arity (InvalidInput when that tree was not built).
  template <class Policy, TraversalObserver Observer>
  [[nodiscard]] Hit intersect(const Ray& ray, Policy& policy, Observer& obs) const {
    return with_tree<Policy::kArity>([&](const auto& tree) { return intersect_on(tree, ray, policy, obs); });
  }
  /// occluded() with your own policy and observer.
  template <class Policy, TraversalObserver Observer>
  [[nodiscard]] bool occluded(const Ray& ray, Policy& policy, Observer& obs) const {
    return with_tree<Policy::kArity>([&](const auto& tree) { return occluded_on(tree, ray, policy, obs); });
  }
  /// closest_point() with your own policy and observer; options.max_distance applies, its run
  /// fields (traversal, stats, threads) do not.
  template <class Policy, TraversalObserver Observer>
  [[nodiscard]] ClosestPoint closest_point(const Vec3& q, const ClosestPointOptions& options, Policy& policy,
                                           Observer& obs) const {
    check_closest_point(q, options);
    return with_tree<Policy::kArity>([&](const auto& tree) { return closest_point_on(tree, q, options, policy, obs); });
  }

  /// The triangles in leaf order, four to a block (what visitors read): leaf position i is
  /// block_triangle(leaf_blocks().data(), i), and bvh().prim_index[i] its mesh triangle. The
  /// leaves are packed so that a leaf of up to four triangles lies in one block
  /// (pack_leaves()); positions between leaves are gaps that no leaf holds.
  [[nodiscard]] const std::vector<TriangleBlock>& leaf_blocks() const { return blocks_; }
  /// Whether a triangle has zero area (zero_area()): closest-point queries measure those by their
  /// edges, and on a mesh without any skip that test.
  [[nodiscard]] bool zero_area_triangles() const { return zero_areas_; }

 private:
  static void check_closest_point(const Vec3& q, const ClosestPointOptions& options);

  // The visitors of every mesh query, for single queries and batches alike.
  TRAILBVH_HOT ClosestHitVisitor hit_visitor(const Ray& ray, bool incoherent = false) const {
    return ClosestHitVisitor(ray, blocks_.data(), bvh().prim_index.data(), incoherent);
  }
  TRAILBVH_HOT AnyHitVisitor any_hit_visitor(const Ray& ray) const { return AnyHitVisitor(ray, blocks_.data()); }
  TRAILBVH_HOT ClosestPointVisitor closest_point_visitor(const Vec3& q, double max_distance) const {
    return ClosestPointVisitor(q, max_distance * max_distance, blocks_.data(), bvh().prim_index.data(), zero_areas_);
  }

  // Incoherent (RayOptions::incoherent) a constant, so that each traversal is compiled for one
  // value and never reads it at a node.
  template <bool Incoherent = false, class Tree, class Policy, class Observer>
  TRAILBVH_HOT Hit intersect_on(const Tree& tree, const Ray& ray, Policy& policy, Observer& obs) const {
    auto v = hit_visitor(ray, Incoherent);
    traverse(tree, v, policy, obs);
    return v.hit();
  }
  template <class Tree, class Policy, class Observer>
  TRAILBVH_HOT bool occluded_on(const Tree& tree, const Ray& ray, Policy& policy, Observer& obs) const {
    auto v = any_hit_visitor(ray);
    traverse(tree, v, policy, obs);
    return v.found();
  }
  template <class Tree, class Policy, class Observer>
  TRAILBVH_HOT ClosestPoint closest_point_on(const Tree& tree, const Vec3& q, const ClosestPointOptions& options,
                                             Policy& policy, Observer& obs) const {
    auto v = closest_point_visitor(q, options.max_distance);
    traverse(tree, v, policy, obs);
    return v.result();
  }

  std::vector<TriangleBlock> blocks_;
  bool zero_areas_ = true;  // whether a triangle of blocks_ has zero area (zero_area())
  std::size_t triangles_ = 0;
  std::size_t references_ = 0;
};

}  // namespace trailbvh
