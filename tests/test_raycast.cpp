// Ray casting under every traversal policy against the full stack and a brute-force loop, the
// trail's invariants, the shortened-ray case, and bad input.
#include <gtest/gtest.h>

#include <bit>
#include <cmath>
#include <limits>
#include <map>

#include "trailbvh/error.hpp"
#include "trailbvh/mesh_bvh.hpp"
#include "trailbvh/random.hpp"
#include "trailbvh/scene/procedural.hpp"
#include "test_util.hpp"

using namespace trailbvh;

namespace {

Box mesh_box(const TriangleMesh& m) {
  Box b;
  for (const auto& v : m.vertices) b.extend(v);
  return b;
}

Vec3 random_in(Rng& rng, const Box& b) {
  return {rng.uniform(b.min.x(), b.max.x()), rng.uniform(b.min.y(), b.max.y()), rng.uniform(b.min.z(), b.max.z())};
}

Vec3 random_dir(Rng& rng) {
  for (;;) {
    Vec3 d(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1));
    if (d.squaredNorm() > 1e-3f && d.squaredNorm() <= 1.0f) return d.normalized();
  }
}

// Rays of every awkward kind the issue lists.
std::vector<Ray> test_rays(const TriangleMesh& m, std::uint64_t seed, int per_kind) {
  Rng rng(seed);
  const Box b = mesh_box(m);
  const Vec3 c = b.center();
  const float r = b.extent().norm();
  std::vector<Ray> rays;
  for (int i = 0; i < per_kind; ++i) {
    // From outside towards a random point in the scene.
    const Vec3 o = c + random_dir(rng) * r * 1.5f;
    rays.emplace_back(o, random_in(rng, b) - o);
    // Starting inside the scene, any direction.
    rays.emplace_back(random_in(rng, b), random_dir(rng));
    // Axis-parallel, from inside, both signs.
    Vec3 d = Vec3::Zero();
    d[static_cast<int>(rng.below(3))] = rng.uniform() < 0.5f ? -1.0f : 1.0f;
    rays.emplace_back(random_in(rng, b), d);
    // Through a vertex and through an edge's midpoint (shared ones on meshes), from outside.
    const auto& f = m.triangles[rng.below(m.size())];
    const Vec3 v = m.vertices[f[rng.below(3)]];
    rays.emplace_back(o, v - o);
    const Vec3 e = 0.5f * (m.vertices[f[0]] + m.vertices[f[1]]);
    rays.emplace_back(o, e - o);
    // Grazing: along a triangle's edge, starting a little before it.
    const Vec3 dir = m.vertices[f[1]] - m.vertices[f[0]];
    if (dir.squaredNorm() > 0) rays.emplace_back(m.vertices[f[0]] - 0.5f * dir, dir);
    // Limited interval.
    const float t0 = rng.uniform(0.0f, 0.3f) * r, t1 = t0 + rng.uniform(0.0f, 0.5f) * r;
    rays.emplace_back(o, (random_in(rng, b) - o).normalized(), t0, t1);
  }
  return rays;
}

using RecordingStats = test_util::VisitRecorder;

struct NamedScene {
  std::string name;
  TriangleMesh mesh;
};

std::vector<NamedScene> scenes() {
  std::vector<NamedScene> s;
  s.push_back({"random5000", scene::random_triangles(5000, 11, 0.04f)});
  s.push_back({"demo", scene::demo_scene()});
  s.push_back({"grid", scene::grid(40, 40, Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(0, 1, 0))});
  TriangleMesh spheres;
  for (int i = 0; i < 4; ++i)
    scene::append(spheres, scene::sphere(Vec3(float(i) * 0.7f, 0.2f * float(i), 0), 0.5f, 24, 48));
  s.push_back({"spheres", spheres});
  return s;
}

