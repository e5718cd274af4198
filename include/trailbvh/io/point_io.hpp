#pragma once
// Point input: XYZ text, PLY and PCD, all read by trailbvh's own readers.
#include <filesystem>
#include <vector>

#include "trailbvh/geometry/box.hpp"

namespace trailbvh::io {

/// Options of load_points.
struct PointLoadOptions {
  /// Organized PCD clouds mark invalid pixels with NaN. By default such a point is an error
  /// (InvalidInput naming its index); set this to drop non-finite points instead, which
  /// renumbers the points after them.
  bool drop_non_finite = false;
};

/// Reads a point set, every point in file order:
///  - .xyz / .txt: one point per line, three numbers separated by whitespace (more columns are
///    ignored), blank lines and lines starting with '#' skipped;
///  - .ply: the vertex element (faces, if any, are ignored);
///  - .pcd: the x, y, z fields (float, or integers converted) of a PCD file, ASCII, binary or
///    binary_compressed (LZF).
/// Throws IoError naming the file (and line) when it is missing, unreadable or malformed, and
/// InvalidInput naming the first non-finite point.
std::vector<Vec3> load_points(const std::filesystem::path& path, const PointLoadOptions& options = {});

}  // namespace trailbvh::io
