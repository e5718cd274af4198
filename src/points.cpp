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

// Per-worker buffers of a radius batch: each query's list is appended to its worker's buffer,
// then all are copied into the compressed rows in query order. No vector per query.
struct Span {
  std::uint32_t worker = 0;
  std::size_t first = 0, count = 0;
};

// Neighbours a radius batch's lane list holds before it first grows.
constexpr std::size_t kLaneReserve = 64;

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
    KnnOptions ko;
    ko.max_radius = r;
    ko.traversal = o.traversal;
    ko.stats = o.stats;
    out.resize(std::min(o.max_count, size()));
    out.resize(knn(q, o.max_count, out, ko));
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

// The batches run interleaved (detail::run_batch): each thread keeps options.interleave queries
// in flight, each with its visitor in its own lane.
void PointBvh::knn_batch(std::span<const Vec3> queries, std::size_t k, std::span<Neighbor> out,
                         const KnnOptions& o) const {
  check_knn_options(k, o);
  if (queries.size() > std::numeric_limits<std::size_t>::max() / k)
    throw InvalidInput("kNN batch: queries.size() * k overflows");
  detail::check_output_size(out.size(), queries.size() * k, "knn_batch");
  const int g = detail::resolve_interleave(o.interleave, memory_bytes());
  detail::check_query_points(queries);
  const Neighbor missing{static_cast<std::uint32_t>(size()), std::numeric_limits<float>::infinity()};
  const std::size_t kk = std::min(k, size());
  if (kk == 0) {
    std::fill(out.begin(), out.end(), missing);
    return;
  }
  // Row q of the table is out[q * k, q * k + k); the neighbours missing from it are marked.
  struct Table {
    std::span<Neighbor> out;
    std::size_t k;
    Neighbor missing;
  } table{out, k, missing};
  const KnnRows rows{&table,
                     [](void* c, std::size_t i, std::size_t) {
                       const Table& t = *static_cast<const Table*>(c);
                       return t.out.subspan(i * t.k, t.k);
                     },
                     [](void* c, std::size_t i, std::size_t, std::size_t found) {
                       const Table& t = *static_cast<const Table*>(c);
                       const std::span<Neighbor> row = t.out.subspan(i * t.k, t.k);
                       std::fill(row.begin() + static_cast<std::ptrdiff_t>(found), row.end(), t.missing);
                     }};
  knn_rows_batch(queries, kk, g, o, rows);
}

void PointBvh::knn_rows_batch(std::span<const Vec3> queries, std::size_t k, int interleave, const KnnOptions& o,
                              const KnnRows& rows) const {
  const float max_d2 = o.max_radius * o.max_radius;
  with_candidates(k, o.candidates, [&]<class C>() {
    detail::run_batch(
        trees_, o.traversal, queries.size(), o.threads, interleave, o.stats,
        [&](std::size_t i, std::size_t lane) {
          return knn_visitor<C>(queries[i], rows.row(rows.context, i, lane), k, max_d2);
        },
        [&](std::size_t i, std::size_t lane, KnnVisitor<C>& v) { rows.done(rows.context, i, lane, v.finish()); });
  });
}

void PointBvh::radius_batch(std::span<const Vec3> queries, float r, NeighborLists& out, const RadiusOptions& o) const {
  check_radius_value(r);
  const int g = detail::resolve_interleave(o.interleave, memory_bytes());
  detail::check_query_points(queries);
  // Each query collects into its lane's list, then appends it to its worker's buffer; the
  // buffers are copied into the compressed rows in query order at the end.
  const detail::BatchLanes lanes = detail::batch_lanes(queries.size(), o.threads, g);
  std::vector<std::vector<Neighbor>> buffers(static_cast<std::size_t>(lanes.threads));
  std::vector<std::vector<Neighbor>> lists(lanes.count());
  for (auto& l : lists) l.reserve(kLaneReserve);  // one allocation per lane for most radii
  std::vector<Span> spans(queries.size());
  auto keep = [&](std::size_t i, std::size_t lane, std::size_t n) {
    const auto worker = static_cast<std::uint32_t>(lane / static_cast<std::size_t>(lanes.group));
    std::vector<Neighbor>& buf = buffers[worker];
    spans[i] = Span{worker, buf.size(), n};
    buf.insert(buf.end(), lists[lane].begin(), lists[lane].begin() + static_cast<std::ptrdiff_t>(n));
  };
  const float r2 = r * r;
  const std::size_t kk = std::min(o.max_count, size());
  if (o.max_count == 0) {
    detail::run_batch(
        trees_, o.traversal, queries.size(), o.threads, g, o.stats,
        [&](std::size_t i, std::size_t lane) {
          lists[lane].clear();
          return radius_visitor(queries[i], r2, lists[lane]);
        },
        [&](std::size_t i, std::size_t lane, RadiusVisitor& v) { keep(i, lane, v.finish()); });
  } else if (kk > 0) {
    // The nearest max_count within r: a kNN bounded by the radius (as radius_on), through
    // knn_batch()'s instantiation, each query into its lane's list.
    struct Lanes {
      std::vector<std::vector<Neighbor>>& list;
      std::size_t kk;
      decltype(keep)& kept;
    } ctx{lists, kk, keep};
    const KnnRows rows{&ctx,
                       [](void* c, std::size_t, std::size_t lane) {
                         std::vector<Neighbor>& l = static_cast<Lanes*>(c)->list[lane];
                         l.resize(static_cast<Lanes*>(c)->kk);
                         return std::span<Neighbor>(l);
                       },
                       [](void* c, std::size_t i, std::size_t lane, std::size_t found) {
                         static_cast<Lanes*>(c)->kept(i, lane, found);
                       }};
    KnnOptions ko;
    ko.max_radius = r;
    ko.traversal = o.traversal;
    ko.stats = o.stats;
    ko.threads = o.threads;
    knn_rows_batch(queries, kk, g, ko, rows);
  }
  out.offsets.resize(queries.size() + 1);
  out.offsets[0] = 0;
  for (std::size_t i = 0; i < queries.size(); ++i) out.offsets[i + 1] = out.offsets[i] + spans[i].count;
  out.neighbors.resize(out.offsets.back());
  for (std::size_t i = 0; i < queries.size(); ++i) {
    const auto& buf = buffers[spans[i].worker];
    std::copy_n(buf.begin() + static_cast<std::ptrdiff_t>(spans[i].first), spans[i].count,
                out.neighbors.begin() + static_cast<std::ptrdiff_t>(out.offsets[i]));
  }
}

NeighborLists PointBvh::knn_batch(std::span<const Vec3> queries, std::size_t k, const KnnOptions& o) const {
  check_knn_options(k, o);
  const std::size_t kk = std::min(k, size());
  std::vector<Neighbor> table(queries.size() * kk);
  NeighborLists lists;
  if (kk > 0)
    knn_batch(queries, kk, table, o);
  else
    detail::check_query_points(queries);
  lists.offsets.resize(queries.size() + 1, 0);
  lists.neighbors.reserve(table.size());
  for (std::size_t i = 0; i < queries.size(); ++i) {
    for (std::size_t j = 0; j < kk && table[i * kk + j].index < size(); ++j)
      lists.neighbors.push_back(table[i * kk + j]);
    lists.offsets[i + 1] = lists.neighbors.size();
  }
  return lists;
}

NeighborLists PointBvh::radius_batch(std::span<const Vec3> queries, float r, const RadiusOptions& o) const {
  NeighborLists lists;
  radius_batch(queries, r, lists, o);
  return lists;
}

}  // namespace trailbvh
