// Our own PCD reader: ASCII, binary and binary_compressed (LZF), the x, y and z fields.
// PCL's PCDReader crashes on some malformed files and allocated from garbage sizes (a fuzz
// finding: tests/data/fuzz_regressions/pcl_header_alloc.pcd); PCD is a short format, so the
// header is parsed strictly here and every count is bounded by the bytes the file has.
#include <cmath>
#include <cstring>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

#include "text.hpp"
#include "trailbvh/error.hpp"
#include "trailbvh/io/point_io.hpp"

namespace trailbvh::io {

namespace detail {
namespace {

struct Field {
  std::string name;
  std::size_t size = 4;
  char type = 'F';  // F float, I signed, U unsigned
  std::size_t count = 1;
  std::size_t offset = 0;  // bytes into a point (binary) or index of its first value (ASCII)
};

// Reads one number of a field from raw bytes (little-endian, as PCL writes on every platform it runs on).
double decode(const unsigned char* p, const Field& f) {
  switch (f.type) {
    case 'F':
      if (f.size == 4) {
        float v;
        std::memcpy(&v, p, 4);
        return v;
      } else {
        double v;
        std::memcpy(&v, p, 8);
        return v;
      }
    case 'I': {
      std::int64_t v = 0;
      std::memcpy(&v, p, f.size);
      const int shift = 64 - 8 * static_cast<int>(f.size);
      return static_cast<double>((v << shift) >> shift);  // sign-extend
    }
    default: {
      std::uint64_t v = 0;
      std::memcpy(&v, p, f.size);
      return static_cast<double>(v);
    }
  }
}

// LZF decompression (the liblzf format PCL writes), every step bounds-checked. Returns false on
// malformed input or when the output is not exactly out.size() bytes.
bool lzf_decompress(const unsigned char* in, std::size_t in_len, std::vector<unsigned char>& out) {
  std::size_t ip = 0, op = 0;
  while (ip < in_len) {
    const unsigned ctrl = in[ip++];
    if (ctrl < 32) {  // a literal run of ctrl + 1 bytes
      const std::size_t n = ctrl + 1;
      if (in_len - ip < n || out.size() - op < n) return false;
      std::memcpy(out.data() + op, in + ip, n);
      ip += n;
      op += n;
    } else {  // a back reference
      std::size_t len = ctrl >> 5;
      if (len == 7) {
        if (ip >= in_len) return false;
        len += in[ip++];
      }
      len += 2;
      if (ip >= in_len) return false;
      const std::size_t back = ((ctrl & 0x1fu) << 8) + in[ip++] + 1;
      if (back > op || out.size() - op < len) return false;
      for (std::size_t k = 0; k < len; ++k, ++op) out[op] = out[op - back];  // may overlap
    }
  }
  return op == out.size();
}

}  // namespace

std::vector<Vec3> load_pcd(const std::filesystem::path& path) {
  const std::string name = path.string();
  const std::string data = read_whole_file(path, "point file");
  auto fail = [&](const std::string& what) -> void { throw IoError("PCD file '" + name + "' is malformed: " + what); };
  auto parse_count = [&](const std::string& t, const char* what) {
    std::uint64_t v = 0;
    if (!parse_whole(t, v)) fail(std::string("bad ") + what + " '" + t + "'");
    if (v > data.size()) fail(std::string(what) + " " + t + " is more than the file can hold");
    return static_cast<std::size_t>(v);
  };

  // ---- header ----
  std::vector<Field> fields;
  bool have_size = false, have_type = false, have_count = false, have_points = false;
  std::size_t width = 0, height = 0, points = 0, at = 0;
  std::string kind;
  while (at < data.size()) {
    std::size_t end = data.find('\n', at);
    if (end == std::string::npos) end = data.size();
    std::string line = data.substr(at, end - at);
    at = std::min(end + 1, data.size());
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty() || line[0] == '#') continue;
    std::istringstream words(line);
    std::string key, w;
    words >> key;
    std::vector<std::string> args;
    while (words >> w) args.push_back(w);
    if (key == "VERSION" || key == "VIEWPOINT") continue;
    if (key == "FIELDS") {
      if (!fields.empty() || args.empty()) fail("a second or empty FIELDS line");
      for (const auto& a : args) fields.push_back(Field{a});
      continue;
    }
    if (key == "SIZE" || key == "TYPE" || key == "COUNT") {
      if (fields.empty() || args.size() != fields.size())
        fail(key + " needs one entry per field (" + std::to_string(fields.size()) + ")");
      for (std::size_t i = 0; i < args.size(); ++i) {
        Field& f = fields[i];
        if (key == "SIZE") {
          f.size = parse_count(args[i], "SIZE");
          if (f.size != 1 && f.size != 2 && f.size != 4 && f.size != 8)
            fail("SIZE " + args[i] + " is not 1, 2, 4 or 8");
        } else if (key == "TYPE") {
          if (args[i].size() != 1 || std::string("FIU").find(args[i][0]) == std::string::npos)
            fail("TYPE " + args[i] + " is not F, I or U");
          f.type = args[i][0];
        } else {
          f.count = parse_count(args[i], "COUNT");
          if (f.count == 0) fail("COUNT 0");
        }
      }
      (key == "SIZE" ? have_size : key == "TYPE" ? have_type : have_count) = true;
      continue;
    }
    if (key == "WIDTH" || key == "HEIGHT" || key == "POINTS") {
      if (args.size() != 1) fail(key + " needs one number");
      (key == "WIDTH" ? width : key == "HEIGHT" ? height : points) = parse_count(args[0], key.c_str());
      have_points |= key == "POINTS";
      continue;
    }
    if (key == "DATA") {
      if (args.size() != 1) fail("DATA needs one word");
      kind = args[0];
      break;
    }
    fail("unexpected header line '" + line + "'");
  }
  if (fields.empty() || !have_size || !have_type || kind.empty())
    fail("not a PCD header (needs FIELDS, SIZE, TYPE and DATA)");
  if (!have_points) points = width * height;
  if (width * height != points)
    fail("WIDTH x HEIGHT (" + std::to_string(width) + " x " + std::to_string(height) + ") is not POINTS (" +
         std::to_string(points) + ")");
  (void)have_count;
  std::size_t point_bytes = 0, values = 0;
  for (Field& f : fields) {
    if (f.type == 'F' && f.size != 4 && f.size != 8) fail("field " + f.name + ": a float must have SIZE 4 or 8");
    f.offset = kind == "ascii" ? values : point_bytes;
    point_bytes += f.size * f.count;
    values += f.count;
  }
  const Field* xyz[3] = {nullptr, nullptr, nullptr};
  for (const Field& f : fields)
    for (int a = 0; a < 3; ++a)
      if (f.name == std::string(1, static_cast<char>('x' + a))) xyz[a] = &f;
  if (!xyz[0] || !xyz[1] || !xyz[2]) fail("no x, y and z fields");

