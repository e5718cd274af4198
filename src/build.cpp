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

// A node of the spatial-split builder: a leaf keeps its own references, since the references are
// not one array there. A type of its own, so that TmpNode (two of them a primitive) stays small.
struct SpatialNode {
  Box box;
  SpatialNode* child[2] = {nullptr, nullptr};
  std::vector<std::uint32_t> refs;
};

// Per-thread node storage: a deque never moves what it holds.
template <class Node>
class Arenas {
 public:
  std::deque<Node>& make() {
    std::lock_guard lock(mutex_);
    return arenas_.emplace_back();
  }

 private:
  std::mutex mutex_;
  std::deque<std::deque<Node>> arenas_;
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

// A binned SAH split: the left side takes bins [0, bin) along axis; cost is the SAH cost of the
// split, lbox and rbox the two sides' bounds.
struct Split {
  bool valid = false;
  int axis = 0, bin = 0;   // left side: bins [0, bin)
  std::uint32_t left = 0;  // primitives on the left
  float cost = std::numeric_limits<float>::infinity();
  Box lbox, rbox;
  std::uint32_t right = 0;  // spatial splits: references on the right (the rest for object splits)
};

// Levels of a balanced tree of leaves of max_leaf holding n primitives.
int levels_needed(std::uint32_t n, int max_leaf) {
  int h = 0;
  std::uint64_t cap = static_cast<std::uint64_t>(max_leaf);
  while (cap < n) {
    cap *= 2;
    ++h;
  }
  return h;
}

int bin_of(float c, float lo, float scale, int bins) {
  const int b = static_cast<int>((c - lo) * scale);
  return std::clamp(b, 0, bins - 1);
}

// The surface-area measure of the SAH. A node whose box is flat in two axes (points on a line)
// has zero area; its children are compared by the sum of extents instead.
float measure(const Box& b, bool by_area) {
  if (b.empty()) return 0.0f;
  const Vec3 e = b.extent();
  return by_area ? b.half_area() : e.x() + e.y() + e.z();
}

// The best binned SAH split of items over their centroids. One pass over the primitives bins all
// three axes (the bins, counts and costs are those of three separate passes, so the tree is the
// same; the pass reads each primitive once, not 3x).
Split find_object_split(std::span<const Item> items, const Box& box, const Box& cbox, const BuildOptions& opt) {
  const bool by_area = box.half_area() > 0.0f;
  const float parent = measure(box, by_area);
  Split best;
  const int nb = opt.bins;
  std::array<std::array<Box, 64>, 3> bb;
  std::array<std::array<std::uint32_t, 64>, 3> bc{};
  std::array<Box, 64> right_box;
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
  for (const Item& it : items) {
    for (int axis = 0; axis < 3; ++axis) {
      if (!use[axis]) continue;
      const int b = bin_of(it.centroid[axis], lo[axis], scale[axis], nb);
      bb[axis][b].extend(it.bounds);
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
      right_box[b] = acc;
      right_measure[b] = measure(acc, by_area);
      right_count[b] = cnt;
    }
    acc = Box();
    cnt = 0;
    for (int b = 1; b < nb; ++b) {
      acc.extend(bb[axis][b - 1]);
      cnt += bc[axis][b - 1];
      if (cnt == 0 || right_count[b] == 0) continue;
      const float cost = opt.traversal_cost + (measure(acc, by_area) * static_cast<float>(cnt) +
                                               right_measure[b] * static_cast<float>(right_count[b])) /
                                                  parent;
      if (cost < best.cost) best = Split{true, axis, b, cnt, cost, acc, right_box[b]};
    }
  }
  return best;
}

// Moves the items of split s's left side to the front (stably); returns how many there are.
std::uint32_t partition_by_bin(std::span<Item> items, const Split& s, const Box& cbox, int bins) {
  const float lo = cbox.min[s.axis];
  const float scale = static_cast<float>(bins) / (cbox.max[s.axis] - lo);
  auto it = std::stable_partition(items.begin(), items.end(),
                                  [&](const Item& p) { return bin_of(p.centroid[s.axis], lo, scale, bins) < s.bin; });
  return static_cast<std::uint32_t>(it - items.begin());
}

// Object median along the widest centroid axis, ties by primitive index: always halves. Returns
// the size of the lower half.
std::uint32_t median_split(std::span<Item> items, const Box& cbox) {
  const int axis = cbox.largest_axis();
  const auto mid = static_cast<std::ptrdiff_t>(items.size() / 2);
  std::nth_element(items.begin(), items.begin() + mid, items.end(), [&](const Item& a, const Item& b) {
    const float ca = a.centroid[axis], cb = b.centroid[axis];
    return ca < cb || (ca == cb && a.index < b.index);
  });
  return static_cast<std::uint32_t>(mid);
}

// What both builders share: the options, the spare build threads, the depth reached, the arenas.
template <class Node>
class BuilderBase {
 public:
  explicit BuilderBase(const BuildOptions& o) : opt_(o) {
    const int t = o.threads > 0 ? o.threads : static_cast<int>(std::thread::hardware_concurrency());
    spare_threads_ = std::max(0, t - 1);
  }
  int depth() const { return max_depth_seen_.load(); }
  Arenas<Node>& arenas() { return arenas_; }

