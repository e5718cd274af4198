#pragma once
/// @file
/// Per-query traversal counters. The engine reports to an observer; `NoStats` does nothing and
/// compiles away, `Stats` counts.
#include <algorithm>
#include <cstdint>

namespace trailbvh {

/// Traversal counters, per query or summed over many with +=.
struct TraversalStats {
  std::uint64_t queries = 0;          ///< queries run
  std::uint64_t nodes_visited = 0;    ///< nodes entered: inner nodes whose children were tested, and leaves
  std::uint64_t box_tests = 0;        ///< boxes tested (each child of an entered inner node, and the root)
  std::uint64_t leaves_visited = 0;   ///< leaves entered (counted in nodes_visited too)
  std::uint64_t prim_tests = 0;       ///< primitives tested in visited leaves
  std::uint64_t restarts = 0;         ///< restarts from the root
  std::uint64_t stack_pushes = 0;     ///< entries pushed onto the policy's stack
  std::uint64_t stack_pops = 0;       ///< entries popped off the policy's stack (culled ones included)
  std::uint64_t max_stack_depth = 0;  ///< deepest the stack was (a maximum, not a sum, when added up)

  /// Adds `o`'s counters to these; max_stack_depth becomes the larger of the two.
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
  static constexpr bool enabled = false;  ///< false: nothing is counted
  /// @name The observer contract (trailbvh::TraversalObserver), every call a no-op
  /// @{
  void enter(std::uint32_t /*node*/, bool /*leaf*/) {}       ///< a node was entered
  void box_tests(std::uint64_t) {}                           ///< boxes were tested
  void prim_tests(std::uint64_t) {}                          ///< primitives were tested
  void restart() {}                                          ///< traversal restarted from the root
  void push(std::uint64_t /*stack size after the push*/) {}  ///< an entry was pushed
  void pop() {}                                              ///< an entry was popped
  /// @}
};

/// Counts into a TraversalStats.
struct Stats {
  static constexpr bool enabled = true;  ///< true: every event is counted
  TraversalStats s;                      ///< the counts so far
  /// A node was entered: counts a visit, and a leaf visit when `leaf`.
  void enter(std::uint32_t /*node*/, bool leaf) {
    ++s.nodes_visited;
    s.leaves_visited += leaf;
  }
  /// `n` boxes were tested.
  void box_tests(std::uint64_t n) { s.box_tests += n; }
  /// `n` primitives were tested.
  void prim_tests(std::uint64_t n) { s.prim_tests += n; }
  /// Traversal restarted from the root.
  void restart() { ++s.restarts; }
  /// An entry was pushed, leaving `size` entries on the stack.
  void push(std::uint64_t size) {
    ++s.stack_pushes;
    s.max_stack_depth = std::max(s.max_stack_depth, size);
  }
  /// An entry was popped.
  void pop() { ++s.stack_pops; }
};

}  // namespace trailbvh
