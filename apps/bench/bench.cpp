#include "bench.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <iostream>
#include <numbers>

#include "trailbvh/error.hpp"
#include "trailbvh/parallel.hpp"
#include "trailbvh/io/mesh_io.hpp"
#include "trailbvh/random.hpp"
#include "trailbvh/scene/camera.hpp"
#include "trailbvh/scene/procedural.hpp"

namespace trailbvh::bench {

std::vector<MeshScene> load_scenes(const Options& o) {
  struct Known {
    const char* name;
    const char* file;
    Vec3 eye, target;
  };
  // Cameras: inside the rooms looking along them; the dragon from the front, outside.
  const Known known[] = {
      {"conference", "meshes/conference/conference.ply", {0.15f, 0.55f, 0.80f}, {0.75f, 0.35f, 0.30f}},
      {"sibenik", "meshes/sibenik/sibenik.ply", {0.08f, 0.30f, 0.50f}, {0.90f, 0.30f, 0.50f}},
      {"sponza", "meshes/sponza_dabrovic/sponza.ply", {0.10f, 0.30f, 0.50f}, {0.90f, 0.35f, 0.50f}},
      {"dragon", "meshes/stanford_dragon/dragon_vrip_res2.ply", {0.50f, 0.50f, 3.00f}, {0.50f, 0.50f, 0.50f}},
      // The paper's other scene, when a copy was put there by hand (datasets/fetch_scenes.py says
      // where from): among the trees, looking across the clearing.
      {"fairyforest", "meshes/fairyforest/fairyforest.obj", {0.20f, 0.25f, 0.20f}, {0.80f, 0.15f, 0.80f}},
  };
  std::vector<MeshScene> scenes;
  for (const Known& k : known) {
    if (o.quick && std::string(k.name) != "sibenik" && std::string(k.name) != "sponza") continue;
    auto path = o.data / k.file;
    if (!std::filesystem::exists(path)) path.replace_extension(".obj");  // as fetch_scenes.py leaves Sponza
    if (!std::filesystem::exists(path)) continue;
    progress("loading " + path.string());
    scenes.push_back({k.name, path, k.eye, k.target, io::load_mesh(path)});
  }
  if (scenes.empty()) {
    progress("no scenes under " + o.data.string() + ": using the procedural demo room");
    scenes.push_back({"demo_room", "(procedural)", {0.5f, 0.5f, 1.8f}, {0.5f, 0.5f, 0.5f}, scene::demo_scene()});
  }
  return scenes;
}

Box mesh_bounds(const TriangleMesh& m) {
  Box b;
  for (const auto& v : m.vertices) b.extend(v);
  return b;
}

std::vector<Ray> primary_rays(const MeshScene& s, int width, int height) {
  const Box b = mesh_bounds(s.mesh);
  const Vec3 eye = b.min + b.extent().cwiseProduct(s.eye);
  const Vec3 target = b.min + b.extent().cwiseProduct(s.target);
  const scene::PinholeCamera camera(eye, target, 60.0f, width, height);
  std::vector<Ray> rays;
  rays.reserve(static_cast<std::size_t>(width) * static_cast<std::size_t>(height));
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x) rays.push_back(camera.ray(x, y));
  return rays;
}

