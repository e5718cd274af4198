#pragma once
// 4- and 8-wide BVHs with quantised child boxes: each inner node stores its own box's lower
// corner and a power-of-two step per axis, and every child box as 8-bit multiples of that step,
// rounded outwards (Ylitie, Karras and Laine 2017, "Efficient incoherent ray traversal on GPUs
// through compressed wide BVHs"). A 4-wide node fits one 64-byte cache line and an 8-wide node
// two, against two and four for WideNode.
//
// A plane decodes as origin + q * 2^e. The product is exact (an 8-bit integer times a power of
// two), so the one rounding is the sum's, and a fused multiply-add gives the same float: the
// decoded box does not depend on how the code was compiled. quantize() picks each q by decoding
// it, so a decoded box always contains its child's true box; the traversal then tests the
// decoded boxes with the ordinary box tests, and every invariant the trail needs of a box (a box
// that holds the current best is never culled) holds for the larger box too (docs/TRAILS.md,
// "Quantised boxes").
#include <bit>
#include <cstdint>
#include <cstring>
#include <utility>
#include <vector>

#include "trailbvh/bvh/prefetch.hpp"
#include "trailbvh/bvh/wide_bvh.hpp"
#include "trailbvh/geometry/box.hpp"
#include "trailbvh/geometry/wide_box.hpp"

