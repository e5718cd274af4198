#pragma once
/// @file
/// Traversal policies: the full stack (the baseline), best-first, and the restart trail with a short
/// stack of StackSize entries (StackSize = 0: stackless, exactly Laine's algorithm).
#include <algorithm>
#include <array>
#include <bit>
#include <cstdint>
#include <cstring>
#include <limits>

#include "trailbvh/bvh/depth.hpp"
#include "trailbvh/geometry/simd.hpp"
#include "trailbvh/traversal/concepts.hpp"
#include "trailbvh/traversal/trail.hpp"

namespace trailbvh {

namespace detail {
#if defined(TRAILBVH_USE_AVX)
// The least of v's eight lanes, in every lane (three min steps across halves, pairs and lanes).
TRAILBVH_HOT inline __m256 least_of_lanes(__m256 v) {
  v = _mm256_min_ps(v, _mm256_permute2f128_ps(v, v, 1));
  v = _mm256_min_ps(v, _mm256_shuffle_ps(v, v, 0x4e));
  return _mm256_min_ps(v, _mm256_shuffle_ps(v, v, 0xb1));
}
#endif
}  // namespace detail

/// A stack holding every pending child: the reference every other policy is measured against.
/// Its capacity covers the deepest tree the builder makes ((Arity - 1) entries per level).
template <int Arity, class NodeId = std::uint32_t>
class FullStackPolicy {
 public:
  static constexpr NodeId kNone = std::numeric_limits<NodeId>::max();  ///< "no node": descend() found none
  static constexpr int kArity = Arity;                                 ///< the branching factor it is written for
  /// Entries: (Arity - 1) a level, over the deepest tree the builders make.
  static constexpr int kCapacity = (Arity - 1) * max_inner_levels(Arity) + 1;
  /// Bytes of traversal state a query keeps (the stack at its deepest is what matters; this is
  /// the reserved size).
  static constexpr std::size_t state_bytes() { return sizeof(Entry) * kCapacity; }

  /// Starts a query.
  void begin(NodeId) { size_ = 0; }

  /// Enters the nearest survivor and pushes the others, farthest first; kNone when there are none.
  template <class O>
  TRAILBVH_HOT NodeId descend(const Children<NodeId, Arity>& ch, O& obs) {
    return ch.count == 0 ? kNone : descend_nearest(ch, ch.id[0], ch.key[0], obs);
  }

  /// descend() given ch.id[0] as `nearest` (NearestDescentPolicy): the same pushes, and
  /// `nearest` entered, as the engine has it before the sorted list.
  template <class O>
  TRAILBVH_HOT NodeId descend_nearest(const Children<NodeId, Arity>& ch, NodeId nearest, float, O& obs) {
    if (ch.count == 0) return kNone;
    for (int i = ch.count - 1; i > 0; --i) {
      stack_[size_++] = Entry{ch.id[i], ch.key[i]};
      obs.push(size_);
    }
    return nearest;
  }

  /// descend() with the survivors as a mask of slots (MaskDescentPolicy): enters the first and
  /// pushes the others, last slot first, as descend() does with survivors in slot order.
  template <class Child, class O>
  TRAILBVH_HOT NodeId descend_mask(unsigned mask, const float* keys, Child&& child, O& obs) {
    if (mask == 0) return kNone;
    const int first = std::countr_zero(mask);
    mask &= mask - 1;
    while (mask != 0) {
      const int i = 31 - std::countl_zero(mask);
      mask ^= 1u << i;
      stack_[size_++] = Entry{child(i), keys[i]};
      obs.push(size_);
    }
    return child(first);
  }

#if defined(TRAILBVH_USE_AVX2)
  /// descend() for a closest-hit ray at an 8-wide node (detail::kOctantDescent in
  /// traversal/engine.hpp), without sorting:
  /// `entry` holds the entry distances, `live` the survivors (lane masks), `order` and `child` the
  /// node's octant orders and references, `shift` the ray's octant_shift(). Enters the nearest
  /// survivor (least entry, ties to the lower slot) and pushes the others in one pair of stores,
  /// in the octant's order (WideNode::order), the last of it deepest, so that the first in it
  /// is popped first. The sorted descent lets the processor guess each slot's branch, which
  /// it does well on coherent rays and badly on incoherent ones; this one has no branch per
  /// slot (docs/RESULTS.md, "Closest-hit children in octant order").
  template <class O>
  TRAILBVH_HOT NodeId descend_octant(__m256 entry, __m256 live, const std::uint32_t* order, const NodeId* child,
                                     int shift, O& obs) requires(Arity == 8 && sizeof(NodeId) == 4) {
    const auto m = static_cast<unsigned>(_mm256_movemask_ps(live));
    if (m == 0) return kNone;
    if ((m & (m - 1)) == 0) return child[std::countr_zero(m)];
    // The nearest: the least entry among the survivors, broadcast, then its lowest lane.
    const __m256 masked = _mm256_blendv_ps(_mm256_set1_ps(std::numeric_limits<float>::infinity()), entry, live);
    const __m256 least = detail::least_of_lanes(masked);
    const int nearest =
        std::countr_zero(static_cast<unsigned>(_mm256_movemask_ps(_mm256_cmp_ps(masked, least, _CMP_EQ_OQ))) & m);
    const __m256i lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    const __m256 rest =
        _mm256_andnot_ps(_mm256_castsi256_ps(_mm256_cmpeq_epi32(lane, _mm256_set1_epi32(nearest))), live);
    // Lane j of rank_slot: the slot ranked j-th for this octant (the low 3 bits; the permutes
    // read no others). pending: bit j set when that slot is to be pushed.
    const __m256i rank_slot = _mm256_srli_epi32(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(order)), shift);
    const auto pending = static_cast<unsigned>(_mm256_movemask_ps(_mm256_permutevar8x32_ps(rest, rank_slot)));
    // Their slots, last rank first, then their references and entries as stack entries.
    const __m256i pick = _mm256_permutevar8x32_epi32(
        rank_slot, _mm256_cvtepu8_epi32(_mm_loadl_epi64(reinterpret_cast<const __m128i*>(kLastFirst[pending].data()))));
    const __m256i ids = _mm256_permutevar8x32_epi32(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(child)), pick);
    const __m256i keys = _mm256_castps_si256(_mm256_permutevar8x32_ps(entry, pick));
    push8(ids, keys, std::popcount(pending), obs);
    return child[nearest];
  }
