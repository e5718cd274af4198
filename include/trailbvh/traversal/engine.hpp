#pragma once
/// @file
/// The traversal loop, written once for every tree and query. A visitor says how far a box is,
/// what a leaf does and what the current bound is; a policy owns the traversal state (stack,
/// trail); the tree says what a node's children are (TraversalTree). The engine combines them.
#include <bit>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <type_traits>

#include "trailbvh/geometry/wide_box.hpp"
#include "trailbvh/traversal/concepts.hpp"
#include "trailbvh/traversal/stats.hpp"

namespace trailbvh {

namespace detail {

// Inserts a child keeping ascending key, ties by insertion (= child slot) order.
template <class NodeId, int Arity>
TRAILBVH_HOT inline void insert_sorted(Children<NodeId, Arity>& ch, NodeId id, float key, int slot) {
  int i = ch.count++;
  while (i > 0 && key < ch.key[i - 1]) {
    ch.key[i] = ch.key[i - 1];
    ch.id[i] = ch.id[i - 1];
    ch.slot[i] = ch.slot[i - 1];
    --i;
  }
  ch.key[i] = key;
  ch.id[i] = id;
  ch.slot[i] = slot;
}

// Adds a surviving child: sorted, or in slot order for an UnorderedVisitor.
template <class V, class NodeId, int Arity>
TRAILBVH_HOT inline void add_child(Children<NodeId, Arity>& ch, NodeId id, float key, int slot) {
  if constexpr (UnorderedVisitor<V>) {
    ch.key[ch.count] = key;
    ch.id[ch.count] = id;
    ch.slot[ch.count] = slot;
    ++ch.count;
  } else {
    insert_sorted(ch, id, key, slot);
  }
}

// Whether a node's N child keys are computed at once (a wide tree whose boxes are, or decode to,
// structure-of-arrays, and a visitor with WideKeys): every slot then has a key, unused ones too.
template <class Tree, class V>
inline constexpr bool kAllKeys = WideKeysVisitor<V, Tree::arity> && (SoaNodeTree<Tree> || DecodedSoaTree<Tree>);

// The keys of inner node id's children (count of them) into keys[]: all N at once (kAllKeys), or
// one box at a time.
template <TraversalTree Tree, TraversalVisitor V>
TRAILBVH_HOT inline void child_keys(const Tree& tree, typename Tree::NodeId id, const V& vis, int count, float* keys) {
  constexpr int N = Tree::arity;
  if constexpr (SoaNodeTree<Tree> && WideKeysVisitor<V, N>) {
    const auto& n = tree.node(id);
    vis.template keys<N>(n.lo, n.hi, keys);
  } else if constexpr (DecodedSoaTree<Tree> && WideKeysVisitor<V, N>) {
    alignas(32) float lo[3][N], hi[3][N];
    tree.decode_boxes(id, lo, hi);
    vis.template keys<N>(lo, hi, keys);
  } else {
    for (int i = 0; i < count; ++i) {
      const Box b = tree.child_box(id, i);
      keys[i] = vis.key(b.min, b.max);
    }
  }
}

}  // namespace detail

/// The children of an inner node `id`, tested against the visitor and sorted (unless the visitor
/// is unordered). A wide node is tested in one call when the tree stores its boxes
/// structure-of-arrays, or decodes them so (a quantised tree), and the visitor has WideKeys;
/// otherwise each child box is keyed in turn.
template <TraversalTree Tree, TraversalVisitor V>
TRAILBVH_HOT inline Children<typename Tree::NodeId, Tree::arity> sorted_children(const Tree& tree,
                                                                                 typename Tree::NodeId id,
                                                                                 const V& vis) {
  constexpr int N = Tree::arity;
  alignas(32) float keys[N];
  const int count = tree.child_count(id);
  detail::child_keys(tree, id, vis, count, keys);
  const float bound = vis.bound();
  Children<typename Tree::NodeId, N> ch;
  constexpr bool all_keys = detail::kAllKeys<Tree, V>;
  if constexpr (UnorderedVisitor<V> && all_keys) {
    // The survivors as a mask (one compare of all N keys), walked in slot order: fewer branches
    // than one per slot, on rays whose survivors the branch predictor cannot guess (any hit on
    // secondary rays: up to 1.15x faster; docs/RESULTS.md, "Any hit"). Sorted children keep the
    // loop below: the same walk made 4-wide closest-hit primary rays slower (0.79-0.94x).
    unsigned mask = survivor_mask<N>(keys, bound, count);
    while (mask != 0) {
      const int i = std::countr_zero(mask);
      mask &= mask - 1;
      detail::add_child<V>(ch, tree.child(id, i), keys[i], i);
    }
  } else if constexpr (UnorderedVisitor<V>) {
    for (int i = 0; i < count; ++i)
      if (!culled(keys[i], bound)) detail::add_child<V>(ch, tree.child(id, i), keys[i], i);
  } else {
    // Unrolled over all N slots: a fixed trip count with one independent branch per slot. For
    // 8-wide closest-hit rays this was 1.10-1.15x faster than the loop above, which an
    // unordered (any-hit) query keeps: it was 1-5 % slower unrolled.
    TRAILBVH_UNROLL_SLOTS
    for (int i = 0; i < N; ++i)
      if (i < count && !culled(keys[i], bound)) detail::add_child<V>(ch, tree.child(id, i), keys[i], i);
  }
  return ch;
}

#if defined(TRAILBVH_USE_AVX2)
namespace detail {

// Whether traverse_step() can take an 8-wide node's children by descend_octant() (it does when
// the visitor's octant_order() says so): an ordered ray visitor with survivors8(), octant_shift()
// and octant_order() (closest hit; RayOptions::incoherent), a tree whose nodes hold boxes
// structure-of-arrays and octant orders (WideBvh<8>), and a policy with descend_octant() (the
// full stack; the trails need the sorted order, docs/TRAILS.md).
template <class Tree, class V, class Policy, class O>
inline constexpr bool kOctantDescent =
    Tree::arity == 8 && SoaNodeTree<Tree> && !UnorderedVisitor<V> &&
    requires(const Tree& t, typename Tree::NodeId n, const V& v, const float (&b)[3][8], __m256& e, Policy& p, O& obs) {
  { t.node(n).order[0] } -> std::convertible_to<std::uint32_t>;
  v.survivors8(b, b, 0.0f, 0, e);
  { v.octant_shift() } -> std::convertible_to<int>;
  { v.octant_order() } -> std::convertible_to<bool>;
  { p.descend_octant(e, e, t.node(n).order, t.node(n).child, 0, obs) } -> std::same_as<typename Tree::NodeId>;
};

// Whether traverse_step() takes an 8-wide node's children by descend_slots8(): an unordered
// (any-hit) ray visitor with survivors8(), a tree whose nodes hold boxes structure-of-arrays,
// and a policy with descend_slots8() (the full stack).
template <class Tree, class V, class Policy, class O>
inline constexpr bool kSlotDescent = Tree::arity == 8 && SoaNodeTree<Tree>&& UnorderedVisitor<V>&& requires(
                                                             const Tree& t, typename Tree::NodeId n, const V& v,
                                                             const float (&b)[3][8], __m256& e, Policy& p, O& obs) {
  v.survivors8(b, b, 0.0f, 0, e);
  { p.descend_slots8(0u, e, t.node(n).child, obs) } -> std::same_as<typename Tree::NodeId>;
};

// Sorts eight 32-bit signed integers ascending: Batcher's odd-even merge sort, 19 comparators in
// six layers of permute, min, max and blend.
TRAILBVH_HOT inline __m256i sort8_network(__m256i v) {
  auto layer = [&v](__m256i partner, auto take_max) {
    const __m256i p = _mm256_permutevar8x32_epi32(v, partner);
    v = _mm256_blend_epi32(_mm256_min_epi32(v, p), _mm256_max_epi32(v, p), decltype(take_max)::value);
  };
  layer(_mm256_setr_epi32(1, 0, 3, 2, 5, 4, 7, 6), std::integral_constant<int, 0xAA>{});
  layer(_mm256_setr_epi32(2, 3, 0, 1, 6, 7, 4, 5), std::integral_constant<int, 0xCC>{});
  layer(_mm256_setr_epi32(0, 2, 1, 3, 4, 6, 5, 7), std::integral_constant<int, 0x44>{});
  layer(_mm256_setr_epi32(4, 5, 6, 7, 0, 1, 2, 3), std::integral_constant<int, 0xF0>{});
  layer(_mm256_setr_epi32(0, 1, 4, 5, 2, 3, 6, 7), std::integral_constant<int, 0x30>{});
  layer(_mm256_setr_epi32(0, 2, 1, 4, 3, 6, 5, 7), std::integral_constant<int, 0x54>{});
  return v;
}

// The survivors of an 8-wide node's keys, sorted by a network without a branch: each key's bits
// (made to order as integers) with its slot in the lowest three, so keys within 8 ulps of each
// other tie and go by slot. The order and the culling use that same rounded key, which is the
// key rounded down by up to 7 ulps (a bound it never exceeds, so nothing is culled that the exact
// key keeps) and is what ch.key[] holds: survivors are the children whose rounded key is within
// the bound, culled ones sort last, and a shrinking bound culls a suffix of the order. That is
// all the trail needs (a fixed order per node, culling from the back), so every policy takes it.
//
// `nearest`, where given, is set to the child the sort puts first, its slot and its rounded key
// (meaningful when a child survives): the least of the same integers, by a three-step
// reduction beside the network. The next node's address then waits for that reduction and not
// for the whole sort, the permute and a store and reload of the sorted list (NearestDescentPolicy;
// far closest points took 0.74-0.93x the full stack's time, docs/RESULTS.md, "The nearest child
// beside the sorting network").
struct NearestChild {
  int slot;   // the slot of the child sorted first
  float key;  // its rounded key, ch.key[0]
};
template <class NodeId>
TRAILBVH_HOT inline Children<NodeId, 8> network_sorted_children(const float* keys, float bound, int count,
                                                                const NodeId* children,
                                                                NearestChild* nearest = nullptr) {
  const __m256i lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
  const __m256 kv = _mm256_load_ps(keys);
  // To ordered integers and back: the same xor (an involution; the sign bit is kept).
  const __m256i raw = _mm256_castps_si256(kv);
  const __m256i flip = _mm256_and_si256(_mm256_srai_epi32(raw, 31), _mm256_set1_epi32(0x7fffffff));
  const __m256i rounded = _mm256_and_si256(_mm256_xor_si256(raw, flip), _mm256_set1_epi32(~7));
  const __m256 rk = _mm256_castsi256_ps(_mm256_xor_si256(rounded, flip));
  // Live: the rounded key within the bound, the exact key a number (rounding never makes a NaN
  // one), and a used slot.
  const __m256 within =
      _mm256_and_ps(_mm256_cmp_ps(rk, _mm256_set1_ps(bound), _CMP_LE_OQ), _mm256_cmp_ps(kv, kv, _CMP_ORD_Q));
  const __m256i live =
      _mm256_and_si256(_mm256_castps_si256(within), _mm256_cmpgt_epi32(_mm256_set1_epi32(count), lane));
  const __m256i bits =
      _mm256_blendv_epi8(_mm256_or_si256(_mm256_set1_epi32(0x7ffffff8), lane), _mm256_or_si256(rounded, lane), live);
  if (nearest != nullptr) {
    // The network's first lane: the least integer (the slot in its low bits), and back to the
    // rounded key as rk is made from it (the sign bit says which xor).
    __m256i m = _mm256_min_epi32(bits, _mm256_permute2x128_si256(bits, bits, 1));
    m = _mm256_min_epi32(m, _mm256_shuffle_epi32(m, 0x4e));
    m = _mm256_min_epi32(m, _mm256_shuffle_epi32(m, 0xb1));
    const auto least = static_cast<std::uint32_t>(_mm256_cvtsi256_si32(m));
    const std::uint32_t key_bits = (least & ~7u) ^ ((least >> 31) != 0 ? 0x7fffffffu : 0u);
    nearest->slot = static_cast<int>(least & 7u);
    nearest->key = std::bit_cast<float>(key_bits);
  }
  const __m256i slot = _mm256_and_si256(sort8_network(bits), _mm256_set1_epi32(7));
  Children<NodeId, 8> ch;
  _mm256_storeu_si256(
      reinterpret_cast<__m256i*>(ch.id),
      _mm256_permutevar8x32_epi32(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(children)), slot));
  _mm256_storeu_ps(ch.key, _mm256_permutevar8x32_ps(rk, slot));
  _mm256_storeu_si256(reinterpret_cast<__m256i*>(ch.slot), slot);
  ch.count = std::popcount(static_cast<unsigned>(_mm256_movemask_ps(_mm256_castsi256_ps(live))));
  return ch;
}

}  // namespace detail
#else
namespace detail {
// Without AVX2 no traversal takes children in octant order (callers, such as
// MeshBvh::intersect(), ask whether the visitor's octant_order() is read at all).
template <class Tree, class V, class Policy, class O>
inline constexpr bool kOctantDescent = false;
}  // namespace detail
#endif

