#pragma once
// The peers trailbench measures against, each behind the same small interface, compiled in when
// its library was found: Embree 3 and tinybvh (rays), nanoflann, PicoTree, FLANN, CGAL and PCL
// (kNN, radius), Embree, CGAL and Mantis (closest point). Every peer's answers are checked against
// trailbvh's in the same run.
#include <cstdint>
#include <functional>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "bench.hpp"

namespace trailbvh::bench {

/// Heap bytes allocated through operator new in this program (heap.cpp), and their peak since
/// the last reset_peak().
namespace heap {
std::size_t current();
std::size_t peak();
void reset_peak();
}  // namespace heap

/// What an index holds once built, and the most its build had allocated at once (bytes above
/// what was allocated before the build started).
struct MemoryUse {
  static constexpr std::size_t kUnknown = static_cast<std::size_t>(-1);
  std::size_t index = 0, build_peak = 0;  ///< build_peak: kUnknown where the library allocates past operator new
};

/// Runs build() and returns how far the heap rose above its level before, at most.
template <class F>
std::size_t heap_peak_of(F&& build) {
  heap::reset_peak();
  const std::size_t before = heap::current();
  build();
  return heap::peak() - before;
}

struct RayPeer {
  std::string name;
  std::function<double(const TriangleMesh&)> build;  ///< returns build seconds
  /// Closest hit: prim (-1 for a miss) and t. Must be callable from several threads at once.
  std::function<void(const Ray&, std::int32_t& prim, float& t)> intersect;
  std::function<bool(const Ray&)> occluded;
  std::function<MemoryUse()> memory;  ///< of the last build; empty when not known
  /// Fraction of rays whose closest hit may differ from trailbvh's (0: none): a peer run without a
  /// watertight triangle test may miss or hit an edge shared by two triangles.
  double allowed_mismatch = 0.0;
  /// The stream forms, over many rays in one call (Embree's rtcIntersect1M / rtcOccluded1M);
  /// empty when the peer has none.
  std::string stream_name;
  std::function<void(std::span<const Ray>, std::span<std::int32_t> prim, std::span<float> t)> intersect_stream;
  std::function<void(std::span<const Ray>, std::span<std::uint8_t> blocked)> occluded_stream;
};

struct ClosestPointPeer {
  std::string name;
  std::function<double(const TriangleMesh&)> build;
  std::function<double(const Vec3&)> distance_squared;  ///< to the closest point of the mesh
  /// How far its distances may be from trailbvh's, as a fraction of the mesh's box diagonal (for a
  /// peer computing in float); 0: squared distances equal up to close_d2.
  double tolerance = 0.0;
  /// Fraction of queries whose distance may differ beyond that (printed and counted; 0: none).
  double allowed_mismatch = 0.0;
  /// Preprocessing of minutes on large meshes (Mantis): built only on meshes of at most
  /// Options::slow_build_triangles, and left out of the batch section.
  bool slow_build = false;
};

struct PointPeer {
  std::string name;
  std::function<double(const std::vector<Vec3>&)> build;
  /// k nearest: squared distances in ascending order.
  std::function<void(const Vec3&, std::size_t k, std::vector<float>& d2)> knn;
  /// every point within r (Euclidean): squared distances in ascending order; empty if unsupported.
  std::function<void(const Vec3&, float r, std::vector<float>& d2)> radius;
  std::function<MemoryUse()> memory;  ///< of the last build (the caller's points not counted); empty when not known
};

/// How trailbench runs Embree: robust (RTC_SCENE_FLAG_ROBUST, watertight like trailbvh; HIGH is
/// asked for but not built, see peer_embree.cpp), medium (Embree's defaults) or high
/// (RTC_BUILD_QUALITY_HIGH: spatial splits; not robust).
enum class EmbreeConfig { robust, medium, high };

std::vector<std::unique_ptr<RayPeer>> ray_peers();
std::vector<std::unique_ptr<ClosestPointPeer>> closest_point_peers();
std::vector<std::unique_ptr<PointPeer>> point_peers();

/// The interleaved batch tables (section 4): throughput against the queries in flight per
/// thread, and the best batch configurations against the peers; sets `mismatch` as above.
std::vector<Table> batch_tables(const Options& o, const std::vector<MeshScene>& scenes,
                                const std::vector<PointSet>& sets, bool& mismatch);

/// The speed tables (section 3); sets `mismatch` when a peer disagrees with trailbvh.
std::vector<Table> speed_tables(const Options& o, const std::vector<MeshScene>& scenes,
                                const std::vector<PointSet>& sets, bool& mismatch);

}  // namespace trailbvh::bench
