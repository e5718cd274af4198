// trailbench: what restart trails cost and save, and how trailbvh compares with its peers.
//   1. the paper's overvisit table: primary and diffuse secondary rays on the public scenes, for
//      every traversal and arity;
//   2. the same for point queries: closest point on those meshes, kNN on point sets;
//   3. speed side by side with the peers built in (see peers.hpp);
//   4. interleaved batches: throughput against the queries in flight per thread, and against the peers.
// Writes results.md, one CSV per table and PNG plots (with gnuplot) into --out.
#include <fmt/format.h>
#include <sys/utsname.h>

#include <CLI/CLI.hpp>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <algorithm>
#include <map>
#include <span>
#include <type_traits>
#include <utility>

#include "bench.hpp"
#include "peers.hpp"
#include "trailbvh/error.hpp"
#include "trailbvh/io/point_io.hpp"
#include "trailbvh/parallel.hpp"
#include "trailbvh/point_bvh.hpp"
#include "trailbvh/random.hpp"
#include "trailbvh/scene/procedural.hpp"
#include "trailbvh/traversal/policies.hpp"
#include "trailbvh/traversal/stats.hpp"

namespace tb = trailbvh;
using namespace trailbvh::bench;

namespace {

const tb::Traversal kRayTraversals[] = {tb::Traversal::stack,  tb::Traversal::short1, tb::Traversal::short2,
                                        tb::Traversal::short3, tb::Traversal::short4, tb::Traversal::short5,
                                        tb::Traversal::short6, tb::Traversal::short7, tb::Traversal::short8,
                                        tb::Traversal::trail,  tb::Traversal::trail2};
const tb::Traversal kPointTraversals[] = {tb::Traversal::stack,  tb::Traversal::short1, tb::Traversal::short3,
                                          tb::Traversal::short8, tb::Traversal::trail,  tb::Traversal::trail2};

int short_size(tb::Traversal t) {
  if (t == tb::Traversal::trail || t == tb::Traversal::trail2) return 0;
  return static_cast<int>(t);  // short1 .. short8
}

struct Counted {
  tb::TraversalStats stats;
  tb::TraversalStats full;  // the full stack on the same queries
};

void add_row(Table& table, std::vector<std::string> head, const std::string& traversal, std::size_t state_bytes,
             int arity, const tb::TraversalStats& s, const tb::TraversalStats& full) {
  const double q = static_cast<double>(std::max<std::uint64_t>(s.queries, 1));
  head.insert(head.end(),
              {std::to_string(arity), traversal, fmt_num(static_cast<double>(s.nodes_visited) / q, 2),
               fmt_num(static_cast<double>(s.nodes_visited) /
                       static_cast<double>(std::max<std::uint64_t>(full.nodes_visited, 1))),
               fmt_num(static_cast<double>(s.box_tests) / q, 2), fmt_num(static_cast<double>(s.prim_tests) / q, 2),
               fmt_num(static_cast<double>(s.restarts) / q), std::to_string(state_bytes)});
  table.add(std::move(head));
}
void add_row(Table& table, std::vector<std::string> head, tb::Traversal t, int arity, const tb::TraversalStats& s,
             const tb::TraversalStats& full) {
  add_row(table, std::move(head), tb::to_string(t), tb::traversal_state_bytes(t, arity), arity, s, full);
}

// The library's short stacks on a binary tree keep the recorded path and a key per level
// (ShortStackTrail); the paper's short stacks have neither. For a binary tree the overvisit tables
// add the paper's form too: a row "shortN (paper)" for each short stack among `traversals`, with
// TrailPolicy<2, N> counted query by query, run(policy, observer, i) running query i of n.
template <class Run>
void add_paper_rows(Table& table, const std::vector<std::string>& head, std::span<const tb::Traversal> traversals,
                    std::size_t n, const tb::TraversalStats& full, Run&& run) {
  for (tb::Traversal tr : traversals) {
    const int size = short_size(tr);
    if (size == 0) continue;
    auto row = [&]<class P>(std::type_identity<P>) {
      tb::Stats st;
      for (std::size_t i = 0; i < n; ++i) {
        P p;
        run(p, st, i);
      }
      st.s.queries = n;
      add_row(table, head, tb::to_string(tr) + " (paper)", P::state_bytes(), 2, st.s, full);
    };
    [&]<int... I>(std::integer_sequence<int, I...>) {
      ((size == I + 1 ? (row(std::type_identity<tb::TrailPolicy<2, I + 1>>{}), 0) : 0), ...);
    }
    (std::make_integer_sequence<int, 8>{});
  }
}

const std::vector<std::string> kCountHeader = {"arity",           "traversal",        "nodes/query",    "overvisit",
                                               "box tests/query", "prim tests/query", "restarts/query", "state bytes"};

std::vector<std::string> with(std::vector<std::string> a, const std::vector<std::string>& b) {
  a.insert(a.end(), b.begin(), b.end());
  return a;
}

// ---- 1: rays --------------------------------------------------------------------------------
Table ray_overvisit(const Options& o, const std::vector<MeshScene>& scenes) {
  Table t{
      "Overvisit of ray casting (the paper's table)", "rays_overvisit", with({"scene", "rays"}, kCountHeader), {}, ""};
  for (const auto& s : scenes) {
    const auto primary = primary_rays(s, o.width, o.height);
    for (int arity : {2, 4, 8}) {
      tb::BuildOptions b;
      b.arity = arity;
      progress(fmt::format("{}: building arity {}", s.name, arity));
      const tb::MeshBvh bvh(s.mesh, b);
      std::vector<tb::Hit> hits(primary.size());
      bvh.intersect_batch(primary, hits, {.traversal = tb::Traversal::stack, .threads = o.threads});
      const auto secondary = secondary_rays(s, primary, hits, o.secondary_stride);
      for (const auto& [kind, rays] : {std::pair{"primary", &primary}, std::pair{"secondary", &secondary}}) {
        hits.resize(rays->size());
        tb::TraversalStats full;
        bvh.intersect_batch(*rays, hits, {.traversal = tb::Traversal::stack, .stats = &full, .threads = o.threads});
        for (tb::Traversal tr : kRayTraversals) {
          progress(fmt::format("{}: {} rays, arity {}, {}", s.name, kind, arity, tb::to_string(tr)));
          tb::TraversalStats st;
          bvh.intersect_batch(*rays, hits, {.traversal = tr, .stats = &st, .threads = o.threads});
          add_row(t, {s.name, kind}, tr, arity, st, full);
        }
        if (arity == 2)
          add_paper_rows(t, {s.name, kind}, kRayTraversals, rays->size(), full,
                         [&](auto& p, tb::Stats& st, std::size_t i) { (void)bvh.intersect((*rays)[i], p, st); });
      }
    }
  }
  t.note = fmt::format(
      "{}x{} primary rays per scene (pinhole, 60 degrees vertical; cameras in "
      "apps/bench/bench.cpp); one diffuse (cosine) secondary ray from every {}th primary hit. "
      "Overvisit = nodes visited / nodes visited by the full stack, same rays. Counts are exact.",
      o.width, o.height, o.secondary_stride);
  return t;
}

// ---- 2: point queries ----------------------------------------------------------------------------
std::vector<PointSet> point_sets(const Options& o) {
  std::vector<PointSet> sets;
  const std::size_t n = o.points, nq = o.queries;
  // Queries from the points' own distribution: for the clusters, the last nq of one draw of
  // n + nq points (so from the same centres). Uniform queries over clustered points (until now)
  // fall mostly in empty space, far from every cluster, which no kNN user asks for.
  for (auto d : {tb::scene::PointDistribution::uniform, tb::scene::PointDistribution::clustered}) {
    PointSet s{std::string(tb::scene::to_string(d)) + "_" + std::to_string(n), {}, {}};
    if (d == tb::scene::PointDistribution::uniform) {
      s.points = tb::scene::points(d, n, 1);
      s.queries = tb::scene::points(d, nq, 2);
    } else {
      auto all = tb::scene::points(d, n + nq, 1);
      s.queries.assign(all.begin() + static_cast<std::ptrdiff_t>(n), all.end());
      all.resize(n);
      s.points = std::move(all);
    }
    sets.push_back(std::move(s));
  }
  // A real scan: airborne LiDAR terrain, moved to its box's corner in double (UTM coordinates in
  // float lose the metres otherwise).
  const auto scan = o.data / "pointclouds/pcl_isprs_terrain/CSite1_red1-utm.pcd";
  if (std::filesystem::exists(scan)) {
    progress("loading " + scan.string());
    auto pts = tb::io::load_points(scan);
    tb::Vec3 lo = tb::Vec3::Constant(std::numeric_limits<float>::infinity());
    for (const auto& p : pts) lo = lo.cwiseMin(p);
    for (auto& p : pts) p = (p.cast<double>() - lo.cast<double>()).cast<float>();
    PointSet s{"isprs_csite1_scan", std::move(pts), {}};
    tb::Rng rng(3);
    for (std::size_t i = 0; i < nq; ++i)
      s.queries.push_back(s.points[rng.below(s.points.size())] +
                          tb::Vec3(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1)));
    sets.push_back(std::move(s));
  }
  return sets;
}

