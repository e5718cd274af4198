// Quantised wide trees (BuildOptions::quantize): every decoded box contains its child's true box
// and is the tightest 8-bit box that does, on every node of every scene here; the decoded SIMD
// lanes equal the scalar decoding; and every query gives the unquantised tree's answers (the
// traversal matrix against brute force is in test_wide.cpp).
#include <gtest/gtest.h>

#include <cstring>
#include <limits>
#include <string>
#include <vector>

#include "trailbvh/bvh/quantized_bvh.hpp"
#include "trailbvh/error.hpp"
#include "trailbvh/mesh_bvh.hpp"
#include "trailbvh/point_bvh.hpp"
#include "trailbvh/random.hpp"
#include "trailbvh/scene/procedural.hpp"
#include "test_util.hpp"

using namespace trailbvh;

namespace {

bool same_bits(float a, float b) { return std::memcmp(&a, &b, sizeof a) == 0; }

// Every node of q against the wide tree it was made from: same topology, each decoded plane on
// the outside of the true one and the tightest 8-bit plane that is, decode_boxes() equal to
// child_box() bit for bit. Adds the number of child boxes checked to `checked`.
template <int N>
void check_quantized(const WideBvh<N>& w, const QuantizedWideBvh<N>& q, const std::string& what, std::size_t& checked) {
  EXPECT_EQ(q.nodes.size(), w.nodes.size()) << what;
  EXPECT_EQ(q.leaves.size(), w.leaves.size()) << what;
  EXPECT_EQ(q.root_ref, w.root_ref) << what;
  EXPECT_EQ(q.depth, w.depth) << what;
  for (std::uint32_t id = 0; id < w.nodes.size(); ++id) {
    const WideNode<N>& wn = w.nodes[id];
    const QuantizedWideNode<N>& qn = q.nodes[id];
    EXPECT_EQ(q.child_count(id), w.child_count(id)) << what;
    alignas(32) float lo[3][N], hi[3][N];
    q.decode_boxes(id, lo, hi);
    for (int s = 0; s < w.child_count(id); ++s) {
      EXPECT_EQ(q.child(id, s), w.child(id, s)) << what;
      const Box b = q.child_box(id, s);
      for (int a = 0; a < 3; ++a) {
        const float tlo = wn.lo[a][s], thi = wn.hi[a][s];
        const int e = qn.exponent[a];
        ASSERT_LE(b.min[a], tlo) << what << ": node " << id << " slot " << s << " axis " << a << " lower plane";
        ASSERT_GE(b.max[a], thi) << what << ": node " << id << " slot " << s << " axis " << a << " upper plane";
        // Tightest: one step further in would cut the true box.
        if (qn.qlo[a][s] < 255) {
          ASSERT_GT(dequantize(qn.origin[a], qn.qlo[a][s] + 1u, e), tlo) << what;
        }
        if (qn.qhi[a][s] > 0) {
          ASSERT_LT(dequantize(qn.origin[a], qn.qhi[a][s] - 1u, e), thi) << what;
        }
        ASSERT_TRUE(same_bits(lo[a][s], b.min[a]) && same_bits(hi[a][s], b.max[a]))
            << what << ": decode_boxes() differs from child_box() at node " << id << " slot " << s;
      }
      ++checked;
    }
    for (int a = 0; a < 3; ++a) {
      // The least exponent that reaches the node's upper plane in 255 steps (or the least allowed).
      const int e = qn.exponent[a];
      if (e > kMinQuantExponent) {
        float top = wn.hi[a][0];
        for (int s = 1; s < w.child_count(id); ++s) top = std::max(top, wn.hi[a][s]);
        EXPECT_LT(dequantize(qn.origin[a], 255, e - 1), top) << what << ": exponent not the least at node " << id;
      }
    }
  }
}

std::size_t check_primitives(std::span<const Box> bounds, std::span<const Vec3> centroids, const std::string& what) {
  const Bvh bin = build_bvh(bounds, centroids, {});
  const auto w4 = collapse<4>(bin);
  const auto w8 = collapse<8>(bin);
  std::size_t checked = 0;
  check_quantized(w4, quantize(w4), what + " (4 wide)", checked);
  check_quantized(w8, quantize(w8), what + " (8 wide)", checked);
  return checked;
}

std::size_t check_points(const std::vector<Vec3>& pts, const std::string& what) {
  std::vector<Box> bounds;
  for (const Vec3& p : pts) bounds.emplace_back(p, p);
  return check_primitives(bounds, pts, what);
}

}  // namespace

