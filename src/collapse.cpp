#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <utility>

#include "trailbvh/bvh/wide_bvh.hpp"
#include "trailbvh/error.hpp"

namespace trailbvh {
namespace {

// A box's surface area, in double from its corners in double (a float area of a box 1e20 wide
// is infinite): the SAH collapse's costs and order_for_occlusion()'s chances.
double surface_area(const Vec3& lo, const Vec3& hi) {
  const Eigen::Vector3d e = (hi.cast<double>() - lo.cast<double>()).cwiseMax(0.0);
  return 2.0 * (e.x() * e.y() + e.y() * e.z() + e.z() * e.x());
}

template <int N>
class Collapser {
 public:
  Collapser(const Bvh& b, std::uint32_t max_leaf_size)
      : b_(b), max_leaf_(max_leaf_size), height_(b.nodes.size(), 0), first_(b.nodes.size()), count_(b.nodes.size()) {
    // Heights and leaf-position ranges bottom-up: children always come after their parent in the
    // flat array, and a subtree's leaves are consecutive in leaf order.
    for (std::size_t i = b.nodes.size(); i-- > 0;) {
      const BvhNode& n = b.nodes[i];
      if (n.is_leaf()) {
        first_[i] = n.index;
        count_[i] = n.count;
      } else {
        height_[i] = 1 + std::max(height_[n.index], height_[n.index + 1]);
        first_[i] = first_[n.index];
        const bool consecutive = first_[n.index + 1] == first_[n.index] + count_[n.index];
        count_[i] = consecutive ? count_[n.index] + count_[n.index + 1] : kNotOneRange;
      }
    }
  }

  static constexpr int log2n = N == 4 ? 2 : 3;

  // Builds the wide node for binary inner node `bin` at wide depth `w`; returns its reference.
  std::uint32_t build(WideBvh<N>& out, std::uint32_t bin, int w) {
    const BvhNode& n = b_.nodes[bin];
    if (n.is_leaf() || (sah_ ? (dec_[bin] & 1u) != 0 : may_be_leaf(bin))) return leaf_ref(out, bin, w);
    const int remaining = WideBvh<N>::kMaxDepth - w;  // wide inner levels left, this one included
    std::vector<std::uint32_t> kids;
    if (sah_) {
      const auto [slots, k] = own_split(bin);
      gather(n.index, k, kids);
      gather(n.index + 1, slots - k, kids);
    } else {
      kids = {n.index, n.index + 1};
      greedy(kids);
    }
    const bool fits =
        std::all_of(kids.begin(), kids.end(), [&](std::uint32_t c) { return height_[c] <= log2n * (remaining - 1); });
    if (!fits) {
      kids = {n.index, n.index + 1};
      for (int level = 1; level < log2n; ++level) {  // whole binary levels
        std::vector<std::uint32_t> next;
        for (std::uint32_t c : kids) {
          const BvhNode& cn = b_.nodes[c];
          if (cn.is_leaf()) {
            next.push_back(c);
          } else {
            next.push_back(cn.index);
            next.push_back(cn.index + 1);
          }
        }
        kids = next;
      }
    }
    const auto id = static_cast<std::uint32_t>(out.nodes.size());
    out.nodes.emplace_back();
    WideNode<N> node{};
    for (int a = 0; a < 3; ++a)
      for (int s = 0; s < N; ++s) {
        node.lo[a][s] = std::numeric_limits<float>::infinity();
        node.hi[a][s] = -std::numeric_limits<float>::infinity();
      }
    node.set_count(static_cast<std::uint32_t>(kids.size()));
    for (std::size_t s = 0; s < kids.size(); ++s) {
      const BvhNode& c = b_.nodes[kids[s]];
      for (int a = 0; a < 3; ++a) {
        node.lo[a][s] = c.lo[a];
        node.hi[a][s] = c.hi[a];
      }
      node.child[s] = build(out, kids[s], w + 1);
    }
    for (std::size_t s = kids.size(); s < N; ++s) node.child[s] = 0;
    out.nodes[id] = node;
    return id;
  }

 private:
  // Whether binary node bin's subtree may become one wide leaf: a binary leaf, or a subtree of at
  // most max_leaf_ primitives in one range (greedy makes it one; sah weighs it).
  bool may_be_leaf(std::uint32_t bin) const { return b_.nodes[bin].is_leaf() || count_[bin] <= max_leaf_; }

  // A wide leaf for binary node `bin`: a binary leaf, or a whole subtree of at most max_leaf_
  // primitives taken as one leaf.
  std::uint32_t leaf_ref(WideBvh<N>& out, std::uint32_t bin, int w) {
    out.depth = std::max(out.depth, w);
    out.leaves.push_back({first_[bin], count_[bin]});
    return static_cast<std::uint32_t>(out.leaves.size() - 1) | WideBvh<N>::kLeafBit;
  }