Table point_overvisit(const Options& o, const std::vector<MeshScene>& scenes, const std::vector<PointSet>& sets) {
  Table t{"Overvisit of point queries (closest point, kNN)",
          "points_overvisit",
          with({"data", "query"}, kCountHeader),
          {},
          ""};
  const std::size_t nq = o.quick ? 2000 : 20000;
  for (const auto& s : scenes) {
    const auto qs = near_surface_queries(s.mesh, nq, 7);
    for (int arity : {2, 4, 8}) {
      tb::BuildOptions b;
      b.arity = arity;
      const tb::MeshBvh bvh(s.mesh, b);
      std::vector<tb::ClosestPoint> out(qs.size());
      tb::TraversalStats full;
      tb::ClosestPointOptions fo;
      fo.traversal = tb::Traversal::stack;
      fo.stats = &full;
      fo.threads = o.threads;
      bvh.closest_point_batch(qs, out, fo);
      for (tb::Traversal tr : kPointTraversals) {
        progress(fmt::format("{}: closest point, arity {}, {}", s.name, arity, tb::to_string(tr)));
        tb::TraversalStats st;
        tb::ClosestPointOptions co;
        co.traversal = tr;
        co.stats = &st;
        co.threads = o.threads;
        bvh.closest_point_batch(qs, out, co);
        add_row(t, {s.name, "closest point"}, tr, arity, st, full);
      }
      if (arity == 2)
        add_paper_rows(t, {s.name, "closest point"}, kPointTraversals, qs.size(), full,
                       [&](auto& p, tb::Stats& st, std::size_t i) { (void)bvh.closest_point(qs[i], {}, p, st); });
    }
  }
  for (const auto& set : sets) {
    const std::vector<tb::Vec3> qs(set.queries.begin(),
                                   set.queries.begin() + static_cast<std::ptrdiff_t>(std::min(nq, set.queries.size())));
    for (int arity : {2, 4, 8}) {
      tb::BuildOptions b = tb::PointBvh::default_build_options();
      b.arity = arity;
      progress(fmt::format("{}: building arity {}", set.name, arity));
      const tb::PointBvh bvh(set.points, b);
      std::vector<tb::Neighbor> table;
      for (std::size_t k : {1u, 10u, 50u, 100u}) {
        table.resize(qs.size() * k);
        tb::TraversalStats full;
        tb::KnnOptions fo;
        fo.traversal = tb::Traversal::stack;
        fo.stats = &full;
        fo.threads = o.threads;
        bvh.knn_batch(qs, k, table, fo);
        for (tb::Traversal tr : kPointTraversals) {
          progress(fmt::format("{}: kNN k={}, arity {}, {}", set.name, k, arity, tb::to_string(tr)));
          tb::TraversalStats st;
          tb::KnnOptions ko;
          ko.traversal = tr;
          ko.stats = &st;
          ko.threads = o.threads;
          bvh.knn_batch(qs, k, table, ko);
          add_row(t, {set.name, "kNN k=" + std::to_string(k)}, tr, arity, st, full);
        }
        if (arity == 2) {
          std::vector<tb::Neighbor> nn(k);
          add_paper_rows(t, {set.name, "kNN k=" + std::to_string(k)}, kPointTraversals, qs.size(), full,
                         [&](auto& p, tb::Stats& st, std::size_t i) { (void)bvh.knn(qs[i], k, nn, {}, p, st); });
        }
      }
    }
  }
  t.note = fmt::format(
      "{} queries per row: closest point to points near the surface (within 1 % of the box "
      "diagonal); kNN from the points' own distribution (uniform: the unit cube; clustered: the "
      "same clusters; scan: near scan points). Point trees: filled leaves of up to {} points; "
      "meshes: leaves of up to {} triangles. State "
      "bytes: what a query keeps for traversal (the full stack's reserved array, or trail "
      "registers plus the short stack).",
      nq, tb::PointBvh::default_build_options().max_leaf_size, tb::BuildOptions{}.max_leaf_size);
  return t;
}