 protected:
  bool take_thread() {
    int s = spare_threads_.load();
    while (s > 0)
      if (spare_threads_.compare_exchange_weak(s, s - 1)) return true;
    return false;
  }
  void give_thread() { spare_threads_.fetch_add(1); }
  // node's children: first(arena) and second(arena) build child 0 and child 1. A subtree of n
  // primitives, when large and a thread is spare, builds child 0 on that thread in an arena of
  // its own.
  template <class First, class Second>
  void build_children(Node* node, std::deque<Node>& arena, std::uint32_t n, First&& first, Second&& second) {
    if (n >= kParallelMin && take_thread()) {
      auto fut = std::async(std::launch::async, [&] {
        Node* r = first(arenas_.make());
        give_thread();
        return r;
      });
      node->child[1] = second(arena);
      node->child[0] = fut.get();
    } else {
      node->child[0] = first(arena);
      node->child[1] = second(arena);
    }
  }
  void update_depth(int d) {
    int cur = max_depth_seen_.load();
    while (d > cur && !max_depth_seen_.compare_exchange_weak(cur, d)) {
    }
  }

  BuildOptions opt_;
  std::atomic<int> spare_threads_{0};
  std::atomic<int> max_depth_seen_{0};
  Arenas<Node> arenas_;
};

class Builder : public BuilderBase<TmpNode> {
 public:
  Builder(std::span<const Box> bounds, std::span<const Vec3> centroids, const BuildOptions& o)
      : BuilderBase<TmpNode>(o), items_(bounds.size()) {
    for (std::size_t i = 0; i < bounds.size(); ++i)
      items_[i] = Item{bounds[i], centroids[i], static_cast<std::uint32_t>(i)};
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
      const Split s = find_object_split(span().subspan(begin, n), box, cbox, opt_);
      const float leaf_cost = static_cast<float>(n);
      if (may_be_leaf && !(s.cost < leaf_cost)) return make_leaf();
      if (s.valid && levels_needed(s.left, opt_.max_leaf_size) < remaining &&
          levels_needed(n - s.left, opt_.max_leaf_size) < remaining) {
        mid = begin + partition_by_bin(span().subspan(begin, n), s, cbox, opt_.bins);
      } else {
        mid = begin + median_split(span().subspan(begin, n), cbox);
      }
    }

    const int d = depth + 1;
    build_children(
        node, arena, n, [&](std::deque<TmpNode>& a) { return build(a, begin, mid, d); },
        [&](std::deque<TmpNode>& a) { return build(a, mid, end, d); });
    return node;
  }

  /// The primitive indices in leaf order.
  std::vector<std::uint32_t> order() const {
    std::vector<std::uint32_t> o(items_.size());
    for (std::size_t i = 0; i < items_.size(); ++i) o[i] = items_[i].index;
    return o;
  }

 private:
  std::span<Item> span() { return items_; }

  std::vector<Item> items_;
};

