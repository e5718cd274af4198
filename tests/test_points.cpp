// Point queries (kNN, radius, closest point) under every traversal policy against brute force;
// the trail's invariants for point queries; batch = single; bad input.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstring>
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

constexpr PointDistribution kAllDistributions[] = {PointDistribution::uniform,    PointDistribution::clustered,
                                                   PointDistribution::planar,     PointDistribution::collinear,
                                                   PointDistribution::duplicates, PointDistribution::far_from_origin};

using test_util::brute_force_knn;
using test_util::near_surface;

ClosestPoint brute_closest(const TriangleMesh& m, const Vec3& q) {
  ClosestPoint best;
  for (std::size_t i = 0; i < m.size(); ++i) {
    const auto& f = m.triangles[i];
    const TrianglePoint c = closest_point_on_triangle(q.cast<double>(), m.vertices[f[0]].cast<double>(),
                                                      m.vertices[f[1]].cast<double>(), m.vertices[f[2]].cast<double>());
    if (c.distance_squared < best.distance_squared) {
      best =
          ClosestPoint{static_cast<std::int32_t>(i), c.point.cast<float>(), float(c.u), float(c.v), c.distance_squared};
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
      case 0:
        q.push_back(pts[rng.below(pts.size())]);
        break;
      case 1:
        q.push_back(pts[rng.below(pts.size())] +
                    0.01f * b.extent().cwiseProduct(Vec3(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1))));
        break;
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
      // Both candidate lists under every policy and k: the sorted one on even queries, the heap on odd.
      const auto got =
          test_util::knn_with(bvh, qs[qi], ks[ki], p, obs, qi % 2 == 0 ? Candidates::sorted : Candidates::heap);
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
  // The library's binary short stacks: with the recorded path and a key per level.
  (check_knn_policy<ShortStackTrail<2, N>>(bvh, qs, expected, ks, name + " short" + std::to_string(N) + "+keys"), ...);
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
    const PointBvh bvh(pts);  // the binary policies below run on its binary tree
    const auto qs = make_queries(pts, 24, 5);
    std::vector<std::vector<std::vector<Neighbor>>> expected(qs.size());
    for (std::size_t qi = 0; qi < qs.size(); ++qi) {
      const auto all = brute_force_knn(pts, qs[qi], ks.back());
      for (std::size_t k : ks)
        expected[qi].emplace_back(all.begin(), all.begin() + static_cast<std::ptrdiff_t>(std::min(k, all.size())));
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
  const auto qs = make_queries(pts, 30, 2);
  for (int arity : test_util::kArities) {
    const PointBvh bvh(pts, test_util::with_arity(arity, PointBvh::default_build_options()));
    for (const Vec3& q : qs)
      for (Traversal t : kAllTraversals) {
        KnnOptions o;
        o.max_radius = 0.01f;
        o.traversal = t;
        ASSERT_EQ(bvh.knn(q, 50, o), brute_force_knn(pts, q, 50, 0.01f * 0.01f)) << arity << " " << to_string(t);
      }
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
  TrailPolicy<2, 0> fixed;
  LeafCounter with_fix;
  const auto r = test_util::knn_with(bvh, Vec3(0, 0, 0), 1, fixed, with_fix, Candidates::sorted);
  ASSERT_EQ(r.size(), 1u);
  EXPECT_EQ(r[0].index, 0u);
  EXPECT_EQ(with_fix.max_leaf_visits(), 1);
  TrailPolicy<2, 0, std::uint32_t, false> broken;
  LeafCounter without_fix;
  (void)test_util::knn_with(bvh, Vec3(0, 0, 0), 1, broken, without_fix, Candidates::sorted);
  EXPECT_EQ(without_fix.max_leaf_visits(), 2) << "the scene no longer exercises the fix";
}

TEST(Radius, EveryPolicyMatchesBruteForce) {
  for (PointDistribution d : kAllDistributions) {
    const auto pts = scene::points(d, 20000, 8);
    Box b;
    for (const auto& p : pts) b.extend(p);
    const float r = 0.02f * std::max(b.extent().maxCoeff(), 1e-3f);
    const auto qs = make_queries(pts, 20, 3);
    std::vector<std::vector<Neighbor>> expected;
    for (const Vec3& q : qs) expected.push_back(brute_force_knn(pts, q, pts.size(), r * r));
    for (int arity : test_util::kArities) {
      const PointBvh bvh(pts, test_util::with_arity(arity, PointBvh::default_build_options()));
      for (std::size_t i = 0; i < qs.size(); ++i)
        for (Traversal t : kAllTraversals) {
          RadiusOptions o;
          o.traversal = t;
          ASSERT_EQ(bvh.radius(qs[i], r, o), expected[i])
              << scene::to_string(d) << " arity " << arity << " " << to_string(t);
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

// The policy form with max_count (radius_on(), through the same bounded kNN options as the
// compiled call): the capped brute-force answer, and the same nodes and box tests as the compiled
// call under the matching traversal, at every arity.
TEST(Radius, PolicyFormCappedEqualsCompiledAndBruteForce) {
  const auto pts = scene::points(PointDistribution::clustered, 20000, 6);
  const float r = 0.01f;
  const auto qs = make_queries(pts, 20, 8);
  auto check = [&]<class Policy>(const PointBvh& bvh, Traversal t, const std::string& what) {
    for (std::size_t cap : {1u, 5u, 40u}) {
      RadiusOptions o;
      o.max_count = cap;
      o.traversal = t;
      for (std::size_t i = 0; i < qs.size(); ++i) {
        Policy policy;
        Stats form;
        std::vector<Neighbor> out(3);  // cleared by the call
        bvh.radius(qs[i], r, out, o, policy, form);
        ASSERT_EQ(out, brute_force_knn(pts, qs[i], cap, r * r)) << what << " cap " << cap << " query " << i;
        TraversalStats compiled;
        o.stats = &compiled;
        ASSERT_EQ(bvh.radius(qs[i], r, o), out) << what << " cap " << cap << " query " << i;
        o.stats = nullptr;
        EXPECT_EQ(form.s.nodes_visited, compiled.nodes_visited) << what << " cap " << cap << " query " << i;
        EXPECT_EQ(form.s.box_tests, compiled.box_tests) << what << " cap " << cap << " query " << i;
      }
    }
  };
  auto at = [&]<int A>() {
    const PointBvh bvh(pts, test_util::with_arity(A, PointBvh::default_build_options()));
    const std::string what = "arity " + std::to_string(A);
    check.template operator()<FullStackPolicy<A>>(bvh, Traversal::stack, what + " stack");
    check.template operator()<ShortStackTrail<A, 3>>(bvh, Traversal::short3, what + " short3");
    check.template operator()<PathTrail<A>>(bvh, Traversal::trail2, what + " trail2");
  };
  at.template operator()<2>();
  at.template operator()<4>();
  at.template operator()<8>();
}

TEST(Knn, TrailsRunOnTheirOwnPolicyObject) {
  // traverse() runs a LocalStatePolicy (every trail) on a local object of its own and leaves the
  // caller's untouched; the full stack uses the caller's. The answers are brute force's either way.
  static_assert(LocalStatePolicy<ShortStackTrail<2, 3>> && LocalStatePolicy<PathTrail<8>> &&
                LocalStatePolicy<StacklessTrail<4>> && LocalStatePolicy<TwoBitTrail>);
  static_assert(!LocalStatePolicy<FullStackPolicy<2>> && !LocalStatePolicy<FullStackPolicy<8>>);
  const auto pts = scene::points(PointDistribution::clustered, 20000, 21);
  const auto qs = make_queries(pts, 20, 22);
  auto check = [&]<class Policy>(const PointBvh& bvh, bool untouched, const std::string& what) {
    for (std::size_t i = 0; i < qs.size(); ++i) {
      Policy policy;
      std::memset(static_cast<void*>(&policy), 0xA5, sizeof(policy));
      unsigned char before[sizeof(Policy)];
      std::memcpy(before, static_cast<const void*>(&policy), sizeof(policy));
      NoStats none;
      std::vector<Neighbor> out(8);
      out.resize(bvh.knn(qs[i], 8, out, KnnOptions{}, policy, none));
      ASSERT_EQ(out, brute_force_knn(pts, qs[i], 8, std::numeric_limits<float>::infinity())) << what << " query " << i;
      EXPECT_EQ(std::memcmp(before, static_cast<const void*>(&policy), sizeof(policy)) == 0, untouched)
          << what << " query " << i;
    }
  };
  auto at = [&]<int A>() {
    const PointBvh bvh(pts, test_util::with_arity(A, PointBvh::default_build_options()));
    const std::string what = "arity " + std::to_string(A);
    check.template operator()<FullStackPolicy<A>>(bvh, false, what + " stack");
    check.template operator()<ShortStackTrail<A, 3>>(bvh, true, what + " short3");
    check.template operator()<StacklessTrail<A>>(bvh, true, what + " trail");
    check.template operator()<PathTrail<A>>(bvh, true, what + " trail2");
  };
  at.template operator()<2>();
  at.template operator()<4>();
  at.template operator()<8>();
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
    o.threads = threads;
    const NeighborLists lists = bvh.knn_batch(qs, 10, o);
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
    RadiusOptions ro;
    ro.threads = threads;
    const NeighborLists rl = bvh.radius_batch(qs, 0.01f, ro);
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

TriangleMesh with_zero_areas() {
  // A soup in which every fifth triangle has zero area (a repeated vertex, three collinear
  // vertices, or one point), so that those are often the closest: a mesh index measures them by
  // their edges (zero_area()), a mesh without any skips that test.
  TriangleMesh m = scene::random_triangles(2000, 11, 0.05f);
  for (std::size_t i = 0; i < m.triangles.size(); i += 5) {
    auto& t = m.triangles[i];
    const Vec3 a = m.vertices[t[0]], b = m.vertices[t[1]];
    const auto mid = static_cast<std::uint32_t>(m.vertices.size());
    m.vertices.push_back(Vec3(0.5f * (a + b)));
    switch (i / 5 % 3) {
      case 0:
        t[2] = t[0];
        break;
      case 1:
        t[2] = mid;
        break;
      default:
        t[1] = t[0];
        t[2] = t[0];
        break;
    }
  }
  return m;
}

}  // namespace

TEST(ClosestPoint, TriangleRoutineBeatsEverySample) {
  Rng rng(2);
  for (int i = 0; i < 2000; ++i) {
    const Eigen::Vector3d a(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1));
    const Eigen::Vector3d b(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1));
    const Eigen::Vector3d c = i % 10 == 0 ? Eigen::Vector3d(0.5 * (a + b))
                                          : Eigen::Vector3d(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1));
    const Eigen::Vector3d p(rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-2, 2));
    const TrianglePoint cp = closest_point_on_triangle(p, a, b, c);
    ASSERT_GE(cp.u, -1e-12);
    ASSERT_GE(cp.v, -1e-12);
    ASSERT_LE(cp.u + cp.v, 1 + 1e-12);
    ASSERT_NEAR((cp.point - ((1 - cp.u - cp.v) * a + cp.u * b + cp.v * c)).norm(), 0.0, 1e-9);
    for (int s = 0; s < 200; ++s) {
      double u = rng.uniform(), v = rng.uniform();
      if (u + v > 1) {
        u = 1 - u;
        v = 1 - v;
      }
      const Eigen::Vector3d x = (1 - u - v) * a + u * b + v * c;
      ASSERT_LE(cp.distance_squared, (p - x).squaredNorm() + 1e-12) << i;
    }
  }
}

// block_closest_points() measures four triangles at once without branches; the closest-point
// visitor ranks triangles by it and every answer must stay the one-triangle routine's, so each lane
// must equal closest_point_on_triangle()'s point, barycentrics and squared distance exactly. The
// triangles cover every region of the test (points all around them), zero-area ones (a repeated
// vertex, three collinear vertices, one point), slivers, and small triangles far from the origin.
TEST(ClosestPoint, FourTrianglesAtOnceEqualTheTriangleRoutine) {
  Rng rng(3);
  std::uint64_t flat = 0, checked = 0, promised_checked = 0;
  for (int trial = 0; trial < 20000; ++trial) {
    TriangleBlock block;
    LeafTriangle tris[4];
    const Vec3 centre =
        trial % 7 == 0 ? Vec3(rng.uniform(-1e4, 1e4), rng.uniform(-1e4, 1e4), rng.uniform(-1e4, 1e4)) : Vec3::Zero();
    const float size = trial % 5 == 0 ? 1e-3f : 1.0f;
    for (int lane = 0; lane < 4; ++lane) {
      auto point = [&] {
        return Vec3(centre + size * Vec3(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1)));
      };
      LeafTriangle& t = tris[lane];
      t = {point(), point(), point()};
      switch ((trial + lane) % 9) {
        case 0:
          t.v2 = t.v0;
          break;  // a repeated vertex
        case 1:
          t.v2 = Vec3(0.5f * (t.v0 + t.v1));
          break;  // collinear (or nearly, in float)
        case 2:
          t.v1 = t.v0;
          t.v2 = t.v0;
          break;  // one point
        case 3:
          t.v2 = Vec3(t.v0 + 1e-4f * (t.v2 - t.v0));
          break;  // a sliver
        default:
          break;
      }
      block.set(lane, t);
    }
    for (int s = 0; s < 8; ++s) {
      const Eigen::Vector3d q =
          (centre + 2.0f * size * Vec3(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1))).cast<double>();
      BlockPoints got, promised;
      block_closest_points(q, block, 0xfu, got);
      // Promised no zero-area lane (what a mesh without any does): the others, bit for bit.
      unsigned with_area = 0;
      for (int lane = 0; lane < 4; ++lane)
        if (!zero_area(tris[lane].v0.cast<double>(), tris[lane].v1.cast<double>(), tris[lane].v2.cast<double>()))
          with_area |= 1u << lane;
      block_closest_points(q, block, with_area, promised, false);
      for (int lane = 0; lane < 4; ++lane) {
        const LeafTriangle& t = tris[lane];
        const TrianglePoint c =
            closest_point_on_triangle(q, t.v0.cast<double>(), t.v1.cast<double>(), t.v2.cast<double>());
        ASSERT_EQ(got.distance_squared[lane], c.distance_squared) << "trial " << trial << " lane " << lane;
        ASSERT_EQ(got.x[lane], c.point.x()) << "trial " << trial << " lane " << lane;
        ASSERT_EQ(got.y[lane], c.point.y()) << "trial " << trial << " lane " << lane;
        ASSERT_EQ(got.z[lane], c.point.z()) << "trial " << trial << " lane " << lane;
        ASSERT_EQ(got.u[lane], c.u) << "trial " << trial << " lane " << lane;
        ASSERT_EQ(got.v[lane], c.v) << "trial " << trial << " lane " << lane;
        if (with_area >> lane & 1u) {
          ASSERT_EQ(promised.distance_squared[lane], c.distance_squared) << "trial " << trial << " lane " << lane;
          ASSERT_EQ(promised.x[lane], c.point.x()) << "trial " << trial << " lane " << lane;
          ASSERT_EQ(promised.u[lane], c.u) << "trial " << trial << " lane " << lane;
          ASSERT_EQ(promised.v[lane], c.v) << "trial " << trial << " lane " << lane;
          ++promised_checked;
        }
        ++checked;
        flat += !(with_area >> lane & 1u);
      }
    }
  }
  EXPECT_EQ(checked, 20000u * 8u * 4u);
  EXPECT_GT(flat, checked / 10);             // the zero-area cases were reached
  EXPECT_GT(promised_checked, checked / 2);  // and the promise was held to on most lanes
}

TEST(ClosestPoint, EveryPolicyMatchesBruteForce) {
  std::vector<std::pair<std::string, TriangleMesh>> meshes = {{"demo", scene::demo_scene()},
                                                              {"soup", scene::random_triangles(4000, 5, 0.05f)},
                                                              {"slivers", slivers()},
                                                              {"zero areas", with_zero_areas()}};
  for (const auto& [name, m] : meshes) {
    const MeshBvh bvh2(m, test_util::with_arity(2)), bvh4(m, test_util::with_arity(4)), bvh8(m);
    ASSERT_EQ(bvh8.arity(), 8);
    bool zero_areas = false;  // what the index must have found, which saves a test where false
    for (const auto& f : m.triangles)
      zero_areas = zero_areas || zero_area(m.vertices[f[0]].cast<double>(), m.vertices[f[1]].cast<double>(),
                                           m.vertices[f[2]].cast<double>());
    ASSERT_EQ(zero_areas, name == "zero areas") << name;
    ASSERT_EQ(bvh8.zero_area_triangles(), zero_areas) << name;
    ASSERT_EQ(bvh2.zero_area_triangles(), zero_areas) << name;
    const MeshBvh* by_arity[] = {&bvh2, &bvh4, &bvh8};
    Box b;
    for (const auto& v : m.vertices) b.extend(v);
    const auto qs = near_surface(m, 150, 0.02f * b.extent().norm(), 4);
    for (std::size_t i = 0; i < qs.size(); ++i) {
      const ClosestPoint ref = brute_closest(m, qs[i]);
      for (const MeshBvh* bvh : by_arity)
        for (Traversal t : kAllTraversals) {
          ClosestPointOptions o;
          o.traversal = t;
          const ClosestPoint got = bvh->closest_point(qs[i], o);
          ASSERT_EQ(got.prim, ref.prim) << name << " arity " << bvh->arity() << " " << to_string(t) << " query " << i;
          ASSERT_EQ(got.distance_squared, ref.distance_squared)
              << name << " arity " << bvh->arity() << " " << to_string(t);
        }
      FullStackPolicy<2> fs;
      TrailPolicy<2, 0> tr;
      LeafCounter a, c;
      (void)bvh2.closest_point(qs[i], {}, fs, a);
      (void)bvh2.closest_point(qs[i], {}, tr, c);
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
    ClosestPointOptions o;
    o.threads = threads;
    const auto batch = bvh.closest_point_batch(qs, o);
    for (std::size_t i = 0; i < qs.size(); ++i) {
      const ClosestPoint one = bvh.closest_point(qs[i]);
      ASSERT_EQ(batch[i].prim, one.prim);
      ASSERT_EQ(batch[i].distance_squared, one.distance_squared);
      ASSERT_EQ(batch[i].point, one.point);
    }
  }
}

// =================================================================================================
// The API: Eigen input of every layout, and the caller-memory forms against the convenience forms
// (and brute force). (Meant for tests/test_api.cpp; kept here until that file is in the build.)
// =================================================================================================

namespace {

// The kNN answers of `bvh` equal those of `ref` (the same tree, the same points in leaf order).
void expect_same_knn(const PointBvh& bvh, const PointBvh& ref, const std::vector<Vec3>& qs, const std::string& what) {
  ASSERT_EQ(bvh.size(), ref.size()) << what;
  EXPECT_EQ(bvh.leaf_points(), ref.leaf_points()) << what;
  for (std::size_t i = 0; i < qs.size(); ++i)
    for (std::size_t k : {1u, 8u, 40u})
      ASSERT_EQ(bvh.knn(qs[i], k), ref.knn(qs[i], k)) << what << " query " << i << " k " << k;
}

// Queries at each of `pts` find that point, at distance 0, as their nearest.
void expect_points_are(const PointBvh& bvh, const std::vector<Vec3>& pts, const std::string& what) {
  ASSERT_EQ(bvh.size(), pts.size()) << what;
  for (std::size_t i = 0; i < pts.size(); ++i) {
    const auto nn = bvh.knn(pts[i], 1);
    ASSERT_EQ(nn.size(), 1u) << what;
    EXPECT_EQ(nn[0].index, i) << what << " point " << i;
    EXPECT_EQ(nn[0].distance_squared, 0.0f) << what << " point " << i;
    EXPECT_EQ(bvh.knn(pts[i] + Vec3(0.3f, -0.2f, 0.1f), 3), brute_force_knn(pts, pts[i] + Vec3(0.3f, -0.2f, 0.1f), 3))
        << what << " point " << i;
  }
}

std::vector<Ray> api_rays(const TriangleMesh& m, std::size_t n, std::uint64_t seed) {
  Rng rng(seed);
  Box b;
  for (const auto& v : m.vertices) b.extend(v);
  std::vector<Ray> rays;
  for (std::size_t i = 0; i < n; ++i) {
    const Vec3 o(rng.uniform(b.min.x(), b.max.x()), rng.uniform(b.min.y(), b.max.y()),
                 rng.uniform(b.min.z(), b.max.z()));
    Vec3 d(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1));
    if (d.isZero()) d.x() = 1;
    // Every third ray is short, so that some rays miss and some are not occluded.
    rays.emplace_back(o, d, 0.0f, i % 3 == 0 ? 0.05f : std::numeric_limits<float>::infinity());
  }
  return rays;
}

}  // namespace

TEST(Api, PointsFromEveryEigenLayoutEqualTheVectorInput) {
  const auto pts = scene::points(PointDistribution::clustered, 5000, 41);
  const auto n = static_cast<Eigen::Index>(pts.size());
  const PointBvh ref(pts);
  const auto qs = make_queries(pts, 30, 42);
  for (const Vec3& q : qs) ASSERT_EQ(ref.knn(q, 8), brute_force_knn(pts, q, 8));

  Eigen::Matrix<float, Eigen::Dynamic, 3> col_major(n, 3);
  Eigen::Matrix<float, Eigen::Dynamic, 3, Eigen::RowMajor> row_major(n, 3);
  Eigen::Matrix3Xf by_column(3, n);
  Eigen::MatrixXd rows_d(n, 3), cols_d(3, n);
  std::vector<float> flat(3 * pts.size());
  for (Eigen::Index i = 0; i < n; ++i) {
    const Vec3& p = pts[static_cast<std::size_t>(i)];
    col_major.row(i) = p.transpose();
    row_major.row(i) = p.transpose();
    by_column.col(i) = p;
    rows_d.row(i) = p.cast<double>().transpose();
    cols_d.col(i) = p.cast<double>();
    for (int a = 0; a < 3; ++a) flat[3 * static_cast<std::size_t>(i) + static_cast<std::size_t>(a)] = p[a];
  }
  expect_same_knn(PointBvh(col_major), ref, qs, "Matrix<float, Dynamic, 3>");
  expect_same_knn(PointBvh(row_major), ref, qs, "Matrix<float, Dynamic, 3, RowMajor>");
  expect_same_knn(PointBvh(by_column), ref, qs, "Matrix3Xf");
  expect_same_knn(PointBvh(rows_d), ref, qs, "MatrixXd N x 3");
  expect_same_knn(PointBvh(cols_d), ref, qs, "MatrixXd 3 x N");
  const Eigen::Map<const Eigen::Matrix<float, Eigen::Dynamic, 3, Eigen::RowMajor>> map_rows(flat.data(), n, 3);
  expect_same_knn(PointBvh(map_rows), ref, qs, "Map N x 3 over a float array");
  const Eigen::Map<const Eigen::Matrix3Xf> map_cols(flat.data(), 3, n);
  expect_same_knn(PointBvh(map_cols), ref, qs, "Map 3 x N over a float array");
  // Build options pass through.
  auto o = PointBvh::default_build_options();
  o.arity = 8;
  const PointBvh wide(row_major, o);
  EXPECT_EQ(wide.arity(), 8);
  expect_same_knn(wide, PointBvh(pts, o), qs, "Matrix<float, Dynamic, 3, RowMajor>, arity 8");
}

TEST(Api, EigenShapesAndTheThreeByThreeCase) {
  Eigen::MatrixXf bad = Eigen::MatrixXf::Zero(4, 5);
  try {
    const PointBvh b(bad);
    FAIL() << "expected InvalidInput";
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("4 x 5"), std::string::npos) << e.what();
  }
  EXPECT_THROW(PointBvh(Eigen::MatrixXd::Zero(2, 7)), InvalidInput);

  // Not symmetric: its rows and its columns are different point sets.
  Eigen::MatrixXf m3(3, 3);
  m3 << 0, 1, 2, 10, 20, 30, -5, 7, 100;
  std::vector<Vec3> rows, cols;
  for (Eigen::Index i = 0; i < 3; ++i) {
    rows.emplace_back(m3.row(i).transpose());
    cols.emplace_back(m3.col(i));
  }
  // A dynamic 3 x 3 matrix: three points, one per row (numpy's convention).
  expect_points_are(PointBvh(m3), rows, "MatrixXf 3 x 3");
  // A type that fixes 3 columns: one per row, 3 x 3 or not.
  const Eigen::Matrix3f fixed = m3;
  expect_points_are(PointBvh(fixed), rows, "Matrix3f");
  // A type that fixes 3 rows only: one per column.
  const Eigen::Matrix3Xf by_column = m3;
  ASSERT_EQ(by_column.cols(), 3);
  expect_points_are(PointBvh(by_column), cols, "Matrix3Xf with 3 columns");
  // And the rows really are not the columns.
  EXPECT_NE(PointBvh(m3).knn(cols[0], 1)[0].distance_squared, 0.0f);
}

