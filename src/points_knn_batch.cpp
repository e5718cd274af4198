// PointBvh::knn_batch and knn_rows_batch (which radius_batch's bounded form shares), apart from
// the single queries in points.cpp and the radius batch: each query's batch instantiates its own
// traversals (every policy x arity), so the files compile side by side.
#include <algorithm>
#include <limits>
#include <vector>

#include "batch.hpp"
#include "dispatch.hpp"
#include "trailbvh/error.hpp"
#include "trailbvh/point_bvh.hpp"

namespace trailbvh {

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

}  // namespace trailbvh