// Spatial splits (SBVH; Stich, Friedrich and Dietrich, "Spatial Splits in Bounding Volume
// Hierarchies", HPG 2009). A node is split either by the binned SAH over centroids, as above, or,
// when the object split's two boxes overlap by more than kSplitAlpha of the root's area, possibly
// by a plane: a triangle that straddles the plane is referenced from both sides, each side's
// reference bounding only the triangle's part on that side. References are partitioned into
// vectors of their own per node (a node's children may hold more than it), and each leaf keeps its
// references until flatten() writes them out in depth-first order.
constexpr float kSplitAlpha = 1e-5f;  // the paper's alpha: the overlap that makes a spatial split worth trying

Box intersection(const Box& a, const Box& b) { return {a.min.cwiseMax(b.min), a.max.cwiseMin(b.max)}; }

// The spatial split plane b (1 .. bins - 1) of box along axis: the same float wherever it is used.
float split_plane(const Box& box, int axis, int b, int bins) {
  return box.min[axis] + static_cast<float>(b) * ((box.max[axis] - box.min[axis]) / static_cast<float>(bins));
}

class SpatialBuilder : public BuilderBase<SpatialNode> {
 public:
  SpatialBuilder(std::span<const Vec3> vertices, std::span<const std::array<std::uint32_t, 3>> triangles,
                 const Box& root, const BuildOptions& o)
      : BuilderBase<SpatialNode>(o), corners_(triangles.size()), min_overlap_(kSplitAlpha * root.half_area()) {
    for (std::size_t i = 0; i < triangles.size(); ++i)
      for (std::size_t k = 0; k < 3; ++k) corners_[i][k] = vertices[triangles[i][k]];
  }

  std::size_t nodes() const { return nodes_.load(); }
  std::size_t references() const { return refs_.load(); }

  // `budget`: how many references beyond refs.size() this subtree may still add.
  SpatialNode* build(std::deque<SpatialNode>& arena, std::vector<Item> refs, int depth, std::size_t budget) {
    SpatialNode* node = &arena.emplace_back();
    nodes_.fetch_add(1, std::memory_order_relaxed);
    Box box, cbox;
    for (const Item& r : refs) {
      box.extend(r.bounds);
      cbox.extend(r.centroid);
    }
    node->box = box;
    const auto n = static_cast<std::uint32_t>(refs.size());
    const int remaining = opt_.max_depth - depth;
    auto make_leaf = [&] {
      node->refs.reserve(n);
      for (const Item& r : refs) node->refs.push_back(r.index);
      refs_.fetch_add(n, std::memory_order_relaxed);
      update_depth(depth);
      return node;
    };
    if (remaining <= 0 || n <= 1) return make_leaf();
    auto fits = [&](std::size_t count) {
      return levels_needed(static_cast<std::uint32_t>(count), opt_.max_leaf_size) < remaining;
    };

    const bool may_be_leaf = n <= static_cast<std::uint32_t>(opt_.max_leaf_size);
    std::vector<Item> left, right;
    std::uint32_t mid = n / 2;  // all centroids coincide: halve by index, as build_bvh does
    if ((cbox.extent().array() > 0.0f).any()) {
      const Split os = find_object_split(refs, box, cbox, opt_);
      Split ss;
      if (budget > 0 && (!os.valid || intersection(os.lbox, os.rbox).half_area() > min_overlap_))
        ss = find_spatial_split(refs, box);
      if (may_be_leaf && !(std::min(os.cost, ss.cost) < static_cast<float>(n))) return make_leaf();
      if (ss.valid && ss.cost < os.cost && fits(ss.left) && fits(ss.right)) {
        partition_spatial(refs, ss, box, left, right);
        const std::size_t extra = left.size() + right.size() - n;
        if (!left.empty() && !right.empty() && extra <= budget && fits(left.size()) && fits(right.size())) {
          budget -= extra;
        } else {
          left.clear();
          right.clear();
        }
      }
      if (left.empty()) {
        // No spatial split after all: the leaf may be the cheaper choice against the object split.
        if (may_be_leaf && !(os.cost < static_cast<float>(n))) return make_leaf();
        mid = os.valid && fits(os.left) && fits(n - os.left) ? partition_by_bin(refs, os, cbox, opt_.bins)
                                                             : median_split(refs, cbox);
      }
    } else if (may_be_leaf) {
      return make_leaf();
    }
    if (left.empty()) {
      left.assign(refs.begin(), refs.begin() + mid);
      right.assign(refs.begin() + mid, refs.end());
    }
    refs = {};
    // What is left of the budget goes to the children in proportion to their references.
    const std::size_t lbudget =
        static_cast<std::size_t>(static_cast<double>(budget) * static_cast<double>(left.size()) /
                                 static_cast<double>(left.size() + right.size()));
    const std::size_t rbudget = budget - lbudget;

    const int d = depth + 1;
    build_children(
        node, arena, n, [&](std::deque<SpatialNode>& a) { return build(a, std::move(left), d, lbudget); },
        [&](std::deque<SpatialNode>& a) { return build(a, std::move(right), d, rbudget); });
    return node;
  }

