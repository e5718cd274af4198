#pragma once
// Counts every (unaligned) operator new of a program: calls, and heap bytes held (as
// malloc_usable_size reports them) with a resettable peak. It replaces the global operator new
// and delete, all of their unaligned forms so that every delete matches its new under
// AddressSanitizer: include it in exactly one source file of a program (trailbench's heap.cpp,
// tests/test_alloc.cpp).
#include <malloc.h>

#include <atomic>
#include <cstddef>
#include <cstdlib>
#include <new>

namespace heap_count {
inline std::atomic<long> calls{0};                  // operator new calls
inline std::atomic<std::size_t> bytes{0}, peak{0};  // bytes held now, and the most since reset_peak()
inline void reset_peak() { peak.store(bytes.load()); }

inline void* take(std::size_t n) noexcept {
  calls.fetch_add(1, std::memory_order_relaxed);
  void* p = std::malloc(n ? n : 1);
  if (!p) return nullptr;
  const std::size_t now = bytes.fetch_add(malloc_usable_size(p)) + malloc_usable_size(p);
  std::size_t seen = peak.load();
  while (now > seen && !peak.compare_exchange_weak(seen, now)) {
  }
  return p;
}
inline void give(void* p) noexcept {
  if (!p) return;
  bytes.fetch_sub(malloc_usable_size(p));
  std::free(p);
}
}  // namespace heap_count

void* operator new(std::size_t n) {
  if (void* p = heap_count::take(n)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n) {
  if (void* p = heap_count::take(n)) return p;
  throw std::bad_alloc();
}
void* operator new(std::size_t n, const std::nothrow_t&) noexcept { return heap_count::take(n); }
void* operator new[](std::size_t n, const std::nothrow_t&) noexcept { return heap_count::take(n); }
void operator delete(void* p) noexcept { heap_count::give(p); }
void operator delete[](void* p) noexcept { heap_count::give(p); }
void operator delete(void* p, std::size_t) noexcept { heap_count::give(p); }
void operator delete[](void* p, std::size_t) noexcept { heap_count::give(p); }
void operator delete(void* p, const std::nothrow_t&) noexcept { heap_count::give(p); }
void operator delete[](void* p, const std::nothrow_t&) noexcept { heap_count::give(p); }
