// Spatial splits (BuildOptions::spatial_splits, build_triangle_bvh): the tree covers every point
// of every triangle, the reference budget and the depth bound hold, the tree does not depend on
// the thread count, and every query answers as brute force and the tree without spatial splits
// do, under every traversal and arity.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "trailbvh/bvh/build.hpp"
#include "trailbvh/error.hpp"
#include "trailbvh/mesh_bvh.hpp"
#include "trailbvh/point_bvh.hpp"
#include "trailbvh/random.hpp"
#include "trailbvh/scene/procedural.hpp"
#include "test_util.hpp"

using namespace trailbvh;

namespace {

// Large triangles that overlap each other's boxes (where spatial splits pay), the demo room, and
// long slivers that all cross one another.
struct NamedMesh {
  std::string name;
  TriangleMesh mesh;
};
std::vector<NamedMesh> meshes() {
  std::vector<NamedMesh> m;
  // Large triangles, with zero-area ones among them (a repeated vertex, three collinear ones).
  TriangleMesh large = scene::random_triangles(3000, 21, 0.3f);
  for (std::uint32_t i = 0; i < 20; ++i) {
    const auto v = static_cast<std::uint32_t>(large.vertices.size());
    const Vec3 a(0.05f * static_cast<float>(i), 0.3f, 0.7f), d(0.4f, 0.1f * static_cast<float>(i % 3), -0.3f);
    large.vertices.insert(large.vertices.end(), {a, a + d, a + 2.0f * d});
    large.triangles.push_back({v, v + 1, i % 2 == 0 ? v + 2 : v});
  }
  m.push_back({"random3000 large", large});
  // Far from the origin: every coordinate near 1e5, where a float step is 2^-7.
  TriangleMesh far = scene::random_triangles(2000, 23, 0.3f);
  for (Vec3& v : far.vertices) v = v * 100.0f + Vec3::Constant(1e5f);
  m.push_back({"far from the origin", far});
  m.push_back({"demo", scene::demo_scene()});
  TriangleMesh slivers;
  Rng rng(5);
  for (std::uint32_t i = 0; i < 400; ++i) {
    const float a = rng.uniform(0.0f, 6.28f), z = rng.uniform(0.0f, 1.0f);
    const Vec3 d(std::cos(a), std::sin(a), 0.0f);
    slivers.vertices.push_back(Vec3(0.5f, 0.5f, z) - d);
    slivers.vertices.push_back(Vec3(0.5f, 0.5f, z) + d);
    slivers.vertices.push_back(Vec3(0.5f, 0.5f, z + 0.01f) + d);
    slivers.triangles.push_back({3 * i, 3 * i + 1, 3 * i + 2});
  }
  m.push_back({"slivers", slivers});
  return m;
}

BuildOptions split_options(float s, int arity = 2) {
  BuildOptions o;
  o.spatial_splits = s;
  o.arity = arity;
  return o;
}

// The tree's own structure: boxes nest, depth as recorded and within the bound, small leaves,
// every triangle referenced at least once and at most (1 + s) n references. Then coverage: points
// spread over every triangle (vertices, edge points, inner points) each lie in the box of some
// leaf that references that triangle.
void check_spatial_tree(const Bvh& bvh, const TriangleMesh& m, const BuildOptions& o, const std::string& name) {
  const std::size_t n = m.size();
  ASSERT_GE(bvh.prim_index.size(), n) << name;
  ASSERT_LE(static_cast<double>(bvh.prim_index.size()), std::floor(static_cast<double>(n) * (1.0 + o.spatial_splits)))
      << name;
  std::vector<std::vector<Box>> leaf_boxes(n);
  test_util::check_tree_structure(
      bvh, o,
      [&](std::uint32_t id, std::uint32_t i) {
        ASSERT_LT(bvh.prim_index[i], n) << name;
        leaf_boxes[bvh.prim_index[i]].push_back(bvh.nodes[id].box());
      },
      name);
  // Coverage, in double: points spread over each triangle (a barycentric grid), and every point
  // where one of its edges crosses a face plane of a leaf box that holds it (where clipping bounds
  // the parts, so where the builder's rounding could open a gap), each in the box of some leaf
  // that holds the triangle, up to 1e-12 of the coordinates (the points' own rounding in double;
  // the builder widens by 2^-22 of them).
  using V3 = Eigen::Vector3d;
  constexpr int kSteps = 12;
  for (std::size_t t = 0; t < n; ++t) {
    ASSERT_FALSE(leaf_boxes[t].empty()) << name << ": triangle " << t << " in no leaf";
    const auto& f = m.triangles[t];
    const V3 corner[3] = {m.vertices[f[0]].cast<double>(), m.vertices[f[1]].cast<double>(),
                          m.vertices[f[2]].cast<double>()};
    double scale = 0;
    for (const V3& v : corner) scale = std::max(scale, v.cwiseAbs().maxCoeff());
    const double slack = 1e-12 * scale;
    auto covered = [&](const V3& p) {
      return std::any_of(leaf_boxes[t].begin(), leaf_boxes[t].end(), [&](const Box& lb) {
        return (lb.min.cast<double>().array() - slack <= p.array()).all() &&
               (p.array() <= lb.max.cast<double>().array() + slack).all();
      });
    };
    for (int i = 0; i <= kSteps; ++i)
      for (int j = 0; i + j <= kSteps; ++j) {
        const double u = static_cast<double>(i) / kSteps, v = static_cast<double>(j) / kSteps;
        const V3 p = (1 - u - v) * corner[0] + u * corner[1] + v * corner[2];
        ASSERT_TRUE(covered(p)) << name << ": triangle " << t << " point (" << u << ", " << v << ") in no leaf box";
      }
    for (const Box& lb : leaf_boxes[t])
      for (int k = 0; k < 3; ++k)
        for (const double x : {static_cast<double>(lb.min[k]), static_cast<double>(lb.max[k])})
          for (int e = 0; e < 3; ++e) {
            const V3 &p0 = corner[e], &p1 = corner[(e + 1) % 3];
            if (!((p0[k] - x) * (p1[k] - x) < 0)) continue;
            V3 p = p0 + (x - p0[k]) / (p1[k] - p0[k]) * (p1 - p0);
            p[k] = x;
            ASSERT_TRUE(covered(p)) << name << ": triangle " << t << " edge " << e << " crossing plane " << x
                                    << " of axis " << k << " in no leaf box";
          }
  }
}

}  // namespace

