#include "trailbvh/scene/procedural.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "trailbvh/random.hpp"

namespace trailbvh::scene {

void append(TriangleMesh& dst, const TriangleMesh& src) {
  const auto base = static_cast<std::uint32_t>(dst.vertices.size());
  dst.vertices.insert(dst.vertices.end(), src.vertices.begin(), src.vertices.end());
  for (auto t : src.triangles) dst.triangles.push_back({t[0] + base, t[1] + base, t[2] + base});
}

TriangleMesh box(const Vec3& lo, const Vec3& hi) {
  TriangleMesh m;
  for (int i = 0; i < 8; ++i)
    m.vertices.emplace_back(i & 1 ? hi.x() : lo.x(), i & 2 ? hi.y() : lo.y(), i & 4 ? hi.z() : lo.z());
  // Two triangles per face, counter-clockwise seen from outside.
  const std::uint32_t q[6][4] = {{0, 4, 6, 2}, {1, 3, 7, 5}, {0, 1, 5, 4}, {2, 6, 7, 3}, {0, 2, 3, 1}, {4, 5, 7, 6}};
  for (const auto& f : q) {
    m.triangles.push_back({f[0], f[1], f[2]});
    m.triangles.push_back({f[0], f[2], f[3]});
  }
  return m;
}

TriangleMesh sphere(const Vec3& center, float radius, int rings, int segments) {
  TriangleMesh m;
  const float pi = std::numbers::pi_v<float>;
  m.vertices.push_back(center + Vec3(0, 0, radius));  // north pole
  for (int r = 1; r < rings; ++r) {
    const float th = pi * static_cast<float>(r) / static_cast<float>(rings);
    for (int s = 0; s < segments; ++s) {
      const float ph = 2.0f * pi * static_cast<float>(s) / static_cast<float>(segments);
      m.vertices.push_back(center +
                           radius * Vec3(std::sin(th) * std::cos(ph), std::sin(th) * std::sin(ph), std::cos(th)));
    }
  }
  m.vertices.push_back(center + Vec3(0, 0, -radius));  // south pole
  const auto ring = [&](int r, int s) { return static_cast<std::uint32_t>(1 + (r - 1) * segments + (s % segments)); };
  const auto south = static_cast<std::uint32_t>(m.vertices.size() - 1);
  for (int s = 0; s < segments; ++s) m.triangles.push_back({0, ring(1, s), ring(1, s + 1)});
  for (int r = 1; r + 1 < rings; ++r)
    for (int s = 0; s < segments; ++s) {
      m.triangles.push_back({ring(r, s), ring(r + 1, s), ring(r + 1, s + 1)});
      m.triangles.push_back({ring(r, s), ring(r + 1, s + 1), ring(r, s + 1)});
    }
  for (int s = 0; s < segments; ++s) m.triangles.push_back({ring(rings - 1, s), south, ring(rings - 1, s + 1)});
  return m;
}

TriangleMesh grid(int nx, int ny, const Vec3& origin, const Vec3& u, const Vec3& v) {
  TriangleMesh m;
  for (int j = 0; j <= ny; ++j)
    for (int i = 0; i <= nx; ++i)
      m.vertices.push_back(origin + u * (static_cast<float>(i) / static_cast<float>(nx)) +
                           v * (static_cast<float>(j) / static_cast<float>(ny)));
  const auto id = [&](int i, int j) { return static_cast<std::uint32_t>(j * (nx + 1) + i); };
  for (int j = 0; j < ny; ++j)
    for (int i = 0; i < nx; ++i) {
      m.triangles.push_back({id(i, j), id(i + 1, j), id(i + 1, j + 1)});
      m.triangles.push_back({id(i, j), id(i + 1, j + 1), id(i, j + 1)});
    }
  return m;
}

TriangleMesh random_triangles(std::size_t n, std::uint64_t seed, float size) {
  Rng rng(seed);
  TriangleMesh m;
  m.vertices.reserve(3 * n);
  m.triangles.reserve(n);
  for (std::size_t i = 0; i < n; ++i) {
    const Vec3 c(rng.uniform(), rng.uniform(), rng.uniform());
    const auto base = static_cast<std::uint32_t>(m.vertices.size());
    for (int k = 0; k < 3; ++k)
      m.vertices.push_back(c + size * Vec3(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1)));
    m.triangles.push_back({base, base + 1, base + 2});
  }
  return m;
}

