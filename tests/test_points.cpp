// Point queries (kNN, radius, closest point) under every traversal policy against brute force;
// the trail's invariants for point queries; batch = single; bad input.
#include <gtest/gtest.h>

#include <algorithm>
#include <map>

#include "trailbvh/error.hpp"
#include "trailbvh/mesh_bvh.hpp"
#include "trailbvh/point_bvh.hpp"
#include "trailbvh/random.hpp"
#include "trailbvh/scene/procedural.hpp"
#include "test_util.hpp"

using namespace trailbvh;
using scene::PointDistribution;

namespace {

constexpr PointDistribution kAllDistributions[] = {
    PointDistribution::uniform,    PointDistribution::clustered,  PointDistribution::planar,
    PointDistribution::collinear,  PointDistribution::duplicates, PointDistribution::far_from_origin};

using test_util::brute_force_knn;

ClosestPoint brute_closest(const TriangleMesh& m, const Vec3& q) {
  ClosestPoint best;
  for (std::size_t i = 0; i < m.size(); ++i) {
    const auto& f = m.triangles[i];
    const TrianglePoint c = closest_point_on_triangle(q.cast<double>(), m.vertices[f[0]].cast<double>(),
                                                      m.vertices[f[1]].cast<double>(),
                                                      m.vertices[f[2]].cast<double>());
    if (c.distance_squared < best.distance_squared) {
      best = ClosestPoint{static_cast<std::int32_t>(i), c.point.cast<float>(), float(c.u), float(c.v),
                          c.distance_squared};
    }
  }
  return best;
}

// Queries: on data points (exact ties at distance 0), near them, anywhere in and around the box.
std::vector<Vec3> make_queries(const std::vector<Vec3>& pts, std::size_t n, std::uint64_t seed) {
  Rng rng(seed);
  Box b;
  for (const auto& p : pts) b.extend(p);
  const Vec3 pad = 0.1f * b.extent() + Vec3::Constant(1e-3f);
  std::vector<Vec3> q;
  for (std::size_t i = 0; i < n; ++i) {
    switch (i % 3) {
      case 0: q.push_back(pts[rng.below(pts.size())]); break;
      case 1: q.push_back(pts[rng.below(pts.size())] + 0.01f * b.extent().cwiseProduct(Vec3(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1)))); break;
      default:
        q.push_back(Vec3(rng.uniform(b.min.x() - pad.x(), b.max.x() + pad.x()),
                         rng.uniform(b.min.y() - pad.y(), b.max.y() + pad.y()),
                         rng.uniform(b.min.z() - pad.z(), b.max.z() + pad.z())));
    }
  }
  return q;
}

using LeafCounter = test_util::VisitRecorder;

template <class Policy>
void check_knn_policy(const PointBvh& bvh, const std::vector<Vec3>& qs,
                      const std::vector<std::vector<std::vector<Neighbor>>>& expected,
                      const std::vector<std::size_t>& ks, const std::string& label) {
  for (std::size_t qi = 0; qi < qs.size(); ++qi)
    for (std::size_t ki = 0; ki < ks.size(); ++ki) {
      Policy p;
      LeafCounter obs;
      const auto got = ks[ki] <= kSortedCandidatesMaxK
                           ? bvh.knn<SortedCandidates>(qs[qi], ks[ki], std::numeric_limits<float>::infinity(), p, obs)
                           : bvh.knn<HeapCandidates>(qs[qi], ks[ki], std::numeric_limits<float>::infinity(), p, obs);
      ASSERT_EQ(got, expected[qi][ki]) << label << " query " << qi << " k " << ks[ki];
      ASSERT_LE(obs.max_leaf_visits(), 1) << label << " query " << qi << " k " << ks[ki] << ": a leaf twice";
    }
}

