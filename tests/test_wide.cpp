// Wide trees (4 and 8 children) and the 2-bit trail: the SIMD node test against the scalar one,
// collapsed trees, and the matrix {arity 2, 4, 8, quantised 4 and 8} x {stack, short 1, 3, 5, trail, trail2, short 1 and 3 with the recorded path}
// x {closest hit, any hit, closest point, kNN, radius} against brute force, no leaf twice.
#include <gtest/gtest.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <functional>
#include <limits>
#include <map>
#include <unordered_map>
#include <unordered_set>

#include "trailbvh/bvh/quantized_bvh.hpp"
#include "trailbvh/bvh/wide_bvh.hpp"
#include "trailbvh/error.hpp"
#include "trailbvh/mesh_bvh.hpp"
#include "trailbvh/point_bvh.hpp"
#include "trailbvh/random.hpp"
#include "trailbvh/scene/procedural.hpp"
#include "test_util.hpp"

using namespace trailbvh;

namespace {

using LeafCounter = test_util::VisitRecorder;
using test_util::brute_force_knn;

bool same_bits(float a, float b) { return (std::isnan(a) && std::isnan(b)) || std::memcmp(&a, &b, 4) == 0; }

// Compares every lane implementation this build compiled (SSE four lanes at a time, AVX eight)
// with the scalar ray_box_entry and point_box_distance_squared, bit for bit, on random boxes and
// on adversarial ones: empty slots, zero-width boxes, origins on slab planes, rays along an axis
// (zero direction components make 0 * inf = NaN slab distances). Returns the implementations it
// compared.
template <int N>
std::string check_lanes(std::uint64_t seed) {
  Rng rng(seed);
  std::string compared;
  for (int trial = 0; trial < 4000; ++trial) {
    WideNode<N> n{};
    for (int s = 0; s < N; ++s) {
      for (int a = 0; a < 3; ++a) {
        float lo = std::round(rng.uniform(-4, 4) * 4) / 4, hi = lo + std::round(rng.uniform(0, 3) * 4) / 4;
        if (trial % 5 == 1 && s % 2 == 0) hi = lo;  // zero-width along this axis
        if (trial % 7 == 0 && s == N - 1) {         // an empty slot
          lo = std::numeric_limits<float>::infinity();
          hi = -lo;
        }
        n.lo[a][s] = lo;
        n.hi[a][s] = hi;
      }
    }
    // Origins on slab planes and zero direction components produce the NaN cases.
    Vec3 o(std::round(rng.uniform(-5, 5) * 4) / 4, std::round(rng.uniform(-5, 5) * 4) / 4, rng.uniform(-5, 5));
    Vec3 d(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1));
    if (trial % 3 == 0) d[static_cast<int>(rng.below(3))] = 0.0f;
    if (trial % 11 == 0) {  // along an axis
      const int axis = static_cast<int>(rng.below(3));
      d = Vec3::Zero();
      d[axis] = rng.uniform() < 0.5f ? -1.0f : 1.0f;
    }
    if (d.isZero()) d.x() = 1.0f;
    const RayData r(Ray(o, d, rng.uniform(0, 1)));
    alignas(32) float ray_scalar[N], point_scalar[N], got[N];
    for (int s = 0; s < N; ++s) {
      const Vec3 lo(n.lo[0][s], n.lo[1][s], n.lo[2][s]), hi(n.hi[0][s], n.hi[1][s], n.hi[2][s]);
      ray_scalar[s] = ray_box_entry(r, lo, hi);
      point_scalar[s] = point_box_distance_squared(o, lo, hi);
    }
    auto expect_lanes = [&](const char* impl, const float* want, const char* what) {
      for (int s = 0; s < N; ++s)
        ASSERT_TRUE(same_bits(got[s], want[s]))
            << impl << " " << what << " lane " << s << " of " << N << ": " << got[s] << " vs scalar " << want[s];
    };
    ray_box_entries_portable<N>(r, n.lo, n.hi, got);
    expect_lanes("portable", ray_scalar, "ray");
    point_box_distances_portable<N>(o, n.lo, n.hi, got);
    expect_lanes("portable", point_scalar, "point");
    compared = "portable";
#if defined(TRAILBVH_USE_SSE)
    for (int at = 0; at < N; at += 4) {
      simd::ray4(r, n.lo[0] + at, n.lo[1] + at, n.lo[2] + at, n.hi[0] + at, n.hi[1] + at, n.hi[2] + at, got + at);
    }
    expect_lanes("sse", ray_scalar, "ray");
    for (int at = 0; at < N; at += 4) {
      simd::point4(o, n.lo[0] + at, n.lo[1] + at, n.lo[2] + at, n.hi[0] + at, n.hi[1] + at, n.hi[2] + at, got + at);
    }
    expect_lanes("sse", point_scalar, "point");
    compared += " sse";
#endif
#if defined(TRAILBVH_USE_AVX)
    if constexpr (N == 8) {
      simd::ray8(r, n.lo, n.hi, got);
      expect_lanes("avx", ray_scalar, "ray");
      simd::point8(o, n.lo, n.hi, got);
      expect_lanes("avx", point_scalar, "point");
      // The survivors in registers (closest hit under the full stack): the lanes the keys keep
      // under the bound, and their entries.
      const int count = 2 + trial % 7;
      const float bound = trial % 4 == 0 ? std::numeric_limits<float>::infinity() : rng.uniform(0, 6);
      __m256 entry;
      const auto live =
          static_cast<unsigned>(_mm256_movemask_ps(simd::ray8_survivors(r, n.lo, n.hi, bound, count, entry)));
      _mm256_storeu_ps(got, entry);
      for (int s = 0; s < N; ++s) {
        const bool keep = s < count && !culled(ray_scalar[s], bound);
        EXPECT_EQ((live >> s & 1u) != 0, keep)
            << "avx survivors lane " << s << " key " << ray_scalar[s] << " bound " << bound;
        if (keep) {
          EXPECT_TRUE(same_bits(got[s], ray_scalar[s])) << "avx survivor entry lane " << s;
        }
      }
      compared += " avx";
    }
#endif
    // And what the traversal calls.
    ray_box_entries<N>(r, n.lo, n.hi, got);
    expect_lanes(simd_name(), ray_scalar, "ray (dispatched)");
    point_box_distances<N>(o, n.lo, n.hi, got);
    expect_lanes(simd_name(), point_scalar, "point (dispatched)");
  }
  return compared;
}

// Checks a collapsed tree: boxes nested, every leaf position in exactly one leaf, depth within the
// trail's bound; every wide leaf a union of whole binary leaves, and one holding more than one
// binary leaf holds at most `max_leaf` primitives (collapse()'s max_leaf_size).
template <int N>
void check_collapsed(const Bvh& bin, const WideBvh<N>& w, std::uint32_t max_leaf = 0) {
  ASSERT_FALSE(w.empty());
  std::vector<int> seen(bin.prim_index.size(), 0);
  std::vector<std::uint32_t> owner(bin.prim_index.size());  // the wide leaf holding each position
  int deepest = 0;
  std::function<void(std::uint32_t, int, const Box&)> walk = [&](std::uint32_t id, int depth, const Box& box) {
    deepest = std::max(deepest, depth);
    if (WideBvh<N>::is_leaf(id)) {
      const WideLeaf& l = w.leaf(id);
      for (std::uint32_t i = l.first; i < l.first + l.count; ++i) {
        ++seen[i];
        owner[i] = id;
      }
      return;
    }
    ASSERT_LE(depth, WideBvh<N>::kMaxDepth - 1) << "an inner node below the trail's last level";
    const WideNode<N>& n = w.nodes[id];
    ASSERT_GE(n.count(), 2u);
    ASSERT_LE(n.count(), static_cast<std::uint32_t>(N));
    for (std::uint32_t s = 0; s < n.count(); ++s) {
      const Box c(Vec3(n.lo[0][s], n.lo[1][s], n.lo[2][s]), Vec3(n.hi[0][s], n.hi[1][s], n.hi[2][s]));
      ASSERT_TRUE((c.min.array() >= box.min.array()).all() && (c.max.array() <= box.max.array()).all());
      walk(n.child[s], depth + 1, c);
    }
  };
  walk(w.root(), 0, w.bounds);
  // Every position of a binary leaf in exactly one wide leaf; the gaps a packed index leaves
  // between its leaves (pack_leaves()) in none.
  std::vector<int> in_binary(bin.prim_index.size(), 0);
  for (const BvhNode& n : bin.nodes)
    if (n.is_leaf())
      for (std::uint32_t i = n.index; i < n.index + n.count; ++i) ++in_binary[i];
  for (std::size_t i = 0; i < seen.size(); ++i) {
    ASSERT_LE(in_binary[i], 1) << "leaf position " << i << " in two binary leaves";
    ASSERT_EQ(seen[i], in_binary[i]) << "leaf position " << i;
  }
  std::vector<int> binary_leaves(w.leaves.size(), 0);
  for (const BvhNode& n : bin.nodes) {
    if (!n.is_leaf()) continue;
    const std::uint32_t o = owner[n.index];
    for (std::uint32_t i = n.index; i < n.index + n.count; ++i) ASSERT_EQ(owner[i], o) << "a binary leaf was cut";
    ++binary_leaves[o & ~WideBvh<N>::kLeafBit];
  }
  for (std::size_t l = 0; l < w.leaves.size(); ++l) {
    if (binary_leaves[l] > 1) {
      ASSERT_LE(w.leaves[l].count, max_leaf) << "wide leaf " << l;
    }
  }
  EXPECT_EQ(w.depth, deepest);
  EXPECT_LE(w.depth, WideBvh<N>::kMaxDepth);
  EXPECT_LE(w.depth, bin.depth);
}

