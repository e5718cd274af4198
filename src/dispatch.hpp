#pragma once
// The run-time choice of tree and traversal, compiled here once for every index query: a user's
// file that calls MeshBvh::intersect or PointBvh::knn instantiates no policy.
#include <cstddef>
#include <memory>
#include <span>
#include <string>
#include <type_traits>
#include <vector>

#include "trailbvh/bvh/trees.hpp"
#include "trailbvh/error.hpp"
#include "trailbvh/options.hpp"
#include "trailbvh/parallel.hpp"
#include "trailbvh/traversal/engine.hpp"
#include "trailbvh/traversal/select.hpp"

namespace trailbvh::detail {

/// Runs q(tree, policy, observer) on the built arity's tree under traversal t, counting into
/// *stats when given (see run_query). Inlined with its lambdas, run_query's and with_policy's,
/// so that a single query's call (MeshBvh::intersect, PointBvh::knn, ...) is one function with
/// one jump to the traversal: as four nested calls it cost 53 instructions a ray, and a loop of
/// 8-wide calls took 1.03-1.10x a batch's time (docs/RESULTS.md, "The single call's dispatch,
/// inlined").
template <class Q>
TRAILBVH_HOT inline decltype(auto) dispatch(const Trees& trees, Traversal t, TraversalStats* stats, Q&& q) {
  return trees.visit([&](const auto& tree) TRAILBVH_HOT_LAMBDA {
    constexpr int arity = std::remove_cvref_t<decltype(tree)>::arity;
    return run_query<arity>(t, stats,
                            [&](auto& policy, auto& obs) TRAILBVH_HOT_LAMBDA { return q(tree, policy, obs); });
  });
}

/// The queries in flight for a batch asking for `interleave` on an index of `index_bytes`: itself
/// when 1 to kMaxInterleave; for 0, automatic_interleave() for point queries and 1 for rays
/// (`rays`), which usually come coherent (camera and shadow rays in pixel order) and ran fastest
/// one after the other in the sweep; anything else throws InvalidInput.
inline int resolve_interleave(int interleave, std::size_t index_bytes, bool rays = false) {
  if (interleave < 0 || interleave > kMaxInterleave)
    throw InvalidInput("interleave must be 1 to " + std::to_string(kMaxInterleave) +
                       " queries in flight, or 0 for automatic (got " + std::to_string(interleave) + ")");
  if (interleave > 0) return interleave;
  return rays ? 1 : automatic_interleave(index_bytes);
}

/// The lanes of a batch of n queries: one per query in flight on each worker thread, numbered
/// worker * group + slot. A caller that needs per-query scratch space (a radius search's list)
/// makes count() of them.
struct BatchLanes {
  int threads = 1;  ///< worker threads
  int group = 1;    ///< queries in flight per thread
  /// Lanes in all.
  [[nodiscard]] std::size_t count() const {
    return static_cast<std::size_t>(threads) * static_cast<std::size_t>(group);
  }
};

/// The lanes run_batch() uses for n queries with these options (group at most n).
inline BatchLanes batch_lanes(std::size_t n, int threads, int interleave) {
  const std::size_t g = std::max<std::size_t>(1, std::min<std::size_t>(static_cast<std::size_t>(interleave), n));
  return {resolve_threads(threads), static_cast<int>(g)};
}

/// The batches' observer: counts into a Stats when `on`, else nothing. One observer type for
/// batches with and without counters halves what the batch calls instantiate (a Stats and a
/// NoStats copy of every policy x visitor x arity took minutes to compile); the branch per event
/// is always taken the same way.
struct CountIf {
  bool on = false;  ///< count?
  Stats counts;     ///< the counts, when on
  void enter(std::uint32_t node, bool leaf) {
    if (on) counts.enter(node, leaf);
  }
  void box_tests(std::uint64_t n) {
    if (on) counts.box_tests(n);
  }
  void prim_tests(std::uint64_t n) {
    if (on) counts.prim_tests(n);
  }
  void restart() {
    if (on) counts.restart();
  }
  void push(std::uint64_t size) {
    if (on) counts.push(size);
  }
  void pop() {
    if (on) counts.pop();
  }
};

/// Runs a batch of n independent queries on the built arity's tree under traversal t:
/// `threads` workers each keep `interleave` (1 to kMaxInterleave, see resolve_interleave())
/// queries in flight (traverse_interleaved; with one in flight, traverse() query after query).
/// start(i, lane) makes query i's visitor, finish(i, lane, visitor) takes its result; lane is the query's
/// slot (see BatchLanes), private to it while it runs. Counters, when asked for, are summed into
/// *stats. Allocates once per batch (each worker's slots and counters), never per query.
template <class Start, class Finish>
void run_batch(const Trees& trees, Traversal t, std::size_t n, int threads, int interleave, TraversalStats* stats,
               Start&& start, Finish&& finish) {
  if (n == 0) return;
  const BatchLanes lanes = batch_lanes(n, threads, interleave);
  using V = decltype(start(std::size_t{}, std::size_t{}));
  trees.visit([&](const auto& tree) {
    using Tree = std::remove_cvref_t<decltype(tree)>;
    return with_policy<Tree::arity>(t, [&](auto& prototype) {
      using P = std::remove_cvref_t<decltype(prototype)>;
      using Slot = InterleavedSlot<Tree, V, P>;
      struct alignas(64) Counter {  // one cache line (or more) per worker: no false sharing
        CountIf o;
      };
      std::vector<Counter> observers(static_cast<std::size_t>(lanes.threads));
      for (auto& c : observers) c.o.on = stats != nullptr;
      auto add_counts = [&] {
        if (!stats) return;
        for (const auto& c : observers) *stats += c.o.counts.s;
        stats->queries += n;
      };
      if (lanes.group == 1) {
        // One query after the other: the single query's own loop (traverse(), which
        // MeshBvh::intersect() and the others call or inline), with the visitor and the policy
        // in locals rather than in a slot, and no observer unless counters are asked for. Through
        // a slot of one, closest-hit rays took 1.03-1.21x the single queries' time on Sibenik
        // (binary and 8-wide; docs/RESULTS.md, "Batches of one query in flight"). The steps are
        // the same either way, so answers and counters are too.
        parallel_for(n, lanes.threads, [&](std::size_t b, std::size_t e, int worker) {
          const auto lane = static_cast<std::size_t>(worker);
          auto run = [&](auto& obs) {
            for (std::size_t i = b; i < e; ++i) {
              V v = start(i, lane);
              P policy;
              traverse(tree, v, policy, obs);
              finish(i, lane, v);
            }
          };
          if (stats) {
            run(observers[lane].o.counts);
          } else {
            NoStats none;
            run(none);
          }
        });
        add_counts();
        return 0;
      }
      // Default-initialised: a full stack is not cleared (begin() resets what it reads).
      const auto slots = std::make_unique_for_overwrite<Slot[]>(lanes.count());
      parallel_for(n, lanes.threads, [&](std::size_t b, std::size_t e, int worker) {
        const std::size_t base = static_cast<std::size_t>(worker) * static_cast<std::size_t>(lanes.group);
        const std::span<Slot> mine(slots.get() + base, static_cast<std::size_t>(lanes.group));
        traverse_interleaved(
            tree, mine, b, e, observers[static_cast<std::size_t>(worker)].o,
            [&](std::size_t i, std::size_t slot) { return start(i, base + slot); },
            [&](std::size_t i, std::size_t slot, V& v) { finish(i, base + slot, v); });
      });
      add_counts();
      return 0;
    });
  });
}

}  // namespace trailbvh::detail