#endif

#if defined(TRAILBVH_USE_AVX2)
  /// descend_mask() at an 8-wide node whose survivors' keys are in `keys` (lane i: slot i) and
  /// whose references are `child` (eight): the same entries in the same order (the first survivor
  /// entered, the others pushed last slot first), in one pair of stores and without a branch per
  /// survivor (an any-hit ray's survivors are as hard to guess as an incoherent closest-hit
  /// ray's: docs/RESULTS.md).
  template <class O>
  TRAILBVH_HOT NodeId descend_slots8(unsigned mask, __m256 keys, const NodeId* child,
                                     O& obs) requires(Arity == 8 && sizeof(NodeId) == 4) {
    if (mask == 0) return kNone;
    const unsigned rest = mask & (mask - 1);
    const __m256i pick =
        _mm256_cvtepu8_epi32(_mm_loadl_epi64(reinterpret_cast<const __m128i*>(kLastFirst[rest].data())));
    const __m256i ids = _mm256_permutevar8x32_epi32(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(child)), pick);
    const __m256i k = _mm256_castps_si256(_mm256_permutevar8x32_ps(keys, pick));
    push8(ids, k, std::popcount(rest), obs);
    return child[std::countr_zero(mask)];
  }
#endif

  /// Pops pending children until one is not culled by `bound` and sets `node` to it; false when the
  /// stack runs empty (traversal over).
  template <class O>
  TRAILBVH_HOT bool finish(NodeId& node, float bound, O& obs) {
    while (size_ > 0) {
      const Entry e = stack_[--size_];
      obs.pop();
      if (culled(e.key, bound)) continue;  // the bound shrank past it: not a visit
      node = e.node;
      return true;
    }
    return false;
  }

 private:
  struct Entry {
    NodeId node;
    float key;
  };
#if defined(TRAILBVH_USE_AVX2)
  // Pushes the first `count` lanes of (ids, keys), lane 0 deepest, with two stores of all eight
  // (stack_ has room for eight above its capacity at arity 8).
  template <class O>
  TRAILBVH_HOT void push8(__m256i ids, __m256i keys, int count, O& obs) {
    const __m256i lo = _mm256_unpacklo_epi32(ids, keys), hi = _mm256_unpackhi_epi32(ids, keys);
    static_assert(sizeof(Entry) == 8);
    auto* at = reinterpret_cast<__m256i*>(stack_.data() + size_);
    _mm256_storeu_si256(at, _mm256_permute2x128_si256(lo, hi, 0x20));
    _mm256_storeu_si256(at + 1, _mm256_permute2x128_si256(lo, hi, 0x31));
    for (int i = 1; i <= count; ++i) obs.push(size_ + static_cast<std::uint32_t>(i));
    size_ += static_cast<std::uint32_t>(count);
  }
#endif
  // kLastFirst[m]: the positions of m's set bits, highest first (descend_octant()'s push order).
  static constexpr std::array<std::array<std::uint8_t, 8>, 256> kLastFirst = [] {
    std::array<std::array<std::uint8_t, 8>, 256> t{};
    for (unsigned m = 0; m < 256; ++m) {
      int k = 0;
      for (int b = 7; b >= 0; --b)
        if ((m >> b & 1u) != 0) t[m][k++] = static_cast<std::uint8_t>(b);
    }
    return t;
  }();
  // Arity 8: room for push8()'s eight stored entries (descend_octant(), descend_slots8()) above
  // the last pushed one.
  std::array<Entry, kCapacity + (Arity == 8 ? 8 : 0)> stack_;
  std::uint32_t size_ = 0;
};

/// Best-first: the pending child with the least key is entered next, wherever it is in the tree,
/// so a point query enters only the nodes nearer than the answer (and those nearer than the
/// bound at the time they are reached); a depth-first stack also enters, in the subtree it is
/// in, nodes that a nearer sibling's answer would have culled (docs/RESULTS.md, "Best-first
/// closest points": 0.68-0.96x the instructions of the full stack on 8-wide trees).
///
/// Each inner node's sorted survivors are kept as one run, and the runs' first pending keys (their
/// heads) in an array whose least is found by a scan, in eight-lane steps where the build has AVX;
/// a node's nearest survivor is entered at once when no head is nearer, as a stack would. This
/// took 0.84x the full stack's instructions on the dragon's far closest-point queries, where a
/// binary heap of pending children took 1.5x its time: its sifts are branches that cannot be
/// guessed. When `Runs` runs are pending the policy goes depth-first, on a full stack of its own,
/// until the subtree it was in is finished, so its state is bounded and no node is entered twice.
/// Equal keys are taken in a fixed order, and leaves break ties by primitive index, so answers
/// are those of every other policy.
template <int Arity, class NodeId = std::uint32_t, int Runs = 64>
class BestFirstPolicy {
  static_assert(Runs > 0 && Runs % 8 == 0, "runs come in eight-lane steps");

