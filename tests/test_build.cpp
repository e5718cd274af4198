// The builder: valid trees, the depth bound on degenerate inputs, determinism, errors.
#include <gtest/gtest.h>

#include <limits>

#include <cmath>

#include "trailbvh/bvh/build.hpp"
#include "trailbvh/error.hpp"
#include "trailbvh/mesh_bvh.hpp"
#include "trailbvh/random.hpp"
#include "trailbvh/scene/procedural.hpp"
#include "test_util.hpp"

using namespace trailbvh;

namespace {

// Every primitive exactly once, in a leaf whose box holds it; and the structure every tree has
// (test_util::check_tree_structure).
void check_tree(const Bvh& bvh, std::span<const Box> bounds, const BuildOptions& opt) {
  ASSERT_EQ(bvh.prim_index.size(), bounds.size());
  if (bounds.empty()) {
    EXPECT_TRUE(bvh.empty());
    return;
  }
  std::vector<int> seen(bounds.size(), 0);
  test_util::check_tree_structure(bvh, opt, [&](std::uint32_t id, std::uint32_t i) {
    const std::uint32_t p = bvh.prim_index[i];
    ++seen[p];
    ASSERT_TRUE(test_util::box_contains(bvh.nodes[id].box(), bounds[p])) << "leaf " << id << " prim " << p;
  });
  for (std::size_t p = 0; p < seen.size(); ++p) ASSERT_EQ(seen[p], 1) << "primitive " << p;
}

struct Prims {
  std::vector<Box> bounds;
  std::vector<Vec3> centroids;
  void add_point(const Vec3& p) {
    bounds.emplace_back(p, p);
    centroids.push_back(p);
  }
};

Prims from_mesh(const TriangleMesh& m) {
  Prims p;
  for (const auto& t : m.triangles) {
    Box b;
    for (auto i : t) b.extend(m.vertices[i]);
    p.bounds.push_back(b);
    p.centroids.push_back(b.center());
  }
  return p;
}

}  // namespace

TEST(Build, RandomTrianglesValidTree) {
  const Prims p = from_mesh(scene::random_triangles(20000, 1));
  for (int leaf : {1, 4, 8}) {
    BuildOptions o;
    o.max_leaf_size = leaf;
    const Bvh bvh = build_bvh(p.bounds, p.centroids, o);
    check_tree(bvh, p.bounds, o);
    EXPECT_LT(bvh.depth, 40) << "SAH on uniform triangles should stay shallow";
  }
}

TEST(Build, SameTreeWhateverTheThreadCount) {
  const Prims p = from_mesh(scene::random_triangles(60000, 2));
  BuildOptions one, two;
  one.threads = 1;
  two.threads = 2;
  const Bvh a = build_bvh(p.bounds, p.centroids, one);
  const Bvh b = build_bvh(p.bounds, p.centroids, two);
  EXPECT_TRUE(test_util::same_tree(a, b));
}

TEST(Build, DepthBoundAllPointsIdentical) {
  Prims p;
  for (int i = 0; i < 200000; ++i) p.add_point(Vec3(0.25f, -3.0f, 7.0f));
  BuildOptions o;
  const Bvh bvh = build_bvh(p.bounds, p.centroids, o);
  check_tree(bvh, p.bounds, o);
  EXPECT_LE(bvh.depth, 20);  // balanced halving of 200000 into leaves of 4
}

TEST(Build, DepthBoundPointsOnALineWithExponentialSpacing) {
  // Spacing grows by 8 % a point: the SAH cuts one point off at a time, which alone would make
  // a tree as deep as there are points. The bound turns it into median splits in time.
  Prims p;
  double x = 0.0, step = 1e-3;
  for (int i = 0; i < 1000; ++i, step *= 1.08) {
    x += step;
    p.add_point(Vec3(static_cast<float>(x), 0.0f, 0.0f));
  }
  ASSERT_TRUE(std::isfinite(p.centroids.back().x()));
  for (int max_depth : {kMaxTrailDepth, 31, 21, 12}) {
    BuildOptions o;
    o.max_leaf_size = 1;
    o.max_depth = max_depth;
    const Bvh bvh = build_bvh(p.bounds, p.centroids, o);
    check_tree(bvh, p.bounds, o);
  }
  // Powers of two, up to 2^120: as skewed as float allows.
  Prims q;
  for (int i = 0; i < 121; ++i) q.add_point(Vec3(std::ldexp(1.0f, i), 1.0f, 2.0f));
  BuildOptions o;
  o.max_leaf_size = 1;
  check_tree(build_bvh(q.bounds, q.centroids, o), q.bounds, o);
}