// Calls f(policy, name) for every policy of the matrix at arity A.
template <int A, class F>
void for_each_policy(F&& f) {
  f(FullStackPolicy<A>{}, "stack");
  f(TrailPolicy<A, 1>{}, "short1");
  f(TrailPolicy<A, 3>{}, "short3");
  f(TrailPolicy<A, 5>{}, "short5");
  f(TrailPolicy<A, 0>{}, "trail");
  f(PathTrail<A>{}, "trail2");
  f(TrailPolicy<A, 1, std::uint32_t, true, true>{}, "short1+path");
  f(TrailPolicy<A, 3, std::uint32_t, true, true>{}, "short3+path");
  f(TrailPolicy<A, 1, std::uint32_t, true, true, true>{}, "short1+keys");
  f(TrailPolicy<A, 3, std::uint32_t, true, true, true>{}, "short3+keys");
  f(BestFirstPolicy<A>{}, "best");
  // Eight runs fill up on most queries: the depth-first fallback is exercised too.
  f(BestFirstPolicy<A, std::uint32_t, 8>{}, "best, 8 runs");
}

template <int A>
void mesh_matrix(const TriangleMesh& m, const std::vector<Ray>& rays, const std::vector<Vec3>& queries,
                 bool quantize = false) {
  BuildOptions o;
  o.arity = A;
  o.quantize = quantize;
  const MeshBvh bvh(m, o);
  ASSERT_EQ(bvh.arity(), A);
  ASSERT_EQ(bvh.trees().quantized(), quantize);
  std::vector<Hit> hits;
  std::vector<ClosestPoint> closest;
  for (const Ray& r : rays) hits.push_back(test_util::brute_force_hit(m, r));
  const MeshBvh reference(m, test_util::with_arity(2));
  for (const Vec3& q : queries) {
    FullStackPolicy<2> p;
    NoStats none;
    closest.push_back(reference.closest_point(q, {}, p, none));
  }
  for_each_policy<A>([&](auto policy, const char* name) {
    using P = decltype(policy);
    for (std::size_t i = 0; i < rays.size(); ++i) {
      P p;
      LeafCounter c;
      const Hit h = bvh.intersect(rays[i], p, c);
      ASSERT_EQ(h.prim, hits[i].prim) << "arity " << A << " " << name << " ray " << i;
      if (h) {
        ASSERT_EQ(h.t, hits[i].t) << "arity " << A << " " << name << " ray " << i;
      }
      ASSERT_LE(c.max_leaf_visits(), 1) << "arity " << A << " " << name << " ray " << i;
      P q;
      LeafCounter d;
      ASSERT_EQ(bvh.occluded(rays[i], q, d), bool(hits[i])) << "arity " << A << " " << name << " ray " << i;
    }
    for (std::size_t i = 0; i < queries.size(); ++i) {
      P p;
      LeafCounter c;
      const ClosestPoint cp = bvh.closest_point(queries[i], {}, p, c);
      ASSERT_EQ(cp.prim, closest[i].prim) << "arity " << A << " " << name << " query " << i;
      ASSERT_EQ(cp.distance_squared, closest[i].distance_squared);
      ASSERT_LE(c.max_leaf_visits(), 1) << "arity " << A << " " << name << " closest " << i;
    }
  });
}

template <int A>
void point_matrix(const std::vector<Vec3>& pts, const std::vector<Vec3>& queries, float radius,
                  BuildOptions o = PointBvh::default_build_options()) {
  o.arity = A;
  const PointBvh bvh(pts, o);
  const float inf = std::numeric_limits<float>::infinity();
  const std::size_t ks[] = {1, 10, 50};
  std::vector<std::vector<std::vector<Neighbor>>> knn_expected(queries.size());
  std::vector<std::vector<Neighbor>> radius_expected;
  for (std::size_t i = 0; i < queries.size(); ++i) {
    for (std::size_t k : ks) knn_expected[i].push_back(brute_force_knn(pts, queries[i], k, inf));
    radius_expected.push_back(brute_force_knn(pts, queries[i], pts.size(), radius * radius));
  }
  for_each_policy<A>([&](auto policy, const char* name) {
    using P = decltype(policy);
    for (std::size_t i = 0; i < queries.size(); ++i) {
      for (std::size_t j = 0; j < 3; ++j) {
        P p;
        LeafCounter c;
        const auto got = test_util::knn_with(bvh, queries[i], ks[j], p, c, Candidates::sorted);
        ASSERT_EQ(got, knn_expected[i][j]) << "arity " << A << " " << name << " query " << i << " k " << ks[j];
        ASSERT_LE(c.max_leaf_visits(), 1) << "arity " << A << " " << name << " kNN " << i;
      }
      P p;
      LeafCounter c;
      const auto got = test_util::radius_with(bvh, queries[i], radius, p, c);
      ASSERT_EQ(got, radius_expected[i]) << "arity " << A << " " << name;
      ASSERT_LE(c.max_leaf_visits(), 1);
    }
  });
}

std::vector<Ray> some_rays(const TriangleMesh& m, std::uint64_t seed, int n) {
  Rng rng(seed);
  Box b;
  for (const auto& v : m.vertices) b.extend(v);
  std::vector<Ray> rays;
  for (int i = 0; i < n; ++i) {
    const Vec3 o(rng.uniform(b.min.x(), b.max.x()), rng.uniform(b.min.y(), b.max.y()),
                 rng.uniform(b.min.z(), b.max.z()));
    Vec3 d(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1));
    if (i % 5 == 0) d = Vec3::Zero(), d[static_cast<int>(rng.below(3))] = 1.0f;
    if (d.isZero()) d.x() = 1;
    rays.emplace_back(o, d);
  }
  return rays;
}

// Point i of the chain tree: on a line, 1 apart.
Vec3 chain_point(std::uint32_t i) { return Vec3(static_cast<float>(i), 0.0f, 0.0f); }

// A binary tree as deep as the trail allows: inner node d holds leaf d (one point) and the
// chain of the points after it; 62 inner levels, 63 points.
Bvh chain_bvh() {
  Bvh b;
  const std::uint32_t n = kMaxTrailDepth + 1;
  for (std::uint32_t i = 0; i < n; ++i) b.prim_index.push_back(i);
  b.nodes.resize(1);
  std::uint32_t inner = 0;
  for (std::uint32_t d = 0; d + 1 < n; ++d) {
    const auto c = static_cast<std::uint32_t>(b.nodes.size());
    b.nodes.resize(b.nodes.size() + 2);
    b.nodes[inner] = BvhNode{chain_point(d), c, chain_point(n - 1), 0};
    b.nodes[c] = BvhNode{chain_point(d), d, chain_point(d), 1};
    inner = c + 1;
  }
  b.nodes[inner] = BvhNode{chain_point(n - 1), n - 1, chain_point(n - 1), 1};
  b.depth = kMaxTrailDepth;
  return b;
}

}  // namespace

TEST(Wide, SimdLanesEqualTheScalarTest) {
  const std::string four = check_lanes<4>(1), eight = check_lanes<8>(2);
  std::printf("lanes compared with the scalar test: 4 wide: %s; 8 wide: %s (traversal uses %s)\n", four.c_str(),
              eight.c_str(), simd_name());
#if defined(__AVX__) && !defined(TRAILBVH_PORTABLE)
  EXPECT_NE(eight.find("avx"), std::string::npos) << "an AVX build must test its AVX lanes";
#endif
#if defined(__SSE2__) && !defined(TRAILBVH_PORTABLE)
  EXPECT_NE(four.find("sse"), std::string::npos) << "an x86-64 build must test its SSE lanes";
#endif
}

TEST(Wide, CollapsedTreesAreValidAndFitTheTrail) {
  const TriangleMesh m = scene::random_triangles(30000, 3, 0.02f);
  std::vector<Vec3> centroids;
  const std::vector<Box> bounds = test_util::triangle_bounds(m, centroids);
  const Bvh bin = build_bvh(bounds, centroids, {});
  check_collapsed(bin, collapse<4>(bin));
  check_collapsed(bin, collapse<8>(bin));
  EXPECT_LT(collapse<4>(bin).nodes.size(), bin.nodes.size() / 2);
  // Small subtrees taken as one leaf (BuildOptions::wide_leaf_size): still valid, and the nodes
  // fuller, so fewer of them.
  for (const std::uint32_t k : {2u, 4u, 8u, 16u}) {
    check_collapsed(bin, collapse<4>(bin, k), k);
    check_collapsed(bin, collapse<8>(bin, k), k);
  }
  EXPECT_LT(collapse<8>(bin, 8).nodes.size(), collapse<8>(bin).nodes.size() * 3 / 4);
  EXPECT_LT(collapse<8>(bin, 8).leaves.size(), collapse<8>(bin).leaves.size());
  // The deepest binary tree the trail allows: a hand-made chain of 62 inner levels.
  const Bvh deep = chain_bvh();
  ASSERT_EQ(deep.depth, kMaxTrailDepth);
  check_collapsed(deep, collapse<4>(deep));
  check_collapsed(deep, collapse<8>(deep));
}

TEST(Wide, WideMeshTreesTakeSmallSubtreesAsLeaves) {
  // BuildOptions::wide_leaf_size 0 (the default): subtrees of up to 8 triangles may become one
  // leaf of a wide tree (the SAH collapse's choice); a greedy 4-wide tree, or wide_leaf_size 1,
  // keeps the binary leaves.
  const TriangleMesh m = scene::random_triangles(20000, 4, 0.02f);
  const MeshBvh eight(m, test_util::with_arity(8)), four(m, test_util::with_arity(4));
  BuildOptions as_built = test_util::with_arity(8);
  as_built.wide_leaf_size = 1;
  const MeshBvh kept(m, as_built);
  BuildOptions greedy = test_util::with_arity(4);
  greedy.wide_collapse = WideCollapse::greedy;
  const MeshBvh four_greedy(m, greedy);
  const std::size_t binary_leaves = eight.bvh().leaf_count();
  check_collapsed(eight.bvh(), eight.trees().get<8>(), 8);
  check_collapsed(four.bvh(), four.trees().get<4>(), 8);
  EXPECT_LT(eight.trees().get<8>().leaves.size(), binary_leaves * 9 / 10);
  EXPECT_LT(eight.trees().get<8>().nodes.size(), kept.trees().get<8>().nodes.size() * 3 / 4);
  EXPECT_LT(four.trees().get<4>().leaves.size(), binary_leaves);
  EXPECT_EQ(four_greedy.trees().get<4>().leaves.size(), binary_leaves);
  EXPECT_EQ(kept.trees().get<8>().leaves.size(), binary_leaves);
}