TEST(Spatial, TreesCoverEveryTriangleWithinTheBudgetAndTheDepthBound) {
  for (const auto& nm : meshes()) {
    for (float s : {0.25f, 1.0f}) {
      const BuildOptions o = split_options(s);
      const Bvh bvh = build_triangle_bvh(nm.mesh.vertices, nm.mesh.triangles, o);
      check_spatial_tree(bvh, nm.mesh, o, nm.name + " s " + std::to_string(s));
      // Spatial splits happen on all three: their triangles' boxes overlap.
      EXPECT_GT(bvh.prim_index.size(), nm.mesh.size()) << nm.name;
    }
  }
  // A tight depth bound still holds with splits duplicating references: 400 slivers in leaves
  // of 4 need 7 levels, so 8 leaves one level for spatial splits (and they are taken).
  BuildOptions shallow = split_options(1.0f);
  shallow.max_depth = 8;
  const TriangleMesh slivers = meshes().back().mesh;
  const Bvh tight = build_triangle_bvh(slivers.vertices, slivers.triangles, shallow);
  check_spatial_tree(tight, slivers, shallow, "shallow");
  EXPECT_GT(tight.prim_index.size(), slivers.size());
}

TEST(Spatial, NoBudgetBuildsTheTreeWithoutSpatialSplits) {
  // A budget below one reference: the spatial builder never splits a triangle, and its object
  // splits are build_bvh's, node for node.
  const TriangleMesh m = scene::random_triangles(5000, 3, 0.2f);
  const Bvh plain = build_triangle_bvh(m.vertices, m.triangles, {});
  const Bvh none = build_triangle_bvh(m.vertices, m.triangles, split_options(1e-6f));
  std::vector<Vec3> centroids;
  const std::vector<Box> bounds = test_util::triangle_bounds(m, centroids);
  const Bvh direct = build_bvh(bounds, centroids);
  EXPECT_TRUE(test_util::same_tree(none, plain));
  EXPECT_TRUE(test_util::same_tree(direct, plain));
}