  // Pull in the inner child of largest surface area while there is room (in place, so the
  // order stays that of the binary tree).
  void greedy(std::vector<std::uint32_t>& kids) const {
    while (kids.size() < static_cast<std::size_t>(N)) {
      int best = -1;
      float area = -1.0f;
      for (std::size_t i = 0; i < kids.size(); ++i) {
        const BvhNode& c = b_.nodes[kids[i]];
        if (c.is_leaf()) continue;
        const float a = c.box().half_area();
        if (a > area) {
          area = a;
          best = static_cast<int>(i);
        }
      }
      if (best < 0) return;
      const BvhNode& c = b_.nodes[kids[static_cast<std::size_t>(best)]];
      kids[static_cast<std::size_t>(best)] = c.index;
      kids.insert(kids.begin() + best + 1, c.index + 1);
    }
  }

  // The SAH collapse (wide_bvh.hpp, collapse()): for each binary node n and i = 1..N, the least
  // cost C(n, i) of n's subtree as at most i children of a wide node, bottom up, and the choices
  // that reach it in dec_[n]:
  //  - bit 0: C(n, 1) is a leaf;
  //  - bits 1-3: the slots (less one) that n's own wide node gives its two binary children, and
  //    bits 4-6 how many of those the left one takes;
  //  - from bit 8, for i = 2..N, 4 bits each: bit 0 set when C(n, i) = C(n, i - 1), else bits 1-3
  //    the slots k of those i given to the left child (the right gets i - k).
  // Areas are surface_area()'s. Every k is one of 1..i-1 even where costs tie or are infinite.
  using Costs = std::array<double, N + 1>;
  Costs solve(std::uint32_t bin) {
    const BvhNode& n = b_.nodes[bin];
    const double area = surface_area(n.lo, n.hi);
    Costs c;
    const double leaf = may_be_leaf(bin) ? area * kBlockCost * ((count_[bin] + 3) / 4) : kInf;
    if (n.is_leaf()) {
      c.fill(leaf);
      dec_[bin] = 1u;
      for (int i = 2; i <= N; ++i) dec_[bin] |= std::uint64_t{1} << (4 * i);
      return c;
    }
    const Costs l = solve(n.index), r = solve(n.index + 1);
    std::uint64_t d = 0;
    double dist[N + 1];
    int ks[N + 1];
    for (int i = 2; i <= N; ++i) {
      dist[i] = l[1] + r[static_cast<std::size_t>(i - 1)];
      ks[i] = 1;
      for (int k = 2; k < i; ++k)
        if (const double v = l[static_cast<std::size_t>(k)] + r[static_cast<std::size_t>(i - k)]; v < dist[i]) {
          dist[i] = v;
          ks[i] = k;
        }
    }
    int best = 2;
    for (int i = 3; i <= N; ++i)
      if (dist[i] < dist[best]) best = i;
    const double inner = area * kNodeCost + dist[best];
    c[1] = leaf <= inner ? leaf : inner;
    d |= leaf <= inner ? 1u : 0u;
    d |= static_cast<std::uint64_t>(best - 1) << 1 | static_cast<std::uint64_t>(ks[best]) << 4;
    for (int i = 2; i <= N; ++i) {
      const auto at = static_cast<std::size_t>(i);
      if (c[at - 1] <= dist[i]) {
        c[at] = c[at - 1];
        d |= std::uint64_t{1} << (4 * i);
      } else {
        c[at] = dist[i];
        d |= static_cast<std::uint64_t>(ks[i]) << (4 * i + 1);
      }
    }
    dec_[bin] = d;
    return c;
  }
  // The slots k of i that binary node bin's left child takes (dec_, i >= 2).
  int split(std::uint32_t bin, int i) const { return static_cast<int>(dec_[bin] >> (4 * i + 1) & 7u); }
  // The slots of binary node bin's own wide node, and how many of them its left child takes (dec_).
  std::pair<int, int> own_split(std::uint32_t bin) const {
    return {static_cast<int>(dec_[bin] >> 1 & 7u) + 1, static_cast<int>(dec_[bin] >> 4 & 7u)};
  }
  // Appends the wide children that binary node bin's subtree becomes in at most i slots.
  void gather(std::uint32_t bin, int i, std::vector<std::uint32_t>& out) const {
    while (i >= 2 && (dec_[bin] >> (4 * i) & 1u) != 0) --i;
    if (i == 1) {
      out.push_back(bin);
      return;
    }
    const BvhNode& n = b_.nodes[bin];
    const int k = split(bin, i);
    gather(n.index, k, out);
    gather(n.index + 1, i - k, out);
  }

 public:
  // Solves the SAH collapse's costs and choices (dec_) for every binary node; build() then follows them.
  void use_sah() {
    sah_ = true;
    dec_.assign(b_.nodes.size(), 0);
    solve(0);
  }