template <class Policy>
void check_policy_on(const NamedScene& sc, const MeshBvh& bvh, const std::vector<Ray>& rays,
                     const std::vector<Hit>& expected, const std::vector<bool>& expected_any, const char* label) {
  std::uint64_t visits = 0;
  for (std::size_t i = 0; i < rays.size(); ++i) {
    Policy p;
    RecordingStats st;
    const Hit h = bvh.intersect(rays[i], p, st);
    ASSERT_EQ(h.prim, expected[i].prim) << sc.name << " " << label << " ray " << i;
    if (h) {
      ASSERT_EQ(h.t, expected[i].t) << sc.name << " " << label << " ray " << i;
    }
    ASSERT_LE(st.max_leaf_visits(), 1) << sc.name << " " << label << " ray " << i << ": a leaf twice";
    visits += st.s.nodes_visited;
    Policy q;
    RecordingStats so;
    ASSERT_EQ(bvh.occluded(rays[i], q, so), expected_any[i]) << sc.name << " " << label << " ray " << i;
    ASSERT_LE(so.max_leaf_visits(), 1) << sc.name << " " << label << " occlusion ray " << i;
  }
  EXPECT_GT(visits, 0u);
}

template <int... N>
void check_short_stacks(const NamedScene& sc, const MeshBvh& bvh, const std::vector<Ray>& rays,
                        const std::vector<Hit>& expected, const std::vector<bool>& any,
                        std::integer_sequence<int, N...>) {
  (check_policy_on<TrailPolicy<2, N>>(sc, bvh, rays, expected, any, ("short" + std::to_string(N)).c_str()), ...);
  // The library's binary short stacks: with the recorded path and a key per level.
  (check_policy_on<ShortStackTrail<2, N>>(sc, bvh, rays, expected, any,
                                          ("short" + std::to_string(N) + "+keys").c_str()),
   ...);
}

}  // namespace

TEST(RayCast, RaySetUpFollowsTheWatertightTestsDefinition) {
  // RayData's permutation and shears are computed with bit masks, and with AVX by lane permutes
  // (geometry/ray.hpp); here they are checked against Woop, Benthin and Wald's definition written
  // out plainly: kz the axis of the largest |direction| component (ties to the lower axis), kx and
  // ky the next two cyclically, swapped when direction[kz] < 0, sx and sy the shears, and
  // 1 / direction with +inf for a zero of either sign. Every combination of components from
  // {-2, -1, -0, 0, 1, 2, 0.5} (ties, zeros and every sign), then random directions.
  auto check = [](const Vec3& d) {
    const RayData r(Ray(Vec3(1, 2, 3), d));
    int kz = 0;
    for (int a = 1; a < 3; ++a)
      if (std::fabs(d[a]) > std::fabs(d[kz])) kz = a;
    int kx = (kz + 1) % 3, ky = (kx + 1) % 3;
    if (d[kz] < 0.0f) std::swap(kx, ky);
    EXPECT_EQ(r.kz, kz) << d.transpose();
    EXPECT_EQ(r.kx, kx) << d.transpose();
    EXPECT_EQ(r.ky, ky) << d.transpose();
    EXPECT_EQ(std::bit_cast<std::uint32_t>(r.sx), std::bit_cast<std::uint32_t>(d[kx] / d[kz])) << d.transpose();
    EXPECT_EQ(std::bit_cast<std::uint32_t>(r.sy), std::bit_cast<std::uint32_t>(d[ky] / d[kz])) << d.transpose();
    for (int a = 0; a < 3; ++a) {
      const float inv = d[a] == 0.0f ? std::numeric_limits<float>::infinity() : 1.0f / d[a];
      EXPECT_EQ(std::bit_cast<std::uint32_t>(r.inv_direction[a]), std::bit_cast<std::uint32_t>(inv)) << d.transpose();
    }
  };
  const float values[] = {-2.0f, -1.0f, -0.0f, 0.0f, 1.0f, 2.0f, 0.5f};
  int checked = 0;
  for (float x : values)
    for (float y : values)
      for (float z : values)
        if (x != 0.0f || y != 0.0f || z != 0.0f) {
          check(Vec3(x, y, z));
          ++checked;
        }
  Rng rng(5);
  for (int i = 0; i < 2000; ++i, ++checked) check(Vec3(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1)));
  EXPECT_EQ(checked, 7 * 7 * 7 - 8 + 2000);  // all but the eight zero directions
}

