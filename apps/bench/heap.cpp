// Heap accounting for the memory table: every operator new of trailbench is counted
// (heap_count.hpp). trailbvh's builders allocate through operator new; Embree reports its own
// allocations (peer_embree.cpp); nanoflann's and FLANN's pools call malloc, which is not seen.
#include "../heap_count.hpp"
#include "peers.hpp"

namespace trailbvh::bench::heap {
std::size_t current() { return heap_count::bytes.load(); }
std::size_t peak() { return heap_count::peak.load(); }
void reset_peak() { heap_count::reset_peak(); }
}  // namespace trailbvh::bench::heap