/// Starts a query: false when the tree is empty or is a single leaf whose box is culled (nothing
/// to visit), else begins `policy` and sets `id` to the root, the first node to enter.
///
/// An inner root's own box is not tested: entering the root tests its children's boxes, which lie
/// inside it, so a query that the root's box would cull finds no survivor there and ends. Testing
/// it first cost every query a scalar box test (about 70 instructions of the 900 an any-hit
/// secondary ray takes on Conference; docs/RESULTS.md, "Per-query set-up") to save one node's
/// test on the queries that miss the whole tree. Only a leaf root, whose primitives would be
/// tested next, has its box tested.
///
/// Always inlined, like traverse_step(): traverse()'s local policy stays in registers only while
/// no call takes its address.
template <TraversalTree Tree, TraversalVisitor V, class Policy, TraversalObserver O>
TRAILBVH_HOT inline bool traverse_begin(const Tree& tree, const V& vis, Policy& policy, O& obs,
                                        typename Tree::NodeId& id) {
  if (tree.empty()) return false;
  id = tree.root();
  if (tree.is_leaf(id)) {
    const Box rb = tree.root_box();
    obs.box_tests(1);
    if (culled(vis.key(rb.min, rb.max), vis.bound())) return false;
  }
  policy.begin(id);
  return true;
}

