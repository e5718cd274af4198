#pragma once
// The trees of one index: the binary SAH tree, and the 4- or 8-wide tree collapsed from it when
// BuildOptions::arity asks for one (quantised when BuildOptions::quantize does). All share one
// primitive order.
#include <span>
#include <string>

#include "trailbvh/bvh/build.hpp"
#include "trailbvh/bvh/quantized_bvh.hpp"
#include "trailbvh/bvh/wide_bvh.hpp"
#include "trailbvh/error.hpp"

namespace trailbvh {

/// The trees of one index: the binary SAH tree, and the 4- or 8-wide tree collapsed from it when
/// BuildOptions::arity asks for one, kept either as it is or quantised (BuildOptions::quantize).
/// All share one primitive order.
class Trees {
 public:
  Trees() = default;
  /// Builds the binary tree (build_bvh) and, for arity 4 or 8, the wide tree collapsed from it,
  /// quantised when o.quantize (the unquantised wide tree is then not kept). Throws InvalidInput
  /// for an arity other than 2, 4 or 8, for quantize at arity 2, and whatever build_bvh throws.
  Trees(std::span<const Box> bounds, std::span<const Vec3> centroids, const BuildOptions& o)
      : Trees((check(o), build_bvh(bounds, centroids, o)), o) {}
  /// The same from a binary tree built already (build_triangle_bvh, for spatial splits). With
  /// `prim_area` (each primitive's area, for a triangle mesh) and o.occlusion_order, the wide
  /// tree's children are ordered for any-hit queries (order_for_occlusion()) before it is
  /// quantised.
  Trees(Bvh binary, const BuildOptions& o, std::span<const float> prim_area = {})
      : arity_(o.arity), quantized_(o.quantize) {
    check(o);
    binary_ = std::move(binary);
    const bool greedy4 = o.arity == 4 && o.wide_collapse == WideCollapse::greedy;
    const auto wide_leaf = static_cast<std::uint32_t>(o.wide_leaf_size > 0 ? o.wide_leaf_size : greedy4 ? 1 : 8);
    const bool order = o.occlusion_order && !prim_area.empty();
    if (o.arity == 4) {
      wide4_ = collapse<4>(binary_, wide_leaf, o.wide_collapse);
      if (order) order_for_occlusion(wide4_, binary_, prim_area);
      if (o.quantize) quant4_ = quantize(std::exchange(wide4_, {}));
    }
    if (o.arity == 8) {
      wide8_ = collapse<8>(binary_, wide_leaf, o.wide_collapse);
      if (order) order_for_occlusion(wide8_, binary_, prim_area);
      if (o.quantize) quant8_ = quantize(std::exchange(wide8_, {}));
    }
  }
  /// Throws InvalidInput for the tree options Trees checks (arity, quantize, wide_leaf_size,
  /// wide_collapse);
  /// call it before a long build to fail first.
  static void check(const BuildOptions& o) {
    if (o.arity != 2 && o.arity != 4 && o.arity != 8)
      throw InvalidInput("arity must be 2, 4 or 8 (got " + std::to_string(o.arity) + ")");
    if (o.quantize && o.arity == 2) throw InvalidInput("quantize needs a wide tree: arity 4 or 8 (got arity 2)");
    if (o.wide_leaf_size < 0)
      throw InvalidInput("wide_leaf_size must be >= 0 (got " + std::to_string(o.wide_leaf_size) + ")");
    if (o.wide_collapse != WideCollapse::sah && o.wide_collapse != WideCollapse::greedy)
      throw InvalidInput("wide_collapse must be WideCollapse::sah or WideCollapse::greedy (got " +
                         std::to_string(static_cast<int>(o.wide_collapse)) + ")");
  }

  /// Packs the leaf positions into blocks of `block` (pack_leaves()), by the leaves of the tree
  /// the index queries by default: the wide one when there is one, else the binary tree's.
  void pack_leaves(std::uint32_t block) {
    std::vector<WideLeaf>* wide = nullptr;
    if (arity_ == 4) wide = quantized_ ? &quant4_.leaves : &wide4_.leaves;
    if (arity_ == 8) wide = quantized_ ? &quant8_.leaves : &wide8_.leaves;
    trailbvh::pack_leaves(binary_, wide, block);
  }