TEST(RayCast, EveryPolicyMatchesFullStackAndBruteForce) {
  for (const auto& sc : scenes()) {
    const MeshBvh bvh(sc.mesh, test_util::with_arity(2));  // the policies below are binary
    const auto rays = test_rays(sc.mesh, 5, 150);
    std::vector<Hit> expected;
    std::vector<bool> any;
    std::size_t hits = 0;
    for (std::size_t i = 0; i < rays.size(); ++i) {
      const Hit bf = test_util::brute_force_hit(sc.mesh, rays[i]);
      FullStackPolicy<2> p;
      RecordingStats st;
      const Hit fs = bvh.intersect(rays[i], p, st);
      ASSERT_EQ(fs.prim, bf.prim) << sc.name << " ray " << i;
      if (bf) {
        ASSERT_EQ(fs.t, bf.t) << sc.name << " ray " << i;
      }
      ASSERT_LE(st.max_node_visits(), 1) << sc.name << " ray " << i << ": full stack entered a node twice";
      expected.push_back(fs);
      any.push_back(test_util::brute_force_any(sc.mesh, rays[i]));
      hits += bool(bf);
    }
    EXPECT_GT(hits, rays.size() / 4) << sc.name << ": the rays should mostly hit";
    check_policy_on<FullStackPolicy<2>>(sc, bvh, rays, expected, any, "stack");
    check_policy_on<TrailPolicy<2, 0>>(sc, bvh, rays, expected, any, "trail");
    check_short_stacks(sc, bvh, rays, expected, any, std::integer_sequence<int, 1, 2, 3, 4, 5, 6, 7, 8>{});
  }
}

TEST(RayCast, RuntimeSelectionMatchesAndCountsSensibly) {
  const TriangleMesh m = scene::demo_scene();
  const MeshBvh bvh(m, test_util::with_arity(2));  // every traversal, trail2 included
  const auto rays = test_rays(m, 9, 100);
  std::map<Traversal, TraversalStats> stats;
  for (Traversal t : kAllTraversals)
    for (const Ray& r : rays) {
      const Hit h = bvh.intersect(r, {.traversal = t, .stats = &stats[t]});
      const Hit ref = bvh.intersect(r, {.traversal = Traversal::stack});
      ASSERT_EQ(h.prim, ref.prim);
    }
  const auto& full = stats[Traversal::stack];
  const auto& trail = stats[Traversal::trail];
  EXPECT_EQ(full.queries, rays.size());
  EXPECT_EQ(full.restarts, 0u);
  EXPECT_EQ(trail.stack_pushes, 0u);
  EXPECT_GT(trail.restarts, 0u);
  EXPECT_GT(trail.nodes_visited, full.nodes_visited);  // restarts revisit the path from the root
  EXPECT_GE(stats[Traversal::short1].nodes_visited, stats[Traversal::short8].nodes_visited);
  EXPECT_LE(stats[Traversal::short3].max_stack_depth, 3u);
  EXPECT_EQ(full.leaves_visited, trail.leaves_visited);  // no leaf twice, none skipped wrongly
}