// ---- the report --------------------------------------------------------------------------------
std::string machine() {
  std::string cpu = "unknown CPU";
  std::ifstream info("/proc/cpuinfo");
  std::string line;
  while (std::getline(info, line))
    if (line.rfind("model name", 0) == 0) {
      cpu = line.substr(line.find(':') + 2);
      break;
    }
  utsname u{};
  uname(&u);
  return fmt::format("{}, {} hardware threads, {} {}; compiler g++ {}; lanes: {}", cpu, tb::resolve_threads(0),
                     u.sysname, u.release, __VERSION__, tb::simd_name());
}

// Overvisit against short-stack size (0 = stackless trail), one line per data set and query kind,
// arity 2, the paper's short stacks (the paper's figure); drawn with gnuplot when it is installed.
void plot_overvisit(const Table& t, const std::filesystem::path& dir, const std::string& stem,
                    const std::string& title) {
  static const std::string kPaper = " (paper)";
  std::map<std::string, std::map<int, double>> lines;
  for (const auto& r : t.rows) {
    if (r[2] != "2") continue;
    const bool paper = r[3].ends_with(kPaper);
    const tb::Traversal tr = tb::parse_traversal(paper ? r[3].substr(0, r[3].size() - kPaper.size()) : r[3]);
    if (!paper && tr != tb::Traversal::trail) continue;
    lines[r[0] + " " + r[1]][short_size(tr)] = std::stod(r[5]);
  }
  std::ofstream dat(dir / (stem + ".dat"));
  std::string plot;
  int block = 0;
  for (const auto& [name, pts] : lines) {
    for (const auto& [x, y] : pts) dat << x << " " << y << "\n";
    dat << "\n\n";
    plot +=
        fmt::format("{}'{}.dat' index {} with linespoints title '{}'", plot.empty() ? "" : ", ", stem, block++, name);
  }
  dat.close();
  std::ofstream gp(dir / (stem + ".gp"));
  gp << "set terminal png size 900,560\nset output '" << stem << ".png'\nset title '" << title
     << "'\nset xlabel 'short stack entries (0 = stackless trail)'\nset ylabel 'overvisit (nodes / full stack nodes)'\n"
        "set key outside right\nset grid\nset logscale y\nplot "
     << plot << "\n";
  gp.close();
  const std::string cmd = "cd '" + dir.string() + "' && gnuplot " + stem + ".gp > /dev/null 2>&1";
  if (std::system("command -v gnuplot > /dev/null 2>&1") == 0 && std::system(cmd.c_str()) == 0)
    progress("plot " + (dir / (stem + ".png")).string());
  else
    progress("gnuplot not found: " + stem + ".dat and .gp written, no PNG");
}

