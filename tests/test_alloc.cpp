// Allocations per query: a warmed-up single query, and a batch per query, allocate nothing.
// Every operator new of this program is counted (apps/heap_count.hpp; this test is an executable of
// its own).
#include <gtest/gtest.h>

#include "heap_count.hpp"
#include "trailbvh/mesh_bvh.hpp"
#include "trailbvh/point_bvh.hpp"
#include "trailbvh/scene/procedural.hpp"

using namespace trailbvh;

namespace {

// Allocations made by f().
template <class F>
long allocations(F&& f) {
  const long before = heap_count::calls.load();
  f();
  return heap_count::calls.load() - before;
}

const Traversal kSome[] = {Traversal::stack, Traversal::short3, Traversal::trail, Traversal::trail2, Traversal::best};

}  // namespace

TEST(Alloc, WarmedUpSingleQueriesAllocateNothing) {
  const auto pts = scene::points(scene::PointDistribution::clustered, 20000, 1);
  const auto qs = scene::points(scene::PointDistribution::uniform, 500, 2);
  const TriangleMesh mesh = scene::demo_scene();
  for (int arity : {2, 4, 8}) {
    BuildOptions po = PointBvh::default_build_options(), mo = MeshBvh::default_build_options();
    po.arity = mo.arity = arity;
    const PointBvh points(pts, po);
    const MeshBvh meshes(mesh, mo);
    for (Traversal t : kSome) {
      TraversalStats stats;
      std::vector<Neighbor> out(64), found;
      found.reserve(points.size());
      KnnOptions ko;
      ko.traversal = t;
      ko.stats = &stats;
      RadiusOptions ro;
      ro.traversal = t;
      RadiusOptions capped = ro;
      capped.max_count = 10;
      const RayOptions rays{.traversal = t, .stats = &stats};
      ClosestPointOptions co;
      co.traversal = t;
      for (std::size_t k : {1u, 10u, 50u}) {  // 50: the heap
        std::size_t short_lists = 0;
        const long n = allocations([&] {
          for (const Vec3& q : qs) short_lists += points.knn(q, k, out, ko) != k;
        });
        EXPECT_EQ(n, 0) << "kNN k=" << k << ", arity " << arity << ", " << to_string(t);
        EXPECT_EQ(short_lists, 0u);
      }
      for (const Vec3& q : qs) points.radius(q, 0.05f, found, ro);  // warm up
      EXPECT_EQ(allocations([&] {
                  for (const Vec3& q : qs) points.radius(q, 0.05f, found, ro);
                  for (const Vec3& q : qs) points.radius(q, 0.05f, found, capped);
                }),
                0)
          << "radius, arity " << arity << ", " << to_string(t);
      EXPECT_EQ(allocations([&] {
                  for (const Vec3& q : qs) {
                    const Ray r(q - Vec3(0, 0, 2), Vec3(0.1f, 0.2f, 1.0f));
                    (void)meshes.intersect(r, rays);
                    (void)meshes.occluded(r, rays);
                    (void)meshes.closest_point(q, co);
                  }
                }),
                0)
          << "rays and closest points, arity " << arity << ", " << to_string(t);
    }
  }
}

