#include "photon.hpp"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <mutex>
#include <numbers>

#include "trailbvh/error.hpp"
#include "trailbvh/parallel.hpp"
#include "trailbvh/random.hpp"
#include "trailbvh/scene/camera.hpp"
#include "trailbvh/scene/procedural.hpp"

namespace trailbvh::photon {
namespace {

constexpr float kPi = std::numbers::pi_v<float>;
constexpr std::size_t kSampleEvery = 16;  // overvisit is measured on every 16th query

// An independent random sequence per (seed, stream, index): per photon and per pixel, so that the
// result does not depend on which thread runs what.
Rng stream_rng(std::uint64_t seed, std::uint64_t stream, std::uint64_t index) {
  Rng mix(seed * 0x9e3779b97f4a7c15ull + stream);
  const std::uint64_t a = mix.next();
  return Rng(a ^ (index * 0xd1b54a32d192ed03ull));
}

// Orthonormal basis around a unit normal (Duff et al. 2017).
void basis(const Vec3& n, Vec3& t, Vec3& b) {
  const float s = std::copysign(1.0f, n.z());
  const float a = -1.0f / (s + n.z());
  const float c = n.x() * n.y() * a;
  t = Vec3(1.0f + s * n.x() * n.x() * a, s * c, -s * n.x());
  b = Vec3(c, s + n.y() * n.y() * a, -n.y());
}

Vec3 cosine_direction(Rng& rng, const Vec3& n) {
  const float r1 = rng.uniform(), r2 = rng.uniform();
  const float phi = 2.0f * kPi * r1, r = std::sqrt(r2);
  Vec3 t, b;
  basis(n, t, b);
  return (r * std::cos(phi) * t + r * std::sin(phi) * b + std::sqrt(std::max(0.0f, 1.0f - r2)) * n).normalized();
}

Vec3 sphere_direction(Rng& rng) {
  const float z = 1.0f - 2.0f * rng.uniform(), phi = 2.0f * kPi * rng.uniform();
  const float r = std::sqrt(std::max(0.0f, 1.0f - z * z));
  return {r * std::cos(phi), r * std::sin(phi), z};
}

Vec3 geometric_normal(const TriangleMesh& m, std::int32_t prim) {
  const auto& f = m.triangles[static_cast<std::size_t>(prim)];
  return (m.vertices[f[1]] - m.vertices[f[0]]).cross(m.vertices[f[2]] - m.vertices[f[0]]).normalized();
}

float scene_scale(const MeshBvh& bvh) {
  return bvh.bvh().empty() ? 1.0f : std::max(bvh.bvh().nodes[0].box().extent().maxCoeff(), 1e-6f);
}

// Runs a counted query and, for sampled queries, the full stack as well (counting only).
template <class Run>
auto counted(QueryReport& r, bool sample, Traversal traversal, Run&& run) {
  TraversalStats one;
  auto result = run(traversal, &one);
  r.stats += one;
  if (sample) {
    r.sample += one;
    (void)run(Traversal::stack, &r.sample_full_stack);
  }
  return result;
}

void merge(QueryReport& into, const QueryReport& from) {
  into.stats += from.stats;
  into.sample += from.sample;
  into.sample_full_stack += from.sample_full_stack;
}

void add_quad(Scene& s, const Vec3& p, const Vec3& u, const Vec3& v, std::uint32_t mat) {
  const auto base = static_cast<std::uint32_t>(s.mesh.vertices.size());
  s.mesh.vertices.insert(s.mesh.vertices.end(), {p, p + u, p + u + v, p + v});
  s.mesh.triangles.push_back({base, base + 1, base + 2});
  s.mesh.triangles.push_back({base, base + 2, base + 3});
  s.material.insert(s.material.end(), 2, mat);
}

// A box of size (sx, sy, sz) standing on the floor at (cx, cz), turned by `angle` about y.
void add_box(Scene& s, float cx, float cz, float sx, float sy, float sz, float angle, std::uint32_t mat) {
  TriangleMesh b = scene::box(Vec3(-sx / 2, 0, -sz / 2), Vec3(sx / 2, sy, sz / 2));
  const float c = std::cos(angle), si = std::sin(angle);
  for (auto& v : b.vertices) v = Vec3(c * v.x() + si * v.z() + cx, v.y(), -si * v.x() + c * v.z() + cz);
  scene::append(s.mesh, b);
  s.material.insert(s.material.end(), b.size(), mat);
}

}  // namespace

void Options::validate() const {
  if (k == 0) throw InvalidInput("k must be >= 1 (got 0)");
  if (width < 1 || height < 1 || width > 16384 || height > 16384)
    throw InvalidInput("image size must be 1 to 16384 pixels a side (got " + std::to_string(width) + " x " +
                       std::to_string(height) + ")");
  if (light_samples < 0) throw InvalidInput("light samples must be >= 0");
  if (max_bounces < 1) throw InvalidInput("max bounces must be >= 1");
  if (threads < 0) throw InvalidInput("threads must be >= 0 (0: all cores)");
  if (arity != 2 && arity != 4 && arity != 8)
    throw InvalidInput("arity must be 2, 4 or 8 (got " + std::to_string(arity) + ")");
  if (!applies(traversal, arity)) throw InvalidInput("traversal trail2 (the 2-bit trail) applies to arity 2 only");
  if (!(exposure > 0.0f) || !std::isfinite(exposure)) throw InvalidInput("exposure must be a positive number");
}

double QueryReport::overvisit() const {
  return sample_full_stack.nodes_visited ? double(sample.nodes_visited) / double(sample_full_stack.nodes_visited) : 0.0;
}
double QueryReport::restarts_per_query() const {
  return stats.queries ? double(stats.restarts) / double(stats.queries) : 0.0;
}

Scene cornell_box() {
  Scene s;
  s.materials = {{Vec3(0.73f, 0.73f, 0.73f), Vec3::Zero()},      // white
                 {Vec3(0.63f, 0.065f, 0.05f), Vec3::Zero()},     // red
                 {Vec3(0.14f, 0.45f, 0.091f), Vec3::Zero()},     // green
                 {Vec3::Zero(), Vec3::Zero()}};                  // light (emission set below)
  add_quad(s, Vec3(0, 0, 1), Vec3(1, 0, 0), Vec3(0, 0, -1), 0);  // floor
  add_quad(s, Vec3(0, 1, 0), Vec3(1, 0, 0), Vec3(0, 0, 1), 0);   // ceiling
  add_quad(s, Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(0, 1, 0), 0);   // back wall
  add_quad(s, Vec3(0, 0, 1), Vec3(0, 0, -1), Vec3(0, 1, 0), 1);  // left wall, red
  add_quad(s, Vec3(1, 0, 0), Vec3(0, 0, 1), Vec3(0, 1, 0), 2);   // right wall, green
  add_box(s, 0.33f, 0.37f, 0.30f, 0.60f, 0.30f, 0.30f, 0);       // tall box
  add_box(s, 0.67f, 0.66f, 0.30f, 0.30f, 0.30f, -0.29f, 0);      // short box
  s.light_corner = Vec3(0.4f, 0.998f, 0.4f);
  s.light_u = Vec3(0.2f, 0, 0);
  s.light_v = Vec3(0, 0, 0.2f);
  s.light_power = Vec3(8.5f, 7.0f, 5.0f);
  const float area = s.light_u.cross(s.light_v).norm();
  s.materials[3].emission = s.light_power / (kPi * area);  // a Lambertian emitter
  add_quad(s, s.light_corner, s.light_u, s.light_v, 3);
  s.eye = Vec3(0.5f, 0.5f, 2.35f);
  s.target = Vec3(0.5f, 0.5f, 0.0f);
  s.fov_degrees = 39.0f;
  return s;
}

Scene mesh_scene(TriangleMesh mesh, const Vec3& light, float power) {
  if (!light.allFinite()) throw InvalidInput("the light position must be finite");
  if (!(power > 0.0f) || !std::isfinite(power)) throw InvalidInput("the light power must be a positive number");
  Scene s;
  s.mesh = std::move(mesh);
  s.mesh.validate();
  s.materials = {{Vec3::Constant(0.7f), Vec3::Zero()}};
  s.material.assign(s.mesh.size(), 0);
  s.area = false;
  s.light_position = light;
  s.light_power = Vec3::Constant(power);
  Box b;
  for (const auto& v : s.mesh.vertices) b.extend(v);
  if (b.empty()) b = Box(Vec3::Zero(), Vec3::Ones());
  s.target = b.center();
  s.eye = s.target + Vec3(0.3f, 0.25f, 1.0f).normalized() * (1.3f * b.extent().norm() + 1e-3f);
  return s;
}

std::vector<Photon> trace_photons(const Scene& scene, const MeshBvh& bvh, const Options& o, Report& report,
                                  const ProgressFn& progress) {
  const float eps = 1e-4f * scene_scale(bvh);
  const Vec3 light_n = scene.light_u.cross(scene.light_v).normalized();
  const Vec3 power0 = scene.light_power / static_cast<float>(std::max<std::size_t>(o.photons, 1));
  std::mutex mutex;
  std::vector<std::pair<std::size_t, std::vector<Photon>>> chunks;
  std::vector<QueryReport> per(static_cast<std::size_t>(resolve_threads(o.threads)));
  std::atomic<std::size_t> done{0};
  parallel_for(o.photons, o.threads, [&](std::size_t b, std::size_t e, int worker) {
    std::vector<Photon> local;
    QueryReport& qr = per[static_cast<std::size_t>(worker)];
    for (std::size_t i = b; i < e; ++i) {
      Rng rng = stream_rng(o.seed, 1, i);
      Vec3 pos, dir;
      if (scene.area) {
        pos = scene.light_corner + rng.uniform() * scene.light_u + rng.uniform() * scene.light_v;
        dir = cosine_direction(rng, light_n);
        pos += eps * light_n;
      } else {
        pos = scene.light_position;
        dir = sphere_direction(rng);
      }
      Vec3 power = power0;
      const bool sample = i % kSampleEvery == 0;
      for (int bounce = 0; bounce < o.max_bounces; ++bounce) {
        const Ray ray(pos, dir);
        const Hit h = counted(qr, sample, o.traversal, [&](Traversal t, TraversalStats* s) {
          return bvh.intersect(ray, {.traversal = t, .stats = s});
        });
        if (!h) break;
        const Material& m = scene.materials[scene.material[static_cast<std::size_t>(h.prim)]];
        if (m.emission.squaredNorm() > 0.0f) break;  // absorbed by the light
        const Vec3 x = pos + h.t * dir;
        Vec3 n = geometric_normal(scene.mesh, h.prim);
        if (n.dot(dir) > 0.0f) n = -n;
        if (bounce > 0) local.push_back(Photon{x, dir, power});  // direct light comes from shadow rays
        const float survive = std::min(1.0f, m.albedo.maxCoeff());
        if (!(rng.uniform() < survive)) break;  // Russian roulette
        power = power.cwiseProduct(m.albedo) / survive;
        dir = cosine_direction(rng, n);
        pos = x + eps * n;
      }
    }
    {
      std::lock_guard lock(mutex);
      chunks.emplace_back(b, std::move(local));
    }
    const std::size_t d = done.fetch_add(e - b) + (e - b);
    if (progress) progress("photons", d, o.photons);
  });
  // Chunks cover contiguous photon ranges: ordered by their first photon, the stored photons are
  // in photon order whatever the thread count.
  std::sort(chunks.begin(), chunks.end(), [](const auto& a, const auto& c) { return a.first < c.first; });
  std::vector<Photon> photons;
  for (auto& [start, v] : chunks) photons.insert(photons.end(), v.begin(), v.end());
  for (const auto& q : per) merge(report.closest_hit, q);
  return photons;
}

Vec3 estimate_irradiance(const PointBvh& map, const std::vector<Photon>& photons, const Vec3& x, const Vec3& n,
                         std::size_t k, Traversal traversal, TraversalStats* stats) {
  std::vector<Neighbor> scratch(std::min(k, map.size()));
  return estimate_irradiance(map, photons, x, n, k, traversal, stats, scratch);
}

Vec3 estimate_irradiance(const PointBvh& map, const std::vector<Photon>& photons, const Vec3& x, const Vec3& n,
                         std::size_t k, Traversal traversal, TraversalStats* stats, std::span<Neighbor> scratch) {
  KnnOptions ko;
  ko.traversal = traversal;
  ko.stats = stats;
  const std::span<const Neighbor> nb = scratch.first(map.knn(x, k, scratch, ko));
  if (nb.empty()) return Vec3::Zero();
  const float r2 = nb.back().distance_squared;
  if (!(r2 > 0.0f)) return Vec3::Zero();
  Vec3 sum = Vec3::Zero();
  for (const Neighbor& p : nb) {
    const Photon& ph = photons[p.index];
    if (ph.direction.dot(n) >= 0.0f) continue;  // arrived at the other side
    sum += (1.0f - p.distance_squared / r2) * ph.power;
  }
  return sum * (2.0f / (kPi * r2));
}

Image render(const Scene& scene, const Options& o, Report& report, const ProgressFn& progress) {
  o.validate();
  using clock = std::chrono::steady_clock;
  auto seconds = [](clock::time_point a) { return std::chrono::duration<double>(clock::now() - a).count(); };
  const auto t0 = clock::now();
  BuildOptions mesh_options;
  mesh_options.arity = o.arity;
  mesh_options.threads = o.threads;
  const MeshBvh bvh(scene.mesh, mesh_options);
  report.build_seconds = seconds(t0);
  report.state_bytes = traversal_state_bytes(o.traversal, bvh.trees().arity());

  auto t = clock::now();
  const std::vector<Photon> photons = trace_photons(scene, bvh, o, report, progress);
  report.trace_seconds = seconds(t);
  report.photons_stored = photons.size();

  t = clock::now();
  std::vector<Vec3> positions(photons.size());
  for (std::size_t i = 0; i < photons.size(); ++i) positions[i] = photons[i].position;
  BuildOptions bo = PointBvh::default_build_options();
  bo.threads = o.threads;
  bo.arity = o.arity;
  const PointBvh map(positions, bo);
  report.photon_build_seconds = seconds(t);

  t = clock::now();
  const float eps = 1e-4f * scene_scale(bvh);
  const scene::PinholeCamera camera(scene.eye, scene.target, scene.fov_degrees, o.width, o.height);
  const Vec3 light_n = scene.light_u.cross(scene.light_v).normalized();
  const float light_area = scene.light_u.cross(scene.light_v).norm();
  const Vec3 light_le = scene.area ? Vec3(scene.light_power / (kPi * light_area)) : Vec3::Zero();
  const Vec3 intensity = scene.light_power / (4.0f * kPi);

  Image img;
  img.width = o.width;
  img.height = o.height;
  const std::size_t pixels = static_cast<std::size_t>(o.width) * static_cast<std::size_t>(o.height);
  img.rgb.assign(pixels * 3, 0);
  struct Worker {
    QueryReport closest, any, knn;
    std::vector<Neighbor> neighbors;  // each density estimate's k nearest photons: no allocation per pixel
  };
  std::vector<Worker> per(static_cast<std::size_t>(resolve_threads(o.threads)));
  for (auto& w : per) w.neighbors.resize(std::min(o.k, map.size()));
  std::atomic<std::size_t> done{0};
  parallel_for(pixels, o.threads, [&](std::size_t b, std::size_t e, int worker) {
    Worker& w = per[static_cast<std::size_t>(worker)];
    for (std::size_t p = b; p < e; ++p) {
      const bool sample = p % kSampleEvery == 0;
      const int px = static_cast<int>(p % static_cast<std::size_t>(o.width));
      const int py = static_cast<int>(p / static_cast<std::size_t>(o.width));
      const Ray ray = camera.ray(px, py);
      const Hit h = counted(w.closest, sample, o.traversal, [&](Traversal tr, TraversalStats* s) {
        return bvh.intersect(ray, {.traversal = tr, .stats = s});
      });
      Vec3 color = Vec3::Zero();
      if (h) {
        const Material& m = scene.materials[scene.material[static_cast<std::size_t>(h.prim)]];
        Vec3 n = geometric_normal(scene.mesh, h.prim);
        if (n.dot(ray.direction) > 0.0f) n = -n;
        const Vec3 x = ray.origin + h.t * ray.direction;
        color = m.emission;
        if (m.albedo.maxCoeff() > 0.0f) {
          Rng rng = stream_rng(o.seed, 2, p);
          Vec3 direct = Vec3::Zero();
          for (int s = 0; s < o.light_samples; ++s) {
            const Vec3 y =
                scene.area ? Vec3(scene.light_corner + rng.uniform() * scene.light_u + rng.uniform() * scene.light_v)
                           : scene.light_position;
            const Vec3 to = y - x;
            const float d2 = to.squaredNorm(), d = std::sqrt(d2);
            if (!(d > eps)) continue;
            const Vec3 l = to / d;
            const float cx = n.dot(l), cy = scene.area ? -light_n.dot(l) : 1.0f;
            if (cx <= 0.0f || cy <= 0.0f) continue;
            const Ray shadow(x + eps * n, l, 0.0f, d - 2.0f * eps);
            const bool blocked = counted(w.any, sample && s == 0, o.traversal, [&](Traversal tr, TraversalStats* st) {
              return bvh.occluded(shadow, {.traversal = tr, .stats = st});
            });
            if (blocked) continue;
            direct += scene.area ? Vec3(light_le * (light_area * cx * cy / d2)) : Vec3(intensity * (cx / d2));
          }
          if (o.light_samples > 0) direct /= static_cast<float>(o.light_samples);
          const Vec3 indirect = counted(w.knn, sample, o.traversal, [&](Traversal tr, TraversalStats* st) {
            return estimate_irradiance(map, photons, x, n, o.k, tr, st, w.neighbors);
          });
          color += m.albedo.cwiseProduct(direct + indirect) / kPi;
        }
      }
      for (int c = 0; c < 3; ++c) {
        const float v = std::pow(std::clamp(color[c] * o.exposure, 0.0f, 1.0f), 1.0f / 2.2f);
        img.rgb[p * 3 + static_cast<std::size_t>(c)] = static_cast<std::uint8_t>(std::lround(v * 255.0f));
      }
    }
    const std::size_t d = done.fetch_add(e - b) + (e - b);
    if (progress) progress("render", d, pixels);
  });
  for (const auto& w : per) {
    merge(report.closest_hit, w.closest);
    merge(report.any_hit, w.any);
    merge(report.knn, w.knn);
  }
  report.render_seconds = seconds(t);
  report.total_seconds = seconds(t0);
  return img;
}

}  // namespace trailbvh::photon