std::vector<Ray> secondary_rays(const MeshScene& s, const std::vector<Ray>& primary, const std::vector<Hit>& hits,
                                std::size_t stride) {
  const float eps = 1e-5f * mesh_bounds(s.mesh).extent().norm();
  std::vector<Ray> rays;
  for (std::size_t i = 0; i < primary.size(); i += stride) {
    if (!hits[i]) continue;
    const auto& f = s.mesh.triangles[static_cast<std::size_t>(hits[i].prim)];
    Vec3 n = (s.mesh.vertices[f[1]] - s.mesh.vertices[f[0]]).cross(s.mesh.vertices[f[2]] - s.mesh.vertices[f[0]]);
    if (!(n.squaredNorm() > 0.0f)) continue;
    n.normalize();
    if (n.dot(primary[i].direction) > 0) n = -n;
    Rng rng(0x5eed0000ull + i);
    const float r1 = rng.uniform(), r2 = rng.uniform();
    const Vec3 a = std::abs(n.x()) > 0.5f ? Vec3(0, 1, 0) : Vec3(1, 0, 0);
    const Vec3 t = n.cross(a).normalized(), bt = n.cross(t);
    const float phi = 2.0f * std::numbers::pi_v<float> * r1, r = std::sqrt(r2);
    const Vec3 d = r * std::cos(phi) * t + r * std::sin(phi) * bt + std::sqrt(std::max(0.0f, 1.0f - r2)) * n;
    const Vec3 o = primary[i].origin + hits[i].t * primary[i].direction + eps * n;
    rays.emplace_back(o, d);
  }
  return rays;
}

std::vector<Vec3> near_surface_queries(const TriangleMesh& m, std::size_t n, std::uint64_t seed) {
  std::vector<double> cdf(m.size());
  double total = 0;
  for (std::size_t i = 0; i < m.size(); ++i) {
    const auto& f = m.triangles[i];
    total += 0.5 * (m.vertices[f[1]] - m.vertices[f[0]]).cross(m.vertices[f[2]] - m.vertices[f[0]]).norm();
    cdf[i] = total;
  }
  const float spread = 0.01f * mesh_bounds(m).extent().norm();
  Rng rng(seed);
  std::vector<Vec3> q;
  q.reserve(n);
  for (std::size_t i = 0; i < n; ++i) {
    const double pick = rng.uniform() * total;
    const auto t = static_cast<std::size_t>(std::lower_bound(cdf.begin(), cdf.end(), pick) - cdf.begin());
    const auto& f = m.triangles[std::min(t, m.size() - 1)];
    float u = rng.uniform(), v = rng.uniform();
    if (u + v > 1) u = 1 - u, v = 1 - v;
    const Vec3 p = (1 - u - v) * m.vertices[f[0]] + u * m.vertices[f[1]] + v * m.vertices[f[2]];
    q.push_back(p +
                spread * rng.uniform() * Vec3(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1)).normalized());
  }
  return q;
}

std::vector<Vec3> far_queries(const TriangleMesh& m, std::size_t n, std::uint64_t seed) {
  const Box b = mesh_bounds(m);
  const Vec3 lo = b.center() - 0.5f * kFarBoxScale * b.extent();
  Rng rng(seed);
  std::vector<Vec3> q(n);
  for (auto& p : q) {
    const float x = rng.uniform(), y = rng.uniform(), z = rng.uniform();
    p = lo + kFarBoxScale * b.extent().cwiseProduct(Vec3(x, y, z));
  }
  return q;
}

bool agree_within(const std::string& what, const std::string& peer, const char* unit, std::size_t n, double allowed,
                  const std::function<std::string(std::size_t)>& differs) {
  std::size_t bad = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const std::string d = differs(i);
    if (!d.empty() && bad++ < 5)
      std::cerr << fmt::format("{} {} {} {}: {}\n", allowed > 0 ? "differs:" : "MISMATCH", what, unit, i, d);
  }
  const bool ok = static_cast<double>(bad) <= allowed * static_cast<double>(n);
  if (bad)
    std::cerr << fmt::format("{} {}: {} of {} {}s differ from {} (allowed: {:.3f} %)\n", ok ? "differs:" : "MISMATCH",
                             what, bad, n, unit, peer, 100.0 * allowed);
  return ok;
}