TEST(RayCast, ShortenedRayFixIsNeeded) {
  // Two triangles facing the ray at x = 1 and x = 3, one per leaf under the root. The near leaf's
  // hit at t = 1 culls the far leaf; on the restart the root has one child left at the toggled
  // level. With the fix the root is finished there; without it the near leaf is entered again.
  TriangleMesh m;
  m.vertices = {{1, -1, -1}, {1, 1, -1}, {1, 0, 1}, {3, -1, -1}, {3, 1, -1}, {3, 0, 1}};
  m.triangles = {{0, 1, 2}, {3, 4, 5}};
  BuildOptions o;
  o.max_leaf_size = 1;
  const MeshBvh bvh(m, o);
  ASSERT_EQ(bvh.bvh().nodes.size(), 3u);
  const Ray ray(Vec3(0, 0, 0), Vec3(1, 0, 0));

  TrailPolicy<2, 0> fixed;
  RecordingStats with_fix;
  const Hit h = bvh.intersect(ray, fixed, with_fix);
  EXPECT_EQ(h.prim, 0);
  EXPECT_FLOAT_EQ(h.t, 1.0f);
  EXPECT_EQ(with_fix.max_leaf_visits(), 1);
  // The only survivor left behind (the far leaf) is culled by then: the query ends without the
  // restart that would find the root finished.
  EXPECT_EQ(with_fix.s.restarts, 0u);

  TrailPolicy<2, 0, std::uint32_t, /*FixShrunkBound=*/false> broken;
  RecordingStats without_fix;
  (void)bvh.intersect(ray, broken, without_fix);
  EXPECT_EQ(without_fix.max_leaf_visits(), 2) << "the scene no longer exercises the fix";
}

TEST(RayCast, ShortenedRaysOnLargeScenesNeverRevisitLeaves) {
  // Many triangles lying exactly on box faces (the walls of the demo room are axis-aligned grids):
  // a hit computed a hair before its box's entry would break the trail without the conservative
  // bound; count leaf visits under the stackless trail.
  const TriangleMesh m = scene::demo_scene();
  BuildOptions o;
  o.max_leaf_size = 1;
  const MeshBvh bvh(m, o);
  Rng rng(3);
  for (int i = 0; i < 3000; ++i) {
    const Vec3 org(rng.uniform(-0.95f, 0.95f), rng.uniform(-0.95f, 0.95f), rng.uniform(-0.95f, 2.0f));
    const Ray ray(org, random_dir(rng));
    TrailPolicy<2, 0> p;
    RecordingStats st;
    const Hit h = bvh.intersect(ray, p, st);
    ASSERT_LE(st.max_leaf_visits(), 1) << "ray " << i;
    ASSERT_EQ(h.prim, test_util::brute_force_hit(m, ray).prim) << "ray " << i;
  }
}

TEST(RayCast, WatertightThroughSharedEdgesAndVertices) {
  // Rays from outside a closed sphere through its vertices and edge midpoints must hit.
  const TriangleMesh s = scene::sphere(Vec3(0.1f, 0.2f, 0.3f), 1.0f, 20, 40);
  const MeshBvh bvh(s);
  const Vec3 eye(0.3f, -0.2f, 5.0f);
  int misses = 0, tried = 0;
  for (const auto& f : s.triangles) {
    for (int k = 0; k < 3; ++k) {
      const Vec3 a = s.vertices[f[static_cast<std::size_t>(k)]];
      const Vec3 b = s.vertices[f[static_cast<std::size_t>((k + 1) % 3)]];
      for (const Vec3& target : {a, Vec3(0.5f * (a + b))}) {
        const Vec3 toward = target - eye;
        // Only targets well inside the silhouette: a line that merely touches the polyhedron at
        // a silhouette vertex may round to either side of it.
        if ((target - Vec3(0.1f, 0.2f, 0.3f)).normalized().dot(-toward.normalized()) < 0.2f) continue;
        ++tried;
        misses += !bvh.intersect(Ray(eye, toward), {.traversal = Traversal::trail});
      }
    }
  }
  EXPECT_GT(tried, 1000);
  EXPECT_EQ(misses, 0);
}

