// PicoTree (pinned copy in ../shared/peers/pico_tree): kd_tree over std::array<float, 3>, leaf
// size 16 (the best of 6, 10, 16 and 24 in a sweep on 1M points, as for nanoflann here), its
// default sliding-midpoint splits; kNN and radius search.
#include <pico_tree/array_traits.hpp>
#include <pico_tree/kd_tree.hpp>
#include <pico_tree/vector_traits.hpp>

#include <array>
#include <functional>
#include <string>

#include "peers.hpp"

namespace trailbvh::bench {
namespace {

using Space = std::vector<std::array<float, 3>>;
constexpr int kLeafSize = 16;  // the name below says it too
using Tree = pico_tree::kd_tree<std::reference_wrapper<Space>>;

struct State {
  Space points;
  std::unique_ptr<Tree> tree;
};

}  // namespace

std::unique_ptr<PointPeer> make_picotree() {
  auto s = std::make_shared<State>();
  auto p = std::make_unique<PointPeer>();
  p->name = "PicoTree (leaf " + std::to_string(kLeafSize) + ")";
  p->build = [s](const std::vector<Vec3>& pts) {
    s->tree.reset();
    s->points.resize(pts.size());
    for (std::size_t i = 0; i < pts.size(); ++i) s->points[i] = {pts[i].x(), pts[i].y(), pts[i].z()};
    return median_seconds(
        1, [&] { s->tree = std::make_unique<Tree>(std::ref(s->points), pico_tree::max_leaf_size_t(kLeafSize)); });
  };
  p->knn = [s](const Vec3& q, std::size_t k, std::vector<float>& d2) {
    thread_local std::vector<Tree::neighbor_type> out;  // no allocation per query once warm
    const std::array<float, 3> x{q.x(), q.y(), q.z()};
    s->tree->search_knn(x, k, out);
    d2.resize(out.size());
    for (std::size_t i = 0; i < out.size(); ++i) d2[i] = out[i].distance;  // squared (metric_l2_squared)
  };
  p->radius = [s](const Vec3& q, float r, std::vector<float>& d2) {
    thread_local std::vector<Tree::neighbor_type> out;
    const std::array<float, 3> x{q.x(), q.y(), q.z()};
    s->tree->search_radius(x, r * r, out, true);  // squared radius; sorted, as trailbvh's
    d2.resize(out.size());
    for (std::size_t i = 0; i < out.size(); ++i) d2[i] = out[i].distance;
  };
  return p;
}

}  // namespace trailbvh::bench