/// Enters node `id` (a leaf: its primitives go to the visitor; an inner node: the policy picks a
/// child) and sets `id` to the next node to enter; false when the traversal is over. This is
/// the loop body of traverse() and of traverse_interleaved(): one step is one node. A
/// SteeringPolicy (the 2-bit trail) is asked first at each inner node whether it knows the child
/// without testing boxes.
template <TraversalTree Tree, TraversalVisitor V, class Policy, TraversalObserver O>
requires TraversalPolicy<Policy, typename Tree::NodeId, Tree::arity, O> TRAILBVH_HOT inline bool traverse_step(
    const Tree& tree, V& vis, Policy& policy, O& obs, typename Tree::NodeId& id) {
  if (tree.is_leaf(id)) {
    obs.enter(id, true);
    const auto [first, count] = tree.leaf_range(id);
    obs.prim_tests(vis.leaf(first, count));
    if (vis.done()) return false;
  } else {
    obs.enter(id, false);
    if constexpr (SteeringPolicy<Policy>) {
      const int slot = policy.steer();
      if (slot >= 0) {
        id = tree.child(id, slot);
        return true;
      }
    }
    obs.box_tests(Tree::arity);
    typename Tree::NodeId next;
#if defined(TRAILBVH_USE_AVX2)
    if constexpr (detail::kSlotDescent<Tree, V, Policy, O>) {
      // An any-hit ray at an 8-wide node under the full stack: survivors in registers, pushed in
      // slot order without a branch per survivor.
      const auto& n = tree.node(id);
      __m256 entry;
      const __m256 live = vis.survivors8(n.lo, n.hi, vis.bound(), tree.child_count(id), entry);
      next = policy.descend_slots8(static_cast<unsigned>(_mm256_movemask_ps(live)), entry, n.child, obs);
    } else
#endif
        if constexpr (UnorderedVisitor<V> && detail::kAllKeys<Tree, V> &&
                      MaskDescentPolicy<Policy, typename Tree::NodeId, O>) {
      // The survivors go from the mask to the policy, without a Children list in between.
      alignas(32) float keys[Tree::arity];
      const int count = tree.child_count(id);
      detail::child_keys(tree, id, vis, count, keys);
      const auto parent = id;
      next = policy.descend_mask(
          survivor_mask<Tree::arity>(keys, vis.bound(), count), keys,
          [&](int slot) { return tree.child(parent, slot); }, obs);
    } else {
      bool octant = false;
#if defined(TRAILBVH_USE_AVX2)
      if constexpr (detail::kOctantDescent<Tree, V, Policy, O>) {
        if (vis.octant_order()) {
          // An incoherent closest-hit ray at an 8-wide node: survivors in registers, pushed in
          // octant order.
          const auto& n = tree.node(id);
          __m256 entry;
          const __m256 live = vis.survivors8(n.lo, n.hi, vis.bound(), tree.child_count(id), entry);
          next = policy.descend_octant(entry, live, n.order, n.child, vis.octant_shift(), obs);
          octant = true;
        }
      }
#endif
      if (!octant) {
#if defined(TRAILBVH_USE_AVX2)
        if constexpr (Tree::arity == 8 && SoaNodeTree<Tree> && detail::kAllKeys<Tree, V> && NetworkSortVisitor<V> &&
                      sizeof(typename Tree::NodeId) == 4) {
          alignas(32) float keys[8];
          const int count = tree.child_count(id);
          detail::child_keys(tree, id, vis, count, keys);
          const auto* child = tree.node(id).child;
          if constexpr (NearestDescentPolicy<Policy, typename Tree::NodeId, 8, O>) {
            detail::NearestChild nearest;
            const auto ch = detail::network_sorted_children(keys, vis.bound(), count, child, &nearest);
            next = policy.descend_nearest(ch, child[nearest.slot], nearest.key, obs);
          } else {
            next = policy.descend(detail::network_sorted_children(keys, vis.bound(), count, child), obs);
          }
        } else
#endif
          next = policy.descend(sorted_children(tree, id, vis), obs);
      }
    }
    if (next != Policy::kNone) {
      id = next;
      return true;
    }
  }
  return policy.finish(id, vis.bound(), obs);
}

