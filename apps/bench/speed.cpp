// Section 3: speed side by side, single-threaded and on all threads, medians of repeated runs,
// every peer's answers checked against trailbvh's.
#include <fmt/format.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <iostream>

#include "peers.hpp"
#include "trailbvh/parallel.hpp"
#include "trailbvh/point_bvh.hpp"

namespace trailbvh::bench {

#if defined(TRAILBVH_BENCH_EMBREE)
std::unique_ptr<RayPeer> make_embree_rays(EmbreeConfig config);
std::unique_ptr<ClosestPointPeer> make_embree_closest(EmbreeConfig config);
#endif
#if defined(TRAILBVH_BENCH_TINYBVH)
std::unique_ptr<RayPeer> make_tinybvh_rays(int width);
#endif
#if defined(TRAILBVH_BENCH_MANTIS)
std::unique_ptr<ClosestPointPeer> make_mantis();
#endif
#if defined(TRAILBVH_BENCH_PICOTREE)
std::unique_ptr<PointPeer> make_picotree();
#endif
#if defined(TRAILBVH_BENCH_NANOFLANN)
std::unique_ptr<PointPeer> make_nanoflann();
#endif
#if defined(TRAILBVH_BENCH_FLANN)
std::unique_ptr<PointPeer> make_flann();
#endif
#if defined(TRAILBVH_BENCH_CGAL)
std::unique_ptr<PointPeer> make_cgal_knn();
std::unique_ptr<ClosestPointPeer> make_cgal_closest();
#endif
#if defined(TRAILBVH_BENCH_PCL)
std::unique_ptr<PointPeer> make_pcl();
#endif

std::vector<std::unique_ptr<RayPeer>> ray_peers() {
  std::vector<std::unique_ptr<RayPeer>> v;
#if defined(TRAILBVH_BENCH_EMBREE)
  // Embree robust (as this benchmark always ran it), at its defaults, and at HIGH quality.
  for (const auto c : {EmbreeConfig::robust, EmbreeConfig::medium, EmbreeConfig::high})
    v.push_back(make_embree_rays(c));
#endif
#if defined(TRAILBVH_BENCH_TINYBVH)
  // Compiled for AVX2 and FMA: left out on a CPU without them.
  if (__builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma"))
    for (const int width : {8, 4}) v.push_back(make_tinybvh_rays(width));
  else
    progress("tinybvh left out: this CPU has no AVX2 and FMA");
#endif
  return v;
}
std::vector<std::unique_ptr<ClosestPointPeer>> closest_point_peers() {
  std::vector<std::unique_ptr<ClosestPointPeer>> v;
#if defined(TRAILBVH_BENCH_EMBREE)
  for (const auto c : {EmbreeConfig::robust, EmbreeConfig::medium, EmbreeConfig::high})
    v.push_back(make_embree_closest(c));
#endif
#if defined(TRAILBVH_BENCH_CGAL)
  v.push_back(make_cgal_closest());
#endif
#if defined(TRAILBVH_BENCH_MANTIS)
  v.push_back(make_mantis());
#endif
  return v;
}
std::vector<std::unique_ptr<PointPeer>> point_peers() {
  std::vector<std::unique_ptr<PointPeer>> v;
#if defined(TRAILBVH_BENCH_PICOTREE)
  v.push_back(make_picotree());
#endif
#if defined(TRAILBVH_BENCH_NANOFLANN)
  v.push_back(make_nanoflann());
#endif
#if defined(TRAILBVH_BENCH_FLANN)
  v.push_back(make_flann());
#endif
#if defined(TRAILBVH_BENCH_CGAL)
  v.push_back(make_cgal_knn());
#endif
#if defined(TRAILBVH_BENCH_PCL)
  v.push_back(make_pcl());
#endif
  return v;
}

namespace {

struct Config {
  int arity;
  Traversal traversal;
  float spatial_splits = 0.0f;  // BuildOptions::spatial_splits (meshes only)
  [[nodiscard]] std::string name() const {
    return fmt::format("trailbvh arity {} {}{}", arity, to_string(traversal),
                       spatial_splits > 0 ? fmt::format(" spatial {}", spatial_splits) : "");
  }
};
// Every arity under the full stack, the 3-entry short stack and both stackless trails: `trail`
// (Laine's, re-testing the path on a restart) and `trail2` (the recorded path, which does not).
const Config kConfigs[] = {{2, Traversal::stack},  {2, Traversal::short3}, {2, Traversal::trail},
                           {2, Traversal::trail2}, {4, Traversal::stack},  {4, Traversal::short3},
                           {4, Traversal::trail},  {4, Traversal::trail2}, {8, Traversal::stack},
                           {8, Traversal::short3}, {8, Traversal::trail},  {8, Traversal::trail2}};
// The mesh tables add the full stack on trees with spatial splits, at a budget of half as many
// references again as triangles (docs/RESULTS.md, "Spatial splits"). Their answers are checked
// against the first configuration's.
constexpr float kBenchSpatialSplits = 0.5f;
const Config kSpatialConfigs[] = {{2, Traversal::stack, kBenchSpatialSplits},
                                  {4, Traversal::stack, kBenchSpatialSplits},
                                  {8, Traversal::stack, kBenchSpatialSplits}};
// The point tables (closest point, kNN and radius) add best-first at arities 4 and 8: a policy
// for point queries (docs/RESULTS.md, "Best-first closest points").
const Config kBestConfigs[] = {{4, Traversal::best}, {8, Traversal::best}};
// The point tables' configurations without spatial splits: kConfigs, then kBestConfigs.
std::vector<Config> point_configs() {
  std::vector<Config> v(std::begin(kConfigs), std::end(kConfigs));
  v.insert(v.end(), std::begin(kBestConfigs), std::end(kBestConfigs));
  return v;
}
// The mesh tables' configurations: kConfigs (point_configs() for closest points), then
// kSpatialConfigs.
std::vector<Config> mesh_configs(bool points = false) {
  std::vector<Config> v = points ? point_configs() : std::vector<Config>(std::begin(kConfigs), std::end(kConfigs));
  v.insert(v.end(), std::begin(kSpatialConfigs), std::end(kSpatialConfigs));
  return v;
}

// The mesh tables' trees: at each arity the plain tree and the one with spatial splits, built once
// per scene and shared by every configuration that traverses them (stack, short3, trail and trail2
// at one arity traverse one tree). Each row shows its tree's build time.
struct MeshTrees {
  IndexByArity<MeshBvh> plain, split;
  explicit MeshTrees(const TriangleMesh& mesh) : plain(mesh), split(mesh, with_spatial_splits()) {}
  // The trees configuration c is one of (kSpatialConfigs: split).
  [[nodiscard]] const IndexByArity<MeshBvh>& of(const Config& c) const { return c.spatial_splits > 0 ? split : plain; }

 private:
  static BuildOptions with_spatial_splits() {
    BuildOptions b = MeshBvh::default_build_options();
    b.spatial_splits = kBenchSpatialSplits;
    return b;
  }
};

struct Speeds {
  std::string name;
  double one = 0, all = 0, build = -1;
};

// The thread counts each speed is measured on: one, and o.threads unless that is one too.
std::vector<int> thread_counts(const Options& o) {
  return o.threads == 1 ? std::vector<int>{1} : std::vector<int>{1, o.threads};
}

// Rows: every trailbvh configuration, then every peer with its ratio to the best trailbvh one
// (the all-threads columns empty when only one thread was measured).
void speed_rows(Table& t, const std::string& data, const std::string& query, const std::vector<Speeds>& ours,
                const std::vector<Speeds>& peers, const char* unit, double scale) {
  double best_one = 0, best_all = 0;
  for (const auto& s : ours) {
    best_one = std::max(best_one, s.one);
    best_all = std::max(best_all, s.all);
  }
  auto row = [&](const Speeds& s, bool peer) {
    const bool all = s.all > 0;
    t.add({data, query, s.name, fmt_num(s.one / scale, 3) + " " + unit,
           all ? fmt_num(s.all / scale, 3) + " " + unit : "", s.build >= 0 ? fmt_num(s.build * 1000.0, 1) : "",
           peer ? fmt_num(best_one / s.one, 2) : "", peer && all ? fmt_num(best_all / s.all, 2) : ""});
  };
  for (const auto& s : ours) row(s, false);
  for (const auto& s : peers) row(s, true);
}

// Rates from throughputs() over our runs followed by the peers' runs, into their Speeds.
void assign_rates(const std::vector<double>& rates, int threads, std::vector<Speeds>& ours,
                  std::vector<Speeds>& theirs) {
  for (std::size_t i = 0; i < rates.size(); ++i) {
    Speeds& sp = i < ours.size() ? ours[i] : theirs[i - ours.size()];
    (threads == 1 ? sp.one : sp.all) = rates[i];
  }
}

Table ray_speed(const Options& o, const std::vector<MeshScene>& scenes, bool& mismatch) {
  Table t{"Ray casting speed (closest hit, any hit) against Embree and tinybvh",
          "rays_speed",
          {"scene", "query", "library", "1 thread", "all threads", "build ms", "best trailbvh / peer (1 thread)",
           "best trailbvh / peer (all)"},
          {},
          ""};
  auto peers = ray_peers();
  for (const auto& s : scenes) {
    const auto rays = primary_rays(s, o.speed_width, o.speed_height);
    // Every configuration and peer is built first and then timed round by round (throughputs()),
    // as the point table is, so that a slow spell of the machine falls on all of them.
    std::vector<Speeds> hit_ours, any_ours, hit_peers, any_peers;
    progress(fmt::format("speed: {} rays, building trailbvh's trees", s.name));
    const MeshTrees trees(s.mesh);
    std::vector<std::function<void(std::size_t)>> hit_runs, any_runs;
    std::vector<Hit> reference;
    std::vector<Ray> secondary;
    for (const Config& c : mesh_configs()) {
      const IndexByArity<MeshBvh>& tree_of = trees.of(c);
      const MeshBvh* bvh = &tree_of(c.arity);
      if (reference.empty()) {
        reference = bvh->intersect_batch(rays, {.traversal = Traversal::stack, .threads = o.threads});
        secondary = secondary_rays(s, rays, reference);
      } else if (c.spatial_splits > 0) {
        // The same triangle at the same t, every ray (the triangles are tested as without splits).
        const auto hits = bvh->intersect_batch(rays, {.traversal = c.traversal, .threads = o.threads});
        if (!agree_within(s.name, c.name(), "ray", rays.size(), 0.0, [&](std::size_t i) -> std::string {
              if (hits[i].prim == reference[i].prim && (hits[i].prim < 0 || hits[i].t == reference[i].t)) return {};
              return fmt::format("trailbvh prim {} t {} / {} prim {} t {}", reference[i].prim, reference[i].t, c.name(),
                                 hits[i].prim, hits[i].t);
            }))
          mismatch = true;
      }
      hit_ours.push_back(Speeds{c.name(), 0, 0, tree_of.seconds(c.arity)});
      any_ours.push_back(Speeds{c.name(), 0, 0, -1});
      const RayOptions ro{.traversal = c.traversal};
      hit_runs.emplace_back([&rays, bvh, ro](std::size_t i) { (void)bvh->intersect(rays[i], ro); });
      any_runs.emplace_back([&secondary, bvh, ro](std::size_t i) { (void)bvh->occluded(secondary[i], ro); });
    }
    for (auto& p : peers) {
      progress(fmt::format("speed: {} rays, building and checking {}", s.name, p->name));
      const double build = p->build(s.mesh);
      std::vector<std::int32_t> prim(rays.size());
      std::vector<float> tt(rays.size());
      for (std::size_t i = 0; i < rays.size(); ++i) p->intersect(rays[i], prim[i], tt[i]);
      if (!hits_agree(s.name, p->name, reference, prim, tt, p->allowed_mismatch)) mismatch = true;
      hit_peers.push_back(Speeds{p->name, 0, 0, build});
      any_peers.push_back(Speeds{p->name, 0, 0, -1});
      hit_runs.emplace_back([&rays, peer = p.get()](std::size_t i) {
        std::int32_t prim;
        float tt;
        peer->intersect(rays[i], prim, tt);
      });
      any_runs.emplace_back([&secondary, peer = p.get()](std::size_t i) { (void)peer->occluded(secondary[i]); });
    }
    for (int threads : thread_counts(o)) {
      progress(
          fmt::format("speed: {} rays, {} runs on {} thread(s), round by round", s.name, hit_runs.size(), threads));
      assign_rates(throughputs(o, rays.size(), threads, hit_runs), threads, hit_ours, hit_peers);
      assign_rates(throughputs(o, secondary.size(), threads, any_runs), threads, any_ours, any_peers);
    }
    speed_rows(t, s.name, "closest hit (primary)", hit_ours, hit_peers, "Mrays/s", 1e6);
    speed_rows(t, s.name, "any hit (secondary)", any_ours, any_peers, "Mrays/s", 1e6);
  }
  t.note = fmt::format(
      "{}x{} primary rays and one diffuse secondary ray per hit (any hit). Build times: "
      "trailbvh's binned SAH (and collapse) on all threads; Embree on its own threads, robust (watertight, as "
      "earlier reports ran it; it builds no spatial splits then), at its defaults (MEDIUM) and at HIGH quality "
      "(spatial splits); the last two are not robust, and up to 0.1 % of their hits may differ on shared edges. "
      "tinybvh: BVH8_CPU and BVH4_CPU converted from its BuildHQ (SBVH) tree; not watertight either "
      "(0.1 % allowed). "
      "Ratios above 1: trailbvh faster. Every configuration and peer of a scene is timed round by round (one run "
      "of each per round, the median of the rounds), each timed run after an untimed run of the same library.",
      o.speed_width, o.speed_height);
  return t;
}

Table closest_speed(const Options& o, const std::vector<MeshScene>& scenes, bool& mismatch) {
  Table t{"Closest point speed",
          "closest_speed",
          {"scene", "query", "library", "1 thread", "all threads", "build ms", "best trailbvh / peer (1 thread)",
           "best trailbvh / peer (all)"},
          {},
          ""};
  auto peers = closest_point_peers();
  const std::size_t nq = o.quick ? 20000 : 100000;
  for (const auto& s : scenes) {
    // Near the surface, and uniform in a box 10x the mesh's (far from it, Mantis's benchmark).
    const std::vector<Vec3> sets[2] = {near_surface_queries(s.mesh, nq, 11), far_queries(s.mesh, nq, 13)};
    const char* names[2] = {"closest point (near)", "closest point (far)"};
    const double diagonal = mesh_bounds(s.mesh).extent().norm();
    // Built first, then timed round by round per query set (throughputs()), as the ray table.
    std::vector<Speeds> ours[2], theirs[2];
    std::vector<std::function<void(std::size_t)>> runs[2];
    progress(fmt::format("speed: {} closest point, building trailbvh's trees", s.name));
    const MeshTrees trees(s.mesh);
    std::vector<double> reference[2];
    for (const Config& c : mesh_configs(true)) {
      const IndexByArity<MeshBvh>& tree_of = trees.of(c);
      const MeshBvh* bvh = &tree_of(c.arity);
      ClosestPointOptions co;
      co.traversal = c.traversal;
      for (int k = 0; k < 2; ++k) {
        const auto& qs = sets[k];
        if (reference[k].empty()) {
          for (const auto& q : qs) reference[k].push_back(bvh->closest_point(q, co).distance_squared);
        } else if (c.spatial_splits > 0) {
          const bool ok = agree_within(fmt::format("{} {}", s.name, names[k]), c.name(), "query", qs.size(), 0.0,
                                       [&](std::size_t i) -> std::string {
                                         const double d2 = bvh->closest_point(qs[i], co).distance_squared;
                                         if (d2 == reference[k][i]) return {};
                                         return fmt::format("trailbvh {} / {} {}", reference[k][i], c.name(), d2);
                                       });
          if (!ok) mismatch = true;
        }
        ours[k].push_back(Speeds{c.name(), 0, 0, tree_of.seconds(c.arity)});
        runs[k].emplace_back([&qs, bvh, co](std::size_t i) { (void)bvh->closest_point(qs[i], co); });
      }
    }
    for (auto& p : peers) {
      if (p->slow_build && s.mesh.size() > o.slow_build_triangles) {
        progress(fmt::format("speed: {} closest point, {} left out: {} triangles, over --slow-build-triangles {}",
                             s.name, p->name, s.mesh.size(), o.slow_build_triangles));
        continue;
      }
      progress(fmt::format("speed: {} closest point, building and checking {}", s.name, p->name));
      const double build = p->build(s.mesh);
      if (p->slow_build) progress(fmt::format("speed: {}: {} built in {:.1f} s", s.name, p->name, build));
      for (int k = 0; k < 2; ++k) {
        const auto& qs = sets[k];
        const bool ok =
            agree_within(fmt::format("{} {}", s.name, names[k]), p->name, "query", qs.size(), p->allowed_mismatch,
                         [&](std::size_t i) -> std::string {
                           const double d2 = p->distance_squared(qs[i]);
                           if (close_d2(d2, reference[k][i]) ||
                               std::abs(std::sqrt(d2) - std::sqrt(reference[k][i])) <= p->tolerance * diagonal)
                             return {};
                           return fmt::format("trailbvh {} / {} {}", reference[k][i], p->name, d2);
                         });
        if (!ok) mismatch = true;
        theirs[k].push_back(Speeds{p->name, 0, 0, build});
        runs[k].emplace_back([&qs, peer = p.get()](std::size_t i) { (void)peer->distance_squared(qs[i]); });
      }
    }
    for (int k = 0; k < 2; ++k)
      for (int threads : thread_counts(o)) {
        progress(fmt::format("speed: {} {}, {} runs on {} thread(s), round by round", s.name, names[k], runs[k].size(),
                             threads));
        assign_rates(throughputs(o, sets[k].size(), threads, runs[k]), threads, ours[k], theirs[k]);
      }
    for (int k = 0; k < 2; ++k) speed_rows(t, s.name, names[k], ours[k], theirs[k], "Mq/s", 1e6);
  }
  t.note = fmt::format(
      "{} queries per scene and set: near the surface (within 1 % of the box diagonal), and far (uniform in a box "
      "10x the mesh's, same centre). Embree and CGAL compute the point on a triangle with trailbvh's "
      "double-precision routine, so that comparison is of the traversal; Mantis computes in float (its distances "
      "are checked to 1e-6 of the box diagonal) and is built only on meshes of at most {} triangles; its build "
      "time is its preprocessing, on all cores. Every configuration and peer of a scene and set is timed round by "
      "round (one run of each per round, the median of the rounds), each timed run after an untimed run of the "
      "same library.",
      nq, o.slow_build_triangles);
  return t;
}

Table point_speed(const Options& o, const std::vector<PointSet>& sets, bool& mismatch) {
  Table t{"kNN and radius search speed",
          "points_speed",
          {"data", "query", "library", "1 thread", "all threads", "build ms", "best trailbvh / peer (1 thread)",
           "best trailbvh / peer (all)"},
          {},
          ""};
  auto peers = point_peers();
  for (const auto& set : sets) {
    const IndexByArity<PointBvh> tree_of(set.points);
    std::vector<double> peer_builds;
    for (auto& p : peers) peer_builds.push_back(p->build(set.points));
    const auto& qs = set.queries;
    const float r = radius_for_30(tree_of(2), qs);
    struct Query {
      std::string name;
      std::size_t k;  // 0: radius
    };
    for (const Query& q : {Query{"kNN k=1", 1}, Query{"kNN k=10", 10}, Query{"kNN k=50", 50},
                           Query{fmt::format("radius r={:.4g}", r), 0}}) {
      // Every trailbvh configuration and every peer, as one list of runs timed round by round
      // (throughputs()): results into reused per-thread buffers, no allocation per query.
      std::vector<Speeds> ours, theirs;
      std::vector<std::function<void(std::size_t)>> runs;
      for (const Config& c : point_configs()) {
        const PointBvh& bvh = tree_of(c.arity);
        ours.push_back(Speeds{c.name(), 0, 0, tree_of.seconds(c.arity)});
        KnnOptions ko;
        ko.traversal = c.traversal;
        RadiusOptions ro;
        ro.traversal = c.traversal;
        runs.emplace_back([&qs, &bvh, ko, ro, k = q.k, r](std::size_t i) {
          thread_local std::vector<Neighbor> out;
          if (k) {
            if (out.size() < k) out.resize(k);
            (void)bvh.knn(qs[i], k, out, ko);
          } else {
            bvh.radius(qs[i], r, out, ro);
          }
        });
      }
      for (std::size_t pi = 0; pi < peers.size(); ++pi) {
        auto& p = peers[pi];
        if (!q.k && !p->radius) continue;
        progress(fmt::format("speed: {} {}, checking {}", set.name, q.name, p->name));
        // Every 7th query, each neighbour's distance.
        std::vector<float> d2;
        const bool ok =
            agree_within(fmt::format("{} {}", set.name, q.name), p->name, "query", (qs.size() + 6) / 7, 0.0,
                         [&](std::size_t j) -> std::string {
                           const std::size_t i = 7 * j;
                           const auto mine = q.k ? tree_of(2).knn(qs[i], q.k) : tree_of(2).radius(qs[i], r);
                           if (q.k)
                             p->knn(qs[i], q.k, d2);
                           else
                             p->radius(qs[i], r, d2);
                           bool same = d2.size() == mine.size();
                           for (std::size_t n = 0; same && n < d2.size(); ++n)
                             same = close_d2(d2[n], mine[n].distance_squared);
                           if (same) return {};
                           return fmt::format("(query {}) {} neighbours / {} {}", i, mine.size(), p->name, d2.size());
                         });
        if (!ok) mismatch = true;
        theirs.push_back(Speeds{p->name, 0, 0, peer_builds[pi]});
        runs.emplace_back([&qs, peer = p.get(), k = q.k, r](std::size_t i) {
          thread_local std::vector<float> out;
          if (k)
            peer->knn(qs[i], k, out);
          else
            peer->radius(qs[i], r, out);
        });
      }
      for (int threads : thread_counts(o)) {
        progress(fmt::format("speed: {} {}, {} runs on {} thread(s), round by round", set.name, q.name, runs.size(),
                             threads));
        assign_rates(throughputs(o, qs.size(), threads, runs), threads, ours, theirs);
      }
      speed_rows(t, set.name, q.name, ours, theirs, "Mq/s", 1e6);
    }
  }
  t.note =
      "Queries as in the overvisit table. Answers of every peer are compared with trailbvh's on every 7th "
      "query (squared distances, relative 1e-5). Every configuration and peer of a row group is timed round by "
      "round (one run of each per round, the median of the rounds), so a slow spell of the machine falls on all; "
      "each timed run follows an untimed run of the same library.";
  return t;
}

}  // namespace

// Memory: what each index holds once built and the most its build allocated at once, per point
// or triangle, for trailbvh at every arity and for the peers that report it.
Table memory_table(const std::vector<MeshScene>& scenes, const std::vector<PointSet>& sets) {
  Table t{"Memory of the indexes",
          "memory",
          {"data", "primitives", "library", "index bytes", "bytes / primitive", "build peak bytes / primitive"},
          {},
          ""};
  auto row = [&](const std::string& data, std::size_t n, const std::string& lib, const MemoryUse& m) {
    const double per = n ? 1.0 / static_cast<double>(n) : 0.0;
    t.add({data, std::to_string(n), lib, std::to_string(m.index), fmt_num(static_cast<double>(m.index) * per, 1),
           m.build_peak == MemoryUse::kUnknown ? "n/a" : fmt_num(static_cast<double>(m.build_peak) * per, 1)});
  };
  // trailbvh at every arity, one build thread: Index is PointBvh or MeshBvh, built from `input`.
  auto ours = [&]<class Index>(const std::string& data, const auto& input, std::size_t n, const char* copied) {
    for (int arity : {2, 4, 8}) {
      BuildOptions b = Index::default_build_options();
      b.arity = arity;
      b.threads = 1;
      std::unique_ptr<Index> index;
      const std::size_t peak = heap_peak_of([&] { index = std::make_unique<Index>(input, b); });
      row(data, n, fmt::format("trailbvh arity {} ({} copied in)", arity, copied),
          MemoryUse{index->memory_bytes(), peak});
    }
  };
  for (const auto& set : sets) {
    ours.template operator()<PointBvh>(set.name, set.points, set.points.size(), "points");
    for (auto& p : point_peers()) {
      if (!p->memory) continue;
      progress(fmt::format("memory: {} {}", set.name, p->name));
      (void)p->build(set.points);
      row(set.name, set.points.size(), p->name + " (points not counted)", p->memory());
    }
  }
  for (const auto& s : scenes) {
    ours.template operator()<MeshBvh>(s.name, s.mesh, s.mesh.size(), "triangles");
    for (auto& p : ray_peers()) {
      if (!p->memory) continue;
      progress(fmt::format("memory: {} {}", s.name, p->name));
      (void)p->build(s.mesh);
      row(s.name, s.mesh.size(), p->name + " (its vertex and index buffers counted)", p->memory());
    }
  }
  t.note =
      "Index bytes: what the built index holds (trailbvh: memory_bytes(), with its copy of the points or of the "
      "triangles in leaf order; nanoflann and FLANN: usedMemory(), without the caller's points, which they reference; "
      "Embree: its memory monitor, with the vertex and index buffers it was given). Build peak: the most the build "
      "allocated at once above what was allocated before it (trailbvh: every operator new; Embree: its monitor; "
      "nanoflann and FLANN: n/a, their pool allocators call malloc, which this count does not see), one build thread "
      "for trailbvh.";
  return t;
}

std::vector<Table> speed_tables(const Options& o, const std::vector<MeshScene>& scenes,
                                const std::vector<PointSet>& sets, bool& mismatch) {
  std::vector<Table> t;
  auto wanted = [&](const char* table) { return o.speed_tables.find(table) != std::string::npos; };
  if (wanted("rays")) t.push_back(ray_speed(o, scenes, mismatch));
  if (wanted("closest")) t.push_back(closest_speed(o, scenes, mismatch));
  if (wanted("points")) t.push_back(point_speed(o, sets, mismatch));
  if (wanted("memory")) t.push_back(memory_table(scenes, sets));
  return t;
}

}  // namespace trailbvh::bench
