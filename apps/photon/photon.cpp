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
constexpr std::size_t kSampleEvery = 16;      // overvisit is measured on every 16th query
constexpr std::size_t kTilePixels = 1 << 15;  // pixels rendered per wave of batch calls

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

// Runs a batch of queries through run(queries, out, traversal, stats) with its counters added to
// r.stats, then the sampled queries (sampled[i] != 0) again, counting only: under the chosen
// traversal and under the full stack, for the overvisit figure. `width` results a query.
template <class Q, class R, class Run>
void counted_batch(QueryReport& r, std::span<const Q> qs, const std::vector<std::uint8_t>& sampled, Traversal t,
                   std::span<R> out, std::size_t width, Run&& run) {
  TraversalStats s;
  run(qs, out, t, &s);
  r.stats += s;
  std::vector<Q> sub;
  for (std::size_t i = 0; i < qs.size(); ++i)
    if (sampled[i]) sub.push_back(qs[i]);
  if (sub.empty()) return;
  std::vector<R> scratch(sub.size() * width);
  run(std::span<const Q>(sub), std::span<R>(scratch), t, &r.sample);
  run(std::span<const Q>(sub), std::span<R>(scratch), Traversal::stack, &r.sample_full_stack);
}

// Closest hits of a wave of rays (options.interleave queries in flight per thread).
std::vector<Hit> cast(const MeshBvh& bvh, std::span<const Ray> rays, const std::vector<std::uint8_t>& sampled,
                      const Options& o, QueryReport& r) {
  std::vector<Hit> hits(rays.size());
  counted_batch(r, rays, sampled, o.traversal, std::span<Hit>(hits), 1,
                [&](std::span<const Ray> q, std::span<Hit> out, Traversal t, TraversalStats* st) {
                  bvh.intersect_batch(q, out,
                                      {.traversal = t, .stats = st, .threads = o.threads, .interleave = o.interleave});
                });
  return hits;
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
  if (interleave < 0 || interleave > kMaxInterleave)
    throw InvalidInput("interleave must be 0 (automatic) to " + std::to_string(kMaxInterleave) + " (got " +
                       std::to_string(interleave) + ")");
  if (arity != 2 && arity != 4 && arity != 8)
    throw InvalidInput("arity must be 2, 4 or 8 (got " + std::to_string(arity) + ")");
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

// Photons travel in waves: every live path's next ray goes into one batch (intersect_batch),
// then each path is shaded on its own (its own random stream), so the result is the same for
// every thread count, traversal and group size. Stored photons are ordered by (photon, bounce):
// the order of a loop over photons.
std::vector<Photon> trace_photons(const Scene& scene, const MeshBvh& bvh, const Options& o, Report& report,
                                  const ProgressFn& progress) {
  const float eps = 1e-4f * scene_scale(bvh);
  const Vec3 light_n = scene.light_u.cross(scene.light_v).normalized();
  const Vec3 power0 = scene.light_power / static_cast<float>(std::max<std::size_t>(o.photons, 1));
  struct Path {
    Vec3 pos, dir, power;
    Rng rng;
    std::size_t photon;
  };
  std::vector<Path> live;
  live.reserve(o.photons);
  for (std::size_t i = 0; i < o.photons; ++i) {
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
    live.push_back(Path{pos, dir, power0, rng, i});
  }
  struct Stored {
    std::size_t photon;
    int bounce;
    Photon p;
  };
  std::vector<Stored> stored;
  std::vector<Ray> rays;
  std::vector<std::uint8_t> sampled, keep, store;
  std::vector<Photon> landed;
  for (int bounce = 0; bounce < o.max_bounces && !live.empty(); ++bounce) {
    rays.clear();
    sampled.clear();
    for (const Path& path : live) {
      rays.emplace_back(path.pos, path.dir);
      sampled.push_back(path.photon % kSampleEvery == 0);
    }
    const std::vector<Hit> hits = cast(bvh, rays, sampled, o, report.closest_hit);
    keep.assign(live.size(), 0);
    store.assign(live.size(), 0);
    landed.resize(live.size());
    parallel_for(live.size(), o.threads, [&](std::size_t b, std::size_t e, int) {
      for (std::size_t i = b; i < e; ++i) {
        Path& path = live[i];
        const Hit& h = hits[i];
        if (!h) continue;
        const Material& m = scene.materials[scene.material[static_cast<std::size_t>(h.prim)]];
        if (m.emission.squaredNorm() > 0.0f) continue;  // absorbed by the light
        const Vec3 x = path.pos + h.t * path.dir;
        Vec3 n = geometric_normal(scene.mesh, h.prim);
        if (n.dot(path.dir) > 0.0f) n = -n;
        if (bounce > 0) {  // direct light comes from shadow rays
          landed[i] = Photon{x, path.dir, path.power};
          store[i] = 1;
        }
        const float survive = std::min(1.0f, m.albedo.maxCoeff());
        if (!(path.rng.uniform() < survive)) continue;  // Russian roulette
        path.power = path.power.cwiseProduct(m.albedo) / survive;
        path.dir = cosine_direction(path.rng, n);
        path.pos = x + eps * n;
        keep[i] = 1;
      }
    });
    std::size_t next = 0;
    for (std::size_t i = 0; i < live.size(); ++i) {
      if (store[i]) stored.push_back(Stored{live[i].photon, bounce, landed[i]});
      if (keep[i]) live[next++] = live[i];
    }
    live.erase(live.begin() + static_cast<std::ptrdiff_t>(next), live.end());
    if (progress) progress("photons", o.photons - live.size(), o.photons);
  }
  std::sort(stored.begin(), stored.end(), [](const Stored& a, const Stored& b) {
    return a.photon < b.photon || (a.photon == b.photon && a.bounce < b.bounce);
  });
  std::vector<Photon> photons;
  photons.reserve(stored.size());
  for (const Stored& st : stored) photons.push_back(st.p);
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
  return irradiance_from(photons, scratch.first(map.knn(x, k, scratch, ko)), n);
}

Vec3 irradiance_from(const std::vector<Photon>& photons, std::span<const Neighbor> nb, const Vec3& n) {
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
  // Tiles of pixels, each in three waves: primary rays, shadow rays, photon kNN, each one
  // batch call; per-pixel work in between on all threads, each pixel on its own random stream.
  const std::size_t per_tile = std::max<std::size_t>(1, kTilePixels);
  const auto samples = static_cast<std::size_t>(o.light_samples);
  const std::size_t kk = std::min(o.k, map.size());
  std::vector<Ray> primary, shadow;
  std::vector<std::uint8_t> sampled, shadow_sampled;
  std::vector<Vec3> xs, normals, direct, contribution;
  std::vector<std::uint8_t> shaded, valid;
  std::vector<std::size_t> shadow_of, knn_of;
  std::vector<Neighbor> table;
  for (std::size_t first = 0; first < pixels; first += per_tile) {
    const std::size_t n = std::min(per_tile, pixels - first);
    primary.clear();
    sampled.resize(n);
    for (std::size_t i = 0; i < n; ++i) {
      const std::size_t p = first + i;
      primary.push_back(camera.ray(static_cast<int>(p % static_cast<std::size_t>(o.width)),
                                   static_cast<int>(p / static_cast<std::size_t>(o.width))));
      sampled[i] = p % kSampleEvery == 0;
    }
    const std::vector<Hit> hits = cast(bvh, primary, sampled, o, report.closest_hit);
    // Shading points, and one shadow ray slot per light sample (valid when the light faces it).
    xs.assign(n, Vec3::Zero());
    normals.assign(n, Vec3::Zero());
    shaded.assign(n, 0);
    valid.assign(n * samples, 0);
    contribution.assign(n * samples, Vec3::Zero());
    shadow.assign(n * samples, Ray(Vec3::Zero(), Vec3::UnitZ()));  // slots, filled where valid
    parallel_for(n, o.threads, [&](std::size_t b, std::size_t e, int) {
      for (std::size_t i = b; i < e; ++i) {
        const Hit& h = hits[i];
        if (!h) continue;
        const Material& m = scene.materials[scene.material[static_cast<std::size_t>(h.prim)]];
        if (!(m.albedo.maxCoeff() > 0.0f)) continue;
        Vec3 nn = geometric_normal(scene.mesh, h.prim);
        if (nn.dot(primary[i].direction) > 0.0f) nn = -nn;
        const Vec3 x = primary[i].origin + h.t * primary[i].direction;
        xs[i] = x;
        normals[i] = nn;
        shaded[i] = 1;
        Rng rng = stream_rng(o.seed, 2, first + i);
        for (std::size_t s = 0; s < samples; ++s) {
          const Vec3 y = scene.area
                             ? Vec3(scene.light_corner + rng.uniform() * scene.light_u + rng.uniform() * scene.light_v)
                             : scene.light_position;
          const Vec3 to = y - x;
          const float d2 = to.squaredNorm(), d = std::sqrt(d2);
          if (!(d > eps)) continue;
          const Vec3 l = to / d;
          const float cx = nn.dot(l), cy = scene.area ? -light_n.dot(l) : 1.0f;
          if (cx <= 0.0f || cy <= 0.0f) continue;
          shadow[i * samples + s] = Ray(x + eps * nn, l, 0.0f, d - 2.0f * eps);
          contribution[i * samples + s] =
              scene.area ? Vec3(light_le * (light_area * cx * cy / d2)) : Vec3(intensity * (cx / d2));
          valid[i * samples + s] = 1;
        }
      }
    });
    // The shadow rays that exist, in pixel and sample order; the first sample of a sampled pixel
    // is counted for the overvisit figure.
    std::vector<Ray> rays;
    shadow_of.clear();
    shadow_sampled.clear();
    for (std::size_t j = 0; j < n * samples; ++j) {
      if (!valid[j]) continue;
      rays.push_back(shadow[j]);
      shadow_of.push_back(j);
      shadow_sampled.push_back(sampled[j / samples] && j % samples == 0);
    }
    std::vector<std::uint8_t> blocked(rays.size());
    counted_batch(
        report.any_hit, std::span<const Ray>(rays), shadow_sampled, o.traversal, std::span<std::uint8_t>(blocked), 1,
        [&](std::span<const Ray> q, std::span<std::uint8_t> out, Traversal tr, TraversalStats* st) {
          bvh.occluded_batch(q, out, {.traversal = tr, .stats = st, .threads = o.threads, .interleave = o.interleave});
        });
    direct.assign(n, Vec3::Zero());
    for (std::size_t j = 0; j < rays.size(); ++j)  // in sample order, as one pixel's loop adds them
      if (!blocked[j]) direct[shadow_of[j] / samples] += contribution[shadow_of[j]];
    // The density estimates: one kNN batch over the shaded points.
    std::vector<Vec3> queries;
    std::vector<std::uint8_t> knn_sampled;
    knn_of.clear();
    for (std::size_t i = 0; i < n; ++i) {
      if (!shaded[i]) continue;
      queries.push_back(xs[i]);
      knn_of.push_back(i);
      knn_sampled.push_back(sampled[i]);
    }
    table.resize(queries.size() * kk);
    if (kk > 0)
      counted_batch(report.knn, std::span<const Vec3>(queries), knn_sampled, o.traversal, std::span<Neighbor>(table),
                    kk, [&](std::span<const Vec3> q, std::span<Neighbor> out, Traversal tr, TraversalStats* st) {
                      KnnOptions ko;
                      ko.traversal = tr, ko.stats = st, ko.threads = o.threads, ko.interleave = o.interleave;
                      map.knn_batch(q, kk, out, ko);
                    });
    std::vector<Vec3> indirect(n, Vec3::Zero());
    parallel_for(queries.size(), o.threads, [&](std::size_t b, std::size_t e, int) {
      for (std::size_t j = b; j < e; ++j)
        indirect[knn_of[j]] =
            irradiance_from(photons, std::span<const Neighbor>(table).subspan(j * kk, kk), normals[knn_of[j]]);
    });
    parallel_for(n, o.threads, [&](std::size_t b, std::size_t e, int) {
      for (std::size_t i = b; i < e; ++i) {
        Vec3 color = Vec3::Zero();
        if (hits[i]) {
          const Material& m = scene.materials[scene.material[static_cast<std::size_t>(hits[i].prim)]];
          color = m.emission;
          if (shaded[i]) {
            Vec3 d = direct[i];
            if (o.light_samples > 0) d /= static_cast<float>(o.light_samples);
            color += m.albedo.cwiseProduct(d + indirect[i]) / kPi;
          }
        }
        for (int c = 0; c < 3; ++c) {
          const float v = std::pow(std::clamp(color[c] * o.exposure, 0.0f, 1.0f), 1.0f / 2.2f);
          img.rgb[(first + i) * 3 + static_cast<std::size_t>(c)] = static_cast<std::uint8_t>(std::lround(v * 255.0f));
        }
      }
    });
    if (progress) progress("render", first + n, pixels);
  }
  report.render_seconds = seconds(t);
  report.total_seconds = seconds(t0);
  return img;
}

}  // namespace trailbvh::photon