  /// The arity queries use unless a policy type says otherwise.
  [[nodiscard]] int arity() const { return arity_; }
  /// Whether the wide tree is quantised (BuildOptions::quantize).
  [[nodiscard]] bool quantized() const { return quantized_; }
  /// The binary SAH tree, built for every arity.
  [[nodiscard]] const Bvh& binary() const { return binary_; }
  /// The tree of arity N: the binary one always, an unquantised wide one when it was built (else
  /// InvalidInput).
  template <int N>
  [[nodiscard]] const auto& get() const {
    if constexpr (N == 2) {
      return binary_;
    } else {
      static_assert(N == 4 || N == 8, "arity must be 2, 4 or 8");
      check_wide(N, false);
      if constexpr (N == 4)
        return wide4_;
      else
        return wide8_;
    }
  }
  /// The quantised tree of arity N (4 or 8) when it was built, else InvalidInput.
  template <int N>
  [[nodiscard]] const QuantizedWideBvh<N>& get_quantized() const {
    static_assert(N == 4 || N == 8, "quantised trees are 4 or 8 wide");
    check_wide(N, true);
    if constexpr (N == 4)
      return quant4_;
    else
      return quant8_;
  }
  /// f(tree) for the tree of arity N that was built: the binary one for N = 2, else the wide one,
  /// quantised or not (InvalidInput when the index has no N-wide tree).
  template <int N, class F>
  decltype(auto) visit_arity(F&& f) const {
    if constexpr (N == 2) {
      return f(binary_);
    } else {
      if (quantized_) return f(get_quantized<N>());
      return f(get<N>());
    }
  }
  /// f(tree) for the tree of the built arity.
  template <class F>
  TRAILBVH_HOT decltype(auto) visit(F&& f) const {
    if (arity_ == 4) return quantized_ ? f(quant4_) : f(wide4_);
    if (arity_ == 8) return quantized_ ? f(quant8_) : f(wide8_);
    return f(binary_);
  }

  /// Heap bytes the trees hold (their vectors' capacities): the binary tree's nodes and primitive
  /// order, and the wide tree's nodes and leaves when one was built.
  [[nodiscard]] std::size_t memory_bytes() const {
    return binary_.nodes.capacity() * sizeof(BvhNode) + binary_.prim_index.capacity() * sizeof(std::uint32_t) +
           wide4_.nodes.capacity() * sizeof(WideNode<4>) + wide4_.leaves.capacity() * sizeof(WideLeaf) +
           wide8_.nodes.capacity() * sizeof(WideNode<8>) + wide8_.leaves.capacity() * sizeof(WideLeaf) +
           quant4_.nodes.capacity() * sizeof(QuantizedWideNode<4>) + quant4_.leaves.capacity() * sizeof(WideLeaf) +
           quant8_.nodes.capacity() * sizeof(QuantizedWideNode<8>) + quant8_.leaves.capacity() * sizeof(WideLeaf);
  }

 private:
  // Inlined where a query picks its tree (once per query); the throw is kept out of line.
  void check_wide(int n, bool quantized) const {
    if (arity_ != n || quantized_ != quantized) [[unlikely]]
      no_such_tree(n);
  }
  [[noreturn, gnu::cold, gnu::noinline]] void no_such_tree(int n) const {
    if (arity_ != n)
      throw InvalidInput("this index has no " + std::to_string(n) + "-wide tree (built with arity " +
                         std::to_string(arity_) + ")");
    throw InvalidInput(std::string("this index's ") + std::to_string(n) + "-wide tree is " +
                       (quantized_ ? "quantised" : "not quantised"));
  }

  int arity_ = 2;
  bool quantized_ = false;
  Bvh binary_;
  WideBvh<4> wide4_;
  WideBvh<8> wide8_;
  QuantizedWideBvh<4> quant4_;
  QuantizedWideBvh<8> quant8_;
};

}  // namespace trailbvh