 private:
  static constexpr double kInf = std::numeric_limits<double>::infinity();
  // A wide node's cost and a leaf's per block of four primitives, for a box of unit area: a block
  // weighs half an 8-wide node and one 4-wide node. A leaf block takes about twice an 8-wide
  // node's instructions, but weighed so (2) the trees entered more nodes, for fewer triangles, and
  // ran slower where nodes miss the cache (the dragon's rays 1.03-1.06x the greedy tree's time);
  // at 0.5 they entered as many nodes as the greedy tree's or fewer and were faster on every
  // scene's rays. A 4-wide node tests half the boxes, and there a block weighing one node cut
  // more instructions than 0.5 did (docs/RESULTS.md, "The wide trees collapsed by the SAH").
  static constexpr double kNodeCost = 1.0, kBlockCost = 4.0 / N;
  bool sah_ = false;
  std::vector<std::uint64_t> dec_;
  static constexpr std::uint32_t kNotOneRange = std::numeric_limits<std::uint32_t>::max();
  const Bvh& b_;
  std::uint32_t max_leaf_;
  std::vector<int> height_;
  std::vector<std::uint32_t> first_, count_;  // each binary subtree's leaf positions [first, first + count)
};

}  // namespace

template <int N>
void set_octant_orders(WideBvh<N>& wide) {
  constexpr int bits = WideNode<N>::kSlotBits;
  for (WideNode<N>& n : wide.nodes) {
    const int m = static_cast<int>(n.count());
    for (int j = 0; j < N; ++j) n.order[j] &= j == 0 ? 0xff000000u : 0u;
    for (int o = 0; o < 8; ++o) {
      double key[N];
      int slots[N];
      for (int s = 0; s < N; ++s) {
        slots[s] = s;
        key[s] = std::numeric_limits<double>::infinity();
        if (s >= m) continue;
        double d = 0.0;
        for (int a = 0; a < 3; ++a)
          d += (o >> a & 1) != 0 ? static_cast<double>(n.lo[a][s]) : -static_cast<double>(n.hi[a][s]);
        key[s] = d;
      }
      std::stable_sort(slots, slots + N, [&key](int a, int b) { return key[a] < key[b]; });
      for (int j = 0; j < N; ++j) n.order[j] |= static_cast<std::uint32_t>(slots[j]) << (bits * o);
    }
  }
}

template <int N>
WideBvh<N> collapse(const Bvh& binary, std::uint32_t max_leaf_size, WideCollapse how) {
  if (how != WideCollapse::sah && how != WideCollapse::greedy)
    throw InvalidInput("collapse: WideCollapse must be sah or greedy (got " + std::to_string(static_cast<int>(how)) +
                       ")");
  WideBvh<N> out;
  if (binary.empty()) return out;
  if (binary.depth > kMaxTrailDepth) throw InvalidInput("collapse: binary tree deeper than the trail allows");
  out.bounds = binary.nodes[0].box();
  out.nodes.reserve(binary.nodes.size() / 2);
  Collapser<N> c(binary, max_leaf_size);
  if (how == WideCollapse::sah) c.use_sah();
  out.root_ref = c.build(out, 0, 0);
  if (WideBvh<N>::is_leaf(out.root_ref)) out.depth = 0;
  set_octant_orders(out);
  return out;
}

template WideBvh<4> collapse<4>(const Bvh&, std::uint32_t, WideCollapse);
template WideBvh<8> collapse<8>(const Bvh&, std::uint32_t, WideCollapse);

namespace {

// What order_for_occlusion() estimates of a subtree (wide_bvh.hpp says how).
struct OcclusionEstimate {
  double alpha;  // the chance that a ray entering the subtree's box hits one of its primitives
  double cost;   // the expected node visits and leaf blocks of an any-hit walk through it
};

template <int N>
class OcclusionOrder {
 public:
  OcclusionOrder(WideBvh<N>& t, const Bvh& b, std::span<const float> area) : t_(t), b_(b), area_(area) {}