namespace {

// The cost collapse() minimises under WideCollapse::sah (wide_bvh.hpp): each inner node's box
// area, and each leaf's times 4 / N per block of four primitives; half areas in double from the
// corners in double, as the collapse takes them.
template <int N>
double collapse_cost(const WideBvh<N>& w) {
  double cost = 0.0;
  std::function<void(std::uint32_t, const Box&)> walk = [&](std::uint32_t id, const Box& box) {
    const Eigen::Vector3d e = box.max.cast<double>() - box.min.cast<double>();
    const double area = e.x() * e.y() + e.y() * e.z() + e.z() * e.x();
    if (WideBvh<N>::is_leaf(id)) {
      cost += 4.0 / N * area * ((w.leaf(id).count + 3) / 4);
      return;
    }
    cost += area;
    for (std::uint32_t s = 0; s < w.nodes[id].count(); ++s) walk(w.nodes[id].child[s], w.child_box(id, s));
  };
  walk(w.root(), w.bounds);
  return cost;
}

}  // namespace

TEST(Wide, SahCollapseCostsNoMoreThanTheGreedyOne) {
  // Every tree the greedy collapse makes (below the trail's depth limit) is one the SAH collapse
  // weighs: binary nodes as wide nodes, children that cover each one's subtree, subtrees within
  // the leaf size as leaves. So the SAH collapse's tree costs no more, at every leaf size, and
  // less where the two differ; both are valid trees (check_collapsed).
  const TriangleMesh scenes[] = {scene::random_triangles(30000, 3, 0.02f), scene::random_triangles(20000, 9, 0.1f)};
  for (const TriangleMesh& m : scenes) {
    std::vector<Vec3> centroids;
    const std::vector<Box> bounds = test_util::triangle_bounds(m, centroids);
    const Bvh bin = build_bvh(bounds, centroids, {});
    for (const std::uint32_t k : {1u, 4u, 8u}) {
      const WideBvh<4> s4 = collapse<4>(bin, k), g4 = collapse<4>(bin, k, WideCollapse::greedy);
      const WideBvh<8> s8 = collapse<8>(bin, k), g8 = collapse<8>(bin, k, WideCollapse::greedy);
      check_collapsed(bin, s4, k);
      check_collapsed(bin, s8, k);
      EXPECT_LE(collapse_cost(s4), collapse_cost(g4) * (1.0 + 1e-12)) << "leaf size " << k;
      EXPECT_LE(collapse_cost(s8), collapse_cost(g8) * (1.0 + 1e-12)) << "leaf size " << k;
    }
    EXPECT_LT(collapse_cost(collapse<8>(bin, 8)), 0.99 * collapse_cost(collapse<8>(bin, 8, WideCollapse::greedy)));
  }
  // Boxes whose float areas overflow: the costs are taken in double, and the tree is still whole.
  TriangleMesh huge = scene::random_triangles(3000, 5, 0.05f);
  for (Vec3& v : huge.vertices) v *= 1e30f;
  std::vector<Vec3> centroids;
  const std::vector<Box> bounds = test_util::triangle_bounds(huge, centroids);
  const Bvh bin = build_bvh(bounds, centroids, {});
  check_collapsed(bin, collapse<4>(bin, 8), 8);
  check_collapsed(bin, collapse<8>(bin, 8), 8);
  EXPECT_THROW((void)collapse<8>(bin, 8, static_cast<WideCollapse>(2)), InvalidInput);
}

TEST(Wide, MeshLeavesArePackedIntoBlocks) {
  // MeshBvh packs its leaf positions (pack_leaves()) so that every leaf of the tree it queries by
  // default lies in one TriangleBlock of four, or starts one when it holds more: the same
  // leaves as the unpacked trees', in the same order with the same triangles, and gaps between
  // them that no leaf holds. The blocks hold each position's triangle, gaps included.
  const TriangleMesh m = scene::random_triangles(20000, 4, 0.02f);
  for (int arity : {2, 4, 8})
    for (bool quantize : {false, true}) {
      if (quantize && arity == 2) continue;
      BuildOptions o = test_util::with_arity(arity);
      o.quantize = quantize;
      const std::string label = "arity " + std::to_string(arity) + (quantize ? " quantised" : "");
      const MeshBvh index(m, o);
      const Trees plain(build_triangle_bvh(m.vertices, m.triangles, o), o);
      auto packed_leaves = [&](const Trees& t) {
        std::vector<WideLeaf> out;
        if (arity == 2) {
          for (const BvhNode& n : t.binary().nodes)
            if (n.is_leaf()) out.push_back({n.index, n.count});
        } else if (arity == 4) {
          out = quantize ? t.get_quantized<4>().leaves : t.get<4>().leaves;
        } else {
          out = quantize ? t.get_quantized<8>().leaves : t.get<8>().leaves;
        }
        return out;
      };
      const Bvh &b = index.bvh(), &pb = plain.binary();
      EXPECT_EQ(index.references(), pb.prim_index.size()) << label;
      ASSERT_EQ(b.prim_index.size() % 4, 0u) << label;
      ASSERT_EQ(index.leaf_blocks().size() * 4, b.prim_index.size()) << label;
      const std::vector<WideLeaf> got = packed_leaves(index.trees()), want = packed_leaves(plain);
      ASSERT_EQ(got.size(), want.size()) << label;
      std::size_t gaps = b.prim_index.size();
      for (std::size_t l = 0; l < got.size(); ++l) {
        const WideLeaf &g = got[l], &w = want[l];
        ASSERT_EQ(g.count, w.count) << label << " leaf " << l;
        if (g.count <= 4)
          ASSERT_EQ(g.first / 4, (g.first + g.count - 1) / 4) << label << " leaf " << l << " crosses a block";
        else
          ASSERT_EQ(g.first % 4, 0u) << label << " leaf " << l << " does not start a block";
        for (std::uint32_t k = 0; k < g.count; ++k)
          ASSERT_EQ(b.prim_index[g.first + k], pb.prim_index[w.first + k]) << label << " leaf " << l;
        gaps -= g.count;
      }
      ASSERT_EQ(b.nodes.size(), pb.nodes.size()) << label;
      for (std::size_t i = 0; i < b.nodes.size(); ++i) {
        const BvhNode &x = b.nodes[i], &y = pb.nodes[i];
        ASSERT_EQ(x.count, y.count) << label << " node " << i;
        if (!x.is_leaf()) continue;
        for (std::uint32_t k = 0; k < x.count; ++k)
          ASSERT_EQ(b.prim_index[x.index + k], pb.prim_index[y.index + k]) << label << " binary leaf " << i;
      }
      for (std::uint32_t i = 0; i < b.prim_index.size(); ++i) {
        const LeafTriangle t = block_triangle(index.leaf_blocks().data(), i);
        const auto& f = m.triangles[b.prim_index[i]];
        ASSERT_TRUE(t.v0 == m.vertices[f[0]] && t.v1 == m.vertices[f[1]] && t.v2 == m.vertices[f[2]])
            << label << " position " << i;
      }
      if (arity == 8 && !quantize) check_collapsed(b, index.trees().get<8>(), 8);
      std::printf("%s: %zu leaf positions for %zu references (%zu gaps)\n", label.c_str(), b.prim_index.size(),
                  index.references(), gaps);
      EXPECT_LT(gaps, index.references() / 2) << label;
    }
}

TEST(Wide, MatrixOnMeshes) {
  const TriangleMesh m = scene::demo_scene();
  const auto rays = some_rays(m, 4, 300);
  Rng rng(5);
  std::vector<Vec3> qs;
  for (int i = 0; i < 100; ++i)
    qs.emplace_back(rng.uniform(-1.1f, 1.1f), rng.uniform(-1.1f, 1.1f), rng.uniform(-1.1f, 1.1f));
  mesh_matrix<2>(m, rays, qs);
  mesh_matrix<4>(m, rays, qs);
  mesh_matrix<8>(m, rays, qs);
  mesh_matrix<4>(m, rays, qs, true);
  mesh_matrix<8>(m, rays, qs, true);
}

TEST(Wide, MatrixOnPointSets) {
  for (auto d : {scene::PointDistribution::clustered, scene::PointDistribution::duplicates}) {
    const auto pts = scene::points(d, 20000, 6);
    const auto qs = scene::points(scene::PointDistribution::uniform, 40, 7);
    point_matrix<2>(pts, qs, 0.02f);
    point_matrix<4>(pts, qs, 0.02f);
    point_matrix<8>(pts, qs, 0.02f);
    BuildOptions quantized = PointBvh::default_build_options();
    quantized.quantize = true;
    point_matrix<4>(pts, qs, 0.02f, quantized);
    point_matrix<8>(pts, qs, 0.02f, quantized);
  }
}

// Leaves entered by closest-point queries under policy P, summed over `qs`.
template <class P>
std::uint64_t closest_point_leaves(const MeshBvh& bvh, const std::vector<Vec3>& qs) {
  Stats s;
  for (const Vec3& q : qs) {
    P p;
    (void)bvh.closest_point(q, {}, p, s);
  }
  return s.s.leaves_visited;
}

// Queries near the demo room's walls (test_util::near_surface()) and uniform in a box 10x its own:
// closest points there.
std::vector<Vec3> near_and_far_queries(const TriangleMesh& m) {
  Box b;
  for (const auto& v : m.vertices) b.extend(v);
  std::vector<Vec3> qs = test_util::near_surface(m, 400, 0.01f * b.extent().norm(), 21);
  Rng rng(22);
  for (int i = 0; i < 400; ++i)
    qs.push_back(b.center() +
                 5.0f * b.extent().cwiseProduct(Vec3(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1))));
  return qs;
}