 private:
  // The boxes of reference r's triangle on either side of the plane `pos` along axis, each within
  // r's own box (empty when nothing of it is on that side). Where an edge crosses the plane the
  // crossing is computed in double, rounded to float and widened by at least two float steps on
  // the other two axes, so the two boxes together hold every point of the triangle inside r's box.
  void split_reference(const Item& r, int axis, float pos, Box& left, Box& right) const {
    const auto& v = corners_[r.index];
    left = Box();
    right = Box();
    for (int i = 0; i < 3; ++i) {
      const Vec3& a = v[static_cast<std::size_t>(i)];
      const Vec3& b = v[static_cast<std::size_t>(i == 2 ? 0 : i + 1)];
      if (a[axis] <= pos) left.extend(a);
      if (a[axis] >= pos) right.extend(a);
      if ((a[axis] < pos && b[axis] > pos) || (a[axis] > pos && b[axis] < pos)) {
        const double f = (static_cast<double>(pos) - a[axis]) / (static_cast<double>(b[axis]) - a[axis]);
        Vec3 lo, hi;
        for (int k = 0; k < 3; ++k) {
          // The crossing lies between a[k] and b[k]; m is at least two float steps of it (one
          // subnormal step for ends below 2^-126) and far more than the double's own error.
          const auto x = static_cast<float>(a[k] + f * (static_cast<double>(b[k]) - a[k]));
          const float m = std::max((std::abs(a[k]) + std::abs(b[k])) * 0x1p-22f,
                                   std::numeric_limits<float>::denorm_min());  // not 0 for subnormal ends
          lo[k] = k == axis ? pos : x - m;
          hi[k] = k == axis ? pos : x + m;
        }
        left.extend(Box(lo, hi));
        right.extend(Box(lo, hi));
      }
    }
    left = intersection(left, r.bounds);
    right = intersection(right, r.bounds);
  }

  // The best spatial split of the node's box over opt_.bins planes per axis: each reference is
  // clipped into every bin it spans, and counted where it enters and where it leaves.
  Split find_spatial_split(std::span<const Item> refs, const Box& box) const {
    const bool by_area = box.half_area() > 0.0f;
    const float parent = measure(box, by_area);
    const int nb = opt_.bins;
    Split best;
    for (int axis = 0; axis < 3; ++axis) {
      const float ext = box.max[axis] - box.min[axis];
      if (!(ext > 0.0f)) continue;
      const float scale = static_cast<float>(nb) / ext;
      std::array<Box, 64> bins;
      std::array<std::uint32_t, 64> enter{}, leave{};
      for (const Item& r : refs) {
        const int first = bin_of(r.bounds.min[axis], box.min[axis], scale, nb);
        const int last = bin_of(r.bounds.max[axis], box.min[axis], scale, nb);
        Box rest = r.bounds;
        for (int b = first; b < last && !rest.empty(); ++b) {
          Box l, rr;
          split_reference(Item{rest, r.centroid, r.index}, axis, split_plane(box, axis, b + 1, nb), l, rr);
          if (!l.empty()) bins[static_cast<std::size_t>(b)].extend(l);
          rest = rr;
        }
        if (!rest.empty()) bins[static_cast<std::size_t>(last)].extend(rest);
        ++enter[static_cast<std::size_t>(first)];
        ++leave[static_cast<std::size_t>(last)];
      }
      std::array<Box, 64> right_box;
      std::array<std::uint32_t, 64> right_count;
      Box acc;
      std::uint32_t cnt = 0;
      for (int b = nb - 1; b > 0; --b) {
        acc.extend(bins[static_cast<std::size_t>(b)]);
        cnt += leave[static_cast<std::size_t>(b)];
        right_box[static_cast<std::size_t>(b)] = acc;
        right_count[static_cast<std::size_t>(b)] = cnt;
      }
      acc = Box();
      cnt = 0;
      for (int b = 1; b < nb; ++b) {
        const auto ub = static_cast<std::size_t>(b);
        acc.extend(bins[ub - 1]);
        cnt += enter[ub - 1];
        if (cnt == 0 || right_count[ub] == 0) continue;
        const float cost =
            opt_.traversal_cost + (measure(acc, by_area) * static_cast<float>(cnt) +
                                   measure(right_box[ub], by_area) * static_cast<float>(right_count[ub])) /
                                      parent;
        if (cost < best.cost) best = Split{true, axis, b, cnt, cost, acc, right_box[ub], right_count[ub]};
      }
    }
    return best;
  }