 public:
  static constexpr NodeId kNone = std::numeric_limits<NodeId>::max();  ///< "no node": descend() found none
  static constexpr int kArity = Arity;                                 ///< the branching factor it is written for
  /// A query's state is set by begin() and read by nobody after it (LocalStatePolicy).
  static constexpr bool kLocalState = true;
  /// Bytes of traversal state a query keeps (the runs, their heads and the fallback stack).
  static constexpr std::size_t state_bytes() { return sizeof(BestFirstPolicy); }

  /// Starts a query.
  void begin(NodeId) {
    runs_ = 0;
    pending_ = 0;
    least_ = std::numeric_limits<float>::infinity();
    depth_first_ = false;
  }

  /// Enters the nearest survivor when no pending child is nearer (keeping the others as a run);
  /// otherwise keeps them all and returns kNone, so that finish() takes the least pending key.
  template <class O>
  TRAILBVH_HOT NodeId descend(const Children<NodeId, Arity>& ch, O& obs) {
    return ch.count == 0 ? kNone : descend_nearest(ch, ch.id[0], ch.key[0], obs);
  }

  /// descend() given ch.id[0] and ch.key[0] as `first` and `first_key` (NearestDescentPolicy),
  /// as the engine has them before the sorted list.
  template <class O>
  TRAILBVH_HOT NodeId descend_nearest(const Children<NodeId, Arity>& ch, NodeId first, float first_key, O& obs) {
    if (ch.count == 0) return kNone;
    if (depth_first_) return stack_.descend_nearest(ch, first, first_key, obs);
    const bool nearest = !(least_ < first_key);
    if (nearest && ch.count == 1) return first;
    if (runs_ == Runs) {
      // Full: the subtree of this node goes depth-first (finish() comes back when it is done).
      depth_first_ = true;
      return stack_.descend_nearest(ch, first, first_key, obs);
    }
    if (runs_ % 8 == 0)
      for (int i = 0; i < 8; ++i) head_[runs_ + i] = std::numeric_limits<float>::infinity();  // the scan's lanes
    Run& r = run_[runs_];
    // Whole arrays (slots past the survivors may be unset: memcpy copies them as bytes).
    std::memcpy(r.key, ch.key, sizeof(r.key));
    std::memcpy(r.id, ch.id, sizeof(r.id));
    r.count = ch.count;
    r.at = nearest ? 1 : 0;
    const float head = ch.key[r.at];
    if (head < least_) {  // equal keys: the older run stays the least
      least_ = head;
      least_at_ = runs_;
    }
    head_[runs_++] = head;
    for (int i = r.at; i < ch.count; ++i) obs.push(++pending_);
    return nearest ? first : kNone;
  }

  /// Sets `node` to the pending child with the least key (the first run's at equal keys); false
  /// when none is left within `bound` (every other pending key is at least that one).
  template <class O>
  TRAILBVH_HOT bool finish(NodeId& node, float bound, O& obs) {
    if (depth_first_) {
      if (stack_.finish(node, bound, obs)) return true;
      depth_first_ = false;
    }
    if (runs_ == 0) return false;
    if (culled(least_, bound)) {
      for (; pending_ > 0; --pending_) obs.pop();  // discarded: popped, not visited
      runs_ = 0;
      return false;
    }
    obs.pop();
    --pending_;
    // The least run is known before the scan: the node to enter next is read first, and the
    // scan for the next least runs while that node's memory arrives.
    const int i = least_at_;
    Run& r = run_[i];
    node = r.id[r.at];
    if (++r.at < r.count) {
      head_[i] = r.key[r.at];
      find_least();
      return true;
    }
    // The run is spent: the last one takes its place (the order of equal keys stays fixed, as
    // it depends only on what came before).
    --runs_;
    if (i != runs_) {
      r = run_[runs_];
      head_[i] = head_[runs_];
    }
    head_[runs_] = std::numeric_limits<float>::infinity();
    find_least();
    return true;
  }

 private:
  struct Run {
    float key[Arity];  // the node's survivors, nearest first
    NodeId id[Arity];
    int at;     // the next pending one
    int count;  // survivors
  };
  // Sets least_ and least_at_ (the first run with the least head) by a scan. Lanes from runs_ to
  // the next multiple of eight hold +inf, so the AVX scan reads whole vectors.
  TRAILBVH_HOT void find_least() {
#if defined(TRAILBVH_USE_AVX)
    __m256 m = _mm256_loadu_ps(head_.data());
    for (int i = 8; i < runs_; i += 8) m = _mm256_min_ps(m, _mm256_loadu_ps(head_.data() + i));
    m = detail::least_of_lanes(m);
    least_ = _mm256_cvtss_f32(m);
    for (int i = 0;; i += 8) {
      const auto hit =
          static_cast<unsigned>(_mm256_movemask_ps(_mm256_cmp_ps(_mm256_loadu_ps(head_.data() + i), m, _CMP_EQ_OQ)));
      if (hit != 0 || i + 8 >= runs_) {
        least_at_ = i + std::countr_zero(hit);  // runs_ == 0: every lane +inf, lane 0 matches
        return;
      }
    }
#else
    least_ = std::numeric_limits<float>::infinity();
    for (int i = 0; i < runs_; ++i)
      if (head_[i] < least_) {
        least_ = head_[i];
        least_at_ = i;
      }
#endif
  }