TriangleMesh demo_scene() {
  TriangleMesh m;
  // Room: floor (y = -1), ceiling (y = 1), back wall (z = -1), left (x = -1), right (x = 1).
  append(m, grid(8, 8, Vec3(-1, -1, 1), Vec3(2, 0, 0), Vec3(0, 0, -2)));
  append(m, grid(8, 8, Vec3(-1, 1, -1), Vec3(2, 0, 0), Vec3(0, 0, 2)));
  append(m, grid(8, 8, Vec3(-1, -1, -1), Vec3(2, 0, 0), Vec3(0, 2, 0)));
  append(m, grid(8, 8, Vec3(-1, -1, 1), Vec3(0, 0, -2), Vec3(0, 2, 0)));
  append(m, grid(8, 8, Vec3(1, -1, -1), Vec3(0, 0, 2), Vec3(0, 2, 0)));
  append(m, box(Vec3(-0.7f, -1.0f, -0.6f), Vec3(-0.15f, 0.25f, -0.05f)));
  append(m, sphere(Vec3(0.45f, -0.55f, 0.2f), 0.45f, 48, 96));
  Rng rng(7);
  for (int i = 0; i < 60; ++i) {
    const Vec3 c(rng.uniform(-0.9f, 0.9f), -1.0f, rng.uniform(-0.9f, 0.9f));
    const float s = rng.uniform(0.02f, 0.06f);
    append(m, box(c + Vec3(-s, 0, -s), c + Vec3(s, 2 * s, s)));
  }
  return m;
}

const char* to_string(PointDistribution d) {
  switch (d) {
    case PointDistribution::uniform:
      return "uniform";
    case PointDistribution::clustered:
      return "clustered";
    case PointDistribution::planar:
      return "planar";
    case PointDistribution::collinear:
      return "collinear";
    case PointDistribution::duplicates:
      return "duplicates";
    case PointDistribution::far_from_origin:
      return "far_from_origin";
  }
  return "?";
}

std::vector<Vec3> points(PointDistribution d, std::size_t n, std::uint64_t seed) {
  Rng rng(seed);
  std::vector<Vec3> p;
  p.reserve(n);
  auto gauss = [&] {  // Box-Muller
    const float u1 = std::max(rng.uniform(), 1e-7f), u2 = rng.uniform();
    return std::sqrt(-2.0f * std::log(u1)) * std::cos(2.0f * std::numbers::pi_v<float> * u2);
  };
  switch (d) {
    case PointDistribution::uniform:
      for (std::size_t i = 0; i < n; ++i) p.emplace_back(rng.uniform(), rng.uniform(), rng.uniform());
      break;
    case PointDistribution::clustered: {
      std::vector<Vec3> centres(std::max<std::size_t>(1, n / 100));
      for (auto& c : centres) c = Vec3(rng.uniform(), rng.uniform(), rng.uniform());
      for (std::size_t i = 0; i < n; ++i) {
        const Vec3& c = centres[rng.below(centres.size())];
        p.push_back(c + 0.005f * Vec3(gauss(), gauss(), gauss()));
      }
      break;
    }
    case PointDistribution::planar:
      for (std::size_t i = 0; i < n; ++i) p.emplace_back(rng.uniform(), rng.uniform(), 0.5f);
      break;
    case PointDistribution::collinear:
      for (std::size_t i = 0; i < n; ++i) {
        const float t = rng.uniform();
        p.emplace_back(t, 0.5f * t + 0.25f, 1.0f - t);
      }
      break;
    case PointDistribution::duplicates: {
      std::vector<Vec3> base(std::max<std::size_t>(1, n / 20));
      for (auto& b : base) b = Vec3(rng.uniform(), rng.uniform(), rng.uniform());
      for (std::size_t i = 0; i < n; ++i) p.push_back(base[rng.below(base.size())]);
      break;
    }
    case PointDistribution::far_from_origin:
      for (std::size_t i = 0; i < n; ++i)
        p.emplace_back(1e6f + rng.uniform(), 1e6f + rng.uniform(), 1e6f + rng.uniform());
      break;
  }
  return p;
}

}  // namespace trailbvh::scene
