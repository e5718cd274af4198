#pragma once
/// @file
/// k-nearest-neighbour and radius search on a point set.
#include <cstdint>
#include <span>
#include <vector>

#include <Eigen/Core>

#include "trailbvh/bvh/build.hpp"
#include "trailbvh/eigen.hpp"
#include "trailbvh/index.hpp"
#include "trailbvh/options.hpp"
#include "trailbvh/queries/point_queries.hpp"
#include "trailbvh/traversal/engine.hpp"

namespace trailbvh {

/// Results of a batch query in compressed-row form: list q is
/// neighbors[offsets[q] .. offsets[q + 1]). Reused across calls, it keeps its capacity.
struct NeighborLists {
  std::vector<std::size_t> offsets{0};  ///< size() + 1 entries, offsets[0] = 0
  std::vector<Neighbor> neighbors;      ///< every list, back to back
  /// Number of lists.
  [[nodiscard]] std::size_t size() const { return offsets.size() - 1; }
  /// List q.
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
/// index, and are the same under every traversal policy, arity and thread count.
///
/// Every query has the everyday form `query(args..., options)` (compiled in the library) and a
/// generic form `query(args..., options, policy, observer)` for a policy and observer of your own
/// (the options' run fields, traversal, stats and threads, are then unused). Each writes into
/// caller memory; the forms that return vectors allocate them.
class PointBvh : public IndexTrees {
 public:
  /// Arity 4 (the fastest for kNN in docs/RESULTS.md), leaves of up to 16 points, always filled:
  /// a node of 16 or fewer points is a leaf. (The mesh defaults, leaves of 4 and a node visit
  /// priced as one primitive test, split point sets down to leaves of one or two points: a tree
  /// 8x larger, whose node visits are dependent cache misses while 16 point tests stream from one
  /// or two cache lines; 1.5-2x slower kNN on 1M points.)
  static BuildOptions default_build_options() {
    BuildOptions o;
    o.arity = 4;
    o.max_leaf_size = 16;
    o.traversal_cost = 16.0f;  // >= max_leaf_size: the SAH never splits a node that fits a leaf
    return o;
  }

  PointBvh() = default;
  /// Throws InvalidInput naming the first non-finite point.
  explicit PointBvh(std::span<const Vec3> points, const BuildOptions& options = default_build_options());
  /// From an Eigen matrix of float or double, N x 3 or 3 x N, either storage order, or a map over
  /// caller memory (items_by_column in eigen.hpp says how a 3 x 3 one is read). Any other shape
  /// throws InvalidInput naming it.
  template <class Derived>
  explicit PointBvh(const Eigen::MatrixBase<Derived>& points, const BuildOptions& options = default_build_options())
      : PointBvh(points_from_matrix(points), options) {}

  /// Number of points; also the index that marks a missing neighbour in knn_batch.
  [[nodiscard]] std::size_t size() const { return points_.size(); }
  /// The points in leaf order.
  [[nodiscard]] const std::vector<Vec3>& leaf_points() const { return points_; }
  /// Heap bytes the index holds: the trees and the points in leaf order (12 bytes each).
  [[nodiscard]] std::size_t memory_bytes() const { return trees_.memory_bytes() + points_.capacity() * sizeof(Vec3); }

  /// The k nearest points to q within options.max_radius, sorted, into out[0 .. n); returns n
  /// (at most k and size()). `out` needs min(k, size()) entries. Allocates nothing. Throws
  /// InvalidInput for k = 0, a short `out`, a non-finite q, or a negative or NaN max_radius.
  std::size_t knn(const Vec3& q, std::size_t k, std::span<Neighbor> out, const KnnOptions& options = {}) const;
  /// Every point within r of q (or the nearest options.max_count of them), sorted, into `out`
  /// (cleared first; its capacity is reused, so a warmed-up vector allocates nothing). Throws
  /// InvalidInput for a negative or NaN r or a non-finite q.
  void radius(const Vec3& q, float r, std::vector<Neighbor>& out, const RadiusOptions& options = {}) const;
  /// knn() into a new vector.
  [[nodiscard]] std::vector<Neighbor> knn(const Vec3& q, std::size_t k, const KnnOptions& options = {}) const;
  /// radius() into a new vector.
  [[nodiscard]] std::vector<Neighbor> radius(const Vec3& q, float r, const RadiusOptions& options = {}) const;

