// PCD input through PCL (any PCD encoding, including binary_compressed).
#include <pcl/PCLPointCloud2.h>
#include <pcl/conversions.h>
#include <pcl/io/pcd_io.h>
#include <pcl/point_types.h>

#include <fstream>
#include <sstream>

#include "trailbvh/error.hpp"
#include "trailbvh/io/point_io.hpp"

namespace trailbvh::io {

bool has_pcd() { return true; }

namespace detail {
namespace {

// PCL's reader crashes on some malformed files (a file that is not a PCD at all, for one), so the
// header and the data length are checked before PCL sees the file. Returns the problem, or "".
std::string check_pcd(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return "cannot open it";
  std::string line;
  std::size_t points = 0, point_bytes = 0, fields = 0, width = 1, height = 1;
  bool have_fields = false, have_size = false, have_type = false, have_points = false;
  std::vector<std::size_t> sizes, counts;
  std::string data;
  while (std::getline(in, line)) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty() || line[0] == '#') continue;
    std::istringstream words(line);
    std::string key;
    words >> key;
    if (key == "VERSION" || key == "VIEWPOINT") continue;
    if (key == "WIDTH" || key == "HEIGHT") {
      if (!(words >> (key == "WIDTH" ? width : height))) return key + " is not a number";
      continue;
    }
    if (key == "FIELDS") {
      std::string f;
      while (words >> f) ++fields;
      have_fields = fields > 0;
    } else if (key == "SIZE" || key == "COUNT") {
      auto& v = key == "SIZE" ? sizes : counts;
      std::size_t x = 0;
      while (words >> x) v.push_back(x);
      have_size |= key == "SIZE";
    } else if (key == "TYPE") {
      have_type = true;
    } else if (key == "POINTS") {
      have_points = static_cast<bool>(words >> points);
    } else if (key == "DATA") {
      words >> data;
      break;
    } else {
      return "unexpected header line '" + line + "'";
    }
  }
  if (!have_fields || !have_size || !have_type || !have_points || data.empty())
    return "not a PCD header (needs FIELDS, SIZE, TYPE, POINTS and DATA)";
  if (sizes.size() != fields || (!counts.empty() && counts.size() != fields)) return "FIELDS, SIZE and COUNT disagree";
  // Every count is bounded by the bytes the file has before PCL allocates anything from it.
  const auto file_bytes = static_cast<std::size_t>(std::filesystem::file_size(path));
  std::size_t values = 0;  // numbers per point
  for (std::size_t i = 0; i < fields; ++i) {
    const std::size_t c = counts.empty() ? 1 : counts[i];
    if (sizes[i] != 1 && sizes[i] != 2 && sizes[i] != 4 && sizes[i] != 8)
      return "SIZE " + std::to_string(sizes[i]) + " is not 1, 2, 4 or 8";
    if (c == 0 || c > file_bytes) return "COUNT " + std::to_string(c) + " is more than the file can hold";
    point_bytes += sizes[i] * c;
    values += c;
  }
  if (width == 0 || height == 0 || width > file_bytes || height > file_bytes || width * height != points)
    return "WIDTH x HEIGHT (" + std::to_string(width) + " x " + std::to_string(height) + ") is not POINTS (" +
           std::to_string(points) + ")";
  const auto header_end = static_cast<std::size_t>(in.tellg());
  const auto file_size = static_cast<std::size_t>(std::filesystem::file_size(path));
  const std::size_t rest = file_size >= header_end ? file_size - header_end : 0;
  if (points > rest) return "POINTS " + std::to_string(points) + " is more than the file can hold";
  if (data == "ascii") {
    if (points > 0 && values > rest / points / 2)
      return "POINTS x numbers per point is more than the file can hold (truncated?)";
    std::size_t lines = 0;
    while (std::getline(in, line)) lines += line.find_first_not_of(" \t\r") != std::string::npos;
    if (lines < points)
      return "POINTS says " + std::to_string(points) + ", the file has " + std::to_string(lines) + " data lines";
  } else if (data == "binary") {
    if (points > 0 && rest / points < point_bytes) return "binary data shorter than POINTS x point size (truncated?)";
  } else if (data == "binary_compressed") {
    std::uint32_t sizes2[2] = {0, 0};
    if (points > 0 && !in.read(reinterpret_cast<char*>(sizes2), sizeof(sizes2))) return "compressed data missing";
    // LZF expands at most about 100-fold: a larger claim is not a real file.
    if (points > 0 && (point_bytes > (std::size_t{1} << 32) / points || sizes2[1] != points * point_bytes ||
                       rest < 8 + std::size_t{sizes2[0]} || sizes2[1] > 128 * std::size_t{sizes2[0]} + 1024))
      return "compressed data sizes do not match the header (truncated?)";
  } else {
    return "unknown DATA '" + data + "'";
  }
  return {};
}

}  // namespace

std::vector<Vec3> load_pcd(const std::filesystem::path& path) {
  const std::string name = path.string();
  if (const std::string problem = check_pcd(path); !problem.empty())
    throw IoError("PCD file '" + name + "' is malformed: " + problem);
  pcl::PCLPointCloud2 blob;
  pcl::PCDReader reader;
  if (reader.read(name, blob) < 0) throw IoError("PCD file '" + name + "' could not be read (missing or malformed)");
  bool x = false, y = false, z = false;
  for (const auto& f : blob.fields) {
    x |= f.name == "x";
    y |= f.name == "y";
    z |= f.name == "z";
  }
  if (!(x && y && z)) throw IoError("PCD file '" + name + "' has no x, y and z fields");
  pcl::PointCloud<pcl::PointXYZ> cloud;
  pcl::fromPCLPointCloud2(blob, cloud);
  std::vector<Vec3> pts;
  pts.reserve(cloud.size());
  for (const auto& p : cloud.points) pts.emplace_back(p.x, p.y, p.z);
  return pts;
}

}  // namespace detail
}  // namespace trailbvh::io
