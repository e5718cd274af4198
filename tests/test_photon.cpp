// The photon density estimation demo: bit-identical pictures under every traversal and thread
// count, an energy check of the density estimate, and bad arguments.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "photon/photon.hpp"
#include "trailbvh/error.hpp"
#include "trailbvh/random.hpp"

using namespace trailbvh;
namespace fs = std::filesystem;

TEST(Photon, PictureIsBitIdenticalUnderEveryTraversalGroupSizeAndThreadCount) {
  const photon::Scene scene = photon::cornell_box();
  photon::Options o;
  o.width = 40;
  o.height = 40;
  o.photons = 20000;
  o.k = 20;
  o.light_samples = 2;
  o.traversal = Traversal::stack;
  o.threads = 1;
  photon::Report ref_report;
  const photon::Image ref = photon::render(scene, o, ref_report);
  ASSERT_EQ(ref.rgb.size(), 40u * 40u * 3u);
  ASSERT_GT(ref_report.photons_stored, 1000u);
  // Not a black or a flat picture: the red wall is red and the green wall green.
  const auto at = [&](const photon::Image& im, int x, int y, int c) {
    return im.rgb[(static_cast<std::size_t>(y) * 40 + static_cast<std::size_t>(x)) * 3 + static_cast<std::size_t>(c)];
  };
  EXPECT_GT(at(ref, 3, 20, 0), at(ref, 3, 20, 1) + 40);
  EXPECT_GT(at(ref, 36, 20, 1), at(ref, 36, 20, 0) + 20);
  const Traversal traversals[] = {Traversal::stack, Traversal::short1, Traversal::short3, Traversal::trail,
                                  Traversal::trail2};
  for (int arity : {2, 4, 8}) {
    for (Traversal t : traversals) {
      // Every batch call of the demo runs with `interleave` queries in flight per thread (0:
      // automatic, 1 for this small scene).
      for (auto [threads, interleave] : {std::pair{1, 0}, std::pair{2, 0}, std::pair{1, 5}, std::pair{2, 64}}) {
        o.traversal = t;
        o.arity = arity;
        o.threads = threads;
        o.interleave = interleave;
        photon::Report r;
        const photon::Image img = photon::render(scene, o, r);
        EXPECT_EQ(img.rgb, ref.rgb) << to_string(t) << ", arity " << arity << ", " << threads << " threads, interleave "
                                    << interleave;
        EXPECT_EQ(r.photons_stored, ref_report.photons_stored);
        EXPECT_EQ(r.knn.stats.queries, ref_report.knn.stats.queries);
        if (t == Traversal::stack) {
          EXPECT_EQ(r.knn.overvisit(), 1.0);
        } else {
          EXPECT_GE(r.knn.overvisit(), 1.0);
        }
      }
    }
  }
}

TEST(Photon, DensityEstimateConvergesToTheAnalyticIrradiance) {
  // The unit square z = 0 lit uniformly with total flux 2: irradiance 2 everywhere. Photons land
  // uniformly with equal power, arriving from above. The estimate at interior points approaches 2
  // as photons (and k with them) grow.
  const float flux = 2.0f, expected = flux / 1.0f;
  double previous_error = 1e9;
  for (std::size_t n : {10000u, 100000u, 300000u}) {
    Rng rng(n);
    std::vector<photon::Photon> photons(n);
    std::vector<Vec3> pos(n);
    for (std::size_t i = 0; i < n; ++i) {
      pos[i] = Vec3(rng.uniform(), rng.uniform(), 0.0f);
      photons[i] = {pos[i], Vec3(0, 0, -1), Vec3::Constant(flux / static_cast<float>(n))};
    }
    const PointBvh map(pos);
    const std::size_t k = n / 100;
    double sum = 0, abs_error = 0;
    const int points = 200;
    for (int i = 0; i < points; ++i) {
      const Vec3 x(rng.uniform(0.2f, 0.8f), rng.uniform(0.2f, 0.8f), 0.0f);
      const Vec3 e = photon::estimate_irradiance(map, photons, x, Vec3(0, 0, 1), k, Traversal::trail);
      sum += e.x();
      abs_error += std::abs(e.x() / expected - 1.0);
    }
    const double mean = sum / points / expected, err = abs_error / points;
    EXPECT_NEAR(mean, 1.0, n >= 100000 ? 0.03 : 0.08) << n << " photons";
    EXPECT_LT(err, previous_error) << n << " photons";
    previous_error = err;
  }
  EXPECT_LT(previous_error, 0.03);
  // Photons arriving from below do not light the top side.
  std::vector<photon::Photon> below = {{Vec3(0.5f, 0.5f, 0), Vec3(0, 0, 1), Vec3::Ones()},
                                       {Vec3(0.6f, 0.5f, 0), Vec3(0, 0, 1), Vec3::Ones()}};
  const PointBvh bmap(std::vector<Vec3>{below[0].position, below[1].position});
  EXPECT_EQ(photon::estimate_irradiance(bmap, below, Vec3(0.5f, 0.5f, 0), Vec3(0, 0, 1), 2, Traversal::trail),
            Vec3::Zero());
}

