// trailbvh: the command-line tool. Subcommands: raycast, knn, radius, closest, render.
#include <fmt/format.h>

#include <CLI/CLI.hpp>
#include <cmath>
#include <limits>
#include <fstream>
#include <iostream>
#include <numbers>

#include "appkit.hpp"
#include "trailbvh/error.hpp"
#include "trailbvh/io/mesh_io.hpp"
#include "trailbvh/mesh_bvh.hpp"
#include "trailbvh/parallel.hpp"
#include "trailbvh/point_bvh.hpp"
#include "trailbvh/scene/camera.hpp"
#include "trailbvh/scene/procedural.hpp"

namespace tb = trailbvh;

namespace {

struct Common {
  std::string traversal = tb::to_string(tb::kDefaultTraversal);
  int arity = 0;  // 0: the index's default (8 for meshes, 4 for points)
  int threads = 0;
  int interleave = 0;  // 0: automatic
  bool quantize = false;
  std::string wide_collapse = "sah";
  float spatial_splits = 0.0f;  // meshes only
  std::string stats_json;

  // The build options: the index's defaults with --arity, --quantize, --wide-collapse,
  // --spatial-splits and --threads applied.
  [[nodiscard]] tb::BuildOptions build_options(tb::BuildOptions o) const {
    if (arity != 0) o.arity = arity;
    o.quantize = quantize;
    o.wide_collapse = wide_collapse == "greedy" ? tb::WideCollapse::greedy : tb::WideCollapse::sah;
    o.spatial_splits = spatial_splits;
    o.threads = threads;
    return o;
  }
  // The run options of a query (every options struct has these four fields).
  template <class Options>
  [[nodiscard]] Options run_options(tb::TraversalStats& stats, Options o = {}) const {
    o.traversal = tb::parse_traversal(traversal);
    o.stats = stats_json.empty() ? nullptr : &stats;
    o.threads = threads;
    o.interleave = interleave;
    return o;
  }
};

// The options every subcommand takes; a mesh's (`mesh`) also --spatial-splits.
void add_common(CLI::App* cmd, Common& c, bool mesh) {
  cmd->add_option("--traversal", c.traversal, "stack, short1 ... short8, trail, trail2 or best")->capture_default_str();
  cmd->add_option("--arity", c.arity, "children per node: 2, 4 or 8 (default: 8 for meshes, 4 for points)")
      ->check(CLI::IsMember({2, 4, 8}));
  cmd->add_flag("--quantize", c.quantize, "arity 4 or 8: child boxes as 8-bit planes (same answers, less memory)");
  cmd->add_option("--wide-collapse", c.wide_collapse,
                  "arity 4 or 8: how the wide tree is made from the binary one, sah (least cost) or greedy "
                  "(same answers)")
      ->check(CLI::IsMember({"sah", "greedy"}))
      ->capture_default_str();
  if (mesh)
    cmd->add_option("--spatial-splits", c.spatial_splits,
                    "split triangles across node planes: up to 1 + this many references a triangle (0: none; same "
                    "answers)")
        ->capture_default_str();
  cmd->add_option("--threads", c.threads, "worker threads (0: all cores)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  cmd->add_option("--interleave", c.interleave,
                  "queries in flight per thread in the batch (1 to 64; 0: automatic, by index size)")
      ->check(CLI::Range(0, tb::kMaxInterleave))
      ->capture_default_str();
  cmd->add_option("--stats-json", c.stats_json, "write traversal counters summed over all queries");
}

// The library accepts an empty mesh (every ray misses); a command given a file without a single
// triangle is almost surely given the wrong file, so it says so.
tb::TriangleMesh load_nonempty_mesh(const std::string& path) {
  tb::TriangleMesh mesh = tb::io::load_mesh(path);
  if (mesh.empty()) throw tb::IoError("mesh file '" + path + "' holds no triangles");
  return mesh;
}

void write_stats(const Common& c, const tb::TraversalStats& stats, double build_s, double query_s) {
  if (!c.stats_json.empty()) tb::app::write_text(c.stats_json, tb::app::stats_json(stats, build_s, query_s));
}

int run_raycast(const std::string& mesh_path, const std::string& rays_path, const std::string& out, const Common& c) {
  const tb::BuildOptions bo = c.build_options(tb::MeshBvh::default_build_options());
  tb::TraversalStats stats;
  const auto o = c.run_options<tb::RayOptions>(stats);
  const tb::TriangleMesh mesh = load_nonempty_mesh(mesh_path);
  const auto rays = tb::app::read_rays_csv(rays_path);
  tb::app::Timer build_timer;
  const tb::MeshBvh bvh(mesh, bo);
  const double build_s = build_timer.seconds();
  std::vector<tb::Hit> hits(rays.size());
  tb::app::Timer query_timer;
  bvh.intersect_batch(rays, hits, o);
  const double query_s = query_timer.seconds();

  std::string text = "ray,prim,t,u,v\n";
  for (std::size_t i = 0; i < hits.size(); ++i) {
    const auto& h = hits[i];
    if (h)
      text += fmt::format("{},{},{:.9g},{:.9g},{:.9g}\n", i, h.prim, h.t, h.u, h.v);
    else
      text += fmt::format("{},-1,,,\n", i);
  }
  tb::app::write_text(out, text);
  write_stats(c, stats, build_s, query_s);
  fmt::print("{} rays, {} hits, {} triangles; build {:.3f} s, queries {:.3f} s ({}, arity {})\n", rays.size(),
             std::count_if(hits.begin(), hits.end(), [](const tb::Hit& h) { return bool(h); }), mesh.size(), build_s,
             query_s, tb::to_string(o.traversal), bo.arity);
  return 0;
}

struct PointArgs {
  std::string points, queries, out;
  bool drop_non_finite = false;
};

// Rows query,rank,index,distance for every list.
// One CSV row per neighbour found (missing neighbours, index == size(), are left out).
void neighbor_rows(std::string& text, std::size_t q, std::span<const tb::Neighbor> list, std::size_t n) {
  std::size_t rank = 0;
  for (const auto& nb : list)
    if (nb.index < n) text += fmt::format("{},{},{},{:.9g}\n", q, rank++, nb.index, nb.distance());
}

// kNN (k > 0) or radius search (k = 0) of every query, written into caller-owned results: a
// Q x k table for kNN, compressed rows for radius search.
int run_point_query(const PointArgs& a, const Common& c, const char* what, std::size_t k,
                    const tb::KnnOptions& knn_options, float r, const tb::RadiusOptions& radius_options) {
  const tb::BuildOptions bo = c.build_options(tb::PointBvh::default_build_options());
  tb::TraversalStats stats;
  const auto ko = c.run_options<tb::KnnOptions>(stats, knn_options);
  const auto ro = c.run_options<tb::RadiusOptions>(stats, radius_options);
  const auto points = tb::app::read_points(a.points, a.drop_non_finite);
  if (points.empty()) throw tb::IoError("point file '" + a.points + "' holds no points");
  const auto queries = tb::app::read_points(a.queries, a.drop_non_finite);
  tb::app::Timer build_timer;
  const tb::PointBvh bvh(points, bo);
  const double build_s = build_timer.seconds();
  std::vector<tb::Neighbor> table;
  tb::NeighborLists lists;
  tb::app::Timer query_timer;
  if (k > 0) {
    table.resize(queries.size() * k);
    bvh.knn_batch(queries, k, table, ko);
  } else {
    bvh.radius_batch(queries, r, lists, ro);
  }
  const double query_s = query_timer.seconds();
  std::string text = "query,rank,index,distance\n";
  for (std::size_t q = 0; q < queries.size(); ++q)
    neighbor_rows(text, q, k > 0 ? std::span<const tb::Neighbor>(table).subspan(q * k, k) : lists[q], bvh.size());
  tb::app::write_text(a.out, text);
  write_stats(c, stats, build_s, query_s);
  fmt::print("{}: {} queries on {} points; build {:.3f} s, queries {:.3f} s ({}, arity {})\n", what, queries.size(),
             points.size(), build_s, query_s, tb::to_string(ko.traversal), bo.arity);
  return 0;
}

int run_closest(const std::string& mesh_path, const PointArgs& a, double max_distance, const Common& c) {
  const tb::BuildOptions bo = c.build_options(tb::MeshBvh::default_build_options());
  tb::TraversalStats stats;
  tb::ClosestPointOptions o = c.run_options<tb::ClosestPointOptions>(stats);
  o.max_distance = max_distance;
  const tb::TriangleMesh mesh = load_nonempty_mesh(mesh_path);
  const auto queries = tb::app::read_points(a.queries, a.drop_non_finite);
  tb::app::Timer build_timer;
  const tb::MeshBvh bvh(mesh, bo);
  const double build_s = build_timer.seconds();
  std::vector<tb::ClosestPoint> results(queries.size());
  tb::app::Timer query_timer;
  bvh.closest_point_batch(queries, results, o);
  const double query_s = query_timer.seconds();
  std::string text = "query,prim,distance,x,y,z,u,v\n";
  for (std::size_t q = 0; q < results.size(); ++q) {
    const auto& r = results[q];
    if (r)
      text += fmt::format("{},{},{:.9g},{:.9g},{:.9g},{:.9g},{:.9g},{:.9g}\n", q, r.prim, r.distance(), r.point.x(),
                          r.point.y(), r.point.z(), r.u, r.v);
    else
      text += fmt::format("{},-1,,,,,,\n", q);
  }
  tb::app::write_text(a.out, text);
  write_stats(c, stats, build_s, query_s);
  fmt::print("closest: {} queries on {} triangles; build {:.3f} s, queries {:.3f} s ({})\n", queries.size(),
             mesh.size(), build_s, query_s, tb::to_string(o.traversal));
  return 0;
}

// A ray-cast picture: Lambert shading from a point light with shadow rays, plus a little ambient.
int run_render(const std::string& mesh_path, int width, int height, const std::string& out, const Common& c) {
  if (width <= 0 || height <= 0) throw tb::InvalidInput("--width and --height must be positive");
  const tb::BuildOptions bo = c.build_options(tb::MeshBvh::default_build_options());
  const tb::Traversal traversal = tb::parse_traversal(c.traversal);
  const tb::TriangleMesh mesh = mesh_path.empty() ? tb::scene::demo_scene() : tb::io::load_mesh(mesh_path);
  tb::app::Timer build_timer;
  const tb::MeshBvh bvh(mesh, bo);
  const double build_s = build_timer.seconds();

  tb::Vec3 eye(0.0f, 0.0f, 3.7f), target(0.0f, 0.0f, 0.0f), light(0.0f, 0.9f, 0.4f);
  if (!mesh_path.empty() && !bvh.bvh().empty()) {
    const tb::Box b = bvh.bvh().nodes[0].box();
    target = b.center();
    const float r = 0.5f * b.extent().norm();
    eye = target + tb::Vec3(0.3f, 0.25f, 1.0f).normalized() * (r * 2.6f);
    light = target + tb::Vec3(0.2f, 1.0f, 0.6f).normalized() * (r * 1.5f);
  }
  const tb::scene::PinholeCamera camera(eye, target, 40.0f, width, height);

  // Two waves of batch calls: every primary ray, then the shadow ray of every lit hit.
  const std::size_t pixels = static_cast<std::size_t>(width) * static_cast<std::size_t>(height);
  std::vector<tb::Ray> rays;
  rays.reserve(pixels);
  for (std::size_t p = 0; p < pixels; ++p)
    rays.push_back(camera.ray(static_cast<int>(p % static_cast<std::size_t>(width)),
                              static_cast<int>(p / static_cast<std::size_t>(width))));
  tb::TraversalStats stats;
  const auto ro = c.run_options<tb::RayOptions>(stats);
  tb::app::Timer query_timer;
  std::vector<tb::Hit> hits(pixels);
  bvh.intersect_batch(rays, hits, ro);
  double query_s = query_timer.seconds();
  struct Lit {
    tb::Vec3 n, albedo;
    float direct = 0.0f, dist = 0.0f;
  };
  std::vector<Lit> lit(pixels);
  std::vector<tb::Ray> shadows;
  std::vector<std::size_t> shadow_of;
  for (std::size_t p = 0; p < pixels; ++p) {
    const tb::Hit& h = hits[p];
    if (!h) continue;
    const auto& f = mesh.triangles[static_cast<std::size_t>(h.prim)];
    const tb::Vec3 &a = mesh.vertices[f[0]], &bv = mesh.vertices[f[1]], &cv = mesh.vertices[f[2]];
    tb::Vec3 n = (bv - a).cross(cv - a).normalized();
    if (n.dot(rays[p].direction) > 0) n = -n;
    const tb::Vec3 pos = rays[p].origin + h.t * rays[p].direction;
    const tb::Vec3 to_light = light - pos;
    const float dist = to_light.norm();
    const tb::Vec3 l = to_light / dist;
    // Albedo by orientation: warm walls one way, cool the other, so the picture reads.
    lit[p] = Lit{n, 0.55f * tb::Vec3(0.9f, 0.85f, 0.8f) + 0.35f * n.cwiseAbs(), std::max(0.0f, n.dot(l)), dist};
    if (lit[p].direct > 0.0f) {
      shadows.emplace_back(pos + 1e-4f * n, l, 0.0f, dist * 0.999f);
      shadow_of.push_back(p);
    }
  }
  std::vector<std::uint8_t> blocked(shadows.size());
  query_timer = tb::app::Timer();
  bvh.occluded_batch(shadows, blocked, ro);
  query_s += query_timer.seconds();
  for (std::size_t j = 0; j < shadows.size(); ++j)
    if (blocked[j]) lit[shadow_of[j]].direct = 0.0f;
  std::vector<std::uint8_t> rgb(pixels * 3);
  for (std::size_t p = 0; p < pixels; ++p) {
    tb::Vec3 color(0.05f, 0.06f, 0.08f);
    if (hits[p]) {
      const Lit& q = lit[p];
      color = q.albedo * (0.12f + 0.95f * q.direct / (1.0f + 0.15f * q.dist * q.dist));
    }
    for (int k = 0; k < 3; ++k) {
      const float g = std::pow(std::clamp(color[k], 0.0f, 1.0f), 1.0f / 2.2f);
      rgb[p * 3 + static_cast<std::size_t>(k)] = static_cast<std::uint8_t>(std::lround(g * 255.0f));
    }
  }
  tb::app::write_png(out, width, height, rgb);
  write_stats(c, stats, build_s, query_s);
  fmt::print(
      "rendered {}x{} of {} triangles with '{}' traversal: build {:.3f} s, rays {:.3f} s, "
      "{:.2f} nodes and {:.3f} restarts per ray\n",
      width, height, mesh.size(), tb::to_string(traversal), build_s, query_s,
      double(stats.nodes_visited) / double(std::max<std::uint64_t>(stats.queries, 1)),
      double(stats.restarts) / double(std::max<std::uint64_t>(stats.queries, 1)));
  fmt::print("picture: {}\n", std::filesystem::absolute(out).string());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"trailbvh: BVH spatial queries with restart-trail traversal"};
  app.require_subcommand(1);

