// Our own PLY reader (ASCII, binary little- and big-endian). OpenMesh's PLY reader crashes on
// malformed headers (a corrupted `element` keyword, a bad `format` line) and reserves whatever a
// header claims; PLY is short and well specified, so we parse it ourselves and bound every
// count by the bytes the file has.
#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <limits>
#include <optional>
#include <sstream>

#include "io_detail.hpp"
#include "text.hpp"
#include "trailbvh/error.hpp"

namespace trailbvh::io::detail {
namespace {

enum class Type { i8, u8, i16, u16, i32, u32, f32, f64 };

std::optional<Type> parse_type(const std::string& s) {
  if (s == "char" || s == "int8") return Type::i8;
  if (s == "uchar" || s == "uint8") return Type::u8;
  if (s == "short" || s == "int16") return Type::i16;
  if (s == "ushort" || s == "uint16") return Type::u16;
  if (s == "int" || s == "int32") return Type::i32;
  if (s == "uint" || s == "uint32") return Type::u32;
  if (s == "float" || s == "float32") return Type::f32;
  if (s == "double" || s == "float64") return Type::f64;
  return std::nullopt;
}

std::size_t size_of(Type t) {
  switch (t) {
    case Type::i8:
    case Type::u8:
      return 1;
    case Type::i16:
    case Type::u16:
      return 2;
    case Type::i32:
    case Type::u32:
    case Type::f32:
      return 4;
    case Type::f64:
      return 8;
  }
  return 1;
}

bool is_integer(Type t) { return t != Type::f32 && t != Type::f64; }

struct Property {
  std::string name;
  Type type = Type::f32;
  bool list = false;
  Type count_type = Type::u8;  // lists only
};

struct Element {
  std::string name;
  std::uint64_t count = 0;
  std::vector<Property> properties;
};

enum class Format { ascii, little, big };

// The body, read as a stream of values; every read checks the bytes left.
class Body {
 public:
  Body(const std::string& data, std::size_t at, Format f, const std::string& file)
      : d_(data), at_(at), f_(f), file_(file) {}

  double value(Type t) {
    if (f_ == Format::ascii) return ascii_value(t);
    const std::size_t n = size_of(t);
    if (d_.size() - at_ < n) fail("the data ends early (truncated?)");
    unsigned char b[8];
    std::memcpy(b, d_.data() + at_, n);
    at_ += n;
    if ((f_ == Format::big) == (std::endian::native == std::endian::little)) std::reverse(b, b + n);
    switch (t) {
      case Type::i8:
        return static_cast<std::int8_t>(b[0]);
      case Type::u8:
        return b[0];
      case Type::i16:
        return load<std::int16_t>(b);
      case Type::u16:
        return load<std::uint16_t>(b);
      case Type::i32:
        return load<std::int32_t>(b);
      case Type::u32:
        return load<std::uint32_t>(b);
      case Type::f32:
        return load<float>(b);
      case Type::f64:
        return load<double>(b);
    }
    return 0;
  }
  /// Bytes (binary) or characters (ASCII) not yet read.
  [[nodiscard]] std::size_t left() const { return d_.size() - at_; }
  [[noreturn]] void fail(const std::string& what) const {
    throw IoError("PLY file '" + file_ + "' is malformed: " + what);
  }

 private:
  template <class T>
  static double load(const unsigned char* b) {
    T v;
    std::memcpy(&v, b, sizeof(T));
    return static_cast<double>(v);
  }
  double ascii_value(Type t) {
    while (at_ < d_.size() && std::isspace(static_cast<unsigned char>(d_[at_]))) ++at_;
    if (at_ == d_.size()) fail("the data ends early (truncated?)");
    std::size_t end = at_;
    while (end < d_.size() && !std::isspace(static_cast<unsigned char>(d_[end]))) ++end;
    const std::string token = d_.substr(at_, end - at_);
    at_ = end;
    double v = 0;
    if (is_integer(t)) {
      long long i = 0;
      if (!parse_whole(token, i)) fail("not an integer '" + token + "'");
      v = static_cast<double>(i);
    } else {
      std::istringstream s(token);
      s.imbue(std::locale::classic());
      if (!(s >> v) || !s.eof()) {
        // istringstream rejects "nan" and "inf": keep them (the mesh check names such a vertex).
        if (token == "nan" || token == "NaN") return std::numeric_limits<double>::quiet_NaN();
        if (token == "inf" || token == "-inf")
          return token[0] == '-' ? -std::numeric_limits<double>::infinity() : std::numeric_limits<double>::infinity();
        fail("not a number '" + token + "'");
      }
    }
    return v;
  }