  std::array<float, Runs> head_;  // each run's head key
  std::array<Run, Runs> run_;
  int runs_ = 0;
  float least_ = std::numeric_limits<float>::infinity();  // the least head (+inf without runs)
  int least_at_ = 0;                                      // the first run with that head
  std::uint32_t pending_ = 0;                             // children kept in runs (for the observer)
  bool depth_first_ = false;
  FullStackPolicy<Arity, NodeId> stack_;
};

/// Where TrailPolicy's LevelKeys may be on: with the recorded path and the fix for a shrunk bound.
template <bool FixShrunkBound, bool RecordPath>
inline constexpr bool kLevelKeysFit = (RecordPath && FixShrunkBound);
/// Where it is on by default: the stackless trail among those.
template <int StackSize, bool FixShrunkBound, bool RecordPath>
inline constexpr bool kLevelKeysDefault = StackSize == 0 && kLevelKeysFit<FixShrunkBound, RecordPath>;

/// Restart-trail traversal with a short stack of StackSize entries (0 = stackless).
///
/// State: the trail and level registers (trail.hpp), the pop level (the level last incremented),
/// and a stack of StackSize entries, each the pending children of one node (its survivors after
/// the one entered, nearest first: at arity 2 the one sibling). It holds the nodes with pending
/// children at the StackSize deepest levels of the path; pushing onto a full stack drops the
/// oldest (shallowest) entry, whose children a restart from the root recovers later. (One entry
/// per child, as in the paper's binary short stack, let a single 8-wide node's seven pending
/// children fill the stack; an entry per node is Ylitie, Karras and Laine's wide-traversal stack.)
///
/// At an entered inner node with m sorted survivors, let c be the node's trail field:
///  - at the pop level, c counts the finished children: enter survivor c if c < m; otherwise the
///    bound shrank and culled the rest, so the node is finished (the paper's fix for shortened
///    rays; FixShrunkBound = false removes it and the early end below, for the test that shows
///    the fix is needed);
///  - elsewhere the trail steers: survivor c, or the last survivor when c is "last" (on a fresh
///    level c is 0, so this is the nearest child);
///  - entering the last survivor sets the field to "last"; the survivors after the one entered
///    are pushed as one entry.
/// When a subtree is finished the trail advances; if the stack's top entry is at the new pop level,
/// its nearest pending child is the next sibling: a culled one ends its node (culling removes a
/// suffix of the ordering: set "last", drop the entry, advance again), otherwise it is entered (the
/// entry's last child sets "last" and drops the entry). Else a restart from the root: the stack
/// only ever holds the top of what a full stack would hold, whole levels at a time, so when the
/// next sibling is not on top, nothing is. Unless every
/// survivor the stack could not keep (`lost`: the least key of those) is culled by now: then
/// nothing is left to find and the query ends without the restart. (The stackless trail with the
/// recorded path keeps such a key per level instead, and so restarts only to enter a node it has
/// not entered: see LevelKeys.)
///
/// RecordPath (the paper's "two bits per level", generalised to short stacks and every arity): a
/// second register, `path`, laid out like the trail, holds per level the slot of the child the path
/// went through (1 bit for a binary tree, 2 for 4 children, 3 for 8), written whenever a node is
/// entered, from a descent or from the short stack. On a restart the levels above the pop level
/// follow it without testing any box (the child we are inside is never culled: it is unfinished)
/// and only the pop level and below are tested as usual.
///
/// LevelKeys (with the recorded path; the default for the stackless trail, and ShortStackTrail's
/// form at arity 2): a least key per level in place of `lost` (see level_lost_ below), and a
/// restart that enters the pop level's next child without testing that node again where the
/// policy knows which it is (at arity 2 always; above it only stackless, see next_ below). With a
/// short stack the levels a restart passes are all steered (no refill): a binary tree's boxes are
/// then tested once per query, as under the full stack, and the stack saves the restarts that
/// would have walked down to its entries. Off, a binary tree's stackless policy is the paper's
/// 2-bit trail as published (TwoBitTrail).
template <int Arity, int StackSize, class NodeId = std::uint32_t, bool FixShrunkBound = true, bool RecordPath = false,
          bool LevelKeys = kLevelKeysDefault<StackSize, FixShrunkBound, RecordPath>>
class TrailPolicy {
  static_assert(!LevelKeys || kLevelKeysFit<FixShrunkBound, RecordPath>,
                "a key per level needs the recorded path and the fix for a shrunk bound");

