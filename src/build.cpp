// Binned SAH builder with a hard depth bound (see bvh/build.hpp for the contract).
#include "trailbvh/bvh/build.hpp"

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <deque>
#include <future>
#include <mutex>
#include <sstream>
#include <thread>

#include "trailbvh/error.hpp"

namespace trailbvh {
namespace {

// A node of the tree while it is built; flattened into Bvh::nodes at the end.
struct TmpNode {
  Box box;
  TmpNode* child[2] = {nullptr, nullptr};
  std::uint32_t begin = 0, count = 0;  // leaf range in the reference array
};

// Per-thread node storage: a deque never moves what it holds.
class Arenas {
 public:
  std::deque<TmpNode>& make() {
    std::lock_guard lock(mutex_);
    return arenas_.emplace_back();
  }

 private:
  std::mutex mutex_;
  std::deque<std::deque<TmpNode>> arenas_;
};

constexpr std::uint32_t kParallelMin = 16384;  // smaller subtrees are not worth a thread

// A primitive as the builder moves it around: its bounds and centroid travel with its index, so
// that binning and partitioning read consecutive memory instead of chasing indices into the
// caller's arrays (on 1M points those random reads were most of the build). The moves and
// comparisons are those the index array used to get, so the tree is the same.
struct Item {
  Box bounds;
  Vec3 centroid;
  std::uint32_t index;
};

class Builder {
 public:
  Builder(std::span<const Box> bounds, std::span<const Vec3> centroids, const BuildOptions& o)
      : opt_(o), items_(bounds.size()) {
    for (std::size_t i = 0; i < bounds.size(); ++i)
      items_[i] = Item{bounds[i], centroids[i], static_cast<std::uint32_t>(i)};
    int t = o.threads > 0 ? o.threads : static_cast<int>(std::thread::hardware_concurrency());
    spare_threads_ = std::max(0, t - 1);
  }

  TmpNode* build(std::deque<TmpNode>& arena, std::uint32_t begin, std::uint32_t end, int depth) {
    TmpNode* node = &arena.emplace_back();
    Box box, cbox;
    for (std::uint32_t i = begin; i < end; ++i) {
      box.extend(items_[i].bounds);
      cbox.extend(items_[i].centroid);
    }
    node->box = box;
    const std::uint32_t n = end - begin;
    const int remaining = opt_.max_depth - depth;
    auto make_leaf = [&] {
      node->begin = begin;
      node->count = n;
      update_depth(depth);
      return node;
    };
    if (remaining <= 0 || n <= 1) return make_leaf();

    const bool may_be_leaf = n <= static_cast<std::uint32_t>(opt_.max_leaf_size);
    std::uint32_t mid = 0;
    if (!(cbox.extent().array() > 0.0f).any()) {
      // All centroids coincide: no split separates anything. Halve by index so big piles of
      // identical primitives still become a balanced tree of small leaves.
      if (may_be_leaf) return make_leaf();
      mid = begin + n / 2;
    } else {
      const Split s = find_sah_split(begin, end, box, cbox);
      const float leaf_cost = static_cast<float>(n);
      if (may_be_leaf && !(s.cost < leaf_cost)) return make_leaf();
      if (s.valid && levels_needed(s.left) < remaining && levels_needed(n - s.left) < remaining) {
        mid = partition_by_bin(begin, end, s, cbox);
      } else {
        mid = median_split(begin, end, cbox);
      }
    }

    const int d = depth + 1;
    if (n >= kParallelMin && take_thread()) {
      auto fut = std::async(std::launch::async, [&, begin, mid, d] {
        auto& own = arenas_.make();
        TmpNode* r = build(own, begin, mid, d);
        give_thread();
        return r;
      });
      node->child[1] = build(arena, mid, end, d);
      node->child[0] = fut.get();
    } else {
      node->child[0] = build(arena, begin, mid, d);
      node->child[1] = build(arena, mid, end, d);
    }
    return node;
  }

  int depth() const { return max_depth_seen_.load(); }
  /// The primitive indices in leaf order.
  std::vector<std::uint32_t> order() const {
    std::vector<std::uint32_t> o(items_.size());
    for (std::size_t i = 0; i < items_.size(); ++i) o[i] = items_[i].index;
    return o;
  }
  Arenas& arenas() { return arenas_; }

