// Many threads on one index: queries on a shared const MeshBvh or PointBvh are thread-safe (they
// only read the index), so every thread's answers equal the single-threaded ones, under every
// policy. Run under ThreadSanitizer by the test command (build-tsan), which also checks that no
// query writes shared state.
#include <gtest/gtest.h>

#include <thread>
#include <vector>

#include "trailbvh/mesh_bvh.hpp"
#include "trailbvh/point_bvh.hpp"
#include "trailbvh/scene/procedural.hpp"

using namespace trailbvh;

namespace {

struct Answers {
  std::vector<Hit> hits;
  std::vector<std::uint8_t> blocked;
  std::vector<ClosestPoint> closest;
  std::vector<Neighbor> knn;  // Q x k
  NeighborLists radius;
};

constexpr std::size_t kK = 8;

// Every query type, one query at a time (the single forms), into fresh results.
Answers ask(const MeshBvh& mesh, const PointBvh& points, const std::vector<Ray>& rays, const std::vector<Vec3>& qs,
            Traversal t, TraversalStats* stats) {
  Answers a;
  const RayOptions ro{.traversal = t, .stats = stats};
  ClosestPointOptions co;
  co.traversal = t;
  KnnOptions ko;
  ko.traversal = t;
  RadiusOptions rso;
  rso.traversal = t;
  std::vector<Neighbor> list;
  a.radius.offsets.assign(1, 0);
  for (const Ray& r : rays) {
    a.hits.push_back(mesh.intersect(r, ro));
    a.blocked.push_back(mesh.occluded(r, ro));
  }
  for (const Vec3& q : qs) {
    a.closest.push_back(mesh.closest_point(q, co));
    list.resize(kK);
    list.resize(points.knn(q, kK, list, ko));
    a.knn.insert(a.knn.end(), list.begin(), list.end());
    points.radius(q, 0.04f, list, rso);
    a.radius.neighbors.insert(a.radius.neighbors.end(), list.begin(), list.end());
    a.radius.offsets.push_back(a.radius.neighbors.size());
  }
  return a;
}

void expect_same(const Answers& a, const Answers& b, const std::string& what) {
  ASSERT_EQ(a.hits.size(), b.hits.size()) << what;
  for (std::size_t i = 0; i < a.hits.size(); ++i) {
    ASSERT_EQ(a.hits[i].prim, b.hits[i].prim) << what << " ray " << i;
    ASSERT_EQ(a.hits[i].t, b.hits[i].t) << what << " ray " << i;
  }
  ASSERT_EQ(a.blocked, b.blocked) << what;
  for (std::size_t i = 0; i < a.closest.size(); ++i) {
    ASSERT_EQ(a.closest[i].prim, b.closest[i].prim) << what << " query " << i;
    ASSERT_EQ(a.closest[i].distance_squared, b.closest[i].distance_squared) << what << " query " << i;
  }
  ASSERT_EQ(a.knn, b.knn) << what;
  ASSERT_EQ(a.radius.offsets, b.radius.offsets) << what;
  ASSERT_EQ(a.radius.neighbors, b.radius.neighbors) << what;
}

}  // namespace

TEST(Concurrency, ManyThreadsOnOneSharedIndexGiveTheSingleThreadedAnswers) {
  const TriangleMesh scene = scene::demo_scene();
  const auto pts = scene::points(scene::PointDistribution::clustered, 20000, 5);
  auto qs = scene::points(scene::PointDistribution::uniform, 300, 6);
  std::vector<Ray> rays;
  for (const Vec3& q : qs) rays.emplace_back(q * 1.6f - Vec3::Constant(0.8f), Vec3(0.3f, -0.2f, 1.0f) - q);
  for (int arity : {2, 8}) {
    BuildOptions mo = MeshBvh::default_build_options(), po = PointBvh::default_build_options();
    mo.arity = po.arity = arity;
    const MeshBvh mesh(scene, mo);
    const PointBvh points(pts, po);
    const Answers reference = ask(mesh, points, rays, qs, Traversal::stack, nullptr);
    for (Traversal t : {Traversal::stack, Traversal::short3, Traversal::trail, Traversal::trail2}) {
      constexpr int kThreads = 8;
      std::vector<Answers> got(kThreads);
      std::vector<TraversalStats> stats(kThreads);
      std::vector<std::thread> pool;
      for (int i = 0; i < kThreads; ++i)
        pool.emplace_back([&, i] {
          got[static_cast<std::size_t>(i)] = ask(mesh, points, rays, qs, t, &stats[static_cast<std::size_t>(i)]);
        });
      for (auto& th : pool) th.join();
      for (int i = 0; i < kThreads; ++i) {
        expect_same(got[static_cast<std::size_t>(i)], reference,
                    "arity " + std::to_string(arity) + " " + to_string(t) + " thread " + std::to_string(i));
        EXPECT_EQ(stats[static_cast<std::size_t>(i)].queries, 2 * rays.size());  // the ray queries count
      }
      // Batches from several threads at once, each on 2 workers of its own.
      std::vector<std::vector<Neighbor>> tables(4, std::vector<Neighbor>(qs.size() * kK));
      pool.clear();
      for (std::size_t i = 0; i < tables.size(); ++i)
        pool.emplace_back([&, i] {
          KnnOptions ko;
          ko.traversal = t;
          ko.threads = 2;
          points.knn_batch(qs, kK, tables[i], ko);
        });
      for (auto& th : pool) th.join();
      for (const auto& table : tables) EXPECT_EQ(table, reference.knn) << to_string(t);
    }
  }
}