 public:
  using Code = TrailCode<kTrailBits<Arity>>;                           ///< the trail arithmetic for this arity
  using Word = typename Code::Word;                                    ///< the trail register type
  static constexpr NodeId kNone = std::numeric_limits<NodeId>::max();  ///< "no node": descend() found none
  static constexpr int kArity = Arity;                                 ///< the branching factor it is written for
  static constexpr int kStackSize = StackSize;                         ///< short-stack entries (0: stackless)
  /// LocalStatePolicy: begin() sets all a query reads and nothing reads the state afterwards, so
  /// traverse() runs each query on a local policy whose registers stay in registers.
  static constexpr bool kLocalState = true;
  /// Bytes of traversal state a query keeps: the registers (the path under RecordPath and, with a
  /// short stack and without LevelKeys, the refill level), the least lost key, the short stack,
  /// the index of its bottom entry and its size; under LevelKeys a least key per level in place of
  /// the lost key, and for the stackless trail above arity 2 per level the next child's slot and
  /// the least key after it.
  static constexpr std::size_t state_bytes() {
    return (RecordPath ? (kRefill ? 5 : 4) : 3) * sizeof(Word) + StackSize * sizeof(Entry) +
           (StackSize ? 2 * sizeof(std::uint32_t) : 0) +
           (LevelKeys ? Code::kLevels * (sizeof(float) + (kNextKnown ? sizeof(float) + 1 : 0)) : sizeof(float));
  }

  /// Starts a query at `root`: an empty trail and stack.
  void begin(NodeId root) {
    root_ = root;
    trail_ = 0;
    path_ = 0;
    level_ = Code::root_level();
    pop_ = Code::kSentinel;  // no pop level yet: nothing is steered, no node is at it
    if constexpr (!LevelKeys) lost_ = std::numeric_limits<float>::infinity();
    if constexpr (StackSize > 0) size_ = 0;
  }

  /// RecordPath only (SteeringPolicy): on the restart path (above the pop level) the recorded
  /// slot; under LevelKeys at the pop level the next child's slot where it is known (next_);
  /// else -1.
  TRAILBVH_HOT int steer() requires RecordPath {
    const Word cl = Code::child_level(level_);
    if (cl < pop_) return -1;  // below the pop level (a descent since the last advance): tested
    if (cl > pop_) {
      // The restart's path, but for the levels a short stack's restart refills.
      if (!kRefill || cl > refill_ || Code::field(trail_, cl) == Code::kLast) {
        level_ = cl;
        return static_cast<int>(Code::field(path_, cl));
      }
      return -1;
    }
    if constexpr (LevelKeys) {
      // finish() restarts only when the pop level's key says its next child survives, so that
      // child is entered without testing the node: the one a test would pick (the survivors'
      // order does not depend on the bound, and culling removes a suffix of it).
      int slot;
      if constexpr (Arity == 2) {
        slot = 1 - static_cast<int>(Code::field(path_, cl));  // the one sibling left, the last
        Code::set_last(trail_, cl);
      } else if constexpr (!kNextKnown) {
        return -1;
      } else {
        const std::size_t i = level_index(cl);
        if (next_[i] == kNextUnknown) return -1;
        slot = next_[i] & kNextSlot;
        if ((next_[i] & kNextLast) != 0) {
          Code::set_last(trail_, cl);
        } else {
          level_lost_[i] = after_next_[i];  // the survivors after it: known by key, not by slot
          next_[i] = kNextUnknown;
        }
      }
      record(cl, slot);
      level_ = cl;
      return slot;
    }
    return -1;
  }

  /// Picks the survivor the trail says to enter (see above) and pushes those after it onto the short
  /// stack; kNone when the node is finished.
  template <class O>
  TRAILBVH_HOT NodeId descend(const Children<NodeId, Arity>& ch, O& obs) {
    // No survivor: every case below picks none and changes nothing.
    return ch.count == 0 ? kNone : descend_nearest(ch, ch.id[0], ch.key[0], obs);
  }

  /// descend() given ch.id[0] as `nearest` (NearestDescentPolicy), as the engine has it before
  /// the sorted list: entered where the pick is the nearest survivor (every fresh level).
  template <class O>
  TRAILBVH_HOT NodeId descend_nearest(const Children<NodeId, Arity>& ch, NodeId nearest, float, O& obs) {
    const Word cl = Code::child_level(level_);
    const int m = ch.count;
    int pick;
    if (fresh(cl)) {
      pick = m > 0 ? 0 : -1;  // the nearest survivor
    } else {
      const int c = static_cast<int>(Code::field(trail_, cl));
      constexpr int last = static_cast<int>(Code::kLast);
      if (FixShrunkBound && cl == pop_) {
        pick = c < m ? c : -1;  // c >= m: culling removed the unfinished children
      } else {
        pick = c == last ? m - 1 : c;
        if (pick >= m) pick = -1;  // nothing left (or a key above the bound: nothing to find there)
      }
    }
    if (pick < 0) return kNone;
    if constexpr (RecordPath) record(cl, ch.slot[pick]);
    level_ = cl;
    if (pick == m - 1) {
      Code::set_last(trail_, cl);
      return pick == 0 ? nearest : ch.id[pick];
    }
    // The survivors after `pick` are pending: one entry holds them all (stackless: lost).
    if constexpr (StackSize > 0) {
      push(ch, pick + 1, m, static_cast<std::uint8_t>(std::countr_zero(cl)), obs);
      if constexpr (LevelKeys) {  // the least of the keys pushed (the list is in slot order for some visitors)
        float least = ch.key[pick + 1];
        if constexpr (Arity > 2)
          for (int i = pick + 2; i < m; ++i) least = std::min(least, ch.key[i]);
        level_lost_[level_index(cl)] = least;
      }
    } else {
      float after = std::numeric_limits<float>::infinity();  // least key after the next one
      if constexpr (Arity > 2)                               // a binary node leaves at most one
        for (int i = pick + 2; i < m; ++i) after = std::min(after, ch.key[i]);
      leave(cl, ch.slot[pick + 1], ch.key[pick + 1], pick + 2 == m, after);
      (void)obs;
    }
    return pick == 0 ? nearest : ch.id[pick];
  }