TEST(Spatial, SameTreeWhateverTheThreadCount) {
  // More triangles than the builder's parallel threshold, so two threads do split the work.
  const TriangleMesh m = scene::random_triangles(40000, 8, 0.15f);
  BuildOptions one = split_options(0.5f), two = split_options(0.5f);
  one.threads = 1;
  two.threads = 2;
  const Bvh a = build_triangle_bvh(m.vertices, m.triangles, one);
  const Bvh b = build_triangle_bvh(m.vertices, m.triangles, two);
  EXPECT_GT(a.prim_index.size(), m.size());
  EXPECT_TRUE(test_util::same_tree(a, b));
}

TEST(Spatial, EveryTraversalAndArityAnswersAsBruteForce) {
  for (const auto& nm : meshes()) {
    const TriangleMesh& m = nm.mesh;
    Rng rng(17);
    Box box;
    for (const auto& v : m.vertices) box.extend(v);
    const Vec3 c = box.center();
    const float r = box.extent().norm();
    auto in_box = [&] {
      return Vec3(rng.uniform(box.min.x(), box.max.x()), rng.uniform(box.min.y(), box.max.y()),
                  rng.uniform(box.min.z(), box.max.z()));
    };
    std::vector<Ray> rays;
    std::vector<Vec3> points;
    for (int i = 0; i < 300; ++i) {
      const Vec3 o = c + Vec3(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1)).normalized() * r;
      rays.emplace_back(o, in_box() - o);
      const Vec3 inside = in_box();
      rays.emplace_back(inside, in_box() - inside);
      // Through a vertex of a random triangle: rays that meet the split planes' clipped parts.
      const auto& f = m.triangles[rng.below(m.size())];
      rays.emplace_back(o, m.vertices[f[rng.below(3)]] - o);
      points.push_back(in_box());
      points.push_back(c + (in_box() - c) * 3.0f);
    }
    std::vector<Hit> hit;
    std::vector<bool> any;
    for (const Ray& ray : rays) {
      hit.push_back(test_util::brute_force_hit(m, ray));
      any.push_back(test_util::brute_force_any(m, ray));
    }
    // Brute-force closest points: every triangle, in double, ties to the lowest index.
    std::vector<std::pair<std::int32_t, double>> nearest;
    for (const Vec3& q : points) {
      std::pair<std::int32_t, double> best{-1, std::numeric_limits<double>::infinity()};
      for (std::size_t t = 0; t < m.size(); ++t) {
        const auto& f = m.triangles[t];
        const double d2 = closest_point_on_triangle(q.cast<double>(), m.vertices[f[0]].cast<double>(),
                                                    m.vertices[f[1]].cast<double>(), m.vertices[f[2]].cast<double>())
                              .distance_squared;
        if (d2 < best.second) best = {static_cast<std::int32_t>(t), d2};
      }
      nearest.push_back(best);
    }
    for (int arity : {2, 4, 8})
      for (bool quantize : {false, true}) {
        if (quantize && arity == 2) continue;
        BuildOptions o = split_options(1.0f, arity);
        o.quantize = quantize;
        const MeshBvh split(m, o);
        EXPECT_EQ(split.size(), m.size());
        EXPECT_GT(split.references(), m.size()) << nm.name;
        const std::string label = nm.name + " arity " + std::to_string(arity) + (quantize ? " quantised" : "");
        for (Traversal t : kAllTraversals) {
          for (std::size_t i = 0; i < rays.size(); ++i) {
            const Hit h = split.intersect(rays[i], {.traversal = t});
            ASSERT_EQ(h.prim, hit[i].prim) << label << " " << to_string(t) << " ray " << i;
            if (h) {
              ASSERT_EQ(h.t, hit[i].t) << label << " " << to_string(t) << " ray " << i;
            }
            ASSERT_EQ(split.occluded(rays[i], {.traversal = t}), any[i])
                << label << " " << to_string(t) << " ray " << i;
          }
          for (std::size_t i = 0; i < points.size(); ++i) {
            const ClosestPoint p = split.closest_point(points[i], {.traversal = t});
            ASSERT_EQ(p.prim, nearest[i].first) << label << " " << to_string(t) << " point " << i;
            ASSERT_EQ(p.distance_squared, nearest[i].second) << label << " " << to_string(t) << " point " << i;
          }
        }
        // The trails never enter a leaf twice, clipped references or not.
        for (std::size_t i = 0; i < rays.size(); ++i) {
          const Ray& ray = rays[i];
          test_util::VisitRecorder st;
          TrailPolicy<2, 0> p2;
          TrailPolicy<4, 0> p4;
          TrailPolicy<8, 3> p8;
          const Hit h = arity == 2   ? split.intersect(ray, p2, st)
                        : arity == 4 ? split.intersect(ray, p4, st)
                                     : split.intersect(ray, p8, st);
          ASSERT_EQ(h.prim, hit[i].prim) << label << " ray " << i;
          ASSERT_LE(st.max_leaf_visits(), 1) << label << " ray " << i;
        }
      }
  }
}

