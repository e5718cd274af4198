#pragma once
// Rays, and what the traversal precomputes from them.
#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <limits>
#include <sstream>

#include "trailbvh/error.hpp"
#include "trailbvh/geometry/box.hpp"
#include "trailbvh/geometry/simd.hpp"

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
    // Every step on scalars in registers. Written with Eigen expressions and index tables
    // (cwiseAbs(), direction[kx]), the set-up went through the stack: an out-of-line Eigen
    // constructor, a table stored and indexed, then the direction indexed by its result, each a
    // store-forwarding round trip ahead of a division. That chain was about half the time of a
    // ray that misses the root (docs/RESULTS.md, "A ray's set-up").
    const float dx = r.direction.x(), dy = r.direction.y(), dz = r.direction.z();
    // A zero component of either sign gives +inf: adding +0 turns -0 into +0 and leaves every
    // other value as it is, without a branch. With -inf (from -0) the slab test's NaN rule (0 *
    // inf where the origin lies on a slab plane: the interval is left as it is) failed on both
    // planes: a ray in the plane that two boxes share missed both, and with them the hit on the
    // edge between their triangles (RayCast.ZeroDirectionComponentsOfEitherSignMeetBoxesOnTheirPlane).
    inv_direction = Vec3(1.0f / (dx + 0.0f), 1.0f / (dy + 0.0f), 1.0f / (dz + 0.0f));
    // Arithmetic, not branches: the ternaries this was written with compiled to branches, which
    // mispredicted 0.8 times an incoherent ray (callgrind, Conference's secondary rays), a sixth
    // of an any-hit ray's mispredictions.
    const float ax = std::fabs(dx), ay = std::fabs(dy), az = std::fabs(dz);
    const int y_wins = ay > ax;                // of x and y, the larger (ties: x)
    const int z_wins = az > std::max(ax, ay);  // then z (ties: the lower axis)
    kz = y_wins + z_wins * (2 - y_wins);       // the largest |component|
    // The two axes after kz, cyclically, from two-bit fields of a constant (kNext[kz] and
    // kNext[kNext[kz]]): written as comparisons with kz, GCC made branches of them.
    const int x = (0b001001 >> (2 * kz)) & 3, y = (0b010010 >> (2 * kz)) & 3;
    const int negative =
        static_cast<int>(dx < 0.0f) | static_cast<int>(dy < 0.0f) << 1 | static_cast<int>(dz < 0.0f) << 2;
    const int swap = -((negative >> kz) & 1);  // all ones when direction[kz] < 0: swap kx and ky,
    kx = x ^ ((x ^ y) & swap);                 // to keep the projected triangle's winding
    ky = y ^ ((x ^ y) & swap);
#if defined(TRAILBVH_USE_AVX)
    // The shears for every choice of kz at once, by two divisions that need only the direction,
    // then lane kz of each: the divisions run while kz is being found, not after it.
    const __m128 d = _mm_setr_ps(dx, dy, dz, dz);
    const __m128 next = _mm_shuffle_ps(d, d, _MM_SHUFFLE(3, 0, 2, 1));   // lane a: d[kNext[a]]
    const __m128 after = _mm_shuffle_ps(d, d, _MM_SHUFFLE(3, 1, 0, 2));  // lane a: d[kNext[kNext[a]]]
    const __m128i at = _mm_set1_epi32(kz);
    const __m128 s1 = _mm_permutevar_ps(_mm_div_ps(next, d), at), s2 = _mm_permutevar_ps(_mm_div_ps(after, d), at);
    const __m128 swapped = _mm_castsi128_ps(_mm_set1_epi32(swap));
    sx = _mm_cvtss_f32(_mm_blendv_ps(s1, s2, swapped));
    sy = _mm_cvtss_f32(_mm_blendv_ps(s2, s1, swapped));
#else
    const float dkz = pick(kz, dx, dy, dz);
    sx = pick(kx, dx, dy, dz) / dkz;
    sy = pick(ky, dx, dy, dz) / dkz;
#endif
  }

 private:
  // Component i (0, 1 or 2) of (a, b, c), by masks on the bits: no branch, no memory.
  TRAILBVH_HOT static float pick(int i, float a, float b, float c) {
    const auto mask = [i](int k) { return 0u - static_cast<std::uint32_t>(i == k); };
    return std::bit_cast<float>((std::bit_cast<std::uint32_t>(a) & mask(0)) |
                                (std::bit_cast<std::uint32_t>(b) & mask(1)) |
                                (std::bit_cast<std::uint32_t>(c) & mask(2)));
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
