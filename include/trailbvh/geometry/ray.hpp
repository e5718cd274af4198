#pragma once
// Rays, and what the traversal precomputes from them.
#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "trailbvh/error.hpp"
#include "trailbvh/geometry/box.hpp"

namespace trailbvh {

/// gamma(n) = n eps / (1 - n eps): the relative error bound of n float operations (pbrt's notation,
/// eps = unit roundoff = 2^-24).
constexpr float gamma_bound(int n) {
  constexpr float eps = std::numeric_limits<float>::epsilon() * 0.5f;
  return (static_cast<float>(n) * eps) / (1.0f - static_cast<float>(n) * eps);
}

/// A ray origin + t * direction for t in [tmin, tmax]. The direction need not be normalised; t is
/// measured in units of it. Constructing a ray checks it: finite origin, finite non-zero direction,
/// 0 <= tmin <= tmax (tmax may be +infinity). A bad ray throws InvalidInput.
struct Ray {
  Vec3 origin;                                          ///< the point at t = 0
  Vec3 direction;                                       ///< need not be normalised; t is in units of it
  float tmin = 0.0f;                                    ///< start of the t interval (inclusive, finite, >= 0)
  float tmax = std::numeric_limits<float>::infinity();  ///< end of the t interval (inclusive; may be +infinity)

  /// The ray o + t * d for t in [t0, t1]; throws InvalidInput when it is bad (see validate).
  Ray(const Vec3& o, const Vec3& d, float t0 = 0.0f, float t1 = std::numeric_limits<float>::infinity())
      : origin(o), direction(d), tmin(t0), tmax(t1) {
    validate();
  }

  /// Throws InvalidInput, describing the ray, when origin or direction is not finite, direction is
  /// zero, tmin is not finite or negative, or tmax is NaN or less than tmin.
  void validate() const {
    auto fail = [&](const char* what) {
      std::ostringstream s;
      s << "invalid ray: " << what << " (origin " << origin.transpose() << ", direction " << direction.transpose()
        << ", tmin " << tmin << ", tmax " << tmax << ")";
      throw InvalidInput(s.str());
    };
    if (!origin.allFinite()) fail("origin is not finite");
    if (!direction.allFinite()) fail("direction is not finite");
    if (direction.x() == 0.0f && direction.y() == 0.0f && direction.z() == 0.0f) fail("zero-length direction");
    if (!std::isfinite(tmin) || tmin < 0.0f) fail("tmin must be finite and >= 0");
    if (std::isnan(tmax) || tmax < tmin) fail("tmax must be >= tmin");
  }
};

/// What a traversal precomputes once per ray: reciprocal direction for the slab test, and the
/// permutation and shear of the watertight triangle test (Woop, Benthin and Wald 2013).
struct RayData {
  Vec3 origin;         ///< the ray's origin
  Vec3 direction;      ///< the ray's direction
  Vec3 inv_direction;  ///< 1 / direction per axis (+inf for a zero component, -0 included)
  float tmin;          ///< the ray's tmin
  float tmax;          ///< the ray's tmax
  /// @var kx
  /// First axis of the projected triangle test (swapped with ky when direction[kz] < 0).

  /// @var ky
  /// Second axis of the projected triangle test.

  /// @var kz
  /// The axis of largest |direction| component, along which the triangle test projects.
  int kx, ky, kz;
  /// @var sx
  /// Shear along kx: direction[kx] / direction[kz].

  /// @var sy
  /// Shear along ky: direction[ky] / direction[kz].
  float sx, sy;

  /// Precomputes from ray r.
  TRAILBVH_HOT explicit RayData(const Ray& r) : origin(r.origin), direction(r.direction), tmin(r.tmin), tmax(r.tmax) {
    // A zero component of either sign gives +inf: adding +0 turns -0 into +0 and leaves every
    // other value as it is, without a branch. With -inf (from -0) the slab test's NaN rule (0 *
    // inf where the origin lies on a slab plane: the interval is left as it is) failed on both
    // planes: a ray in the plane that two boxes share missed both, and with them the hit on the
    // edge between their triangles (RayCast.ZeroDirectionComponentsOfEitherSignMeetBoxesOnTheirPlane).
    for (int i = 0; i < 3; ++i) inv_direction[i] = 1.0f / (direction[i] + 0.0f);
    // Arithmetic, not branches: the ternaries this was written with compiled to branches, which
    // mispredicted 0.8 times an incoherent ray (callgrind, Conference's secondary rays), a sixth
    // of an any-hit ray's mispredictions.
    const Vec3 a = direction.cwiseAbs();
    const int y_wins = a.y() > a.x();                   // of x and y, the larger (ties: x)
    const int z_wins = a.z() > std::max(a.x(), a.y());  // then z (ties: the lower axis)
    kz = y_wins + z_wins * (2 - y_wins);                // the largest |component|
    constexpr int kNext[3] = {1, 2, 0};
    const int x = kNext[kz], y = kNext[x];
    const int swap = -static_cast<int>(direction[kz] < 0.0f);  // all ones: swap kx and ky, to keep
    kx = x ^ ((x ^ y) & swap);                                 // the projected triangle's winding
    ky = y ^ ((x ^ y) & swap);
    sx = direction[kx] / direction[kz];
    sy = direction[ky] / direction[kz];
  }
};

/// Entry distance of a ray into a box: max(tmin, slab entry) when the ray's line meets the box at
/// some t >= tmin, else NaN (culled under every bound). The result does not depend on tmax — the
/// restart trail needs child keys that do not change while the ray shortens (docs/TRAILS.md, point 1).
/// The exit distance is scaled by 1 + 2 gamma(3) as in pbrt's robust slab test, so rounding never
/// makes a box that contains a hit point look missed.
TRAILBVH_HOT inline float ray_box_entry(const RayData& r, const Vec3& lo, const Vec3& hi) {
  float t0 = r.tmin;
  float t1 = std::numeric_limits<float>::infinity();
  for (int a = 0; a < 3; ++a) {
    const float n = (lo[a] - r.origin[a]) * r.inv_direction[a];
    const float f = (hi[a] - r.origin[a]) * r.inv_direction[a];
    // Each selection is written as the SSE/AVX min or max computes it (min(a, b) = a < b ? a : b,
    // max(a, b) = a > b ? a : b), so the SIMD tests of wide_box.hpp are one instruction each and
    // give the same floats. The swap: near = f < n ? f : n, far = n > f ? n : f.
    const float tn = f < n ? f : n;
    const float tf = n > f ? n : f;
    // NaN (0 * inf: origin on a slab plane of a zero direction component) leaves the interval as
    // it is, because every comparison with NaN is false.
    t0 = tn > t0 ? tn : t0;
    t1 = tf < t1 ? tf : t1;
  }
  // The exit widened once, after the minimum: rounding a product is monotone, so this is the
  // minimum of the widened exits (up to the sign of a zero, which the comparison ignores).
  t1 *= 1.0f + 2.0f * gamma_bound(3);
  return t0 <= t1 ? t0 : std::numeric_limits<float>::quiet_NaN();
}

}  // namespace trailbvh