template <int... N>
void check_knn_short_stacks(const PointBvh& bvh, const std::vector<Vec3>& qs,
                            const std::vector<std::vector<std::vector<Neighbor>>>& expected,
                            const std::vector<std::size_t>& ks, const std::string& name,
                            std::integer_sequence<int, N...>) {
  (check_knn_policy<TrailPolicy<2, N>>(bvh, qs, expected, ks, name + " short" + std::to_string(N)), ...);
}

}  // namespace

// The point defaults fill leaves: no inner node holds 16 points or fewer (the mesh defaults split
// such nodes down to leaves of one or two points, which made kNN on 1M points 1.5-2x slower).
TEST(PointBuild, DefaultLeavesAreFilled) {
  for (auto d : {scene::PointDistribution::uniform, scene::PointDistribution::clustered}) {
    const auto pts = scene::points(d, 20000, 5);
    const PointBvh bvh(pts);
    const auto& nodes = bvh.bvh().nodes;
    const auto leaf_size = static_cast<std::uint32_t>(PointBvh::default_build_options().max_leaf_size);
    ASSERT_EQ(leaf_size, 16u);
    // Points under each node, children before parents (children sit at higher indices).
    std::vector<std::uint32_t> under(nodes.size(), 0);
    std::size_t leaves = 0;
    for (std::size_t i = nodes.size(); i-- > 0;) {
      if (nodes[i].is_leaf()) {
        under[i] = nodes[i].count;
        ++leaves;
        EXPECT_LE(nodes[i].count, leaf_size);
      } else {
        under[i] = under[nodes[i].index] + under[nodes[i].index + 1];
        EXPECT_GT(under[i], leaf_size) << "inner node " << i << " could have been a leaf";
      }
    }
    EXPECT_EQ(under[0], pts.size());
    // Filled leaves: on average well over half full (splitting 17..32 points gives 8..16 each).
    EXPECT_GT(static_cast<double>(pts.size()) / static_cast<double>(leaves), 8.0);
  }
}

TEST(Knn, EveryPolicyMatchesBruteForceOnEveryDistribution) {
  const std::vector<std::size_t> ks = {1, 2, 10, 50, 200};
  for (PointDistribution d : kAllDistributions) {
    const std::size_t n = d == PointDistribution::uniform ? 100000 : 20000;
    const auto pts = scene::points(d, n, 17);
    const PointBvh bvh(pts);
    const auto qs = make_queries(pts, 24, 5);
    std::vector<std::vector<std::vector<Neighbor>>> expected(qs.size());
    for (std::size_t qi = 0; qi < qs.size(); ++qi) {
      const auto all = brute_force_knn(pts, qs[qi], ks.back());
      for (std::size_t k : ks) expected[qi].emplace_back(all.begin(), all.begin() + static_cast<std::ptrdiff_t>(std::min(k, all.size())));
    }
    const std::string name = scene::to_string(d);
    check_knn_policy<FullStackPolicy<2>>(bvh, qs, expected, ks, name + " stack");
    check_knn_policy<TrailPolicy<2, 0>>(bvh, qs, expected, ks, name + " trail");
    check_knn_short_stacks(bvh, qs, expected, ks, name, std::integer_sequence<int, 1, 2, 3, 4, 5, 6, 7, 8>{});
  }
}

TEST(Knn, SortedListAndHeapAgree) {
  const auto pts = scene::points(PointDistribution::duplicates, 20000, 3);
  const PointBvh bvh(pts);
  for (const Vec3& q : make_queries(pts, 30, 9))
    for (std::size_t k : {1u, 7u, 33u, 200u}) {
      KnnOptions sorted, heap;
      sorted.candidates = Candidates::sorted;
      heap.candidates = Candidates::heap;
      const auto a = bvh.knn(q, k, sorted), b = bvh.knn(q, k, heap);
      ASSERT_EQ(a, b);
      ASSERT_EQ(a, brute_force_knn(pts, q, k));
    }
}

