// PointBvh::radius_batch, apart from the single queries in points.cpp and the kNN batch: each
// query's batch instantiates its own traversals (every policy x arity), so the files compile side
// by side.
#include <algorithm>
#include <limits>
#include <vector>

#include "batch.hpp"
#include "dispatch.hpp"
#include "trailbvh/error.hpp"
#include "trailbvh/point_bvh.hpp"

namespace trailbvh {

namespace {

// Per-worker buffers of a radius batch: each query's list is appended to its worker's buffer,
// then all are copied into the compressed rows in query order. No vector per query.
struct Span {
  std::uint32_t worker = 0;
  std::size_t first = 0, count = 0;
};

// Neighbours a radius batch's lane list holds before it first grows.
constexpr std::size_t kLaneReserve = 64;

}  // namespace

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
    knn_rows_batch(queries, kk, g, capped_knn_options(r, o), rows);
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

NeighborLists PointBvh::radius_batch(std::span<const Vec3> queries, float r, const RadiusOptions& o) const {
  NeighborLists lists;
  radius_batch(queries, r, lists, o);
  return lists;
}

}  // namespace trailbvh