  Common rc;
  std::string mesh, rays, out;
  auto* raycast = app.add_subcommand("raycast", "closest hit of every ray in a CSV file on a mesh");
  raycast->add_option("--mesh", mesh, "mesh file (OBJ, PLY, OFF, STL)")->required();
  raycast->add_option("--rays", rays, "rays CSV: ox,oy,oz,dx,dy,dz[,tmin,tmax]")->required();
  raycast->add_option("--out", out, "output CSV: ray,prim,t,u,v")->required();
  add_common(raycast, rc, true);

  Common kc;
  PointArgs ka;
  long long k = 0;
  float knn_max_radius = std::numeric_limits<float>::infinity();
  auto* knn = app.add_subcommand("knn", "k nearest points of every query point");
  knn->add_option("--points", ka.points, "point file (XYZ, PLY, PCD)")->required();
  knn->add_option("--queries", ka.queries, "query points (same formats)")->required();
  knn->add_option("-k", k, "neighbours per query (k > number of points returns them all)")->required();
  knn->add_option("--max-radius", knn_max_radius, "only neighbours within this distance");
  knn->add_option("--out", ka.out, "output CSV: query,rank,index,distance")->required();
  knn->add_flag("--drop-nonfinite", ka.drop_non_finite, "drop NaN/inf points (organized PCD) instead of failing");
  add_common(knn, kc, false);

