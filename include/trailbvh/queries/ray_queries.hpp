#pragma once
/// @file
/// Ray visitors: closest hit and any hit (occlusion) on triangles stored in leaf order, four to a
/// TriangleBlock.
#include <cmath>
#include <concepts>
#include <cstdint>
#include <limits>

#include "trailbvh/bvh/prefetch.hpp"
#include "trailbvh/geometry/ray.hpp"
#include "trailbvh/geometry/wide_box.hpp"
#include "trailbvh/geometry/triangle.hpp"
#include "trailbvh/traversal/concepts.hpp"

namespace trailbvh {

/// Prefetches the blocks that hold leaf positions [first, first + count) (count > 0).
inline void prefetch_blocks(const TriangleBlock* blocks, std::uint32_t first, std::uint32_t count) {
  const std::uint32_t b = first >> 2, last = (first + count - 1) >> 2;
  prefetch_bytes(blocks + b, (last - b + 1) * sizeof(TriangleBlock));
}

/// The closest hit of a ray: prim = -1 for a miss.
struct Hit {
  std::int32_t prim = -1;                            ///< the primitive hit, -1 for a miss
  float t = std::numeric_limits<float>::infinity();  ///< ray parameter of the hit point
  float u = 0.0f,                                    ///< barycentric weight of v1: point = (1 - u - v) v0 + u v1 + v v2
      v = 0.0f;                                      ///< barycentric weight of v2
  /// True for a hit.
  explicit operator bool() const { return prim >= 0; }
};

/// What a ray visitor is made from: a Ray, whose RayData it then precomputes in place (one
/// copy of the 64-byte RayData fewer a query than from a RayData), or a RayData made earlier.
template <class R>
concept RayInput = std::same_as<R, Ray> || std::same_as<R, RayData>;

/// The ordering keys of every ray query: the entry distance into a box (one box, or all the
/// boxes of a wide node at once), which does not depend on the current tmax.
class RayKeys {
 public:
  /// Keys for `ray`.
  template <RayInput R>
  TRAILBVH_HOT explicit RayKeys(const R& ray) : ray_(ray) {}
  /// The ray's entry distance into the box [lo, hi] (ray_box_entry()); NaN when it misses.
  [[nodiscard]] TRAILBVH_HOT float key(const Vec3& lo, const Vec3& hi) const { return ray_box_entry(ray_, lo, hi); }
  /// The entry distances into the N structure-of-arrays boxes of a wide node, written to `out`.
  template <int N>
  TRAILBVH_HOT void keys(const float (&lo)[3][N], const float (&hi)[3][N], float* out) const {
    ray_box_entries<N>(ray_, lo, hi, out);
  }
#if defined(TRAILBVH_USE_AVX)
  /// The entry distances into an 8-wide node's boxes (`entry`) and its survivors under `bound` as
  /// a lane mask (simd::ray8_survivors()): what keys<8>() and culling give, in registers.
  TRAILBVH_HOT __m256 survivors8(const float (&lo)[3][8], const float (&hi)[3][8], float bound, int count,
                                 __m256& entry) const {
    return simd::ray8_survivors(ray_, lo, hi, bound, count, entry);
  }
#endif

 protected:
  RayData ray_;  ///< the query ray
};

/// Closest hit: the hit of smallest t in [tmin, tmax]; equal t keeps the lowest primitive index.
/// The culling bound is widen_bound(t) of the closest hit so far, so a box is never culled by the
/// rounding of its own slab test when it holds that hit (the child we are inside never
/// disappears on a restart).
class ClosestHitVisitor : public RayKeys {
 public:
  /// A query for `ray` over the triangles in `blocks` (leaf position i: block_triangle(blocks,
  /// i)), whose primitive indices are `prims` (one per leaf position). `octant_order`: take
  /// 8-wide nodes' children in octant order where the policy can (octant_order()).
  template <RayInput R>
  TRAILBVH_HOT ClosestHitVisitor(const R& ray, const TriangleBlock* blocks, const std::uint32_t* prims,
                                 bool octant_order = false)
      : RayKeys(ray), blocks_(blocks), prims_(prims), bound_(widen_bound(ray.tmax)), octant_order_(octant_order) {
    hit_.t = ray.tmax;
    if (octant_order)  // only the octant descent reads it: no set-up for sorted queries
      for (int a = 0; a < 3; ++a) octant_shift_ += 3 * (static_cast<int>(!std::signbit(ray_.inv_direction[a])) << a);
  }