  /// descend() with the survivors as a mask of slots (MaskDescentPolicy; an unordered visitor's
  /// children are in slot order): survivor c is the c-th set bit, and an entry holds the node's
  /// keys by slot, the pending survivors' ids at their slots and the mask of those still pending.
  /// The same choice, the same entries and the same restarts as descend() on the survivors in slot
  /// order, without building that list (or copying a whole one into the entry).
  template <class Child, class O>
  requires(Arity > 2) TRAILBVH_HOT NodeId descend_mask(unsigned mask, const float* keys, Child&& child, O& obs) {
    const Word cl = Code::child_level(level_);
    int slot;
    unsigned rest;
    if (fresh(cl)) {
      if (mask == 0) return kNone;
      slot = std::countr_zero(mask);  // the first survivor
      rest = mask & (mask - 1);
    } else if (const unsigned c = Code::field(trail_, cl); c == Code::kLast && !(FixShrunkBound && cl == pop_)) {
      if (mask == 0) return kNone;
      slot = 31 - std::countl_zero(mask);  // the last survivor
      rest = 0;
    } else {
      // Survivor c (at the pop level: c children finished); none when c >= the survivors.
      if (c >= static_cast<unsigned>(std::popcount(mask))) return kNone;
      for (unsigned k = 0; k < c; ++k) mask &= mask - 1;
      slot = std::countr_zero(mask);
      rest = mask & (mask - 1);
    }
    if constexpr (RecordPath) record(cl, slot);
    level_ = cl;
    if (rest == 0) {
      Code::set_last(trail_, cl);
      return child(slot);
    }
    if constexpr (StackSize > 0) {
      Entry& e = push_slot(obs);
      std::copy_n(keys, Arity, e.key);
      if constexpr (RecordPath) std::copy_n(kSlots.data(), Arity, e.slot);
      // Every slot's reference, pending or not (the mask says which are): a fixed-length copy
      // rather than a branch per pending child.
      for (int i = 0; i < Arity; ++i) e.id[i] = child(i);
      e.pending = static_cast<Pending>(rest);
      e.level_bit = static_cast<std::uint8_t>(std::countr_zero(cl));
      if constexpr (LevelKeys) level_lost_[level_index(cl)] = least_pending(e);
    } else {
      const int next = std::countr_zero(rest);
      float after = std::numeric_limits<float>::infinity();  // least key after the next one
      for (unsigned p = rest & (rest - 1); p != 0; p &= p - 1) after = std::min(after, keys[std::countr_zero(p)]);
      leave(cl, next, keys[next], (rest & (rest - 1)) == 0, after);
      (void)obs;
    }
    return child(slot);
  }

  /// Advances the trail and sets `node` to the next sibling from the stack, or to the root on a
  /// restart; false when the carry reached the sentinel (traversal over).
  template <class O>
  TRAILBVH_HOT bool finish(NodeId& node, float bound, O& obs) {
    Word lvl = level_;
    for (;;) {
      if (!Code::advance(trail_, lvl)) return false;
      pop_ = lvl;
      if constexpr (StackSize > 0) {
        if (size_ > 0 && top().level_bit == static_cast<std::uint8_t>(std::countr_zero(lvl))) {
          Entry& e = top();
          const int i = std::countr_zero(static_cast<unsigned>(e.pending));
          obs.pop();
          if (culled(e.key[i], bound)) {
            // Culling removes a suffix of the ordering: the siblings after it go too.
            drop_top();
            Code::set_last(trail_, lvl);
            continue;
          }
          e.pending &= static_cast<Pending>(e.pending - 1);
          if (Arity == 2 || e.pending == 0) {  // its node's last survivor
            Code::set_last(trail_, lvl);
            drop_top();
          } else if constexpr (LevelKeys) {
            level_lost_[level_index(lvl)] = least_pending(e);  // for a restart once it is dropped
          }
          if constexpr (RecordPath) record(lvl, e.slot[i]);
          level_ = lvl;
          node = e.id[i];
          return true;
        }
        size_ = 0;  // never anything here: the short stack holds the top of the full stack
      }
      if constexpr (LevelKeys) {
        // The node at the pop level (its entry, if it had one, dropped) has no child left that
        // the bound does not cull: it is finished, and a restart would only find that out.
        if (culled(level_lost_[level_index(lvl)], bound)) {
          Code::set_last(trail_, lvl);
          continue;
        }
        // Else a restart enters that child (culling removes a suffix of the sorted survivors,
        // so the first unfinished one survives).
      }
      // Every unfinished subtree is now one that was lost: when the bound culls them all, a
      // restart would only find that out. Else restart; without RecordPath the restart's descents
      // push or lose every unfinished sibling again, so the record starts afresh.
      // (LevelKeys: the pop level's key above says a restart finds something.)
      if constexpr (!LevelKeys)
        if (FixShrunkBound && culled(lost_, bound)) return false;
      if constexpr (!RecordPath) lost_ = std::numeric_limits<float>::infinity();
      if constexpr (kRefill) {
        // The restart refills the short stack: of the levels above the pop level whose node has
        // unfinished children, the deepest StackSize - 1 are tested (and their pending children
        // pushed) as on the first descent; the levels above those are steered. The pop level
        // below fills the remaining entry.
        Word pending = Code::pending_levels(trail_) & ~((pop_ << 1) - 1);
        refill_ = 0;
        for (int i = 0; i < StackSize - 1 && pending; ++i) {
          refill_ = pending & -pending;
          pending &= pending - 1;
        }
      }
      level_ = Code::root_level();
      node = root_;
      obs.restart();
      return true;
    }
  }

