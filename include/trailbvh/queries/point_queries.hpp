#pragma once
/// @file
/// Point-query visitors: k nearest neighbours, radius search, closest point on triangles.
/// A point query is a ball whose radius only shrinks, as a ray's tmax does; children are ordered by
/// squared distance to the query point, ties by child index.
#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <limits>
#include <span>
#include <vector>

#include "trailbvh/bvh/prefetch.hpp"
#include "trailbvh/geometry/distance.hpp"
#include "trailbvh/geometry/wide_box.hpp"
#include "trailbvh/queries/ray_queries.hpp"
#include "trailbvh/traversal/concepts.hpp"

namespace trailbvh {

/// One neighbour: the point's index in the caller's point set and its squared distance.
struct Neighbor {
  std::uint32_t index;     ///< the point's index in the caller's point set
  float distance_squared;  ///< squared distance to the query point
  /// Euclidean distance to the query point.
  [[nodiscard]] float distance() const { return std::sqrt(distance_squared); }
  /// Equal index and squared distance.
  friend bool operator==(const Neighbor&, const Neighbor&) = default;
};

/// The order of every result list: distance, then index.
inline bool nearer(const Neighbor& a, const Neighbor& b) {
  return a.distance_squared < b.distance_squared || (a.distance_squared == b.distance_squared && a.index < b.index);
}

/// The k best candidates so far, kept sorted (insertion) in caller memory: the fastest for small
/// k. `out` holds at least k entries; the first size() of them are the candidates, sorted.
class SortedCandidates {
 public:
  /// No candidates yet; keeps up to `k` of them in `out`.
  SortedCandidates(std::span<Neighbor> out, std::size_t k) : c_(out.data()), k_(k) {}
  /// Whether k candidates are in.
  [[nodiscard]] bool full() const { return n_ == k_; }
  /// The squared distance of the farthest candidate (at least one must be in).
  [[nodiscard]] float worst() const { return c_[n_ - 1].distance_squared; }
  /// Adds `nb` if there is room or it is nearer() than the worst candidate, which it then replaces.
  void offer(const Neighbor& nb) {
    if (full()) {
      if (!nearer(nb, c_[n_ - 1])) return;
      --n_;
    }
    std::size_t i = n_++;
    while (i > 0 && nearer(nb, c_[i - 1])) {
      c_[i] = c_[i - 1];
      --i;
    }
    c_[i] = nb;
  }
  /// Leaves the candidates sorted in `out`; returns how many there are.
  std::size_t finish() { return n_; }

 private:
  Neighbor* c_;
  std::size_t k_;
  std::size_t n_ = 0;
};

/// The k best candidates so far in a max-heap in caller memory: for large k.
class HeapCandidates {
 public:
  /// No candidates yet; keeps up to `k` of them in `out`.
  HeapCandidates(std::span<Neighbor> out, std::size_t k) : c_(out.data()), k_(k) {}
  /// Whether k candidates are in.
  [[nodiscard]] bool full() const { return n_ == k_; }
  /// The squared distance of the farthest candidate (at least one must be in).
  [[nodiscard]] float worst() const { return c_[0].distance_squared; }
  /// Adds `nb` if there is room or it is nearer() than the worst candidate, which it then replaces.
  void offer(const Neighbor& nb) {
    if (full()) {
      if (!nearer(nb, c_[0])) return;
      std::pop_heap(c_, c_ + n_, nearer);
      c_[n_ - 1] = nb;
    } else {
      c_[n_++] = nb;
    }
    std::push_heap(c_, c_ + n_, nearer);
  }
  /// Sorts the candidates in `out`; returns how many there are.
  std::size_t finish() {
    std::sort_heap(c_, c_ + n_, nearer);
    return n_;
  }

 private:
  Neighbor* c_;
  std::size_t k_;
  std::size_t n_ = 0;
};

/// The ordering keys of every point query: the squared distance from the query point to a box
/// (one box, or all the boxes of a wide node at once).
class PointKeys {
 public:
  /// Keys for the query point `q`.
  explicit PointKeys(const Vec3& q) : q_(q) {}
  /// The squared distance from the query point to the box [lo, hi] (0 inside it).
  [[nodiscard]] TRAILBVH_HOT float key(const Vec3& lo, const Vec3& hi) const {
    return point_box_distance_squared(q_, lo, hi);
  }
  /// The squared distances to the N structure-of-arrays boxes of a wide node, written to `out`.
  template <int N>
  TRAILBVH_HOT void keys(const float (&lo)[3][N], const float (&hi)[3][N], float* out) const {
    point_box_distances<N>(q_, lo, hi, out);
  }

