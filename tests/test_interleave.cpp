// Interleaved batches (traverse_interleaved): every batch answer, counter and leaf visit equals
// the single-query traversal's, for every policy, arity and number of queries in flight.
#include <gtest/gtest.h>

#include <set>
#include <string>
#include <vector>

#include "test_util.hpp"
#include "trailbvh/error.hpp"
#include "trailbvh/mesh_bvh.hpp"
#include "trailbvh/point_bvh.hpp"
#include "trailbvh/random.hpp"
#include "trailbvh/scene/procedural.hpp"
#include "trailbvh/traversal/engine.hpp"

using namespace trailbvh;

namespace {

// 0: automatic (1 for these small indexes, see AutomaticGroupSize).
const int kGroups[] = {0, 1, 4, 8, 16, 32, 64};

// The counters of two runs agree on everything summed (max_stack_depth is a maximum).
void expect_same_counts(const TraversalStats& a, const TraversalStats& b, const std::string& label) {
  EXPECT_EQ(a.queries, b.queries) << label;
  EXPECT_EQ(a.nodes_visited, b.nodes_visited) << label;
  EXPECT_EQ(a.box_tests, b.box_tests) << label;
  EXPECT_EQ(a.leaves_visited, b.leaves_visited) << label;
  EXPECT_EQ(a.prim_tests, b.prim_tests) << label;
  EXPECT_EQ(a.restarts, b.restarts) << label;
  EXPECT_EQ(a.stack_pushes, b.stack_pushes) << label;
  EXPECT_EQ(a.stack_pops, b.stack_pops) << label;
  EXPECT_EQ(a.max_stack_depth, b.max_stack_depth) << label;
}

std::string label_of(int arity, Traversal t, int g, int threads) {
  return "arity " + std::to_string(arity) + " " + to_string(t) + " G" + std::to_string(g) + " threads " +
         std::to_string(threads);
}

std::vector<Ray> random_rays(std::size_t n, std::uint64_t seed) {
  Rng rng(seed);
  std::vector<Ray> rays;
  for (std::size_t i = 0; i < n; ++i) {
    const Vec3 o(rng.uniform(-1.5f, 1.5f), rng.uniform(-1.5f, 1.5f), rng.uniform(-1.5f, 1.5f));
    const Vec3 target(rng.uniform(-0.5f, 0.5f), rng.uniform(-0.5f, 0.5f), rng.uniform(-0.5f, 0.5f));
    // Every fourth ray is short, so that some any-hit rays miss and some closest hits are cut.
    rays.emplace_back(o, target - o, 0.0f, i % 4 == 0 ? 0.5f : std::numeric_limits<float>::infinity());
  }
  return rays;
}

}  // namespace

