#pragma once
// Per-query traversal counters. The engine reports to an observer; `NoStats` does nothing and
// compiles away, `Stats` counts.
#include <algorithm>
#include <cstdint>

namespace trailbvh {

struct TraversalStats {
  std::uint64_t queries = 0;
  std::uint64_t nodes_visited = 0;  ///< nodes entered: inner nodes whose children were tested, and leaves
  std::uint64_t box_tests = 0;      ///< boxes tested (each child of an entered inner node, and the root)
  std::uint64_t leaves_visited = 0;
  std::uint64_t prim_tests = 0;  ///< primitives tested in visited leaves
  std::uint64_t restarts = 0;    ///< restarts from the root
  std::uint64_t stack_pushes = 0;
  std::uint64_t stack_pops = 0;
  std::uint64_t max_stack_depth = 0;  ///< deepest the stack was (a maximum, not a sum, when added up)

  TraversalStats& operator+=(const TraversalStats& o) {
    queries += o.queries;
    nodes_visited += o.nodes_visited;
    box_tests += o.box_tests;
    leaves_visited += o.leaves_visited;
    prim_tests += o.prim_tests;
    restarts += o.restarts;
    stack_pushes += o.stack_pushes;
    stack_pops += o.stack_pops;
    max_stack_depth = std::max(max_stack_depth, o.max_stack_depth);
    return *this;
  }
};

/// The observer that observes nothing: every call is empty and inlines away.
struct NoStats {
  static constexpr bool enabled = false;
  void enter(std::uint32_t /*node*/, bool /*leaf*/) {}
  void box_tests(std::uint64_t) {}
  void prim_tests(std::uint64_t) {}
  void restart() {}
  void push(std::uint64_t /*stack size after the push*/) {}
  void pop() {}
};

/// Counts into a TraversalStats.
struct Stats {
  static constexpr bool enabled = true;
  TraversalStats s;
  void enter(std::uint32_t /*node*/, bool leaf) {
    ++s.nodes_visited;
    s.leaves_visited += leaf;
  }
  void box_tests(std::uint64_t n) { s.box_tests += n; }
  void prim_tests(std::uint64_t n) { s.prim_tests += n; }
  void restart() { ++s.restarts; }
  void push(std::uint64_t size) {
    ++s.stack_pushes;
    s.max_stack_depth = std::max(s.max_stack_depth, size);
  }
  void pop() { ++s.stack_pops; }
};

}  // namespace trailbvh