 protected:
  Vec3 q_;  ///< the query point
};

/// k nearest neighbours within max_distance_squared (inclusive), written to caller memory.
/// The bound is widen_bound() of the k-th best squared distance once k candidates are in (of
/// max_distance_squared before); a point is accepted against the exact value.
template <class Candidates>
class KnnVisitor : public PointKeys {
 public:
  /// Its child order defeats branch prediction as the closest points' does: at arity 8 the
  /// sorting network with the nearest child beside it took 0.52-0.77x the insertion sort's time at
  /// k = 1 and 0.69-0.92x at k = 10 (NetworkSortVisitor; docs/RESULTS.md). Radius search keeps
  /// the insertion sort: the network took 1.06x its time there.
  static constexpr bool kSortByNetwork = true;
  /// `out` holds at least k entries.
  KnnVisitor(const Vec3& q, std::span<Neighbor> out, std::size_t k, float max_distance_squared, const Vec3* points,
             const std::uint32_t* ids)
      : PointKeys(q),
        points_(points),
        ids_(ids),
        c_(out, k),
        limit_(max_distance_squared),
        bound_(widen_bound(max_distance_squared)) {}

  /// The culling bound: widen_bound() of the current squared-distance limit.
  [[nodiscard]] float bound() const { return bound_; }
  /// Always false: the search needs the whole traversal.
  [[nodiscard]] bool done() const { return false; }
  /// Prefetches the points (and their indices) at leaf positions [first, first + count)
  /// (trailbvh::PrefetchVisitor).
  void prefetch(std::uint32_t first, std::uint32_t count) const {
    prefetch_bytes(points_ + first, count * sizeof(Vec3));
    prefetch_bytes(ids_ + first, count * sizeof(std::uint32_t));
  }
  /// Offers the points at leaf positions [first, first + count) within the limit; returns count.
  TRAILBVH_HOT std::uint32_t leaf(std::uint32_t first, std::uint32_t count) {
    for (std::uint32_t i = first; i < first + count; ++i) {
      const float d2 = distance_squared(points_[i], q_);
      if (d2 <= limit_) {
        c_.offer(Neighbor{ids_[i], d2});
        if (c_.full()) {
          limit_ = c_.worst();
          bound_ = widen_bound(limit_);
        }
      }
    }
    return count;
  }
  /// Sorts the neighbours found into `out`; returns how many there are.
  std::size_t finish() { return c_.finish(); }

 private:
  const Vec3* points_;
  const std::uint32_t* ids_;
  Candidates c_;
  float limit_;  ///< the k-th best squared distance once k candidates are in, else the maximum
  float bound_;  ///< widen_bound(limit_)
};

/// Every point with squared distance <= r2, appended to a caller's vector (its capacity is
/// reused: no allocation once it is large enough). The bound never changes.
class RadiusVisitor : public PointKeys {
 public:
  /// A search for the points within squared distance r2 of `q` among `points` in leaf order, whose
  /// caller indices are `ids`; results are appended to `out`.
  RadiusVisitor(const Vec3& q, float r2, std::vector<Neighbor>& out, const Vec3* points, const std::uint32_t* ids)
      : PointKeys(q), r2_(r2), bound_(widen_bound(r2)), points_(points), ids_(ids), out_(out), first_(out.size()) {}
  /// The culling bound: widen_bound(r2).
  [[nodiscard]] float bound() const { return bound_; }
  /// Always false: the search needs the whole traversal.
  [[nodiscard]] bool done() const { return false; }
  /// Prefetches the points (and their indices) at leaf positions [first, first + count)
  /// (trailbvh::PrefetchVisitor).
  void prefetch(std::uint32_t first, std::uint32_t count) const {
    prefetch_bytes(points_ + first, count * sizeof(Vec3));
    prefetch_bytes(ids_ + first, count * sizeof(std::uint32_t));
  }
  /// Appends the points at leaf positions [first, first + count) within r2 (inclusive); returns count.
  TRAILBVH_HOT std::uint32_t leaf(std::uint32_t first, std::uint32_t count) {
    for (std::uint32_t i = first; i < first + count; ++i) {
      const float d2 = distance_squared(points_[i], q_);
      if (d2 <= r2_) out_.push_back(Neighbor{ids_[i], d2});
    }
    return count;
  }
  /// Sorts what this query appended; returns how many there are.
  std::size_t finish() {
    std::sort(out_.begin() + static_cast<std::ptrdiff_t>(first_), out_.end(), nearer);
    return out_.size() - first_;
  }