TEST(BestFirst, EntersFewerLeavesThanTheFullStack) {
  // Best-first enters a node only while it is nearer than every pending one, so it skips the
  // leaves that depth-first order enters before a nearer sibling's answer culls them. (The
  // answers are the full stack's: the matrix tests.)
  const TriangleMesh m = scene::demo_scene();
  const auto qs = near_and_far_queries(m);
  const MeshBvh b4(m, test_util::with_arity(4)), b8(m, test_util::with_arity(8));
  EXPECT_LT(closest_point_leaves<BestFirstPolicy<4>>(b4, qs), closest_point_leaves<FullStackPolicy<4>>(b4, qs));
  EXPECT_LT(closest_point_leaves<BestFirstPolicy<8>>(b8, qs), closest_point_leaves<FullStackPolicy<8>>(b8, qs));
}

TEST(BestFirst, GoesDepthFirstWhenItsRunsAreFull) {
  // With eight runs the policy falls back to its stack on the binary tree's deeper queries, and
  // then enters leaves that the 64-run policy's order skips; no leaf is entered twice, and the
  // answers are the full stack's.
  const TriangleMesh m = scene::demo_scene();
  const auto qs = near_and_far_queries(m);
  const MeshBvh b2(m, test_util::with_arity(2));
  EXPECT_GT((closest_point_leaves<BestFirstPolicy<2, std::uint32_t, 8>>(b2, qs)),
            closest_point_leaves<BestFirstPolicy<2>>(b2, qs));
  for (const Vec3& q : qs) {
    BestFirstPolicy<2, std::uint32_t, 8> p;
    FullStackPolicy<2> f;
    LeafCounter c;
    NoStats none;
    const ClosestPoint got = b2.closest_point(q, {}, p, c), want = b2.closest_point(q, {}, f, none);
    ASSERT_EQ(got.prim, want.prim);
    ASSERT_EQ(got.distance_squared, want.distance_squared);
    ASSERT_LE(c.max_leaf_visits(), 1);
  }
}

TEST(Wide, TraversalOnTheDeepestTrees) {
  // The 62-level chain, collapsed to 4 and 8 children (31 and 21 levels), and quantised: kNN under
  // the stackless trail and a short stack equals brute force, with no leaf twice.
  const Bvh deep = chain_bvh();
  const auto w4 = collapse<4>(deep);
  const auto w8 = collapse<8>(deep);
  const auto q4 = quantize(w4);
  const auto q8 = quantize(w8);
  std::vector<Vec3> pts;  // leaf order = point order here
  for (std::uint32_t i = 0; i < deep.prim_index.size(); ++i) pts.push_back(chain_point(i));
  const float inf = std::numeric_limits<float>::infinity();
  auto run = [&](const auto& tree, auto policy, const Vec3& q, std::size_t k) {
    std::vector<Neighbor> out(k);
    KnnVisitor<SortedCandidates> v(q, out, k, inf, pts.data(), deep.prim_index.data());
    LeafCounter c;
    traverse(tree, v, policy, c);
    EXPECT_LE(c.max_leaf_visits(), 1);
    out.resize(v.finish());
    return out;
  };
  for (std::uint32_t i = 0; i < pts.size(); i += 4) {
    const Vec3 q = chain_point(i) + Vec3(0.3f, 0.2f, 0);
    for (std::size_t k : {1u, 5u}) {
      const auto expect = brute_force_knn(pts, q, k, inf);
      ASSERT_EQ(run(deep, TrailPolicy<2, 0>{}, q, k), expect) << i;
      ASSERT_EQ(run(deep, TwoBitTrail{}, q, k), expect) << i;
      ASSERT_EQ(run(w4, TrailPolicy<4, 0>{}, q, k), expect) << i;
      ASSERT_EQ(run(w4, TrailPolicy<4, 2>{}, q, k), expect) << i;
      ASSERT_EQ(run(w4, PathTrail<4>{}, q, k), expect) << i;
      ASSERT_EQ(run(w4, TrailPolicy<4, 2, std::uint32_t, true, true>{}, q, k), expect) << i;
      ASSERT_EQ(run(w8, TrailPolicy<8, 0>{}, q, k), expect) << i;
      ASSERT_EQ(run(w8, TrailPolicy<8, 3>{}, q, k), expect) << i;
      ASSERT_EQ(run(w8, PathTrail<8>{}, q, k), expect) << i;
      ASSERT_EQ(run(w8, TrailPolicy<8, 3, std::uint32_t, true, true>{}, q, k), expect) << i;
      ASSERT_EQ(run(deep, TrailPolicy<2, 3, std::uint32_t, true, true>{}, q, k), expect) << i;
      ASSERT_EQ(run(q4, TrailPolicy<4, 0>{}, q, k), expect) << i;
      ASSERT_EQ(run(q4, PathTrail<4>{}, q, k), expect) << i;
      ASSERT_EQ(run(q8, TrailPolicy<8, 3>{}, q, k), expect) << i;
      ASSERT_EQ(run(q8, PathTrail<8>{}, q, k), expect) << i;
    }
  }
}

TEST(Wide, RuntimeArityAndTraversalSelection) {
  const TriangleMesh m = scene::demo_scene();
  const auto rays = some_rays(m, 9, 100);
  const MeshBvh ref(m);
  for (int arity : test_util::kArities) {
    BuildOptions o;
    o.arity = arity;
    const MeshBvh bvh(m, o);
    for (Traversal t : kAllTraversals) {
      TraversalStats s;
      for (const Ray& r : rays)
        ASSERT_EQ(bvh.intersect(r, {.traversal = t, .stats = &s}).prim,
                  ref.intersect(r, {.traversal = Traversal::stack}).prim);
      // A node test is `arity` box tests (an inner root's own box is not tested: its children's
      // are); the recorded path (trail2, and the short stacks on a binary tree) skips some.
      const std::uint64_t tested = static_cast<std::uint64_t>(arity) * (s.nodes_visited - s.leaves_visited);
      const bool short_stack = t != Traversal::stack && t != Traversal::trail && t != Traversal::trail2;
      if (t == Traversal::trail2 || (short_stack && arity == 2 && s.restarts > 0)) {
        EXPECT_LT(s.box_tests, tested);
      } else {
        EXPECT_EQ(s.box_tests, tested) << to_string(t);
      }
    }
  }
  BuildOptions bad;
  bad.arity = 3;
  EXPECT_THROW(MeshBvh(m, bad), InvalidInput);
  BuildOptions negative;
  negative.wide_leaf_size = -1;
  EXPECT_THROW(MeshBvh(m, negative), InvalidInput);
  BuildOptions unknown = test_util::with_arity(8);
  unknown.wide_collapse = static_cast<WideCollapse>(7);
  EXPECT_THROW(MeshBvh(m, unknown), InvalidInput);
  // A policy of another arity than the one built is an error, not a crash.
  const MeshBvh two(m, test_util::with_arity(2));
  TrailPolicy<4, 0> p4;
  TrailPolicy<8, 0> p8;
  NoStats none;
  EXPECT_THROW((void)two.intersect(rays[0], p4, none), InvalidInput);
  EXPECT_THROW((void)two.intersect(rays[0], p8, none), InvalidInput);
  // The default mesh index is 8-wide: a 4-wide policy has no tree there either.
  ASSERT_EQ(ref.arity(), 8);
  EXPECT_THROW((void)ref.intersect(rays[0], p4, none), InvalidInput);
}

TEST(Wide, RecordedPathSavesBoxTestsWithTheSameResults) {
  // trail2 (the stackless trail with the recorded path) against the 1-bit trail, at every arity:
  // the same answers and leaves, fewer box tests. The paper's 2-bit trail (one least key, no key
  // per level) makes at least as many restarts as the 1-bit trail (docs/TRAILS.md, "The recorded
  // path"): on the restart path it no longer sees that a sibling was culled since, which the 1-bit
  // trail records at once. (trail2 keeps a least key per level instead, and restarts only to enter
  // something: the test after this one.)
  const auto pts = scene::points(scene::PointDistribution::clustered, 50000, 11);
  const auto qs = scene::points(scene::PointDistribution::uniform, 300, 12);
  const TriangleMesh m = scene::demo_scene();
  const auto rays = some_rays(m, 13, 500);
  for (int arity : test_util::kArities) {
    auto po = PointBvh::default_build_options();
    po.arity = arity;
    const PointBvh bvh(pts, po);
    TraversalStats one, two;
    Stats paper;
    for (const Vec3& q : qs) {
      KnnOptions a, b;
      a.traversal = Traversal::trail;
      b.traversal = Traversal::trail2;
      a.stats = &one;
      b.stats = &two;
      const auto expect = bvh.knn(q, 20, a);
      ASSERT_EQ(expect, bvh.knn(q, 20, b)) << arity;
      if (arity == 2) {
        TwoBitTrail p;
        std::vector<Neighbor> c(20);
        c.resize(bvh.knn(q, 20, c, {}, p, paper));
        ASSERT_EQ(expect, c);
      }
    }
    EXPECT_LT(two.box_tests, one.box_tests) << arity;
    EXPECT_EQ(two.leaves_visited, one.leaves_visited) << arity;
    if (arity == 2) {
      EXPECT_GE(paper.s.restarts, one.restarts);
      EXPECT_LT(two.restarts, paper.s.restarts);
    }
    const MeshBvh mb(m, test_util::with_arity(arity));
    TraversalStats r1, r2;
    for (const Ray& r : rays)
      ASSERT_EQ(mb.intersect(r, {.traversal = Traversal::trail, .stats = &r1}).prim,
                mb.intersect(r, {.traversal = Traversal::trail2, .stats = &r2}).prim)
          << arity;
    EXPECT_LT(r2.box_tests, r1.box_tests) << arity;
    std::printf("arity %d: box tests, recorded path / 1-bit trail: kNN %.3f, rays %.3f\n", arity,
                double(two.box_tests) / double(one.box_tests), double(r2.box_tests) / double(r1.box_tests));
  }
}