TEST(Knn, MaxRadiusIsInclusiveAndHonoured) {
  const auto pts = scene::points(PointDistribution::clustered, 20000, 4);
  const PointBvh bvh(pts);
  for (const Vec3& q : make_queries(pts, 30, 2))
    for (Traversal t : kAllTraversals) {
      KnnOptions o;
      o.max_radius = 0.01f;
      o.traversal = t;
      ASSERT_EQ(bvh.knn(q, 50, o), brute_force_knn(pts, q, 50, 0.01f * 0.01f));
    }
  // A point exactly at the maximum radius is found.
  const std::vector<Vec3> two = {{0, 0, 0}, {3, 4, 0}};
  const PointBvh small(two);
  KnnOptions o;
  o.max_radius = 5.0f;
  EXPECT_EQ(small.knn(Vec3(0, 0, 0), 2, o).size(), 2u);
  o.max_radius = 4.99f;
  EXPECT_EQ(small.knn(Vec3(0, 0, 0), 2, o).size(), 1u);
}

TEST(Knn, EdgeCasesAndBadInput) {
  const std::vector<Vec3> pts = {{0, 0, 0}, {1, 0, 0}, {1, 0, 0}, {2, 0, 0}};
  const PointBvh bvh(pts);
  // k > n: all n, sorted by distance then index (the duplicates 1 and 2 in index order).
  const auto all = bvh.knn(Vec3(1, 0, 0), 10);
  ASSERT_EQ(all.size(), 4u);
  EXPECT_EQ(all[0].index, 1u);
  EXPECT_EQ(all[1].index, 2u);
  EXPECT_EQ(all[2].index, 0u);  // tie at distance 1 with point 3: lower index first
  EXPECT_EQ(all[3].index, 3u);
  EXPECT_FLOAT_EQ(all[3].distance(), 1.0f);
  EXPECT_TRUE(PointBvh(std::vector<Vec3>{}).knn(Vec3(0, 0, 0), 3).empty());
  EXPECT_THROW((void)bvh.knn(Vec3(0, 0, 0), 0), InvalidInput);
  EXPECT_THROW((void)bvh.knn(Vec3(std::nanf(""), 0, 0), 1), InvalidInput);
  EXPECT_THROW((void)bvh.knn(Vec3(0, std::numeric_limits<float>::infinity(), 0), 1), InvalidInput);
  KnnOptions neg;
  neg.max_radius = -1.0f;
  EXPECT_THROW((void)bvh.knn(Vec3(0, 0, 0), 1, neg), InvalidInput);
  std::vector<Vec3> bad = pts;
  bad.push_back(Vec3(0, 0, std::nanf("")));
  bad.push_back(Vec3(std::nanf(""), 0, 0));
  try {
    PointBvh b(bad);
    FAIL();
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("point 4"), std::string::npos) << e.what();
  }
  std::vector<Vec3> qs = {{0, 0, 0}, {0, std::nanf(""), 0}};
  try {
    (void)bvh.knn_batch(qs, 1);
    FAIL();
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("query 1"), std::string::npos) << e.what();
  }
}

TEST(Knn, ShrinkingRadiusFixIsNeeded) {
  // One point per leaf at distances 1 and 3: finding the first culls the second leaf, so on the
  // restart the root has one child left at the toggled level.
  const std::vector<Vec3> pts = {{1, 0, 0}, {3, 0, 0}};
  BuildOptions o;
  o.max_leaf_size = 1;
  const PointBvh bvh(pts, o);
  ASSERT_EQ(bvh.bvh().nodes.size(), 3u);
  const float inf = std::numeric_limits<float>::infinity();
  TrailPolicy<2, 0> fixed;
  LeafCounter with_fix;
  const auto r = bvh.knn<SortedCandidates>(Vec3(0, 0, 0), 1, inf, fixed, with_fix);
  ASSERT_EQ(r.size(), 1u);
  EXPECT_EQ(r[0].index, 0u);
  EXPECT_EQ(with_fix.max_leaf_visits(), 1);
  TrailPolicy<2, 0, std::uint32_t, false> broken;
  LeafCounter without_fix;
  (void)bvh.knn<SortedCandidates>(Vec3(0, 0, 0), 1, inf, broken, without_fix);
  EXPECT_EQ(without_fix.max_leaf_visits(), 2) << "the scene no longer exercises the fix";
}