  const std::string& d_;
  std::size_t at_;
  Format f_;
  const std::string& file_;
};

}  // namespace

PlyData read_ply(const std::filesystem::path& path, bool with_faces) {
  const std::string name = path.string();
  const std::string data = read_whole_file(path, "file");
  auto fail = [&](const std::string& what) -> void { throw IoError("PLY file '" + name + "' is malformed: " + what); };

  // ---- header: lines up to end_header ----
  std::size_t at = 0;
  auto next_line = [&](std::string& line) {
    if (at >= data.size()) return false;
    std::size_t end = data.find('\n', at);
    if (end == std::string::npos) end = data.size();
    line = data.substr(at, end - at);
    if (!line.empty() && line.back() == '\r') line.pop_back();
    at = end + 1;
    return true;
  };
  std::string line;
  if (!next_line(line) || line != "ply") fail("the first line is not 'ply'");
  std::optional<Format> format;
  std::vector<Element> elements;
  bool ended = false;
  while (next_line(line)) {
    std::istringstream words(line);
    std::string key;
    words >> key;
    if (key.empty() || key == "comment" || key == "obj_info") continue;
    if (key == "end_header") {
      ended = true;
      break;
    }
    if (key == "format") {
      std::string kind, version;
      words >> kind >> version;
      if (version != "1.0") fail("unsupported format version '" + version + "' (expected 1.0)");
      if (kind == "ascii")
        format = Format::ascii;
      else if (kind == "binary_little_endian")
        format = Format::little;
      else if (kind == "binary_big_endian")
        format = Format::big;
      else
        fail("unknown format '" + kind + "'");
    } else if (key == "element") {
      Element e;
      std::string count;
      if (!(words >> e.name >> count)) fail("element line '" + line + "' needs a name and a count");
      if (!parse_whole(count, e.count)) fail("element '" + e.name + "' has a bad count '" + count + "'");
      elements.push_back(std::move(e));
    } else if (key == "property") {
      if (elements.empty()) fail("a property before any element");
      Property p;
      std::string type;
      words >> type;
      if (type == "list") {
        std::string ct, it;
        words >> ct >> it >> p.name;
        const auto c = parse_type(ct), i = parse_type(it);
        if (!c || !i || !is_integer(*c)) fail("bad list property '" + line + "'");
        p.list = true;
        p.count_type = *c;
        p.type = *i;
      } else {
        const auto t = parse_type(type);
        if (!t) fail("unknown property type '" + type + "'");
        p.type = *t;
        words >> p.name;
      }
      if (p.name.empty()) fail("property line '" + line + "' has no name");
      elements.back().properties.push_back(std::move(p));
    } else {
      fail("unexpected header line '" + line + "'");
    }
  }
  if (!ended) fail("no end_header line");
  if (!format) fail("no format line");

  // ---- what we read: vertex x, y, z; face vertex_indices ----
  PlyData out;
  const Element* vertex = nullptr;
  for (const auto& e : elements) {
    if (e.name == "vertex") vertex = &e;
    if (e.name == "face") out.declared_faces = e.count;
  }
  if (!vertex) fail("no vertex element");
  int axis_of[3] = {-1, -1, -1};
  for (std::size_t i = 0; i < vertex->properties.size(); ++i) {
    const Property& p = vertex->properties[i];
    for (int a = 0; a < 3; ++a)
      if (p.name == std::string(1, static_cast<char>('x' + a))) {
        if (p.list) fail("vertex property '" + p.name + "' is a list");
        axis_of[a] = static_cast<int>(i);
      }
  }
  if (axis_of[0] < 0 || axis_of[1] < 0 || axis_of[2] < 0) fail("the vertex element lacks x, y or z");

  // Counts are bounded by the data there is: every element takes at least one byte per
  // property (binary), or one character per property and a separator (ASCII). A header that
  // announces more fails here, before anything is allocated.
  const std::size_t body = data.size() - std::min(at, data.size());
  for (const auto& e : elements) {
    std::uint64_t min_bytes = 0;
    for (const auto& p : e.properties) min_bytes += p.list ? size_of(p.count_type) : size_of(p.type);
    if (*format == Format::ascii) min_bytes = 2 * e.properties.size();
    if (e.count > 0 && min_bytes == 0) fail("element '" + e.name + "' has no properties");
    if (e.count > body / std::max<std::uint64_t>(min_bytes, 1))
      fail("element '" + e.name + "' announces " + std::to_string(e.count) + " entries, more than the file's " +
           std::to_string(body) + " bytes of data can hold (truncated?)");
  }
  if (vertex->count > std::numeric_limits<std::uint32_t>::max()) fail("more than 2^32 - 1 vertices");

  Body in(data, at, *format, name);
  out.vertices.reserve(static_cast<std::size_t>(vertex->count));
  std::vector<double> values;
  std::vector<std::uint32_t> poly;
  for (const auto& e : elements) {
    const bool is_vertex = &e == vertex, is_face = e.name == "face" && with_faces;
    for (std::uint64_t n = 0; n < e.count; ++n) {
      Vec3 v = Vec3::Zero();
      for (std::size_t pi = 0; pi < e.properties.size(); ++pi) {
        const Property& p = e.properties[pi];
        if (!p.list) {
          const double x = in.value(p.type);
          if (is_vertex)
            for (int a = 0; a < 3; ++a)
              if (axis_of[a] == static_cast<int>(pi)) v[a] = static_cast<float>(x);
          continue;
        }
        const double len = in.value(p.count_type);
        if (!(len >= 0) || len > static_cast<double>(in.left()))
          in.fail(e.name + " " + std::to_string(n) + " has a list of " + std::to_string(len) +
                  " entries, more than the file holds");
        const auto count = static_cast<std::size_t>(len);
        const bool indices = is_face && (p.name == "vertex_indices" || p.name == "vertex_index");
        if (indices) poly.clear();
        for (std::size_t k = 0; k < count; ++k) {
          const double x = in.value(p.type);
          if (!indices) continue;
          if (!is_integer(p.type) || !(x >= 0) || x >= static_cast<double>(vertex->count))
            in.fail("face " + std::to_string(n) + " refers to vertex " + std::to_string(x) + " of " +
                    std::to_string(vertex->count));
          poly.push_back(static_cast<std::uint32_t>(x));
        }
        if (indices) {
          if (poly.size() < 3)
            in.fail("face " + std::to_string(n) + " has " + std::to_string(poly.size()) + " vertices");
          for (std::size_t k = 1; k + 1 < poly.size(); ++k) out.triangles.push_back({poly[0], poly[k], poly[k + 1]});
          ++out.faces;
        }
      }
      if (is_vertex) out.vertices.push_back(v);
    }
  }
  if (with_faces && out.faces != out.declared_faces && out.declared_faces > 0)
    fail("the face element has no vertex_indices list");
  return out;
}

}  // namespace trailbvh::io::detail
