#pragma once
// The run-time choice of tree and traversal, compiled here once for every index query: a user's
// file that calls MeshBvh::intersect or PointBvh::knn instantiates no policy.
#include <type_traits>

#include "trailbvh/bvh/trees.hpp"
#include "trailbvh/traversal/select.hpp"

namespace trailbvh::detail {

/// Runs q(tree, policy, observer) on the built arity's tree under traversal t, counting into
/// *stats when given (see run_query).
template <class Q>
decltype(auto) dispatch(const Trees& trees, Traversal t, TraversalStats* stats, Q&& q) {
  return trees.visit([&](const auto& tree) {
    constexpr int arity = std::remove_cvref_t<decltype(tree)>::arity;
    return run_query<arity>(t, stats, [&](auto& policy, auto& obs) { return q(tree, policy, obs); });
  });
}

}  // namespace trailbvh::detail
