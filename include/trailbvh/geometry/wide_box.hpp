#pragma once
// One test for all the children of a wide node: ray entry distances and squared point-box
// distances over N structure-of-arrays boxes.
//
// The SSE (4 lanes) and AVX (8 lanes) versions perform exactly the scalar operations of
// ray_box_entry and point_box_distance_squared, in the same order, with the same selections
// (compare-and-select, never fused multiply-add), so every lane equals the scalar result bit for
// bit (tests/test_wide.cpp checks it). Which version is built is decided at compile time
// (geometry/simd.hpp): 4 lanes with SSE, 8 with AVX, the portable loops otherwise.
#include <limits>

#include "trailbvh/geometry/distance.hpp"
#include "trailbvh/geometry/ray.hpp"
#include "trailbvh/geometry/simd.hpp"

namespace trailbvh {

/// Which lane implementation this build uses: "avx", "sse" or "portable".
inline constexpr const char* simd_name() {
#if defined(TRAILBVH_USE_AVX)
  return "avx";
#elif defined(TRAILBVH_USE_SSE)
  return "sse";
#else
  return "portable";
#endif
}

template <int N>
TRAILBVH_HOT inline void ray_box_entries_portable(const RayData& r, const float (&lo)[3][N], const float (&hi)[3][N],
                                                  float* out) {
  for (int i = 0; i < N; ++i)
    out[i] = ray_box_entry(r, Vec3(lo[0][i], lo[1][i], lo[2][i]), Vec3(hi[0][i], hi[1][i], hi[2][i]));
}

template <int N>
TRAILBVH_HOT inline void point_box_distances_portable(const Vec3& q, const float (&lo)[3][N], const float (&hi)[3][N],
                                                      float* out) {
  for (int i = 0; i < N; ++i)
    out[i] = point_box_distance_squared(q, Vec3(lo[0][i], lo[1][i], lo[2][i]), Vec3(hi[0][i], hi[1][i], hi[2][i]));
}

#if defined(TRAILBVH_USE_SSE)
namespace simd {

inline __m128 select(__m128 mask, __m128 a, __m128 b) {  // mask ? a : b, for a compare's mask
#if defined(__SSE4_1__)
  return _mm_blendv_ps(b, a, mask);
#else
  return _mm_or_ps(_mm_and_ps(mask, a), _mm_andnot_ps(mask, b));
#endif
}

// Four lanes starting at lane `at` of an N-wide node.
TRAILBVH_HOT inline void ray4(const RayData& r, const float* lo0, const float* lo1, const float* lo2, const float* hi0,
                              const float* hi1, const float* hi2, float* out) {
  const float* lo[3] = {lo0, lo1, lo2};
  const float* hi[3] = {hi0, hi1, hi2};
  __m128 t0 = _mm_set1_ps(r.tmin);
  __m128 t1 = _mm_set1_ps(std::numeric_limits<float>::infinity());
  const __m128 widen = _mm_set1_ps(1.0f + 2.0f * gamma_bound(3));
  for (int a = 0; a < 3; ++a) {
    const __m128 o = _mm_set1_ps(r.origin[a]), inv = _mm_set1_ps(r.inv_direction[a]);
    const __m128 tn = _mm_mul_ps(_mm_sub_ps(_mm_loadu_ps(lo[a]), o), inv);
    const __m128 tf = _mm_mul_ps(_mm_sub_ps(_mm_loadu_ps(hi[a]), o), inv);
    // min_ps(a, b) is exactly a < b ? a : b and max_ps(a, b) exactly a > b ? a : b (NaN and
    // equal operands give b), so these are the scalar test's swap and compare-and-selects.
    t0 = _mm_max_ps(_mm_min_ps(tf, tn), t0);
    t1 = _mm_min_ps(_mm_max_ps(tn, tf), t1);
  }
  t1 = _mm_mul_ps(t1, widen);  // as in ray_box_entry
  _mm_storeu_ps(out, select(_mm_cmple_ps(t0, t1), t0, _mm_set1_ps(std::numeric_limits<float>::quiet_NaN())));
}

TRAILBVH_HOT inline void point4(const Vec3& q, const float* lo0, const float* lo1, const float* lo2, const float* hi0,
                                const float* hi1, const float* hi2, float* out) {
  const float* lo[3] = {lo0, lo1, lo2};
  const float* hi[3] = {hi0, hi1, hi2};
  __m128 g[3];
  for (int a = 0; a < 3; ++a) {
    const __m128 qa = _mm_set1_ps(q[a]), l = _mm_loadu_ps(lo[a]), h = _mm_loadu_ps(hi[a]);
    g[a] = _mm_max_ps(_mm_max_ps(_mm_sub_ps(l, qa), _mm_sub_ps(qa, h)), _mm_setzero_ps());  // axis_gap()
  }
  _mm_storeu_ps(out, _mm_add_ps(_mm_add_ps(_mm_mul_ps(g[0], g[0]), _mm_mul_ps(g[1], g[1])), _mm_mul_ps(g[2], g[2])));
}

#if defined(TRAILBVH_USE_AVX)
inline __m256 select(__m256 mask, __m256 a, __m256 b) { return _mm256_blendv_ps(b, a, mask); }

// The slab test of eight boxes: t0 the entry (tmin at the least), t1 the widened exit, as
// ray_box_entry computes them.
TRAILBVH_HOT inline void ray8_interval(const RayData& r, const float (&lo)[3][8], const float (&hi)[3][8], __m256& t0,
                                       __m256& t1) {
  t0 = _mm256_set1_ps(r.tmin);
  t1 = _mm256_set1_ps(std::numeric_limits<float>::infinity());
  for (int a = 0; a < 3; ++a) {
    const __m256 o = _mm256_set1_ps(r.origin[a]), inv = _mm256_set1_ps(r.inv_direction[a]);
    const __m256 tn = _mm256_mul_ps(_mm256_sub_ps(_mm256_loadu_ps(lo[a]), o), inv);
    const __m256 tf = _mm256_mul_ps(_mm256_sub_ps(_mm256_loadu_ps(hi[a]), o), inv);
    t0 = _mm256_max_ps(_mm256_min_ps(tf, tn), t0);  // as in ray4
    t1 = _mm256_min_ps(_mm256_max_ps(tn, tf), t1);
  }
  t1 = _mm256_mul_ps(t1, _mm256_set1_ps(1.0f + 2.0f * gamma_bound(3)));
}

TRAILBVH_HOT inline void ray8(const RayData& r, const float (&lo)[3][8], const float (&hi)[3][8], float* out) {
  __m256 t0, t1;
  ray8_interval(r, lo, hi, t0, t1);
  _mm256_storeu_ps(
      out, select(_mm256_cmp_ps(t0, t1, _CMP_LE_OQ), t0, _mm256_set1_ps(std::numeric_limits<float>::quiet_NaN())));
}

// ray8's entries into `entry` (no NaN for a miss) and, as a lane mask, the survivors: lanes whose
// box the ray meets (entry <= the widened exit, as ray8 decides), within `bound` and below
// `count`. The same survivors as ray8's keys give under `bound`, without the select.
TRAILBVH_HOT inline __m256 ray8_survivors(const RayData& r, const float (&lo)[3][8], const float (&hi)[3][8],
                                          float bound, int count, __m256& entry) {
  __m256 t0, t1;
  ray8_interval(r, lo, hi, t0, t1);
  entry = t0;
  const __m256 used =
      _mm256_castsi256_ps(_mm256_cmpgt_epi32(_mm256_set1_epi32(count), _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7)));
  return _mm256_and_ps(
      _mm256_and_ps(_mm256_cmp_ps(t0, t1, _CMP_LE_OQ), _mm256_cmp_ps(t0, _mm256_set1_ps(bound), _CMP_LE_OQ)), used);
}

TRAILBVH_HOT inline void point8(const Vec3& q, const float (&lo)[3][8], const float (&hi)[3][8], float* out) {
  __m256 g[3];
  for (int a = 0; a < 3; ++a) {
    const __m256 qa = _mm256_set1_ps(q[a]), l = _mm256_loadu_ps(lo[a]), h = _mm256_loadu_ps(hi[a]);
    g[a] = _mm256_max_ps(_mm256_max_ps(_mm256_sub_ps(l, qa), _mm256_sub_ps(qa, h)), _mm256_setzero_ps());
  }
  _mm256_storeu_ps(out, _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(g[0], g[0]), _mm256_mul_ps(g[1], g[1])),
                                      _mm256_mul_ps(g[2], g[2])));
}
#endif

}  // namespace simd
#endif

