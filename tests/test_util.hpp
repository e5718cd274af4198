#pragma once
// What several test files share: an observer that records visits, brute-force oracles, and a
// node-for-node comparison of two trees.
#include <algorithm>
#include <functional>
#include <limits>
#include <map>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "trailbvh/bvh/build.hpp"
#include "trailbvh/bvh/bvh.hpp"
#include "trailbvh/geometry/distance.hpp"
#include "trailbvh/geometry/triangle.hpp"
#include "trailbvh/mesh.hpp"
#include "trailbvh/point_bvh.hpp"
#include "trailbvh/random.hpp"
#include "trailbvh/queries/point_queries.hpp"
#include "trailbvh/traversal/stats.hpp"

namespace trailbvh::test_util {

/// Counts how often each node and each leaf is entered.
struct VisitRecorder : Stats {
  std::map<std::uint32_t, int> entered, leaves;
  void enter(std::uint32_t node, bool leaf) {
    Stats::enter(node, leaf);
    ++entered[node];
    if (leaf) ++leaves[node];
  }
  [[nodiscard]] int max_leaf_visits() const { return max_of(leaves); }
  [[nodiscard]] int max_node_visits() const { return max_of(entered); }

 private:
  static int max_of(const std::map<std::uint32_t, int>& m) {
    int x = 0;
    for (const auto& [n, c] : m) x = std::max(x, c);
    return x;
  }
};

/// The closest hit by testing every triangle; ties keep the lowest index.
inline Hit brute_force_hit(const TriangleMesh& m, const Ray& ray) {
  const RayData r(ray);
  Hit best;
  best.t = ray.tmax;
  for (std::size_t i = 0; i < m.size(); ++i) {
    const auto& f = m.triangles[i];
    const auto h = intersect_triangle(r, m.vertices[f[0]], m.vertices[f[1]], m.vertices[f[2]], best.t);
    if (h && (h->t < best.t || best.prim < 0 || static_cast<std::int32_t>(i) < best.prim))
      best = Hit{static_cast<std::int32_t>(i), h->t, h->u, h->v};
  }
  return best;
}

inline bool brute_force_any(const TriangleMesh& m, const Ray& ray) {
  const RayData r(ray);
  for (const auto& f : m.triangles)
    if (intersect_triangle(r, m.vertices[f[0]], m.vertices[f[1]], m.vertices[f[2]], ray.tmax)) return true;
  return false;
}

/// The k nearest points within max_d2 (squared, inclusive), sorted by distance then index.
inline std::vector<Neighbor> brute_force_knn(const std::vector<Vec3>& pts, const Vec3& q, std::size_t k,
                                             float max_d2 = std::numeric_limits<float>::infinity()) {
  std::vector<Neighbor> all;
  for (std::size_t i = 0; i < pts.size(); ++i) {
    const float d2 = distance_squared(pts[i], q);
    if (d2 <= max_d2) all.push_back({static_cast<std::uint32_t>(i), d2});
  }
  const std::size_t m = std::min(k, all.size());
  std::partial_sort(all.begin(), all.begin() + static_cast<std::ptrdiff_t>(m), all.end(), nearer);
  all.resize(m);
  return all;
}

/// PointBvh::knn with your own policy and observer, into a new vector. `max_radius` is Euclidean
/// (KnnOptions::max_radius); `candidates` picks the candidate list.
template <class Policy, class Observer>
std::vector<Neighbor> knn_with(const PointBvh& bvh, const Vec3& q, std::size_t k, Policy& policy, Observer& obs,
                               Candidates candidates = Candidates::automatic,
                               float max_radius = std::numeric_limits<float>::infinity()) {
  std::vector<Neighbor> out(std::min(k, bvh.size()));
  KnnOptions o;
  o.candidates = candidates;
  o.max_radius = max_radius;
  out.resize(bvh.knn(q, k, out, o, policy, obs));
  return out;
}

/// PointBvh::radius with your own policy and observer (r Euclidean), into a new vector.
template <class Policy, class Observer>
std::vector<Neighbor> radius_with(const PointBvh& bvh, const Vec3& q, float r, Policy& policy, Observer& obs,
                                  const RadiusOptions& options = {}) {
  std::vector<Neighbor> out;
  bvh.radius(q, r, out, options, policy, obs);
  return out;
}

/// The arities an index can be built with.
inline constexpr int kArities[] = {2, 4, 8};

/// Each triangle's box, and its centre appended to `centroids`: build_bvh's input for a mesh.
inline std::vector<Box> triangle_bounds(const TriangleMesh& m, std::vector<Vec3>& centroids) {
  std::vector<Box> bounds;
  for (const auto& t : m.triangles) {
    Box b;
    for (auto i : t) b.extend(m.vertices[i]);
    bounds.push_back(b);
    centroids.push_back(b.center());
  }
  return bounds;
}

/// Whether box `inner` lies in box `outer` (closed boxes).
inline bool box_contains(const Box& outer, const Box& inner) {
  return (outer.min.array() <= inner.min.array()).all() && (outer.max.array() >= inner.max.array()).all();
}

/// What every binary tree built with `opt` must be: node ids in range, each child's box inside
/// its parent's, leaves of at most opt.max_leaf_size primitives unless at opt.max_depth, the
/// recorded depth the real one and within the bound, 2 * leaves - 1 nodes. Calls
/// leaf(node id, leaf position) for every position of every leaf (the position checked to be
/// within prim_index). `label` prefixes the failure messages.
inline void check_tree_structure(const Bvh& bvh, const BuildOptions& opt,
                                 const std::function<void(std::uint32_t, std::uint32_t)>& leaf,
                                 const std::string& label = "") {
  int deepest = 0;
  std::function<void(std::uint32_t, int)> walk = [&](std::uint32_t id, int depth) {
    ASSERT_LT(id, bvh.nodes.size()) << label;
    const BvhNode& n = bvh.nodes[id];
    deepest = std::max(deepest, depth);
    if (n.is_leaf()) {
      if (depth < opt.max_depth) {
        ASSERT_LE(n.count, static_cast<std::uint32_t>(opt.max_leaf_size)) << label << " leaf " << id;
      }
      for (std::uint32_t i = n.index; i < n.index + n.count; ++i) {
        ASSERT_LT(i, bvh.prim_index.size()) << label << " leaf " << id;
        leaf(id, i);
      }
      return;
    }
    for (std::uint32_t c = 0; c < 2; ++c) {
      ASSERT_TRUE(box_contains(n.box(), bvh.nodes[n.index + c].box())) << label << " node " << id;
      walk(n.index + c, depth + 1);
    }
  };
  walk(0, 0);
  EXPECT_EQ(bvh.depth, deepest) << label;
  EXPECT_LE(bvh.depth, opt.max_depth) << label;
  EXPECT_EQ(bvh.nodes.size(), 2 * bvh.leaf_count() - 1) << label;
}

/// Whether two binary trees are the same node for node (boxes, children, leaf ranges) and have
/// the same leaf order; the first difference is described.
inline ::testing::AssertionResult same_tree(const Bvh& a, const Bvh& b) {
  if (a.nodes.size() != b.nodes.size())
    return ::testing::AssertionFailure() << a.nodes.size() << " nodes against " << b.nodes.size();
  if (a.prim_index != b.prim_index) return ::testing::AssertionFailure() << "leaf orders differ";
  for (std::size_t i = 0; i < a.nodes.size(); ++i) {
    const BvhNode &x = a.nodes[i], &y = b.nodes[i];
    if (x.index != y.index || x.count != y.count || x.lo != y.lo || x.hi != y.hi)
      return ::testing::AssertionFailure() << "node " << i << " differs";
  }
  return ::testing::AssertionSuccess();
}

/// n query points near the mesh's surface: a uniform point of a random triangle, moved by up to
/// `spread` along each axis.
inline std::vector<Vec3> near_surface(const TriangleMesh& m, std::size_t n, float spread, std::uint64_t seed) {
  Rng rng(seed);
  std::vector<Vec3> q;
  for (std::size_t i = 0; i < n; ++i) {
    const auto& f = m.triangles[rng.below(m.size())];
    float u = rng.uniform(), v = rng.uniform();
    if (u + v > 1) {
      u = 1 - u;
      v = 1 - v;
    }
    const Vec3 p = (1 - u - v) * m.vertices[f[0]] + u * m.vertices[f[1]] + v * m.vertices[f[2]];
    q.push_back(p + spread * Vec3(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1)));
  }
  return q;
}

/// Build options of arity a (the rest the defaults given).
inline BuildOptions with_arity(int a, BuildOptions o = {}) {
  o.arity = a;
  return o;
}

}  // namespace trailbvh::test_util