  /// The shift that brings this ray's octant to the low bits of an 8-wide node's order fields
  /// (WideNode::order): 3 o, bit a of o set where direction[a] >= 0 (-0 too: the sign of the
  /// inverse direction the slab test uses, +inf for a zero component). Set when octant_order().
  [[nodiscard]] int octant_shift() const { return octant_shift_; }

  /// Whether an 8-wide node's children go in octant order, unsorted, under a policy with
  /// descend_octant() (the full stack; RayOptions::incoherent), rather than sorted.
  [[nodiscard]] bool octant_order() const { return octant_order_; }

  /// The culling bound: widen_bound() of the closest hit's t so far (of tmax before any hit).
  [[nodiscard]] float bound() const { return bound_; }
  /// Always false: the closest hit needs the whole traversal.
  [[nodiscard]] bool done() const { return false; }

  /// Prefetches the triangles at leaf positions [first, first + count) (trailbvh::PrefetchVisitor).
  void prefetch(std::uint32_t first, std::uint32_t count) const { prefetch_blocks(blocks_, first, count); }
  /// Intersects the triangles at leaf positions [first, first + count); returns count.
  TRAILBVH_HOT std::uint32_t leaf(std::uint32_t first, std::uint32_t count) {
    candidate_triangles(ray_, blocks_, first, count, [&](std::uint32_t k, const EdgeWeights& e) {
      const std::uint32_t i = first + k;
      const LeafTriangle tri = block_triangle(blocks_, i);
      const auto h = hit_from_edges(ray_, tri.v0, tri.v1, tri.v2, e, hit_.t);
      if (!h) return false;
      const auto prim = static_cast<std::int32_t>(prims_[i]);
      if (h->t < hit_.t || hit_.prim < 0 || prim < hit_.prim) {
        hit_ = Hit{prim, h->t, h->u, h->v};
        bound_ = widen_bound(h->t);
      }
      return false;
    });
    return count;
  }

  /// The closest hit found (prim = -1 for a miss).
  [[nodiscard]] const Hit& hit() const { return hit_; }

 private:
  const TriangleBlock* blocks_;
  const std::uint32_t* prims_;
  Hit hit_;
  float bound_;
  bool octant_order_;
  int octant_shift_ = 0;
};

/// Any hit: is there a hit with t in [tmin, tmax]? Stops at the first one found.
class AnyHitVisitor : public RayKeys {
 public:
  /// Any hit ends the query, so children are searched in slot order, unsorted.
  static constexpr bool kUnordered = true;
  /// A query for `ray` over the triangles in `blocks` (leaf position i: block_triangle(blocks, i)).
  template <RayInput R>
  TRAILBVH_HOT AnyHitVisitor(const R& ray, const TriangleBlock* blocks)
      : RayKeys(ray), blocks_(blocks), bound_(widen_bound(ray.tmax)) {}

  /// The culling bound: widen_bound() of the ray's tmax; it never changes.
  [[nodiscard]] float bound() const { return bound_; }
  /// True once a hit is found: it ends the traversal.
  [[nodiscard]] bool done() const { return found_; }

  /// Prefetches the triangles at leaf positions [first, first + count) (trailbvh::PrefetchVisitor).
  void prefetch(std::uint32_t first, std::uint32_t count) const { prefetch_blocks(blocks_, first, count); }
  /// Intersects the triangles at leaf positions [first, first + count) up to the first hit;
  /// returns the number tested.
  TRAILBVH_HOT std::uint32_t leaf(std::uint32_t first, std::uint32_t count) {
    const std::uint32_t k =
        candidate_triangles(ray_, blocks_, first, count, [&](std::uint32_t j, const EdgeWeights& e) {
          const LeafTriangle tri = block_triangle(blocks_, first + j);
          return hit_from_edges(ray_, tri.v0, tri.v1, tri.v2, e, ray_.tmax).has_value();
        });
    if (k == count) return count;
    found_ = true;
    return k + 1;
  }

  /// Whether a hit was found.
  [[nodiscard]] bool found() const { return found_; }

 private:
  const TriangleBlock* blocks_;
  float bound_;
  bool found_ = false;
};

}  // namespace trailbvh