  /// The current trail register.
  Word trail() const { return trail_; }

 private:
  // One node's pending children. From descend(): its sorted survivors (copied whole: a fixed-size
  // copy is a few vector moves), position i the i-th nearest. From descend_mask(): its keys and
  // pending survivors by slot. Either way `pending` has bit i set for each position still to
  // enter, the lowest next, and the highest is the node's last survivor. Binary: just the far
  // child (pending = 1), 12 bytes.
  static constexpr int kEntryChildren = Arity == 2 ? 1 : Arity;
  using Pending = std::uint8_t;
  static_assert(kEntryChildren <= 8, "Pending holds one bit per child");
  struct Entry {
    NodeId id[kEntryChildren];
    float key[kEntryChildren];
    std::uint8_t slot[kEntryChildren];  // their slots in the node (RecordPath)
    Pending pending;                    // positions still pending
    std::uint8_t level_bit;             // the node's children's level, as the index of its bit
  };
  // Slot i at position i: descend_mask()'s entries (RecordPath).
  static constexpr std::array<std::uint8_t, kEntryChildren> kSlots = [] {
    std::array<std::uint8_t, kEntryChildren> a{};
    for (int i = 0; i < kEntryChildren; ++i) a[i] = static_cast<std::uint8_t>(i);
    return a;
  }();

  // Whether the field at `level` is known to be 0 (nothing of that node finished or steered):
  // it lies below the pop level. Each advance() clears every field below the level it
  // increments (the new pop level), and until the next advance() each level below it is
  // descended at most once (a descent moves one level down), so such a field is read before
  // anything writes it. Above the pop level (a restart's path) and at it, the trail is read.
  // descend() and descend_mask() take a branch of their own for it rather than reading the field
  // as 0: the same instructions, but the 8-wide stackless trail's closest hit kept 12-16 % more
  // mispredictions in callgrind with the field taken as 0 (docs/RESULTS.md, "Levels below the
  // pop level are not read").
  bool fresh(Word level) const { return level < pop_; }

  // A survivor left for a restart to find: the least key of those is kept.
  // (LevelKeys: its level's key already holds it.)
  void lose([[maybe_unused]] float key) {
    if constexpr (!LevelKeys) lost_ = std::min(lost_, key);
  }

  // The stackless trail with the recorded path keeps, per level, the least key of the
  // survivors its node left after the one entered (level_lost_), where the others keep one least
  // key since the last restart (lost_). Its restarts steer through the levels above the pop level
  // without testing their nodes, so they never lose those nodes' pending children again, and one
  // key would have to hold every key lost since the query began, of subtrees long finished too:
  // on Sibenik's camera rays at arity 4 that made 6.4 restarts a ray, against the 1-bit trail's
  // 4.5 (docs/RESULTS.md, "A least key per level"). With a key per level, finish() knows
  // without a restart when the pop level's node has nothing left that the bound does not cull,
  // so every restart enters a node it has not entered before. A node's key is set whenever the
  // node is tested with survivors left after the one entered: on its first descent, and at the
  // pop level of a restart, which tests it again. A binary tree's keys (62 levels, 248 bytes) are
  // half of its full stack, against the paper's form's 36; but 68-78 % of the paper's restarts for
  // closest points near the surface found nothing, and the keys took trail2 there from 1.47-1.58x
  // the full stack's time to 1.12-1.29x (docs/RESULTS.md, "Keys per level for binary trees").
  // LevelKeys = false keeps the paper's form (TwoBitTrail). With a short stack (LevelKeys on) a
  // level's key is also set when its entry is pushed and updated when a child is popped from it,
  // so it is right once the entry is dropped; a short stack without the keys restarts and tests
  // the path again instead (the stack's `lost` key is one since the last restart).
  static constexpr std::size_t level_index(Word level) {
    return static_cast<std::size_t>(std::countr_zero(level)) / kTrailBits<Arity>;
  }
  // The stackless trail left survivors at the node whose children are at `level`: the next of them
  // (the one a restart enters: its slot and key, and whether it is the last) and the least key of
  // those after it (+inf: none). Their least key goes to that level's key (LevelKeys) or into
  // lost_; under LevelKeys above arity 2 the next one's slot and the key after it are kept too.
  void leave(Word level, [[maybe_unused]] int next, float next_key, [[maybe_unused]] bool next_last, float after) {
    const float least = std::min(next_key, after);
    if constexpr (LevelKeys) {
      const std::size_t i = level_index(level);
      level_lost_[i] = least;
      if constexpr (kNextKnown) {
        next_[i] = static_cast<std::uint8_t>(next | (next_last ? kNextLast : 0));
        after_next_[i] = after;
      }
    } else {
      lose(least);
    }
  }

  // Writes `slot` into the path's field at `level`.
  void record(Word level, int slot) { path_ = (path_ & ~(level * Code::kLast)) | (level * static_cast<Word>(slot)); }

