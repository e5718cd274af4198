#pragma once
// Point-query visitors: k nearest neighbours, radius search, closest point on triangles.
// A point query is a ball whose radius only shrinks, as a ray's tmax does; children are ordered by
// squared distance to the query point, ties by child index.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

#include "trailbvh/geometry/distance.hpp"
#include "trailbvh/geometry/wide_box.hpp"
#include "trailbvh/queries/ray_queries.hpp"

namespace trailbvh {

/// One neighbour: the point's index in the caller's point set and its squared distance.
struct Neighbor {
  std::uint32_t index;
  float distance_squared;
  [[nodiscard]] float distance() const { return std::sqrt(distance_squared); }
  friend bool operator==(const Neighbor&, const Neighbor&) = default;
};

/// The order of every result list: distance, then index.
inline bool nearer(const Neighbor& a, const Neighbor& b) {
  return a.distance_squared < b.distance_squared ||
         (a.distance_squared == b.distance_squared && a.index < b.index);
}

/// The k best candidates so far, kept sorted (insertion): the fastest for small k.
class SortedCandidates {
 public:
  explicit SortedCandidates(std::size_t k) : k_(k) { c_.reserve(k); }
  [[nodiscard]] bool full() const { return c_.size() == k_; }
  [[nodiscard]] float worst() const { return c_.back().distance_squared; }
  void offer(const Neighbor& n) {
    if (full()) {
      if (!nearer(n, c_.back())) return;
      c_.pop_back();
    }
    c_.insert(std::upper_bound(c_.begin(), c_.end(), n, nearer), n);
  }
  std::vector<Neighbor> take() { return std::move(c_); }

 private:
  std::size_t k_;
  std::vector<Neighbor> c_;
};

/// The k best candidates so far in a max-heap: for large k.
class HeapCandidates {
 public:
  explicit HeapCandidates(std::size_t k) : k_(k) { c_.reserve(k); }
  [[nodiscard]] bool full() const { return c_.size() == k_; }
  [[nodiscard]] float worst() const { return c_.front().distance_squared; }
  void offer(const Neighbor& n) {
    if (full()) {
      if (!nearer(n, c_.front())) return;
      std::pop_heap(c_.begin(), c_.end(), nearer);
      c_.back() = n;
    } else {
      c_.push_back(n);
    }
    std::push_heap(c_.begin(), c_.end(), nearer);
  }
  std::vector<Neighbor> take() {
    std::sort_heap(c_.begin(), c_.end(), nearer);
    return std::move(c_);
  }

 private:
  std::size_t k_;
  std::vector<Neighbor> c_;
};

/// The ordering keys of every point query: the squared distance from the query point to a box
/// (one box, or all the boxes of a wide node at once).
class PointKeys {
 public:
  explicit PointKeys(const Vec3& q) : q_(q) {}
  [[nodiscard]] float key(const Vec3& lo, const Vec3& hi) const { return point_box_distance_squared(q_, lo, hi); }
  template <int N>
  void keys(const float (&lo)[3][N], const float (&hi)[3][N], float* out) const {
    point_box_distances<N>(q_, lo, hi, out);
  }

 protected:
  Vec3 q_;
};

/// k nearest neighbours within max_radius (squared: max_distance_squared, inclusive).
/// The bound is the k-th best squared distance once k candidates are in.
template <class Candidates>
class KnnVisitor : public PointKeys {
 public:
  KnnVisitor(const Vec3& q, std::size_t k, float max_distance_squared, const Vec3* points,
             const std::uint32_t* ids)
      : PointKeys(q), points_(points), ids_(ids), c_(k), max_d2_(max_distance_squared),
        bound_(max_distance_squared) {}

  [[nodiscard]] float bound() const { return bound_; }
  [[nodiscard]] bool done() const { return false; }
  std::uint32_t leaf(std::uint32_t first, std::uint32_t count) {
    for (std::uint32_t i = first; i < first + count; ++i) {
      const float d2 = distance_squared(points_[i], q_);
      if (d2 <= bound_) {
        c_.offer(Neighbor{ids_[i], d2});
        bound_ = c_.full() ? c_.worst() : max_d2_;
      }
    }
    return count;
  }
  std::vector<Neighbor> take() { return c_.take(); }

