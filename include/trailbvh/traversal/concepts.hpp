#pragma once
// The contracts between the traversal engine, its visitors and its policies, as C++20 concepts.
#include <concepts>
#include <cstdint>

#include "trailbvh/geometry/box.hpp"

namespace trailbvh {

/// A box is culled when its key is not <= the visitor's bound. NaN keys are always culled.
inline bool culled(float key, float bound) { return !(key <= bound); }

/// The sorted, non-culled children of an inner node: ascending key, ties by child slot.
template <class NodeId, int Arity>
struct Children {
  int count = 0;
  NodeId id[Arity];
  float key[Arity];
  int slot[Arity];  ///< the child's slot in its node (what the 2-bit trail records)
};

/// What a query tells the engine.
///  - key(lo, hi): how far the box [lo, hi] is: the ordering key of a child (ray entry distance,
///    squared point-box distance). NaN means culled. It must not depend on the current bound, so
///    that the survivors of a restart are a prefix of the first ordering (TRAILS.md).
///  - bound(): keys above it are culled. It may only shrink during a query.
///  - leaf(first, count): process the primitives at leaf positions [first, first + count); returns
///    the number of primitive tests made.
///  - done(): true ends the traversal at once (any-hit queries).
template <class V>
concept TraversalVisitor = requires(V& v, const V& cv, const Vec3& p, std::uint32_t i) {
  { cv.key(p, p) } -> std::same_as<float>;
  { cv.bound() } -> std::same_as<float>;
  { v.leaf(i, i) } -> std::same_as<std::uint32_t>;
  { cv.done() } -> std::same_as<bool>;
};

/// What the engine reports to: see stats.hpp (NoStats, Stats).
template <class O>
concept TraversalObserver = requires(O& o, std::uint32_t n, std::uint64_t c, bool b) {
  o.enter(n, b);
  o.box_tests(c);
  o.prim_tests(c);
  o.restart();
  o.push(c);
  o.pop();
};

/// A tree the engine walks: a root with a box, inner nodes with up to `arity` children, leaves
/// with a range of leaf positions.
template <class T>
concept TraversalTree = requires(const T& t, typename T::NodeId n) {
  { T::arity } -> std::convertible_to<int>;
  { t.empty() } -> std::convertible_to<bool>;
  { t.root() } -> std::same_as<typename T::NodeId>;
  { t.node(n).is_leaf() } -> std::convertible_to<bool>;
};

/// A traversal policy owns the traversal state of one query (a stack, a trail ...).
///  - begin(root): start a query at the root.
///  - descend(children, observer): at an entered inner node with these sorted survivors, pick the
///    child to enter next (kNone: the node is finished).
///  - finish(node, bound, observer): the subtree last entered is finished; set `node` to the next
///    node to enter (from a stack, or the root on a restart) and return true, or return false when
///    the traversal is over.
///  - kArity: the branching factor it is written for; kSteers and steer(): a policy that knows
///    the way down on a restart without testing boxes (the 2-bit trail) returns the child slot to
///    enter, or -1 to have the children tested as usual.
template <class P, class NodeId, int Arity, class O>
concept TraversalPolicy =
    requires(P& p, NodeId& n, const Children<NodeId, Arity>& ch, float bound, O& obs) {
      { P::kNone } -> std::convertible_to<NodeId>;
      requires P::kArity == Arity;
      { P::kSteers } -> std::convertible_to<bool>;
      p.begin(n);
      { p.descend(ch, obs) } -> std::same_as<NodeId>;
      { p.finish(n, bound, obs) } -> std::same_as<bool>;
      { p.steer() } -> std::same_as<int>;
    };

}  // namespace trailbvh
