#pragma once
// k-nearest-neighbour and radius search on a point set.
#include <cstdint>
#include <limits>
#include <span>
#include <vector>

#include <Eigen/Core>

#include "trailbvh/bvh/build.hpp"
#include "trailbvh/bvh/trees.hpp"
#include "trailbvh/queries/point_queries.hpp"
#include "trailbvh/traversal/engine.hpp"
#include "trailbvh/traversal/select.hpp"

namespace trailbvh {

/// How a kNN query keeps its candidates: a sorted list (fast for small k) or a max-heap.
enum class Candidates { automatic, sorted, heap };
/// automatic picks the sorted list up to this k, the heap above.
inline constexpr std::size_t kSortedCandidatesMaxK = 32;

struct KnnOptions {
  float max_radius = std::numeric_limits<float>::infinity();  ///< Euclidean, inclusive
  Traversal traversal = Traversal::trail;
  TraversalStats* stats = nullptr;  ///< added to when given (batch calls: summed over queries)
  Candidates candidates = Candidates::automatic;
};

struct RadiusOptions {
  std::size_t max_count = 0;  ///< 0: every point within r; else only the nearest max_count
  Traversal traversal = Traversal::trail;
  TraversalStats* stats = nullptr;
};

/// Results of a batch query: one list per query, stored back to back.
struct NeighborLists {
  std::vector<std::size_t> offsets{0};  ///< list q is neighbors[offsets[q] .. offsets[q + 1])
  std::vector<Neighbor> neighbors;
  [[nodiscard]] std::size_t size() const { return offsets.size() - 1; }
  [[nodiscard]] std::span<const Neighbor> operator[](std::size_t q) const {
    return {neighbors.data() + offsets[q], offsets[q + 1] - offsets[q]};
  }
};

/// A BVH over points. The points are copied into the index, in leaf order (the caller's array
/// need not outlive it); results name points by their index in the caller's array.
///
/// Distances: every `distance_squared` is squared Euclidean distance (what nanoflann and FLANN
/// return); radii and `Neighbor::distance()` are plain Euclidean. A point is within radius r when
/// its squared distance, computed in float, is <= r * r. Results are sorted by distance, then
/// index, and are the same under every traversal policy and thread count.
class PointBvh {
 public:
  /// Leaves of up to 16 points, always filled: a node of 16 or fewer points is a leaf. (The mesh
  /// defaults, leaves of 4 and a node visit priced as one primitive test, split point sets down to
  /// leaves of one or two points: a tree 8x larger, whose node visits are dependent cache misses
  /// while 16 point tests stream from one or two cache lines. `trailbench` measured 1.5-2x the
  /// kNN throughput with filled leaves of 16 on 1M points; docs/RESULTS.md.)
  static BuildOptions default_build_options() {
    BuildOptions o;
    o.max_leaf_size = 16;
    o.traversal_cost = 16.0f;  // >= max_leaf_size: the SAH never splits a node that fits a leaf
    return o;
  }

  PointBvh() = default;
  /// Throws InvalidInput naming the first non-finite point.
  explicit PointBvh(std::span<const Vec3> points, const BuildOptions& options = default_build_options());
  /// From an N x 3 matrix, one point per row.
  explicit PointBvh(const Eigen::Ref<const Eigen::Matrix<float, Eigen::Dynamic, 3>>& points,
                    const BuildOptions& options = default_build_options());

  [[nodiscard]] std::size_t size() const { return points_.size(); }
  /// The binary tree (always built), all trees, and the arity queries use.
  [[nodiscard]] const Bvh& bvh() const { return trees_.binary(); }
  [[nodiscard]] const Trees& trees() const { return trees_; }
  [[nodiscard]] int arity() const { return trees_.arity(); }
  /// The points in leaf order.
  [[nodiscard]] const std::vector<Vec3>& leaf_points() const { return points_; }

  /// The k nearest points to q (all of them when k > size()), within max_radius.
  /// Throws InvalidInput for k = 0, a non-finite q, or a negative or NaN max_radius.
  [[nodiscard]] std::vector<Neighbor> knn(const Vec3& q, std::size_t k, const KnnOptions& options = {}) const;
  /// Every point within r of q (or the nearest max_count of them). Throws InvalidInput for a
  /// negative or NaN r or a non-finite q.
  [[nodiscard]] std::vector<Neighbor> radius(const Vec3& q, float r, const RadiusOptions& options = {}) const;

  /// Batch forms, on `threads` threads (0: all); each list equals the single query's.
  [[nodiscard]] NeighborLists knn_batch(std::span<const Vec3> queries, std::size_t k,
                                        const KnnOptions& options = {}, int threads = 0) const;
  [[nodiscard]] NeighborLists radius_batch(std::span<const Vec3> queries, float r,
                                           const RadiusOptions& options = {}, int threads = 0) const;

  /// kNN with your own policy and observer, on the tree of the policy's arity;
  /// max_distance_squared inclusive.
  template <class CandidateList, class Policy, class Observer>
  std::vector<Neighbor> knn(const Vec3& q, std::size_t k, float max_distance_squared, Policy& policy,
                            Observer& obs) const {
    return knn_on<CandidateList>(trees_.get<Policy::kArity>(), q, k, max_distance_squared, policy, obs);
  }
  template <class Policy, class Observer>
  std::vector<Neighbor> radius(const Vec3& q, float r2, Policy& policy, Observer& obs) const {
    return radius_on(trees_.get<Policy::kArity>(), q, r2, policy, obs);
  }
  /// The queries on a given tree of this index.
  template <class CandidateList, class Tree, class Policy, class Observer>
  std::vector<Neighbor> knn_on(const Tree& tree, const Vec3& q, std::size_t k, float max_distance_squared,
                               Policy& policy, Observer& obs) const {
    if (k == 0 || points_.empty()) return {};
    KnnVisitor<CandidateList> v(q, std::min(k, points_.size()), max_distance_squared, points_.data(),
                                bvh().prim_index.data());
    traverse(tree, v, policy, obs);
    return v.take();
  }
  template <class Tree, class Policy, class Observer>
  std::vector<Neighbor> radius_on(const Tree& tree, const Vec3& q, float r2, Policy& policy, Observer& obs) const {
    RadiusVisitor v(q, r2, points_.data(), bvh().prim_index.data());
    traverse(tree, v, policy, obs);
    return v.take();
  }

 private:
  Trees trees_;
  std::vector<Vec3> points_;
};

/// One row per point of an N x 3 matrix.
std::vector<Vec3> points_from_matrix(const Eigen::Ref<const Eigen::Matrix<float, Eigen::Dynamic, 3>>& m);

}  // namespace trailbvh
