// trailbvh against the libraries people would otherwise use: FLANN (exact single kd-tree,
// unlimited checks) and CGAL (Orthogonal_k_neighbor_search, AABB_tree closest point).
#include <gtest/gtest.h>

#include <CGAL/AABB_traits.h>
#include <CGAL/AABB_tree.h>
#include <CGAL/AABB_triangle_primitive.h>
#include <CGAL/Orthogonal_k_neighbor_search.h>
#include <CGAL/Search_traits_3.h>
#include <CGAL/Search_traits_adapter.h>
#include <CGAL/Simple_cartesian.h>
#include <CGAL/property_map.h>
#include <boost/iterator/zip_iterator.hpp>
#include <flann/flann.hpp>

#include "trailbvh/mesh_bvh.hpp"
#include "trailbvh/point_bvh.hpp"
#include "trailbvh/random.hpp"
#include "trailbvh/scene/procedural.hpp"

using namespace trailbvh;
using scene::PointDistribution;

namespace {

using K = CGAL::Simple_cartesian<double>;
using Point_3 = K::Point_3;
using PointAndIndex = boost::tuple<Point_3, std::size_t>;
using CgalTraits = CGAL::Search_traits_adapter<PointAndIndex, CGAL::Nth_of_tuple_property_map<0, PointAndIndex>,
                                               CGAL::Search_traits_3<K>>;
using CgalKnn = CGAL::Orthogonal_k_neighbor_search<CgalTraits>;

struct Reference {
  std::vector<std::size_t> index;
  std::vector<double> distance_squared;
};

bool close(double a, double b) { return std::abs(a - b) <= 1e-5 * std::max(std::abs(b), 1e-9) + 1e-12; }

// Same distances everywhere; same indices at ranks whose distance is unique among the results
// and not the last distance (a tie there may continue beyond the k returned).
void expect_same(const std::vector<Neighbor>& ours, const Reference& ref, const std::string& what) {
  ASSERT_EQ(ours.size(), ref.index.size()) << what;
  for (std::size_t j = 0; j < ours.size(); ++j) {
    ASSERT_TRUE(close(ours[j].distance_squared, ref.distance_squared[j]))
        << what << " rank " << j << ": " << ours[j].distance_squared << " vs " << ref.distance_squared[j];
    const double d = ref.distance_squared[j];
    const bool tie = (j > 0 && close(ref.distance_squared[j - 1], d)) ||
                     (j + 1 < ours.size() && close(ref.distance_squared[j + 1], d)) ||
                     close(ref.distance_squared.back(), d);
    if (!tie) {
      ASSERT_EQ(ours[j].index, ref.index[j]) << what << " rank " << j;
    }
  }
}

std::vector<Vec3> queries_for(const std::vector<Vec3>& pts, std::size_t n, std::uint64_t seed) {
  Rng rng(seed);
  Box b;
  for (const auto& p : pts) b.extend(p);
  std::vector<Vec3> q;
  for (std::size_t i = 0; i < n; ++i) {
    if (i % 2) {
      q.push_back(pts[rng.below(pts.size())]);
    } else {
      q.emplace_back(rng.uniform(b.min.x(), b.max.x()), rng.uniform(b.min.y(), b.max.y()),
                     rng.uniform(b.min.z(), b.max.z()));
    }
  }
  return q;
}

}  // namespace

TEST(Oracles, KnnAgainstFlannAndCgal) {
  const PointDistribution dists[] = {PointDistribution::uniform,    PointDistribution::clustered,
                                     PointDistribution::planar,     PointDistribution::collinear,
                                     PointDistribution::duplicates, PointDistribution::far_from_origin};
  for (PointDistribution d : dists) {
    for (std::size_t n : {10000u, 100000u}) {
      if (n == 100000 && d != PointDistribution::uniform && d != PointDistribution::clustered) continue;
      const auto pts = scene::points(d, n, 31);
      const PointBvh bvh(pts);
      const auto qs = queries_for(pts, 40, 3);

      flann::Matrix<float> data(const_cast<float*>(pts[0].data()), pts.size(), 3, sizeof(Vec3));
      flann::Index<flann::L2<float>> flann_index(data, flann::KDTreeSingleIndexParams(10));
      flann_index.buildIndex();
      flann::SearchParams params(flann::FLANN_CHECKS_UNLIMITED, 0.0f, true);

      std::vector<Point_3> cp;
      std::vector<std::size_t> ci(pts.size());
      for (std::size_t i = 0; i < pts.size(); ++i) {
        cp.emplace_back(pts[i].x(), pts[i].y(), pts[i].z());
        ci[i] = i;
      }
      CgalKnn::Tree tree(boost::make_zip_iterator(boost::make_tuple(cp.begin(), ci.begin())),
                         boost::make_zip_iterator(boost::make_tuple(cp.end(), ci.end())));
      tree.build();

      for (std::size_t k : {1u, 2u, 10u, 50u, 200u}) {
        for (std::size_t qi = 0; qi < qs.size(); ++qi) {
          const std::string what = std::string(scene::to_string(d)) + " n=" + std::to_string(n) +
                                   " k=" + std::to_string(k) + " query " + std::to_string(qi);
          const auto ours = bvh.knn(qs[qi], k);

          std::vector<std::vector<std::size_t>> fi;
          std::vector<std::vector<float>> fd;
          flann::Matrix<float> q(const_cast<float*>(qs[qi].data()), 1, 3);
          flann_index.knnSearch(q, fi, fd, k, params);
          Reference fr{fi[0], {fd[0].begin(), fd[0].end()}};
          expect_same(ours, fr, "FLANN " + what);

          CgalKnn search(tree, Point_3(qs[qi].x(), qs[qi].y(), qs[qi].z()), static_cast<unsigned>(k));
          Reference cr;
          for (const auto& [pi, dist2] : search) {
            cr.index.push_back(boost::get<1>(pi));
            cr.distance_squared.push_back(dist2);
          }
          expect_same(ours, cr, "CGAL " + what);
        }
      }
    }
  }
}