 private:
  struct Split {
    bool valid = false;
    int axis = 0, bin = 0;   // left side: bins [0, bin)
    std::uint32_t left = 0;  // primitives on the left
    float cost = std::numeric_limits<float>::infinity();
  };

  // Levels of a balanced tree of leaves of max_leaf_size that holds n primitives.
  int levels_needed(std::uint32_t n) const {
    int h = 0;
    std::uint64_t cap = static_cast<std::uint64_t>(opt_.max_leaf_size);
    while (cap < n) {
      cap *= 2;
      ++h;
    }
    return h;
  }

  int bin_of(float c, float lo, float scale) const {
    const int b = static_cast<int>((c - lo) * scale);
    return std::clamp(b, 0, opt_.bins - 1);
  }

  // The surface-area measure of the SAH. A node whose box is flat in two axes (points on a line)
  // has zero area; its children are compared by the sum of extents instead.
  static float measure(const Box& b, bool by_area) {
    if (b.empty()) return 0.0f;
    const Vec3 e = b.extent();
    return by_area ? b.half_area() : e.x() + e.y() + e.z();
  }

  // One pass over the primitives bins all three axes (the bins, counts and costs are those of
  // three separate passes, so the tree is the same; the pass reads each primitive once, not 3x).
  Split find_sah_split(std::uint32_t begin, std::uint32_t end, const Box& box, const Box& cbox) const {
    const bool by_area = box.half_area() > 0.0f;
    const float parent = measure(box, by_area);
    Split best;
    const int nb = opt_.bins;
    std::array<std::array<Box, 64>, 3> bb;
    std::array<std::array<std::uint32_t, 64>, 3> bc{};
    std::array<float, 64> right_measure;
    std::array<std::uint32_t, 64> right_count;
    bool use[3];
    float lo[3], scale[3];
    for (int axis = 0; axis < 3; ++axis) {
      lo[axis] = cbox.min[axis];
      const float ext = cbox.max[axis] - lo[axis];
      use[axis] = ext > 0.0f;
      scale[axis] = use[axis] ? static_cast<float>(nb) / ext : 0.0f;
    }
    for (std::uint32_t i = begin; i < end; ++i) {
      const Vec3& c = items_[i].centroid;
      const Box& pb = items_[i].bounds;
      for (int axis = 0; axis < 3; ++axis) {
        if (!use[axis]) continue;
        const int b = bin_of(c[axis], lo[axis], scale[axis]);
        bb[axis][b].extend(pb);
        ++bc[axis][b];
      }
    }
    for (int axis = 0; axis < 3; ++axis) {
      if (!use[axis]) continue;
      Box acc;
      std::uint32_t cnt = 0;
      for (int b = nb - 1; b > 0; --b) {
        acc.extend(bb[axis][b]);
        cnt += bc[axis][b];
        right_measure[b] = measure(acc, by_area);
        right_count[b] = cnt;
      }
      acc = Box();
      cnt = 0;
      for (int b = 1; b < nb; ++b) {
        acc.extend(bb[axis][b - 1]);
        cnt += bc[axis][b - 1];
        if (cnt == 0 || right_count[b] == 0) continue;
        const float cost = opt_.traversal_cost + (measure(acc, by_area) * static_cast<float>(cnt) +
                                                  right_measure[b] * static_cast<float>(right_count[b])) /
                                                     parent;
        if (cost < best.cost) best = Split{true, axis, b, cnt, cost};
      }
    }
    return best;
  }

  std::uint32_t partition_by_bin(std::uint32_t begin, std::uint32_t end, const Split& s, const Box& cbox) {
    const float lo = cbox.min[s.axis];
    const float scale = static_cast<float>(opt_.bins) / (cbox.max[s.axis] - lo);
    auto it = std::stable_partition(items_.begin() + begin, items_.begin() + end,
                                    [&](const Item& p) { return bin_of(p.centroid[s.axis], lo, scale) < s.bin; });
    return static_cast<std::uint32_t>(it - items_.begin());
  }

