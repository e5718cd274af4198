#include <cmath>
#include <sstream>

#include "trailbvh/error.hpp"
#include "trailbvh/point_bvh.hpp"
#include "trailbvh/queries/batch.hpp"

namespace trailbvh {
namespace {

void check_k(std::size_t k) {
  if (k == 0) throw InvalidInput("kNN: k must be >= 1 (got 0)");
}
void check_radius(float r, const char* what) {
  if (std::isnan(r) || r < 0.0f) {
    std::ostringstream s;
    s << what << " must be >= 0 (got " << r << ")";
    throw InvalidInput(s.str());
  }
}
float squared(float r) { return r * r; }

std::vector<Neighbor> knn_query(const PointBvh& bvh, const Vec3& q, std::size_t k, const KnnOptions& o,
                                TraversalStats* stats) {
  const bool heap = o.candidates == Candidates::heap ||
                    (o.candidates == Candidates::automatic && k > kSortedCandidatesMaxK);
  return bvh.trees().query(o.traversal, stats, [&](const auto& tree, auto& policy, auto& obs) {
    return heap ? bvh.knn_on<HeapCandidates>(tree, q, k, squared(o.max_radius), policy, obs)
                : bvh.knn_on<SortedCandidates>(tree, q, k, squared(o.max_radius), policy, obs);
  });
}

std::vector<Neighbor> radius_query(const PointBvh& bvh, const Vec3& q, float r, const RadiusOptions& o,
                                   TraversalStats* stats) {
  if (o.max_count > 0) {
    // The nearest max_count within r: a kNN bounded by the radius.
    KnnOptions k;
    k.max_radius = r;
    k.traversal = o.traversal;
    return knn_query(bvh, q, o.max_count, k, stats);
  }
  return bvh.trees().query(o.traversal, stats, [&](const auto& tree, auto& policy, auto& obs) {
    return bvh.radius_on(tree, q, squared(r), policy, obs);
  });
}

NeighborLists flatten(std::vector<std::vector<Neighbor>>&& lists) {
  NeighborLists out;
  out.offsets.reserve(lists.size() + 1);
  std::size_t total = 0;
  for (const auto& l : lists) total += l.size();
  out.neighbors.reserve(total);
  for (auto& l : lists) {
    out.neighbors.insert(out.neighbors.end(), l.begin(), l.end());
    out.offsets.push_back(out.neighbors.size());
  }
  return out;
}

}  // namespace

std::vector<Vec3> points_from_matrix(const Eigen::Ref<const Eigen::Matrix<float, Eigen::Dynamic, 3>>& m) {
  std::vector<Vec3> p(static_cast<std::size_t>(m.rows()));
  for (Eigen::Index i = 0; i < m.rows(); ++i) p[static_cast<std::size_t>(i)] = m.row(i).transpose();
  return p;
}

PointBvh::PointBvh(const Eigen::Ref<const Eigen::Matrix<float, Eigen::Dynamic, 3>>& points,
                   const BuildOptions& options)
    : PointBvh(points_from_matrix(points), options) {}

PointBvh::PointBvh(std::span<const Vec3> points, const BuildOptions& options) {
  detail::check_query_points(points, "point");
  std::vector<Box> bounds(points.size());
  for (std::size_t i = 0; i < points.size(); ++i) bounds[i] = Box(points[i], points[i]);
  trees_ = Trees(bounds, points, options);
  points_.resize(points.size());
  for (std::size_t i = 0; i < points.size(); ++i) points_[i] = points[bvh().prim_index[i]];
}

std::vector<Neighbor> PointBvh::knn(const Vec3& q, std::size_t k, const KnnOptions& o) const {
  check_k(k);
  check_radius(o.max_radius, "kNN: max_radius");
  detail::check_query_point(q, "kNN query");
  return knn_query(*this, q, k, o, o.stats);
}

std::vector<Neighbor> PointBvh::radius(const Vec3& q, float r, const RadiusOptions& o) const {
  check_radius(r, "radius search: r");
  detail::check_query_point(q, "radius query");
  return radius_query(*this, q, r, o, o.stats);
}

NeighborLists PointBvh::knn_batch(std::span<const Vec3> queries, std::size_t k, const KnnOptions& o,
                                  int threads) const {
  check_k(k);
  check_radius(o.max_radius, "kNN: max_radius");
  detail::check_query_points(queries);
  return flatten(detail::run_batch<std::vector<Neighbor>>(
      queries, threads, o.stats, [&](const Vec3& q, TraversalStats* s) { return knn_query(*this, q, k, o, s); }));
}

NeighborLists PointBvh::radius_batch(std::span<const Vec3> queries, float r, const RadiusOptions& o,
                                     int threads) const {
  check_radius(r, "radius search: r");
  detail::check_query_points(queries);
  return flatten(detail::run_batch<std::vector<Neighbor>>(
      queries, threads, o.stats, [&](const Vec3& q, TraversalStats* s) { return radius_query(*this, q, r, o, s); }));
}

}  // namespace trailbvh