TEST(RayCast, HitDistanceIsThePlanesRoundedOnce) {
  // Large triangles seen from close by (the vertices hundreds of units from the hit, t about 1 to
  // 20: Conference's floor and table tops). The paper's float t cancelled to 1e-5 short here, below
  // the entry of the triangle's own box, and the BVH culled the box of a nearer hit. The hit's t
  // must be the plane's t (long double) within one float rounding, and never below its own box's
  // entry by more than widen_bound() allows.
  Rng rng(31);
  int hits = 0;
  for (int trial = 0; trial < 20000; ++trial) {
    const Vec3 centre(rng.uniform(-600, 600), rng.uniform(-600, 600), rng.uniform(-600, 600));
    Vec3 v[3];
    for (Vec3& x : v) x = centre + Vec3(rng.uniform(-500, 500), rng.uniform(-500, 500), rng.uniform(-500, 500));
    if (trial % 2 == 0)
      for (Vec3& x : v) x.z() = centre.z();  // axis-aligned, as floors are: a flat box
    const float a = rng.uniform(), b = rng.uniform() * (1 - a);
    const Vec3 target = (1 - a - b) * v[0] + a * v[1] + b * v[2];
    const Vec3 origin = target + rng.uniform(1, 20) * Vec3(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1));
    const Vec3 dir = target - origin;
    if (dir.isZero()) continue;
    const RayData r(Ray(origin, dir));
    const auto h = intersect_triangle(r, v[0], v[1], v[2], std::numeric_limits<float>::infinity());
    if (!h) continue;
    ++hits;
    using L = long double;
    const L ux = L(v[1].x()) - v[0].x(), uy = L(v[1].y()) - v[0].y(), uz = L(v[1].z()) - v[0].z();
    const L wx = L(v[2].x()) - v[0].x(), wy = L(v[2].y()) - v[0].y(), wz = L(v[2].z()) - v[0].z();
    const L nx = uy * wz - uz * wy, ny = uz * wx - ux * wz, nz = ux * wy - uy * wx;
    const L exact =
        ((L(v[0].x()) - origin.x()) * nx + (L(v[0].y()) - origin.y()) * ny + (L(v[0].z()) - origin.z()) * nz) /
        (L(dir.x()) * nx + L(dir.y()) * ny + L(dir.z()) * nz);
    ASSERT_LE(std::fabs(static_cast<L>(h->t) - exact), exact * 0x1p-23L) << "trial " << trial << " t " << h->t;
    Box own;
    for (const Vec3& x : v) own.extend(x);
    ASSERT_LE(ray_box_entry(r, own.min, own.max), widen_bound(h->t)) << "trial " << trial;
  }
  EXPECT_GT(hits, 15000);
}

