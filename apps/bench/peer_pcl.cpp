// PCL 1.13: KdTreeFLANN<PointXYZ> (its FLANN leaf size is fixed at 15; its search code is
// precompiled).
#include <pcl/kdtree/kdtree_flann.h>
#include <pcl/point_types.h>

#include "peers.hpp"

namespace trailbvh::bench {
namespace {
struct State {
  pcl::PointCloud<pcl::PointXYZ>::Ptr cloud{new pcl::PointCloud<pcl::PointXYZ>};
  pcl::KdTreeFLANN<pcl::PointXYZ> tree{true};
};
}  // namespace

std::unique_ptr<PointPeer> make_pcl() {
  auto s = std::make_shared<State>();
  auto p = std::make_unique<PointPeer>();
  p->name = "PCL 1.13 KdTreeFLANN";
  p->build = [s](const std::vector<Vec3>& pts) {
    s->cloud->clear();
    for (const auto& v : pts) s->cloud->push_back(pcl::PointXYZ(v.x(), v.y(), v.z()));
    return median_seconds(1, [&] { s->tree.setInputCloud(s->cloud); });
  };
  p->knn = [s](const Vec3& q, std::size_t k, std::vector<float>& d2) {
    thread_local pcl::Indices idx;
    s->tree.nearestKSearch(pcl::PointXYZ(q.x(), q.y(), q.z()), static_cast<int>(k), idx, d2);
  };
  p->radius = [s](const Vec3& q, float r, std::vector<float>& d2) {
    thread_local pcl::Indices idx;
    s->tree.radiusSearch(pcl::PointXYZ(q.x(), q.y(), q.z()), r, idx, d2);  // PCL takes the plain radius
  };
  return p;
}

}  // namespace trailbvh::bench
