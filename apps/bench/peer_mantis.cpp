// Mantis (pinned copy in ../shared/peers/mantis): closest point by P2M's Voronoi interception
// lists (Zong et al. 2023), SIMD queries in float. Its preprocessing (a Delaunay tetrahedralisation
// of the vertices, on all cores, no thread setting) is the build time reported.
#include <mantis.h>

#include <algorithm>
#include <cmath>

#include "peers.hpp"

namespace trailbvh::bench {

std::unique_ptr<ClosestPointPeer> make_mantis() {
  auto s = std::make_shared<std::unique_ptr<mantis::AccelerationStructure>>();
  auto p = std::make_unique<ClosestPointPeer>();
  p->name = "Mantis (P2M interception lists)";
  p->tolerance = 1e-6;  // it computes in float
  // It answers a farther point for a few queries (1 of 100,000 far ones on Conference, off by 1 %
  // of the box diagonal): counted and printed, not failed.
  p->allowed_mismatch = 1e-4;
  p->slow_build = true;
  p->build = [s](const TriangleMesh& m) {
    s->reset();
    // Mantis counts every vertex as part of the surface, and a zero-area triangle gives it NaN
    // planes: keep the triangles with an area and only the vertices they use.
    std::vector<std::uint32_t> remap(m.vertices.size(), ~0u);
    std::vector<std::array<float, 3>> points;
    std::vector<std::array<std::uint32_t, 3>> faces;
    for (const auto& f : m.triangles) {
      const Eigen::Vector3d a = m.vertices[f[0]].cast<double>(), b = m.vertices[f[1]].cast<double>(),
                            c = m.vertices[f[2]].cast<double>();
      if ((b - a).cross(c - a).squaredNorm() == 0.0) continue;
      std::array<std::uint32_t, 3> g{};
      for (std::size_t k = 0; k < 3; ++k) {
        if (remap[f[k]] == ~0u) {
          remap[f[k]] = static_cast<std::uint32_t>(points.size());
          const Vec3& v = m.vertices[f[k]];
          points.push_back({v.x(), v.y(), v.z()});
        }
        g[k] = remap[f[k]];
      }
      faces.push_back(g);
    }
    // Its Voronoi cells are clipped to a cube of twice this half-width about the origin: enough for
    // queries in the far queries' box (kFarBoxScale times the mesh's).
    const Box box = mesh_bounds(m);
    const float reach = 2.0f * (box.min.cwiseAbs().cwiseMax(box.max.cwiseAbs()).maxCoeff() +
                                0.5f * kFarBoxScale * box.extent().maxCoeff());
    return median_seconds(1, [&] { *s = std::make_unique<mantis::AccelerationStructure>(points, faces, reach); });
  };
  p->distance_squared = [s](const Vec3& q) {
    return static_cast<double>((*s)->calc_closest_point(q.x(), q.y(), q.z()).distance_squared);
  };
  return p;
}

}  // namespace trailbvh::bench
