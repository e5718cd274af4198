#pragma once
// What the command-line tools share: PNG output, CSV input, JSON stats, a parallel for, timing.
#include <chrono>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "trailbvh/geometry/ray.hpp"
#include "trailbvh/traversal/stats.hpp"

namespace trailbvh::app {

/// Writes an 8-bit RGB image (rows top to bottom). Throws IoError.
void write_png(const std::filesystem::path& path, int width, int height, const std::vector<std::uint8_t>& rgb);

/// Reads a rays CSV: header ox,oy,oz,dx,dy,dz optionally followed by tmin,tmax. Throws IoError
/// naming the file and line for malformed content, InvalidInput for a bad ray (zero direction ...).
std::vector<Ray> read_rays_csv(const std::filesystem::path& path);

/// The counters as one JSON object, with build and query wall times.
std::string stats_json(const TraversalStats& s, double build_seconds, double query_seconds);
void write_text(const std::filesystem::path& path, const std::string& text);

/// Reads a point or query file (XYZ, PLY, PCD: see io/point_io.hpp).
std::vector<Vec3> read_points(const std::filesystem::path& path, bool drop_non_finite);

class Timer {
 public:
  Timer() : start_(std::chrono::steady_clock::now()) {}
  [[nodiscard]] double seconds() const {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  }

 private:
  std::chrono::steady_clock::time_point start_;
};

}  // namespace trailbvh::app
