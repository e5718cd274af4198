#include <unistd.h>

#include "trailbvh/options.hpp"

namespace trailbvh {

std::size_t l2_cache_bytes() {
  static const std::size_t bytes = [] {
#if defined(_SC_LEVEL2_CACHE_SIZE)
    const long b = sysconf(_SC_LEVEL2_CACHE_SIZE);
    if (b > 0) return static_cast<std::size_t>(b);
#endif
    return std::size_t{1} << 20;
  }();
  return bytes;
}

int automatic_interleave(std::size_t index_bytes) { return index_bytes > l2_cache_bytes() ? kDefaultInterleave : 1; }

}  // namespace trailbvh