TEST(Oracles, RadiusAgainstFlann) {
  for (PointDistribution d :
       {PointDistribution::uniform, PointDistribution::clustered, PointDistribution::duplicates}) {
    const auto pts = scene::points(d, 50000, 5);
    const PointBvh bvh(pts);
    flann::Matrix<float> data(const_cast<float*>(pts[0].data()), pts.size(), 3, sizeof(Vec3));
    flann::Index<flann::L2<float>> index(data, flann::KDTreeSingleIndexParams(10));
    index.buildIndex();
    flann::SearchParams params(flann::FLANN_CHECKS_UNLIMITED, 0.0f, true);
    const float r = 0.02f;
    for (const Vec3& qv : queries_for(pts, 60, 8)) {
      const auto ours = bvh.radius(qv, r);
      std::vector<std::vector<std::size_t>> fi;
      std::vector<std::vector<float>> fd;
      flann::Matrix<float> q(const_cast<float*>(qv.data()), 1, 3);
      index.radiusSearch(q, fi, fd, r * r, params);  // FLANN takes the squared radius
      ASSERT_EQ(ours.size(), fi[0].size()) << scene::to_string(d);
      // Same set: sort FLANN's by (distance, index) as ours are.
      std::vector<Neighbor> theirs;
      for (std::size_t j = 0; j < fi[0].size(); ++j) theirs.push_back({static_cast<std::uint32_t>(fi[0][j]), fd[0][j]});
      std::sort(theirs.begin(), theirs.end(), nearer);
      ASSERT_EQ(ours, theirs) << scene::to_string(d);
    }
  }
}

TEST(Oracles, ClosestPointAgainstCgalAabbTree) {
  TriangleMesh soup = scene::random_triangles(20000, 9, 0.03f);
  TriangleMesh demo = scene::demo_scene();
  for (const TriangleMesh* m : {&soup, &demo}) {
    const MeshBvh bvh(*m);
    using Iterator = std::vector<K::Triangle_3>::const_iterator;
    using Primitive = CGAL::AABB_triangle_primitive<K, Iterator>;
    using Tree = CGAL::AABB_tree<CGAL::AABB_traits<K, Primitive>>;
    std::vector<K::Triangle_3> tris;
    auto p3 = [](const Vec3& v) { return Point_3(v.x(), v.y(), v.z()); };
    for (const auto& f : m->triangles)
      tris.emplace_back(p3(m->vertices[f[0]]), p3(m->vertices[f[1]]), p3(m->vertices[f[2]]));
    Tree tree(tris.cbegin(), tris.cend());
    tree.build();
    tree.accelerate_distance_queries();
    Rng rng(4);
    Box b;
    for (const auto& v : m->vertices) b.extend(v);
    for (int i = 0; i < 500; ++i) {
      const Vec3 q(rng.uniform(b.min.x(), b.max.x()), rng.uniform(b.min.y(), b.max.y()),
                   rng.uniform(b.min.z(), b.max.z()));
      const ClosestPoint ours = bvh.closest_point(q);
      const Point_3 point = tree.closest_point_and_primitive(p3(q)).first;
      const double theirs = CGAL::squared_distance(point, p3(q));
      ASSERT_TRUE(ours);
      ASSERT_NEAR(std::sqrt(ours.distance_squared), std::sqrt(theirs), 1e-5 * std::sqrt(theirs) + 1e-9) << i;
    }
  }
}
