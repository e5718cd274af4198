// Built when PCL is not available: PCD files are refused with a clear error.
#include "trailbvh/error.hpp"
#include "trailbvh/io/point_io.hpp"

namespace trailbvh::io {

bool has_pcd() { return false; }

namespace detail {
std::vector<Vec3> load_pcd(const std::filesystem::path& path) {
  throw IoError("point file '" + path.string() + "': this build of trailbvh has no PCD support (PCL)");
}
}  // namespace detail

}  // namespace trailbvh::io