TEST(Interleave, PointBatchesEqualSingleQueries) {
  for (auto dist : {scene::PointDistribution::clustered, scene::PointDistribution::duplicates}) {
    const auto pts = scene::points(dist, 3000, 21);
    auto qs = scene::points(scene::PointDistribution::uniform, 150, 22);
    qs.insert(qs.end(), pts.begin(), pts.begin() + 50);  // on data points: ties at distance 0
    for (int arity : {2, 4, 8}) {
      BuildOptions b = PointBvh::default_build_options();
      b.arity = arity;
      b.max_leaf_size = 8;  // deeper trees: more restarts and stack traffic
      const PointBvh bvh(pts, b);
      for (Traversal t : kAllTraversals) {
        // The single-query answers and counters, once per traversal.
        const std::size_t k = 10;
        const float r = 0.04f;
        std::vector<std::vector<Neighbor>> knn1, rad1, cap1;
        TraversalStats single, single_capped;
        for (const Vec3& q : qs) {
          KnnOptions ko;
          ko.traversal = t;
          ko.stats = &single;
          knn1.push_back(bvh.knn(q, k, ko));
          RadiusOptions ro;
          ro.traversal = t;
          rad1.push_back(bvh.radius(q, r, ro));
          ro.max_count = 5;
          ro.stats = &single_capped;
          cap1.push_back(bvh.radius(q, r, ro));
        }
        EXPECT_EQ(single_capped.queries, qs.size()) << "each capped radius query counted once";
        for (int g : kGroups) {
          for (int threads : {1, 2}) {
            if (threads == 2 && g != 8) continue;
            const std::string label = std::string(scene::to_string(dist)) + " " + label_of(arity, t, g, threads);
            KnnOptions ko;
            ko.traversal = t;
            ko.interleave = g;
            ko.threads = threads;
            TraversalStats batch;
            ko.stats = &batch;
            std::vector<Neighbor> table(qs.size() * k);
            bvh.knn_batch(qs, k, table, ko);
            expect_same_counts(batch, single, label + " kNN");
            ko.stats = nullptr;  // without counters (G = 1: traverse() query after query, no observer)
            std::vector<Neighbor> table_plain(qs.size() * k);
            bvh.knn_batch(qs, k, table_plain, ko);
            ASSERT_EQ(table_plain, table) << label << " kNN without counters";
            RadiusOptions ro;
            ro.traversal = t;
            ro.interleave = g;
            ro.threads = threads;
            const NeighborLists lists = bvh.radius_batch(qs, r, ro);
            ro.max_count = 5;
            TraversalStats batch_capped;
            ro.stats = &batch_capped;
            const NeighborLists capped = bvh.radius_batch(qs, r, ro);
            expect_same_counts(batch_capped, single_capped, label + " max_count");
            for (std::size_t i = 0; i < qs.size(); ++i) {
              const std::vector<Neighbor> row(table.begin() + static_cast<std::ptrdiff_t>(i * k),
                                              table.begin() + static_cast<std::ptrdiff_t>(i * k + knn1[i].size()));
              ASSERT_EQ(row, knn1[i]) << label << " kNN query " << i;
              const auto got = lists[i];
              ASSERT_EQ(std::vector<Neighbor>(got.begin(), got.end()), rad1[i]) << label << " radius query " << i;
              const auto gc = capped[i];
              ASSERT_EQ(std::vector<Neighbor>(gc.begin(), gc.end()), cap1[i]) << label << " max_count query " << i;
            }
          }
        }
      }
    }
    // And the single-query answers are the brute force's (the default traversal).
    const PointBvh bvh(pts);
    for (std::size_t i = 0; i < qs.size(); i += 10)
      ASSERT_EQ(bvh.knn_batch(std::span(&qs[i], 1), 10).neighbors, test_util::brute_force_knn(pts, qs[i], 10));
  }
}

