#include <algorithm>
#include <cmath>

#include "trailbvh/bvh/quantized_bvh.hpp"

namespace trailbvh {
namespace {

// The least exponent whose 255 steps from `origin` reach `top` once decoded.
int axis_exponent(float origin, float top) {
  if (!(top > origin)) return kMinQuantExponent;
  int x = 0;
  std::frexp((static_cast<double>(top) - static_cast<double>(origin)) / 255.0, &x);  // 2^(x-1) <= step < 2^x
  int e = std::clamp(x - 1, kMinQuantExponent, 127);
  while (e < 127 && dequantize(origin, 255, e) < top) ++e;
  return e;
}

// The greatest q whose decoded plane is <= v (q = 0 decodes to origin <= v).
std::uint8_t lower_plane(float origin, int e, float v) {
  const double guess = std::floor((static_cast<double>(v) - static_cast<double>(origin)) / quant_step(e));
  auto q = static_cast<std::uint32_t>(std::clamp(guess, 0.0, 255.0));
  while (q < 255 && dequantize(origin, q + 1, e) <= v) ++q;
  while (q > 0 && dequantize(origin, q, e) > v) --q;
  return static_cast<std::uint8_t>(q);
}

// The least q whose decoded plane is >= v (q = 255 reaches the node's upper plane).
std::uint8_t upper_plane(float origin, int e, float v) {
  const double guess = std::ceil((static_cast<double>(v) - static_cast<double>(origin)) / quant_step(e));
  auto q = static_cast<std::uint32_t>(std::clamp(guess, 0.0, 255.0));
  while (q > 0 && dequantize(origin, q - 1, e) >= v) --q;
  while (q < 255 && dequantize(origin, q, e) < v) ++q;
  return static_cast<std::uint8_t>(q);
}

}  // namespace

template <int N>
QuantizedWideBvh<N> quantize(const WideBvh<N>& wide) {
  QuantizedWideBvh<N> out;
  out.leaves = wide.leaves;
  out.bounds = wide.bounds;
  out.root_ref = wide.root_ref;
  out.depth = wide.depth;
  out.nodes.resize(wide.nodes.size());
  for (std::size_t i = 0; i < wide.nodes.size(); ++i) {
    const WideNode<N>& w = wide.nodes[i];
    QuantizedWideNode<N>& q = out.nodes[i];  // value-initialised by resize(): unused slots stay zero
    const int count = static_cast<int>(w.count());
    q.count = static_cast<std::uint8_t>(count);
    for (int a = 0; a < 3; ++a) {
      float lo = w.lo[a][0], hi = w.hi[a][0];
      for (int s = 1; s < count; ++s) {
        lo = std::min(lo, w.lo[a][s]);
        hi = std::max(hi, w.hi[a][s]);
      }
      const int e = axis_exponent(lo, hi);
      q.origin[a] = lo;
      q.exponent[a] = static_cast<std::int8_t>(e);
      for (int s = 0; s < count; ++s) {
        q.qlo[a][s] = lower_plane(lo, e, w.lo[a][s]);
        q.qhi[a][s] = upper_plane(lo, e, w.hi[a][s]);
      }
    }
    for (int s = 0; s < count; ++s) q.child[s] = w.child[s];
  }
  return out;
}

template QuantizedWideBvh<4> quantize<4>(const WideBvh<4>&);
template QuantizedWideBvh<8> quantize<8>(const WideBvh<8>&);

}  // namespace trailbvh
