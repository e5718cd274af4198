#pragma once
// The binary BVH: a flat array of 32-byte nodes in depth-first order.
//
// Layout (as in madmann91/bvh and pbrt's flattened BVH): node 0 is the root; an inner node's two
// children are adjacent, at `index` and `index + 1`; a leaf's primitives are
// prim_index[index .. index + count). Each node stores its own box, so visiting an inner node reads
// its two children's boxes from one 64-byte stretch of memory.
#include <cstdint>
#include <utility>
#include <vector>

#include "trailbvh/bvh/depth.hpp"
#include "trailbvh/bvh/prefetch.hpp"
#include "trailbvh/geometry/box.hpp"

namespace trailbvh {

/// One 32-byte node of the binary BVH: its box, and either its two children or its leaf's primitives.
struct BvhNode {
  Vec3 lo;              ///< lower corner of the node's box
  std::uint32_t index;  ///< inner: first child; leaf: first entry of prim_index
  Vec3 hi;              ///< upper corner of the node's box
  std::uint32_t count;  ///< 0 for an inner node, else the number of primitives in the leaf

  /// Whether this node is a leaf (count != 0).
  [[nodiscard]] bool is_leaf() const { return count != 0; }
  /// The node's box [lo, hi].
  [[nodiscard]] Box box() const { return {lo, hi}; }
};
static_assert(sizeof(BvhNode) == 32);

/// The binary BVH: a flat array of nodes in depth-first order, and the leaf order of the primitives.
class Bvh {
 public:
  static constexpr int arity = 2;  ///< branching factor: always 2
  using NodeId = std::uint32_t;    ///< a node's index in `nodes`

  std::vector<BvhNode> nodes;  ///< nodes[0] is the root (absent for an empty tree)
  /// Leaf order -> the caller's primitive index: each primitive once, or, in a tree with spatial
  /// splits (build_triangle_bvh), a triangle once for each leaf that references it.
  std::vector<std::uint32_t> prim_index;
  int depth = 0;  ///< depth of the deepest leaf (root alone: 0)

  /// @name The tree contract the traversal engine walks (trailbvh::TraversalTree)
  /// @{

  /// Whether the tree has no nodes (it was built over no primitives).
  [[nodiscard]] bool empty() const { return nodes.empty(); }
  /// The root's id: always 0.
  [[nodiscard]] NodeId root() const { return 0; }
  /// The root's box; the tree must not be empty.
  [[nodiscard]] Box root_box() const { return nodes[0].box(); }
  /// Whether node n is a leaf.
  [[nodiscard]] bool is_leaf(NodeId n) const { return nodes[n].is_leaf(); }
  /// A leaf's primitives: leaf positions [first, first + count).
  [[nodiscard]] std::pair<std::uint32_t, std::uint32_t> leaf_range(NodeId n) const {
    return {nodes[n].index, nodes[n].count};
  }
  /// Children of an inner node: always two, adjacent in `nodes`.
  [[nodiscard]] static constexpr int child_count(NodeId) { return 2; }
  /// The id of inner node n's child in slot 0 or 1.
  [[nodiscard]] NodeId child(NodeId n, int slot) const { return nodes[n].index + static_cast<std::uint32_t>(slot); }
  /// The box of inner node n's child in slot 0 or 1.
  [[nodiscard]] Box child_box(NodeId n, int slot) const { return nodes[child(n, slot)].box(); }
  /// @}
  /// Prefetches what entering inner node n reads (trailbvh::PrefetchTree): its two children,
  /// adjacent in `nodes`. Node n itself was read when its box was tested. A leaf's range is in
  /// the node: nothing to fetch.
  void prefetch(NodeId n) const {
    const BvhNode& node = nodes[n];
    if (!node.is_leaf()) prefetch_bytes(&nodes[node.index], 2 * sizeof(BvhNode));
  }
  /// Node n.
  [[nodiscard]] const BvhNode& node(NodeId n) const { return nodes[n]; }
  /// Number of leaves, counted over all nodes.
  [[nodiscard]] std::size_t leaf_count() const {
    std::size_t c = 0;
    for (const auto& n : nodes) c += n.is_leaf();
    return c;
  }
};

}  // namespace trailbvh
