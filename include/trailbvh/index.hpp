#pragma once
/// @file
/// What MeshBvh and PointBvh share: the trees of one index and the choice of tree for a policy.
#include <utility>

#include "trailbvh/bvh/build.hpp"
#include "trailbvh/bvh/trees.hpp"

namespace trailbvh {

/// The trees of an index (the binary SAH tree, and the 4- or 8-wide one when BuildOptions::arity
/// asks for it), shared by MeshBvh and PointBvh. Queries under a run-time Traversal are dispatched
/// in the compiled library (src/dispatch.hpp); the generic query forms pick the tree of their
/// policy's arity with tree_for().
class IndexTrees {
 public:
  /// The binary tree (always built).
  [[nodiscard]] const Bvh& bvh() const { return trees_.binary(); }
  /// All trees.
  [[nodiscard]] const Trees& trees() const { return trees_; }
  /// The arity the everyday query forms use: BuildOptions::arity at build time.
  [[nodiscard]] int arity() const { return trees_.arity(); }

 protected:
  IndexTrees() = default;
  /// f(tree) for the tree of arity Arity: the binary one always, the wide one (quantised or not)
  /// when it was built (else InvalidInput).
  template <int Arity, class F>
  decltype(auto) with_tree(F&& f) const {
    return trees_.template visit_arity<Arity>(std::forward<F>(f));
  }
  Trees trees_;  ///< built by the derived index
};

}  // namespace trailbvh