  // The short stack holds the newest StackSize entries in a ring from `bottom_`: a push onto a
  // full stack drops the oldest (bottom) entry, whose least pending key is then lost.
  static std::uint32_t wrap(std::uint32_t i) { return i >= StackSize ? i - StackSize : i; }
  // The entry a push fills (the new top).
  template <class O>
  Entry& push_slot(O& obs) {
    if (size_ == StackSize) {
      const Entry& b = short_[bottom_];
      for (unsigned p = b.pending; p != 0; p &= p - 1) lose(b.key[std::countr_zero(p)]);
      bottom_ = wrap(bottom_ + 1);
      --size_;
    }
    Entry& e = short_[wrap(bottom_ + size_)];
    ++size_;
    obs.push(size_);
    return e;
  }
  template <class O>
  void push(const Children<NodeId, Arity>& ch, int next, int end, std::uint8_t level_bit, O& obs) {
    if constexpr (StackSize > 0) {
      Entry& e = push_slot(obs);
      if constexpr (Arity == 2) {  // next = 1, end = 2: the far child
        e.id[0] = ch.id[1];
        e.key[0] = ch.key[1];
        if constexpr (RecordPath) e.slot[0] = static_cast<std::uint8_t>(ch.slot[1]);
        e.pending = 1;
      } else {
        std::copy_n(ch.id, Arity, e.id);
        std::copy_n(ch.key, Arity, e.key);
        if constexpr (RecordPath)
          for (int i = 0; i < Arity; ++i) e.slot[i] = static_cast<std::uint8_t>(ch.slot[i]);
        e.pending = static_cast<Pending>((1u << end) - (1u << next));
      }
      e.level_bit = level_bit;
    }
  }
  Entry& top() { return short_[wrap(bottom_ + size_ - 1)]; }
  // The least key of an entry's pending children (LevelKeys: its level's key).
  static float least_pending(const Entry& e) {
    float k = std::numeric_limits<float>::infinity();
    for (unsigned p = e.pending; p != 0; p &= p - 1) k = std::min(k, e.key[std::countr_zero(p)]);
    return k;
  }
  void drop_top() { --size_; }

  NodeId root_{};
  Word trail_ = 0, path_ = 0, level_ = 0, pop_ = 0;
  struct Empty {};
  // Not initialised: begin() empties it, and an entry is written before it is read. (Zeroing it
  // cost every query about 38 instructions at arity 8, where the policy is made per query.)
  [[no_unique_address]] std::conditional_t<(StackSize > 0), std::array<Entry, (StackSize > 0 ? StackSize : 1)>, Empty>
      short_;
  std::uint32_t size_ = 0, bottom_ = 0;
  // The least key of the survivors lost since the last restart (+inf: none); not under LevelKeys.
  [[no_unique_address]] std::conditional_t<LevelKeys, Empty, float> lost_{};
  // LevelKeys: per level (level_index()), the least key of its node's survivors left after the
  // one entered. Not initialised: a level's entry is written before finish() reads it.
  [[no_unique_address]] std::conditional_t<LevelKeys, std::array<float, Code::kLevels>, Empty> level_lost_;
  // LevelKeys above arity 2: per level, the slot of the survivor a restart enters next (kNextSlot
  // bits; kNextLast: it is the node's last), and the least key of the survivors after it. Set with
  // level_lost_; steer() enters that survivor without testing the node, and what comes after it is
  // then known by key only (kNextUnknown): the next restart there tests the node, as every one of
  // them did before (docs/TRAILS.md, "The pop level's next child"). A binary tree needs neither:
  // its pop level's next child is the sibling of the one the path records, and the last.
  static constexpr std::uint8_t kNextSlot = 7, kNextLast = 8, kNextUnknown = 0xff;
  static constexpr bool kNextKnown = LevelKeys && Arity > 2 && StackSize == 0;
  [[no_unique_address]] std::conditional_t<kNextKnown, std::array<std::uint8_t, Code::kLevels>, Empty> next_;
  [[no_unique_address]] std::conditional_t<kNextKnown, std::array<float, Code::kLevels>, Empty> after_next_;
  // Whether a restart refills the short stack (RecordPath with a short stack, without LevelKeys):
  // then refill_ is the highest of the levels it tests above the pop level.
  static constexpr bool kRefill = RecordPath && StackSize > 1 && !LevelKeys;
  Word refill_ = 0;
};

/// The stackless restart trail: Laine's algorithm.
template <int Arity>
using StacklessTrail = TrailPolicy<Arity, 0>;
/// The stackless trail with the recorded path (restarts follow it without box tests) and a least key
/// per level (`trail2`); for a binary tree, the paper's 2-bit trail with those keys.
template <int Arity = 2>
using PathTrail = TrailPolicy<Arity, 0, std::uint32_t, true, true>;
/// The paper's 2-bit trail as published: the stackless binary trail with the recorded path and one
/// least lost key, 36 bytes of state.
using TwoBitTrail = TrailPolicy<2, 0, std::uint32_t, true, true, false>;
/// The restart trail with a short stack of N entries; on a binary tree with the recorded path
/// and a key per level (LevelKeys), which there took short3's closest points from 1.13-1.66x the
/// full stack's time to 1.00-1.19x and its kNN from 1.12-1.31x to 1.00-1.11x in trailbench
/// (docs/RESULTS.md, "Binary short stacks with keys per level"). Above arity 2 the plain form was
/// as fast or faster.
template <int Arity, int N>
using ShortStackTrail = TrailPolicy<Arity, N, std::uint32_t, true, Arity == 2, Arity == 2>;

}  // namespace trailbvh
