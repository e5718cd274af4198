// nanoflann (leaf size 16: the best of 10, 16, 20 and 32 in a sweep on 1M points, as its README
// asks users to choose by measurement; trailbvh's point trees have leaves of 16 too): kNN and
// radius search.
#include <nanoflann.hpp>

#include <string>

#include "peers.hpp"

namespace trailbvh::bench {
namespace {

struct Cloud {
  std::vector<Vec3> pts;
  [[nodiscard]] std::size_t kdtree_get_point_count() const { return pts.size(); }
  [[nodiscard]] float kdtree_get_pt(std::size_t i, std::size_t dim) const { return pts[i][static_cast<int>(dim)]; }
  template <class B>
  bool kdtree_get_bbox(B&) const {
    return false;
  }
};
constexpr std::size_t kLeafSize = 16;  // the name below says it too
using Index = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<float, Cloud>, Cloud, 3>;

struct State {
  Cloud cloud;
  std::unique_ptr<Index> index;
};

}  // namespace

std::unique_ptr<PointPeer> make_nanoflann() {
  auto s = std::make_shared<State>();
  auto p = std::make_unique<PointPeer>();
  p->name = "nanoflann 1.4 (leaf " + std::to_string(kLeafSize) + ")";
  p->build = [s](const std::vector<Vec3>& pts) {
    s->cloud.pts = pts;
    s->index.reset();
    return median_seconds(1, [&] {
      // Debian's nanoflann 1.4.2 builds the index in its constructor.
      s->index = std::make_unique<Index>(3, s->cloud, nanoflann::KDTreeSingleIndexAdaptorParams(kLeafSize));
    });
  };
  // Its pool allocator takes memory with malloc, which the operator new count does not see.
  p->memory = [s] { return MemoryUse{s->index->usedMemory(*s->index) + sizeof(Index), MemoryUse::kUnknown}; };
  p->knn = [s](const Vec3& q, std::size_t k, std::vector<float>& d2) {
    thread_local std::vector<std::size_t> idx;  // no allocation per query once warm
    idx.resize(k);
    d2.resize(k);
    nanoflann::KNNResultSet<float> rs(k);
    rs.init(idx.data(), d2.data());
    s->index->findNeighbors(rs, q.data(), nanoflann::SearchParams());
    d2.resize(rs.size());
  };
  p->radius = [s](const Vec3& q, float r, std::vector<float>& d2) {
    thread_local std::vector<std::pair<unsigned, float>> m;  // radiusSearch clears it
    nanoflann::SearchParams params;
    params.sorted = true;
    s->index->radiusSearch(q.data(), r * r, m, params);  // squared radius
    d2.resize(m.size());
    for (std::size_t i = 0; i < m.size(); ++i) d2[i] = m[i].second;
  };
  return p;
}

}  // namespace trailbvh::bench
