#pragma once
// Mesh input through OpenMesh: OBJ, PLY (ASCII and binary), OFF and STL. Link trailbvh::io.
#include <filesystem>

#include "trailbvh/mesh.hpp"

namespace trailbvh::io {

/// Options of load_mesh.
struct LoadOptions {
  /// OpenMesh's readers silently skip a face whose vertex list repeats an index ("f 6 6 7"),
  /// which shifts the index of every later face. By default load_mesh detects that (OBJ, OFF and
  /// PLY) and throws; set this to accept the file without those faces.
  bool allow_dropped_faces = false;
};

/// Reads every face of the file, in file order; a face of n > 3 vertices becomes n - 2 triangles
/// (a fan), numbered consecutively. Unlike reading into an OpenMesh mesh, non-manifold faces and
/// zero-area faces are kept, so triangle indices follow the file.
/// Throws IoError naming the file when it is missing, unreadable, of an unknown format or malformed
/// (a face with fewer than 3 vertices or an index out of range, or faces the reader dropped; see
/// LoadOptions), and InvalidInput for non-finite vertices.
TriangleMesh load_mesh(const std::filesystem::path& path, const LoadOptions& options = {});

}  // namespace trailbvh::io
