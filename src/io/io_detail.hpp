#pragma once
// An OpenMesh importer that records vertices and faces as the reader reports them, instead of
// building a half-edge mesh (which drops non-manifold faces and shifts face indices).
#include <OpenMesh/Core/IO/importer/BaseImporter.hh>
#include <filesystem>
#include <string>

#include "trailbvh/mesh.hpp"

namespace trailbvh::io::detail {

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
        note("face " + std::to_string(face) + " refers to vertex " + std::to_string(h.idx()) + " of " +
             std::to_string(mesh.vertices.size()));
        return FaceHandle(static_cast<int>(face));
      }
    }
    for (std::size_t k = 1; k + 1 < v.size(); ++k)
      mesh.triangles.push_back({static_cast<std::uint32_t>(v[0].idx()), static_cast<std::uint32_t>(v[k].idx()),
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
    // Only STL comes through OpenMesh, after read_with_openmesh checked a binary STL's triangle
    // count against the file's length.
    mesh.vertices.reserve(nv);
    mesh.triangles.reserve(nf);
  }
  size_t n_vertices() const override { return mesh.vertices.size(); }
  size_t n_faces() const override { return faces; }
  size_t n_edges() const override { return 0; }

 private:
  void note(const std::string& what) {
    if (error.empty()) error = what;
  }
};

/// What read_ply finds: vertices, and (when asked) the faces' triangles, polygons as fans.
struct PlyData {
  std::vector<Vec3> vertices;
  std::vector<std::array<std::uint32_t, 3>> triangles;
  std::size_t faces = 0;           // faces read
  std::size_t declared_faces = 0;  // the header's face count
};

/// Reads a PLY file (ASCII or binary, either byte order) with our own parser: a malformed header,
/// a count larger than the file can hold, a bad index or a truncated body throws IoError naming
/// the file. Faces are read only when `with_faces`.
PlyData read_ply(const std::filesystem::path& path, bool with_faces);

/// Reads an OBJ file's `v` and `f` lines with our own parser (every face kept, in file order,
/// polygons as fans; negative indices count back). Throws IoError naming the file and line.
TriangleMesh read_obj(const std::filesystem::path& path);

/// Reads an ASCII OFF file with our own parser, every count bounded by the lines the file has.
TriangleMesh read_off(const std::filesystem::path& path);

/// The extension of p in lower case, with its dot ("" when none).
std::string lower_extension(const std::filesystem::path& p);

/// Checks the file can be opened, then reads it with OpenMesh into an importer. Throws IoError
/// naming the file for a missing, unreadable, truncated (ASCII OFF/PLY) or malformed file.
SoupImporter read_with_openmesh(const std::filesystem::path& path);

}  // namespace trailbvh::io::detail
