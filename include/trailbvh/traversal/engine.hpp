#pragma once
/// @file
/// The traversal loop, written once for every tree and query. A visitor says how far a box is,
/// what a leaf does and what the current bound is; a policy owns the traversal state (stack,
/// trail); the tree says what a node's children are (TraversalTree). The engine combines them.
#include <cstdint>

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

// Adds a surviving child: sorted, or in slot order for an UnorderedVisitor.
template <class V, class NodeId, int Arity>
inline void add_child(Children<NodeId, Arity>& ch, NodeId id, float key, int slot) {
  if constexpr (UnorderedVisitor<V>) {
    ch.key[ch.count] = key;
    ch.id[ch.count] = id;
    ch.slot[ch.count] = slot;
    ++ch.count;
  } else {
    insert_sorted(ch, id, key, slot);
  }
}

}  // namespace detail

/// The children of an inner node `id`, tested against the visitor and sorted (unless the visitor
/// is unordered). A wide node is tested in one call when the tree stores its boxes
/// structure-of-arrays and the visitor has WideKeys; otherwise each child box is keyed in turn.
template <TraversalTree Tree, TraversalVisitor V>
inline Children<typename Tree::NodeId, Tree::arity> sorted_children(const Tree& tree, typename Tree::NodeId id,
                                                                    const V& vis) {
  constexpr int N = Tree::arity;
  alignas(32) float keys[N];
  const int count = tree.child_count(id);
  if constexpr (SoaNodeTree<Tree> && WideKeysVisitor<V, N>) {
    const auto& n = tree.node(id);
    vis.template keys<N>(n.lo, n.hi, keys);
  } else {
    for (int i = 0; i < count; ++i) {
      const Box b = tree.child_box(id, i);
      keys[i] = vis.key(b.min, b.max);
    }
  }
  const float bound = vis.bound();
  Children<typename Tree::NodeId, N> ch;
  for (int i = 0; i < count; ++i)
    if (!culled(keys[i], bound)) detail::add_child<V>(ch, tree.child(id, i), keys[i], i);
  return ch;
}

/// Runs one query: walks `tree` under `policy`, reporting to `obs`, with `vis` deciding the order,
/// the culling and what leaves do. A SteeringPolicy (the 2-bit trail) is asked first at each inner
/// node whether it knows the child without testing boxes.
template <TraversalTree Tree, TraversalVisitor V, class Policy, TraversalObserver O = NoStats>
requires TraversalPolicy<Policy, typename Tree::NodeId, Tree::arity, O>
void traverse(const Tree& tree, V& vis, Policy& policy, O& obs) {
  if (tree.empty()) return;
  const Box rb = tree.root_box();
  obs.box_tests(1);
  if (culled(vis.key(rb.min, rb.max), vis.bound())) return;
  typename Tree::NodeId id = tree.root();
  policy.begin(id);
  for (;;) {
    if (tree.is_leaf(id)) {
      obs.enter(id, true);
      const auto [first, count] = tree.leaf_range(id);
      obs.prim_tests(vis.leaf(first, count));
      if (vis.done()) return;
    } else {
      obs.enter(id, false);
      if constexpr (SteeringPolicy<Policy>) {
        const int slot = policy.steer();
        if (slot >= 0) {
          id = tree.child(id, slot);
          continue;
        }
      }
      obs.box_tests(Tree::arity);
      const auto next = policy.descend(sorted_children(tree, id, vis), obs);
      if (next != Policy::kNone) {
        id = next;
        continue;
      }
    }
    if (!policy.finish(id, vis.bound(), obs)) return;
  }
}

/// traverse() without counters.
template <TraversalTree Tree, TraversalVisitor V, class Policy>
void traverse(const Tree& tree, V& vis, Policy& policy) {
  NoStats none;
  traverse(tree, vis, policy, none);
}

}  // namespace trailbvh