TEST(Build, DepthBoundAMillionCopiesOfOneTriangle) {
  Prims p;
  Box b(Vec3(0, 0, 0), Vec3(1, 1, 0));
  p.bounds.assign(1000000, b);
  p.centroids.assign(1000000, b.center());
  BuildOptions o;
  const Bvh bvh = build_bvh(p.bounds, p.centroids, o);
  check_tree(bvh, p.bounds, o);
  EXPECT_LE(bvh.depth, kMaxTrailDepth);
}

TEST(Build, DepthOptionForcesLargerLeaves) {
  const Prims p = from_mesh(scene::random_triangles(5000, 3));
  BuildOptions o;
  o.max_depth = 3;
  const Bvh bvh = build_bvh(p.bounds, p.centroids, o);
  check_tree(bvh, p.bounds, o);
  EXPECT_EQ(bvh.depth, 3);
  o.max_depth = 0;
  const Bvh one = build_bvh(p.bounds, p.centroids, o);
  EXPECT_EQ(one.nodes.size(), 1u);
  EXPECT_EQ(one.nodes[0].count, 5000u);
}

TEST(Build, EmptyInputGivesEmptyTree) {
  const Bvh bvh = build_bvh({}, {}, {});
  EXPECT_TRUE(bvh.empty());
  EXPECT_TRUE(bvh.prim_index.empty());
}

TEST(Build, RejectsBadInput) {
  Prims p;
  p.add_point(Vec3(0, 0, 0));
  p.add_point(Vec3(1, 0, 0));
  std::vector<Vec3> short_centroids(1);
  EXPECT_THROW(build_bvh(p.bounds, short_centroids, {}), InvalidInput);
  Prims bad = p;
  bad.add_point(Vec3(std::nanf(""), 0, 0));
  try {
    build_bvh(bad.bounds, bad.centroids, {});
    FAIL() << "expected InvalidInput";
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("primitive 2"), std::string::npos) << e.what();
  }
  BuildOptions o;
  o.bins = 1;
  EXPECT_THROW(build_bvh(p.bounds, p.centroids, o), InvalidInput);
  o = {};
  o.max_leaf_size = 0;
  EXPECT_THROW(build_bvh(p.bounds, p.centroids, o), InvalidInput);
  o = {};
  o.max_depth = kMaxTrailDepth + 1;
  EXPECT_THROW(build_bvh(p.bounds, p.centroids, o), InvalidInput);
}

TEST(Build, MeshRejectsNonFiniteVertexNamingIt) {
  TriangleMesh m = scene::box(Vec3(0, 0, 0), Vec3(1, 1, 1));
  m.vertices[5] = Vec3(0, std::numeric_limits<float>::infinity(), 0);
  m.vertices[6] = Vec3(std::nanf(""), 0, 0);
  try {
    MeshBvh bvh(m);
    FAIL() << "expected InvalidInput";
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("vertex 5"), std::string::npos) << e.what();
  }
  TriangleMesh bad_index = scene::box(Vec3(0, 0, 0), Vec3(1, 1, 1));
  bad_index.triangles[3][1] = 8;
  EXPECT_THROW(MeshBvh{bad_index}, InvalidInput);
}

TEST(Build, PrimitiveCountsPastThe32BitIndicesAreRejectedByName) {
  // The check itself, without allocating 2^31 primitives: every index and build_bvh call it first.
  EXPECT_NO_THROW(check_primitive_count(kMaxPrimitives, "points"));
  for (std::size_t n : {kMaxPrimitives + 1, std::size_t{1} << 32, std::size_t{5} << 32}) {
    try {
      check_primitive_count(n, "triangles");
      FAIL() << n << " accepted";
    } catch (const InvalidInput& e) {
      const std::string m = e.what();
      EXPECT_NE(m.find("triangles"), std::string::npos) << m;
      EXPECT_NE(m.find(std::to_string(n)), std::string::npos) << m;
      EXPECT_NE(m.find("2^31 - 1"), std::string::npos) << m;
    }
  }
  EXPECT_EQ(kMaxPrimitives, static_cast<std::size_t>(std::numeric_limits<std::int32_t>::max()));
}
