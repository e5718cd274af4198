#include "trailbvh/io/point_io.hpp"

#include <fstream>
#include <sstream>

#include "io_detail.hpp"
#include "trailbvh/error.hpp"

namespace trailbvh::io {

namespace detail {
std::vector<Vec3> load_pcd(const std::filesystem::path& path);  // pcd.cpp
}

namespace {

std::vector<Vec3> load_xyz(const std::filesystem::path& path) {
  std::ifstream in(path);
  if (!in) throw IoError("cannot open point file '" + path.string() + "'");
  std::vector<Vec3> pts;
  std::string line;
  std::size_t lineno = 0;
  while (std::getline(in, line)) {
    ++lineno;
    const auto at = line.find_first_not_of(" \t\r");
    if (at == std::string::npos || line[at] == '#') continue;
    std::istringstream s(line);
    std::string cell[3];
    float v[3];
    for (int k = 0; k < 3; ++k) {
      if (!(s >> cell[k]))
        throw IoError("point file '" + path.string() + "', line " + std::to_string(lineno) +
                      ": expected three numbers, got '" + line + "'");
      try {
        std::size_t used = 0;
        v[k] = std::stof(cell[k], &used);
        if (used != cell[k].size()) throw std::invalid_argument(cell[k]);
      } catch (const std::exception&) {
        throw IoError("point file '" + path.string() + "', line " + std::to_string(lineno) + ": not a number '" +
                      cell[k] + "'");
      }
    }
    pts.emplace_back(v[0], v[1], v[2]);
  }
  return pts;
}

}  // namespace

std::vector<Vec3> load_points(const std::filesystem::path& path, const PointLoadOptions& options) {
  const std::string ext = detail::lower_extension(path);
  std::vector<Vec3> pts;
  if (ext == ".xyz" || ext == ".txt") {
    pts = load_xyz(path);
  } else if (ext == ".ply") {
    pts = std::move(detail::read_ply(path, false).vertices);
  } else if (ext == ".pcd") {
    pts = detail::load_pcd(path);
  } else {
    if (!std::ifstream(path)) throw IoError("cannot open point file '" + path.string() + "'");
    throw IoError("point file '" + path.string() + "': unknown format '" + path.extension().string() +
                  "' (expected .xyz, .txt, .ply or .pcd)");
  }
  if (options.drop_non_finite) {
    std::erase_if(pts, [](const Vec3& p) { return !p.allFinite(); });
  } else {
    for (std::size_t i = 0; i < pts.size(); ++i)
      if (!pts[i].allFinite()) {
        std::ostringstream s;
        s << "point file '" << path.string() << "': point " << i << " is not finite (" << pts[i].x() << ", "
          << pts[i].y() << ", " << pts[i].z() << ")";
        throw InvalidInput(s.str());
      }
  }
  return pts;
}

}  // namespace trailbvh::io