namespace trailbvh {

/// The step 2^e of a quantised axis, for e in [kMinQuantExponent, 127]: a normal float, built
/// from its bits.
inline float quant_step(int e) { return std::bit_cast<float>(static_cast<std::uint32_t>(e + 127) << 23); }

/// The least exponent quantize() uses: 2^-126, the least normal float, so that q * 2^e is never
/// subnormal (and stays exact under flush-to-zero too).
inline constexpr int kMinQuantExponent = -126;

/// A quantised plane: origin + q * 2^e, exact product, one rounding.
inline float dequantize(float origin, std::uint32_t q, int e) { return origin + static_cast<float>(q) * quant_step(e); }

/// An inner node of a quantised N-wide BVH: the node's box lower corner, one exponent per axis,
/// and per child slot 8-bit lower and upper planes and a reference. 64 bytes for N = 4, 128 for
/// N = 8.
template <int N>
struct alignas(64) QuantizedWideNode {
  static_assert(N == 4 || N == 8);
  float origin[3];          ///< lower corner of the node's box (the union of its children's)
  std::int8_t exponent[3];  ///< per axis: the step is 2^exponent
  std::uint8_t count;       ///< slots in use: 2 .. N; the rest are zero and never tested
  std::uint8_t qlo[3][N];   ///< child lower planes: origin + qlo * step <= the true plane
  std::uint8_t qhi[3][N];   ///< child upper planes: origin + qhi * step >= the true plane
  std::uint32_t child[N];   ///< child reference per slot, as in WideNode
};
static_assert(sizeof(QuantizedWideNode<4>) == 64, "a 4-wide quantised node is one cache line");
static_assert(sizeof(QuantizedWideNode<8>) == 128, "an 8-wide quantised node is two cache lines");

#if defined(TRAILBVH_USE_SSE)
namespace simd {
// Four bytes as four floats (SSE2: widen with zeros, convert).
inline __m128 bytes4(const std::uint8_t* p) {
  std::int32_t v;
  std::memcpy(&v, p, 4);
#if defined(__SSE4_1__)
  return _mm_cvtepi32_ps(_mm_cvtepu8_epi32(_mm_cvtsi32_si128(v)));
#else
  const __m128i z = _mm_setzero_si128();
  return _mm_cvtepi32_ps(_mm_unpacklo_epi16(_mm_unpacklo_epi8(_mm_cvtsi32_si128(v), z), z));
#endif
}
}  // namespace simd
#endif

/// Decodes the child boxes of node n into structure-of-arrays float boxes (what WideKeys visitors
/// test). Slots at and above n.count are decoded from zeros: callers look only at the first count.
/// The SSE version does the scalar operations lane by lane (an exact product, one rounded sum).
template <int N>
inline void decode_boxes(const QuantizedWideNode<N>& n, float (&lo)[3][N], float (&hi)[3][N]) {
#if defined(TRAILBVH_USE_AVX2)
  if constexpr (N == 8) {
    for (int a = 0; a < 3; ++a) {
      const __m256 o = _mm256_set1_ps(n.origin[a]), step = _mm256_set1_ps(quant_step(n.exponent[a]));
      const auto bytes8 = [](const std::uint8_t* p) {
        return _mm256_cvtepi32_ps(_mm256_cvtepu8_epi32(_mm_loadl_epi64(reinterpret_cast<const __m128i*>(p))));
      };
      _mm256_storeu_ps(lo[a], _mm256_add_ps(o, _mm256_mul_ps(bytes8(n.qlo[a]), step)));
      _mm256_storeu_ps(hi[a], _mm256_add_ps(o, _mm256_mul_ps(bytes8(n.qhi[a]), step)));
    }
    return;
  }
#endif
#if defined(TRAILBVH_USE_SSE)
  for (int a = 0; a < 3; ++a) {
    const __m128 o = _mm_set1_ps(n.origin[a]), step = _mm_set1_ps(quant_step(n.exponent[a]));
    for (int at = 0; at < N; at += 4) {
      _mm_storeu_ps(lo[a] + at, _mm_add_ps(o, _mm_mul_ps(simd::bytes4(n.qlo[a] + at), step)));
      _mm_storeu_ps(hi[a] + at, _mm_add_ps(o, _mm_mul_ps(simd::bytes4(n.qhi[a] + at), step)));
    }
  }
#else
  for (int a = 0; a < 3; ++a) {
    for (int i = 0; i < N; ++i) {
      lo[a][i] = dequantize(n.origin[a], n.qlo[a][i], n.exponent[a]);
      hi[a][i] = dequantize(n.origin[a], n.qhi[a][i], n.exponent[a]);
    }
  }
#endif
}

/// A quantised N-wide BVH (N = 4 or 8), made from a WideBvh<N> by quantize(): the same topology,
/// node ids, leaves and primitive order, with each child box replaced by a decoded box that
/// contains it. Queries give the same answers as on the unquantised tree.
template <int N>
class QuantizedWideBvh : public WideTreeBase<N, QuantizedWideNode<N>> {
 public:
  using typename WideTreeBase<N, QuantizedWideNode<N>>::NodeId;
  /// The decoded box in slot `slot` of inner node id (it contains the child's true box;
  /// trailbvh::TraversalTree).
  [[nodiscard]] Box child_box(NodeId id, int slot) const {
    const QuantizedWideNode<N>& n = this->nodes[id];
    Vec3 lo, hi;
    for (int a = 0; a < 3; ++a) {
      lo[a] = dequantize(n.origin[a], n.qlo[a][slot], n.exponent[a]);
      hi[a] = dequantize(n.origin[a], n.qhi[a][slot], n.exponent[a]);
    }
    return {lo, hi};
  }
  /// The decoded boxes of inner node id, structure-of-arrays (trailbvh::DecodedSoaTree): what a
  /// visitor with WideKeys tests at once. Equal, slot by slot, to child_box().
  void decode_boxes(NodeId id, float (&lo)[3][N], float (&hi)[3][N]) const {
    trailbvh::decode_boxes(this->nodes[id], lo, hi);
  }
};

/// Quantises a wide BVH: per node, the origin is its box's lower corner and each axis's exponent
/// the least (from kMinQuantExponent) whose 255 steps reach the box's upper plane; each child plane
/// is the tightest 8-bit value whose decoded float lies outside the true plane (lower planes at or
/// below, upper at or above). Decoding is done as the traversal does it, so containment holds for
/// the floats the traversal tests, not only in exact arithmetic.
template <int N>
QuantizedWideBvh<N> quantize(const WideBvh<N>& wide);

extern template QuantizedWideBvh<4> quantize<4>(const WideBvh<4>&);
extern template QuantizedWideBvh<8> quantize<8>(const WideBvh<8>&);

}  // namespace trailbvh
