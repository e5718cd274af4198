#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "batch.hpp"
#include "dispatch.hpp"
#include "trailbvh/error.hpp"
#include "trailbvh/point_bvh.hpp"

namespace trailbvh {
namespace {

void check_non_negative(float r, const char* what) {
  if (std::isnan(r) || r < 0.0f) {
    std::ostringstream s;
    s << what << " must be >= 0 (got " << r << ")";
    throw InvalidInput(s.str());
  }
}

}  // namespace

PointBvh::PointBvh(std::span<const Vec3> points, const BuildOptions& options) {
  check_primitive_count(points.size(), "points");
  detail::check_query_points(points, "point");
  std::vector<Box> bounds(points.size());
  for (std::size_t i = 0; i < points.size(); ++i) bounds[i] = Box(points[i], points[i]);
  trees_ = Trees(bounds, points, options);
  points_.resize(points.size());
  for (std::size_t i = 0; i < points.size(); ++i) points_[i] = points[bvh().prim_index[i]];
}

void PointBvh::check_knn_options(std::size_t k, const KnnOptions& o) {
  if (k == 0) throw InvalidInput("kNN: k must be >= 1 (got 0)");
  check_non_negative(o.max_radius, "kNN: max_radius");
}

void PointBvh::check_radius_value(float r) { check_non_negative(r, "radius search: r"); }

void PointBvh::check_knn(const Vec3& q, std::size_t k, std::size_t out_size, const KnnOptions& o) const {
  check_knn_options(k, o);
  detail::check_query_point(q, "kNN query");
  if (out_size < std::min(k, size()))
    throw InvalidInput("kNN: the output has " + std::to_string(out_size) +
                       " entries, needs min(k, size()) = " + std::to_string(std::min(k, size())));
}

void PointBvh::check_radius(const Vec3& q, float r) {
  check_radius_value(r);
  detail::check_query_point(q, "radius query");
}

std::size_t PointBvh::knn(const Vec3& q, std::size_t k, std::span<Neighbor> out, const KnnOptions& o) const {
  check_knn(q, k, out.size(), o);
  return detail::dispatch(trees_, o.traversal, o.stats, [&](const auto& tree, auto& p, auto& obs) TRAILBVH_HOT_LAMBDA {
    return knn_on(tree, q, k, out, o, p, obs);
  });
}

void PointBvh::radius(const Vec3& q, float r, std::vector<Neighbor>& out, const RadiusOptions& o) const {
  check_radius(q, r);
  out.clear();
  if (o.max_count > 0) {
    // The nearest max_count within r: knn() bounded by the radius (as radius_on()), called
    // rather than compiled into this function a second time.
    out.resize(std::min(o.max_count, size()));
    out.resize(knn(q, o.max_count, out, capped_knn_options(r, o)));
    return;
  }
  detail::dispatch(trees_, o.traversal, o.stats, [&](const auto& tree, auto& p, auto& obs) TRAILBVH_HOT_LAMBDA {
    radius_all_on(tree, q, r, out, p, obs);
    return 0;
  });
}

std::vector<Neighbor> PointBvh::knn(const Vec3& q, std::size_t k, const KnnOptions& o) const {
  std::vector<Neighbor> out(std::min(k, size()));
  out.resize(knn(q, k, out, o));
  return out;
}

std::vector<Neighbor> PointBvh::radius(const Vec3& q, float r, const RadiusOptions& o) const {
  std::vector<Neighbor> out;
  radius(q, r, out, o);
  return out;
}

}  // namespace trailbvh
