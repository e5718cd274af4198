#pragma once
// Axis-aligned boxes over Eigen vectors.
#include <Eigen/Core>
#include <Eigen/Geometry>  // cross products
#include <limits>

/// Marks the functions of the traversal's hot path (node step, child and lane tests, triangle
/// test, leaf loops, visitor set-up) `[[gnu::always_inline]]` in optimised builds. The library's
/// query translation units instantiate every traversal for every tree and query, and GCC stopped
/// inlining these there (the compiled queries ran 1.21-1.40x slower than the same traversal in a
/// small program; docs/RESULTS.md, "A shorter node test"). Empty in unoptimised and sanitizer
/// builds, which are not timed: there it would only add compile time to those units, already the
/// slowest to compile under AddressSanitizer (at -O2 -g over 13 minutes each before 1.4.1, over 17
/// with the attribute, on 2 busy cores; the test command's sanitizer builds now use -O1 -g1).
#if defined(__OPTIMIZE__) && !defined(__SANITIZE_ADDRESS__) && !defined(__SANITIZE_THREAD__)
#define TRAILBVH_HOT [[gnu::always_inline]]
/// TRAILBVH_HOT for a lambda (after its parameter list, where the standard attribute would
/// apply to the type): the single queries' dispatch to a tree and a traversal (select.hpp,
/// src/dispatch.hpp), inlined so that a call is one function around the traversal rather than
/// four nested ones (docs/RESULTS.md, "The single call's dispatch, inlined").
#define TRAILBVH_HOT_LAMBDA __attribute__((always_inline))
/// Unrolls the loop that follows over a wide node's slots (same builds as TRAILBVH_HOT).
#define TRAILBVH_UNROLL_SLOTS _Pragma("GCC unroll 8")
#else
#define TRAILBVH_HOT
#define TRAILBVH_HOT_LAMBDA
#define TRAILBVH_UNROLL_SLOTS
#endif

namespace trailbvh {

using Vec3 = Eigen::Vector3f;

/// An axis-aligned box. Default-constructed it is empty (min = +inf, max = -inf), so extending it
/// by anything gives that thing's bounds.
struct Box {
  Vec3 min = Vec3::Constant(std::numeric_limits<float>::infinity());   ///< lower corner
  Vec3 max = Vec3::Constant(-std::numeric_limits<float>::infinity());  ///< upper corner

  Box() = default;
  /// The box [lo, hi], as given (lo > hi on some axis makes it empty).
  Box(const Vec3& lo, const Vec3& hi) : min(lo), max(hi) {}

  /// Grows the box to contain point p.
  void extend(const Vec3& p) {
    min = min.cwiseMin(p);
    max = max.cwiseMax(p);
  }
  /// Grows the box to contain box b (an empty b changes nothing).
  void extend(const Box& b) {
    min = min.cwiseMin(b.min);
    max = max.cwiseMax(b.max);
  }
  /// Whether min > max on some axis.
  [[nodiscard]] bool empty() const { return (min.array() > max.array()).any(); }
  /// max - min per axis (meaningless for an empty box).
  [[nodiscard]] Vec3 extent() const { return max - min; }
  /// The midpoint (min + max) / 2.
  [[nodiscard]] Vec3 center() const { return 0.5f * (min + max); }
  /// Half the surface area: what the SAH compares. 0 for an empty box.
  [[nodiscard]] float half_area() const {
    if (empty()) return 0.0f;
    const Vec3 e = extent();
    return e.x() * e.y() + e.y() * e.z() + e.z() * e.x();
  }
  /// The axis of largest extent (0 = x, 1 = y, 2 = z); ties go to the lower axis.
  [[nodiscard]] int largest_axis() const {
    const Vec3 e = extent();
    return e.x() >= e.y() ? (e.x() >= e.z() ? 0 : 2) : (e.y() >= e.z() ? 1 : 2);
  }
};

}  // namespace trailbvh