  /// kNN of every query into a Q x k row-major table, scipy's (Q, k) shape: row q is
  /// out[q * k .. q * k + k), sorted; a missing neighbour (k > size(), or beyond max_radius) is
  /// `Neighbor{index = size(), distance_squared = +inf}`, as scipy's cKDTree marks it (n and inf).
  /// out.size() must be queries.size() * k. Runs on options.threads threads and allocates nothing
  /// per query. All queries are checked before any runs.
  void knn_batch(std::span<const Vec3> queries, std::size_t k, std::span<Neighbor> out,
                 const KnnOptions& options = {}) const;
  /// radius() of every query into `out` in compressed-row form (its vectors are reused); no
  /// vector per query.
  void radius_batch(std::span<const Vec3> queries, float r, NeighborLists& out,
                    const RadiusOptions& options = {}) const;
  /// kNN of every query as lists (only the neighbours found: no missing markers).
  [[nodiscard]] NeighborLists knn_batch(std::span<const Vec3> queries, std::size_t k,
                                        const KnnOptions& options = {}) const;
  /// radius_batch() into new lists.
  [[nodiscard]] NeighborLists radius_batch(std::span<const Vec3> queries, float r,
                                           const RadiusOptions& options = {}) const;

  /// knn() with your own policy and observer, on the tree of the policy's arity (InvalidInput
  /// when that tree was not built); options.max_radius and options.candidates apply.
  template <class Policy, TraversalObserver Observer>
  std::size_t knn(const Vec3& q, std::size_t k, std::span<Neighbor> out, const KnnOptions& options, Policy& policy,
                  Observer& obs) const {
    check_knn(q, k, out.size(), options);
    return with_tree<Policy::kArity>([&](const auto& tree) { return knn_on(tree, q, k, out, options, policy, obs); });
  }
  /// radius() with your own policy and observer; options.max_count applies.
  template <class Policy, TraversalObserver Observer>
  void radius(const Vec3& q, float r, std::vector<Neighbor>& out, const RadiusOptions& options, Policy& policy,
              Observer& obs) const {
    check_radius(q, r);
    out.clear();
    with_tree<Policy::kArity>([&](const auto& tree) { return radius_on(tree, q, r, out, options, policy, obs); });
  }

 private:
  static void check_knn_options(std::size_t k, const KnnOptions& options);
  static void check_radius_value(float r);
  void check_knn(const Vec3& q, std::size_t k, std::size_t out_size, const KnnOptions& options) const;
  static void check_radius(const Vec3& q, float r);

