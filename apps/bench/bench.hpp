#pragma once
// trailbench: shared pieces — data sets, cameras and rays, timing, the report.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "trailbvh/mesh_bvh.hpp"
#include "trailbvh/point_bvh.hpp"

namespace trailbvh::bench {

struct Options {
  std::filesystem::path data;  ///< the datasets folder (../shared/datasets layout)
  std::filesystem::path out;   ///< report folder
  bool quick = false;
  int threads = 0;
  int repeats = 3;
  int width = 1024, height = 1024;            ///< primary rays of the overvisit table
  int speed_width = 512, speed_height = 512;  ///< primary rays of the speed table
  std::size_t secondary_stride = 4;           ///< secondary rays from every 4th primary hit
  std::size_t points = 1000000, queries = 100000;
  std::string speed_tables = "rays,closest,points,memory";  ///< which tables the speed section writes
  std::size_t slow_build_triangles = 400000;                ///< largest mesh a slow-to-build peer (Mantis) is built on
  std::string batch_data;  ///< the batch section's data sets and scenes by name (comma-separated; empty: all)
};

/// A mesh scene with its documented camera (eye and target as fractions of the bounding box).
struct MeshScene {
  std::string name;
  std::filesystem::path file;
  Vec3 eye, target;  ///< fractions of the box: lo + f * extent
  TriangleMesh mesh;
};

/// A point set with its kNN / radius queries.
struct PointSet {
  std::string name;
  std::vector<Vec3> points, queries;
};

/// The scenes found under data/meshes (Conference, Sibenik, Sponza, Stanford dragon), or a
/// procedural stand-in when none is there.
std::vector<MeshScene> load_scenes(const Options& o);

/// Primary rays of a pinhole camera (60 degrees vertical field of view), row by row.
std::vector<Ray> primary_rays(const MeshScene& s, int width, int height);
/// Diffuse secondary rays: one cosine-distributed ray from every `stride`-th primary hit, about
/// the normal facing the camera. Deterministic (a random stream per pixel).
std::vector<Ray> secondary_rays(const MeshScene& s, const std::vector<Ray>& primary, const std::vector<Hit>& hits,
                                std::size_t stride = 1);
/// Query points near the surface: uniform on the triangles (by area), moved by up to 1 % of the
/// box diagonal in a random direction.
std::vector<Vec3> near_surface_queries(const TriangleMesh& m, std::size_t n, std::uint64_t seed);

/// The far queries' box: the mesh's bounding box scaled by this about its centre.
inline constexpr float kFarBoxScale = 10.0f;
/// Query points uniform in the far queries' box (Mantis's own benchmark: most of them far from
/// the surface).
std::vector<Vec3> far_queries(const TriangleMesh& m, std::size_t n, std::uint64_t seed);

/// The mesh's bounding box (of all its vertices).
Box mesh_bounds(const TriangleMesh& m);

/// Whether a peer agrees with trailbvh on all of `n` answers, or on all but a fraction `allowed`
/// of them: `differs(i)` describes answer i when the two differ (else empty). The first five
/// differences and the count go to stderr, labelled `what` (scene, query set) and `unit`.
bool agree_within(const std::string& what, const std::string& peer, const char* unit, std::size_t n, double allowed,
                  const std::function<std::string(std::size_t)>& differs);

/// Whether a peer's closest hits (prim, -1 for a miss, and t) agree with trailbvh's: every ray,
/// or all but a fraction `allowed` of them (a peer without a watertight triangle test may hit or
/// miss an edge shared by two triangles). The first differing rays and the count go to stderr.
bool hits_agree(const std::string& scene, const std::string& peer, const std::vector<Hit>& ours,
                const std::vector<std::int32_t>& prim, const std::vector<float>& t, double allowed = 0.0);

/// Median wall time of `repeats` runs of f.
double median_seconds(int repeats, const std::function<void()>& f);

/// One index of type Index (PointBvh or MeshBvh) for each arity 2, 4 and 8 over the same input,
/// built with `base` (the index's default options unless given) at each arity, and each build's
/// wall time.
template <class Index>
struct IndexByArity {
  std::unique_ptr<Index> trees[3];
  double build_seconds[3] = {0, 0, 0};
  template <class Input>
  explicit IndexByArity(const Input& input, const BuildOptions& base = Index::default_build_options()) {
    for (int a = 0; a < 3; ++a) {
      BuildOptions b = base;
      b.arity = 2 << a;
      build_seconds[a] = median_seconds(1, [&] { trees[a] = std::make_unique<Index>(input, b); });
    }
  }
  /// Slot of an arity (2, 4 or 8) in trees and build_seconds.
  static int slot(int arity) { return arity == 2 ? 0 : arity == 4 ? 1 : 2; }
  /// The index of this arity.
  const Index& operator()(int arity) const { return *trees[slot(arity)]; }
  /// The build time of the index of this arity (seconds).
  [[nodiscard]] double seconds(int arity) const { return build_seconds[slot(arity)]; }
};

/// Throughput of `per_item` over n items on `threads` threads (parallel_for): items per second,
/// the median of o.repeats runs.
double throughput(const Options& o, std::size_t n, int threads, const std::function<void(std::size_t)>& per_item);

/// The throughput of each of `runs` (items per second, as throughput()), with their timed runs
/// alternating: round r times every run once, and each gets the median of its o.repeats rounds.
/// A slow spell of a shared machine (seen here: memory-bound kd-trees at half speed for a whole
/// table) then falls on every library of a comparison alike, not on whichever ran during it. Each
/// timed run follows an untimed run of the same library, so that its index is in the caches as
/// it is for one library queried repeatedly, not left cold by the library timed before it.
std::vector<double> throughputs(const Options& o, std::size_t n, int threads,
                                const std::vector<std::function<void(std::size_t)>>& runs);

/// Squared distances equal up to a relative 1e-5 (how peers' answers are compared).
inline bool close_d2(double a, double b) { return std::abs(a - b) <= 1e-5 * std::max(std::abs(b), 1e-12) + 1e-12; }

/// The radius search's radius: the median distance of the 30th neighbour over the first 1,000
/// queries (about 30 neighbours a query).
float radius_for_30(const PointBvh& bvh, const std::vector<Vec3>& queries);

/// A table that is written as Markdown (into the report) and as CSV.
struct Table {
  std::string title, name;  ///< name: the CSV file stem
  std::vector<std::string> header;
  std::vector<std::vector<std::string>> rows;
  std::string note;
  void add(std::vector<std::string> row) { rows.push_back(std::move(row)); }
  [[nodiscard]] std::string markdown() const;
  void write_csv(const std::filesystem::path& dir) const;
};

std::string fmt_num(double v, int digits = 3);

/// A progress line on stderr.
void progress(const std::string& what);

}  // namespace trailbvh::bench