// Ratio of the best trailbvh configuration to each peer (one thread), one bar per peer and query.
void plot_ratios(const std::vector<Table>& tables, const std::filesystem::path& dir) {
  std::ofstream dat(dir / "speed_ratios.dat");
  int n = 0;
  for (const auto& t : tables) {
    if (t.name.find("_speed") == std::string::npos) continue;
    for (const auto& r : t.rows) {
      if (r[6].empty()) continue;
      std::string peer = r[2].substr(0, r[2].find(' '));
      std::string label = r[0] + " " + r[1] + " vs " + peer;
      dat << n++ << " \"" << label << "\" " << r[6] << "\n";
    }
  }
  dat.close();
  std::ofstream gp(dir / "speed_ratios.gp");
  gp << "set terminal png size 1200," << 300 + 14 * n << "\nset termoption noenhanced\nset output 'speed_ratios.png'\n"
     << "set title 'best trailbvh configuration / peer, queries per second, one thread (> 1: trailbvh faster)'\n"
        "set style fill solid 0.6\nset boxwidth 0.7 relative\nset grid x\nset xrange [0:*]\nset ytics nomirror\n"
        "set offsets 0,0,0.5,0.5\nunset key\nset arrow from 1, graph 0 to 1, graph 1 nohead lw 2\n"
        "plot 'speed_ratios.dat' using (column(3)/2):1:(column(3)/2):(0.35):ytic(2) with boxxyerrorbars\n";
  gp.close();
  const std::string cmd = "cd '" + dir.string() + "' && gnuplot speed_ratios.gp > /dev/null 2>&1";
  if (n > 0 && std::system("command -v gnuplot > /dev/null 2>&1") == 0 && std::system(cmd.c_str()) == 0)
    progress("plot " + (dir / "speed_ratios.png").string());
}

