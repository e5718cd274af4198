#pragma once
/// @file
/// The options of every query of MeshBvh and PointBvh: one struct per query type, the same three
/// run fields in each (traversal, stats, threads) and, for the batch calls, the number of
/// queries each thread keeps in flight (interleave). Every field holding a squared quantity ends in
/// `_squared`; every other distance is Euclidean.
#include <cstddef>
#include <limits>

#include "trailbvh/traversal/select.hpp"
#include "trailbvh/traversal/stats.hpp"

namespace trailbvh {

/// The most queries a batch thread keeps in flight (the largest `interleave`).
inline constexpr int kMaxInterleave = 64;
/// The queries in flight that `interleave = 0` (automatic, the default) picks for an index
/// larger than the L2 cache: the best G of the sweep in docs/RESULTS.md (8 to 32 are within a
/// few per cent of each other there).
inline constexpr int kDefaultInterleave = 16;

/// Bytes of one core's L2 cache as the system reports it (sysconf), 1 MiB when it does not.
std::size_t l2_cache_bytes();

/// What `interleave = 0` means for an index of `index_bytes` (memory_bytes()): kDefaultInterleave
/// when the index is larger than l2_cache_bytes(), where each node and leaf is a cache miss that
/// prefetching hides, else 1: when everything is cached, interleaving only adds work (15-25 %
/// in the sweep).
int automatic_interleave(std::size_t index_bytes);

/// Closest-hit and any-hit rays (MeshBvh::intersect, MeshBvh::occluded and their batch forms).
/// The ray's own [tmin, tmax] limits the hit.
struct RayOptions {
  Traversal traversal = kDefaultTraversal;  ///< how the tree is walked; every choice gives the same answer
  TraversalStats* stats = nullptr;          ///< added to when given (batch calls: summed over queries)
  int threads = 0;                          ///< batch calls: worker threads, 0 = every core
  /// Batch calls: rays in flight per thread, 1 to kMaxInterleave. 0 (automatic) means 1 for rays:
  /// camera and shadow rays come coherent, their nodes are cached, and interleaving only cost
  /// (up to 35 % on the four scenes of docs/RESULTS.md); set it for incoherent rays (diffuse
  /// bounces on a large mesh: 1.4x on the dragon at 64). Every value gives the same answers.
  int interleave = 0;
  /// Closest hit: the rays are incoherent (diffuse bounces, random directions). With AVX2 the full
  /// stack then takes an 8-wide node's children in a per-octant order without a branch per child
  /// (FullStackPolicy::descend_octant()): 0.82-0.96x the time on secondary rays, where the
  /// sorted descent's branches are guessed badly, and not faster on camera rays, where they are
  /// guessed well (docs/RESULTS.md, "Closest-hit children in octant order"). Other traversals,
  /// arities, quantised trees and builds without AVX2 ignore it. Every value gives the same answers.
  bool incoherent = false;
};

/// Closest point on a mesh (MeshBvh::closest_point, MeshBvh::closest_point_batch).
struct ClosestPointOptions {
  double max_distance = std::numeric_limits<double>::infinity();  ///< Euclidean, inclusive
  Traversal traversal = kDefaultTraversal;  ///< how the tree is walked; every choice gives the same answer
  TraversalStats* stats = nullptr;          ///< added to when given (batch calls: summed over queries)
  int threads = 0;                          ///< batch calls: worker threads, 0 = every core
  /// Batch calls: queries in flight per thread, 1 to kMaxInterleave (1: one after the other),
  /// or 0: automatic_interleave(). Every value gives the same answers; see traverse_interleaved().
  int interleave = 0;
};

/// How a kNN query keeps its candidates: a sorted list (fast for small k) or a max-heap.
enum class Candidates {
  automatic,  ///< the sorted list up to kSortedCandidatesMaxK, the heap above
  sorted,     ///< insertion into a sorted list
  heap        ///< a max-heap
};
/// Candidates::automatic picks the sorted list up to this k, the heap above. Measured (1M uniform
/// points and the ISPRS scan, one thread, full stack): the sorted list answers k = 50 1.6-1.8x
/// faster than the heap, k = 100 and 200 1.4-1.6x, k = 400 1.08x (docs/RESULTS.md).
inline constexpr std::size_t kSortedCandidatesMaxK = 256;

/// k nearest neighbours (PointBvh::knn, PointBvh::knn_batch).
struct KnnOptions {
  float max_radius = std::numeric_limits<float>::infinity();  ///< Euclidean, inclusive
  Candidates candidates = Candidates::automatic;              ///< how candidates are kept
  Traversal traversal = kDefaultTraversal;  ///< how the tree is walked; every choice gives the same answer
  TraversalStats* stats = nullptr;          ///< added to when given (batch calls: summed over queries)
  int threads = 0;                          ///< batch calls: worker threads, 0 = every core
  /// Batch calls: queries in flight per thread, 1 to kMaxInterleave (1: one after the other),
  /// or 0: automatic_interleave(). Every value gives the same answers; see traverse_interleaved().
  int interleave = 0;
};

/// Radius search (PointBvh::radius, PointBvh::radius_batch). The radius itself is an argument.
struct RadiusOptions {
  std::size_t max_count = 0;                ///< 0: every point within r; else only the nearest max_count
  Traversal traversal = kDefaultTraversal;  ///< how the tree is walked; every choice gives the same answer
  TraversalStats* stats = nullptr;          ///< added to when given (batch calls: summed over queries)
  int threads = 0;                          ///< batch calls: worker threads, 0 = every core
  /// Batch calls: queries in flight per thread, 1 to kMaxInterleave (1: one after the other),
  /// or 0: automatic_interleave(). Every value gives the same answers; see traverse_interleaved().
  int interleave = 0;
};

}  // namespace trailbvh