TEST(Api, MeshFromEigenEqualsTheRowMajorInput) {
  const TriangleMesh s = scene::sphere(Vec3(0.1f, 0.2f, 0.3f), 1.0f, 8, 16);
  const auto nv = static_cast<Eigen::Index>(s.vertices.size());
  const auto nf = static_cast<Eigen::Index>(s.triangles.size());
  ASSERT_NE(nv, 3);
  ASSERT_NE(nf, 3);
  Eigen::Matrix<float, Eigen::Dynamic, 3, Eigen::RowMajor> vr(nv, 3);
  Eigen::Matrix<int, Eigen::Dynamic, 3, Eigen::RowMajor> fr(nf, 3);
  Eigen::MatrixXd vd(nv, 3);
  Eigen::Matrix3Xi fc(3, nf);
  for (Eigen::Index i = 0; i < nv; ++i) {
    vr.row(i) = s.vertices[static_cast<std::size_t>(i)].transpose();
    vd.row(i) = s.vertices[static_cast<std::size_t>(i)].cast<double>().transpose();
  }
  for (Eigen::Index i = 0; i < nf; ++i)
    for (Eigen::Index a = 0; a < 3; ++a) {
      const int v = static_cast<int>(s.triangles[static_cast<std::size_t>(i)][static_cast<std::size_t>(a)]);
      fr(i, a) = v;
      fc(a, i) = v;
    }
  const TriangleMesh from_rows = TriangleMesh::from_eigen(vr, fr);
  EXPECT_EQ(from_rows.vertices, s.vertices);
  EXPECT_EQ(from_rows.triangles, s.triangles);
  const TriangleMesh mixed = TriangleMesh::from_eigen(vd, fc);
  EXPECT_EQ(mixed.vertices, from_rows.vertices);
  EXPECT_EQ(mixed.triangles, from_rows.triangles);
  // The index built from it answers as the one from the original mesh.
  const MeshBvh a(s), b(mixed);
  for (const Ray& r : api_rays(s, 50, 3)) {
    const Hit ha = a.intersect(r), hb = b.intersect(r);
    ASSERT_EQ(ha.prim, hb.prim);
    ASSERT_EQ(ha.t, hb.t);
  }
  // A negative face index, in either layout.
  Eigen::Matrix3Xi neg = fc;
  neg(1, 4) = -1;
  try {
    (void)TriangleMesh::from_eigen(vd, neg);
    FAIL() << "expected InvalidInput";
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("triangle 4"), std::string::npos) << e.what();
  }
  fr(2, 0) = -7;
  EXPECT_THROW((void)TriangleMesh::from_eigen(vr, fr), InvalidInput);
  // Faces of a shape that is neither F x 3 nor 3 x F.
  EXPECT_THROW((void)TriangleMesh::from_eigen(vd, Eigen::MatrixXi::Zero(4, 5)), InvalidInput);
}

