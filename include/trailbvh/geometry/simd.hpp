#pragma once
// Which SIMD instructions this build uses, decided at compile time for every header that has a
// vector version (geometry/ray.hpp, geometry/wide_box.hpp, traversal/engine.hpp, ...):
// TRAILBVH_PORTABLE forces the portable code; otherwise SSE is used where the compiler targets it
// (every x86-64), AVX where it targets AVX, AVX2 where it targets AVX2 (CMake: TRAILBVH_SIMD).
#if !defined(TRAILBVH_PORTABLE) && (defined(__SSE2__) || defined(_M_X64))
#include <immintrin.h>
#define TRAILBVH_USE_SSE 1
#if defined(__AVX__)
#define TRAILBVH_USE_AVX 1
#endif
#if defined(__AVX2__)
#define TRAILBVH_USE_AVX2 1  // integer lanes: the children's sorting network (traversal/engine.hpp)
#endif
#endif