/// Runs one query: walks `tree` under `policy`, reporting to `obs`, with `vis` deciding the order,
/// the culling and what leaves do.
///
/// A LocalStatePolicy (the trails) is run on a policy object of this function's own, begun here;
/// the one passed in only names the type and is left as it was. A query's policy is begun afresh
/// and nothing reads it afterwards, so no answer changes. What changes is where its registers
/// live: when traverse() is compiled out of line (the library's compiled queries), the caller's
/// object is reached through a reference, and the compiler kept every field of it in memory,
/// a load and a store per field at each node (the trail, the level, the path). In a local
/// object whose address never leaves this function they stay in registers. That was most of
/// the binary short stack's gap between the library's call and the same policy compiled in the
/// caller: binary short3 camera rays ran at 0.76-0.87x the time before (docs/RESULTS.md, "The
/// trails' state in registers"). Nothing is copied back: an aggregate copy of the local into the
/// caller's object put the fields back in memory (no instruction saved). The full stack keeps the
/// caller's object: its stack is an array in memory either way, and a local made no difference
/// to it (0.99-1.04x).
template <TraversalTree Tree, TraversalVisitor V, class Policy, TraversalObserver O = NoStats>
requires TraversalPolicy<Policy, typename Tree::NodeId, Tree::arity, O>
void traverse(const Tree& tree, V& vis, [[maybe_unused]] Policy& policy, O& obs) {
  typename Tree::NodeId id;
  if constexpr (LocalStatePolicy<Policy>) {
    Policy local;
    if (!traverse_begin(tree, vis, local, obs, id)) return;
    while (traverse_step(tree, vis, local, obs, id)) {
    }
  } else {
    if (!traverse_begin(tree, vis, policy, obs, id)) return;
    while (traverse_step(tree, vis, policy, obs, id)) {
    }
  }
}