TEST(Photon, BadOptionsAreRejected) {
  photon::Options o;
  o.k = 0;
  EXPECT_THROW(o.validate(), InvalidInput);
  o = {};
  o.width = 0;
  EXPECT_THROW(o.validate(), InvalidInput);
  o = {};
  o.exposure = -1;
  EXPECT_THROW(o.validate(), InvalidInput);
  o = {};
  o.arity = 3;
  EXPECT_THROW(o.validate(), InvalidInput);
  o = {};
  o.interleave = kMaxInterleave + 1;
  EXPECT_THROW(o.validate(), InvalidInput);
  o.interleave = -1;
  EXPECT_THROW(o.validate(), InvalidInput);
  o = {};
  o.arity = 4;
  o.traversal = Traversal::trail2;  // every traversal runs at every arity
  EXPECT_NO_THROW(o.validate());
  EXPECT_THROW(photon::mesh_scene(TriangleMesh{}, Vec3(0, std::nanf(""), 0), 1.0f), InvalidInput);
  EXPECT_THROW(photon::mesh_scene(TriangleMesh{}, Vec3(0, 0, 0), -1.0f), InvalidInput);
}

namespace {
int run_demo(const std::string& args, std::string* log) {
  const fs::path dir = fs::temp_directory_path() / "trailbvh_photon_tests";
  fs::create_directories(dir);
  const fs::path out = dir / "log.txt";
  const int rc = std::system((std::string(TRAILBVH_PHOTON_DEMO) + " " + args + " > " + out.string() + " 2>&1").c_str());
  std::ifstream in(out);
  std::stringstream s;
  s << in.rdbuf();
  *log = s.str();
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
}
}  // namespace

TEST(Photon, DemoRejectsBadArgumentsAndRendersSmallPictures) {
  std::string log;
  EXPECT_NE(run_demo("-k 0", &log), 0);
  EXPECT_NE(log.find("-k must be >= 1"), std::string::npos) << log;
  EXPECT_NE(run_demo("--photons -5", &log), 0);
  EXPECT_NE(log.find("--photons must be >= 0"), std::string::npos) << log;
  EXPECT_NE(run_demo("--scene /no/such/mesh.obj", &log), 0);
  EXPECT_NE(log.find("/no/such/mesh.obj"), std::string::npos) << log;
  EXPECT_NE(run_demo("--traversal sideways", &log), 0);
  const fs::path png = fs::temp_directory_path() / "trailbvh_photon_tests" / "small.png";
  ASSERT_EQ(run_demo("--width 32 --height 24 --photons 5000 -k 10 --out " + png.string(), &log), 0) << log;
  EXPECT_NE(log.find("picture: "), std::string::npos);
  EXPECT_NE(log.find("kNN"), std::string::npos);
  EXPECT_GT(fs::file_size(png), 100u);
}