TEST(Radius, EveryPolicyMatchesBruteForce) {
  for (PointDistribution d : kAllDistributions) {
    const auto pts = scene::points(d, 20000, 8);
    const PointBvh bvh(pts);
    Box b;
    for (const auto& p : pts) b.extend(p);
    const float r = 0.02f * std::max(b.extent().maxCoeff(), 1e-3f);
    for (const Vec3& q : make_queries(pts, 20, 3)) {
      auto expected = brute_force_knn(pts, q, pts.size(), r * r);
      for (Traversal t : kAllTraversals) {
        RadiusOptions o;
        o.traversal = t;
        ASSERT_EQ(bvh.radius(q, r, o), expected) << scene::to_string(d) << " " << to_string(t);
      }
    }
  }
}

TEST(Radius, CappedEqualsKnnWithMaxRadius) {
  const auto pts = scene::points(PointDistribution::clustered, 20000, 6);
  const PointBvh bvh(pts);
  for (const Vec3& q : make_queries(pts, 30, 7))
    for (std::size_t cap : {1u, 5u, 40u}) {
      RadiusOptions o;
      o.max_count = cap;
      KnnOptions k;
      k.max_radius = 0.01f;
      const auto capped = bvh.radius(q, 0.01f, o);
      ASSERT_EQ(capped, bvh.knn(q, cap, k));
      const auto all = bvh.radius(q, 0.01f);
      ASSERT_EQ(capped.size(), std::min(cap, all.size()));
      ASSERT_TRUE(std::equal(capped.begin(), capped.end(), all.begin()));
    }
}

TEST(Radius, BadInput) {
  const PointBvh bvh(scene::points(PointDistribution::uniform, 100, 1));
  EXPECT_THROW((void)bvh.radius(Vec3(0, 0, 0), -0.1f), InvalidInput);
  EXPECT_THROW((void)bvh.radius(Vec3(0, 0, 0), std::nanf("")), InvalidInput);
  EXPECT_TRUE(bvh.radius(Vec3(5, 5, 5), 0.0f).empty());
  EXPECT_TRUE(PointBvh(std::vector<Vec3>{}).radius(Vec3(0, 0, 0), 1.0f).empty());
}

TEST(PointBatch, EqualsSingleQueriesOnOneAndTwoThreads) {
  const auto pts = scene::points(PointDistribution::clustered, 30000, 12);
  const PointBvh bvh(pts);
  const auto qs = make_queries(pts, 500, 13);
  for (int threads : {1, 2}) {
    TraversalStats batch_stats, single_stats;
    KnnOptions o;
    o.stats = &batch_stats;
    const NeighborLists lists = bvh.knn_batch(qs, 10, o, threads);
    ASSERT_EQ(lists.size(), qs.size());
    KnnOptions s;
    s.stats = &single_stats;
    for (std::size_t i = 0; i < qs.size(); ++i) {
      const auto one = bvh.knn(qs[i], 10, s);
      ASSERT_TRUE(std::equal(one.begin(), one.end(), lists[i].begin(), lists[i].end())) << i;
    }
    EXPECT_EQ(batch_stats.queries, qs.size());
    EXPECT_EQ(batch_stats.nodes_visited, single_stats.nodes_visited);
    EXPECT_EQ(batch_stats.restarts, single_stats.restarts);
    const NeighborLists rl = bvh.radius_batch(qs, 0.01f, {}, threads);
    for (std::size_t i = 0; i < qs.size(); ++i) {
      const auto one = bvh.radius(qs[i], 0.01f);
      ASSERT_TRUE(std::equal(one.begin(), one.end(), rl[i].begin(), rl[i].end())) << i;
    }
  }
  // From an Eigen matrix too.
  Eigen::Matrix<float, Eigen::Dynamic, 3> m(static_cast<Eigen::Index>(pts.size()), 3);
  for (std::size_t i = 0; i < pts.size(); ++i) m.row(static_cast<Eigen::Index>(i)) = pts[i].transpose();
  const PointBvh from_matrix(m);
  EXPECT_EQ(from_matrix.knn(qs[0], 10), bvh.knn(qs[0], 10));
}

