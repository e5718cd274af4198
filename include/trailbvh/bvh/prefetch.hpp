#pragma once
/// @file
/// Software prefetch: asking for memory without waiting for it, what lets a thread with many
/// queries in flight (traverse_interleaved) work on one while another's node arrives.
#include <cstddef>
#include <cstdint>

namespace trailbvh {

/// Bytes of one cache line.
inline constexpr std::size_t kCacheLine = 64;

/// Prefetches the cache line holding p into all cache levels, for reading.
///
/// An `asm volatile` and not `__builtin_prefetch`: GCC 12 counts the builtin as having no side
/// effect, so a function made only of prefetches (a tree's prefetch()) is found "const" by its
/// interprocedural analysis and every call to it is deleted as dead code, at -O2 and above,
/// leaving no prefetch in the program at all. A volatile asm is never deleted.
inline void prefetch_line(const void* p) {
#if defined(__GNUC__) && (defined(__x86_64__) || defined(__i386__))
  asm volatile("prefetcht0 %0" : : "m"(*static_cast<const char*>(p)));
#elif defined(__GNUC__) && defined(__aarch64__)
  asm volatile("prfm pldl1keep, %0" : : "Q"(*static_cast<const char*>(p)));
#elif defined(__GNUC__) || defined(__clang__)
  __builtin_prefetch(p, 0, 3);
#else
  (void)p;
#endif
}

/// Prefetches every cache line of [p, p + bytes) (bytes > 0).
inline void prefetch_bytes(const void* p, std::size_t bytes) {
  const char* c = static_cast<const char*>(p);
  for (std::size_t off = 0; off < bytes; off += kCacheLine) prefetch_line(c + off);
  prefetch_line(c + bytes - 1);  // the last line, when p is not line-aligned
}

}  // namespace trailbvh