  // Orders the subtree under reference id, whose box has surface area s, and estimates it.
  OcclusionEstimate order(std::uint32_t id, double s) {
    if (WideBvh<N>::is_leaf(id)) {
      const WideLeaf& l = t_.leaf(id);
      double miss = 1.0;
      for (std::uint32_t i = l.first; i < l.first + l.count; ++i) {
        const std::uint32_t p = b_.prim_index[i];
        if (p >= area_.size())
          throw InvalidInput("order_for_occlusion: no area for primitive " + std::to_string(p) + " (" +
                             std::to_string(area_.size()) + " given)");
        const double a = area_[p];
        miss *= 1.0 - (s > 0.0 ? std::min(1.0, 2.0 * a / s) : (a > 0.0 ? 1.0 : 0.0));
      }
      return {1.0 - miss, 1.0 + (l.count + 3) / 4};
    }
    WideNode<N>& n = t_.nodes[id];
    const int m = static_cast<int>(n.count());
    OcclusionEstimate e[N];
    double p[N], key[N];
    int slots[N];
    for (int i = 0; i < m; ++i) {
      const Vec3 lo(n.lo[0][i], n.lo[1][i], n.lo[2][i]), hi(n.hi[0][i], n.hi[1][i], n.hi[2][i]);
      const double si = surface_area(lo, hi);
      e[i] = order(n.child[i], si);
      p[i] = s > 0.0 ? si / s : 1.0;
      key[i] = e[i].alpha / std::sqrt(e[i].cost);
      slots[i] = i;
    }
    std::stable_sort(slots, slots + m, [&key](int a, int b) { return key[a] > key[b]; });
    const WideNode<N> old = n;
    double reach = 1.0, cost = 1.0;
    for (int k = 0; k < m; ++k) {
      const int i = slots[k];
      for (int a = 0; a < 3; ++a) {
        n.lo[a][k] = old.lo[a][i];
        n.hi[a][k] = old.hi[a][i];
      }
      n.child[k] = old.child[i];
      cost += reach * p[i] * e[i].cost;
      reach *= 1.0 - p[i] * e[i].alpha;
    }
    return {1.0 - reach, cost};
  }

 private:
  WideBvh<N>& t_;
  const Bvh& b_;
  std::span<const float> area_;
};

}  // namespace

template <int N>
void order_for_occlusion(WideBvh<N>& wide, const Bvh& binary, std::span<const float> prim_area) {
  if (wide.empty() || WideBvh<N>::is_leaf(wide.root_ref)) return;
  OcclusionOrder<N>(wide, binary, prim_area).order(wide.root_ref, surface_area(wide.bounds.min, wide.bounds.max));
  set_octant_orders(wide);  // the slots moved
}

template void set_octant_orders<4>(WideBvh<4>&);
template void set_octant_orders<8>(WideBvh<8>&);

template void order_for_occlusion<4>(WideBvh<4>&, const Bvh&, std::span<const float>);
template void order_for_occlusion<8>(WideBvh<8>&, const Bvh&, std::span<const float>);

void pack_leaves(Bvh& binary, std::vector<WideLeaf>* wide, std::uint32_t block) {
  const std::size_t n = binary.prim_index.size();
  if (n == 0 || block <= 1) return;
  // The packed leaves, in leaf order: together they hold every position once.
  std::vector<WideLeaf> order;
  if (wide != nullptr) {
    order = *wide;
  } else {
    for (const BvhNode& node : binary.nodes)
      if (node.is_leaf()) order.push_back({node.index, node.count});
  }
  std::sort(order.begin(), order.end(), [](const WideLeaf& a, const WideLeaf& b) { return a.first < b.first; });
  std::vector<std::uint32_t> moved(n);  // each position's new place
  std::uint64_t next = 0, expect = 0;
  for (const WideLeaf& l : order) {
    if (l.first != expect || l.count == 0) throw std::logic_error("pack_leaves: the leaves do not cover the positions");
    if (l.count > block || next % block + l.count > block) next = (next + block - 1) / block * block;
    for (std::uint32_t k = 0; k < l.count; ++k) moved[l.first + k] = static_cast<std::uint32_t>(next + k);
    next += l.count;
    expect += l.count;
    if (next > std::numeric_limits<std::uint32_t>::max() - block)
      throw InvalidInput("too many leaf positions once leaves are packed into blocks of " + std::to_string(block));
  }
  if (expect != n) throw std::logic_error("pack_leaves: the leaves do not cover the positions");
  // The new leaf order; a gap repeats the entry before it (gaps lie in no leaf), and the last
  // block is filled out the same way.
  std::vector<std::uint32_t> prims(static_cast<std::size_t>((next + block - 1) / block * block));
  std::size_t q = 0;
  for (std::size_t p = 0; p < n; ++p) {
    for (; q < moved[p]; ++q) prims[q] = prims[q - 1];  // q > 0: position 0 is never a gap
    prims[q++] = binary.prim_index[p];
  }
  for (; q < prims.size(); ++q) prims[q] = prims[q - 1];
  binary.prim_index = std::move(prims);
  for (BvhNode& node : binary.nodes) {
    if (!node.is_leaf()) continue;
    // Each binary leaf lies in one packed leaf, so it moves as one range.
    if (moved[node.index + node.count - 1] - moved[node.index] != node.count - 1)
      throw std::logic_error("pack_leaves: a binary leaf spans two wide leaves");
    node.index = moved[node.index];
  }
  if (wide != nullptr)
    for (WideLeaf& l : *wide) l.first = moved[l.first];
}

}  // namespace trailbvh