  Common rdc;
  PointArgs ra;
  float r = -1.0f;
  long long max_count = 0;
  auto* radius = app.add_subcommand("radius", "every point within r of every query point");
  radius->add_option("--points", ra.points, "point file (XYZ, PLY, PCD)")->required();
  radius->add_option("--queries", ra.queries, "query points (same formats)")->required();
  radius->add_option("-r", r, "radius (Euclidean, inclusive)")->required();
  radius->add_option("--max-count", max_count, "at most this many per query, the nearest ones");
  radius->add_option("--out", ra.out, "output CSV: query,rank,index,distance")->required();
  radius->add_flag("--drop-nonfinite", ra.drop_non_finite, "drop NaN/inf points (organized PCD) instead of failing");
  add_common(radius, rdc, false);

  Common cc;
  PointArgs ca;
  std::string cmesh;
  double max_distance = std::numeric_limits<double>::infinity();
  auto* closest = app.add_subcommand("closest", "closest point of a mesh to every query point");
  closest->add_option("--mesh", cmesh, "mesh file (OBJ, PLY, OFF, STL)")->required();
  closest->add_option("--queries", ca.queries, "query points (XYZ, PLY, PCD)")->required();
  closest->add_option("--max-distance", max_distance, "only points within this distance");
  closest->add_option("--out", ca.out, "output CSV: query,prim,distance,x,y,z,u,v")->required();
  add_common(closest, cc, true);