/// The state of one query in flight in traverse_interleaved(): its visitor (empty while the slot
/// is free), its policy, the next node to enter, and which query of the batch it is. A slot
/// array is made once per batch and per thread and reused for every query that passes through.
/// Aligned to a cache line, so that slots of different threads never share one (a step writes
/// its slot's node; two threads writing one line slowed two-thread batches by a third).
template <TraversalTree Tree, TraversalVisitor V, class Policy>
struct alignas(64) InterleavedSlot {
  std::optional<V> vis;          ///< the query's visitor; empty: the slot is free
  Policy policy;                 ///< the query's traversal state
  typename Tree::NodeId node{};  ///< the next node to enter
  std::size_t query = 0;         ///< the query's position in the batch
  bool leaf_ready = false;       ///< `node` is a leaf whose primitives were prefetched last turn
};

/// Runs queries [first, last) of a batch with slots.size() of them in flight (the group size G):
/// each turn advances one query by one node (traverse_step(), the single query's loop body),
/// prefetches the node it will enter next (PrefetchTree) and moves on to the next query while
/// that memory arrives; a leaf is first prefetched (PrefetchVisitor) and entered on the query's
/// next turn. A finished query's slot takes the next query of the batch.
///
/// start(i, slot) makes query i's visitor, to run in slots[slot]; finish(i, slot, visitor) takes
/// its result. Each query runs
/// exactly the steps traverse() would run, so every answer, counter and leaf visit is the same
/// as traverse()'s, for every G; only the order in which the queries' steps interleave changes.
template <TraversalTree Tree, TraversalVisitor V, class Policy, TraversalObserver O, class Start, class Finish>
requires TraversalPolicy<Policy, typename Tree::NodeId, Tree::arity, O>
void traverse_interleaved(const Tree& tree, std::span<InterleavedSlot<Tree, V, Policy>> slots, std::size_t first,
                          std::size_t last, O& obs, Start&& start, Finish&& finish) {
  using Slot = InterleavedSlot<Tree, V, Policy>;
  const bool yield_at_leaves = PrefetchVisitor<V> && slots.size() > 1;
  std::size_t next = first;
  // Fills slot s with the next query that has a node to enter; false when the batch is exhausted.
  auto fill = [&](Slot& s) {
    const auto slot = static_cast<std::size_t>(&s - slots.data());
    while (next < last) {
      const std::size_t i = next++;
      s.vis.emplace(start(i, slot));
      s.query = i;
      s.leaf_ready = false;
      if (traverse_begin(tree, *s.vis, s.policy, obs, s.node)) {
        if constexpr (PrefetchTree<Tree>) tree.prefetch(s.node);
        return true;
      }
      finish(i, slot, *s.vis);
    }
    s.vis.reset();
    return false;
  };
  std::size_t live = 0;
  for (Slot& s : slots) {
    if (!fill(s)) break;
    ++live;
  }
  // Round robin over the slots in flight; a finished query's slot is refilled, and left empty
  // (skipped) once the batch has no queries left.
  const std::size_t used = live;
  while (live > 0) {
    for (std::size_t k = 0; k < used; ++k) {
      Slot& s = slots[k];
      if (!s.vis) continue;
      if constexpr (PrefetchVisitor<V>) {
        if (yield_at_leaves && !s.leaf_ready && tree.is_leaf(s.node)) {
          const auto [f, c] = tree.leaf_range(s.node);
          s.vis->prefetch(f, c);
          s.leaf_ready = true;
          continue;
        }
      }
      s.leaf_ready = false;
      if (traverse_step(tree, *s.vis, s.policy, obs, s.node)) {
        if constexpr (PrefetchTree<Tree>) tree.prefetch(s.node);
        continue;
      }
      finish(s.query, k, *s.vis);
      if (!fill(s)) --live;
    }
  }
}

/// traverse() without counters.
template <TraversalTree Tree, TraversalVisitor V, class Policy>
void traverse(const Tree& tree, V& vis, Policy& policy) {
  NoStats none;
  traverse(tree, vis, policy, none);
}

}  // namespace trailbvh