bool hits_agree(const std::string& scene, const std::string& peer, const std::vector<Hit>& ours,
                const std::vector<std::int32_t>& prim, const std::vector<float>& t, double allowed) {
  return agree_within(scene, peer, "ray", ours.size(), allowed, [&](std::size_t i) -> std::string {
    const bool same = (prim[i] < 0) == (ours[i].prim < 0) &&
                      (prim[i] < 0 || std::abs(t[i] - ours[i].t) <= 1e-4f * std::max(1.0f, ours[i].t));
    if (same) return {};
    return fmt::format("trailbvh prim {} t {} / {} prim {} t {}", ours[i].prim, ours[i].t, peer, prim[i], t[i]);
  });
}

double median_seconds(int repeats, const std::function<void()>& f) {
  std::vector<double> t;
  for (int i = 0; i < std::max(1, repeats); ++i) {
    const auto a = std::chrono::steady_clock::now();
    f();
    t.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - a).count());
  }
  std::sort(t.begin(), t.end());
  return t[t.size() / 2];
}

std::vector<double> throughputs(const Options& o, std::size_t n, int threads,
                                const std::vector<std::function<void(std::size_t)>>& runs) {
  std::vector<std::vector<double>> seconds(runs.size());
  auto run_all = [&](std::size_t r) {
    parallel_for(n, threads, [&](std::size_t b, std::size_t e, int) {
      for (std::size_t i = b; i < e; ++i) runs[r](i);
    });
  };
  for (int round = 0; round < std::max(1, o.repeats); ++round)
    for (std::size_t r = 0; r < runs.size(); ++r) {
      // Untimed first, unless there is only one run: the run before was another library's, whose
      // index pushed this one out of the caches. A user querying one index finds it warm.
      if (runs.size() > 1) run_all(r);
      const auto a = std::chrono::steady_clock::now();
      run_all(r);
      seconds[r].push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - a).count());
    }
  std::vector<double> rates;
  for (auto& t : seconds) {
    std::sort(t.begin(), t.end());
    rates.push_back(static_cast<double>(n) / std::max(t[t.size() / 2], 1e-12));
  }
  return rates;
}

double throughput(const Options& o, std::size_t n, int threads, const std::function<void(std::size_t)>& per_item) {
  return throughputs(o, n, threads, {per_item})[0];
}

float radius_for_30(const PointBvh& bvh, const std::vector<Vec3>& queries) {
  std::vector<float> d30;
  for (std::size_t i = 0; i < std::min<std::size_t>(queries.size(), 1000); ++i)
    d30.push_back(bvh.knn(queries[i], 30).back().distance());
  std::nth_element(d30.begin(), d30.begin() + static_cast<std::ptrdiff_t>(d30.size() / 2), d30.end());
  return d30[d30.size() / 2];
}

std::string Table::markdown() const {
  std::string s = "### " + title + "\n\n|";
  for (const auto& h : header) s += " " + h + " |";
  s += "\n|";
  for (std::size_t i = 0; i < header.size(); ++i) s += i == 0 ? "---|" : "---:|";
  s += "\n";
  for (const auto& r : rows) {
    s += "|";
    for (const auto& c : r) s += " " + c + " |";
    s += "\n";
  }
  if (!note.empty()) s += "\n" + note + "\n";
  return s + "\n";
}

void Table::write_csv(const std::filesystem::path& dir) const {
  std::ofstream out(dir / (name + ".csv"));
  if (!out) throw IoError("cannot write " + (dir / (name + ".csv")).string());
  for (std::size_t i = 0; i < header.size(); ++i) out << (i ? "," : "") << header[i];
  out << "\n";
  for (const auto& r : rows) {
    for (std::size_t i = 0; i < r.size(); ++i) {
      std::string c = r[i];
      c.erase(std::remove(c.begin(), c.end(), ','), c.end());
      out << (i ? "," : "") << c;
    }
    out << "\n";
  }
}

std::string fmt_num(double v, int digits) { return fmt::format("{:.{}f}", v, digits); }

void progress(const std::string& what) { std::cerr << "[trailbench] " << what << std::endl; }

}  // namespace trailbvh::bench
