// OpenMesh's readers drive an importer; ours records vertices and faces as they come instead of
// building a half-edge mesh, which would drop non-manifold faces and shift face indices.
#include "trailbvh/io/mesh_io.hpp"

#include <OpenMesh/Core/IO/IOManager.hh>
#include <OpenMesh/Core/IO/MeshIO.hh>
#include <OpenMesh/Core/System/omstream.hh>
#include <cctype>
#include <cstring>
#include <fstream>
#include <sstream>

#include "io_detail.hpp"
#include "trailbvh/error.hpp"

namespace trailbvh::io {
namespace {

// A binary STL says how many triangles it holds in bytes 80..83; each takes 50 bytes. OpenMesh
// reads whatever that count says. An ASCII STL starts with "solid" (some binary ones do too, so
// the size decides first).
std::string check_stl(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  char head[84] = {};
  in.read(head, sizeof(head));
  const auto got = static_cast<std::size_t>(in.gcount());
  const auto size = static_cast<std::uint64_t>(std::filesystem::file_size(path));
  std::uint32_t n = 0;
  if (got == sizeof(head)) std::memcpy(&n, head + 80, 4);  // little-endian, as the format says
  if (got == sizeof(head) && 84 + 50 * std::uint64_t{n} == size) return {};
  if (got >= 5 && std::string(head, 5) == "solid") return {};
  if (got < sizeof(head)) return "shorter than a binary STL header (84 bytes) and not ASCII";
  return "a binary STL header announcing " + std::to_string(n) + " triangles (" +
         std::to_string(84 + 50 * std::uint64_t{n}) + " bytes) in a file of " + std::to_string(size) +
         " bytes (truncated?)";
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
  if (ext != ".stl") throw IoError("file '" + name + "': only STL files are read through OpenMesh");
  const std::string problem = check_stl(path);
  if (!problem.empty()) throw IoError("file '" + name + "' is malformed: " + problem);
  // OpenMesh prints its own complaints ("Unexpected end of file") to stderr; we report every
  // problem ourselves, in one IoError naming the file.
  omerr().disable();
  omlog().disable();
  omout().disable();
  SoupImporter importer;
  OpenMesh::IO::Options options;
  if (!OpenMesh::IO::IOManager().read(name, importer, options))
    throw IoError("file '" + name + "' could not be read (malformed or unsupported)");
  if (!importer.error.empty()) throw IoError("file '" + name + "' is malformed: " + importer.error);
  return importer;
}

}  // namespace detail

TriangleMesh load_mesh(const std::filesystem::path& path, const LoadOptions& /*options*/) {
  const std::string name = path.string();
  const std::string ext = detail::lower_extension(path);
  if (ext != ".obj" && ext != ".ply" && ext != ".off" && ext != ".stl") {
    if (!std::ifstream(path)) throw IoError("cannot open mesh file '" + name + "'");
    throw IoError("mesh file '" + name + "': unknown format '" + path.extension().string() +
                  "' (expected .obj, .ply, .off or .stl)");
  }
  TriangleMesh mesh;
  if (ext == ".ply") {
    detail::PlyData ply = detail::read_ply(path, true);
    mesh.vertices = std::move(ply.vertices);
    mesh.triangles = std::move(ply.triangles);
  } else if (ext == ".obj") {
    mesh = detail::read_obj(path);
  } else if (ext == ".off") {
    mesh = detail::read_off(path);
  } else {
    mesh = std::move(detail::read_with_openmesh(path).mesh);
  }
  try {
    mesh.validate();
  } catch (const InvalidInput& e) {
    throw InvalidInput("mesh file '" + name + "': " + e.what());
  }
  return mesh;
}

}  // namespace trailbvh::io
