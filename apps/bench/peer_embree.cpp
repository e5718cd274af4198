// Embree 3: rtcIntersect1 / rtcOccluded1 and rtcPointQuery with a closest-point callback (the
// same double-precision triangle routine trailbvh uses), in three configurations (EmbreeConfig).
#include <fmt/format.h>

#include <atomic>
#include <embree3/rtcore.h>

#include <limits>
#include <vector>

#include "peers.hpp"
#include "trailbvh/geometry/distance.hpp"

namespace trailbvh::bench {
namespace {

struct EmbreeScene {
  EmbreeConfig config = EmbreeConfig::robust;
  RTCDevice device = nullptr;
  RTCScene scene = nullptr;
  const TriangleMesh* mesh = nullptr;
  // Embree's own allocations, as its memory monitor reports them.
  std::atomic<std::int64_t> current{0}, peak{0};
  std::int64_t index_bytes = 0, build_peak = 0;
  static bool monitor(void* self, ssize_t bytes, bool /*post*/) {
    auto* e = static_cast<EmbreeScene*>(self);
    const std::int64_t now = e->current.fetch_add(bytes) + bytes;
    std::int64_t p = e->peak.load();
    while (now > p && !e->peak.compare_exchange_weak(p, now)) {
    }
    return true;
  }
  ~EmbreeScene() {
    if (scene) rtcReleaseScene(scene);
    if (device) rtcReleaseDevice(device);
  }
  double build(const TriangleMesh& m) {
    if (scene) rtcReleaseScene(scene);
    scene = nullptr;
    if (!device) {
      device = rtcNewDevice(nullptr);
      rtcSetDeviceMemoryMonitorFunction(device, monitor, this);
    }
    mesh = &m;
    const std::int64_t before = current.load();
    peak.store(before);
    const double seconds = median_seconds(1, [&] {
      scene = rtcNewScene(device);
      if (config == EmbreeConfig::robust) rtcSetSceneFlags(scene, RTC_SCENE_FLAG_ROBUST);
      // Asked for in robust mode too, as earlier reports did; Embree 3.13 then builds no spatial
      // splits (a robust HIGH build takes as long as a MEDIUM one).
      if (config != EmbreeConfig::medium) rtcSetSceneBuildQuality(scene, RTC_BUILD_QUALITY_HIGH);
      RTCGeometry g = rtcNewGeometry(device, RTC_GEOMETRY_TYPE_TRIANGLE);
      auto* v = static_cast<float*>(rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3,
                                                            3 * sizeof(float), m.vertices.size()));
      for (std::size_t i = 0; i < m.vertices.size(); ++i)
        for (int a = 0; a < 3; ++a) v[3 * i + static_cast<std::size_t>(a)] = m.vertices[i][a];
      auto* ix = static_cast<unsigned*>(rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3,
                                                                3 * sizeof(unsigned), m.triangles.size()));
      for (std::size_t i = 0; i < m.triangles.size(); ++i)
        for (int a = 0; a < 3; ++a)
          ix[3 * i + static_cast<std::size_t>(a)] = m.triangles[i][static_cast<std::size_t>(a)];
      rtcCommitGeometry(g);
      rtcAttachGeometry(scene, g);
      rtcReleaseGeometry(g);
      rtcCommitScene(scene);
    });
    index_bytes = current.load() - before;
    build_peak = peak.load() - before;
    return seconds;
  }
  [[nodiscard]] MemoryUse memory() const {
    return MemoryUse{static_cast<std::size_t>(index_bytes), static_cast<std::size_t>(build_peak)};
  }
};

struct Closest {
  const TriangleMesh* mesh;
  double best = std::numeric_limits<double>::infinity();
  Eigen::Vector3d q;
};

// An RTCRay from ours.
void to_embree(const Ray& r, RTCRay& ray) {
  ray = RTCRay{};
  ray.org_x = r.origin.x(), ray.org_y = r.origin.y(), ray.org_z = r.origin.z();
  ray.dir_x = r.direction.x(), ray.dir_y = r.direction.y(), ray.dir_z = r.direction.z();
  ray.tnear = r.tmin;
  ray.tfar = r.tmax;
  ray.mask = 0xffffffffu;
}

bool closest_callback(RTCPointQueryFunctionArguments* args) {
  auto* c = static_cast<Closest*>(args->userPtr);
  const auto& f = c->mesh->triangles[args->primID];
  const TrianglePoint p =
      closest_point_on_triangle(c->q, c->mesh->vertices[f[0]].cast<double>(), c->mesh->vertices[f[1]].cast<double>(),
                                c->mesh->vertices[f[2]].cast<double>());
  if (p.distance_squared < c->best) {
    c->best = p.distance_squared;
    args->query->radius = static_cast<float>(std::sqrt(p.distance_squared)) * (1.0f + 1e-6f);
    return true;
  }
  return false;
}

