#pragma once
/// @file
/// The contracts between the traversal engine, its trees, visitors, observers and policies, as
/// C++20 concepts, with the optional hooks as concepts of their own.
#include <concepts>
#include <cstdint>
#include <limits>
#include <utility>

#include "trailbvh/geometry/box.hpp"
#include "trailbvh/geometry/ray.hpp"

namespace trailbvh {

/// A box is culled when its key is not <= the visitor's bound. NaN keys are always culled.
inline bool culled(float key, float bound) { return !(key <= bound); }

/// The culling bound for a query whose current best (a ray's t, a squared distance) is `best`:
/// `best` rounded to float and widened by 8 gamma_3, +inf for anything at or above float's
/// maximum (and for +inf). The trail requires that the child we are inside is never culled on a
/// restart; a box holding the current best has a key at most `best` up to the rounding of its
/// own box test, and the widening covers that rounding (docs/TRAILS.md, point 2). It only
/// ever makes culling more conservative: what a leaf accepts is still decided against the exact
/// best. Every built-in visitor's bound() is made with it; use it in your own visitors.
inline float widen_bound(double best) {
  if (!(best < static_cast<double>(std::numeric_limits<float>::max()))) return std::numeric_limits<float>::infinity();
  return static_cast<float>(best) * (1.0f + 8.0f * gamma_bound(3));
}

/// The sorted, non-culled children of an inner node: ascending key, ties by child slot.
template <class NodeId, int Arity>
struct Children {
  int count = 0;     ///< survivors
  NodeId id[Arity];  ///< their node ids, nearest first
  float key[Arity];  ///< their keys
  int slot[Arity];   ///< the child's slot in its node (what the 2-bit trail records)
};

/// A tree the engine walks: a root with a box, inner nodes with up to `arity` children (each with
/// a box), leaves with a range of leaf positions. Bvh, WideBvh<N> and QuantizedWideBvh<N> provide it.
template <class T>
concept TraversalTree = requires(const T& t, typename T::NodeId n, int slot) {
  { T::arity } -> std::convertible_to<int>;
  { t.empty() } -> std::convertible_to<bool>;
  { t.root() } -> std::same_as<typename T::NodeId>;
  { t.root_box() } -> std::same_as<Box>;
  { t.is_leaf(n) } -> std::convertible_to<bool>;
  { t.leaf_range(n) } -> std::same_as<std::pair<std::uint32_t, std::uint32_t>>;
  { t.child_count(n) } -> std::convertible_to<int>;
  { t.child(n, slot) } -> std::same_as<typename T::NodeId>;
  { t.child_box(n, slot) } -> std::same_as<Box>;
};

/// Optional tree hook: inner nodes that store their children's boxes structure-of-arrays
/// (`node(n).lo[axis][slot]`, `.hi`), so a visitor with WideKeys tests them all at once.
template <class T>
concept SoaNodeTree = TraversalTree<T> && requires(const T& t, typename T::NodeId n) {
  { t.node(n).lo[0][0] } -> std::convertible_to<float>;
  { t.node(n).hi[0][0] } -> std::convertible_to<float>;
};

/// Optional tree hook: inner nodes that store their children's boxes compressed (quantised), with
/// `decode_boxes(n, lo, hi)` writing them out structure-of-arrays as floats, so a visitor with
/// WideKeys tests them all at once. The decoded boxes must equal child_box() slot by slot.
template <class T>
concept DecodedSoaTree = TraversalTree<T> &&
    requires(const T& t, typename T::NodeId n, float (&lo)[3][T::arity], float (&hi)[3][T::arity]) {
  t.decode_boxes(n, lo, hi);
};

/// Optional tree hook for traverse_interleaved(): `prefetch(n)` asks the memory system for what
/// entering node n will read (an inner node's child boxes, a leaf's record), without waiting.
template <class T>
concept PrefetchTree = TraversalTree<T> && requires(const T& t, typename T::NodeId n) {
  t.prefetch(n);
};

/// What a query tells the engine.
///  - key(lo, hi): how far the box [lo, hi] is: the ordering key of a child (ray entry distance,
///    squared point-box distance). NaN means culled. It must not depend on the current bound, so
///    that the survivors of a restart are a prefix of the first ordering (docs/TRAILS.md).
///  - bound(): keys above it are culled. It may only shrink during a query; make it with
///    widen_bound() so rounding never culls the box that holds the current best.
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

/// Optional visitor hook: `static constexpr bool kUnordered = true` says that the order of the
/// children does not matter (any hit: the first hit ends the query). The engine then keeps the
/// survivors in slot order instead of sorting them; the order is still fixed per node, which is
/// all the trail needs.
template <class V>
concept UnorderedVisitor = TraversalVisitor<V> && requires {
  requires V::kUnordered;
};

/// Optional visitor hook: `keys<N>(lo, hi, out)` computes the keys of all N children of a wide
/// node at once from its structure-of-arrays boxes (SIMD), equal to key() lane by lane.
template <class V, int N>
concept WideKeysVisitor = TraversalVisitor<V> &&
    requires(const V& v, const float (&lo)[3][N], const float (&hi)[3][N], float* out) {
  v.template keys<N>(lo, hi, out);
};

/// Optional visitor hook for traverse_interleaved(): `prefetch(first, count)` asks for the
/// primitives at leaf positions [first, first + count) that leaf() will read. A query whose next
/// node is a leaf then issues this and yields, and processes the leaf on its next turn.
template <class V>
concept PrefetchVisitor = TraversalVisitor<V> && requires(const V& v, std::uint32_t i) {
  v.prefetch(i, i);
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

/// A traversal policy owns the traversal state of one query (a stack, a trail ...).
///  - begin(root): start a query at the root.
///  - descend(children, observer): at an entered inner node with these sorted survivors, pick the
///    child to enter next (kNone: the node is finished).
///  - finish(node, bound, observer): the subtree last entered is finished; set `node` to the next
///    node to enter (from a stack, or the root on a restart) and return true, or return false when
///    the traversal is over.
///  - kArity: the branching factor it is written for.
template <class P, class NodeId, int Arity, class O>
concept TraversalPolicy = requires(P& p, NodeId& n, const Children<NodeId, Arity>& ch, float bound, O& obs) {
  { P::kNone } -> std::convertible_to<NodeId>;
  requires P::kArity == Arity;
  p.begin(n);
  { p.descend(ch, obs) } -> std::same_as<NodeId>;
  { p.finish(n, bound, obs) } -> std::same_as<bool>;
};

/// Optional policy hook: descend_mask(mask, keys, child, observer) is descend() for an
/// UnorderedVisitor on a tree whose nodes' keys are computed all at once: the survivors as a mask
/// of slots (bit i: slot i survives), keys[i] slot i's key and child(i) its reference. It makes the
/// same choice and the same pushes, in the same order, as descend() on the survivors in slot order,
/// without the Children list between them (the engine's any-hit path; docs/RESULTS.md, "Per-query
/// set-up, the mask to the stack, fuller wide nodes").
template <class P, class NodeId, class O>
concept MaskDescentPolicy = requires(P& p, unsigned mask, const float* keys, NodeId (*child)(int), O& obs) {
  { p.descend_mask(mask, keys, child, obs) } -> std::same_as<NodeId>;
};

/// Optional policy hook: descend_nearest(ch, nearest, key, obs) is descend(ch, obs) given
/// ch.id[0] and ch.key[0] as `nearest` and `key` by another path (they mean something only when
/// ch.count > 0; with no survivor it returns kNone, as descend() does): the engine's 8-wide
/// sorting network has them before the sorted list is out (detail::network_sorted_children()),
/// so the next node's load need not wait for the whole sort.
template <class P, class NodeId, int Arity, class O>
concept NearestDescentPolicy = requires(P& p, const Children<NodeId, Arity>& ch, NodeId nearest, float key, O& obs) {
  { p.descend_nearest(ch, nearest, key, obs) } -> std::same_as<NodeId>;
};

/// Optional policy hook: `static constexpr bool kLocalState = true` says that a query's policy
/// object holds nothing a caller reads after traverse() and that begin() sets everything a query
/// reads (the trails). traverse() then runs the query on a local object of its own, whose fields
/// the compiler can keep in registers, and leaves the caller's object as it was.
template <class P>
concept LocalStatePolicy = std::default_initializable<P> && requires {
  requires P::kLocalState;
};

/// Optional visitor hook: `static constexpr bool kSortByNetwork = true` says that the branches of
/// an insertion sort cannot guess the visitor's child order (point queries: many children hold
/// the query point, key 0). The engine then sorts an 8-wide node's children with a sorting
/// network in AVX2 registers, under every policy.
template <class V>
concept NetworkSortVisitor = TraversalVisitor<V> && requires {
  requires V::kSortByNetwork;
};

/// Optional policy hook: a policy that knows the way down on a restart without testing boxes (the
/// 2-bit trail) has steer(), called first at each entered inner node: the child slot to enter, or
/// -1 to have the children tested as usual. Policies without it need not write it.
template <class P>
concept SteeringPolicy = requires(P& p) {
  { p.steer() } -> std::same_as<int>;
};

}  // namespace trailbvh