// Counts the restarts after which nothing new was entered before the next restart or the end (the
// events it does not count are NoStats' no-ops).
struct WastedRestarts : NoStats {
  static constexpr bool enabled = true;
  std::unordered_set<std::uint32_t> seen;  // nodes entered in this query
  bool open = false;                       // a restart has entered nothing new yet
  std::size_t restarts = 0, wasted = 0;
  void begin() {
    seen.clear();
    open = false;
  }
  void end() { wasted += open; }
  void enter(std::uint32_t node, bool) {
    if (seen.insert(node).second) open = false;
  }
  void restart() {
    ++restarts;
    wasted += open;
    open = true;
  }
};

TEST(Wide, RecordedPathRestartsOnlyToEnterSomething) {
  // At every arity trail2 keeps, per level, the least key of the survivors its node left, so it
  // ends a node whose children the bound has culled since without a restart, and each restart
  // enters a node the query has not entered before. With one least key since the query began
  // (trail2 before it kept keys per level; the paper's 2-bit trail, TwoBitTrail) or since the last
  // restart (the 1-bit trail), restarts that find everything culled remain. Closest hit, kNN and
  // closest point, with the same answers as the full stack.
  const TriangleMesh m = scene::demo_scene();
  const auto rays = some_rays(m, 31, 2000);
  const auto pts = scene::points(scene::PointDistribution::clustered, 50000, 32);
  const auto qs = scene::points(scene::PointDistribution::uniform, 500, 33);
  auto check = [&]<int A>() {
    const MeshBvh mb(m, test_util::with_arity(A));
    auto po = PointBvh::default_build_options();
    po.arity = A;
    const PointBvh pb(pts, po);
    WastedRestarts two, one;
    NoStats none;
    for (const Ray& r : rays) {
      FullStackPolicy<A> full;
      PathTrail<A> path;
      StacklessTrail<A> bit;
      two.begin();
      one.begin();
      const Hit h = mb.intersect(r, full, none);
      ASSERT_EQ(mb.intersect(r, path, two).prim, h.prim) << A;
      ASSERT_EQ(mb.intersect(r, bit, one).prim, h.prim) << A;
      two.end();
      one.end();
    }
    for (const Vec3& q : qs) {
      FullStackPolicy<A> full;
      PathTrail<A> path;
      StacklessTrail<A> bit;
      std::vector<Neighbor> a(20), b(20), c(20);
      two.begin();
      one.begin();
      a.resize(pb.knn(q, 20, a, {}, full, none));
      b.resize(pb.knn(q, 20, b, {}, path, two));
      c.resize(pb.knn(q, 20, c, {}, bit, one));
      ASSERT_EQ(a, b) << A;
      ASSERT_EQ(a, c) << A;
      two.end();
      one.end();
      FullStackPolicy<A> full2;
      PathTrail<A> path2;
      two.begin();
      const Vec3 far = 3.0f * q;  // beyond the scene too: many leaves, a shrinking bound
      EXPECT_EQ(mb.closest_point(far, {}, path2, two).prim, mb.closest_point(far, {}, full2, none).prim) << A;
      two.end();
    }
    std::printf("arity %d: restarts trail2 %zu (entering nothing new: %zu), 1-bit trail %zu (%zu)\n", A, two.restarts,
                two.wasted, one.restarts, one.wasted);
    EXPECT_GT(two.restarts, 100u) << A;  // restarts are exercised
    EXPECT_EQ(two.wasted, 0u) << A;
    EXPECT_GT(one.wasted, 0u) << A;  // what the key per level saves
  };
  check.template operator()<2>();
  check.template operator()<4>();
  check.template operator()<8>();
}

// Counts, per query, how often each inner node's boxes are tested, and the restarts (the other
// events are NoStats' no-ops).
struct NodeTests : NoStats {
  static constexpr bool enabled = true;
  std::unordered_map<std::uint32_t, std::size_t> tests;  // inner node -> box tests of it
  std::uint32_t entered = 0;                             // the node entered last
  std::size_t restarts = 0;
  void begin() {
    tests.clear();
    restarts = 0;
  }
  void enter(std::uint32_t node, bool leaf) {
    entered = node;
    if (!leaf) tests.try_emplace(node, 0);
  }
  void box_tests(std::uint64_t) { ++tests[entered]; }
  void restart() { ++restarts; }
  // Tests beyond the first of each node: the restarts' tests of their pop level's node.
  std::size_t retests() const {
    std::size_t n = 0;
    for (const auto& [node, t] : tests) {
      EXPECT_GE(t, 1u) << node;  // every inner node entered is tested the first time
      n += t > 1 ? t - 1 : 0;
    }
    return n;
  }
};

TEST(Wide, RecordedPathRestartsEnterThePopLevelsNextChildUntested) {
  // trail2's restarts steer above the pop level, and at the pop level enter the next child
  // without testing the node again where they know it: at arity 2 always (the sibling of the
  // child the path records), above it every other time (the next child's slot is kept per level,
  // the one after it only by key). So at arity 2 every inner node is tested once per query, as
  // under the full stack, and above it at most half the restarts test a node twice; before, each
  // restart tested its pop level's node again. Same answers as the full stack.
  const TriangleMesh m = scene::demo_scene();
  const auto rays = some_rays(m, 41, 1000);
  const auto pts = scene::points(scene::PointDistribution::clustered, 50000, 42);
  const auto qs = scene::points(scene::PointDistribution::uniform, 300, 43);
  auto check = [&]<int A>() {
    const MeshBvh mb(m, test_util::with_arity(A));
    auto po = PointBvh::default_build_options();
    po.arity = A;
    const PointBvh pb(pts, po);
    NodeTests t;
    NoStats none;
    std::size_t restarts = 0, retests = 0;
    auto tally = [&](const char* what, std::size_t i) {
      restarts += t.restarts;
      const std::size_t r = t.retests();
      retests += r;
      if (A == 2) {
        EXPECT_EQ(r, 0u) << what << " " << i;
      } else {
        EXPECT_LE(2 * r, t.restarts) << what << " " << i;
      }
    };
    for (std::size_t i = 0; i < rays.size(); ++i) {
      FullStackPolicy<A> full;
      PathTrail<A> path;
      t.begin();
      ASSERT_EQ(mb.intersect(rays[i], path, t).prim, mb.intersect(rays[i], full, none).prim) << A;
      tally("ray", i);
    }
    for (std::size_t i = 0; i < qs.size(); ++i) {
      FullStackPolicy<A> full, full2;
      PathTrail<A> path, path2;
      std::vector<Neighbor> a(20), b(20);
      t.begin();
      b.resize(pb.knn(qs[i], 20, b, {}, path, t));
      a.resize(pb.knn(qs[i], 20, a, {}, full, none));
      ASSERT_EQ(a, b) << A;
      tally("knn", i);
      const Vec3 far = 3.0f * qs[i];
      t.begin();
      ASSERT_EQ(mb.closest_point(far, {}, path2, t).prim, mb.closest_point(far, {}, full2, none).prim) << A;
      tally("closest point", i);
    }
    std::printf("arity %d: trail2 restarts %zu, nodes tested again %zu\n", A, restarts, retests);
    EXPECT_GT(restarts, 1000u) << A;  // restarts are exercised
    if (A > 2) {
      EXPECT_GT(retests, 0u) << A;  // the node is tested where the next child is unknown
    }
  };
  check.template operator()<2>();
  check.template operator()<4>();
  check.template operator()<8>();
}

TEST(Wide, BinaryShortStacksWithKeysTestEachNodeOnce) {
  // The library's binary short stacks (ShortStackTrail<2, N>) add the recorded path and trail2's
  // key per level: a restart, needed only when the stack lost the pop level's sibling, steers down
  // to that level and enters the sibling without a box test, and only when its key says it
  // survives. So each inner node's boxes are tested once in a query, the full stack's box tests
  // exactly, and no restart enters nothing new. Without the keys (TrailPolicy<2, N>) restarts
  // test the path again. Closest hit, kNN and far closest points, the full stack's answers.
  const TriangleMesh m = scene::demo_scene();
  const auto rays = some_rays(m, 51, 1000);
  const auto pts = scene::points(scene::PointDistribution::clustered, 50000, 52);
  const auto qs = scene::points(scene::PointDistribution::uniform, 300, 53);
  const MeshBvh mb(m, test_util::with_arity(2));
  auto po = PointBvh::default_build_options();
  po.arity = 2;
  const PointBvh pb(pts, po);
  auto check = [&]<int N>() {
    using Keyed = ShortStackTrail<2, N>;
    NodeTests t;
    WastedRestarts w;
    TraversalStats full_s, keyed_s, plain_s;
    // Runs one query `q(policy, observer)` under the full stack, the keyed and the plain short
    // stack; returns the three answers.
    auto run = [&](const char* what, std::size_t i, auto&& q) {
      FullStackPolicy<2> f;
      Keyed k, k2, k3;
      TrailPolicy<2, N> p;
      Stats sf, sk, sp;
      auto a = q(f, sf), b = q(k, sk), c = q(p, sp);
      EXPECT_EQ(a, b) << what << " " << i;
      EXPECT_EQ(a, c) << what << " " << i;
      EXPECT_EQ(sk.s.box_tests, sf.s.box_tests) << what << " " << i;
      t.begin();
      (void)q(k2, t);
      EXPECT_EQ(t.retests(), 0u) << what << " " << i;
      w.begin();
      (void)q(k3, w);
      w.end();
      full_s += sf.s;
      keyed_s += sk.s;
      plain_s += sp.s;
    };
    for (std::size_t i = 0; i < rays.size(); ++i)
      run("ray", i, [&](auto& p, auto& o) { return mb.intersect(rays[i], p, o).prim; });
    for (std::size_t i = 0; i < qs.size(); ++i) {
      run("knn", i, [&](auto& p, auto& o) {
        std::vector<Neighbor> out(20);
        out.resize(pb.knn(qs[i], 20, out, {}, p, o));
        return out;
      });
      const Vec3 far = 3.0f * qs[i];
      run("closest point", i, [&](auto& p, auto& o) { return mb.closest_point(far, {}, p, o).prim; });
    }
    std::printf("short%d: restarts with keys %llu (entering nothing new: %zu), box tests %llu; without %llu, %llu\n", N,
                static_cast<unsigned long long>(keyed_s.restarts), w.wasted,
                static_cast<unsigned long long>(keyed_s.box_tests), static_cast<unsigned long long>(plain_s.restarts),
                static_cast<unsigned long long>(plain_s.box_tests));
    EXPECT_GT(keyed_s.restarts, 100u) << N;  // restarts are exercised
    EXPECT_EQ(w.wasted, 0u) << N;
    EXPECT_LT(keyed_s.box_tests, plain_s.box_tests) << N;  // what the path and keys save
    EXPECT_EQ(keyed_s.leaves_visited, full_s.leaves_visited) << N;
  };
  check.template operator()<1>();
  check.template operator()<3>();
}