const char* config_name(EmbreeConfig c) {
  return c == EmbreeConfig::robust ? "robust" : c == EmbreeConfig::medium ? "default MEDIUM" : "HIGH";
}

}  // namespace

std::unique_ptr<RayPeer> make_embree_rays(EmbreeConfig config) {
  auto e = std::make_shared<EmbreeScene>();
  e->config = config;
  auto p = std::make_unique<RayPeer>();
  p->name = fmt::format("Embree 3 rtcIntersect1/rtcOccluded1 ({})", config_name(config));
  p->allowed_mismatch = config == EmbreeConfig::robust ? 0.0 : 1e-3;
  p->build = [e](const TriangleMesh& m) { return e->build(m); };
  p->memory = [e] { return e->memory(); };
  p->intersect = [e](const Ray& r, std::int32_t& prim, float& t) {
    RTCIntersectContext ctx;
    rtcInitIntersectContext(&ctx);
    RTCRayHit rh{};
    to_embree(r, rh.ray);
    rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
    rtcIntersect1(e->scene, &ctx, &rh);
    prim = rh.hit.geomID == RTC_INVALID_GEOMETRY_ID ? -1 : static_cast<std::int32_t>(rh.hit.primID);
    t = rh.ray.tfar;
  };
  p->occluded = [e](const Ray& r) {
    RTCIntersectContext ctx;
    rtcInitIntersectContext(&ctx);
    RTCRay ray;
    to_embree(r, ray);
    rtcOccluded1(e->scene, &ctx, &ray);
    return ray.tfar < 0.0f;
  };
  // Streams of incoherent rays (the context's default), from a reused per-thread buffer.
  p->stream_name = fmt::format("Embree 3 rtcIntersect1M/rtcOccluded1M stream ({})", config_name(config));
  p->intersect_stream = [e](std::span<const Ray> rays, std::span<std::int32_t> prim, std::span<float> t) {
    thread_local std::vector<RTCRayHit> buf;
    buf.resize(rays.size());
    for (std::size_t i = 0; i < rays.size(); ++i) {
      to_embree(rays[i], buf[i].ray);
      buf[i].hit = RTCHit{};
      buf[i].hit.geomID = RTC_INVALID_GEOMETRY_ID;
    }
    RTCIntersectContext ctx;
    rtcInitIntersectContext(&ctx);
    rtcIntersect1M(e->scene, &ctx, buf.data(), static_cast<unsigned>(buf.size()), sizeof(RTCRayHit));
    for (std::size_t i = 0; i < rays.size(); ++i) {
      prim[i] = buf[i].hit.geomID == RTC_INVALID_GEOMETRY_ID ? -1 : static_cast<std::int32_t>(buf[i].hit.primID);
      t[i] = buf[i].ray.tfar;
    }
  };
  p->occluded_stream = [e](std::span<const Ray> rays, std::span<std::uint8_t> blocked) {
    thread_local std::vector<RTCRay> buf;
    buf.resize(rays.size());
    for (std::size_t i = 0; i < rays.size(); ++i) to_embree(rays[i], buf[i]);
    RTCIntersectContext ctx;
    rtcInitIntersectContext(&ctx);
    rtcOccluded1M(e->scene, &ctx, buf.data(), static_cast<unsigned>(buf.size()), sizeof(RTCRay));
    for (std::size_t i = 0; i < rays.size(); ++i) blocked[i] = buf[i].tfar < 0.0f;
  };
  return p;
}

std::unique_ptr<ClosestPointPeer> make_embree_closest(EmbreeConfig config) {
  auto e = std::make_shared<EmbreeScene>();
  e->config = config;
  auto p = std::make_unique<ClosestPointPeer>();
  p->name = fmt::format("Embree 3 rtcPointQuery ({})", config_name(config));
  p->build = [e](const TriangleMesh& m) { return e->build(m); };
  p->distance_squared = [e](const Vec3& q) {
    RTCPointQuery query{};
    query.x = q.x(), query.y = q.y(), query.z = q.z();
    query.radius = std::numeric_limits<float>::infinity();
    RTCPointQueryContext ctx;
    rtcInitPointQueryContext(&ctx);
    Closest c{e->mesh, std::numeric_limits<double>::infinity(), q.cast<double>()};
    rtcPointQuery(e->scene, &query, &ctx, closest_callback, &c);
    return c.best;
  };
  return p;
}

}  // namespace trailbvh::bench