namespace {

TriangleMesh slivers() {
  // Long thin triangles (edges of about 2560, 24 and 2560), as in the Conference scene.
  TriangleMesh m;
  Rng rng(21);
  for (int i = 0; i < 300; ++i) {
    const Vec3 a(rng.uniform(-100, 100), rng.uniform(-100, 100), rng.uniform(-100, 100));
    const Vec3 dir = Vec3(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1)).normalized();
    const Vec3 side = dir.cross(Vec3(0.3f, 0.5f, 0.8f)).normalized();
    const auto base = static_cast<std::uint32_t>(m.vertices.size());
    m.vertices.push_back(a);
    m.vertices.push_back(a + 2560.0f * dir);
    m.vertices.push_back(a + 2560.0f * dir + 24.0f * side);
    m.triangles.push_back({base, base + 1, base + 2});
  }
  return m;
}

std::vector<Vec3> near_surface(const TriangleMesh& m, std::size_t n, float spread, std::uint64_t seed) {
  Rng rng(seed);
  std::vector<Vec3> q;
  for (std::size_t i = 0; i < n; ++i) {
    const auto& f = m.triangles[rng.below(m.size())];
    float u = rng.uniform(), v = rng.uniform();
    if (u + v > 1) { u = 1 - u; v = 1 - v; }
    const Vec3 p = (1 - u - v) * m.vertices[f[0]] + u * m.vertices[f[1]] + v * m.vertices[f[2]];
    q.push_back(p + spread * Vec3(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1)));
  }
  return q;
}

}  // namespace

TEST(ClosestPoint, TriangleRoutineBeatsEverySample) {
  Rng rng(2);
  for (int i = 0; i < 2000; ++i) {
    const Eigen::Vector3d a(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1));
    const Eigen::Vector3d b(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1));
    const Eigen::Vector3d c = i % 10 == 0 ? Eigen::Vector3d(0.5 * (a + b)) : Eigen::Vector3d(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1));
    const Eigen::Vector3d p(rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-2, 2));
    const TrianglePoint cp = closest_point_on_triangle(p, a, b, c);
    ASSERT_GE(cp.u, -1e-12);
    ASSERT_GE(cp.v, -1e-12);
    ASSERT_LE(cp.u + cp.v, 1 + 1e-12);
    ASSERT_NEAR((cp.point - ((1 - cp.u - cp.v) * a + cp.u * b + cp.v * c)).norm(), 0.0, 1e-9);
    for (int s = 0; s < 200; ++s) {
      double u = rng.uniform(), v = rng.uniform();
      if (u + v > 1) { u = 1 - u; v = 1 - v; }
      const Eigen::Vector3d x = (1 - u - v) * a + u * b + v * c;
      ASSERT_LE(cp.distance_squared, (p - x).squaredNorm() + 1e-12) << i;
    }
  }
}