TEST(Api, KnnAndRadiusIntoCallerMemoryEqualTheConvenienceForms) {
  const auto pts = scene::points(PointDistribution::clustered, 3000, 51);
  const std::vector<Vec3> few(pts.begin(), pts.begin() + 20);
  const auto qs = make_queries(pts, 60, 52);
  Box box;
  for (const auto& p : pts) box.extend(p);
  const float r = 0.03f * box.extent().maxCoeff();
  const Neighbor garbage{12345u, -1.0f};
  for (int arity : test_util::kArities) {
    const BuildOptions bo = test_util::with_arity(arity, PointBvh::default_build_options());
    const PointBvh bvh(pts, bo), tiny(few, bo);
    const Neighbor missing{static_cast<std::uint32_t>(pts.size()), std::numeric_limits<float>::infinity()};
    const Neighbor missing_tiny{static_cast<std::uint32_t>(few.size()), std::numeric_limits<float>::infinity()};
    for (Traversal t : kAllTraversals) {
      const std::string what = "arity " + std::to_string(arity) + " " + to_string(t);
      KnnOptions ko;
      ko.traversal = t;
      RadiusOptions ro;
      ro.traversal = t;
      // kNN into a span: larger than needed, only the first n are written.
      for (std::size_t k : {1u, 7u, 40u}) {
        std::vector<Neighbor> out(k + 3, garbage);
        for (std::size_t i = 0; i < qs.size(); ++i) {
          std::fill(out.begin(), out.end(), garbage);
          const std::size_t n = bvh.knn(qs[i], k, out, ko);
          ASSERT_EQ(n, k) << what;
          const auto expected = brute_force_knn(pts, qs[i], k);
          ASSERT_TRUE(
              std::equal(out.begin(), out.begin() + static_cast<std::ptrdiff_t>(n), expected.begin(), expected.end()))
              << what << " query " << i << " k " << k;
          ASSERT_EQ(bvh.knn(qs[i], k, ko), expected) << what;
          for (std::size_t j = n; j < out.size(); ++j) ASSERT_EQ(out[j], garbage) << what << " wrote past n";
        }
        // A short output throws.
        std::vector<Neighbor> short_out(k - 1);
        EXPECT_THROW(bvh.knn(qs[0], k, short_out, ko), InvalidInput) << what;
      }
      // k > size(): the output needs only size() entries.
      {
        std::vector<Neighbor> out(few.size());
        for (const Vec3& q : qs) {
          ASSERT_EQ(tiny.knn(q, 30, out, ko), few.size()) << what;
          ASSERT_EQ(out, brute_force_knn(few, q, 30)) << what;
        }
      }
      // Radius into one reused vector (an empty answer after a full one clears it).
      {
        std::vector<Neighbor> buf;
        RadiusOptions capped = ro;
        capped.max_count = 3;
        for (const Vec3& q : qs) {
          for (const Vec3& at : {q, Vec3(q + Vec3::Constant(1e4f))}) {
            bvh.radius(at, r, buf, ro);
            const auto expected = brute_force_knn(pts, at, pts.size(), r * r);
            ASSERT_EQ(buf, expected) << what;
            ASSERT_EQ(buf, bvh.radius(at, r, ro)) << what;
            bvh.radius(at, r, buf, capped);
            ASSERT_EQ(buf, bvh.radius(at, r, capped)) << what;
            ASSERT_EQ(buf.size(), std::min<std::size_t>(3, expected.size())) << what;
            ASSERT_TRUE(std::equal(buf.begin(), buf.end(), expected.begin())) << what;
          }
        }
      }
      for (int threads : {1, 2}) {
        const std::string wt = what + " threads " + std::to_string(threads);
        KnnOptions kb = ko;
        kb.threads = threads;
        RadiusOptions rb = ro;
        rb.threads = threads;
        // knn_batch into a Q x k table, equal to the lists and to one query at a time; the
        // counters sum those of the single queries.
        {
          const std::size_t k = 10;
          TraversalStats batch_stats, single_stats;
          std::vector<Neighbor> table(qs.size() * k, garbage);
          KnnOptions counted = kb;
          counted.stats = &batch_stats;
          bvh.knn_batch(qs, k, table, counted);
          const NeighborLists lists = bvh.knn_batch(qs, k, kb);
          ASSERT_EQ(lists.size(), qs.size()) << wt;
          KnnOptions single = ko;
          single.stats = &single_stats;
          for (std::size_t i = 0; i < qs.size(); ++i) {
            const std::span<const Neighbor> row(table.data() + i * k, k);
            const auto one = bvh.knn(qs[i], k, single);
            ASSERT_TRUE(std::equal(row.begin(), row.end(), one.begin(), one.end())) << wt << " query " << i;
            ASSERT_TRUE(std::equal(lists[i].begin(), lists[i].end(), one.begin(), one.end())) << wt << " query " << i;
          }
          EXPECT_EQ(batch_stats.queries, qs.size()) << wt;
          EXPECT_EQ(batch_stats.nodes_visited, single_stats.nodes_visited) << wt;
          EXPECT_EQ(batch_stats.box_tests, single_stats.box_tests) << wt;
          // A wrong output size throws, one too few or one too many.
          EXPECT_THROW(bvh.knn_batch(qs, k, std::span<Neighbor>(table).first(table.size() - 1), kb), InvalidInput)
              << wt;
          std::vector<Neighbor> longer(table.size() + 1);
          EXPECT_THROW(bvh.knn_batch(qs, k, longer, kb), InvalidInput) << wt;
        }
        // k > size(): the entries after the size() found are {size(), +inf}, scipy's marker.
        {
          const std::size_t k = few.size() + 5;
          std::vector<Neighbor> table(qs.size() * k, garbage);
          tiny.knn_batch(qs, k, table, kb);
          const NeighborLists lists = tiny.knn_batch(qs, k, kb);
          for (std::size_t i = 0; i < qs.size(); ++i) {
            const auto expected = brute_force_knn(few, qs[i], k);
            ASSERT_EQ(expected.size(), few.size());
            for (std::size_t j = 0; j < k; ++j)
              ASSERT_EQ(table[i * k + j], j < expected.size() ? expected[j] : missing_tiny)
                  << wt << " query " << i << " rank " << j;
            ASSERT_TRUE(std::equal(lists[i].begin(), lists[i].end(), expected.begin(), expected.end())) << wt;
          }
        }
        // With max_radius: the rows end in missing markers where fewer are within it.
        {
          const std::size_t k = 10;
          KnnOptions bounded = kb;
          bounded.max_radius = r;
          std::vector<Neighbor> table(qs.size() * k, garbage);
          bvh.knn_batch(qs, k, table, bounded);
          const NeighborLists lists = bvh.knn_batch(qs, k, bounded);
          std::size_t short_rows = 0, full_rows = 0;
          for (std::size_t i = 0; i < qs.size(); ++i) {
            const auto expected = brute_force_knn(pts, qs[i], k, r * r);
            (expected.size() < k ? short_rows : full_rows) += 1;
            for (std::size_t j = 0; j < k; ++j)
              ASSERT_EQ(table[i * k + j], j < expected.size() ? expected[j] : missing)
                  << wt << " query " << i << " rank " << j;
            ASSERT_TRUE(std::equal(lists[i].begin(), lists[i].end(), expected.begin(), expected.end())) << wt;
          }
          EXPECT_GT(short_rows, 0u) << "the radius should leave some rows short";
          EXPECT_GT(full_rows, 0u) << "the radius should fill some rows";
        }
        // radius_batch into lists reused from another batch, plain and capped.
        {
          NeighborLists lists;
          bvh.radius_batch(std::span<const Vec3>(qs).first(7), 3 * r, lists, rb);
          ASSERT_EQ(lists.size(), 7u);
          bvh.radius_batch(qs, r, lists, rb);
          ASSERT_EQ(lists.size(), qs.size()) << wt;
          const NeighborLists fresh = bvh.radius_batch(qs, r, rb);
          ASSERT_EQ(fresh.offsets, lists.offsets) << wt;
          ASSERT_EQ(fresh.neighbors, lists.neighbors) << wt;
          for (std::size_t i = 0; i < qs.size(); ++i) {
            const auto expected = brute_force_knn(pts, qs[i], pts.size(), r * r);
            ASSERT_TRUE(std::equal(lists[i].begin(), lists[i].end(), expected.begin(), expected.end()))
                << wt << " query " << i;
          }
          RadiusOptions capped = rb;
          capped.max_count = 4;
          bvh.radius_batch(qs, r, lists, capped);
          ASSERT_EQ(lists.size(), qs.size()) << wt;
          for (std::size_t i = 0; i < qs.size(); ++i) {
            const auto one = bvh.radius(qs[i], r, capped);
            ASSERT_TRUE(std::equal(lists[i].begin(), lists[i].end(), one.begin(), one.end())) << wt << " query " << i;
          }
        }
      }
    }
  }
}