  // ---- body ----
  const std::size_t rest = data.size() - at;
  std::vector<Vec3> pts;
  if (kind == "ascii") {
    if (points > 0 && values > rest / points / 2)
      fail("POINTS x numbers per point is more than the file can hold (truncated?)");
    pts.reserve(points);
    std::vector<double> row(values);
    std::size_t p = 0;
    while (p < points && at < data.size()) {
      std::size_t end = data.find('\n', at);
      if (end == std::string::npos) end = data.size();
      const std::string line = data.substr(at, end - at);
      at = std::min(end + 1, data.size());
      if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
      std::istringstream s(line);
      s.imbue(std::locale::classic());
      std::string t;
      for (std::size_t v = 0; v < values; ++v) {
        if (!(s >> t)) fail("point " + std::to_string(p) + " has fewer than " + std::to_string(values) + " numbers");
        if (!parse_whole(t, row[v])) fail("point " + std::to_string(p) + ": not a number '" + t + "'");  // nan too
      }
      pts.emplace_back(static_cast<float>(row[xyz[0]->offset]), static_cast<float>(row[xyz[1]->offset]),
                       static_cast<float>(row[xyz[2]->offset]));
      ++p;
    }
    if (p < points)
      fail("POINTS says " + std::to_string(points) + ", the file has " + std::to_string(p) + " data lines");
  } else if (kind == "binary") {
    if (points > 0 && rest / points < point_bytes) fail("binary data shorter than POINTS x point size (truncated?)");
    const auto* base = reinterpret_cast<const unsigned char*>(data.data()) + at;
    pts.reserve(points);
    for (std::size_t p = 0; p < points; ++p) {
      const unsigned char* row = base + p * point_bytes;
      pts.emplace_back(static_cast<float>(decode(row + xyz[0]->offset, *xyz[0])),
                       static_cast<float>(decode(row + xyz[1]->offset, *xyz[1])),
                       static_cast<float>(decode(row + xyz[2]->offset, *xyz[2])));
    }
  } else if (kind == "binary_compressed") {
    if (points > 0) {
      std::uint32_t sizes[2] = {0, 0};  // compressed, uncompressed
      if (rest < 8) fail("compressed data missing");
      std::memcpy(sizes, data.data() + at, 8);
      // LZF expands at most about 100-fold: a larger claim is not a real file.
      if (point_bytes > std::numeric_limits<std::uint32_t>::max() / points || sizes[1] != points * point_bytes ||
          rest - 8 < sizes[0] || sizes[1] > 128 * std::size_t{sizes[0]} + 1024)
        fail("compressed data sizes do not match the header (truncated?)");
      std::vector<unsigned char> raw(sizes[1]);
      if (!lzf_decompress(reinterpret_cast<const unsigned char*>(data.data()) + at + 8, sizes[0], raw))
        fail("the compressed data is corrupt");
      // Decompressed, the data is field by field: all points' values of field 0, then of field 1 ...
      pts.reserve(points);
      for (std::size_t p = 0; p < points; ++p) {
        float v[3];
        for (int a = 0; a < 3; ++a) {
          const Field& f = *xyz[a];
          const std::size_t field_start = f.offset * points;  // the fields before it, for every point
          v[a] = static_cast<float>(decode(raw.data() + field_start + p * f.size * f.count, f));
        }
        pts.emplace_back(v[0], v[1], v[2]);
      }
    }
  } else {
    fail("unknown DATA '" + kind + "' (expected ascii, binary or binary_compressed)");
  }
  return pts;
}

}  // namespace detail
}  // namespace trailbvh::io