// --quick's budget for Mantis: no mesh of the quick run (Sibenik 75K, Sponza 66K triangles) gets
// it, as its preprocessing there takes minutes on two cores.
constexpr std::size_t kQuickSlowBuildTriangles = 0;

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"trailbench: overvisit of restart trails, and speed against the peers"};
  Options o;
  std::string data = "../shared/datasets", out = "bench-report";
  std::string sections = "rays,points,speed,batch";
  app.add_option("--data", data, "datasets folder (the layout of ../shared/datasets)")->capture_default_str();
  app.add_option("--out", out, "report folder")->capture_default_str();
  app.add_flag("--quick", o.quick, "a small run (CI smoke test, under 2 minutes on 2 cores)");
  app.add_option("--threads", o.threads, "threads for the multi-threaded runs (0: all)")->capture_default_str();
  app.add_option("--repeats", o.repeats, "timed runs per measurement (the median is reported)")->capture_default_str();
  app.add_option("--sections", sections, "which parts: rays, points, speed, batch")->capture_default_str();
  app.add_option("--speed-tables", o.speed_tables,
                 "which tables the speed section writes: rays, closest, points, memory")
      ->capture_default_str();
  auto* slow =
      app.add_option("--slow-build-triangles", o.slow_build_triangles,
                     "largest mesh (triangles) a peer with slow preprocessing (Mantis) is built on (--quick: none "
                     "unless given)")
          ->capture_default_str();
  app.add_option("--batch-data", o.batch_data,
                 "the batch section's point sets and scenes by name, comma-separated (default: all)");
  try {
    app.parse(argc, argv);
    if (const char* env = std::getenv("TRAILBVH_DATA"); env && data == "../shared/datasets") data = env;
    o.data = data;
    o.out = out;
    if (o.quick) {
      o.width = o.height = 160;
      o.speed_width = o.speed_height = 128;
      o.secondary_stride = 1;
      o.points = 50000;
      o.queries = 10000;
      o.repeats = 1;
      if (slow->count() == 0) o.slow_build_triangles = kQuickSlowBuildTriangles;
    }
    std::filesystem::create_directories(o.out);
    const auto scenes = load_scenes(o);
    std::vector<Table> tables;
    if (sections.find("rays") != std::string::npos) tables.push_back(ray_overvisit(o, scenes));
    std::vector<PointSet> sets;
    const bool batch = sections.find("batch") != std::string::npos;
    if (sections.find("points") != std::string::npos || sections.find("speed") != std::string::npos || batch)
      sets = point_sets(o);
    if (sections.find("points") != std::string::npos) tables.push_back(point_overvisit(o, scenes, sets));
    bool mismatch = false;
    if (sections.find("speed") != std::string::npos) {
      for (auto& t : speed_tables(o, scenes, sets, mismatch)) tables.push_back(std::move(t));
    }
    if (batch)
      for (auto& t : batch_tables(o, scenes, sets, mismatch)) tables.push_back(std::move(t));
    std::string md = "# trailbench results\n\nMachine: " + machine() + ".\n\nRun: `trailbench" +
                     std::string(o.quick ? " --quick" : "") + "`, " + std::to_string(o.repeats) +
                     " timed runs per measurement (medians), data from `" + o.data.string() + "`.\n\n";
    for (const auto& t : tables) {
      md += t.markdown();
      t.write_csv(o.out);
      if (t.name == "rays_overvisit") {
        plot_overvisit(t, o.out, "rays_overvisit", "Ray casting, arity 2");
        md += "![overvisit of rays against short-stack size](rays_overvisit.png)\n\n";
      }
      if (t.name == "points_overvisit") {
        plot_overvisit(t, o.out, "points_overvisit", "Point queries, arity 2");
        md += "![overvisit of point queries against short-stack size](points_overvisit.png)\n\n";
      }
    }
    if (sections.find("speed") != std::string::npos) {
      plot_ratios(tables, o.out);
      md += "![best trailbvh configuration against each peer](speed_ratios.png)\n\n";
    }
    std::ofstream(o.out / "results.md") << md;
    progress("report: " + std::filesystem::absolute(o.out / "results.md").string());
    if (mismatch) {
      std::cerr << "trailbench: a peer's answers differ from trailbvh's (see above)\n";
      return 2;
    }
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const std::exception& e) {
    std::cerr << "trailbench: error: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