TEST(ClosestPoint, EveryPolicyMatchesBruteForce) {
  std::vector<std::pair<std::string, TriangleMesh>> meshes = {
      {"demo", scene::demo_scene()}, {"soup", scene::random_triangles(4000, 5, 0.05f)}, {"slivers", slivers()}};
  for (const auto& [name, m] : meshes) {
    const MeshBvh bvh(m);
    Box b;
    for (const auto& v : m.vertices) b.extend(v);
    const auto qs = near_surface(m, 150, 0.02f * b.extent().norm(), 4);
    for (std::size_t i = 0; i < qs.size(); ++i) {
      const ClosestPoint ref = brute_closest(m, qs[i]);
      for (Traversal t : kAllTraversals) {
        ClosestPointOptions o;
        o.traversal = t;
        const ClosestPoint got = bvh.closest_point(qs[i], o);
        ASSERT_EQ(got.prim, ref.prim) << name << " " << to_string(t) << " query " << i;
        ASSERT_EQ(got.distance_squared, ref.distance_squared) << name << " " << to_string(t);
      }
      FullStackPolicy<2> fs;
      TrailPolicy<2, 0> tr;
      LeafCounter a, c;
      (void)bvh.closest_point(qs[i], std::numeric_limits<double>::infinity(), fs, a);
      (void)bvh.closest_point(qs[i], std::numeric_limits<double>::infinity(), tr, c);
      ASSERT_LE(c.max_leaf_visits(), 1) << name << " query " << i;
      ASSERT_EQ(a.s.leaves_visited, c.s.leaves_visited) << name << " query " << i;
    }
  }
}

TEST(ClosestPoint, MaxDistanceAndBadInput) {
  TriangleMesh m;
  m.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  m.triangles = {{0, 1, 2}};
  const MeshBvh bvh(m);
  ClosestPointOptions o;
  o.max_distance = 2.0;
  const ClosestPoint at = bvh.closest_point(Vec3(0.25f, 0.25f, 2.0f), o);  // exactly at 2: inclusive
  ASSERT_TRUE(at);
  EXPECT_EQ(at.distance(), 2.0);
  EXPECT_FLOAT_EQ(at.u, 0.25f);
  EXPECT_FLOAT_EQ(at.v, 0.25f);
  o.max_distance = 1.5;
  EXPECT_FALSE(bvh.closest_point(Vec3(0.25f, 0.25f, 2.0f), o));
  o.max_distance = -1;
  EXPECT_THROW((void)bvh.closest_point(Vec3(0, 0, 1), o), InvalidInput);
  EXPECT_THROW((void)bvh.closest_point(Vec3(0, std::nanf(""), 1)), InvalidInput);
  EXPECT_FALSE(MeshBvh(TriangleMesh{}).closest_point(Vec3(0, 0, 0)));
  // Zero-area triangles: the closest point of their edges.
  TriangleMesh d;
  d.vertices = {{0, 0, 0}, {2, 0, 0}, {1, 0, 0}, {5, 5, 5}};
  d.triangles = {{0, 1, 2}, {3, 3, 3}};
  const MeshBvh dbvh(d);
  const ClosestPoint cp = dbvh.closest_point(Vec3(1.5f, 1.0f, 0.0f));
  EXPECT_EQ(cp.prim, 0);
  EXPECT_NEAR(cp.distance(), 1.0, 1e-12);
  EXPECT_EQ(dbvh.closest_point(Vec3(5, 5, 6)).prim, 1);
}

TEST(ClosestPoint, BatchEqualsSingleOnOneAndTwoThreads) {
  const TriangleMesh m = scene::demo_scene();
  const MeshBvh bvh(m);
  const auto qs = near_surface(m, 400, 0.05f, 8);
  for (int threads : {1, 2}) {
    const auto batch = bvh.closest_points(qs, {}, threads);
    for (std::size_t i = 0; i < qs.size(); ++i) {
      const ClosestPoint one = bvh.closest_point(qs[i]);
      ASSERT_EQ(batch[i].prim, one.prim);
      ASSERT_EQ(batch[i].distance_squared, one.distance_squared);
      ASSERT_EQ(batch[i].point, one.point);
    }
  }
}