TEST(Quantized, DecodedBoxesContainTheirChildrenOnEveryNode) {
  std::size_t checked = 0;
  {
    std::vector<Vec3> c;
    const auto b = test_util::triangle_bounds(scene::demo_scene(), c);
    checked += check_primitives(b, c, "demo scene");
  }
  {
    std::vector<Vec3> c;
    const auto b = test_util::triangle_bounds(scene::random_triangles(30000, 3, 0.02f), c);
    checked += check_primitives(b, c, "random triangles");
  }
  {
    // A grid in the plane z = 0: zero extent along one axis.
    std::vector<Vec3> c;
    const auto b = test_util::triangle_bounds(scene::grid(60, 60, Vec3(-1, -1, 0), Vec3(2, 0, 0), Vec3(0, 2, 0)), c);
    checked += check_primitives(b, c, "grid");
  }
  for (auto d : {scene::PointDistribution::uniform, scene::PointDistribution::clustered,
                 scene::PointDistribution::planar, scene::PointDistribution::collinear,
                 scene::PointDistribution::duplicates, scene::PointDistribution::far_from_origin})
    checked += check_points(scene::points(d, 20000, 4), scene::to_string(d));
  {
    // Extremes: coordinates near float's largest and near its least normal, and both signs.
    Rng rng(9);
    std::vector<Vec3> huge, tiny;
    for (int i = 0; i < 5000; ++i) {
      huge.emplace_back(rng.uniform(-1, 1) * 3e38f, rng.uniform(-1, 1) * 1e38f, rng.uniform(0, 3.4e38f));
      tiny.emplace_back(rng.uniform(-1, 1) * 1e-36f, rng.uniform(0, 1) * 1e-37f, 1.0f + rng.uniform(0, 1) * 1e-6f);
    }
    checked += check_points(huge, "huge coordinates");
    checked += check_points(tiny, "tiny extents");
  }
  EXPECT_GT(checked, 10000u);
  std::printf("child boxes checked: %zu\n", checked);
}

TEST(Quantized, NodeSizes) {
  // What the layout is for: a 4-wide node in one cache line, an 8-wide one in two (WideNode: 2, 4).
  EXPECT_EQ(sizeof(QuantizedWideNode<4>), kCacheLine);
  EXPECT_EQ(sizeof(QuantizedWideNode<8>), 2 * kCacheLine);
  EXPECT_EQ(sizeof(WideNode<4>), 2 * kCacheLine);
  EXPECT_EQ(sizeof(WideNode<8>), 4 * kCacheLine);
  const auto pts = scene::points(scene::PointDistribution::uniform, 50000, 2);
  for (int arity : {4, 8}) {
    BuildOptions o = PointBvh::default_build_options();
    o.arity = arity;
    const PointBvh plain(pts, o);
    o.quantize = true;
    const PointBvh quantized(pts, o);
    EXPECT_LT(quantized.memory_bytes(), plain.memory_bytes()) << arity;
  }
}

