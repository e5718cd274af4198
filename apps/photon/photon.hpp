#pragma once
// Photon mapping on trailbvh: photons traced with closest-hit rays, direct light with any-hit
// shadow rays, indirect light as a k-nearest-photon density estimate. Every query goes through a
// batch call (waves of rays and of density estimates) under the chosen traversal policy and
// group size; the picture is bit-identical under every policy, arity, group size and thread count.
#include <cstdint>
#include <functional>
#include <string>
#include <span>
#include <vector>

#include "trailbvh/mesh_bvh.hpp"
#include "trailbvh/point_bvh.hpp"

namespace trailbvh::photon {

struct Material {
  Vec3 albedo = Vec3::Constant(0.7f);  ///< diffuse reflectance per channel, in [0, 1)
  Vec3 emission = Vec3::Zero();        ///< radiance emitted (the area light)
};

/// A scene: triangles with a material each, one light, one camera.
struct Scene {
  TriangleMesh mesh;
  std::vector<std::uint32_t> material;  ///< per triangle, into materials
  std::vector<Material> materials;
  // The light: an area light (a parallelogram corner + u + v, emitting on the side of u x v), or
  // a point light when area is false.
  bool area = true;
  Vec3 light_corner = Vec3::Zero(), light_u = Vec3::Zero(), light_v = Vec3::Zero();
  Vec3 light_position = Vec3::Zero();
  Vec3 light_power = Vec3::Constant(10.0f);  ///< total emitted flux per channel
  // The camera.
  Vec3 eye = Vec3(0, 0, 3), target = Vec3::Zero();
  float fov_degrees = 40.0f;
};

/// The Cornell box, in the unit cube: red left wall, green right wall, white floor, ceiling and
/// back wall, a tall and a short box, a square area light under the ceiling; open to the camera.
Scene cornell_box();
/// Any mesh, grey, lit by a point light at `light` with total flux `power` (equal in every channel).
Scene mesh_scene(TriangleMesh mesh, const Vec3& light, float power);

struct Options {
  std::size_t photons = 1000000;
  std::size_t k = 100;
  int width = 512, height = 512;
  int light_samples = 16;  ///< shadow rays per pixel
  int max_bounces = 16;    ///< photon path length cap (Russian roulette ends most paths earlier)
  Traversal traversal = kDefaultTraversal;
  int arity = 4;  ///< children per node of both trees: 2, 4 or 8 (4: the fastest for kNN, near it for rays)
  int threads = 0;
  int interleave = 0;  ///< queries in flight per thread in every batch call (0: automatic)
  std::uint64_t seed = 1;
  float exposure = 1.0f;
  void validate() const;  ///< throws InvalidInput naming the bad option
};

/// A stored photon: where it landed, the direction it came from (travel direction) and its flux.
struct Photon {
  Vec3 position, direction, power;
};

/// Counters of one query type, and the overvisit against the full stack measured on every 16th
/// query (run a second time with the full stack, counting only).
struct QueryReport {
  TraversalStats stats;
  TraversalStats sample, sample_full_stack;
  [[nodiscard]] double overvisit() const;
  [[nodiscard]] double restarts_per_query() const;
};

struct Report {
  double build_seconds = 0, trace_seconds = 0, photon_build_seconds = 0, render_seconds = 0, total_seconds = 0;
  std::size_t photons_stored = 0;
  QueryReport closest_hit, any_hit, knn;
  std::size_t state_bytes = 0;  ///< traversal state of one query under the chosen policy
};

struct Image {
  int width = 0, height = 0;
  std::vector<std::uint8_t> rgb;  ///< 8-bit sRGB, rows top to bottom
};

/// Progress of a long phase: called with (phase name, done, total) from any thread.
using ProgressFn = std::function<void(const char*, std::size_t, std::size_t)>;

/// Traces the photons (stored at every diffuse hit after the first bounce), in photon order.
std::vector<Photon> trace_photons(const Scene& scene, const MeshBvh& bvh, const Options& o, Report& report,
                                  const ProgressFn& progress = {});

/// Irradiance at x (normal n, facing the side photons must arrive from) from the k nearest
/// photons, with the normalised Epanechnikov kernel (2 / pi) (1 - d^2 / r^2) / r^2.
Vec3 estimate_irradiance(const PointBvh& map, const std::vector<Photon>& photons, const Vec3& x, const Vec3& n,
                         std::size_t k, Traversal traversal, TraversalStats* stats = nullptr);
/// The same with the neighbours found into `scratch` (at least min(k, map.size()) entries):
/// allocates nothing.
Vec3 estimate_irradiance(const PointBvh& map, const std::vector<Photon>& photons, const Vec3& x, const Vec3& n,
                         std::size_t k, Traversal traversal, TraversalStats* stats, std::span<Neighbor> scratch);

/// The irradiance estimate from the k nearest photons `nb` (sorted, as kNN returns them) at a
/// point with normal n.
Vec3 irradiance_from(const std::vector<Photon>& photons, std::span<const Neighbor> nb, const Vec3& n);

/// The whole job: build, trace, estimate, render.
Image render(const Scene& scene, const Options& o, Report& report, const ProgressFn& progress = {});

}  // namespace trailbvh::photon