TEST(Interleave, MeshBatchesEqualSingleQueries) {
  TriangleMesh mesh = scene::random_triangles(2000, 31, 0.08f);
  scene::append(mesh, scene::sphere(Vec3(0.2f, 0.1f, 0.0f), 0.3f));
  const auto rays = random_rays(300, 32);
  const auto qs = scene::points(scene::PointDistribution::uniform, 200, 33);
  for (int arity : {2, 4, 8}) {
    BuildOptions b;
    b.arity = arity;
    const MeshBvh bvh(mesh, b);
    for (Traversal t : kAllTraversals) {
      std::vector<Hit> hit1;
      std::vector<std::uint8_t> any1;
      std::vector<ClosestPoint> cp1;
      TraversalStats single_rays, single_cp;
      for (const Ray& ray : rays) {
        const RayOptions o{.traversal = t, .stats = &single_rays};
        hit1.push_back(bvh.intersect(ray, o));
        any1.push_back(bvh.occluded(ray, o));
      }
      for (const Vec3& q : qs) {
        ClosestPointOptions o;
        o.traversal = t;
        o.stats = &single_cp;
        o.max_distance = 0.3;  // some queries find nothing
        cp1.push_back(bvh.closest_point(q, o));
      }
      for (int g : kGroups) {
        for (int threads : {1, 2}) {
          if (threads == 2 && g != 16) continue;
          const std::string label = label_of(arity, t, g, threads);
          TraversalStats batch_rays, batch_cp;
          const RayOptions o{.traversal = t, .stats = &batch_rays, .threads = threads, .interleave = g};
          const auto hits = bvh.intersect_batch(rays, o);
          const auto any = bvh.occluded_batch(rays, o);
          expect_same_counts(batch_rays, single_rays, label + " rays");
          ClosestPointOptions co;
          co.traversal = t;
          co.stats = &batch_cp;
          co.threads = threads;
          co.interleave = g;
          co.max_distance = 0.3;
          const auto cps = bvh.closest_point_batch(qs, co);
          expect_same_counts(batch_cp, single_cp, label + " closest point");
          // And without counters (G = 1 then runs traverse() query after query, no observer).
          const RayOptions plain{.traversal = t, .threads = threads, .interleave = g};
          const auto hits_plain = bvh.intersect_batch(rays, plain);
          const auto any_plain = bvh.occluded_batch(rays, plain);
          co.stats = nullptr;
          const auto cps_plain = bvh.closest_point_batch(qs, co);
          for (std::size_t i = 0; i < rays.size(); ++i) {
            for (const auto* h : {&hits[i], &hits_plain[i]}) {
              ASSERT_EQ(h->prim, hit1[i].prim) << label << " ray " << i;
              ASSERT_EQ(h->t, hit1[i].t) << label << " ray " << i;
              ASSERT_EQ(h->u, hit1[i].u) << label << " ray " << i;
            }
            ASSERT_EQ(any[i], any1[i]) << label << " ray " << i;
            ASSERT_EQ(any_plain[i], any1[i]) << label << " ray " << i;
          }
          for (std::size_t i = 0; i < qs.size(); ++i) {
            for (const auto* c : {&cps[i], &cps_plain[i]}) {
              ASSERT_EQ(c->prim, cp1[i].prim) << label << " query " << i;
              ASSERT_EQ(c->distance_squared, cp1[i].distance_squared) << label << " query " << i;
            }
          }
        }
      }
    }
  }
  // The single-query answers are the brute force's.
  const MeshBvh bvh(mesh);
  const auto hits = bvh.intersect_batch(rays);
  for (std::size_t i = 0; i < rays.size(); ++i)
    ASSERT_EQ(hits[i].prim, test_util::brute_force_hit(mesh, rays[i]).prim) << "ray " << i;
}

namespace {

// A kNN visitor that records, per query, every leaf it is given: no leaf may come twice.
struct RecordingKnn : KnnVisitor<SortedCandidates> {
  RecordingKnn(const Vec3& q, std::span<Neighbor> out, std::size_t k, const PointBvh& bvh,
               std::vector<std::uint32_t>& log)
      : KnnVisitor<SortedCandidates>(q, out, k, std::numeric_limits<float>::infinity(), bvh.leaf_points().data(),
                                     bvh.bvh().prim_index.data()),
        log_(&log) {}
  std::uint32_t leaf(std::uint32_t first, std::uint32_t count) {
    log_->push_back(first);
    return KnnVisitor<SortedCandidates>::leaf(first, count);
  }
  std::vector<std::uint32_t>* log_;
};

template <class Policy, class Tree>
void check_no_leaf_twice(const Tree& tree, const PointBvh& bvh, const std::vector<Vec3>& qs, int g,
                         const std::string& label) {
  static_assert(PrefetchVisitor<RecordingKnn>, "the test must go through the leaf prefetch path");
  const std::size_t k = 8;
  std::vector<Neighbor> out(qs.size() * k);
  std::vector<std::vector<std::uint32_t>> logs(qs.size());
  std::vector<std::size_t> found(qs.size(), 0);
  using Slot = InterleavedSlot<Tree, RecordingKnn, Policy>;
  std::vector<Slot> slots(static_cast<std::size_t>(g));
  NoStats obs;
  traverse_interleaved(
      tree, std::span<Slot>(slots), 0, qs.size(), obs,
      [&](std::size_t i, std::size_t) {
        return RecordingKnn(qs[i], std::span(out).subspan(i * k, k), k, bvh, logs[i]);
      },
      [&](std::size_t i, std::size_t, RecordingKnn& v) { found[i] = v.finish(); });
  for (std::size_t i = 0; i < qs.size(); ++i) {
    std::set<std::uint32_t> unique(logs[i].begin(), logs[i].end());
    ASSERT_EQ(unique.size(), logs[i].size()) << label << " G" << g << " query " << i << ": a leaf entered twice";
    const auto expected = test_util::brute_force_knn(bvh.leaf_points(), qs[i], k);
    ASSERT_EQ(found[i], k) << label;
    for (std::size_t j = 0; j < k; ++j)
      ASSERT_EQ(out[i * k + j].distance_squared, expected[j].distance_squared) << label << " query " << i;
  }
}

}  // namespace