/// Ray entry distance into each of N boxes (NaN: missed), as ray_box_entry computes it.
template <int N>
TRAILBVH_HOT inline void ray_box_entries(const RayData& r, const float (&lo)[3][N], const float (&hi)[3][N],
                                         float* out) {
#if defined(TRAILBVH_USE_AVX)
  if constexpr (N == 8) {
    simd::ray8(r, lo, hi, out);
    return;
  }
#endif
#if defined(TRAILBVH_USE_SSE)
  for (int at = 0; at < N; at += 4)
    simd::ray4(r, lo[0] + at, lo[1] + at, lo[2] + at, hi[0] + at, hi[1] + at, hi[2] + at, out + at);
#else
  ray_box_entries_portable<N>(r, lo, hi, out);
#endif
}

/// Squared distance from q to each of N boxes, as point_box_distance_squared computes it.
template <int N>
TRAILBVH_HOT inline void point_box_distances(const Vec3& q, const float (&lo)[3][N], const float (&hi)[3][N],
                                             float* out) {
#if defined(TRAILBVH_USE_AVX)
  if constexpr (N == 8) {
    simd::point8(q, lo, hi, out);
    return;
  }
#endif
#if defined(TRAILBVH_USE_SSE)
  for (int at = 0; at < N; at += 4)
    simd::point4(q, lo[0] + at, lo[1] + at, lo[2] + at, hi[0] + at, hi[1] + at, hi[2] + at, out + at);
#else
  point_box_distances_portable<N>(q, lo, hi, out);
#endif
}

/// The survivors of a wide node as a mask: bit i set when slot i < count has a key <= bound (not
/// culled; NaN never survives), from the keys that ray_box_entries() or point_box_distances()
/// wrote to `keys` (N of them).
template <int N>
TRAILBVH_HOT inline unsigned survivor_mask(const float* keys, float bound, int count) {
  unsigned mask = 0;
#if defined(TRAILBVH_USE_AVX)
  if constexpr (N == 8) {
    mask = static_cast<unsigned>(
        _mm256_movemask_ps(_mm256_cmp_ps(_mm256_loadu_ps(keys), _mm256_set1_ps(bound), _CMP_LE_OQ)));
  } else
#endif
  {
#if defined(TRAILBVH_USE_SSE)
    for (int at = 0; at < N; at += 4)
      mask |= static_cast<unsigned>(_mm_movemask_ps(_mm_cmple_ps(_mm_loadu_ps(keys + at), _mm_set1_ps(bound)))) << at;
#else
    for (int i = 0; i < N; ++i) mask |= static_cast<unsigned>(keys[i] <= bound) << i;
#endif
  }
  return mask & ((1u << count) - 1u);
}

}  // namespace trailbvh
