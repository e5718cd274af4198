#include "appkit.hpp"

#include <fmt/format.h>
#include <png.h>

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <sstream>

#include "trailbvh/error.hpp"
#include "trailbvh/io/point_io.hpp"

namespace trailbvh::app {

void write_png(const std::filesystem::path& path, int width, int height, const std::vector<std::uint8_t>& rgb) {
  std::FILE* f = std::fopen(path.string().c_str(), "wb");
  if (!f) throw IoError("cannot write '" + path.string() + "'");
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
  png_infop info = png ? png_create_info_struct(png) : nullptr;
  if (!png || !info || setjmp(png_jmpbuf(png))) {
    png_destroy_write_struct(&png, &info);
    std::fclose(f);
    throw IoError("libpng failed writing '" + path.string() + "'");
  }
  png_init_io(png, f);
  png_set_IHDR(png, info, static_cast<png_uint_32>(width), static_cast<png_uint_32>(height), 8, PNG_COLOR_TYPE_RGB,
               PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  png_write_info(png, info);
  for (int y = 0; y < height; ++y)
    png_write_row(png, rgb.data() + static_cast<std::size_t>(y) * static_cast<std::size_t>(width) * 3);
  png_write_end(png, nullptr);
  png_destroy_write_struct(&png, &info);
  if (std::fclose(f) != 0) throw IoError("cannot write '" + path.string() + "'");
}

namespace {
std::vector<std::string> split_csv(const std::string& line) {
  std::vector<std::string> out;
  std::string cell;
  std::istringstream s(line);
  while (std::getline(s, cell, ',')) {
    cell.erase(0, cell.find_first_not_of(" \t\r"));
    cell.erase(cell.find_last_not_of(" \t\r") + 1);
    out.push_back(cell);
  }
  if (!line.empty() && line.back() == ',') out.emplace_back();
  return out;
}

float parse_float(const std::string& cell, const std::string& where) {
  try {
    std::size_t used = 0;
    const float v = std::stof(cell, &used);
    if (used != cell.size()) throw std::invalid_argument(cell);
    return v;
  } catch (const std::out_of_range&) {
    throw IoError(where + ": number out of range '" + cell + "'");
  } catch (const std::invalid_argument&) {
    throw IoError(where + ": not a number '" + cell + "'");
  }
}
}  // namespace

std::vector<Ray> read_rays_csv(const std::filesystem::path& path) {
  std::ifstream in(path);
  if (!in) throw IoError("cannot open rays file '" + path.string() + "'");
  std::string line;
  if (!std::getline(in, line)) throw IoError("rays file '" + path.string() + "' is empty");
  const auto header = split_csv(line);
  const std::vector<std::string> base = {"ox", "oy", "oz", "dx", "dy", "dz"};
  std::vector<std::string> with_t = base;
  with_t.insert(with_t.end(), {"tmin", "tmax"});
  if (header != base && header != with_t)
    throw IoError("rays file '" + path.string() + "': header must be ox,oy,oz,dx,dy,dz[,tmin,tmax], got '" + line +
                  "'");
  const std::size_t cols = header.size();
  std::vector<Ray> rays;
  std::size_t lineno = 1;
  while (std::getline(in, line)) {
    ++lineno;
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    const std::string where = path.string() + ":" + std::to_string(lineno);
    const auto cells = split_csv(line);
    if (cells.size() != cols)
      throw IoError(where + ": expected " + std::to_string(cols) + " columns, got " + std::to_string(cells.size()));
    float v[8];
    for (std::size_t i = 0; i < cols; ++i) v[i] = parse_float(cells[i], where);
    try {
      if (cols == 8)
        rays.emplace_back(Vec3(v[0], v[1], v[2]), Vec3(v[3], v[4], v[5]), v[6], v[7]);
      else
        rays.emplace_back(Vec3(v[0], v[1], v[2]), Vec3(v[3], v[4], v[5]));
    } catch (const InvalidInput& e) {
      throw InvalidInput(where + ": " + e.what());
    }
  }
  return rays;
}

std::string stats_json(const TraversalStats& s, double build_seconds, double query_seconds) {
  return fmt::format(
      "{{\"queries\": {}, \"nodes_visited\": {}, \"box_tests\": {}, \"leaves_visited\": {}, "
      "\"prim_tests\": {}, \"restarts\": {}, \"stack_pushes\": {}, \"stack_pops\": {}, "
      "\"max_stack_depth\": {}, \"build_seconds\": {:.6f}, \"query_seconds\": {:.6f}}}\n",
      s.queries, s.nodes_visited, s.box_tests, s.leaves_visited, s.prim_tests, s.restarts, s.stack_pushes, s.stack_pops,
      s.max_stack_depth, build_seconds, query_seconds);
}

void write_text(const std::filesystem::path& path, const std::string& text) {
  std::ofstream out(path);
  if (!out) throw IoError("cannot write '" + path.string() + "'");
  out << text;
  if (!out) throw IoError("cannot write '" + path.string() + "'");
}

std::vector<Vec3> read_points(const std::filesystem::path& path, bool drop_non_finite) {
  io::PointLoadOptions o;
  o.drop_non_finite = drop_non_finite;
  return io::load_points(path, o);
}

}  // namespace trailbvh::app