TEST(Interleave, NoLeafEnteredTwice) {
  const auto pts = scene::points(scene::PointDistribution::clustered, 4000, 41);
  const auto qs = scene::points(scene::PointDistribution::uniform, 120, 42);
  for (int arity : {2, 4, 8}) {
    BuildOptions b = PointBvh::default_build_options();
    b.arity = arity;
    b.max_leaf_size = 4;
    const PointBvh bvh(pts, b);
    for (int g : {1, 8, 64}) {
      bvh.trees().visit([&](const auto& tree) {
        constexpr int N = std::remove_cvref_t<decltype(tree)>::arity;
        const std::string label = "arity " + std::to_string(N);
        check_no_leaf_twice<FullStackPolicy<N>>(tree, bvh, qs, g, label + " stack");
        check_no_leaf_twice<TrailPolicy<N, 0>>(tree, bvh, qs, g, label + " trail");
        check_no_leaf_twice<TrailPolicy<N, 1>>(tree, bvh, qs, g, label + " short1");
        check_no_leaf_twice<TrailPolicy<N, 3>>(tree, bvh, qs, g, label + " short3");
        check_no_leaf_twice<PathTrail<N>>(tree, bvh, qs, g, label + " trail2");
        check_no_leaf_twice<TrailPolicy<N, 3, std::uint32_t, true, true>>(tree, bvh, qs, g, label + " short3+path");
        check_no_leaf_twice<TrailPolicy<N, 3, std::uint32_t, true, true, true>>(tree, bvh, qs, g,
                                                                                label + " short3+keys");
        return 0;
      });
    }
  }
}

TEST(Interleave, RejectsGroupSizesOutOfRange) {
  const auto pts = scene::points(scene::PointDistribution::uniform, 100, 51);
  const PointBvh points(pts);
  const MeshBvh mesh(scene::sphere(Vec3::Zero(), 1.0f));
  const std::vector<Vec3> qs(3, Vec3(0.5f, 0.5f, 0.5f));
  const std::vector<Ray> rays(3, Ray(Vec3(0, 0, -3), Vec3(0, 0, 1)));
  for (int g : {-1, -16, kMaxInterleave + 1}) {
    KnnOptions ko;
    ko.interleave = g;
    EXPECT_THROW((void)points.knn_batch(qs, 3, ko), InvalidInput) << g;
    RadiusOptions ro;
    ro.interleave = g;
    EXPECT_THROW((void)points.radius_batch(qs, 0.1f, ro), InvalidInput) << g;
    RayOptions rayo;
    rayo.interleave = g;
    EXPECT_THROW((void)mesh.intersect_batch(rays, rayo), InvalidInput) << g;
    EXPECT_THROW((void)mesh.occluded_batch(rays, rayo), InvalidInput) << g;
    // An empty batch is checked too.
    EXPECT_THROW((void)mesh.intersect_batch(std::span<const Ray>(), rayo), InvalidInput) << g;
    ClosestPointOptions co;
    co.interleave = g;
    EXPECT_THROW((void)mesh.closest_point_batch(qs, co), InvalidInput) << g;
  }
  try {
    KnnOptions ko;
    ko.interleave = -1;
    (void)points.knn_batch(qs, 3, ko);
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("interleave"), std::string::npos) << e.what();
  }
}

TEST(Interleave, AutomaticGroupSize) {
  // Interleave once the index outgrows the L2 cache, where prefetching hides the misses.
  ASSERT_GT(l2_cache_bytes(), 0u);
  EXPECT_EQ(automatic_interleave(l2_cache_bytes()), 1);
  EXPECT_EQ(automatic_interleave(l2_cache_bytes() + 1), kDefaultInterleave);
  EXPECT_EQ(automatic_interleave(0), 1);
}
