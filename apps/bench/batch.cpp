// Section 4: interleaved batches. Every batch call keeps `interleave` (G) queries in flight per
// thread (traverse_interleaved). Two tables: one-thread throughput against G for each policy and
// arity, with the traversal state a thread keeps; and the best batch configuration (and the best
// one with a trail policy) against the peers, measured in the same run.
#include <fmt/format.h>

#include <algorithm>
#include <iostream>

#include "peers.hpp"
#include "trailbvh/parallel.hpp"
#include "trailbvh/point_bvh.hpp"

namespace trailbvh::bench {
namespace {

const int kGroups[] = {1, 4, 8, 16, 32, 64};

struct Config {
  int arity;
  Traversal traversal;
};
// Every arity's full stack, short3 and both stackless trails (trail2 above arity 2 too, since it
// keeps the pop level's next child there: docs/TRAILS.md, "The pop level's next child").
const Config kConfigs[] = {{2, Traversal::stack},  {2, Traversal::short3}, {2, Traversal::trail},
                           {2, Traversal::trail2}, {4, Traversal::stack},  {4, Traversal::short3},
                           {4, Traversal::trail},  {4, Traversal::trail2}, {8, Traversal::stack},
                           {8, Traversal::short3}, {8, Traversal::trail},  {8, Traversal::trail2}};

bool is_trail(Traversal t) { return t != Traversal::stack; }

// One batch query type on one data set: run(arity, traversal, G, threads) answers all n queries.
struct BatchQuery {
  std::string data, query;
  std::size_t n;
  std::function<void(int, Traversal, int, int)> run;
};

// The best configuration found by the sweep, and its throughput.
struct Best {
  Config c{2, Traversal::stack};
  int g = 1;
  double one = 0;
  [[nodiscard]] std::string name() const {
    return fmt::format("trailbvh batch arity {} {} G={}", c.arity, to_string(c.traversal), g);
  }
};

double batch_rate(const Options& o, const BatchQuery& q, const Config& c, int g, int threads) {
  const double s = median_seconds(o.repeats, [&] { q.run(c.arity, c.traversal, g, threads); });
  return static_cast<double>(q.n) / std::max(s, 1e-12);
}

// The sweep's rows for q; returns the best configuration overall and the best trail one.
std::pair<Best, Best> sweep(const Options& o, const BatchQuery& q, Table& t) {
  Best best, best_trail;
  for (const Config& c : kConfigs) {
    progress(fmt::format("batch: {} {}, arity {} {}", q.data, q.query, c.arity, to_string(c.traversal)));
    const std::size_t state = traversal_state_bytes(c.traversal, c.arity);
    std::vector<std::string> row{q.data, q.query, std::to_string(c.arity), to_string(c.traversal),
                                 std::to_string(state)};
    double row_best = 0, at_one = 0;
    int row_g = 1;
    for (int g : kGroups) {
      const double r = batch_rate(o, q, c, g, 1);
      if (g == 1) at_one = r;
      row.push_back(fmt_num(r / 1e6, 3));
      if (r > row_best) row_best = r, row_g = g;
      if (r > best.one) best = Best{c, g, r};
      if (is_trail(c.traversal) && r > best_trail.one) best_trail = Best{c, g, r};
    }
    row.push_back(fmt_num(row_best / at_one, 2));
    row.push_back(std::to_string(row_g));
    row.push_back(std::to_string(state * static_cast<std::size_t>(row_g)));
    t.add(std::move(row));
  }
  return {best, best_trail};
}

// A peer's throughput on one and on all threads.
struct PeerRun {
  std::string name;
  std::function<double(int threads)> rate;
};

// The comparison rows for q: the two best batch configurations, then every peer with the ratio
// of the best trailbvh batch (and of the best trail one) to it.
void compare(const Options& o, const BatchQuery& q, const Best& best, const Best& trail,
             const std::vector<PeerRun>& peers, Table& t) {
  const double best_all = batch_rate(o, q, best.c, best.g, o.threads);
  const double trail_all = batch_rate(o, q, trail.c, trail.g, o.threads);
  t.add({q.data, q.query, best.name(), fmt_num(best.one / 1e6, 3), fmt_num(best_all / 1e6, 3),
         fmt_num(best_all / best.one, 2), "", "", ""});
  t.add({q.data, q.query, trail.name() + " (best trail policy)", fmt_num(trail.one / 1e6, 3),
         fmt_num(trail_all / 1e6, 3), fmt_num(trail_all / trail.one, 2), "", "", ""});
  for (const auto& p : peers) {
    progress(fmt::format("batch: {} {}, {}", q.data, q.query, p.name));
    const double one = p.rate(1), all = p.rate(o.threads);
    t.add({q.data, q.query, p.name, fmt_num(one / 1e6, 3), fmt_num(all / 1e6, 3), fmt_num(all / one, 2),
           fmt_num(best.one / one, 2), fmt_num(trail.one / one, 2), fmt_num(best_all / all, 2)});
  }
}

// Rays in chunks of 256 per stream call, the chunks spread over the threads.
template <class F>
double stream_rate(const Options& o, std::size_t n, int threads, F&& chunk) {
  constexpr std::size_t kChunk = 256;
  const std::size_t chunks = (n + kChunk - 1) / kChunk;
  return throughput(o, chunks, threads, [&](std::size_t c) { chunk(c * kChunk, std::min(n, (c + 1) * kChunk)); }) *
         static_cast<double>(n) / static_cast<double>(chunks);
}

}  // namespace

std::vector<Table> batch_tables(const Options& o, const std::vector<MeshScene>& scenes,
                                const std::vector<PointSet>& sets, bool& mismatch) {
  std::vector<std::string> sweep_header{"data", "query", "arity", "traversal", "state bytes / query"};
  for (int g : kGroups) sweep_header.push_back(fmt::format("G={} (Mq/s)", g));
  sweep_header.insert(sweep_header.end(), {"best / G=1", "best G", "state bytes / thread at best G"});
  Table sw{"Interleaved batches: one-thread throughput against the queries in flight per thread (G)",
           "batch_sweep",
           sweep_header,
           {},
           ""};
  Table cmp{"Interleaved batches against the peers",
            "batch_peers",
            {"data", "query", "library", "1 thread (M/s)", "all threads (M/s)", "all / 1 thread",
             "best trailbvh batch / peer (1 thread)", "best trail-policy batch / peer (1 thread)",
             "best trailbvh batch / peer (all)"},
            {},
            ""};

  // Points: kNN k = 1, 10, 50 and radius search (about 30 neighbours).
  auto point_peer_list = point_peers();
  for (const auto& set : sets) {
    if (!o.batch_data.empty() && o.batch_data.find(set.name) == std::string::npos) continue;
    const IndexByArity<PointBvh> tree_of(set.points);
    for (auto& p : point_peer_list) (void)p->build(set.points);
    const auto& qs = set.queries;
    const float r = radius_for_30(tree_of(2), qs);
    for (std::size_t k : {std::size_t{1}, std::size_t{10}, std::size_t{50}, std::size_t{0}}) {
      // Reused outputs, as a caller of the batch calls would keep them.
      std::vector<Neighbor> table(k ? qs.size() * k : 0);
      NeighborLists lists;
      BatchQuery q{set.name, k ? fmt::format("kNN k={}", k) : fmt::format("radius r={:.4g}", r), qs.size(),
                   [&](int arity, Traversal t, int g, int threads) {
                     if (k) {
                       KnnOptions ko;
                       ko.traversal = t, ko.interleave = g, ko.threads = threads;
                       tree_of(arity).knn_batch(qs, k, table, ko);
                     } else {
                       RadiusOptions ro;
                       ro.traversal = t, ro.interleave = g, ro.threads = threads;
                       tree_of(arity).radius_batch(qs, r, lists, ro);
                     }
                   }};
      const auto [best, trail] = sweep(o, q, sw);
      std::vector<PeerRun> peers;
      for (auto& p : point_peer_list) {
        if (!k && !p->radius) continue;
        peers.push_back({p->name + " (one query a call)", [&o, &qs, &p, k, r](int threads) {
                           return throughput(o, qs.size(), threads, [&](std::size_t i) {
                             thread_local std::vector<float> out;
                             if (k)
                               p->knn(qs[i], k, out);
                             else
                               p->radius(qs[i], r, out);
                           });
                         }});
      }
      compare(o, q, best, trail, peers, cmp);
    }
  }

  // Meshes: closest hit (primary rays), any hit (secondary rays), closest point near the surface.
  auto ray_peer_list = ray_peers();
  auto cp_peer_list = closest_point_peers();
  std::erase_if(cp_peer_list, [](const auto& p) { return p->slow_build; });  // Mantis: in the speed table only
  const std::size_t ncp = o.quick ? 20000 : 100000;
  for (const auto& s : scenes) {
    if (!o.batch_data.empty() && o.batch_data.find(s.name) == std::string::npos) continue;
    const IndexByArity<MeshBvh> tree_of(s.mesh);
    const auto rays = primary_rays(s, o.speed_width, o.speed_height);
    const auto reference = tree_of(2).intersect_batch(rays, {.threads = o.threads});
    const auto secondary = secondary_rays(s, rays, reference);
    const auto cps = near_surface_queries(s.mesh, ncp, 11);
    for (auto& p : ray_peer_list) (void)p->build(s.mesh);
    for (auto& p : cp_peer_list) (void)p->build(s.mesh);
    std::vector<Hit> hits(rays.size());
    std::vector<std::uint8_t> blocked(secondary.size());
    std::vector<ClosestPoint> closest(cps.size());

    BatchQuery hit{s.name, "closest hit (primary)", rays.size(), [&](int arity, Traversal t, int g, int threads) {
                     tree_of(arity).intersect_batch(rays, hits, {.traversal = t, .threads = threads, .interleave = g});
                   }};
    auto [hb, ht] = sweep(o, hit, sw);
    std::vector<PeerRun> hit_peers;
    for (auto& p : ray_peer_list) {
      hit_peers.push_back({p->name + " (one ray a call)", [&o, &rays, &p](int threads) {
                             return throughput(o, rays.size(), threads, [&](std::size_t i) {
                               std::int32_t prim;
                               float tt;
                               p->intersect(rays[i], prim, tt);
                             });
                           }});
      if (!p->intersect_stream) continue;
      std::vector<std::int32_t> prim(rays.size());
      std::vector<float> tt(rays.size());
      p->intersect_stream(rays, prim, tt);
      if (!hits_agree(s.name, p->stream_name, reference, prim, tt, p->allowed_mismatch)) mismatch = true;
      hit_peers.push_back({p->stream_name, [&o, &rays, &p](int threads) {
                             thread_local std::vector<std::int32_t> pr;
                             thread_local std::vector<float> t;
                             return stream_rate(o, rays.size(), threads, [&](std::size_t b, std::size_t e) {
                               pr.resize(e - b), t.resize(e - b);
                               p->intersect_stream(std::span(rays).subspan(b, e - b), pr, t);
                             });
                           }});
    }
    compare(o, hit, hb, ht, hit_peers, cmp);

    BatchQuery any{s.name, "any hit (secondary)", secondary.size(), [&](int arity, Traversal t, int g, int threads) {
                     tree_of(arity).occluded_batch(secondary, blocked,
                                                   {.traversal = t, .threads = threads, .interleave = g});
                   }};
    auto [ab, at] = sweep(o, any, sw);
    std::vector<PeerRun> any_peers;
    for (auto& p : ray_peer_list) {
      any_peers.push_back({p->name + " (one ray a call)", [&o, &secondary, &p](int threads) {
                             return throughput(o, secondary.size(), threads,
                                               [&](std::size_t i) { (void)p->occluded(secondary[i]); });
                           }});
      if (!p->occluded_stream) continue;
      any_peers.push_back({p->stream_name, [&o, &secondary, &p](int threads) {
                             thread_local std::vector<std::uint8_t> bl;
                             return stream_rate(o, secondary.size(), threads, [&](std::size_t b, std::size_t e) {
                               bl.resize(e - b);
                               p->occluded_stream(std::span(secondary).subspan(b, e - b), bl);
                             });
                           }});
    }
    compare(o, any, ab, at, any_peers, cmp);

    BatchQuery cp{s.name, "closest point", cps.size(), [&](int arity, Traversal t, int g, int threads) {
                    ClosestPointOptions co;
                    co.traversal = t, co.interleave = g, co.threads = threads;
                    tree_of(arity).closest_point_batch(cps, closest, co);
                  }};
    auto [cb, ct] = sweep(o, cp, sw);
    std::vector<PeerRun> cp_peers;
    for (auto& p : cp_peer_list)
      cp_peers.push_back({p->name + " (one query a call)", [&o, &cps, &p](int threads) {
                            return throughput(o, cps.size(), threads,
                                              [&](std::size_t i) { (void)p->distance_squared(cps[i]); });
                          }});
    compare(o, cp, cb, ct, cp_peers, cmp);
  }
  sw.note = fmt::format(
      "One thread, the batch calls (knn_batch, radius_batch, intersect_batch, occluded_batch, closest_point_batch) "
      "into reused outputs, G = options.interleave. State bytes: traversal_state_bytes() of one query; a thread "
      "keeps G of them. Queries and rays as in the speed tables; every G gives the same answers (tested).");
  cmp.note = fmt::format(
      "The best batch configuration of the sweep above (and the best with a short stack or stackless trail), "
      "measured again on all threads ({} = all), against each peer in the same run. nanoflann, FLANN, CGAL, PCL and "
      "Embree's rtcIntersect1/rtcOccluded1/rtcPointQuery answer one query a call (reused per-thread buffers); "
      "Embree's stream calls take 256 rays a call. The stream's answers are checked against trailbvh's; the "
      "single-query peers are checked in the speed tables.",
      o.threads);
  return {sw, cmp};
}

}  // namespace trailbvh::bench
