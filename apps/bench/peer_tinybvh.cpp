// tinybvh (pinned copy in ../shared/peers/tinybvh): BVH8_CPU and BVH4_CPU, its AVX2 / SSE
// layouts for single rays on the CPU, each converted from a BuildHQ (SBVH: spatial splits) tree,
// faster for rays than its Build on Sponza and the dragon and about as fast elsewhere
// (docs/RESULTS.md); Intersect and IsOccluded. This file is compiled
// with -mavx2 -mfma (apps/CMakeLists.txt); speed.cpp runs it only on a CPU with both.
#define TINYBVH_IMPLEMENTATION
#include <fmt/format.h>
#include <tiny_bvh.h>

#include <cmath>
#include <limits>

#include "peers.hpp"

namespace trailbvh::bench {
namespace {

template <class Layout>
struct State {
  std::vector<tinybvh::bvhvec4> corners;  // three per triangle, as tinybvh's Build takes them
  std::unique_ptr<Layout> bvh;
};

// Ours in tinybvh's form: it normalises the direction, so t (and tmax) go to unit length.
tinybvh::Ray to_tinybvh(const Ray& r, float& scale) {
  scale = r.direction.norm();
  const float far = std::isinf(r.tmax) ? BVH_FAR : r.tmax * scale;
  return tinybvh::Ray({r.origin.x(), r.origin.y(), r.origin.z()}, {r.direction.x(), r.direction.y(), r.direction.z()},
                      far);
}

template <class Layout>
std::unique_ptr<RayPeer> make(const char* layout) {
  auto s = std::make_shared<State<Layout>>();
  auto p = std::make_unique<RayPeer>();
  p->name = fmt::format("tinybvh {}.{}.{} {} Intersect/IsOccluded (BuildHQ)", TINY_BVH_VERSION_MAJOR,
                        TINY_BVH_VERSION_MINOR, TINY_BVH_VERSION_SUB, layout);
  // Moeller-Trumbore in float, not watertight: edges shared by two triangles may be hit or missed.
  p->allowed_mismatch = 1e-3;
  p->build = [s](const TriangleMesh& m) {
    s->bvh.reset();
    return median_seconds(1, [&] {
      s->corners.resize(3 * m.size());
      for (std::size_t i = 0; i < m.size(); ++i)
        for (std::size_t c = 0; c < 3; ++c) {
          const Vec3& v = m.vertices[m.triangles[i][c]];
          s->corners[3 * i + c] = tinybvh::bvhvec4(v.x(), v.y(), v.z(), 0.0f);
        }
      s->bvh = std::make_unique<Layout>();
      s->bvh->BuildHQ(s->corners.data(), static_cast<std::uint32_t>(m.size()));
    });
  };
  p->intersect = [s](const Ray& r, std::int32_t& prim, float& t) {
    float scale;
    tinybvh::Ray ray = to_tinybvh(r, scale);
    const float far = ray.hit.t;
    s->bvh->Intersect(ray);
    prim = ray.hit.t < far ? static_cast<std::int32_t>(ray.hit.prim) : -1;
    t = prim < 0 ? std::numeric_limits<float>::infinity() : ray.hit.t / scale;
  };
  p->occluded = [s](const Ray& r) {
    float scale;
    return s->bvh->IsOccluded(to_tinybvh(r, scale));
  };
  return p;
}

}  // namespace

std::unique_ptr<RayPeer> make_tinybvh_rays(int width) {
  return width == 8 ? make<tinybvh::BVH8_CPU>("BVH8_CPU") : make<tinybvh::BVH4_CPU>("BVH4_CPU");
}

}  // namespace trailbvh::bench
