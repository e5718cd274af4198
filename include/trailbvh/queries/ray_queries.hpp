#pragma once
// Ray visitors: closest hit and any hit (occlusion) on triangles stored in leaf order.
#include <cstdint>
#include <limits>

#include "trailbvh/geometry/ray.hpp"
#include "trailbvh/geometry/wide_box.hpp"
#include "trailbvh/geometry/triangle.hpp"
#include "trailbvh/traversal/concepts.hpp"

namespace trailbvh {

/// A triangle as the traversal reads it: the three vertices, in leaf order.
struct LeafTriangle {
  Vec3 v0, v1, v2;
};

/// The closest hit of a ray: prim = -1 for a miss.
struct Hit {
  std::int32_t prim = -1;
  float t = std::numeric_limits<float>::infinity();
  float u = 0.0f, v = 0.0f;  ///< barycentrics: point = (1 - u - v) v0 + u v1 + v v2
  explicit operator bool() const { return prim >= 0; }
};

/// The ordering keys of every ray query: the entry distance into a box (one box, or all the
/// boxes of a wide node at once), which does not depend on the current tmax.
class RayKeys {
 public:
  explicit RayKeys(const RayData& ray) : ray_(ray) {}
  [[nodiscard]] float key(const Vec3& lo, const Vec3& hi) const { return ray_box_entry(ray_, lo, hi); }
  template <int N>
  void keys(const float (&lo)[3][N], const float (&hi)[3][N], float* out) const {
    ray_box_entries<N>(ray_, lo, hi, out);
  }

 protected:
  RayData ray_;
};

/// Closest hit: the hit of smallest t in [tmin, tmax]; equal t keeps the lowest primitive index.
/// The culling bound is widen_bound(t) of the closest hit so far, so a box is never culled by the
/// rounding of its own slab test when it holds that hit (the child we are inside never
/// disappears on a restart).
class ClosestHitVisitor : public RayKeys {
 public:
  ClosestHitVisitor(const RayData& ray, const LeafTriangle* tris, const std::uint32_t* prims)
      : RayKeys(ray), tris_(tris), prims_(prims), bound_(widen_bound(ray.tmax)) {
    hit_.t = ray.tmax;
  }

  [[nodiscard]] float bound() const { return bound_; }
  [[nodiscard]] bool done() const { return false; }

  std::uint32_t leaf(std::uint32_t first, std::uint32_t count) {
    for (std::uint32_t i = first; i < first + count; ++i) {
      const LeafTriangle& tri = tris_[i];
      const auto h = intersect_triangle(ray_, tri.v0, tri.v1, tri.v2, hit_.t);
      if (!h) continue;
      const auto prim = static_cast<std::int32_t>(prims_[i]);
      if (h->t < hit_.t || hit_.prim < 0 || prim < hit_.prim) {
        hit_ = Hit{prim, h->t, h->u, h->v};
        bound_ = widen_bound(h->t);
      }
    }
    return count;
  }

  [[nodiscard]] const Hit& hit() const { return hit_; }

 private:
  const LeafTriangle* tris_;
  const std::uint32_t* prims_;
  Hit hit_;
  float bound_;
};

/// Any hit: is there a hit with t in [tmin, tmax]? Stops at the first one found.
class AnyHitVisitor : public RayKeys {
 public:
  /// Any hit ends the query, so children are searched in slot order, unsorted.
  static constexpr bool kUnordered = true;
  AnyHitVisitor(const RayData& ray, const LeafTriangle* tris)
      : RayKeys(ray), tris_(tris), bound_(widen_bound(ray.tmax)) {}

  [[nodiscard]] float bound() const { return bound_; }
  [[nodiscard]] bool done() const { return found_; }

  std::uint32_t leaf(std::uint32_t first, std::uint32_t count) {
    for (std::uint32_t i = first; i < first + count; ++i) {
      const LeafTriangle& tri = tris_[i];
      if (intersect_triangle(ray_, tri.v0, tri.v1, tri.v2, ray_.tmax)) {
        found_ = true;
        return i - first + 1;
      }
    }
    return count;
  }

  [[nodiscard]] bool found() const { return found_; }

 private:
  const LeafTriangle* tris_;
  float bound_;
  bool found_ = false;
};

}  // namespace trailbvh
