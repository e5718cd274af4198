#pragma once
/// @file
/// The restart trail register (Laine, HPG 2010), for binary and wide trees.
///
/// One 64-bit `trail` register holds a field of Bits bits per inner level: 1 bit for a binary tree,
/// 2 for 4 children, 3 for 8. A `level` register is a single set bit: the lowest bit of the field
/// that the current node's parent uses for its decision. The root's level is bit 63, the sentinel:
/// when a carry reaches it, traversal is over. Descending one level shifts `level` right by Bits.
///
/// Meaning of a field (binary: Laine's bit): the number of the node's ordered, non-culled children
/// already finished, with "last" (all ones) once the last surviving child has been entered. For one
/// bit: 0 = not visited, or two children and the near one unfinished; 1 = one child, or the near
/// one finished.
///
/// When the subtree under `level` is finished:   trail &= -level; trail += level;
/// clears every field below and adds one at this level, the carry running up through "last" fields;
/// then the new level is the field of the lowest set bit — for one bit, the paper's
/// t = trail >> 1; level = ((t - 1) ^ t) + 1. Bit 0 of a binary trail is never a level (the paper's
/// formula needs it free), which leaves 62 levels under the sentinel; 31 for Bits = 2, 21 for 3.
#include <array>
#include <bit>
#include <cstdint>

#include "trailbvh/bvh/depth.hpp"

namespace trailbvh {

/// The trail and level register arithmetic for fields of `Bits` bits (1 to 3) per inner level.
template <int Bits>
struct TrailCode {
  static_assert(Bits >= 1 && Bits <= 3);
  using Word = std::uint64_t;  ///< the register type of the trail and of a level
  /// The "last" field value (all ones): the last surviving child has been entered.
  static constexpr Word kLast = (Word{1} << Bits) - 1;
  static constexpr Word kSentinel = Word{1} << 63;  ///< the root's level
  /// Inner levels (depth 0 .. kLevels - 1) that have a field under the sentinel.
  static constexpr int kLevels = (Bits == 1 ? 62 : 63 / Bits);

  /// The level at which traversal starts: the sentinel.
  static constexpr Word root_level() { return kSentinel; }
  /// The level one below `level` (shifted right by Bits).
  static constexpr Word child_level(Word level) { return level >> Bits; }
  /// Level of the field that a node at `depth` writes (its children's level).
  static constexpr Word decision_level(int depth) { return kSentinel >> (Bits * (depth + 1)); }

  /// The value of the field of `trail` at `level`.
  static constexpr unsigned field(Word trail, Word level) {
    if constexpr (Bits == 1) return (trail & level) != 0;
    return static_cast<unsigned>((trail >> std::countr_zero(level)) & kLast);
  }
  /// Sets the field of `trail` at `level` to "last".
  static constexpr void set_last(Word& trail, Word level) { trail |= level * kLast; }

  /// Every level's bit (the lowest bit of its field), the sentinel excluded.
  static constexpr Word kLevelBits = [] {
    Word m = 0;
    for (int d = 0; d < kLevels; ++d) m |= decision_level(d);
    return m;
  }();
  /// The levels whose field is not "last": the node there has children left to finish.
  static constexpr Word pending_levels(Word trail) {
    Word f = ~trail;
    if constexpr (Bits >= 2) f |= f >> 1;
    if constexpr (Bits == 3) f |= ~trail >> 2;
    return f & kLevelBits;
  }

  /// The subtree entered at `level` is finished: advance the trail. Returns false when the carry
  /// reached the sentinel (traversal over); else sets `level` to the level of the field that was
  /// incremented — the level of the next node to visit.
  static constexpr bool advance(Word& trail, Word& level) {
    trail &= -level;
    trail += level;
    if (trail & kSentinel) return false;
    if constexpr (Bits == 1) {
      const Word t = trail >> 1;
      level = ((t - 1) ^ t) + 1;
    } else {
      level = Word{1} << kFieldLevel[std::countr_zero(trail)];
    }
    return true;
  }

  /// For each bit of the trail, the bit index of its field's level (the field's lowest bit): the
  /// bit's distance from the sentinel rounded up to a whole field, looked up instead of divided.
  /// (Bits below the lowest field are never set; they map to bit 0.)
  static constexpr std::array<std::uint8_t, 64> kFieldLevel = [] {
    std::array<std::uint8_t, 64> t{};
    for (int b = 0; b < 64; ++b) {
      const int fields = (63 - b + Bits - 1) / Bits;
      t[static_cast<std::size_t>(b)] = static_cast<std::uint8_t>(63 - Bits * fields >= 0 ? 63 - Bits * fields : 0);
    }
    return t;
  }();
};

/// Trail bits per level for a tree with `Arity` children per node.
template <int Arity>
inline constexpr int kTrailBits = Arity <= 2   ? 1
                                  : Arity <= 4 ? 2
                                               : 3;

// The builders bound every tree by bvh/depth.hpp; the trail holds exactly that many levels.
static_assert(TrailCode<kTrailBits<2>>::kLevels == max_inner_levels(2));
static_assert(TrailCode<kTrailBits<4>>::kLevels == max_inner_levels(4));
static_assert(TrailCode<kTrailBits<8>>::kLevels == max_inner_levels(8));

}  // namespace trailbvh
