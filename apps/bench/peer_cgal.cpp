// CGAL 5.5: Orthogonal_k_neighbor_search on a Kd_tree (kNN), and AABB_tree closest point with
// accelerate_distance_queries. Built in a target of its own: CGAL adds -frounding-math to what
// compiles against it.
#include <CGAL/AABB_traits.h>
#include <CGAL/AABB_tree.h>
#include <CGAL/AABB_triangle_primitive.h>
#include <CGAL/Orthogonal_k_neighbor_search.h>
#include <CGAL/Search_traits_3.h>
#include <CGAL/Simple_cartesian.h>

#include "peers.hpp"

namespace trailbvh::bench {
namespace {

using K = CGAL::Simple_cartesian<double>;
using Point = K::Point_3;
using Knn = CGAL::Orthogonal_k_neighbor_search<CGAL::Search_traits_3<K>>;
using Iterator = std::vector<K::Triangle_3>::const_iterator;
using Aabb = CGAL::AABB_tree<CGAL::AABB_traits<K, CGAL::AABB_triangle_primitive<K, Iterator>>>;

struct KnnState {
  std::unique_ptr<Knn::Tree> tree;
};
struct AabbState {
  std::vector<K::Triangle_3> tris;
  std::unique_ptr<Aabb> tree;
};

Point p3(const Vec3& v) { return {v.x(), v.y(), v.z()}; }

}  // namespace

std::unique_ptr<PointPeer> make_cgal_knn() {
  auto s = std::make_shared<KnnState>();
  auto p = std::make_unique<PointPeer>();
  p->name = "CGAL 5.5 Orthogonal_k_neighbor_search (double)";
  p->build = [s](const std::vector<Vec3>& pts) {
    std::vector<Point> cp;
    cp.reserve(pts.size());
    for (const auto& v : pts) cp.push_back(p3(v));
    return median_seconds(1, [&] {
      s->tree = std::make_unique<Knn::Tree>(cp.begin(), cp.end());
      s->tree->build();  // CGAL builds lazily at the first query otherwise
    });
  };
  p->knn = [s](const Vec3& q, std::size_t k, std::vector<float>& d2) {
    Knn search(*s->tree, p3(q), static_cast<unsigned>(k));
    d2.clear();
    for (const auto& [pt, dist] : search) d2.push_back(static_cast<float>(dist));
  };
  return p;
}

std::unique_ptr<ClosestPointPeer> make_cgal_closest() {
  auto s = std::make_shared<AabbState>();
  auto p = std::make_unique<ClosestPointPeer>();
  p->name = "CGAL 5.5 AABB_tree (accelerate_distance_queries)";
  p->build = [s](const TriangleMesh& m) {
    s->tris.clear();
    for (const auto& f : m.triangles) {
      const K::Triangle_3 t(p3(m.vertices[f[0]]), p3(m.vertices[f[1]]), p3(m.vertices[f[2]]));
      // CGAL's closest point on zero-area triangles is not safe to call (a known pitfall of its AABB tree): those are left out.
      if (!t.is_degenerate()) s->tris.push_back(t);
    }
    return median_seconds(1, [&] {
      s->tree = std::make_unique<Aabb>(s->tris.cbegin(), s->tris.cend());
      s->tree->build();
      s->tree->accelerate_distance_queries();
    });
  };
  p->distance_squared = [s](const Vec3& q) { return s->tree->squared_distance(p3(q)); };
  return p;
}

}  // namespace trailbvh::bench