  // Splits the references at split s's plane. One that straddles it goes to both sides, clipped,
  // unless putting it whole on one side costs less by the SAH (the paper's reference unsplitting).
  void partition_spatial(std::span<const Item> refs, const Split& s, const Box& box, std::vector<Item>& left,
                         std::vector<Item>& right) const {
    const int axis = s.axis;
    const float pos = split_plane(box, axis, s.bin, opt_.bins);
    const bool by_area = box.half_area() > 0.0f;
    const float al = measure(s.lbox, by_area), ar = measure(s.rbox, by_area);
    const auto nl = static_cast<float>(s.left), nr = static_cast<float>(s.right);
    const float both = al * nl + ar * nr;
    for (const Item& r : refs) {
      if (r.bounds.max[axis] <= pos) {
        left.push_back(r);
      } else if (r.bounds.min[axis] >= pos) {
        right.push_back(r);
      } else {
        Box l, rr;
        split_reference(r, axis, pos, l, rr);
        if (l.empty()) {
          right.push_back(r);
        } else if (rr.empty()) {
          left.push_back(r);
        } else {
          Box lw = s.lbox, rw = s.rbox;
          lw.extend(r.bounds);
          rw.extend(r.bounds);
          const float whole_left = measure(lw, by_area) * nl + ar * (nr - 1.0f);
          const float whole_right = al * (nl - 1.0f) + measure(rw, by_area) * nr;
          if (whole_left < both && whole_left <= whole_right) {
            left.push_back(r);
          } else if (whole_right < both) {
            right.push_back(r);
          } else {
            left.push_back(Item{l, l.center(), r.index});
            right.push_back(Item{rr, rr.center(), r.index});
          }
        }
      }
    }
  }

  std::vector<std::array<Vec3, 3>> corners_;  // each triangle's vertices, in the caller's order
  float min_overlap_;
  std::atomic<std::size_t> nodes_{0}, refs_{0};  // nodes made, references in leaves (for flatten())
};

// Depth-first flattening: the children of an inner node go to two adjacent slots. A SpatialNode
// leaf's references are appended to `prims`, in this order.
template <class Node>
void flatten(const Node* t, std::uint32_t slot, std::vector<BvhNode>& out,
             std::vector<std::uint32_t>* prims = nullptr) {
  out[slot].lo = t->box.min;
  out[slot].hi = t->box.max;
  if (!t->child[0]) {
    if constexpr (requires { t->refs; }) {
      out[slot].index = static_cast<std::uint32_t>(prims->size());
      out[slot].count = static_cast<std::uint32_t>(t->refs.size());
      prims->insert(prims->end(), t->refs.begin(), t->refs.end());
    } else {
      out[slot].index = t->begin;
      out[slot].count = t->count;
    }
    return;
  }
  const auto c = static_cast<std::uint32_t>(out.size());
  out.resize(out.size() + 2);
  out[slot].index = c;
  out[slot].count = 0;
  flatten(t->child[0], c, out, prims);
  flatten(t->child[1], c + 1, out, prims);
}

}  // namespace

