#pragma once
// Mesh input through OpenMesh: OBJ, PLY (ASCII and binary), OFF and STL. Link trailbvh::io.
#include <filesystem>

#include "trailbvh/mesh.hpp"

namespace trailbvh::io {

/// Options of load_mesh.
struct LoadOptions {
  // No options yet: every reader keeps every face of the file (the option that allowed OpenMesh's
  // dropped faces went with OpenMesh's OBJ reader).
};

/// Reads every face of the file, in file order; a face of n > 3 vertices becomes n - 2 triangles
/// (a fan), numbered consecutively. Unlike reading into an OpenMesh mesh, non-manifold faces and
/// zero-area faces are kept, so triangle indices follow the file.
/// Throws IoError naming the file when it is missing, unreadable, of an unknown format or malformed
/// (a face with fewer than 3 vertices or an index out of range, a count larger than the file
/// holds, a truncated body), and InvalidInput for non-finite vertices.
TriangleMesh load_mesh(const std::filesystem::path& path, const LoadOptions& options = {});

}  // namespace trailbvh::io
