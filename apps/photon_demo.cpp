// photon_demo: photon density estimation on trailbvh, the README's main job.
#include <fmt/format.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <cstdio>
#include <iostream>
#include <mutex>
#include <sstream>

#include "appkit.hpp"
#include "photon/photon.hpp"
#include "trailbvh/error.hpp"
#include "trailbvh/io/mesh_io.hpp"
#include "trailbvh/parallel.hpp"

namespace tb = trailbvh;
namespace ph = trailbvh::photon;

namespace {

// A progress bar on stderr: redrawn in place on a terminal, a line every 25 % otherwise.
class ProgressBar {
 public:
  void operator()(const char* phase, std::size_t done, std::size_t total) {
    std::lock_guard lock(mutex_);
    const int pct = total ? static_cast<int>(100 * done / total) : 100;
    if (phase != phase_) {
      phase_ = phase;
      last_ = -1;
    }
    if (tty_) {
      if (pct == last_) return;
      const int filled = pct / 4;
      std::fprintf(stderr, "\r%-8s [%s%s] %3d%%", phase, std::string(static_cast<std::size_t>(filled), '#').c_str(),
                   std::string(static_cast<std::size_t>(25 - filled), '.').c_str(), pct);
      if (done >= total) std::fprintf(stderr, "\n");
    } else {
      if (pct / 25 == last_ / 25 && last_ >= 0) return;
      std::fprintf(stderr, "%s: %d%%\n", phase, pct);
    }
    last_ = pct;
  }

 private:
  std::mutex mutex_;
  std::string phase_;
  int last_ = -1;
  bool tty_ = isatty(fileno(stderr)) != 0;
};

tb::Vec3 parse_vec3(const std::string& s, const char* what) {
  std::stringstream in(s);
  tb::Vec3 v;
  char c1 = 0, c2 = 0;
  if (!(in >> v.x() >> c1 >> v.y() >> c2 >> v.z()) || c1 != ',' || c2 != ',' || !v.allFinite())
    throw tb::InvalidInput(std::string(what) + " must be X,Y,Z (got '" + s + "')");
  return v;
}

void print_query(const char* name, const ph::QueryReport& q) {
  fmt::print("  {:<12} {:>11} queries  {:>7.2f} nodes/query  overvisit {:>5.3f}  restarts/query {:>6.3f}\n", name,
             q.stats.queries, q.stats.queries ? double(q.stats.nodes_visited) / double(q.stats.queries) : 0.0,
             q.overvisit(), q.restarts_per_query());
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"photon_demo: photon density estimation with restart-trail traversal"};
  std::string scene_name = "cornell", light = "", out = "photon.png", traversal = tb::to_string(tb::kDefaultTraversal);
  long long photons = 1000000, k = 100;
  float light_power = 50.0f;
  ph::Options o;
  app.add_option("--scene", scene_name, "cornell, or a mesh file (OBJ, PLY, OFF, STL)")->capture_default_str();
  app.add_option("--light", light, "point light X,Y,Z for a mesh file (default: above the mesh)");
  app.add_option("--light-power", light_power, "flux of that point light")->capture_default_str();
  app.add_option("--photons", photons, "photons emitted")->capture_default_str();
  app.add_option("-k", k, "photons per density estimate")->capture_default_str();
  app.add_option("--width", o.width, "image width")->capture_default_str();
  app.add_option("--height", o.height, "image height")->capture_default_str();
  app.add_option("--light-samples", o.light_samples, "shadow rays per pixel")->capture_default_str();
  app.add_option("--traversal", traversal,
                 "stack, short1 ... short8, trail, trail2 or best; every one gives the same picture")
      ->capture_default_str();
  app.add_option("--arity", o.arity, "children per node: 2, 4 or 8")->capture_default_str();
  app.add_option("--threads", o.threads, "worker threads (0: all cores)")->capture_default_str();
  app.add_option("--interleave", o.interleave,
                 "queries in flight per thread in every batch (1 to 64; 0: automatic); the same picture")
      ->capture_default_str();
  app.add_option("--seed", o.seed, "random seed")->capture_default_str();
  app.add_option("--exposure", o.exposure, "scale before tone mapping")->capture_default_str();
  app.add_option("--out", out, "output PNG")->capture_default_str();
  try {
    app.parse(argc, argv);
    if (photons < 0) throw tb::InvalidInput("--photons must be >= 0 (got " + std::to_string(photons) + ")");
    if (k <= 0) throw tb::InvalidInput("-k must be >= 1 (got " + std::to_string(k) + ")");
    o.photons = static_cast<std::size_t>(photons);
    o.k = static_cast<std::size_t>(k);
    o.traversal = tb::parse_traversal(traversal);
    o.validate();
    ph::Scene scene;
    if (scene_name == "cornell") {
      scene = ph::cornell_box();
    } else {
      tb::TriangleMesh mesh = tb::io::load_mesh(scene_name);
      tb::Box b;
      for (const auto& v : mesh.vertices) b.extend(v);
      const tb::Vec3 pos = light.empty() ? tb::Vec3(b.center() + tb::Vec3(0, 0.6f * b.extent().y() + 1e-3f, 0))
                                         : parse_vec3(light, "--light");
      scene = ph::mesh_scene(std::move(mesh), pos, light_power);
    }
    fmt::print("photon_demo: {} triangles, {} photons, k = {}, {}x{}, traversal {}, arity {}, {} threads\n",
               scene.mesh.size(), o.photons, o.k, o.width, o.height, tb::to_string(o.traversal), o.arity,
               tb::resolve_threads(o.threads));
    ProgressBar bar;
    ph::Report r;
    const ph::Image img = ph::render(scene, o, r, std::ref(bar));
    tb::app::write_png(out, img.width, img.height, img.rgb);
    fmt::print(
        "phases: build {:.3f} s, photon tracing {:.3f} s ({} photons stored), photon map {:.3f} s, "
        "density estimation and render {:.3f} s, total {:.3f} s\n",
        r.build_seconds, r.trace_seconds, r.photons_stored, r.photon_build_seconds, r.render_seconds, r.total_seconds);
    fmt::print(
        "traversal '{}' ({} bytes of traversal state per query; overvisit = nodes visited / full "
        "stack's, on every 16th query):\n",
        tb::to_string(o.traversal), r.state_bytes);
    print_query("closest hit", r.closest_hit);
    print_query("any hit", r.any_hit);
    print_query("kNN", r.knn);
    fmt::print("picture: {}\n", std::filesystem::absolute(out).string());
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const std::exception& e) {
    std::cerr << "photon_demo: error: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
