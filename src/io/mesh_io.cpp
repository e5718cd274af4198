// OpenMesh's readers drive an importer; ours records vertices and faces as they come instead of
// building a half-edge mesh, which would drop non-manifold faces and shift face indices.
#include "trailbvh/io/mesh_io.hpp"

#include <OpenMesh/Core/IO/IOManager.hh>
#include <OpenMesh/Core/IO/MeshIO.hh>
#include <cctype>
#include <fstream>
#include <sstream>

#include "io_detail.hpp"
#include "trailbvh/error.hpp"

namespace trailbvh::io {
namespace {

// Faces an OBJ file declares: lines whose first token is "f".
std::size_t count_obj_faces(const std::filesystem::path& path) {
  std::ifstream in(path);
  std::string line;
  std::size_t n = 0;
  while (std::getline(in, line)) {
    const auto at = line.find_first_not_of(" \t");
    if (at != std::string::npos && line[at] == 'f' && at + 1 < line.size() &&
        (line[at + 1] == ' ' || line[at + 1] == '\t'))
      ++n;
  }
  return n;
}
// OpenMesh's ASCII OFF and PLY readers do not notice a file that ends early: they fill in what is
// missing. Count the data lines against what the header declares.
std::string check_ascii_length(const std::filesystem::path& path, const std::string& ext) {
  std::ifstream in(path);
  std::string line;
  std::size_t declared = 0, data = 0;
  auto blank_or_comment = [](const std::string& l) {
    const auto at = l.find_first_not_of(" \t\r");
    return at == std::string::npos || l[at] == '#';
  };
  if (ext == ".off") {
    std::getline(in, line);  // "OFF" (possibly with the counts on the same line)
    std::istringstream first(line.substr(line.find("OFF") == std::string::npos ? 0 : line.find("OFF") + 3));
    std::size_t nv = 0, nf = 0;
    if (!(first >> nv >> nf)) {
      while (std::getline(in, line) && blank_or_comment(line)) {
      }
      std::istringstream counts(line);
      if (!(counts >> nv >> nf)) return "no vertex and face counts";
    }
    declared = nv + nf;
  } else {
    bool ascii = false;
    while (std::getline(in, line)) {
      std::istringstream words(line);
      std::string w, kind;
      words >> w;
      if (w == "format") ascii = (words >> kind, kind == "ascii");
      if (w == "element") {
        std::size_t n = 0;
        words >> kind >> n;
        declared += n;
      }
      if (w == "end_header") break;
    }
    if (!ascii) return {};
  }
  while (std::getline(in, line)) data += !blank_or_comment(line);
  if (data < declared)
    return "the header declares " + std::to_string(declared) + " data lines, the file has " + std::to_string(data) +
           " (truncated?)";
  return {};
}

}  // namespace

namespace detail {

std::string lower_extension(const std::filesystem::path& p) {
  std::string e = p.extension().string();
  for (char& c : e) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return e;
}

SoupImporter read_with_openmesh(const std::filesystem::path& path) {
  const std::string name = path.string();
  {
    std::ifstream probe(path, std::ios::binary);
    if (!probe) throw IoError("cannot open file '" + name + "'");
  }
  const std::string ext = lower_extension(path);
  if (ext == ".off" || ext == ".ply") {
    const std::string problem = check_ascii_length(path, ext);
    if (!problem.empty()) throw IoError("file '" + name + "' is malformed: " + problem);
  }
  SoupImporter importer;
  OpenMesh::IO::Options options;
  if (!OpenMesh::IO::IOManager().read(name, importer, options))
    throw IoError("file '" + name + "' could not be read (malformed or unsupported)");
  if (!importer.error.empty()) throw IoError("file '" + name + "' is malformed: " + importer.error);
  return importer;
}

}  // namespace detail

TriangleMesh load_mesh(const std::filesystem::path& path, const LoadOptions& load_options) {
  const std::string name = path.string();
  const std::string ext = detail::lower_extension(path);
  if (ext != ".obj" && ext != ".ply" && ext != ".off" && ext != ".stl") {
    if (!std::ifstream(path)) throw IoError("cannot open mesh file '" + name + "'");
    throw IoError("mesh file '" + name + "': unknown format '" + path.extension().string() +
                  "' (expected .obj, .ply, .off or .stl)");
  }
  detail::SoupImporter importer = detail::read_with_openmesh(path);
  const std::size_t declared = ext == ".obj"                      ? count_obj_faces(path)
                               : (ext == ".ply" || ext == ".off") ? importer.declared_faces
                                                                  : importer.faces;
  if (declared > importer.faces && !load_options.allow_dropped_faces) {
    throw IoError("mesh file '" + name + "': " + std::to_string(declared - importer.faces) + " of " +
                  std::to_string(declared) +
                  " faces repeat a vertex index and were dropped by the reader, which would shift "
                  "the triangle indices (see LoadOptions::allow_dropped_faces)");
  }
  try {
    importer.mesh.validate();
  } catch (const InvalidInput& e) {
    throw InvalidInput("mesh file '" + name + "': " + e.what());
  }
  return std::move(importer.mesh);
}

}  // namespace trailbvh::io
