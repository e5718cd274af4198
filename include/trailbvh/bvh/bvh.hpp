#pragma once
// The binary BVH: a flat array of 32-byte nodes in depth-first order.
//
// Layout (as in madmann91/bvh and pbrt's flattened BVH): node 0 is the root; an inner node's two
// children are adjacent, at `index` and `index + 1`; a leaf's primitives are
// prim_index[index .. index + count). Each node stores its own box, so visiting an inner node reads
// its two children's boxes from one 64-byte stretch of memory.
#include <cstdint>
#include <span>
#include <vector>

#include "trailbvh/geometry/box.hpp"

namespace trailbvh {

struct BvhNode {
  Vec3 lo;
  std::uint32_t index;  ///< inner: first child; leaf: first entry of prim_index
  Vec3 hi;
  std::uint32_t count;  ///< 0 for an inner node, else the number of primitives in the leaf

  [[nodiscard]] bool is_leaf() const { return count != 0; }
  [[nodiscard]] Box box() const { return {lo, hi}; }
};
static_assert(sizeof(BvhNode) == 32);

/// The deepest inner node a binary BVH may have: the root is at depth 0, and the trail register
/// gives one bit to each inner level from 0 to kMaxTrailDepth - 1 under its sentinel bit, 62 levels
/// in a 64-bit register (see traversal/trail.hpp). Leaves may sit at depth kMaxTrailDepth.
inline constexpr int kMaxTrailDepth = 62;

class Bvh {
 public:
  static constexpr int arity = 2;
  using NodeId = std::uint32_t;

  std::vector<BvhNode> nodes;            ///< nodes[0] is the root (absent for an empty tree)
  std::vector<std::uint32_t> prim_index;  ///< leaf order -> the caller's primitive index
  int depth = 0;                          ///< depth of the deepest leaf (root alone: 0)

  [[nodiscard]] bool empty() const { return nodes.empty(); }
  [[nodiscard]] NodeId root() const { return 0; }
  [[nodiscard]] const BvhNode& node(NodeId n) const { return nodes[n]; }
  [[nodiscard]] std::size_t leaf_count() const {
    std::size_t c = 0;
    for (const auto& n : nodes) c += n.is_leaf();
    return c;
  }
};

}  // namespace trailbvh