 private:
  float r2_;
  float bound_;
  const Vec3* points_;
  const std::uint32_t* ids_;
  std::vector<Neighbor>& out_;
  std::size_t first_;
};

/// The closest point of a mesh to a query point: prim = -1 when nothing is within the maximum
/// distance. Barycentrics as for Hit: point = (1 - u - v) v0 + u v1 + v v2.
struct ClosestPoint {
  std::int32_t prim = -1;     ///< the closest triangle's primitive index, -1 when none is found
  Vec3 point = Vec3::Zero();  ///< the closest point on it
  float u = 0.0f,             ///< barycentric weight of v1
      v = 0.0f;               ///< barycentric weight of v2
  double distance_squared = std::numeric_limits<double>::infinity();  ///< squared distance to the query point
  /// Euclidean distance to the query point.
  [[nodiscard]] double distance() const { return std::sqrt(distance_squared); }
  /// True when a closest point was found.
  explicit operator bool() const { return prim >= 0; }
};

/// Closest point on triangles in leaf order, four to a TriangleBlock. Distances are computed in
/// double; the culling bound is widen_bound() of the best distance so far, so the box of the best
/// triangle is never culled by rounding (the trail's guarantee). Equal distances keep the lowest
/// primitive index.
class ClosestPointVisitor : public PointKeys {
 public:
  /// Its child order defeats branch prediction: sorted by a network where it can be
  /// (NetworkSortVisitor).
  static constexpr bool kSortByNetwork = true;
  /// A query for `q` within max_distance_squared over the triangles in `blocks` (leaf position i:
  /// block_triangle(blocks, i)), whose primitive indices are `prims` (one per leaf position).
  /// `zero_areas` false promises that no triangle in `blocks` has zero area (zero_area()), which
  /// saves block_closest_points() that test; the answers are the same.
  TRAILBVH_HOT ClosestPointVisitor(const Vec3& q, double max_distance_squared, const TriangleBlock* blocks,
                                   const std::uint32_t* prims, bool zero_areas = true)
      : PointKeys(q), qd_(q.cast<double>()), blocks_(blocks), prims_(prims), zero_areas_(zero_areas) {
    best_.distance_squared = max_distance_squared;
    bound_ = widen_bound(max_distance_squared);
  }
  /// The culling bound: widen_bound() of the best squared distance so far (of the maximum before).
  [[nodiscard]] float bound() const { return bound_; }
  /// Always false: the search needs the whole traversal.
  [[nodiscard]] bool done() const { return false; }
  /// Prefetches the triangles at leaf positions [first, first + count) (trailbvh::PrefetchVisitor).
  void prefetch(std::uint32_t first, std::uint32_t count) const { prefetch_blocks(blocks_, first, count); }
  /// Finds the closest points on the triangles at leaf positions [first, first + count); returns count.
  /// Where the build has AVX, each block's triangles are measured at once (block_closest_points());
  /// otherwise one at a time.
  TRAILBVH_HOT std::uint32_t leaf(std::uint32_t first, std::uint32_t count) {
    const std::uint32_t end = first + count;
    if constexpr (kBlockClosestPoints) {
      for (std::uint32_t b = first >> 2; b <= (end - 1) >> 2; ++b) {
        const unsigned in_leaf = block_lanes(b, first, end);
        BlockPoints c;
        block_closest_points(qd_, blocks_[b], in_leaf, c, zero_areas_);
        for (unsigned lanes = in_leaf; lanes != 0; lanes &= lanes - 1) {
          const int l = std::countr_zero(lanes);
          consider(b * 4u + static_cast<std::uint32_t>(l), c.distance_squared[l],
                   Eigen::Vector3d(c.x[l], c.y[l], c.z[l]), c.u[l], c.v[l]);
        }
      }
    } else {
      for (std::uint32_t i = first; i < end; ++i) {
        const LeafTriangle t = block_triangle(blocks_, i);
        const TrianglePoint c =
            closest_point_on_triangle(qd_, t.v0.cast<double>(), t.v1.cast<double>(), t.v2.cast<double>());
        consider(i, c.distance_squared, c.point, c.u, c.v);
      }
    }
    return count;
  }
  /// The closest point found (prim = -1 when none is within the maximum distance).
  [[nodiscard]] const ClosestPoint& result() const { return best_; }

 private:
  // Keeps leaf position i's closest point if it beats the best so far (ties: the lower index).
  TRAILBVH_HOT void consider(std::uint32_t i, double d2, const Eigen::Vector3d& point, double u, double v) {
    const auto prim = static_cast<std::int32_t>(prims_[i]);
    if (d2 < best_.distance_squared || (d2 == best_.distance_squared && (best_.prim < 0 || prim < best_.prim))) {
      best_ = ClosestPoint{prim, point.cast<float>(), static_cast<float>(u), static_cast<float>(v), d2};
      bound_ = widen_bound(d2);
    }
  }

  Eigen::Vector3d qd_;
  const TriangleBlock* blocks_;
  const std::uint32_t* prims_;
  bool zero_areas_;
  ClosestPoint best_;
  float bound_;
};

}  // namespace trailbvh