TEST(RayCast, FourTrianglesAtOnceEqualTheOneTriangleTest) {
  // candidate_triangles() weighs a leaf's triangles a TriangleBlock at a time (SSE). Lane by lane
  // it must give the one-triangle test's edge weights bit for bit, and pass the same triangles, in
  // order: random triangles and rays, and grid triangles with axis-aligned and diagonal rays
  // through their vertices and edges, where float weights are exactly zero and the double
  // fallback runs. The ranges start at every lane and cross blocks; the lanes around them hold
  // other triangles, which must never be reported.
  Rng rng(47);
  std::size_t compared = 0, passed = 0, zero_lanes = 0;
  for (int trial = 0; trial < 4000; ++trial) {
    const bool grid = trial % 2 == 1;
    const auto count = static_cast<std::uint32_t>(1 + trial % 9);  // partial and several groups of four
    std::vector<LeafTriangle> tris(count);
    auto coord = [&] { return grid ? std::floor(rng.uniform(-3, 3)) : rng.uniform(-1, 1); };
    for (LeafTriangle& t : tris)
      for (Vec3* v : {&t.v0, &t.v1, &t.v2}) *v = Vec3(coord(), coord(), coord());
    Vec3 origin(coord(), coord(), coord()), dir;
    if (grid) {
      const int pick = trial / 2 % 4;
      dir = pick == 0 ? Vec3(0, 0, 1) : pick == 1 ? Vec3(1, 0, 0) : pick == 2 ? Vec3(1, 1, 1) : Vec3(-1, 2, 0);
      origin -= 10.0f * dir;
    } else {
      dir = Vec3(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1));
      if (dir.isZero()) continue;
    }
    const RayData r(Ray(origin, dir));
    const auto first = static_cast<std::uint32_t>(trial / 9 % 4);
    std::vector<TriangleBlock> blocks((first + count + 3) / 4 + 1);
    const Vec3 p = r.origin + 5.0f * r.direction, u = r.direction.unitOrthogonal(), w = r.direction.cross(u);
    const LeafTriangle crossed{p + u, p + w - u, p - w - u};  // the ray crosses it, outside the range
    for (std::uint32_t i = 0; i < blocks.size() * 4; ++i) blocks[i / 4].set(static_cast<int>(i % 4), crossed);
    for (std::uint32_t i = 0; i < count; ++i) blocks[(first + i) / 4].set(static_cast<int>((first + i) % 4), tris[i]);
    std::vector<std::pair<std::uint32_t, EdgeWeights>> expected, got;
    for (std::uint32_t i = 0; i < count; ++i) {
      const EdgeWeights e = edge_weights(r, tris[i].v0, tris[i].v1, tris[i].v2);
      const Vec3 b = tris[i].v1 - r.origin, c = tris[i].v2 - r.origin;
      const float e0 = (c[r.kx] - r.sx * c[r.kz]) * (b[r.ky] - r.sy * b[r.kz]) -
                       (c[r.ky] - r.sy * c[r.kz]) * (b[r.kx] - r.sx * b[r.kz]);
      zero_lanes += e0 == 0.0f;
      if (edges_pass(e)) expected.emplace_back(i, e);
    }
    const std::uint32_t stop =
        candidate_triangles(r, blocks.data(), first, count, [&](std::uint32_t i, const EdgeWeights& e) {
          got.emplace_back(i, e);
          return false;
        });
    ASSERT_EQ(stop, count);
    ASSERT_EQ(got.size(), expected.size()) << "trial " << trial;
    for (std::size_t k = 0; k < got.size(); ++k) {
      ASSERT_EQ(got[k].first, expected[k].first) << "trial " << trial;
      ASSERT_EQ(std::bit_cast<std::uint32_t>(got[k].second.e0), std::bit_cast<std::uint32_t>(expected[k].second.e0));
      ASSERT_EQ(std::bit_cast<std::uint32_t>(got[k].second.e1), std::bit_cast<std::uint32_t>(expected[k].second.e1));
      ASSERT_EQ(std::bit_cast<std::uint32_t>(got[k].second.e2), std::bit_cast<std::uint32_t>(expected[k].second.e2));
    }
    // Stopping early: f returning true ends the walk at that triangle.
    if (!expected.empty()) {
      const std::uint32_t stopped =
          candidate_triangles(r, blocks.data(), first, count, [](std::uint32_t, const EdgeWeights&) { return true; });
      ASSERT_EQ(stopped, expected.front().first);
    }
    compared += count;
    passed += expected.size();
  }
  std::printf("triangles compared: %zu, passing %zu, with a zero float weight %zu (%s build)\n", compared, passed,
              zero_lanes, simd_name());
  EXPECT_GT(passed, 1000u);
  EXPECT_GT(zero_lanes, 500u);
}

