#pragma once
// Choosing a traversal policy at run time: stack, short1 ... short8, trail.
#include <array>
#include <string>
#include <string_view>
#include <type_traits>

#include "trailbvh/error.hpp"
#include "trailbvh/traversal/policies.hpp"
#include "trailbvh/traversal/stats.hpp"

namespace trailbvh {

/// How a query walks the tree: a full stack, the restart trail with a short stack of 1 to 8
/// entries, the stackless restart trail, or the stackless trail with the recorded path (trail2:
/// restarts walk down without box tests; on a binary tree this is the paper's 2-bit trail).
/// best: the pending child with the least key next (BestFirstPolicy), for point queries.
enum class Traversal { stack, short1, short2, short3, short4, short5, short6, short7, short8, trail, trail2, best };

/// Every traversal.
inline constexpr std::array<Traversal, 12> kAllTraversals = {
    Traversal::stack,  Traversal::short1, Traversal::short2, Traversal::short3, Traversal::short4, Traversal::short5,
    Traversal::short6, Traversal::short7, Traversal::short8, Traversal::trail,  Traversal::trail2, Traversal::best};

/// The traversal every query uses unless its options say otherwise: the full stack, the fastest
/// policy in every speed table of docs/RESULTS.md (one thread, 1M points and four scenes). Every
/// policy returns the same answer; the trails and short stacks keep far less state per query.
inline constexpr Traversal kDefaultTraversal = Traversal::stack;

/// Whether traversal t runs on a tree of the given arity: since 1.3 every traversal runs at every
/// arity (trail2 was binary only before).
inline bool applies(Traversal, int arity) { return arity == 2 || arity == 4 || arity == 8; }

/// "stack", "short1" ... "short8", "trail", "trail2" or "best".
inline std::string to_string(Traversal t) {
  if (t == Traversal::stack) return "stack";
  if (t == Traversal::best) return "best";
  if (t == Traversal::trail) return "trail";
  if (t == Traversal::trail2) return "trail2";
  return "short" + std::to_string(static_cast<int>(t));
}

/// Parses "stack", "short1" ... "short8", "trail", "trail2" or "best"; anything else throws InvalidInput.
inline Traversal parse_traversal(std::string_view s) {
  for (Traversal t : kAllTraversals)
    if (s == to_string(t)) return t;
  throw InvalidInput("unknown traversal '" + std::string(s) +
                     "' (expected stack, short1 ... short8, trail, trail2 or best)");
}

/// Calls f(policy) with a policy object of the chosen kind (an lvalue, default-initialised: its
/// stack is not zeroed, and is not copied — a full stack is up to 3.5 KB, and clearing or copying
/// it per query cost more than a short query).
template <int Arity, class F>
TRAILBVH_HOT inline decltype(auto) with_policy(Traversal t, F&& f) {
  auto run = [&]<class P>() TRAILBVH_HOT_LAMBDA -> decltype(auto) {
    P policy;
    return f(policy);
  };
  switch (t) {
    case Traversal::trail2:
      return run.template operator()<PathTrail<Arity>>();
    case Traversal::stack:
      return run.template operator()<FullStackPolicy<Arity>>();
    case Traversal::best:
      return run.template operator()<BestFirstPolicy<Arity>>();
    case Traversal::short1:
      return run.template operator()<ShortStackTrail<Arity, 1>>();
    case Traversal::short2:
      return run.template operator()<ShortStackTrail<Arity, 2>>();
    case Traversal::short3:
      return run.template operator()<ShortStackTrail<Arity, 3>>();
    case Traversal::short4:
      return run.template operator()<ShortStackTrail<Arity, 4>>();
    case Traversal::short5:
      return run.template operator()<ShortStackTrail<Arity, 5>>();
    case Traversal::short6:
      return run.template operator()<ShortStackTrail<Arity, 6>>();
    case Traversal::short7:
      return run.template operator()<ShortStackTrail<Arity, 7>>();
    case Traversal::short8:
      return run.template operator()<ShortStackTrail<Arity, 8>>();
    case Traversal::trail:
      break;
  }
  return run.template operator()<TrailPolicy<Arity, 0>>();
}

/// Bytes of traversal state a query keeps under traversal t on a tree of the given arity (2, 4
/// or 8; anything else throws InvalidInput).
inline std::size_t traversal_state_bytes(Traversal t, int arity) {
  auto bytes = [](auto& p) { return std::remove_cvref_t<decltype(p)>::state_bytes(); };
  if (arity == 2) return with_policy<2>(t, bytes);
  if (arity == 4) return with_policy<4>(t, bytes);
  if (arity == 8) return with_policy<8>(t, bytes);
  throw InvalidInput("arity must be 2, 4 or 8 (got " + std::to_string(arity) + ")");
}

}  // namespace trailbvh

namespace trailbvh {

/// Runs one query under the chosen traversal: calls f(policy, observer) with a fresh policy and
/// with a counting observer when `stats` is given (added to it, queries += 1), else with NoStats.
template <int Arity, class F>
TRAILBVH_HOT inline decltype(auto) run_query(Traversal t, TraversalStats* stats, F&& f) {
  return with_policy<Arity>(t, [&](auto& policy) TRAILBVH_HOT_LAMBDA {
    if (stats) {
      Stats s;
      auto result = f(policy, s);
      s.s.queries = 1;
      *stats += s.s;
      return result;
    }
    NoStats none;
    return f(policy, none);
  });
}

}  // namespace trailbvh
