#pragma once
// Binned SAH construction of the binary BVH, with spatial splits for triangles.
#include <array>
#include <cstddef>
#include <cstdint>
#include <span>

#include "trailbvh/bvh/bvh.hpp"

namespace trailbvh {

/// How a 4- or 8-wide tree is made from the binary SAH tree (BuildOptions::wide_collapse, collapse()).
enum class WideCollapse {
  /// The least surface-area cost (the default): every binary node's subtree is solved bottom up
  /// as at most 1..N children of a wide node, and each wide node, each wide leaf and how many
  /// slots each part of a node gets follow from the least total (Ylitie, Karras and Laine 2017).
  sah,
  /// Each wide node starts from a binary node's two children and pulls in the inner child of
  /// largest surface area until it holds N; subtrees of at most wide_leaf_size primitives are
  /// leaves. trailbvh's collapse up to 1.5.
  greedy,
};

/// Options of build_bvh, and of the index builds of MeshBvh and PointBvh.
struct BuildOptions {
  int bins = 16;                   ///< SAH bins per axis, 2 to 64 (16 to 32 is customary)
  int max_leaf_size = 4;           ///< leaves hold at most this many primitives, unless the depth bound forces more
  int max_depth = kMaxTrailDepth;  ///< deepest level a leaf may sit at; at most kMaxTrailDepth
  int threads = 0;                 ///< 0: all hardware threads; 1: build on the calling thread
  float traversal_cost = 1.0f;     ///< SAH cost of a node visit, relative to one primitive test
  /// Branching factor of the tree queries use: 2, or 4 / 8 (collapsed from the binary tree;
  /// used by MeshBvh and PointBvh, ignored by build_bvh itself).
  int arity = 2;
  /// Arity 4 or 8 only: store the wide tree's child boxes as 8-bit planes relative to their node's
  /// box, rounded outwards (QuantizedWideBvh): a 4-wide node in one cache line, an 8-wide node in
  /// two. Same answers; the boxes are looser, so more nodes are visited, in less memory.
  bool quantize = false;
  /// Arity 4 or 8 only: a binary subtree of at most this many primitives may become one leaf of
  /// the wide tree (under WideCollapse::sah, where the cost says so; under greedy, always); 1 keeps
  /// the binary tree's leaves as they are; 0 (the default) picks 8, but 1 for a greedy 4-wide
  /// tree. The binary SAH splits down to leaves of about two triangles, which left 8-wide nodes
  /// half full (4.3 children on average on the shared scenes); taking subtrees of up to 8
  /// triangles (two four-lane triangle tests) as leaves fills them to 6.6-7.0 children and halves
  /// their number, and made rays 1.00-1.14x as fast (closest points 0.95-1.09x). At arity 4 the
  /// same with 4 or 8 was no faster under the greedy collapse (docs/RESULTS.md, "Fuller wide
  /// nodes"); the SAH collapse chooses where a leaf pays. Ignored for arity 2; negative values are
  /// an error.
  int wide_leaf_size = 0;
  /// Arity 4 or 8 only: how the wide tree is collapsed from the binary one. On the shared scenes
  /// the SAH collapse (the default) took 0.88-0.98x the greedy tree's time on 8-wide camera rays
  /// and 0.87-0.93x on closest points near the surface (Sponza's 1.07x under the full stack), and
  /// at arity 4 0.88-0.96x and 0.79-0.91x (docs/RESULTS.md, "The wide trees collapsed by the
  /// SAH"). Same answers.
  WideCollapse wide_collapse = WideCollapse::sah;
  /// Triangle meshes only (MeshBvh, build_triangle_bvh): spatial splits (SBVH, Stich et al.
  /// 2009), as Embree's HIGH quality and tinybvh's BuildHQ build them. Where two children's boxes
  /// would overlap, a node may instead be split by a plane, and a triangle that crosses it is
  /// referenced from both sides, each reference bounding only its part. The value bounds the
  /// references added, as a fraction of the triangles: 0 (the default) builds no spatial splits,
  /// 0.5 allows up to 1.5 references a triangle. Slower builds and more memory, for fewer nodes
  /// and triangles tested a ray where large triangles overlap (architecture); docs/RESULTS.md,
  /// "Spatial splits", has the measurements. Same answers. Must be finite and >= 0; point indexes
  /// and build_bvh reject any other value than 0.
  float spatial_splits = 0.0f;
  /// Triangle meshes at arity 4 or 8 (MeshBvh): store each wide node's children in the order
  /// any-hit queries should enter them, the likeliest to stop a ray soonest first, estimated from
  /// the triangles' areas (order_for_occlusion()). Any-hit queries enter survivors in slot order,
  /// so this changes which nodes they visit (fewer: 0.60 / 0.94 / 0.62 / 0.98 of the nodes on the
  /// shared scenes' secondary rays, docs/RESULTS.md, "Children in occlusion order"). Every answer
  /// stays the same. Sorted queries (closest hit, closest point) break ties between equal keys by
  /// slot, so their walks change a little: closest point near the surface, inside several boxes
  /// whose keys tie at 0, enters fewer nodes. false keeps the binary tree's order.
  bool occlusion_order = true;
};

/// The most primitives (triangles or points) one tree indexes: 2^31 - 1. Leaf positions and node
/// ids are 32-bit (a binary tree of n primitives has up to 2n - 1 nodes) and results name
/// triangles by a signed 32-bit index.
inline constexpr std::size_t kMaxPrimitives = 0x7fffffff;

/// Throws InvalidInput naming the limit when `count` primitives (called `what`, e.g. "points")
/// are more than kMaxPrimitives. Every index checks its input with it before allocating.
void check_primitive_count(std::size_t count, const char* what);

/// Builds a BVH over primitives given by their bounds and centroids (same length). For points pass
/// each point as both a degenerate box and its centroid.
///
/// Splits are chosen by the binned SAH over centroids. When the centroids of a node cannot be
/// binned (all identical along every axis) or the SAH split would leave a side too deep for the
/// depth bound, the node is split at the object median along its widest centroid axis (by index
/// when all centroids coincide), which halves the count and so always fits; at max_depth a leaf
/// takes whatever is left. Every tree therefore has depth <= max_depth, whatever the input.
/// The result does not depend on the thread count.
///
/// Throws InvalidInput for mismatched spans, non-finite bounds or centroids, or bad options.
Bvh build_bvh(std::span<const Box> bounds, std::span<const Vec3> centroids, const BuildOptions& options = {});

/// Builds a BVH over triangles (index triples into `vertices`). Without spatial splits
/// (options.spatial_splits = 0) it is build_bvh over the triangles' bounds and the centres of
/// those bounds. With them, a node may also be split by a plane (BuildOptions::spatial_splits);
/// a triangle may then appear at several leaf positions (prim_index holds it once for each), and
/// a leaf's box bounds only the part of each of its triangles inside it. Either way every point of
/// every triangle lies in the box of a leaf that holds the triangle, the depth bound holds, and
/// the tree does not depend on the thread count.
///
/// Throws InvalidInput for an index out of range, a non-finite vertex used by a triangle, or bad
/// options.
Bvh build_triangle_bvh(std::span<const Vec3> vertices, std::span<const std::array<std::uint32_t, 3>> triangles,
                       const BuildOptions& options = {});

}  // namespace trailbvh
