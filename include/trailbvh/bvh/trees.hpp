#pragma once
// The trees of one index: the binary SAH tree, and the 4- or 8-wide tree collapsed from it when
// BuildOptions::arity asks for one. Both share one primitive order.
#include <span>
#include <string>

#include "trailbvh/bvh/build.hpp"
#include "trailbvh/bvh/wide_bvh.hpp"
#include "trailbvh/error.hpp"

namespace trailbvh {

/// The trees of one index: the binary SAH tree, and the 4- or 8-wide tree collapsed from it when
/// BuildOptions::arity asks for one. Both share one primitive order.
class Trees {
 public:
  Trees() = default;
  /// Builds the binary tree (build_bvh) and, for arity 4 or 8, the wide tree collapsed from it.
  /// Throws InvalidInput for an arity other than 2, 4 or 8, and whatever build_bvh throws.
  Trees(std::span<const Box> bounds, std::span<const Vec3> centroids, const BuildOptions& o) : arity_(o.arity) {
    if (o.arity != 2 && o.arity != 4 && o.arity != 8)
      throw InvalidInput("arity must be 2, 4 or 8 (got " + std::to_string(o.arity) + ")");
    binary_ = build_bvh(bounds, centroids, o);
    if (o.arity == 4) wide4_ = collapse<4>(binary_);
    if (o.arity == 8) wide8_ = collapse<8>(binary_);
  }

  /// The arity queries use unless a policy type says otherwise.
  [[nodiscard]] int arity() const { return arity_; }
  /// The binary SAH tree, built for every arity.
  [[nodiscard]] const Bvh& binary() const { return binary_; }
  /// The tree of arity N: the binary one always, a wide one when it was built.
  template <int N>
  [[nodiscard]] const auto& get() const {
    if constexpr (N == 2) {
      return binary_;
    } else {
      static_assert(N == 4 || N == 8, "arity must be 2, 4 or 8");
      if (arity_ != N)
        throw InvalidInput("this index has no " + std::to_string(N) + "-wide tree (built with arity " +
                           std::to_string(arity_) + ")");
      if constexpr (N == 4)
        return wide4_;
      else
        return wide8_;
    }
  }
  /// f(tree) for the tree of the built arity.
  template <class F>
  decltype(auto) visit(F&& f) const {
    if (arity_ == 4) return f(wide4_);
    if (arity_ == 8) return f(wide8_);
    return f(binary_);
  }

  /// Heap bytes the trees hold (their vectors' capacities): the binary tree's nodes and primitive
  /// order, and the wide tree's nodes and leaves when one was built.
  [[nodiscard]] std::size_t memory_bytes() const {
    return binary_.nodes.capacity() * sizeof(BvhNode) + binary_.prim_index.capacity() * sizeof(std::uint32_t) +
           wide4_.nodes.capacity() * sizeof(WideNode<4>) + wide4_.leaves.capacity() * sizeof(WideLeaf) +
           wide8_.nodes.capacity() * sizeof(WideNode<8>) + wide8_.leaves.capacity() * sizeof(WideLeaf);
  }

 private:
  int arity_ = 2;
  Bvh binary_;
  WideBvh<4> wide4_;
  WideBvh<8> wide8_;
};

}  // namespace trailbvh