TEST(Wide, ShortStackEntryHoldsAWholeNodesPendingChildren) {
  // A short-stack entry holds all of a node's pending children, so on a tree whose leaves are at
  // most StackSize levels down a short stack never restarts. (With one entry per
  // child, as before 1.5, a 3-entry stack lost most of an 8-wide root's pending children to
  // restarts.) One entry is not enough there: short1 restarts.
  const auto qs = scene::points(scene::PointDistribution::uniform, 200, 22);
  auto check = [&]<int A>(std::size_t n) {
    const auto pts = scene::points(scene::PointDistribution::uniform, n, 21);
    auto po = PointBvh::default_build_options();
    po.arity = A;
    const PointBvh bvh(pts, po);
    const int depth = bvh.trees().get<A>().depth;
    ASSERT_GE(depth, 2) << A;
    ASSERT_LE(depth, 3) << A;
    Stats s3, s1;
    for (const Vec3& q : qs) {
      std::vector<Neighbor> a(10), b(10), c(10);
      FullStackPolicy<A> full;
      TrailPolicy<A, 3> short3;
      TrailPolicy<A, 1> short1;
      NoStats none;
      a.resize(bvh.knn(q, 10, a, {}, full, none));
      b.resize(bvh.knn(q, 10, b, {}, short3, s3));
      c.resize(bvh.knn(q, 10, c, {}, short1, s1));
      ASSERT_EQ(a, b) << A;
      ASSERT_EQ(a, c) << A;
    }
    EXPECT_EQ(s3.s.restarts, 0u) << A;
    EXPECT_GT(s1.s.restarts, 0u) << A;
  };
  check.template operator()<4>(150);
  check.template operator()<8>(600);
}

TEST(Wide, ShortStackWithTheRecordedPathRefillsOnRestarts) {
  // A short stack with the recorded path steers its restarts only above the levels it refills:
  // the same answers and leaves as without it, fewer box tests at arity 2 and 4. At arity 8 the
  // stack's entries (a node's pending children each) leave few restarts to steer, and steering
  // costs a restart now and then (docs/TRAILS.md, "The recorded path"): there it may only be
  // even, within 1 %.
  const auto pts = scene::points(scene::PointDistribution::clustered, 50000, 14);
  const auto qs = scene::points(scene::PointDistribution::uniform, 300, 15);
  auto run = [&]<int A, class P>(const PointBvh& bvh, P policy, TraversalStats& s, const Vec3& q) {
    std::vector<Neighbor> out(20);
    Stats obs;
    out.resize(bvh.knn(q, 20, out, {}, policy, obs));
    s += obs.s;
    return out;
  };
  auto check = [&]<int A>() {
    auto po = PointBvh::default_build_options();
    po.arity = A;
    const PointBvh bvh(pts, po);
    TraversalStats plain, path;
    for (const Vec3& q : qs)
      ASSERT_EQ((run.template operator()<A>(bvh, TrailPolicy<A, 3>{}, plain, q)),
                (run.template operator()<A>(bvh, TrailPolicy<A, 3, std::uint32_t, true, true>{}, path, q)))
          << A;
    EXPECT_EQ(path.leaves_visited, plain.leaves_visited) << A;
    if constexpr (A < 8)
      EXPECT_LT(path.box_tests, plain.box_tests) << A;
    else
      EXPECT_LE(path.box_tests, plain.box_tests + plain.box_tests / 100) << A;
  };
  check.template operator()<2>();
  check.template operator()<4>();
  check.template operator()<8>();
}

// A policy without descend_mask(): the engine then hands it the survivors as a Children list.
template <class P>
struct ListOnly : P {
  template <class... A>
  void descend_mask(A&&...) = delete;
};

TEST(Wide, TrailTakesTheSurvivorMaskAsTheListWouldBe) {
  // Any hit on a wide tree gives the trail policies the survivors as a mask (descend_mask()), not
  // as a list: the same answers, and the same nodes, box tests, restarts, pushes and pops as the
  // list in slot order, for short stacks (with and without the recorded path, and with the path
  // and the keys) and the stackless trails, quantised or not.
  TriangleMesh m = scene::random_triangles(6000, 41, 0.05f);
  scene::append(m, scene::demo_scene());
  Rng rng(42);
  std::vector<Ray> rays;
  for (int i = 0; i < 1500; ++i) {
    const Vec3 o(rng.uniform(0.0f, 1.0f), rng.uniform(0.0f, 1.0f), rng.uniform(0.0f, 1.0f));
    const Vec3 d(rng.uniform(-1.0f, 1.0f), rng.uniform(-1.0f, 1.0f), rng.uniform(-1.0f, 1.0f));
    rays.emplace_back(o, d, 0.0f, rng.uniform(0.05f, 2.0f));
  }
  auto check = [&]<int N, class P>(const MeshBvh& bvh, const std::string& label) {
    static_assert(MaskDescentPolicy<P, std::uint32_t, Stats>);
    static_assert(!MaskDescentPolicy<ListOnly<P>, std::uint32_t, Stats>);
    Stats sm, sl;
    P pm;
    ListOnly<P> pl;
    int blocked = 0;
    for (const Ray& r : rays) {
      const bool a = bvh.occluded(r, pm, sm), b = bvh.occluded(r, pl, sl);
      ASSERT_EQ(a, b) << label;
      ASSERT_EQ(a, bvh.occluded(r, {.traversal = Traversal::stack})) << label;
      blocked += a;
    }
    EXPECT_GT(blocked, 100) << label;
    EXPECT_LT(blocked, 1400) << label;
    EXPECT_EQ(sm.s.nodes_visited, sl.s.nodes_visited) << label;
    EXPECT_EQ(sm.s.box_tests, sl.s.box_tests) << label;
    EXPECT_EQ(sm.s.restarts, sl.s.restarts) << label;
    EXPECT_EQ(sm.s.stack_pushes, sl.s.stack_pushes) << label;
    EXPECT_EQ(sm.s.stack_pops, sl.s.stack_pops) << label;
    EXPECT_EQ(sm.s.max_stack_depth, sl.s.max_stack_depth) << label;
    if constexpr (P::kStackSize < 2) {
      EXPECT_GT(sm.s.restarts, 0u) << label;  // restarts are exercised
    }
  };
  auto each = [&]<int N>(bool quantize) {
    BuildOptions o = test_util::with_arity(N);
    o.quantize = quantize;
    const MeshBvh bvh(m, o);
    const std::string label = "arity " + std::to_string(N) + (quantize ? " quantised" : "");
    check.template operator()<N, TrailPolicy<N, 0>>(bvh, label + " trail");
    check.template operator()<N, TrailPolicy<N, 1>>(bvh, label + " short1");
    check.template operator()<N, TrailPolicy<N, 3>>(bvh, label + " short3");
    check.template operator()<N, PathTrail<N>>(bvh, label + " trail2");
    check.template operator()<N, TrailPolicy<N, 3, std::uint32_t, true, true>>(bvh, label + " short3 + path");
    check.template operator()<N, TrailPolicy<N, 1, std::uint32_t, true, true, true>>(bvh, label + " short1 + keys");
    check.template operator()<N, TrailPolicy<N, 3, std::uint32_t, true, true, true>>(bvh, label + " short3 + keys");
  };
  each.template operator()<4>(false);
  each.template operator()<8>(false);
  each.template operator()<4>(true);
  each.template operator()<8>(true);
}

#if defined(TRAILBVH_USE_AVX2)
// The network that sorts an 8-wide node's children for point queries: every 0-1 input sorted
// (which proves a comparator network sorts everything), random inputs equal to std::sort, and the
// children it makes: the survivors (rounded key within the bound) first, ordered by the key
// rounded down to a multiple of 8 ulps and then slot, each with its own reference and the rounded
// key, never above the exact one; a shrinking bound culls a suffix of that order (what the
// trail needs); and the nearest child the reduction beside the network finds is the sort's first.
TEST(Wide, ChildrenSortingNetworkSorts) {
  alignas(32) int v[8];
  for (int m = 0; m < 256; ++m) {
    for (int i = 0; i < 8; ++i) v[i] = (m >> i) & 1;
    _mm256_store_si256(reinterpret_cast<__m256i*>(v),
                       detail::sort8_network(_mm256_load_si256(reinterpret_cast<const __m256i*>(v))));
    ASSERT_TRUE(std::is_sorted(v, v + 8)) << m;
  }
  Rng rng(8);
  for (int trial = 0; trial < 20000; ++trial) {
    alignas(32) float keys[8];
    std::uint32_t refs[8];
    const int count = 2 + trial % 7;
    for (int i = 0; i < 8; ++i) {
      keys[i] = trial % 3 == 0 && i % 2 == 0 ? 0.0f : rng.uniform(0.0f, 4.0f);  // many zero keys, as point queries see
      if (i >= count) keys[i] = std::numeric_limits<float>::infinity();
      refs[i] = 100u + static_cast<std::uint32_t>(i);
    }
    if (trial % 5 == 1) keys[trial % count] = -rng.uniform(0.0f, 1.0f);  // a ray's entry behind its origin
    if (trial % 11 == 2) keys[(trial + 1) % count] = std::numeric_limits<float>::quiet_NaN();
    // The key rounded down to a multiple of 8 in the order of the floats as integers.
    auto rounded = [](float k) {
      const auto b = std::bit_cast<std::int32_t>(k);
      const std::int32_t flip = b < 0 ? 0x7fffffff : 0;
      return std::bit_cast<float>(((b ^ flip) & ~7) ^ flip);
    };
    const float bound = rng.uniform(0.0f, 4.0f);
    detail::NearestChild nearest{-1, -1.0f};
    const Children<std::uint32_t, 8> ch = detail::network_sorted_children(keys, bound, count, refs, &nearest);
    // The nearest child by the reduction beside the network is the one the sort puts first,
    // with the same rounded key, bit for bit (what NearestDescentPolicy enters).
    if (ch.count > 0) {
      ASSERT_EQ(nearest.slot, ch.slot[0]) << trial;
      ASSERT_EQ(std::bit_cast<std::uint32_t>(nearest.key), std::bit_cast<std::uint32_t>(ch.key[0])) << trial;
    }
    std::vector<std::pair<float, int>> want;
    for (int i = 0; i < count; ++i)
      if (!std::isnan(keys[i]) && !culled(rounded(keys[i]), bound)) want.push_back({rounded(keys[i]), i});
    std::sort(want.begin(), want.end());
    ASSERT_EQ(ch.count, static_cast<int>(want.size())) << trial;
    for (int k = 0; k < ch.count; ++k) {
      const int s = want[static_cast<std::size_t>(k)].second;
      ASSERT_EQ(ch.slot[k], s) << trial;
      ASSERT_EQ(ch.id[k], refs[s]) << trial;
      ASSERT_EQ(ch.key[k], rounded(keys[s])) << trial;
      ASSERT_LE(ch.key[k], keys[s]) << trial;
    }
    // A smaller bound keeps a prefix of the same order.
    const float less = bound * 0.5f;
    const Children<std::uint32_t, 8> fewer = detail::network_sorted_children(keys, less, count, refs);
    ASSERT_LE(fewer.count, ch.count) << trial;
    for (int k = 0; k < fewer.count; ++k) ASSERT_EQ(fewer.slot[k], ch.slot[k]) << trial;
    for (int k = fewer.count; k < ch.count; ++k) ASSERT_TRUE(culled(ch.key[k], less)) << trial;
  }
}

