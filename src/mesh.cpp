#include <cmath>
#include <sstream>

#include "trailbvh/error.hpp"
#include "trailbvh/mesh_bvh.hpp"
#include "trailbvh/queries/batch.hpp"

namespace trailbvh {

void TriangleMesh::validate() const {
  for (std::size_t i = 0; i < vertices.size(); ++i) {
    if (!vertices[i].allFinite()) {
      std::ostringstream s;
      s << "mesh vertex " << i << " is not finite (" << vertices[i].x() << ", " << vertices[i].y()
        << ", " << vertices[i].z() << ")";
      throw InvalidInput(s.str());
    }
  }
  for (std::size_t t = 0; t < triangles.size(); ++t) {
    for (std::uint32_t idx : triangles[t]) {
      if (idx >= vertices.size()) {
        throw InvalidInput("mesh triangle " + std::to_string(t) + " refers to vertex " +
                           std::to_string(idx) + " but the mesh has " +
                           std::to_string(vertices.size()) + " vertices");
      }
    }
  }
}

TriangleMesh TriangleMesh::from_eigen(
    const Eigen::Ref<const Eigen::Matrix<float, Eigen::Dynamic, 3>>& v,
    const Eigen::Ref<const Eigen::Matrix<int, Eigen::Dynamic, 3>>& f) {
  TriangleMesh m;
  m.vertices.reserve(static_cast<std::size_t>(v.rows()));
  for (Eigen::Index i = 0; i < v.rows(); ++i) m.vertices.emplace_back(v(i, 0), v(i, 1), v(i, 2));
  m.triangles.reserve(static_cast<std::size_t>(f.rows()));
  for (Eigen::Index i = 0; i < f.rows(); ++i) {
    std::array<std::uint32_t, 3> t{};
    for (int k = 0; k < 3; ++k) {
      if (f(i, k) < 0)
        throw InvalidInput("mesh triangle " + std::to_string(i) + " has a negative vertex index");
      t[static_cast<std::size_t>(k)] = static_cast<std::uint32_t>(f(i, k));
    }
    m.triangles.push_back(t);
  }
  return m;
}

MeshBvh::MeshBvh(const TriangleMesh& mesh, const BuildOptions& options) {
  mesh.validate();
  std::vector<Box> bounds(mesh.size());
  std::vector<Vec3> centroids(mesh.size());
  for (std::size_t i = 0; i < mesh.size(); ++i) {
    const auto& t = mesh.triangles[i];
    Box b;
    for (std::uint32_t idx : t) b.extend(mesh.vertices[idx]);
    bounds[i] = b;
    centroids[i] = b.center();
  }
  trees_ = Trees(bounds, centroids, options);
  tris_.resize(mesh.size());
  for (std::size_t i = 0; i < bvh().prim_index.size(); ++i) {
    const auto& t = mesh.triangles[bvh().prim_index[i]];
    tris_[i] = LeafTriangle{mesh.vertices[t[0]], mesh.vertices[t[1]], mesh.vertices[t[2]]};
  }
}

}  // namespace trailbvh

namespace trailbvh {
namespace {
void check_max_distance(double d) {
  if (std::isnan(d) || d < 0.0)
    throw InvalidInput("max_distance must be >= 0 (got " + std::to_string(d) + ")");
}
}  // namespace

ClosestPoint MeshBvh::closest_point(const Vec3& q, const ClosestPointOptions& o) const {
  detail::check_query_point(q, "closest-point query");
  check_max_distance(o.max_distance);
  return trees_.query(o.traversal, o.stats, [&](const auto& tree, auto& policy, auto& obs) {
    return closest_point_on(tree, q, o.max_distance, policy, obs);
  });
}

std::vector<ClosestPoint> MeshBvh::closest_points(std::span<const Vec3> queries,
                                                  const ClosestPointOptions& o, int threads) const {
  check_max_distance(o.max_distance);
  detail::check_query_points(queries);
  return detail::run_batch<ClosestPoint>(queries, threads, o.stats, [&](const Vec3& q, TraversalStats* s) {
    return trees_.query(o.traversal, s, [&](const auto& tree, auto& policy, auto& obs) {
      return closest_point_on(tree, q, o.max_distance, policy, obs);
    });
  });
}

std::vector<Hit> MeshBvh::intersect_batch(std::span<const Ray> rays, Traversal traversal, int threads,
                                          TraversalStats* stats) const {
  return detail::run_batch<Hit>(rays, threads, stats, [&](const Ray& r, TraversalStats* s) {
    return intersect(r, traversal, s);
  });
}

std::vector<std::uint8_t> MeshBvh::occluded_batch(std::span<const Ray> rays, Traversal traversal,
                                                  int threads, TraversalStats* stats) const {
  return detail::run_batch<std::uint8_t>(rays, threads, stats, [&](const Ray& r, TraversalStats* s) {
    return static_cast<std::uint8_t>(occluded(r, traversal, s));
  });
}

}  // namespace trailbvh