  // Object median along the widest centroid axis, ties by primitive index: always halves.
  std::uint32_t median_split(std::uint32_t begin, std::uint32_t end, const Box& cbox) {
    const int axis = cbox.largest_axis();
    const std::uint32_t mid = begin + (end - begin) / 2;
    std::nth_element(items_.begin() + begin, items_.begin() + mid, items_.begin() + end,
                     [&](const Item& a, const Item& b) {
                       const float ca = a.centroid[axis], cb = b.centroid[axis];
                       return ca < cb || (ca == cb && a.index < b.index);
                     });
    return mid;
  }

  bool take_thread() {
    int s = spare_threads_.load();
    while (s > 0)
      if (spare_threads_.compare_exchange_weak(s, s - 1)) return true;
    return false;
  }
  void give_thread() { spare_threads_.fetch_add(1); }
  void update_depth(int d) {
    int cur = max_depth_seen_.load();
    while (d > cur && !max_depth_seen_.compare_exchange_weak(cur, d)) {
    }
  }

  BuildOptions opt_;
  std::vector<Item> items_;
  std::atomic<int> spare_threads_{0};
  std::atomic<int> max_depth_seen_{0};
  Arenas arenas_;
};

// Depth-first flattening: the children of an inner node go to two adjacent slots.
void flatten(const TmpNode* t, std::uint32_t slot, std::vector<BvhNode>& out) {
  out[slot].lo = t->box.min;
  out[slot].hi = t->box.max;
  if (!t->child[0]) {
    out[slot].index = t->begin;
    out[slot].count = t->count;
    return;
  }
  const auto c = static_cast<std::uint32_t>(out.size());
  out.resize(out.size() + 2);
  out[slot].index = c;
  out[slot].count = 0;
  flatten(t->child[0], c, out);
  flatten(t->child[1], c + 1, out);
}

}  // namespace

void check_primitive_count(std::size_t count, const char* what) {
  if (count > kMaxPrimitives)
    throw InvalidInput("too many " + std::string(what) + ": " + std::to_string(count) + ", at most 2^31 - 1 (" +
                       std::to_string(kMaxPrimitives) + ") in one index (32-bit indices)");
}

Bvh build_bvh(std::span<const Box> bounds, std::span<const Vec3> centroids, const BuildOptions& options) {
  if (bounds.size() != centroids.size())
    throw InvalidInput("build_bvh: " + std::to_string(bounds.size()) + " bounds but " +
                       std::to_string(centroids.size()) + " centroids");
  if (options.bins < 2 || options.bins > 64)
    throw InvalidInput("build_bvh: bins must be in [2, 64], got " + std::to_string(options.bins));
  if (options.max_leaf_size < 1)
    throw InvalidInput("build_bvh: max_leaf_size must be >= 1, got " + std::to_string(options.max_leaf_size));
  if (options.max_depth < 0 || options.max_depth > kMaxTrailDepth)
    throw InvalidInput("build_bvh: max_depth must be in [0, " + std::to_string(kMaxTrailDepth) + "], got " +
                       std::to_string(options.max_depth));
  check_primitive_count(bounds.size(), "primitives");
  for (std::size_t i = 0; i < bounds.size(); ++i) {
    if (!bounds[i].min.allFinite() || !bounds[i].max.allFinite() || !centroids[i].allFinite() || bounds[i].empty()) {
      std::ostringstream s;
      s << "build_bvh: primitive " << i << " has non-finite or empty bounds";
      throw InvalidInput(s.str());
    }
  }
  Bvh bvh;
  if (bounds.empty()) return bvh;
  Builder builder(bounds, centroids, options);
  auto& arena = builder.arenas().make();
  const TmpNode* root = builder.build(arena, 0, static_cast<std::uint32_t>(bounds.size()), 0);
  bvh.nodes.reserve(2 * bounds.size());
  bvh.nodes.resize(1);
  flatten(root, 0, bvh.nodes);
  bvh.nodes.shrink_to_fit();
  bvh.depth = builder.depth();
  bvh.prim_index = builder.order();
  return bvh;
}

}  // namespace trailbvh
