#pragma once
// The traversal loop, written once. A visitor says how far a box is, what a leaf does and what the
// current bound is; a policy owns the traversal state (stack, trail); the engine combines them.
#include <cstdint>

#include "trailbvh/bvh/bvh.hpp"
#include "trailbvh/traversal/concepts.hpp"
#include "trailbvh/traversal/stats.hpp"

namespace trailbvh {

namespace detail {

// Inserts (id, key) into ch keeping ascending key, ties by insertion (= child index) order.
template <class NodeId, int Arity>
inline void insert_sorted(Children<NodeId, Arity>& ch, NodeId id, float key) {
  int i = ch.count++;
  while (i > 0 && key < ch.key[i - 1]) {
    ch.key[i] = ch.key[i - 1];
    ch.id[i] = ch.id[i - 1];
    --i;
  }
  ch.key[i] = key;
  ch.id[i] = id;
}

}  // namespace detail

/// Children of an inner node of the binary BVH, tested against the visitor and sorted.
template <TraversalVisitor V>
inline Children<Bvh::NodeId, 2> sorted_children(const Bvh& bvh, const BvhNode& n, const V& vis) {
  Children<Bvh::NodeId, 2> ch;
  const float bound = vis.bound();
  const BvhNode& a = bvh.nodes[n.index];
  const BvhNode& b = bvh.nodes[n.index + 1];
  const float ka = vis.key(a.lo, a.hi);
  const float kb = vis.key(b.lo, b.hi);
  const bool ia = !culled(ka, bound), ib = !culled(kb, bound);
  if (ia && ib) {
    const bool swap = kb < ka;  // a tie keeps child 0 first
    ch.count = 2;
    ch.id[0] = swap ? n.index + 1 : n.index;
    ch.id[1] = swap ? n.index : n.index + 1;
    ch.key[0] = swap ? kb : ka;
    ch.key[1] = swap ? ka : kb;
  } else if (ia || ib) {
    ch.count = 1;
    ch.id[0] = ia ? n.index : n.index + 1;
    ch.key[0] = ia ? ka : kb;
  }
  return ch;
}

/// Runs one query: walks `tree` under `policy`, reporting to `obs`, with `vis` deciding the order,
/// the culling and what leaves do.
template <TraversalVisitor V, class Policy, TraversalObserver O = NoStats>
  requires TraversalPolicy<Policy, Bvh::NodeId, Bvh::arity, O>
void traverse(const Bvh& tree, V& vis, Policy& policy, O& obs) {
  if (tree.empty()) return;
  const BvhNode& root = tree.node(tree.root());
  obs.box_tests(1);
  if (culled(vis.key(root.lo, root.hi), vis.bound())) return;
  Bvh::NodeId id = tree.root();
  policy.begin(id);
  for (;;) {
    const BvhNode& n = tree.node(id);
    if (n.is_leaf()) {
      obs.enter(id, true);
      obs.prim_tests(vis.leaf(n.index, n.count));
      if (vis.done()) return;
    } else {
      obs.enter(id, false);
      obs.box_tests(Bvh::arity);
      const Bvh::NodeId next = policy.descend(sorted_children(tree, n, vis), obs);
      if (next != Policy::kNone) {
        id = next;
        continue;
      }
    }
    if (!policy.finish(id, vis.bound(), obs)) return;
  }
}

template <TraversalVisitor V, class Policy>
void traverse(const Bvh& tree, V& vis, Policy& policy) {
  NoStats none;
  traverse(tree, vis, policy, none);
}

}  // namespace trailbvh