TEST(Wide, OctantDescentEntersTheNearestAndPushesTheRestInOctantOrder) {
  // FullStackPolicy::descend_octant() on made-up nodes: random entries (with ties), survivors and
  // octant orders. It must enter the survivor of least entry (ties: lower slot) and leave the
  // others on the stack so that they pop in the octant's order, each with its entry as its key.
  Rng rng(81);
  for (int trial = 0; trial < 20000; ++trial) {
    alignas(32) float entry[8];
    alignas(32) std::int32_t live[8];
    std::uint32_t child[8], order[8] = {};
    int rank_of_slot[8][8];
    for (int s = 0; s < 8; ++s) {
      entry[s] = trial % 3 == 0 ? std::round(rng.uniform(0, 3)) : rng.uniform(0, 3);  // ties on every third
      live[s] = rng.uniform() < (trial % 4 + 1) * 0.25f ? -1 : 0;
      child[s] = 1000u + static_cast<std::uint32_t>(s);
    }
    for (int o = 0; o < 8; ++o) {
      int slots[8] = {0, 1, 2, 3, 4, 5, 6, 7};
      for (int i = 7; i > 0; --i) std::swap(slots[i], slots[rng.below(static_cast<std::uint32_t>(i + 1))]);
      for (int j = 0; j < 8; ++j) {
        order[j] |= static_cast<std::uint32_t>(slots[j]) << (3 * o);
        rank_of_slot[o][slots[j]] = j;
      }
    }
    order[0] |= 8u << 24;  // a count in the top byte, as WideNode keeps it: not read
    const int o = trial % 8;
    std::vector<int> alive;
    for (int s = 0; s < 8; ++s)
      if (live[s] != 0) alive.push_back(s);
    FullStackPolicy<8> p;
    p.begin(0);
    Stats st;
    const std::uint32_t got = p.descend_octant(
        _mm256_load_ps(entry), _mm256_castsi256_ps(_mm256_load_si256(reinterpret_cast<const __m256i*>(live))), order,
        child, 3 * o, st);
    if (alive.empty()) {
      ASSERT_EQ(got, FullStackPolicy<8>::kNone) << trial;
      continue;
    }
    const int nearest = *std::min_element(alive.begin(), alive.end(), [&](int a, int b) {
      return entry[a] < entry[b] || (entry[a] == entry[b] && a < b);
    });
    ASSERT_EQ(got, child[nearest]) << trial;
    std::vector<int> rest;
    for (int s : alive)
      if (s != nearest) rest.push_back(s);
    std::sort(rest.begin(), rest.end(), [&](int a, int b) { return rank_of_slot[o][a] < rank_of_slot[o][b]; });
    ASSERT_EQ(st.s.stack_pushes, rest.size()) << trial;
    for (int s : rest) {
      std::uint32_t node = 0;
      ASSERT_TRUE(p.finish(node, entry[s], st)) << trial;  // a bound equal to the key keeps it
      ASSERT_EQ(node, child[s]) << trial << " octant " << o;
    }
    std::uint32_t node = 0;
    ASSERT_FALSE(p.finish(node, std::numeric_limits<float>::infinity(), st)) << trial;
  }
  // The traversal takes this descent for closest-hit rays on unquantised 8-wide trees only.
  static_assert(detail::kOctantDescent<WideBvh<8>, ClosestHitVisitor, FullStackPolicy<8>, NoStats>);
  static_assert(!detail::kOctantDescent<QuantizedWideBvh<8>, ClosestHitVisitor, FullStackPolicy<8>, NoStats>);
  static_assert(!detail::kOctantDescent<WideBvh<8>, ClosestHitVisitor, TrailPolicy<8, 3>, NoStats>);
  static_assert(!detail::kOctantDescent<WideBvh<8>, AnyHitVisitor, FullStackPolicy<8>, NoStats>);
  // MeshBvh::intersect() compiles the octant descent where this holds, counted or not.
  static_assert(detail::kOctantDescent<WideBvh<8>, ClosestHitVisitor, FullStackPolicy<8>, Stats>);
  static_assert(!detail::kOctantDescent<WideBvh<4>, ClosestHitVisitor, FullStackPolicy<4>, NoStats>);
}

TEST(Wide, SlotDescentPushesWhatTheMaskDescentPushes) {
  // FullStackPolicy::descend_slots8() (any hit, 8-wide: two stores) against descend_mask() (a
  // push per survivor) on every survivor mask, on a stack already holding entries: the node
  // entered, the push counts and every entry popped, node and key, must be the same.
  Rng rng(82);
  for (unsigned mask = 0; mask < 256; ++mask) {
    alignas(32) float keys[8];
    std::uint32_t child[8];
    for (int s = 0; s < 8; ++s) {
      keys[s] = rng.uniform(0, 3);
      child[s] = 2000u + static_cast<std::uint32_t>(s) * 7u;
    }
    FullStackPolicy<8> a, b;
    a.begin(0);
    b.begin(0);
    Stats sa, sb;
    const unsigned below = 0x5au;  // entries already on the stack, which the stores must not touch
    (void)a.descend_mask(
        below, keys, [&](int i) { return child[i] + 100u; }, sa);
    (void)b.descend_mask(
        below, keys, [&](int i) { return child[i] + 100u; }, sb);
    const std::uint32_t want = a.descend_mask(
        mask, keys, [&](int i) { return child[i]; }, sa);
    const std::uint32_t got = b.descend_slots8(mask, _mm256_load_ps(keys), child, sb);
    ASSERT_EQ(got, want) << "mask " << mask;
    ASSERT_EQ(sb.s.stack_pushes, sa.s.stack_pushes) << "mask " << mask;
    ASSERT_EQ(sb.s.max_stack_depth, sa.s.max_stack_depth) << "mask " << mask;
    for (;;) {
      std::uint32_t na = 0, nb = 0;
      const float bound = rng.uniform(0, 3);  // pops cull on the entries' keys: they must agree
      const bool ha = a.finish(na, bound, sa), hb = b.finish(nb, bound, sb);
      ASSERT_EQ(hb, ha) << "mask " << mask;
      if (!ha) break;
      ASSERT_EQ(nb, na) << "mask " << mask;
    }
    ASSERT_EQ(sb.s.stack_pops, sa.s.stack_pops) << "mask " << mask;
  }
  // The traversal takes it for any-hit rays on unquantised 8-wide trees under the full stack.
  static_assert(detail::kSlotDescent<WideBvh<8>, AnyHitVisitor, FullStackPolicy<8>, NoStats>);
  static_assert(!detail::kSlotDescent<QuantizedWideBvh<8>, AnyHitVisitor, FullStackPolicy<8>, NoStats>);
  static_assert(!detail::kSlotDescent<WideBvh<8>, AnyHitVisitor, TrailPolicy<8, 3>, NoStats>);
  static_assert(!detail::kSlotDescent<WideBvh<8>, ClosestHitVisitor, FullStackPolicy<8>, NoStats>);
}
#endif