TEST(Alloc, BatchesAllocateNothingPerQuery) {
  const auto pts = scene::points(scene::PointDistribution::uniform, 20000, 3);
  const PointBvh points(pts);
  const MeshBvh mesh(scene::demo_scene());
  for (int threads : {1, 2}) {
    // The allocations of a batch (worker buffers and counters, threads) must not grow with its size.
    long per_batch[2] = {0, 0};
    int i = 0;
    for (std::size_t nq : {1000u, 8000u}) {
      const auto qs = scene::points(scene::PointDistribution::uniform, nq, 4);
      std::vector<Ray> rays;
      for (const Vec3& q : qs) rays.emplace_back(q - Vec3(0, 0, 2), Vec3(0.1f, 0.2f, 1.0f));
      std::vector<Neighbor> table(nq * 10);
      NeighborLists lists;
      std::vector<Hit> hits(nq);
      std::vector<std::uint8_t> blocked(nq);
      std::vector<ClosestPoint> closest(nq);
      TraversalStats stats;
      KnnOptions ko;
      ko.threads = threads;
      ko.stats = &stats;
      RadiusOptions ro;
      ro.threads = threads;
      const RayOptions rayo{.stats = &stats, .threads = threads};
      ClosestPointOptions co;
      co.threads = threads;
      points.radius_batch(qs, 0.03f, lists, ro);  // warm up the output's vectors
      per_batch[i++] = allocations([&] {
        points.knn_batch(qs, 10, table, ko);
        points.radius_batch(qs, 0.03f, lists, ro);
        mesh.intersect_batch(rays, hits, rayo);
        mesh.occluded_batch(rays, blocked, rayo);
        mesh.closest_point_batch(qs, closest, co);
      });
      ASSERT_GT(lists.neighbors.size(), nq) << "the radius must find something";
    }
    // Fixed costs per batch (threads, per-worker buffers growing geometrically): a handful.
    EXPECT_LE(per_batch[0], 200) << threads << " threads";
    EXPECT_LE(per_batch[1], per_batch[0] + 40) << threads << " threads: allocations grow with the batch size";
  }
}

TEST(Alloc, BuildsAllocateAtMostADocumentedConstantPerPrimitive) {
  // README, "Memory": a build holds at most 160 bytes a point and 320 bytes a triangle at once
  // (heap bytes above what was held before it), on any number of build threads.
  const auto pts = scene::points(scene::PointDistribution::clustered, 100000, 7);
  const TriangleMesh mesh = scene::random_triangles(50000, 8, 0.01f);
  for (int threads : {1, 2}) {
    for (int arity : {2, 4, 8}) {
      auto peak_of = [](auto&& build) {
        heap_count::reset_peak();
        const std::size_t before = heap_count::bytes.load();
        build();
        return heap_count::peak.load() - before;
      };
      BuildOptions po = PointBvh::default_build_options(), mo = MeshBvh::default_build_options();
      po.arity = mo.arity = arity;
      po.threads = mo.threads = threads;
      const std::size_t p = peak_of([&] { PointBvh index(pts, po); });
      const std::size_t m = peak_of([&] { MeshBvh index(mesh, mo); });
      std::printf("build peak, arity %d, %d threads: %.1f bytes a point, %.1f bytes a triangle\n", arity, threads,
                  static_cast<double>(p) / static_cast<double>(pts.size()),
                  static_cast<double>(m) / static_cast<double>(mesh.size()));
      EXPECT_LE(p, 160 * pts.size()) << "arity " << arity << ", " << threads << " threads";
      EXPECT_LE(m, 320 * mesh.size()) << "arity " << arity << ", " << threads << " threads";
    }
  }
}

TEST(Alloc, SpatialSplitBuildsAllocateAtMostADocumentedConstantPerTriangle) {
  // README, "Memory": with spatial splits the build's peak grows with the references; on this
  // soup (small triangles that overlap, 1.28-1.36 references a triangle) it stays under 400 bytes
  // a triangle, on 1 or 2 threads.
  const TriangleMesh mesh = scene::random_triangles(50000, 8, 0.05f);
  for (int threads : {1, 2}) {
    for (float s : {0.5f, 1.0f}) {
      BuildOptions o = MeshBvh::default_build_options();
      o.threads = threads;
      o.spatial_splits = s;
      heap_count::reset_peak();
      const std::size_t before = heap_count::bytes.load();
      std::size_t refs = 0;
      {
        MeshBvh index(mesh, o);
        refs = index.references();
      }
      const std::size_t m = heap_count::peak.load() - before;
      std::printf(
          "spatial-split build peak, spatial_splits %.1f, %d threads: %.1f bytes a triangle (%.2f references "
          "a triangle)\n",
          static_cast<double>(s), threads, static_cast<double>(m) / static_cast<double>(mesh.size()),
          static_cast<double>(refs) / static_cast<double>(mesh.size()));
      EXPECT_GT(refs, mesh.size());
      EXPECT_LE(m, 400 * mesh.size()) << threads << " threads";
    }
  }
}