void check_primitive_count(std::size_t count, const char* what) {
  if (count > kMaxPrimitives)
    throw InvalidInput("too many " + std::string(what) + ": " + std::to_string(count) + ", at most 2^31 - 1 (" +
                       std::to_string(kMaxPrimitives) + ") in one index (32-bit indices)");
}

namespace {
// The option checks every build shares; `who` names the function in the message.
void check_build_options(const BuildOptions& options, const char* who) {
  const std::string w(who);
  if (options.bins < 2 || options.bins > 64)
    throw InvalidInput(w + ": bins must be in [2, 64], got " + std::to_string(options.bins));
  if (options.max_leaf_size < 1)
    throw InvalidInput(w + ": max_leaf_size must be >= 1, got " + std::to_string(options.max_leaf_size));
  if (options.max_depth < 0 || options.max_depth > kMaxTrailDepth)
    throw InvalidInput(w + ": max_depth must be in [0, " + std::to_string(kMaxTrailDepth) + "], got " +
                       std::to_string(options.max_depth));
  if (!(options.spatial_splits >= 0.0f) || !std::isfinite(options.spatial_splits))
    throw InvalidInput(w + ": spatial_splits must be finite and >= 0, got " + std::to_string(options.spatial_splits));
}
}  // namespace

Bvh build_bvh(std::span<const Box> bounds, std::span<const Vec3> centroids, const BuildOptions& options) {
  if (bounds.size() != centroids.size())
    throw InvalidInput("build_bvh: " + std::to_string(bounds.size()) + " bounds but " +
                       std::to_string(centroids.size()) + " centroids");
  check_build_options(options, "build_bvh");
  if (options.spatial_splits != 0.0f)
    throw InvalidInput("build_bvh: spatial_splits needs triangles (build_triangle_bvh, MeshBvh), got " +
                       std::to_string(options.spatial_splits) + " for primitives given by their bounds");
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

Bvh build_triangle_bvh(std::span<const Vec3> vertices, std::span<const std::array<std::uint32_t, 3>> triangles,
                       const BuildOptions& options) {
  check_build_options(options, "build_triangle_bvh");
  check_primitive_count(triangles.size(), "triangles");
  auto triangle_box = [&](std::size_t i) {
    Box b;
    for (std::uint32_t v : triangles[i]) {
      if (v >= vertices.size() || !vertices[v].allFinite())
        throw InvalidInput("build_triangle_bvh: triangle " + std::to_string(i) + " has " +
                           (v >= vertices.size() ? "vertex index " + std::to_string(v) + " out of range (" +
                                                       std::to_string(vertices.size()) + " vertices)"
                                                 : "non-finite vertex " + std::to_string(v)));
      b.extend(vertices[v]);
    }
    return b;
  };
  if (options.spatial_splits == 0.0f) {
    std::vector<Box> bounds(triangles.size());
    std::vector<Vec3> centroids(triangles.size());
    for (std::size_t i = 0; i < triangles.size(); ++i) {
      bounds[i] = triangle_box(i);
      centroids[i] = bounds[i].center();
    }
    return build_bvh(bounds, centroids, options);
  }
  Bvh bvh;
  Box root;
  std::vector<Item> items(triangles.size());
  for (std::size_t i = 0; i < triangles.size(); ++i) {
    const Box b = triangle_box(i);
    items[i] = Item{b, b.center(), static_cast<std::uint32_t>(i)};
    root.extend(b);
  }
  if (triangles.empty()) return bvh;
  // References beyond one a triangle: the fraction asked for, and never past kMaxPrimitives.
  const double n = static_cast<double>(triangles.size());
  const double budget =
      std::min(n * static_cast<double>(options.spatial_splits), static_cast<double>(kMaxPrimitives) - n);
  SpatialBuilder builder(vertices, triangles, root, options);
  auto& arena = builder.arenas().make();
  const SpatialNode* top = builder.build(arena, std::move(items), 0, static_cast<std::size_t>(budget));
  bvh.nodes.reserve(builder.nodes());
  bvh.nodes.resize(1);
  bvh.prim_index.reserve(builder.references());
  flatten(top, 0, bvh.nodes, &bvh.prim_index);
  bvh.depth = builder.depth();
  return bvh;
}

}  // namespace trailbvh