  // Whether a kNN of k neighbours keeps its candidates in a heap (else a sorted list).
  static bool uses_heap(std::size_t k, Candidates c) {
    return c == Candidates::heap || (c == Candidates::automatic && k > kSortedCandidatesMaxK);
  }
  // f.template operator()<C>() with C the candidate list a kNN of k keeps under choice c.
  template <class F>
  TRAILBVH_HOT static decltype(auto) with_candidates(std::size_t k, Candidates c, F&& f) {
    if (uses_heap(k, c)) return f.template operator()<HeapCandidates>();
    return f.template operator()<SortedCandidates>();
  }
  // The visitors of every point query, for single queries and batches alike.
  template <class C>
  TRAILBVH_HOT KnnVisitor<C> knn_visitor(const Vec3& q, std::span<Neighbor> out, std::size_t k, float max_d2) const {
    return KnnVisitor<C>(q, out, k, max_d2, points_.data(), bvh().prim_index.data());
  }
  TRAILBVH_HOT RadiusVisitor radius_visitor(const Vec3& q, float r2, std::vector<Neighbor>& out) const {
    return RadiusVisitor(q, r2, out, points_.data(), bvh().prim_index.data());
  }
  // kNN into out (min(k, size()) entries at least), without checks; returns the count found.
  template <class Tree, class Policy, class Observer>
  TRAILBVH_HOT std::size_t knn_on(const Tree& tree, const Vec3& q, std::size_t k, std::span<Neighbor> out,
                                  const KnnOptions& o, Policy& policy, Observer& obs) const {
    k = std::min(k, points_.size());
    if (k == 0) return 0;
    return with_candidates(k, o.candidates, [&]<class C>() TRAILBVH_HOT_LAMBDA {
      auto v = knn_visitor<C>(q, out, k, o.max_radius * o.max_radius);
      traverse(tree, v, policy, obs);
      return v.finish();
    });
  }
  // A radius search capped at o.max_count as the kNN that answers it: the radius bounds it, and
  // the run fields (traversal, stats, threads, interleave) are the search's. For radius_on(),
  // radius() and radius_batch(); the batch passes its resolved interleave on its own.
  static KnnOptions capped_knn_options(float r, const RadiusOptions& o) {
    KnnOptions ko;
    ko.max_radius = r;
    ko.traversal = o.traversal;
    ko.stats = o.stats;
    ko.threads = o.threads;
    ko.interleave = o.interleave;
    return ko;
  }
  // Radius search appended to out (the nearest max_count when it is > 0), without checks.
  template <class Tree, class Policy, class Observer>
  TRAILBVH_HOT void radius_on(const Tree& tree, const Vec3& q, float r, std::vector<Neighbor>& out,
                              const RadiusOptions& o, Policy& policy, Observer& obs) const {
    if (o.max_count > 0) {
      // The nearest max_count within r: a kNN bounded by the radius, in the vector's tail.
      const std::size_t first = out.size();
      out.resize(first + std::min(o.max_count, points_.size()));
      const std::size_t n =
          knn_on(tree, q, o.max_count, std::span<Neighbor>(out).subspan(first), capped_knn_options(r, o), policy, obs);
      out.resize(first + n);
      return;
    }
    radius_all_on(tree, q, r, out, policy, obs);
  }
  // Every point within r appended to out, without checks: radius_on() without max_count.
  template <class Tree, class Policy, class Observer>
  TRAILBVH_HOT void radius_all_on(const Tree& tree, const Vec3& q, float r, std::vector<Neighbor>& out, Policy& policy,
                                  Observer& obs) const {
    auto v = radius_visitor(q, r * r, out);
    traverse(tree, v, policy, obs);
    v.finish();
  }

  // Where a kNN batch's query i, in lane `lane` (see detail::BatchLanes), writes its neighbours
  // (row), and what it found there (done): knn_batch()'s table rows, radius_batch()'s lane lists
  // under max_count. Function pointers rather than lambdas, so that both batches run the one
  // instantiation of every traversal x arity x candidate list that knn_rows_batch() makes: with a
  // lambda each, the library compiled each of them twice (src/points_knn_batch.cpp).
  struct KnnRows {
    void* context;                                                                    ///< what row and done read
    std::span<Neighbor> (*row)(void* context, std::size_t i, std::size_t lane);       ///< query i's row
    void (*done)(void* context, std::size_t i, std::size_t lane, std::size_t found);  ///< its count
  };
  // The kNN of every query, k (at least 1, at most size()) into rows.row(i, lane), each count
  // given to rows.done(); options' max_radius, candidates, traversal, threads and stats apply,
  // with `interleave` already resolved. No checks.
  void knn_rows_batch(std::span<const Vec3> queries, std::size_t k, int interleave, const KnnOptions& options,
                      const KnnRows& rows) const;

  std::vector<Vec3> points_;
};

}  // namespace trailbvh
