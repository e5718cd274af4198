// OpenMesh's readers drive an importer; ours records vertices and faces as they come instead of
// building a half-edge mesh, which would drop non-manifold faces and shift face indices.
#include "trailbvh/io/mesh_io.hpp"

#include <OpenMesh/Core/IO/IOManager.hh>
#include <OpenMesh/Core/IO/MeshIO.hh>
#include <OpenMesh/Core/IO/importer/BaseImporter.hh>
#include <cctype>
#include <fstream>
#include <sstream>

#include "trailbvh/error.hpp"

namespace trailbvh::io {
namespace {

using namespace OpenMesh;

class SoupImporter final : public OpenMesh::IO::BaseImporter {
 public:
  TriangleMesh mesh;
  std::string error;  // first problem seen, if any
  std::size_t faces = 0;

  VertexHandle add_vertex(const Vec3f& p) override {
    mesh.vertices.emplace_back(p[0], p[1], p[2]);
    return VertexHandle(static_cast<int>(mesh.vertices.size() - 1));
  }
  VertexHandle add_vertex(const Vec3d& p) override {
    return add_vertex(Vec3f(static_cast<float>(p[0]), static_cast<float>(p[1]), static_cast<float>(p[2])));
  }
  VertexHandle add_vertex() override { return add_vertex(Vec3f(0, 0, 0)); }
  HalfedgeHandle add_edge(VertexHandle, VertexHandle) override { return HalfedgeHandle(); }
  FaceHandle add_face(const VHandles& v) override {
    const std::size_t face = faces++;
    if (v.size() < 3) {
      note("face " + std::to_string(face) + " has " + std::to_string(v.size()) + " vertices");
      return FaceHandle(static_cast<int>(face));
    }
    for (const auto& h : v) {
      if (!h.is_valid() || static_cast<std::size_t>(h.idx()) >= mesh.vertices.size()) {
        note("face " + std::to_string(face) + " refers to vertex " + std::to_string(h.idx()) +
             " of " + std::to_string(mesh.vertices.size()));
        return FaceHandle(static_cast<int>(face));
      }
    }
    for (std::size_t k = 1; k + 1 < v.size(); ++k)
      mesh.triangles.push_back({static_cast<std::uint32_t>(v[0].idx()),
                                static_cast<std::uint32_t>(v[k].idx()),
                                static_cast<std::uint32_t>(v[k + 1].idx())});
    return FaceHandle(static_cast<int>(face));
  }
  FaceHandle add_face(HalfedgeHandle) override { return FaceHandle(); }
  // Attributes trailbvh does not use.
  void add_face_texcoords(FaceHandle, VertexHandle, const std::vector<Vec2f>&) override {}
  void add_face_texcoords(FaceHandle, VertexHandle, const std::vector<Vec3f>&) override {}
  void set_face_texindex(FaceHandle, int) override {}
  void set_point(VertexHandle h, const Vec3f& p) override {
    if (h.is_valid() && static_cast<std::size_t>(h.idx()) < mesh.vertices.size())
      mesh.vertices[static_cast<std::size_t>(h.idx())] = trailbvh::Vec3(p[0], p[1], p[2]);
  }
  void set_halfedge(VertexHandle, HalfedgeHandle) override {}
  void set_normal(VertexHandle, const Vec3f&) override {}
  void set_normal(VertexHandle, const Vec3d&) override {}
  void set_color(VertexHandle, const Vec3uc&) override {}
  void set_color(VertexHandle, const Vec4uc&) override {}
  void set_color(VertexHandle, const Vec3f&) override {}
  void set_color(VertexHandle, const Vec4f&) override {}
  void set_texcoord(VertexHandle, const Vec2f&) override {}
  void set_status(VertexHandle, const OpenMesh::Attributes::StatusInfo&) override {}
  void set_next(HalfedgeHandle, HalfedgeHandle) override {}
  void set_face(HalfedgeHandle, FaceHandle) override {}
  void request_face_texcoords2D() override {}
  void set_texcoord(HalfedgeHandle, const Vec2f&) override {}
  void set_texcoord(VertexHandle, const Vec3f&) override {}
  void set_texcoord(HalfedgeHandle, const Vec3f&) override {}
  void set_status(HalfedgeHandle, const OpenMesh::Attributes::StatusInfo&) override {}
  void set_color(EdgeHandle, const Vec3uc&) override {}
  void set_color(EdgeHandle, const Vec4uc&) override {}
  void set_color(EdgeHandle, const Vec3f&) override {}
  void set_color(EdgeHandle, const Vec4f&) override {}
  void set_status(EdgeHandle, const OpenMesh::Attributes::StatusInfo&) override {}
  void set_normal(FaceHandle, const Vec3f&) override {}
  void set_normal(FaceHandle, const Vec3d&) override {}
  void set_color(FaceHandle, const Vec3uc&) override {}
  void set_color(FaceHandle, const Vec4uc&) override {}
  void set_color(FaceHandle, const Vec3f&) override {}
  void set_color(FaceHandle, const Vec4f&) override {}
  void set_status(FaceHandle, const OpenMesh::Attributes::StatusInfo&) override {}
  void add_texture_information(int, std::string) override {}
  void reserve(unsigned int nv, unsigned int, unsigned int nf) override {
    mesh.vertices.reserve(nv);
    mesh.triangles.reserve(nf);
    declared_faces = nf;
  }
  std::size_t declared_faces = 0;  // the face count of a PLY or OFF header
  size_t n_vertices() const override { return mesh.vertices.size(); }
  size_t n_faces() const override { return faces; }
  size_t n_edges() const override { return 0; }

 private:
  void note(const std::string& what) {
    if (error.empty()) error = what;
  }
};

}  // namespace

namespace {
std::string lower_extension(const std::filesystem::path& p) {
  std::string e = p.extension().string();
  for (char& c : e) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return e;
}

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
    return "the header declares " + std::to_string(declared) + " data lines, the file has " +
           std::to_string(data) + " (truncated?)";
  return {};
}

}  // namespace

TriangleMesh load_mesh(const std::filesystem::path& path, const LoadOptions& load_options) {
  const std::string name = path.string();
  {
    std::ifstream probe(path, std::ios::binary);
    if (!probe) throw IoError("cannot open mesh file '" + name + "'");
  }
  const std::string ext = lower_extension(path);
  if (ext != ".obj" && ext != ".ply" && ext != ".off" && ext != ".stl") {
    throw IoError("mesh file '" + name + "': unknown format '" + path.extension().string() +
                  "' (expected .obj, .ply, .off or .stl)");
  }
  if (ext == ".off" || ext == ".ply") {
    const std::string problem = check_ascii_length(path, ext);
    if (!problem.empty()) throw IoError("mesh file '" + name + "' is malformed: " + problem);
  }
  SoupImporter importer;
  OpenMesh::IO::Options options;
  if (!OpenMesh::IO::IOManager().read(name, importer, options))
    throw IoError("mesh file '" + name + "' could not be read (malformed or unsupported)");
  if (!importer.error.empty())
    throw IoError("mesh file '" + name + "' is malformed: " + importer.error);
  const std::size_t declared = ext == ".obj" ? count_obj_faces(path)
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
