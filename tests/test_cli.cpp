// The trailbvh command-line tool: raycast as specified, errors with a non-zero exit.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "trailbvh/io/mesh_io.hpp"
#include "trailbvh/io/point_io.hpp"
#include "trailbvh/mesh_bvh.hpp"
#include "trailbvh/point_bvh.hpp"
#include "trailbvh/random.hpp"
#include "trailbvh/scene/procedural.hpp"

using namespace trailbvh;
namespace fs = std::filesystem;

namespace {

// One folder per test: ctest runs the tests of this file in parallel processes.
fs::path dir() {
  const fs::path d = fs::temp_directory_path() / "trailbvh_cli_tests" /
                     ::testing::UnitTest::GetInstance()->current_test_info()->name();
  fs::create_directories(d);
  return d;
}

int run(const std::string& args) {
  const std::string cmd = std::string(TRAILBVH_CLI) + " " + args + " > " + (dir() / "log.txt").string() + " 2>&1";
  const int rc = std::system(cmd.c_str());
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
}

std::string slurp(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

void write_obj(const TriangleMesh& m, const fs::path& p) {
  std::ofstream out(p);
  out.precision(9);
  for (const auto& v : m.vertices) out << "v " << v.x() << " " << v.y() << " " << v.z() << "\n";
  for (const auto& t : m.triangles) out << "f " << t[0] + 1 << " " << t[1] + 1 << " " << t[2] + 1 << "\n";
}

}  // namespace

TEST(Cli, RaycastMatchesTheLibraryUnderEveryTraversal) {
  const TriangleMesh m = scene::demo_scene();
  write_obj(m, dir() / "scene.obj");
  const TriangleMesh loaded = io::load_mesh(dir() / "scene.obj");
  const MeshBvh bvh(loaded);
  Rng rng(4);
  std::vector<Ray> rays;
  std::ofstream csv(dir() / "rays.csv");
  csv.precision(9);
  csv << "ox,oy,oz,dx,dy,dz,tmin,tmax\n";
  for (int i = 0; i < 300; ++i) {
    const Vec3 o(rng.uniform(-0.9f, 0.9f), rng.uniform(-0.9f, 0.9f), 3.0f);
    const Vec3 d(rng.uniform(-0.3f, 0.3f), rng.uniform(-0.3f, 0.3f), -1.0f);
    const float tmax = i % 10 == 0 ? 1.5f : 1e30f;
    rays.emplace_back(o, d, 0.0f, tmax);
    csv << o.x() << "," << o.y() << "," << o.z() << "," << d.x() << "," << d.y() << "," << d.z() << ",0," << tmax
        << "\n";
  }
  csv.close();
  for (const char* t : {"stack", "short1", "short3", "short8", "trail"}) {
    const fs::path out = dir() / (std::string("out_") + t + ".csv");
    const fs::path stats = dir() / (std::string("stats_") + t + ".json");
    ASSERT_EQ(run("raycast --mesh " + (dir() / "scene.obj").string() + " --rays " + (dir() / "rays.csv").string() +
                  " --traversal " + t + " --threads 2 --stats-json " + stats.string() + " --out " + out.string()),
              0)
        << slurp(dir() / "log.txt");
    std::ifstream in(out);
    std::string line;
    std::getline(in, line);
    EXPECT_EQ(line, "ray,prim,t,u,v");
    std::size_t n = 0, misses = 0;
    while (std::getline(in, line)) {
      const Hit h = bvh.intersect(rays[n], {.traversal = Traversal::stack});
      std::stringstream s(line);
      std::string cell;
      std::getline(s, cell, ',');
      EXPECT_EQ(std::stoul(cell), n);
      std::getline(s, cell, ',');
      EXPECT_EQ(std::stoi(cell), h.prim) << "ray " << n;
      if (h) {
        std::getline(s, cell, ',');
        EXPECT_EQ(std::stof(cell), h.t) << "ray " << n;
      } else {
        EXPECT_EQ(line, std::to_string(n) + ",-1,,,");
        ++misses;
      }
      ++n;
    }
    EXPECT_EQ(n, rays.size());
    EXPECT_LT(misses, n);
    const std::string js = slurp(stats);
    for (const char* key : {"\"queries\": 300", "\"nodes_visited\"", "\"box_tests\"", "\"leaves_visited\"",
                            "\"prim_tests\"", "\"restarts\"", "\"stack_pushes\"", "\"stack_pops\"",
                            "\"max_stack_depth\"", "\"build_seconds\"", "\"query_seconds\""})
      EXPECT_NE(js.find(key), std::string::npos) << key << " in " << js;
  }
}

TEST(Cli, ErrorsGoToStderrWithNonZeroExit) {
  write_obj(scene::box(Vec3(0, 0, 0), Vec3(1, 1, 1)), dir() / "box.obj");
  std::ofstream(dir() / "zero.csv") << "ox,oy,oz,dx,dy,dz\n0,0,0,0,0,0\n";
  std::ofstream(dir() / "header.csv") << "x,y,z\n1,2,3\n";
  std::ofstream(dir() / "ok.csv") << "ox,oy,oz,dx,dy,dz\n0.5,0.5,-1,0,0,1\n";
  const std::string box = (dir() / "box.obj").string();
  const std::string out = (dir() / "o.csv").string();
  EXPECT_NE(run("raycast --mesh " + box + " --rays " + (dir() / "zero.csv").string() + " --out " + out), 0);
  EXPECT_NE(slurp(dir() / "log.txt").find("zero-length direction"), std::string::npos);
  EXPECT_NE(run("raycast --mesh " + box + " --rays " + (dir() / "header.csv").string() + " --out " + out), 0);
  EXPECT_NE(run("raycast --mesh /no/such.obj --rays " + (dir() / "ok.csv").string() + " --out " + out), 0);
  EXPECT_NE(slurp(dir() / "log.txt").find("/no/such.obj"), std::string::npos);
  EXPECT_NE(
      run("raycast --mesh " + box + " --rays " + (dir() / "ok.csv").string() + " --traversal short9 --out " + out), 0);
  EXPECT_EQ(run("raycast --mesh " + box + " --rays " + (dir() / "ok.csv").string() + " --out " + out), 0);
  EXPECT_EQ(slurp(out).substr(0, 17), "ray,prim,t,u,v\n0,");
}

TEST(Cli, RenderWritesAPng) {
  const fs::path png = dir() / "small.png";
  fs::remove(png);
  ASSERT_EQ(run("render --width 64 --height 48 --out " + png.string()), 0) << slurp(dir() / "log.txt");
  const std::string bytes = slurp(png);
  ASSERT_GT(bytes.size(), 8u);
  EXPECT_EQ(bytes.substr(1, 3), "PNG");
}

namespace {

void write_xyz(const std::vector<Vec3>& pts, const fs::path& p) {
  std::ofstream out(p);
  out.precision(9);
  out << "# points\n";
  for (const auto& v : pts) out << v.x() << " " << v.y() << " " << v.z() << "\n";
}

// Rows of a query,rank,index,distance CSV.
std::vector<std::vector<std::string>> read_rows(const fs::path& p, std::string* header) {
  std::ifstream in(p);
  std::string line;
  std::getline(in, line);
  *header = line;
  std::vector<std::vector<std::string>> rows;
  while (std::getline(in, line)) {
    std::vector<std::string> cells;
    std::stringstream s(line);
    std::string c;
    while (std::getline(s, c, ',')) cells.push_back(c);
    if (!line.empty() && line.back() == ',') cells.emplace_back();
    rows.push_back(cells);
  }
  return rows;
}

}  // namespace

TEST(Cli, KnnAndRadiusMatchTheLibrary) {
  const auto pts = scene::points(scene::PointDistribution::clustered, 5000, 3);
  const auto qs = scene::points(scene::PointDistribution::uniform, 50, 4);
  write_xyz(pts, dir() / "pts.xyz");
  write_xyz(qs, dir() / "q.xyz");
  const PointBvh bvh(io::load_points(dir() / "pts.xyz"));
  const auto queries = io::load_points(dir() / "q.xyz");
  for (const char* t : {"stack", "short2", "trail"}) {
    const std::string common = " --points " + (dir() / "pts.xyz").string() + " --queries " +
                               (dir() / "q.xyz").string() + " --threads 2 --traversal " + t;
    ASSERT_EQ(run("knn" + common + " -k 7 --stats-json " + (dir() / "s.json").string() + " --out " +
                  (dir() / "knn.csv").string()),
              0)
        << slurp(dir() / "log.txt");
    std::string header;
    auto rows = read_rows(dir() / "knn.csv", &header);
    EXPECT_EQ(header, "query,rank,index,distance");
    ASSERT_EQ(rows.size(), 7 * queries.size());
    for (std::size_t i = 0; i < rows.size(); ++i) {
      const std::size_t q = i / 7, rank = i % 7;
      const auto expect = bvh.knn(queries[q], 7);
      ASSERT_EQ(std::stoul(rows[i][0]), q);
      ASSERT_EQ(std::stoul(rows[i][1]), rank);
      ASSERT_EQ(std::stoul(rows[i][2]), expect[rank].index);
      ASSERT_FLOAT_EQ(std::stof(rows[i][3]), expect[rank].distance());
    }
    EXPECT_NE(slurp(dir() / "s.json").find("\"queries\": 50"), std::string::npos);

    ASSERT_EQ(run("radius" + common + " -r 0.05 --max-count 20 --out " + (dir() / "r.csv").string()), 0)
        << slurp(dir() / "log.txt");
    rows = read_rows(dir() / "r.csv", &header);
    std::size_t at = 0;
    RadiusOptions o;
    o.max_count = 20;
    for (std::size_t q = 0; q < queries.size(); ++q) {
      const auto expect = bvh.radius(queries[q], 0.05f, o);
      for (std::size_t rank = 0; rank < expect.size(); ++rank, ++at) {
        ASSERT_LT(at, rows.size());
        ASSERT_EQ(std::stoul(rows[at][0]), q);
        ASSERT_EQ(std::stoul(rows[at][2]), expect[rank].index);
      }
    }
    EXPECT_EQ(at, rows.size());
    EXPECT_GT(at, 0u);
  }
}

TEST(Cli, ClosestMatchesTheLibrary) {
  const TriangleMesh m = scene::demo_scene();
  write_obj(m, dir() / "scene.obj");
  const MeshBvh bvh(io::load_mesh(dir() / "scene.obj"));
  auto qs = scene::points(scene::PointDistribution::uniform, 60, 9);
  for (auto& q : qs) q = 2.4f * q - Vec3::Constant(1.2f);
  write_xyz(qs, dir() / "q.xyz");
  const auto queries = io::load_points(dir() / "q.xyz");
  ASSERT_EQ(run("closest --mesh " + (dir() / "scene.obj").string() + " --queries " + (dir() / "q.xyz").string() +
                " --max-distance 0.1 --traversal short3 --out " + (dir() / "c.csv").string()),
            0)
      << slurp(dir() / "log.txt");
  std::string header;
  const auto rows = read_rows(dir() / "c.csv", &header);
  EXPECT_EQ(header, "query,prim,distance,x,y,z,u,v");
  ASSERT_EQ(rows.size(), queries.size());
  std::size_t found = 0;
  for (std::size_t q = 0; q < rows.size(); ++q) {
    ClosestPointOptions o;
    o.max_distance = 0.1;
    const ClosestPoint c = bvh.closest_point(queries[q], o);
    ASSERT_EQ(std::stoi(rows[q][1]), c.prim) << q;
    ASSERT_EQ(rows[q].size(), 8u);
    if (c) {
      ++found;
      ASSERT_NEAR(std::stod(rows[q][2]), c.distance(), 1e-6);
    } else {
      ASSERT_TRUE(rows[q][2].empty());
    }
  }
  EXPECT_GT(found, 0u);
  EXPECT_LT(found, rows.size());
}

TEST(Cli, PointQueryErrors) {
  write_xyz({{0, 0, 0}, {1, 1, 1}}, dir() / "p.xyz");
  std::ofstream(dir() / "bad.xyz") << "0 0\n";
  std::ofstream(dir() / "nan.xyz") << "0 nan 0\n";
  const std::string p = (dir() / "p.xyz").string(), out = (dir() / "o.csv").string();
  EXPECT_NE(run("knn --points " + p + " --queries " + p + " -k 0 --out " + out), 0);
  EXPECT_NE(slurp(dir() / "log.txt").find("k must be >= 1"), std::string::npos) << slurp(dir() / "log.txt");
  EXPECT_NE(run("knn --points " + p + " --queries " + (dir() / "bad.xyz").string() + " -k 1 --out " + out), 0);
  EXPECT_NE(slurp(dir() / "log.txt").find("bad.xyz"), std::string::npos);
  EXPECT_NE(run("knn --points " + (dir() / "nan.xyz").string() + " --queries " + p + " -k 1 --out " + out), 0);
  EXPECT_NE(slurp(dir() / "log.txt").find("point 0"), std::string::npos);
  EXPECT_NE(run("radius --points " + p + " --queries " + p + " -r -1 --out " + out), 0);
  EXPECT_NE(run("radius --points " + p + " --queries " + p + " -r nan --out " + out), 0);
  EXPECT_NE(run("closest --mesh /no/mesh.obj --queries " + p + " --out " + out), 0);
  EXPECT_EQ(run("knn --points " + p + " --queries " + p + " -k 5 --out " + out), 0);  // k > n: all
  std::string header;
  EXPECT_EQ(read_rows(out, &header).size(), 4u);
}

TEST(Cli, ArityAndTrail2) {
  const TriangleMesh m = scene::demo_scene();
  write_obj(m, dir() / "scene.obj");
  write_xyz(scene::points(scene::PointDistribution::uniform, 2000, 1), dir() / "p.xyz");
  write_xyz(scene::points(scene::PointDistribution::uniform, 20, 2), dir() / "q.xyz");
  std::ofstream(dir() / "rays.csv") << "ox,oy,oz,dx,dy,dz\n0,0,3,0,0,-1\n0.5,-0.5,3,-0.1,0.05,-1\n0,0,0,1,0,0\n";
  const std::string mesh = (dir() / "scene.obj").string(), rays = (dir() / "rays.csv").string();
  const std::string pts = (dir() / "p.xyz").string(), qs = (dir() / "q.xyz").string();
  std::string reference, knn_reference;
  for (const std::string& variant : {std::string("--arity 2 --traversal trail2"), std::string("--arity 2"),
                                     std::string("--arity 4 --traversal short3"), std::string("--arity 8"),
                                     std::string("--arity 8 --quantize --traversal trail")}) {
    const fs::path out = dir() / "out.csv", kout = dir() / "k.csv";
    ASSERT_EQ(run("raycast --mesh " + mesh + " --rays " + rays + " " + variant + " --out " + out.string()), 0)
        << variant << ": " << slurp(dir() / "log.txt");
    ASSERT_EQ(run("knn --points " + pts + " --queries " + qs + " -k 5 " + variant + " --out " + kout.string()), 0)
        << variant << ": " << slurp(dir() / "log.txt");
    if (reference.empty()) {
      reference = slurp(out);
      knn_reference = slurp(kout);
    }
    EXPECT_EQ(slurp(out), reference) << variant;
    EXPECT_EQ(slurp(kout), knn_reference) << variant;
  }
  // The build's shape options change the tree, never the answers.
  for (const std::string& variant :
       {std::string("--arity 8 --wide-collapse greedy"), std::string("--arity 4 --spatial-splits 0.5"),
        std::string("--arity 8 --spatial-splits 1 --wide-collapse greedy --traversal short3")}) {
    const fs::path out = dir() / "out.csv";
    ASSERT_EQ(run("raycast --mesh " + mesh + " --rays " + rays + " " + variant + " --out " + out.string()), 0)
        << variant << ": " << slurp(dir() / "log.txt");
    EXPECT_EQ(slurp(out), reference) << variant;
  }
  EXPECT_EQ(run("knn --points " + pts + " --queries " + qs + " -k 5 --wide-collapse greedy --out " +
                (dir() / "k.csv").string()),
            0);
  EXPECT_EQ(slurp(dir() / "k.csv"), knn_reference);
  // ... and reach the build: the greedy tree is another tree, so its traversal counters differ.
  auto counters = [&](const std::string& variant) {
    const fs::path stats = dir() / "stats.json";
    EXPECT_EQ(run("closest --mesh " + mesh + " --queries " + qs + " --out /dev/null --stats-json " + stats.string() +
                  " " + variant),
              0)
        << variant << ": " << slurp(dir() / "log.txt");
    const std::string json = slurp(stats);
    return json.substr(0, json.find("\"build_seconds\""));  // the counters, without the times
  };
  const std::string sah_counters = counters("--arity 8");
  EXPECT_NE(sah_counters.find("\"nodes_visited\""), std::string::npos) << sah_counters;
  EXPECT_EQ(counters("--arity 8 --wide-collapse sah"), sah_counters);
  EXPECT_NE(counters("--arity 8 --wide-collapse greedy"), sah_counters);
  EXPECT_NE(counters("--arity 8 --spatial-splits 1"), sah_counters);
  EXPECT_NE(run("raycast --mesh " + mesh + " --rays " + rays + " --wide-collapse best --out /dev/null"), 0);
  EXPECT_NE(run("raycast --mesh " + mesh + " --rays " + rays + " --spatial-splits -1 --out /dev/null"), 0);
  EXPECT_NE(slurp(dir() / "log.txt").find("spatial_splits must be finite and >= 0"), std::string::npos)
      << slurp(dir() / "log.txt");
  EXPECT_NE(run("knn --points " + pts + " --queries " + qs + " -k 5 --spatial-splits 0.5 --out /dev/null"), 0);
  EXPECT_NE(run("raycast --mesh " + mesh + " --rays " + rays + " --traversal trail3 --out /dev/null"), 0);
  EXPECT_NE(slurp(dir() / "log.txt").find("unknown traversal 'trail3'"), std::string::npos) << slurp(dir() / "log.txt");
  EXPECT_NE(run("closest --mesh " + mesh + " --queries " + qs + " --arity 3 --out /dev/null"), 0);
  EXPECT_NE(run("knn --points " + pts + " --queries " + qs + " -k 5 --arity 2 --quantize --out /dev/null"), 0);
  EXPECT_NE(slurp(dir() / "log.txt").find("quantize needs a wide tree"), std::string::npos) << slurp(dir() / "log.txt");
}

TEST(Cli, EmptyInputsAndNegativeThreadsAreErrors) {
  // The library accepts empty meshes and point sets; a command given one names the file.
  const fs::path empty_mesh = dir() / "empty.obj", empty_pts = dir() / "empty.xyz", qs = dir() / "q1.xyz",
                 rays = dir() / "r1.csv", mesh = dir() / "one.obj";
  std::ofstream(empty_mesh) << "# nothing\nv 0 0 0\n";
  std::ofstream(empty_pts) << "# no points\n";
  std::ofstream(qs) << "0 0 0\n";
  std::ofstream(rays) << "ox,oy,oz,dx,dy,dz\n0,0,1,0,0,-1\n";
  std::ofstream(mesh) << "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
  const std::pair<std::string, std::string> cases[] = {
      {"raycast --mesh " + empty_mesh.string() + " --rays " + rays.string() + " --out /dev/null", empty_mesh.string()},
      {"closest --mesh " + empty_mesh.string() + " --queries " + qs.string() + " --out /dev/null", empty_mesh.string()},
      {"knn --points " + empty_pts.string() + " --queries " + qs.string() + " -k 1 --out /dev/null",
       empty_pts.string()},
      {"radius --points " + empty_pts.string() + " --queries " + qs.string() + " -r 1 --out /dev/null",
       empty_pts.string()},
  };
  for (const auto& [args, file] : cases) {
    EXPECT_NE(run(args), 0) << args;
    const std::string log = slurp(dir() / "log.txt");
    EXPECT_NE(log.find(file), std::string::npos) << log;
    EXPECT_NE(log.find("holds no"), std::string::npos) << log;
  }
  EXPECT_EQ(run("raycast --mesh " + mesh.string() + " --rays " + rays.string() + " --out /dev/null"), 0)
      << slurp(dir() / "log.txt");
  EXPECT_NE(run("raycast --mesh " + mesh.string() + " --rays " + rays.string() + " --threads -1 --out /dev/null"), 0);
  EXPECT_NE(slurp(dir() / "log.txt").find("--threads"), std::string::npos) << slurp(dir() / "log.txt");
}