TEST(Api, MeshBatchesIntoSpansEqualTheConvenienceForms) {
  const TriangleMesh m = scene::demo_scene();
  const auto rays = api_rays(m, 300, 61);
  const auto qs = near_surface(m, 200, 0.05f, 62);
  std::vector<Hit> bf_hit;
  std::vector<bool> bf_any;
  std::vector<ClosestPoint> bf_closest;
  std::size_t hits = 0, misses = 0;
  for (const Ray& r : rays) {
    bf_hit.push_back(test_util::brute_force_hit(m, r));
    bf_any.push_back(test_util::brute_force_any(m, r));
    (bf_hit.back() ? hits : misses) += 1;
  }
  EXPECT_GT(hits, 0u);
  EXPECT_GT(misses, 0u);
  for (const Vec3& q : qs) bf_closest.push_back(brute_closest(m, q));
  for (int arity : test_util::kArities) {
    const MeshBvh bvh(m, test_util::with_arity(arity));
    for (Traversal t : kAllTraversals) {
      const std::string what = "arity " + std::to_string(arity) + " " + to_string(t);
      std::vector<Hit> hit_out(rays.size());
      std::vector<std::uint8_t> occ_out(rays.size());
      std::vector<ClosestPoint> cp_out(qs.size());
      for (int threads : {1, 2}) {
        const std::string wt = what + " threads " + std::to_string(threads);
        TraversalStats batch_stats, single_stats;
        const RayOptions ro{.traversal = t, .threads = threads};
        const RayOptions counted{.traversal = t, .stats = &batch_stats, .threads = threads};
        const RayOptions single{.traversal = t, .stats = &single_stats};
        std::fill(hit_out.begin(), hit_out.end(), Hit{12345, -1.0f, 0.0f, 0.0f});
        std::fill(occ_out.begin(), occ_out.end(), std::uint8_t{7});
        bvh.intersect_batch(rays, hit_out, counted);
        bvh.occluded_batch(rays, occ_out, ro);
        const std::vector<Hit> hit_vec = bvh.intersect_batch(rays, ro);
        const std::vector<std::uint8_t> occ_vec = bvh.occluded_batch(rays, ro);
        ASSERT_EQ(hit_vec.size(), rays.size());
        ASSERT_EQ(occ_vec, occ_out) << wt;
        for (std::size_t i = 0; i < rays.size(); ++i) {
          const Hit one = bvh.intersect(rays[i], single);
          ASSERT_EQ(hit_out[i].prim, bf_hit[i].prim) << wt << " ray " << i;
          ASSERT_EQ(hit_out[i].prim, one.prim) << wt << " ray " << i;
          ASSERT_EQ(hit_vec[i].prim, one.prim) << wt << " ray " << i;
          if (one) {
            ASSERT_EQ(hit_out[i].t, bf_hit[i].t) << wt << " ray " << i;
            ASSERT_EQ(hit_out[i].t, one.t) << wt << " ray " << i;
            ASSERT_EQ(hit_out[i].u, one.u) << wt << " ray " << i;
            ASSERT_EQ(hit_out[i].v, one.v) << wt << " ray " << i;
            ASSERT_EQ(hit_vec[i].t, one.t) << wt << " ray " << i;
          }
          ASSERT_EQ(occ_out[i], bf_any[i] ? 1 : 0) << wt << " ray " << i;
          ASSERT_EQ(occ_out[i], bvh.occluded(rays[i], ro) ? 1 : 0) << wt << " ray " << i;
        }
        EXPECT_EQ(batch_stats.queries, rays.size()) << wt;
        EXPECT_EQ(batch_stats.nodes_visited, single_stats.nodes_visited) << wt;
        // Closest points, unlimited and within a maximum distance (some then find nothing).
        for (double max_distance : {std::numeric_limits<double>::infinity(), 0.02}) {
          ClosestPointOptions co;
          co.traversal = t;
          co.threads = threads;
          co.max_distance = max_distance;
          std::fill(cp_out.begin(), cp_out.end(), ClosestPoint{12345, Vec3::Zero(), 0.0f, 0.0f, -1.0});
          bvh.closest_point_batch(qs, cp_out, co);
          const std::vector<ClosestPoint> cp_vec = bvh.closest_point_batch(qs, co);
          std::size_t found = 0;
          for (std::size_t i = 0; i < qs.size(); ++i) {
            const ClosestPoint one = bvh.closest_point(qs[i], co);
            const bool within = bf_closest[i].distance_squared <= max_distance * max_distance;
            ASSERT_EQ(cp_out[i].prim, within ? bf_closest[i].prim : -1) << wt << " query " << i;
            ASSERT_EQ(cp_out[i].prim, one.prim) << wt << " query " << i;
            ASSERT_EQ(cp_vec[i].prim, one.prim) << wt << " query " << i;
            ASSERT_EQ(cp_out[i].distance_squared, one.distance_squared) << wt << " query " << i;
            ASSERT_EQ(cp_out[i].point, one.point) << wt << " query " << i;
            ASSERT_EQ(cp_vec[i].distance_squared, one.distance_squared) << wt << " query " << i;
            if (within) {
              ASSERT_EQ(cp_out[i].distance_squared, bf_closest[i].distance_squared) << wt << " query " << i;
              ++found;
            }
          }
          EXPECT_GT(found, 0u) << wt;
          if (max_distance < 1.0) {
            EXPECT_LT(found, qs.size()) << wt << ": the maximum distance should leave some out";
          }
        }
        // A wrong output size throws.
        std::vector<Hit> hit_long(rays.size() + 1);
        std::vector<std::uint8_t> occ_long(rays.size() + 1);
        std::vector<ClosestPoint> cp_long(qs.size() + 1);
        EXPECT_THROW(bvh.intersect_batch(rays, hit_long, ro), InvalidInput) << wt;
        EXPECT_THROW(bvh.intersect_batch(rays, std::span<Hit>(hit_out).first(rays.size() - 1), ro), InvalidInput) << wt;
        EXPECT_THROW(bvh.occluded_batch(rays, occ_long, ro), InvalidInput) << wt;
        EXPECT_THROW(bvh.occluded_batch(rays, std::span<std::uint8_t>(occ_out).first(rays.size() - 1), ro),
                     InvalidInput)
            << wt;
        ClosestPointOptions co;
        co.threads = threads;
        co.traversal = t;
        EXPECT_THROW(bvh.closest_point_batch(qs, cp_long, co), InvalidInput) << wt;
        EXPECT_THROW(bvh.closest_point_batch(qs, std::span<ClosestPoint>(cp_out).first(qs.size() - 1), co),
                     InvalidInput)
            << wt;
      }
    }
  }
}
