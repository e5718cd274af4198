#pragma once
// Procedural scenes for tests and the default picture.
#include <cstdint>

#include "trailbvh/mesh.hpp"

namespace trailbvh::scene {

/// Appends src's triangles (and vertices) to dst.
void append(TriangleMesh& dst, const TriangleMesh& src);

/// The 12 triangles of an axis-aligned box, outward winding, 8 shared vertices.
TriangleMesh box(const Vec3& lo, const Vec3& hi);

/// A UV sphere of `rings` x `segments` quads (two triangles each, fans at the poles), shared vertices.
TriangleMesh sphere(const Vec3& center, float radius, int rings = 16, int segments = 32);

/// A planar grid of nx x ny cells from `origin` along edge vectors u and v, two triangles a cell,
/// every inner edge and vertex shared.
TriangleMesh grid(int nx, int ny, const Vec3& origin, const Vec3& u, const Vec3& v);

/// n random triangles (a soup) with vertices in [0, 1]^3, each within `size` of a random centre.
TriangleMesh random_triangles(std::size_t n, std::uint64_t seed, float size = 0.05f);

/// Kinds of procedural point sets, for tests and benchmarks.
enum class PointDistribution {
  uniform,         ///< uniform in the unit cube
  clustered,       ///< Gaussian blobs (n / 100 of them, sigma 0.005) at uniform centres
  planar,          ///< uniform in the square z = 0.5
  collinear,       ///< uniform on a diagonal segment of the cube
  duplicates,      ///< n / 20 distinct uniform points, each repeated about 20 times
  far_from_origin  ///< uniform in a unit cube offset by 1e6 along every axis
};
const char* to_string(PointDistribution d);
std::vector<Vec3> points(PointDistribution d, std::size_t n, std::uint64_t seed);

/// The built-in scene of the default picture: a room open to the camera (walls, floor, ceiling
/// of 2 x 2 x 2 around the origin), a tall box, a sphere and a crowd of small boxes on the floor.
TriangleMesh demo_scene();

}  // namespace trailbvh::scene
