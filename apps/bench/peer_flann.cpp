// FLANN 1.9: exact single kd-tree (leaf 10), unlimited checks; kNN and radius search.
#include <flann/flann.hpp>

#include "peers.hpp"

namespace trailbvh::bench {
namespace {
struct State {
  std::vector<Vec3> pts;
  std::unique_ptr<flann::Index<flann::L2<float>>> index;
};
}  // namespace

std::unique_ptr<PointPeer> make_flann() {
  auto s = std::make_shared<State>();
  auto p = std::make_unique<PointPeer>();
  p->name = "FLANN 1.9 KDTreeSingleIndex (leaf 10, exact)";
  p->build = [s](const std::vector<Vec3>& pts) {
    s->pts = pts;
    s->index.reset();
    return median_seconds(1, [&] {
      flann::Matrix<float> data(s->pts[0].data(), s->pts.size(), 3, sizeof(Vec3));
      s->index = std::make_unique<flann::Index<flann::L2<float>>>(data, flann::KDTreeSingleIndexParams(10));
      s->index->buildIndex();
    });
  };
  // Its pool allocator takes memory with malloc, which the operator new count does not see.
  p->memory = [s] { return MemoryUse{static_cast<std::size_t>(s->index->usedMemory()), MemoryUse::kUnknown}; };
  p->knn = [s](const Vec3& q, std::size_t k, std::vector<float>& d2) {
    thread_local std::vector<std::size_t> idx;
    idx.resize(k);
    d2.resize(k);
    flann::Matrix<float> query(const_cast<float*>(q.data()), 1, 3);
    flann::Matrix<std::size_t> mi(idx.data(), 1, k);
    flann::Matrix<float> md(d2.data(), 1, k);
    const int found =
        s->index->knnSearch(query, mi, md, k, flann::SearchParams(flann::FLANN_CHECKS_UNLIMITED, 0.0f, true));
    d2.resize(static_cast<std::size_t>(std::max(found, 0)));
  };
  p->radius = [s](const Vec3& q, float r, std::vector<float>& d2) {
    thread_local std::vector<std::vector<std::size_t>> idx;
    thread_local std::vector<std::vector<float>> dist;
    flann::Matrix<float> query(const_cast<float*>(q.data()), 1, 3);
    s->index->radiusSearch(query, idx, dist, r * r, flann::SearchParams(flann::FLANN_CHECKS_UNLIMITED, 0.0f, true));
    d2 = dist[0];  // FLANN takes the squared radius and returns squared distances
  };
  return p;
}

}  // namespace trailbvh::bench