 private:
  const Vec3* points_;
  const std::uint32_t* ids_;
  Candidates c_;
  float max_d2_;
  float bound_;  ///< the k-th best squared distance once k candidates are in, else max_d2_
};

/// Every point with squared distance <= r2 (the bound never changes).
class RadiusVisitor : public PointKeys {
 public:
  RadiusVisitor(const Vec3& q, float r2, const Vec3* points, const std::uint32_t* ids)
      : PointKeys(q), r2_(r2), points_(points), ids_(ids) {}
  [[nodiscard]] float bound() const { return r2_; }
  [[nodiscard]] bool done() const { return false; }
  std::uint32_t leaf(std::uint32_t first, std::uint32_t count) {
    for (std::uint32_t i = first; i < first + count; ++i) {
      const float d2 = distance_squared(points_[i], q_);
      if (d2 <= r2_) found_.push_back(Neighbor{ids_[i], d2});
    }
    return count;
  }
  std::vector<Neighbor> take() {
    std::sort(found_.begin(), found_.end(), nearer);
    return std::move(found_);
  }

 private:
  float r2_;
  const Vec3* points_;
  const std::uint32_t* ids_;
  std::vector<Neighbor> found_;
};

/// The closest point of a mesh to a query point: prim = -1 when nothing is within the maximum
/// distance. Barycentrics as for Hit: point = (1 - u - v) v0 + u v1 + v v2.
struct ClosestPoint {
  std::int32_t prim = -1;
  Vec3 point = Vec3::Zero();
  float u = 0.0f, v = 0.0f;
  double distance_squared = std::numeric_limits<double>::infinity();
  [[nodiscard]] double distance() const { return std::sqrt(distance_squared); }
  explicit operator bool() const { return prim >= 0; }
};

/// Closest point on triangles in leaf order. Distances are computed in double; the culling bound
/// is the best distance so far rounded to float and widened by a few ulps, so the box of the best
/// triangle is never culled by rounding (the trail's guarantee). Equal distances keep the lowest
/// primitive index.
class ClosestPointVisitor : public PointKeys {
 public:
  ClosestPointVisitor(const Vec3& q, double max_distance_squared, const LeafTriangle* tris,
                      const std::uint32_t* prims)
      : PointKeys(q), qd_(q.cast<double>()), tris_(tris), prims_(prims) {
    best_.distance_squared = max_distance_squared;
    bound_ = widen(max_distance_squared);
  }
  [[nodiscard]] float bound() const { return bound_; }
  [[nodiscard]] bool done() const { return false; }
  std::uint32_t leaf(std::uint32_t first, std::uint32_t count) {
    for (std::uint32_t i = first; i < first + count; ++i) {
      const LeafTriangle& t = tris_[i];
      const TrianglePoint c = closest_point_on_triangle(qd_, t.v0.cast<double>(), t.v1.cast<double>(),
                                                        t.v2.cast<double>());
      const auto prim = static_cast<std::int32_t>(prims_[i]);
      if (c.distance_squared < best_.distance_squared ||
          (c.distance_squared == best_.distance_squared && (best_.prim < 0 || prim < best_.prim))) {
        best_ = ClosestPoint{prim, c.point.cast<float>(), static_cast<float>(c.u),
                             static_cast<float>(c.v), c.distance_squared};
        bound_ = widen(c.distance_squared);
      }
    }
    return count;
  }
  [[nodiscard]] const ClosestPoint& result() const { return best_; }

 private:
  static float widen(double d2) {
    if (!(d2 < static_cast<double>(std::numeric_limits<float>::max())))
      return std::numeric_limits<float>::infinity();
    return static_cast<float>(d2) * (1.0f + 8.0f * gamma_bound(3));
  }
  Eigen::Vector3d qd_;
  const LeafTriangle* tris_;
  const std::uint32_t* prims_;
  ClosestPoint best_;
  float bound_;
};

}  // namespace trailbvh