  Common rr;
  std::string rmesh, rout = "trailbvh.png";
  int width = 640, height = 480;
  auto* render = app.add_subcommand("render", "ray-cast picture of the built-in scene or a mesh, as PNG");
  render->add_option("--mesh", rmesh, "mesh file (default: the built-in scene)");
  render->add_option("--width", width, "image width")->capture_default_str();
  render->add_option("--height", height, "image height")->capture_default_str();
  render->add_option("--out", rout, "output PNG")->capture_default_str();
  add_common(render, rr, true);

  try {
    app.parse(argc, argv);
    if (*raycast) return run_raycast(mesh, rays, out, rc);
    if (*knn) {
      if (k <= 0) throw tb::InvalidInput("-k must be >= 1 (got " + std::to_string(k) + ")");
      tb::KnnOptions o;
      o.max_radius = knn_max_radius;
      return run_point_query(ka, kc, "knn", static_cast<std::size_t>(k), o, 0.0f, {});
    }
    if (*radius) {
      if (max_count < 0) throw tb::InvalidInput("--max-count must be >= 0");
      tb::RadiusOptions o;
      o.max_count = static_cast<std::size_t>(max_count);
      return run_point_query(ra, rdc, "radius", 0, {}, r, o);
    }
    if (*closest) return run_closest(cmesh, ca, max_distance, cc);
    if (*render) return run_render(rmesh, width, height, rout, rr);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const std::exception& e) {
    std::cerr << "trailbvh: error: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