TEST(RayCast, IntervalIsHonoured) {
  TriangleMesh m;
  m.vertices = {{2, -1, -1}, {2, 1, -1}, {2, 0, 1}};
  m.triangles = {{0, 1, 2}};
  const Vec3 o(0, 0, 0), d(1, 0, 0);
  for (int arity : test_util::kArities) {
    const MeshBvh bvh(m, test_util::with_arity(arity));
    for (Traversal t : kAllTraversals) {
      const RayOptions ro{.traversal = t};
      const std::string what = "arity " + std::to_string(arity) + " " + to_string(t);
      EXPECT_TRUE(bvh.intersect(Ray(o, d, 0.0f, 2.0f), ro)) << what;  // tmax inclusive
      EXPECT_FALSE(bvh.intersect(Ray(o, d, 0.0f, 1.99f), ro)) << what;
      EXPECT_TRUE(bvh.intersect(Ray(o, d, 2.0f, 5.0f), ro)) << what;  // tmin inclusive
      EXPECT_FALSE(bvh.intersect(Ray(o, d, 2.01f, 5.0f), ro)) << what;
      EXPECT_FALSE(bvh.intersect(Ray(o, -d), ro)) << what;
      EXPECT_TRUE(bvh.occluded(Ray(o, d, 0.0f, 3.0f), ro)) << what;
      EXPECT_FALSE(bvh.occluded(Ray(o, d, 0.0f, 1.0f), ro)) << what;
    }
  }
  const MeshBvh bvh(m);
  const Hit h = bvh.intersect(Ray(o, d));
  EXPECT_FLOAT_EQ(h.t, 2.0f);
  // The hit point rebuilt from the barycentrics is on the ray.
  const Vec3 p = (1 - h.u - h.v) * m.vertices[0] + h.u * m.vertices[1] + h.v * m.vertices[2];
  EXPECT_NEAR((p - Vec3(2, 0, 0)).norm(), 0.0f, 1e-6f);
}

TEST(RayCast, TiesGoToTheLowestPrimitiveIndex) {
  // Three copies of one triangle: every policy reports the lowest index.
  TriangleMesh m;
  m.vertices = {{2, -1, -1}, {2, 1, -1}, {2, 0, 1}};
  m.triangles = {{0, 1, 2}, {0, 1, 2}, {0, 1, 2}};
  for (int leaf : {1, 4})
    for (int arity : test_util::kArities) {
      BuildOptions o;
      o.max_leaf_size = leaf;
      o.arity = arity;
      const MeshBvh bvh(m, o);
      for (Traversal t : kAllTraversals) {
        EXPECT_EQ(bvh.intersect(Ray({0, 0, 0}, {1, 0, 0}), {.traversal = t}).prim, 0)
            << "leaf " << leaf << " arity " << arity << " " << to_string(t);
      }
    }
}

TEST(RayCast, ZeroDirectionComponentsOfEitherSignMeetBoxesOnTheirPlane) {
  // Two triangles share an edge in the plane x_a = 0, one on each side of it, in leaves of their
  // own, so the two leaf boxes meet in that plane. A ray in the plane (direction component a
  // zero) through the shared edge hits both triangles (watertight), so it must meet both boxes,
  // whether that component is +0 or -0: a -0 once gave an inverse of -inf, for which the slab
  // test's NaN (0 * inf) handling dropped both boxes and the ray missed.
  for (int a = 0; a < 3; ++a) {
    const int b = (a + 1) % 3, c = (a + 2) % 3;
    auto point = [&](float pa, float pb, float pc) {
      Vec3 v;
      v[a] = pa;
      v[b] = pb;
      v[c] = pc;
      return v;
    };
    TriangleMesh m;
    m.vertices = {point(0, -1, 5), point(0, 1, 5), point(1, 0, 5), point(-1, 0, 5)};
    m.triangles = {{0, 1, 2}, {0, 3, 1}};
    for (const float zero : {0.0f, -0.0f}) {
      const Ray ray(Vec3::Zero(), point(zero, zero, 1.0f), 0.0f, 100.0f);
      ASSERT_EQ(test_util::brute_force_hit(m, ray).prim, 0) << "axis " << a;
      for (int arity : test_util::kArities)
        for (bool quantize : {false, true}) {
          if (quantize && arity == 2) continue;
          BuildOptions o;
          o.max_leaf_size = 1;
          o.arity = arity;
          o.wide_leaf_size = 1;
          o.quantize = quantize;
          const MeshBvh bvh(m, o);
          const std::string where = "axis " + std::to_string(a) + (std::signbit(zero) ? " -0" : " +0") + " arity " +
                                    std::to_string(arity) + (quantize ? " quantised " : " ");
          for (Traversal t : kAllTraversals) {
            for (bool incoherent : {false, true})
              EXPECT_EQ(bvh.intersect(ray, {.traversal = t, .incoherent = incoherent}).prim, 0)
                  << where << to_string(t) << (incoherent ? " incoherent" : "");
            EXPECT_TRUE(bvh.occluded(ray, {.traversal = t})) << where << to_string(t);
            Hit batch[1];
            bvh.intersect_batch(std::span<const Ray>(&ray, 1), batch, {.traversal = t});
            EXPECT_EQ(batch[0].prim, 0) << where << to_string(t) << " batch";
          }
        }
    }
  }
}

