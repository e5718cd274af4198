// Our own OBJ and OFF readers. OBJ: OpenMesh's asserts (aborts the program) on malformed face lines and drops
// faces that repeat a vertex; OBJ geometry is two kinds of lines, so we read it ourselves: every
// face is kept, in file order, polygons as fans; everything but `v` and `f` is ignored.
#include <fstream>
#include <string>
#include <string_view>

#include "io_detail.hpp"
#include "text.hpp"
#include "trailbvh/error.hpp"

namespace trailbvh::io::detail {
namespace {

bool space(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\f' || c == '\v'; }

// The next whitespace-separated token of `line` from `at`, or an empty view.
std::string_view token(std::string_view line, std::size_t& at) {
  while (at < line.size() && space(line[at])) ++at;
  const std::size_t begin = at;
  while (at < line.size() && !space(line[at])) ++at;
  return line.substr(begin, at - begin);
}

}  // namespace

TriangleMesh read_obj(const std::filesystem::path& path) {
  const std::string name = path.string();
  std::ifstream in(path, std::ios::binary);
  if (!in) throw IoError("cannot open file '" + name + "'");
  TriangleMesh mesh;
  std::string line;
  std::size_t lineno = 0;
  struct Face {
    std::size_t line;
    std::size_t first, count;  // into `indices`
  };
  std::vector<Face> faces;
  std::vector<std::int64_t> indices;  // 0-based, resolved; checked once all vertices are known
  auto fail = [&](const std::string& what) {
    throw IoError("OBJ file '" + name + "', line " + std::to_string(lineno) + ": " + what);
  };
  while (std::getline(in, line)) {
    ++lineno;
    const std::size_t hash = line.find('#');
    const std::string_view l = std::string_view(line).substr(0, hash);
    std::size_t at = 0;
    const std::string_view key = token(l, at);
    if (key == "v") {
      float v[3];
      for (float& c : v) {
        if (!parse_whole(token(l, at), c)) fail("a vertex needs three numbers, got '" + std::string(l) + "'");
      }
      mesh.vertices.emplace_back(v[0], v[1], v[2]);
    } else if (key == "f") {
      const std::size_t first = indices.size();
      for (std::string_view t = token(l, at); !t.empty(); t = token(l, at)) {
        const std::string_view idx = t.substr(0, t.find('/'));  // v, v/vt, v//vn, v/vt/vn
        std::int64_t i = 0;
        if (!parse_whole(idx, i) || i == 0) fail("bad vertex reference '" + std::string(t) + "'");
        // 1-based; negative counts back from the last vertex read so far.
        indices.push_back(i > 0 ? i - 1 : static_cast<std::int64_t>(mesh.vertices.size()) + i);
      }
      if (indices.size() - first < 3) fail("a face needs at least three vertices");
      faces.push_back(Face{lineno, first, indices.size() - first});
    }
  }
  for (const Face& f : faces) {
    for (std::size_t k = 0; k < f.count; ++k) {
      const std::int64_t i = indices[f.first + k];
      if (i < 0 || static_cast<std::size_t>(i) >= mesh.vertices.size()) {
        lineno = f.line;
        fail("a face refers to vertex " + std::to_string(i + 1) + " but the file has " +
             std::to_string(mesh.vertices.size()) + " vertices");
      }
    }
    const auto v = [&](std::size_t k) { return static_cast<std::uint32_t>(indices[f.first + k]); };
    for (std::size_t k = 1; k + 1 < f.count; ++k) mesh.triangles.push_back({v(0), v(k), v(k + 1)});
  }
  return mesh;
}

}  // namespace trailbvh::io::detail

namespace trailbvh::io::detail {

// Our own OFF reader, line by line: OpenMesh's reserves what the header claims and loops over
// as many vertices as it says, past the end of the file. Here every count is bounded by the lines
// the file has. Header "OFF" (also "COFF", "NOFF", "CNOFF", "STOFF": the extra numbers of a vertex
// or face line are ignored), counts on the same line or the next; comments (#) and blank lines
// skipped.
TriangleMesh read_off(const std::filesystem::path& path) {
  const std::string name = path.string();
  std::ifstream in(path, std::ios::binary);
  if (!in) throw IoError("cannot open file '" + name + "'");
  std::string line;
  std::size_t lineno = 0;
  auto fail = [&](const std::string& what) {
    throw IoError("OFF file '" + name + "', line " + std::to_string(lineno) + ": " + what);
  };
  // The next line holding data (comments cut, blank lines skipped); false at the end.
  auto next = [&](std::string_view& l) {
    while (std::getline(in, line)) {
      ++lineno;
      l = std::string_view(line).substr(0, line.find('#'));
      std::size_t at = 0;
      if (!token(l, at).empty()) return true;
    }
    return false;
  };
  auto number = [&](std::string_view t, auto& v, const char* what) {
    if (!parse_whole(t, v)) fail(std::string("expected ") + what + ", got '" + std::string(t) + "'");
  };
  std::string_view l;
  if (!next(l)) fail("empty file");
  std::size_t at = 0;
  const std::string_view key = token(l, at);
  if (key != "OFF" && key != "COFF" && key != "NOFF" && key != "CNOFF" && key != "NCOFF" && key != "STOFF" &&
      key != "STCOFF")
    fail("not an OFF header ('" + std::string(key) + "'; binary, 4D and nD OFF are not supported)");
  std::string_view t = token(l, at);
  if (t == "BINARY") fail("binary OFF is not supported");
  if (t.empty()) {
    if (!next(l)) fail("no vertex and face counts");
    at = 0;
    t = token(l, at);
  }
  std::uint64_t nv = 0, nf = 0;
  number(t, nv, "the vertex count");
  number(token(l, at), nf, "the face count");
  TriangleMesh mesh;
  for (std::uint64_t i = 0; i < nv; ++i) {
    if (!next(l)) fail("the file ends after " + std::to_string(i) + " of " + std::to_string(nv) + " vertices");
    at = 0;
    float v[3];
    for (float& c : v) number(token(l, at), c, "a vertex coordinate");
    mesh.vertices.emplace_back(v[0], v[1], v[2]);
  }
  std::vector<std::uint32_t> poly;
  for (std::uint64_t f = 0; f < nf; ++f) {
    if (!next(l)) fail("the file ends after " + std::to_string(f) + " of " + std::to_string(nf) + " faces");
    at = 0;
    std::uint64_t n = 0;
    number(token(l, at), n, "a face's corner count");
    if (n < 3) fail("a face needs at least three vertices (got " + std::to_string(n) + ")");
    poly.clear();
    for (std::uint64_t k = 0; k < n; ++k) {
      const std::string_view it = token(l, at);
      if (it.empty()) fail("a face claims " + std::to_string(n) + " corners but lists " + std::to_string(k));
      std::uint64_t i = 0;
      number(it, i, "a vertex index");
      if (i >= mesh.vertices.size())
        fail("a face refers to vertex " + std::to_string(i) + " but the file has " +
             std::to_string(mesh.vertices.size()) + " vertices");
      poly.push_back(static_cast<std::uint32_t>(i));
    }
    for (std::size_t k = 1; k + 1 < poly.size(); ++k) mesh.triangles.push_back({poly[0], poly[k], poly[k + 1]});
  }
  return mesh;
}

}  // namespace trailbvh::io::detail
