// Trail arithmetic, exhaustively over small depths: after a finished subtree, advance() must land
// on the next unprocessed node, for binary (1 bit) and wide (2- and 3-bit) fields.
#include <gtest/gtest.h>

#include <vector>

#include "trailbvh/traversal/trail.hpp"

using namespace trailbvh;

namespace {

// A path from the root down to a finished node at depth `depth`: at each inner level d the node
// had m[d] surviving children and the path took child c[d]. The trail encodes c[d], or "last"
// when c[d] is the last survivor (Laine: one child, or the far child, sets the bit).
template <int Bits>
void check_all_paths(int depth) {
  using Code = TrailCode<Bits>;
  constexpr int arity = 1 << Bits;
  std::vector<int> m(static_cast<std::size_t>(depth)), c(static_cast<std::size_t>(depth));
  // Enumerate every (m[d], c[d]) with 1 <= m[d] <= arity and 0 <= c[d] < m[d].
  const int per_level = arity * (arity + 1) / 2;
  std::size_t total = 1;
  for (int d = 0; d < depth; ++d) total *= static_cast<std::size_t>(per_level);
  for (std::size_t code = 0; code < total; ++code) {
    std::size_t x = code;
    std::uint64_t trail = 0;
    for (int d = 0; d < depth; ++d) {
      int k = static_cast<int>(x % static_cast<std::size_t>(per_level));
      x /= static_cast<std::size_t>(per_level);
      int mm = 1;
      while (k >= mm) k -= mm++;
      m[static_cast<std::size_t>(d)] = mm;
      c[static_cast<std::size_t>(d)] = k;
      const std::uint64_t lvl = Code::decision_level(d);
      const std::uint64_t field = (k == mm - 1) ? Code::kLast : static_cast<std::uint64_t>(k);
      trail |= field * lvl;
    }
    // The finished node sits at depth `depth`; its level is decision_level(depth - 1).
    std::uint64_t level = depth == 0 ? Code::root_level() : Code::decision_level(depth - 1);
    std::uint64_t t = trail;
    const bool more = Code::advance(t, level);
    // Expected: the deepest level with an unfinished sibling after the path's child.
    int j = depth - 1;
    while (j >= 0 && c[static_cast<std::size_t>(j)] == m[static_cast<std::size_t>(j)] - 1) --j;
    if (j < 0) {
      ASSERT_FALSE(more) << "depth " << depth << " code " << code;
      continue;
    }
    ASSERT_TRUE(more) << "depth " << depth << " code " << code;
    ASSERT_EQ(level, Code::decision_level(j)) << "depth " << depth << " code " << code;
    // Fields above j unchanged, field j incremented by one, fields below cleared.
    for (int d = 0; d < depth; ++d) {
      const std::uint64_t f = Code::field(t, Code::decision_level(d));
      const std::uint64_t before = Code::field(trail, Code::decision_level(d));
      if (d < j) {
        ASSERT_EQ(f, before);
      } else if (d == j) {
        ASSERT_EQ(f, static_cast<std::uint64_t>(c[static_cast<std::size_t>(d)] + 1));
      } else {
        ASSERT_EQ(f, 0u);
      }
    }
  }
}

}  // namespace

TEST(TrailArithmetic, BinaryEveryStateUpToDepth10) {
  for (int depth = 0; depth <= 10; ++depth) check_all_paths<1>(depth);
}

TEST(TrailArithmetic, FourWideEveryStateUpToDepth5) {
  for (int depth = 0; depth <= 5; ++depth) check_all_paths<2>(depth);
}

TEST(TrailArithmetic, EightWideEveryStateUpToDepth3) {
  for (int depth = 0; depth <= 3; ++depth) check_all_paths<3>(depth);
}

TEST(TrailArithmetic, PaperLevelFormulaOnEveryBinaryLevel) {
  using Code = TrailCode<1>;
  EXPECT_EQ(Code::kLevels, 62);
  EXPECT_EQ(TrailCode<2>::kLevels, 31);
  EXPECT_EQ(TrailCode<3>::kLevels, 21);
  // Bit 0 stays free: the paper's t = trail >> 1; level = ((t - 1) ^ t) + 1 needs it.
  EXPECT_EQ(Code::decision_level(Code::kLevels - 1), 2u);
  // Finishing a near child at any of the 62 levels, under any pattern of bits above it, toggles
  // exactly that level's bit and reports it as the new level.
  std::uint64_t noise = 0x5a5a5a5a5a5a5a5aull & ~Code::kSentinel;
  for (int d = 0; d < Code::kLevels; ++d) {
    const std::uint64_t lvl = Code::decision_level(d);
    const std::uint64_t above = noise & ~((lvl << 1) - 1);
    std::uint64_t t = above, l = lvl;
    ASSERT_TRUE(Code::advance(t, l));
    EXPECT_EQ(l, lvl) << d;
    EXPECT_EQ(t, above | lvl) << d;
  }
}

TEST(TrailArithmetic, DeepestBinaryLevelsAdvanceToSentinel) {
  using Code = TrailCode<1>;
  // All 62 levels "last": finishing the deepest node ends the traversal.
  std::uint64_t trail = 0;
  for (int d = 0; d < Code::kLevels; ++d) trail |= Code::decision_level(d);
  std::uint64_t level = Code::decision_level(Code::kLevels - 1);
  EXPECT_FALSE(Code::advance(trail, level));
}