TEST(Spatial, BadOptionsAreRejectedByName) {
  const TriangleMesh m = scene::demo_scene();
  for (float bad : {-0.5f, std::numeric_limits<float>::quiet_NaN(), std::numeric_limits<float>::infinity()}) {
    try {
      const MeshBvh b(m, split_options(bad));
      FAIL() << "accepted spatial_splits " << bad;
    } catch (const InvalidInput& e) {
      EXPECT_NE(std::string(e.what()).find("spatial_splits"), std::string::npos) << e.what();
    }
  }
  // Points and plain boxes have no triangles to split.
  const std::vector<Vec3> pts = scene::points(scene::PointDistribution::uniform, 100, 1);
  EXPECT_THROW((void)PointBvh(pts, split_options(0.5f)), InvalidInput);
  std::vector<Vec3> centroids;
  const std::vector<Box> bounds = test_util::triangle_bounds(m, centroids);
  EXPECT_THROW((void)build_bvh(bounds, centroids, split_options(0.5f)), InvalidInput);
  // build_triangle_bvh checks its indices and vertices itself.
  std::vector<std::array<std::uint32_t, 3>> tris = m.triangles;
  tris.back()[1] = static_cast<std::uint32_t>(m.vertices.size());
  EXPECT_THROW((void)build_triangle_bvh(m.vertices, tris, split_options(0.5f)), InvalidInput);
  std::vector<Vec3> verts = m.vertices;
  verts[m.triangles[3][0]].x() = std::numeric_limits<float>::quiet_NaN();
  EXPECT_THROW((void)build_triangle_bvh(verts, m.triangles, split_options(0.5f)), InvalidInput);
  // An empty mesh builds an empty tree that every ray misses.
  const MeshBvh empty(TriangleMesh{}, split_options(0.5f));
  EXPECT_FALSE(empty.intersect(Ray(Vec3(0, 0, 0), Vec3(1, 0, 0))));
}