TEST(RayCast, DegenerateTrianglesAreNeverHit) {
  TriangleMesh m;
  m.vertices = {{2, -1, 0}, {2, 1, 0}, {2, 0, 0}, {2, 0, 0}};
  m.triangles = {{0, 1, 2}, {2, 3, 2}};  // collinear, and a point
  const MeshBvh bvh(m);
  EXPECT_FALSE(bvh.intersect(Ray({0, 0, 0}, {1, 0, 0})));
}

TEST(RayCast, EmptyMeshEveryRayMisses) {
  Rng rng(1);
  for (int arity : test_util::kArities) {
    const MeshBvh bvh(TriangleMesh{}, test_util::with_arity(arity));
    EXPECT_TRUE(bvh.bvh().empty());
    for (Traversal t : kAllTraversals) {
      TraversalStats s;
      for (int i = 0; i < 10; ++i) {
        const Ray r(Vec3(rng.uniform(), rng.uniform(), rng.uniform()), random_dir(rng));
        EXPECT_FALSE(bvh.intersect(r, {.traversal = t, .stats = &s}));
        EXPECT_FALSE(bvh.occluded(r, {.traversal = t, .stats = &s}));
      }
      EXPECT_EQ(s.nodes_visited, 0u) << "arity " << arity << " " << to_string(t);
    }
  }
}

TEST(RayCast, BadRaysAreRejected) {
  const float nan = std::nanf(""), inf = std::numeric_limits<float>::infinity();
  EXPECT_THROW(Ray(Vec3(0, 0, 0), Vec3(0, 0, 0)), InvalidInput);
  try {
    Ray(Vec3(0, 0, 0), Vec3(0, 0, 0));
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("zero-length direction"), std::string::npos);
  }
  EXPECT_THROW(Ray(Vec3(nan, 0, 0), Vec3(1, 0, 0)), InvalidInput);
  EXPECT_THROW(Ray(Vec3(0, 0, 0), Vec3(inf, 0, 0)), InvalidInput);
  EXPECT_THROW(Ray(Vec3(0, 0, 0), Vec3(1, 0, 0), 2.0f, 1.0f), InvalidInput);
  EXPECT_THROW(Ray(Vec3(0, 0, 0), Vec3(1, 0, 0), -1.0f, 1.0f), InvalidInput);
  EXPECT_THROW(Ray(Vec3(0, 0, 0), Vec3(1, 0, 0), 0.0f, nan), InvalidInput);
  EXPECT_NO_THROW(Ray(Vec3(0, 0, 0), Vec3(0, 1e-30f, 0)));
}

TEST(RayCast, ParseTraversal) {
  for (Traversal t : kAllTraversals) EXPECT_EQ(parse_traversal(to_string(t)), t);
  EXPECT_THROW(parse_traversal("short9"), InvalidInput);
  EXPECT_THROW(parse_traversal(""), InvalidInput);
}
