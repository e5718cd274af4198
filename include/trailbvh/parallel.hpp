#pragma once
// A minimal parallel for over [0, n) on std::threads, for batch queries.
#include <algorithm>
#include <atomic>
#include <cstddef>
#include <exception>
#include <mutex>
#include <thread>
#include <vector>

namespace trailbvh {

/// The thread count `threads` asks for: itself when positive, else every hardware thread.
inline int resolve_threads(int threads) {
  if (threads > 0) return threads;
  return std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
}

/// Runs body(begin, end, worker) over [0, n) in chunks on resolve_threads(threads) workers
/// (worker in [0, that count)). Which worker runs which chunk varies; write results per item (or
/// per worker, merged afterwards) and they do not depend on the thread count. The first exception
/// a body throws is rethrown after all workers stopped.
template <class Body>
void parallel_for(std::size_t n, int threads, Body&& body) {
  const auto t = static_cast<std::size_t>(resolve_threads(threads));
  if (t <= 1 || n < 2) {
    body(std::size_t{0}, n, 0);
    return;
  }
  const std::size_t chunk = std::max<std::size_t>(16, n / (t * 16));
  std::atomic<std::size_t> next{0};
  std::exception_ptr error;
  std::mutex error_mutex;
  auto work = [&](int worker) {
    try {
      for (;;) {
        const std::size_t b = next.fetch_add(chunk);
        if (b >= n) return;
        body(b, std::min(n, b + chunk), worker);
      }
    } catch (...) {
      std::lock_guard lock(error_mutex);
      if (!error) error = std::current_exception();
      next.store(n);
    }
  };
  std::vector<std::thread> pool;
  for (std::size_t i = 1; i < t; ++i) pool.emplace_back(work, static_cast<int>(i));
  work(0);
  for (auto& th : pool) th.join();
  if (error) std::rethrow_exception(error);
}

}  // namespace trailbvh