TEST(Quantized, SameAnswersAsTheUnquantisedTree) {
  // Every everyday query, single and batch, every traversal: the quantised index answers exactly
  // as the unquantised one (whose answers test_wide.cpp holds to brute force), visiting at least as
  // many nodes (its boxes contain the true ones).
  const TriangleMesh m = scene::random_triangles(20000, 12, 0.03f);
  const auto pts = scene::points(scene::PointDistribution::clustered, 30000, 13);
  Rng rng(14);
  std::vector<Ray> rays;
  std::vector<Vec3> qs;
  for (int i = 0; i < 400; ++i) {
    const Vec3 o(rng.uniform(-0.2f, 1.2f), rng.uniform(-0.2f, 1.2f), rng.uniform(-0.2f, 1.2f));
    Vec3 d(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1));
    if (d.isZero()) d.x() = 1;
    rays.emplace_back(o, d);
    qs.push_back(o);
  }
  for (int arity : {4, 8}) {
    BuildOptions o = MeshBvh::default_build_options();
    o.arity = arity;
    const MeshBvh mesh(m, o);
    BuildOptions po = PointBvh::default_build_options();
    po.arity = arity;
    const PointBvh points(pts, po);
    o.quantize = po.quantize = true;
    const MeshBvh qmesh(m, o);
    const PointBvh qpoints(pts, po);
    for (Traversal t : kAllTraversals) {
      const std::string what = "arity " + std::to_string(arity) + " " + to_string(t);
      TraversalStats plain, quant;
      RayOptions ro;
      ro.traversal = t;
      ro.stats = &plain;
      RayOptions qro = ro;
      qro.stats = &quant;
      for (const Ray& r : rays) {
        const Hit a = mesh.intersect(r, ro), b = qmesh.intersect(r, qro);
        ASSERT_EQ(a.prim, b.prim) << what;
        ASSERT_EQ(a.t, b.t) << what;
        ASSERT_EQ(mesh.occluded(r, ro), qmesh.occluded(r, qro)) << what;
      }
      ClosestPointOptions co;
      co.traversal = t;
      for (const Vec3& q : qs) {
        const ClosestPoint a = mesh.closest_point(q, co), b = qmesh.closest_point(q, co);
        ASSERT_EQ(a.prim, b.prim) << what;
        ASSERT_EQ(a.distance_squared, b.distance_squared) << what;
      }
      KnnOptions ko;
      ko.traversal = t;
      ko.stats = &plain;
      KnnOptions qko = ko;
      qko.stats = &quant;
      for (const Vec3& q : qs) ASSERT_EQ(points.knn(q, 12, ko), qpoints.knn(q, 12, qko)) << what;
      RadiusOptions rad;
      rad.traversal = t;
      for (const Vec3& q : qs) ASSERT_EQ(points.radius(q, 0.03f, rad), qpoints.radius(q, 0.03f, rad)) << what;
      EXPECT_GE(quant.nodes_visited, plain.nodes_visited) << what;
      // Batches, interleaved and on two threads, equal the single queries.
      ko.stats = qko.stats = nullptr;
      for (int g : {1, 16}) {
        qko.interleave = g;
        qko.threads = 2;
        const auto batch = qpoints.knn_batch(qs, 5, qko);
        for (std::size_t i = 0; i < qs.size(); ++i) {
          const auto single = points.knn(qs[i], 5, ko);
          ASSERT_EQ(std::vector<Neighbor>(batch[i].begin(), batch[i].end()), single) << what << " G " << g;
        }
        ClosestPointOptions qco = co;
        qco.interleave = g;
        qco.threads = 2;
        const auto cps = qmesh.closest_point_batch(qs, qco);
        for (std::size_t i = 0; i < qs.size(); ++i) ASSERT_EQ(cps[i].prim, mesh.closest_point(qs[i], co).prim) << what;
        qro.interleave = g;
        qro.threads = 2;
        qro.stats = nullptr;
        const auto hits = qmesh.intersect_batch(rays, qro);
        for (std::size_t i = 0; i < rays.size(); ++i) ASSERT_EQ(hits[i].prim, mesh.intersect(rays[i]).prim) << what;
      }
    }
  }
}

TEST(Quantized, GenericFormsAndOptions) {
  const auto pts = scene::points(scene::PointDistribution::uniform, 5000, 21);
  BuildOptions o = PointBvh::default_build_options();
  o.arity = 4;
  o.quantize = true;
  const PointBvh bvh(pts, o);
  EXPECT_TRUE(bvh.trees().quantized());
  // A policy of the built arity runs on the quantised tree; one of another arity is an error.
  TrailPolicy<4, 3> p4;
  NoStats none;
  std::vector<Neighbor> out(3);
  const Vec3 q(0.5f, 0.5f, 0.5f);
  ASSERT_EQ(bvh.knn(q, 3, out, {}, p4, none), 3u);
  EXPECT_EQ(out, test_util::brute_force_knn(pts, q, 3, std::numeric_limits<float>::infinity()));
  TrailPolicy<8, 3> p8;
  EXPECT_THROW((void)bvh.knn(q, 3, out, {}, p8, none), InvalidInput);
  // The unquantised tree is not kept.
  EXPECT_THROW((void)bvh.trees().get<4>(), InvalidInput);
  EXPECT_NO_THROW((void)bvh.trees().get_quantized<4>());
  // Quantising needs a wide tree.
  BuildOptions two;
  two.quantize = true;
  try {
    const PointBvh bad(pts, two);
    ADD_FAILURE() << "quantize at arity 2 must throw";
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("quantize"), std::string::npos) << e.what();
  }
}