TEST(Wide, IncoherentRaysGiveTheSameAnswers) {
  // RayOptions::incoherent: the full stack takes 8-wide nodes' children in octant order (with
  // AVX2); every traversal, arity and tree gives the brute force's answer with it, singly and in
  // batches.
  const TriangleMesh m = scene::demo_scene();
  const auto rays = some_rays(m, 4, 300);
  std::vector<Hit> want;
  for (const Ray& r : rays) want.push_back(test_util::brute_force_hit(m, r));
  for (int arity : {2, 4, 8})
    for (bool quantize : {false, true}) {
      if (quantize && arity == 2) continue;
      BuildOptions o = MeshBvh::default_build_options();
      o.arity = arity;
      o.quantize = quantize;
      const MeshBvh bvh(m, o);
      for (Traversal t : kAllTraversals) {
        const std::string label = "arity " + std::to_string(arity) + (quantize ? " quantised " : " ") + to_string(t);
        TraversalStats sorted, octant;
        const auto batch = bvh.intersect_batch(rays, {.traversal = t, .threads = 1, .incoherent = true});
        for (std::size_t i = 0; i < rays.size(); ++i) {
          const Hit a = bvh.intersect(rays[i], {.traversal = t, .stats = &sorted});
          const Hit b = bvh.intersect(rays[i], {.traversal = t, .stats = &octant, .incoherent = true});
          ASSERT_EQ(b.prim, want[i].prim) << label << " ray " << i;
          ASSERT_EQ(a.prim, want[i].prim) << label << " ray " << i;
          ASSERT_EQ(batch[i].prim, want[i].prim) << label << " ray " << i;
          if (b) {
            ASSERT_EQ(b.t, want[i].t) << label << " ray " << i;
            ASSERT_EQ(b.u, a.u) << label << " ray " << i;
            ASSERT_EQ(b.v, a.v) << label << " ray " << i;
          }
        }
        if (t == Traversal::stack) {
          ASSERT_EQ(octant.stack_pushes, octant.stack_pops) << label;
        }
#if defined(TRAILBVH_USE_AVX2)
        // The octant order is taken where it applies (other orders visit other nodes), and only there.
        if (arity == 8 && !quantize && t == Traversal::stack) {
          EXPECT_NE(octant.nodes_visited, sorted.nodes_visited) << label;
        } else {
          EXPECT_EQ(octant.nodes_visited, sorted.nodes_visited) << label;
        }
#endif
      }
    }
}

TEST(Wide, OctantOrdersRankEveryUsedSlot) {
  // Every inner node of the 4- and 8-wide trees (collapsed, then in occlusion order): for each
  // octant, the used slots first, ranked by the near corner's dot with the octant's diagonal,
  // ties by slot; count() intact.
  const TriangleMesh m = scene::demo_scene();
  auto check = [](const auto& tree, const char* label) {
    using Node = std::remove_cvref_t<decltype(tree.nodes[0])>;
    constexpr int N = sizeof(Node::child) / sizeof(std::uint32_t);
    for (std::size_t i = 0; i < tree.nodes.size(); ++i) {
      const Node& n = tree.nodes[i];
      const int count = static_cast<int>(n.count());
      ASSERT_GE(count, 2) << label << " node " << i;
      ASSERT_LE(count, N) << label << " node " << i;
      for (int o = 0; o < 8; ++o) {
        auto key = [&](int s) {
          double d = 0.0;
          for (int a = 0; a < 3; ++a) d += (o >> a & 1) != 0 ? double(n.lo[a][s]) : -double(n.hi[a][s]);
          return d;
        };
        std::vector<int> ranked;
        for (int j = 0; j < N; ++j)
          ranked.push_back(static_cast<int>(n.order[j] >> (Node::kSlotBits * o) & ((1u << Node::kSlotBits) - 1)));
        std::vector<int> sorted_slots = ranked;
        std::sort(sorted_slots.begin(), sorted_slots.end());
        for (int j = 0; j < N; ++j) ASSERT_EQ(sorted_slots[j], j) << label << " node " << i << " octant " << o;
        for (int j = 0; j < count; ++j) ASSERT_LT(ranked[j], count) << label << " node " << i << " octant " << o;
        for (int j = 1; j < count; ++j) {
          const double a = key(ranked[j - 1]), b = key(ranked[j]);
          ASSERT_TRUE(a < b || (a == b && ranked[j - 1] < ranked[j])) << label << " node " << i << " octant " << o;
        }
      }
    }
  };
  BuildOptions o4 = MeshBvh::default_build_options(), o8 = o4;
  o4.arity = 4;
  o8.arity = 8;
  const MeshBvh a(m, o4), b(m, o8);
  check(a.trees().get<4>(), "4-wide");
  check(b.trees().get<8>(), "8-wide");
  std::vector<Vec3> centroids;
  const std::vector<Box> bounds = test_util::triangle_bounds(m, centroids);
  const Bvh bin = build_bvh(bounds, centroids, {});
  check(collapse<8>(bin), "8-wide, collapsed only");
  check(collapse<4>(bin), "4-wide, collapsed only");
}

TEST(Wide, ChildrenInOcclusionOrder) {
  // BuildOptions::occlusion_order (the default): each wide node's children are stored likeliest
  // occluder first. A wall of large triangles behind a cloud of tiny ones, rays through the cloud
  // onto the wall: any hit in the binary tree's order walks the cloud (lower x: the SAH's first
  // child) before the wall, in occlusion order the wall first. The trees differ only in the slots'
  // order, and every answer is the same.
  TriangleMesh m;
  auto add = [&m](const Vec3& a, const Vec3& b, const Vec3& c) {
    const auto i = static_cast<std::uint32_t>(m.vertices.size());
    m.vertices.insert(m.vertices.end(), {a, b, c});
    m.triangles.push_back({i, i + 1, i + 2});
  };
  constexpr int kCells = 40;
  for (int y = 0; y < kCells; ++y)
    for (int z = 0; z < kCells; ++z) {
      const float y0 = -1.0f + 2.0f * y / kCells, y1 = y0 + 2.0f / kCells;
      const float z0 = -1.0f + 2.0f * z / kCells, z1 = z0 + 2.0f / kCells;
      add(Vec3(1, y0, z0), Vec3(1, y1, z0), Vec3(1, y1, z1));
      add(Vec3(1, y0, z0), Vec3(1, y1, z1), Vec3(1, y0, z1));
    }
  Rng rng(31);
  for (int i = 0; i < 4000; ++i) {
    const Vec3 c(rng.uniform(-1.0f, 0.9f), rng.uniform(-1.0f, 1.0f), rng.uniform(-1.0f, 1.0f));
    add(c, c + Vec3(0.004f, 0, 0), c + Vec3(0, 0.004f, 0.002f));
  }
  std::vector<Ray> rays;
  std::vector<Vec3> points;
  for (int i = 0; i < 500; ++i) {
    const Vec3 o(-1.5f, rng.uniform(-0.7f, 0.7f), rng.uniform(-0.7f, 0.7f));  // every forward ray meets the wall
    rays.emplace_back(o, Vec3(1.0f, rng.uniform(-0.1f, 0.1f), rng.uniform(-0.1f, 0.1f)));
    rays.emplace_back(o, Vec3(-1.0f, rng.uniform(-1.0f, 1.0f), rng.uniform(-1.0f, 1.0f)));  // misses everything
    points.emplace_back(rng.uniform(-1.2f, 1.2f), rng.uniform(-1.2f, 1.2f), rng.uniform(-1.2f, 1.2f));
  }
  auto check = [&]<int N>(std::integral_constant<int, N>, bool quantize) {
    const std::string label = "arity " + std::to_string(N) + (quantize ? " quantised" : "");
    BuildOptions on = test_util::with_arity(N), off = on;
    on.quantize = off.quantize = quantize;
    off.occlusion_order = false;
    const MeshBvh a(m, on), b(m, off);
    if (!quantize) {
      // The same nodes, each with the same children in some order.
      const WideBvh<N>&ta = a.trees().get<N>(), &tb = b.trees().get<N>();
      ASSERT_EQ(ta.nodes.size(), tb.nodes.size()) << label;
      std::size_t moved = 0;
      for (std::size_t i = 0; i < ta.nodes.size(); ++i) {
        const WideNode<N>&x = ta.nodes[i], &y = tb.nodes[i];
        ASSERT_EQ(x.count(), y.count()) << label;
        std::vector<std::array<float, 7>> cx, cy;
        for (std::uint32_t s = 0; s < x.count(); ++s) {
          cx.push_back(
              {x.lo[0][s], x.lo[1][s], x.lo[2][s], x.hi[0][s], x.hi[1][s], x.hi[2][s], static_cast<float>(x.child[s])});
          cy.push_back(
              {y.lo[0][s], y.lo[1][s], y.lo[2][s], y.hi[0][s], y.hi[1][s], y.hi[2][s], static_cast<float>(y.child[s])});
        }
        moved += cx != cy;
        std::sort(cx.begin(), cx.end());
        std::sort(cy.begin(), cy.end());
        ASSERT_EQ(cx, cy) << label << " node " << i;
      }
      EXPECT_GT(moved, 0u) << label;
    }
    // The same answers under every traversal; fewer nodes for any hit.
    for (Traversal t : {Traversal::stack, Traversal::short3, Traversal::trail, Traversal::trail2}) {
      for (const Ray& r : rays) {
        const RayOptions o{.traversal = t};
        ASSERT_EQ(a.occluded(r, o), b.occluded(r, o)) << label;
        const Hit ha = a.intersect(r, o), hb = b.intersect(r, o);
        ASSERT_EQ(ha.prim, hb.prim) << label;
        ASSERT_EQ(ha.t, hb.t) << label;
      }
      for (const Vec3& q : points) {
        const ClosestPoint pa = a.closest_point(q, {.traversal = t}), pb = b.closest_point(q, {.traversal = t});
        ASSERT_EQ(pa.prim, pb.prim) << label;
        ASSERT_EQ(pa.distance_squared, pb.distance_squared) << label;
      }
    }
    Stats sa, sb;
    FullStackPolicy<N> pa, pb;
    int blocked = 0;
    for (const Ray& r : rays) {
      blocked += a.occluded(r, pa, sa);
      (void)b.occluded(r, pb, sb);
    }
    EXPECT_EQ(blocked, 500) << label;
    std::printf("%s: any hit enters %.2f nodes a ray in occlusion order, %.2f in the binary tree's\n", label.c_str(),
                sa.s.nodes_visited / 1000.0, sb.s.nodes_visited / 1000.0);
    EXPECT_LT(sa.s.nodes_visited * 10, sb.s.nodes_visited * 8) << label;
  };
  check(std::integral_constant<int, 4>{}, false);
  check(std::integral_constant<int, 8>{}, false);
  check(std::integral_constant<int, 4>{}, true);
  check(std::integral_constant<int, 8>{}, true);
  // Areas too few for the tree's primitives: an error, not a read past the end.
  const MeshBvh small(m, test_util::with_arity(2));
  WideBvh<8> w = collapse<8>(small.bvh());
  const std::vector<float> few(10, 1.0f);
  EXPECT_THROW(order_for_occlusion(w, small.bvh(), few), InvalidInput);
}
