#pragma once
// 4- and 8-wide BVHs, collapsed from the binary SAH tree.
//
// Layout: an inner node stores its children's boxes structure-of-arrays (lo[axis][slot],
// hi[axis][slot]), so one node test handles every child at once (geometry/wide_box.hpp), and a
// child reference per slot. A reference with the high bit set names a leaf (an index into
// `leaves`: a range of leaf positions, as in the binary tree, whose primitive order it shares).
#include <cstdint>
#include <span>
#include <utility>
#include <vector>

#include "trailbvh/bvh/build.hpp"
#include "trailbvh/bvh/bvh.hpp"
#include "trailbvh/bvh/depth.hpp"
#include "trailbvh/bvh/prefetch.hpp"
#include "trailbvh/geometry/box.hpp"

namespace trailbvh {

/// An inner node of an N-wide BVH: its children's boxes structure-of-arrays, a child reference per
/// slot, and the children's order for each ray octant. Aligned to a cache line: 128 bytes (two
/// lines) at N = 4, 256 (four) at N = 8. At 32 bytes' alignment a vector's nodes could start
/// mid-line (Sponza's did) and span a line more each.
template <int N>
struct alignas(64) WideNode {
  static_assert(N == 4 || N == 8);
  /// Bits a slot takes in an `order` field: 3 at N = 8, 2 at N = 4.
  static constexpr int kSlotBits = N == 8 ? 3 : 2;
  float lo[3][N];          ///< lower corners of the children's boxes, lo[axis][slot] (+inf in unused slots)
  float hi[3][N];          ///< upper corners of the children's boxes, hi[axis][slot] (-inf in unused slots)
  std::uint32_t child[N];  ///< child reference per slot (a WideBvh::NodeId; 0 in unused slots)
  /// The children's octant orders (set_octant_orders()): bits [kSlotBits o, kSlotBits (o + 1)) of
  /// order[j] hold the slot ranked j-th for rays of octant o (bit a of o set: direction[a] >= 0),
  /// so one shift of all N lanes gives an octant's order as lane indices. The top byte of order[0]
  /// is count(): the 24 bits below it hold the eight octants at N = 8.
  std::uint32_t order[N];
  /// Slots in use: 2 .. N; the rest hold empty boxes.
  [[nodiscard]] std::uint32_t count() const { return order[0] >> 24; }
  /// Sets count() (c <= N), keeping the orders.
  void set_count(std::uint32_t c) { order[0] = (order[0] & 0xffffffu) | (c << 24); }
};

/// A leaf of a wide BVH: leaf positions [first, first + count), in the binary tree's primitive order.
struct WideLeaf {
  /// @var first
  /// First leaf position of the range.

  /// @var count
  /// Number of primitives in the leaf.
  std::uint32_t first, count;
};

/// What every N-wide tree shares, whatever its node layout `Node` (WideNode, QuantizedWideNode):
/// the nodes, the leaves, the root, and the tree contract except the child boxes, which the
/// derived tree reads from its nodes (child_box()).
template <int N, class Node>
class WideTreeBase {
 public:
  static constexpr int arity = N;  ///< branching factor N
  /// A child reference: an index into `nodes`, or with kLeafBit set an index into `leaves`.
  using NodeId = std::uint32_t;
  static constexpr NodeId kLeafBit = 0x80000000u;  ///< the bit of a reference that marks a leaf
  /// Deepest inner level the N-ary trail register can hold (31 for N = 4, 21 for N = 8); leaves
  /// may sit one level deeper.
  static constexpr int kMaxDepth = max_inner_levels(N);

  std::vector<Node> nodes;       ///< the inner nodes
  std::vector<WideLeaf> leaves;  ///< the leaves, referenced with kLeafBit set
  Box bounds;                    ///< the root's box
  NodeId root_ref = 0;           ///< reference to the root: an inner node, or a leaf when the tree is a single leaf
  int depth = 0;                 ///< depth of the deepest leaf (root alone: 0)

  /// @name The tree contract the traversal engine walks (trailbvh::TraversalTree)
  /// @{

