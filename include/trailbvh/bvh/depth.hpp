#pragma once
/// @file
/// The depth bound shared by the builders (which enforce it) and the restart trail (which relies
/// on it). One 64-bit trail register holds a field of ceil(log2(arity)) bits per inner level under
/// a sentinel bit; for a binary tree bit 0 is never a level (Laine's level formula needs it free).

namespace trailbvh {

/// Deepest inner level (root = 0) a tree of the given arity may have, plus one: inner nodes sit at
/// depths 0 .. max_inner_levels(arity) - 1 and leaves at most at max_inner_levels(arity).
/// 62 for arity 2 (1 bit a level), 31 for 4 (2 bits), 21 for 8 (3 bits); 0 for any other arity.
constexpr int max_inner_levels(int arity) { return arity == 2 ? 62 : arity == 4 ? 63 / 2 : arity == 8 ? 63 / 3 : 0; }

/// The deepest leaf a binary BVH may have (BuildOptions::max_depth is at most this).
inline constexpr int kMaxTrailDepth = max_inner_levels(2);

}  // namespace trailbvh
