#pragma once
// The traversal loop, written once for every tree and query. A visitor says how far a box is,
// what a leaf does and what the current bound is; a policy owns the traversal state (stack,
// trail); the tree says what a node's children are. The engine combines them.
#include <cstdint>
#include <utility>

#include "trailbvh/bvh/bvh.hpp"
#include "trailbvh/bvh/wide_bvh.hpp"
#include "trailbvh/traversal/concepts.hpp"
#include "trailbvh/traversal/stats.hpp"

namespace trailbvh {

namespace detail {

// Inserts a child keeping ascending key, ties by insertion (= child slot) order.
template <class NodeId, int Arity>
inline void insert_sorted(Children<NodeId, Arity>& ch, NodeId id, float key, int slot) {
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

/// A visitor that declares `static constexpr bool kUnordered = true` (any hit: every surviving
/// child is searched until the first hit, in whatever order) gets its survivors in slot order,
/// without sorting. The order is still fixed per node, which is all the trail needs.
template <class V>
inline constexpr bool unordered = requires { requires V::kUnordered; };

template <class V, class NodeId, int Arity>
inline void add_child(Children<NodeId, Arity>& ch, NodeId id, float key, int slot) {
  if constexpr (unordered<V>) {
    ch.key[ch.count] = key;
    ch.id[ch.count] = id;
    ch.slot[ch.count] = slot;
    ++ch.count;
  } else {
    insert_sorted(ch, id, key, slot);
  }
}

}  // namespace detail

// ---- what the engine asks of a tree: binary ----------------------------------------------------

inline bool is_leaf(const Bvh& t, Bvh::NodeId id) { return t.nodes[id].is_leaf(); }
inline std::pair<std::uint32_t, std::uint32_t> leaf_range(const Bvh& t, Bvh::NodeId id) {
  return {t.nodes[id].index, t.nodes[id].count};
}
inline Box root_box(const Bvh& t) { return t.nodes[0].box(); }
inline Bvh::NodeId child_of(const Bvh& t, Bvh::NodeId id, int slot) {
  return t.nodes[id].index + static_cast<std::uint32_t>(slot);
}

/// The children of an inner node, tested against the visitor and sorted.
template <TraversalVisitor V>
inline Children<Bvh::NodeId, 2> sorted_children(const Bvh& bvh, Bvh::NodeId id, const V& vis) {
  const BvhNode& n = bvh.nodes[id];
  Children<Bvh::NodeId, 2> ch;
  const float bound = vis.bound();
  const BvhNode& a = bvh.nodes[n.index];
  const BvhNode& b = bvh.nodes[n.index + 1];
  const float ka = vis.key(a.lo, a.hi);
  const float kb = vis.key(b.lo, b.hi);
  if (!culled(ka, bound)) detail::add_child<V>(ch, n.index, ka, 0);
  if (!culled(kb, bound)) detail::add_child<V>(ch, n.index + 1, kb, 1);
  return ch;
}

// ---- what the engine asks of a tree: 4 and 8 wide ----------------------------------------------

template <int N>
inline bool is_leaf(const WideBvh<N>&, std::uint32_t id) { return WideBvh<N>::is_leaf(id); }
template <int N>
inline std::pair<std::uint32_t, std::uint32_t> leaf_range(const WideBvh<N>& t, std::uint32_t id) {
  const WideLeaf& l = t.leaf(id);
  return {l.first, l.count};
}
template <int N>
inline Box root_box(const WideBvh<N>& t) { return t.root_box; }
template <int N>
inline std::uint32_t child_of(const WideBvh<N>& t, std::uint32_t id, int slot) {
  return t.nodes[id].child[slot];
}

/// All children of a wide node in one test (the visitor's `keys`, when it has one), then sorted
/// (unless the visitor is unordered).
template <int N, TraversalVisitor V>
inline Children<std::uint32_t, N> sorted_children(const WideBvh<N>& t, std::uint32_t id, const V& vis) {
  const WideNode<N>& n = t.nodes[id];
  alignas(32) float keys[N];
  if constexpr (requires { vis.template keys<N>(n.lo, n.hi, keys); }) {
    vis.template keys<N>(n.lo, n.hi, keys);
  } else {
    for (int i = 0; i < N; ++i)
      keys[i] = vis.key(Vec3(n.lo[0][i], n.lo[1][i], n.lo[2][i]), Vec3(n.hi[0][i], n.hi[1][i], n.hi[2][i]));
  }
  const float bound = vis.bound();
  Children<std::uint32_t, N> ch;
  for (int i = 0; i < static_cast<int>(n.count); ++i)
    if (!culled(keys[i], bound)) detail::add_child<V>(ch, n.child[i], keys[i], i);
  return ch;
}

// ---- the loop ------------------------------------------------------------------------------------

/// Runs one query: walks `tree` under `policy`, reporting to `obs`, with `vis` deciding the order,
/// the culling and what leaves do. A policy that can steer (the 2-bit trail) is asked first at
/// each inner node whether it knows the child without testing boxes.
template <class Tree, TraversalVisitor V, class Policy, TraversalObserver O = NoStats>
  requires TraversalPolicy<Policy, std::uint32_t, Tree::arity, O>
void traverse(const Tree& tree, V& vis, Policy& policy, O& obs) {
  if (tree.empty()) return;
  const Box rb = root_box(tree);
  obs.box_tests(1);
  if (culled(vis.key(rb.min, rb.max), vis.bound())) return;
  std::uint32_t id = tree.root();
  policy.begin(id);
  for (;;) {
    if (is_leaf(tree, id)) {
      obs.enter(id, true);
      const auto [first, count] = leaf_range(tree, id);
      obs.prim_tests(vis.leaf(first, count));
      if (vis.done()) return;
    } else {
      obs.enter(id, false);
      if constexpr (Policy::kSteers) {
        const int slot = policy.steer();
        if (slot >= 0) {
          id = child_of(tree, id, slot);
          continue;
        }
      }
      obs.box_tests(Tree::arity);
      const std::uint32_t next = policy.descend(sorted_children(tree, id, vis), obs);
      if (next != Policy::kNone) {
        id = next;
        continue;
      }
    }
    if (!policy.finish(id, vis.bound(), obs)) return;
  }
}

template <class Tree, TraversalVisitor V, class Policy>
void traverse(const Tree& tree, V& vis, Policy& policy) {
  NoStats none;
  traverse(tree, vis, policy, none);
}

}  // namespace trailbvh