  /// Whether the tree has neither nodes nor leaves.
  [[nodiscard]] bool empty() const { return nodes.empty() && leaves.empty(); }
  /// The root's reference (root_ref).
  [[nodiscard]] NodeId root() const { return root_ref; }
  /// The root's box (bounds).
  [[nodiscard]] Box root_box() const { return bounds; }
  /// Whether reference id names a leaf (kLeafBit set).
  [[nodiscard]] static bool is_leaf(NodeId id) { return (id & kLeafBit) != 0; }
  /// A leaf's primitives: leaf positions [first, first + count).
  [[nodiscard]] std::pair<std::uint32_t, std::uint32_t> leaf_range(NodeId id) const {
    const WideLeaf& l = leaf(id);
    return {l.first, l.count};
  }
  /// Number of children of inner node id: 2 to N.
  [[nodiscard]] int child_count(NodeId id) const {
    const Node& n = nodes[id];
    if constexpr (requires { n.count(); })
      return static_cast<int>(n.count());
    else
      return static_cast<int>(n.count);
  }
  /// The reference in slot `slot` of inner node id.
  [[nodiscard]] NodeId child(NodeId id, int slot) const { return nodes[id].child[slot]; }
  /// @}
  /// Prefetches what entering id reads (trailbvh::PrefetchTree): an inner node's whole record
  /// (its children's boxes and references), or a leaf's range record.
  void prefetch(NodeId id) const {
    if (is_leaf(id))
      prefetch_bytes(&leaves[id & ~kLeafBit], sizeof(WideLeaf));
    else
      prefetch_bytes(&nodes[id], sizeof(Node));
  }
  /// The leaf that reference id (kLeafBit set) names.
  [[nodiscard]] const WideLeaf& leaf(NodeId id) const { return leaves[id & ~kLeafBit]; }
  /// Inner node id.
  [[nodiscard]] const Node& node(NodeId id) const { return nodes[id]; }
};

/// An N-wide BVH (N = 4 or 8), collapsed from the binary SAH tree by collapse().
template <int N>
class WideBvh : public WideTreeBase<N, WideNode<N>> {
 public:
  using typename WideTreeBase<N, WideNode<N>>::NodeId;
  /// The box in slot `slot` of inner node id (trailbvh::TraversalTree).
  [[nodiscard]] Box child_box(NodeId id, int slot) const {
    const WideNode<N>& n = this->nodes[id];
    return {Vec3(n.lo[0][slot], n.lo[1][slot], n.lo[2][slot]), Vec3(n.hi[0][slot], n.hi[1][slot], n.hi[2][slot])};
  }
};

/// Collapses a binary BVH into an N-wide one. Every wide node is a binary node, and its children
/// are binary nodes below it that together cover its subtree (a binary node between them is
/// dropped); children keep the binary tree's order.
///
/// WideCollapse::sah (the default) picks them by the surface-area heuristic, after Ylitie,
/// Karras and Laine, "Efficient Incoherent Ray Traversal on GPUs Through Compressed Wide BVHs"
/// (HPG 2017): bottom up, C(n, i) is the least cost of binary node n's subtree as at most i
/// children of a wide node, where a wide node costs its box's area A and a wide leaf A times 4 / N
/// nodes per block of four primitives (entering a node, which misses the cache more often than a
/// leaf's triangles do, weighs more than its instructions); a wide node from n costs A(n) plus
/// the best split of N slots (or fewer) between n's two children, and C(n, i) takes the cheapest
/// of a leaf (if allowed), a wide node, or the split of i slots between the children. `greedy`
/// starts each wide node from a binary node's two children and repeatedly pulls in the inner
/// child of largest surface area until it holds N.
///
/// Where the children chosen would leave one too tall for the N-ary trail's depth limit, the
/// node takes whole binary levels instead, which shortens every path by log2(N) levels per wide
/// level; a binary tree of depth <= 62 always fits (62 <= 2 * 31 and <= 3 * 21).
///
/// A binary subtree of at most max_leaf_size primitives may become one wide leaf (its leaves are
/// consecutive in leaf order, so the wide leaf is one range): under sah where it costs least,
/// under greedy always; 0 or 1 keeps the binary leaves as they are. BuildOptions::wide_leaf_size
/// says why (Trees passes it, for MeshBvh and PointBvh).
template <int N>
WideBvh<N> collapse(const Bvh& binary, std::uint32_t max_leaf_size = 0, WideCollapse how = WideCollapse::sah);

extern template WideBvh<4> collapse<4>(const Bvh&, std::uint32_t, WideCollapse);
extern template WideBvh<8> collapse<8>(const Bvh&, std::uint32_t, WideCollapse);

/// Fills every inner node's octant orders (WideNode::order) from its boxes: for octant o, the
/// used slots ranked by the dot of the octant's diagonal (+1 on an axis whose bit is set, -1
/// otherwise) with the child box's corner nearest along it, lower first, ties by slot; unused
/// slots rank last. A closest-hit ray under the full stack pushes a node's survivors in its
/// octant's order (FullStackPolicy::descend_octant()). collapse() and order_for_occlusion() call
/// it; call it again after moving slots by other means.
template <int N>
void set_octant_orders(WideBvh<N>& wide);

extern template void set_octant_orders<4>(WideBvh<4>&);
extern template void set_octant_orders<8>(WideBvh<8>&);

/// Orders each inner node's children for any-hit (occlusion) queries, which enter a node's
/// surviving children in slot order and stop at the first hit: the child likeliest to stop a ray
/// soonest goes first (after Ize and Hansen, "RTSAH Traversal Order for Occlusion Rays", 2011).
/// Bottom up, each subtree gets an estimate of the chance `alpha` that a ray entering its box hits
/// one of its primitives and of the expected cost `C` of an any-hit walk through it:
///  - a leaf: alpha = 1 - prod(1 - min(1, 2 a / S)) over its primitives of area a, S its box's
///    surface area (a random line through a convex box crosses a flat triangle inside it with
///    probability 2a / S); C = 1 + its blocks of four primitives;
///  - an inner node, children in their new order with P = S_child / S_node: alpha = 1 -
///    prod(1 - P alpha_child), C = 1 + sum(P C_child, each times the chance that no child before it
///    stopped the ray).
/// Children are sorted by alpha / sqrt(C), largest first, ties keeping their order. (Ordering by
/// alpha / C minimises the expected cost if the children's chances were independent; on the
/// shared scenes alpha / sqrt(C) visited fewer nodes than either alpha / C or alpha alone:
/// docs/RESULTS.md, "Children in occlusion order".) Only the slots move: boxes, leaves and the
/// answers of every query stay as they are; sorted queries (closest hit, closest point) order the
/// children by their keys, and only ties between equal keys go by slot.
///
/// `prim_area[p]` is the area of primitive p (the values of binary.prim_index index it); `wide`
/// must be collapsed from `binary`, before pack_leaves(). Throws InvalidInput when prim_area is too
/// short for a primitive a leaf holds.
template <int N>
void order_for_occlusion(WideBvh<N>& wide, const Bvh& binary, std::span<const float> prim_area);

extern template void order_for_occlusion<4>(WideBvh<4>&, const Bvh&, std::span<const float>);
extern template void order_for_occlusion<8>(WideBvh<8>&, const Bvh&, std::span<const float>);

/// Renumbers leaf positions so that the leaves of `wide` (a wide tree's, collapsed from
/// `binary`), or of `binary` itself when `wide` is null, fit blocks of `block` positions: a leaf
/// of at most `block` primitives lies in one block, a larger one starts a block. Leaves keep their
/// order and their primitives; the positions between them are gaps that lie in no leaf, and
/// `binary.prim_index` (grown to a whole number of blocks) repeats the entry before each gap
/// there. Every binary leaf moves with the wide leaf that holds it. MeshBvh packs its leaves into
/// blocks of 4, one TriangleBlock each (geometry/triangle.hpp).
void pack_leaves(Bvh& binary, std::vector<WideLeaf>* wide, std::uint32_t block);

}  // namespace trailbvh
