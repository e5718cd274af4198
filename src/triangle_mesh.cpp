// TriangleMesh's own code, apart from the queries in mesh.cpp: the file readers need it (and the
// fuzz build, which compiles the readers and not the queries).
#include <sstream>
#include <string>

#include "trailbvh/error.hpp"
#include "trailbvh/mesh.hpp"

namespace trailbvh {

void TriangleMesh::validate() const {
  for (std::size_t i = 0; i < vertices.size(); ++i) {
    if (!vertices[i].allFinite()) {
      std::ostringstream s;
      s << "mesh vertex " << i << " is not finite (" << vertices[i].x() << ", " << vertices[i].y() << ", "
        << vertices[i].z() << ")";
      throw InvalidInput(s.str());
    }
  }
  for (std::size_t t = 0; t < triangles.size(); ++t) {
    for (std::uint32_t idx : triangles[t]) {
      if (idx >= vertices.size()) {
        throw InvalidInput("mesh triangle " + std::to_string(t) + " refers to vertex " + std::to_string(idx) +
                           " but the mesh has " + std::to_string(vertices.size()) + " vertices");
      }
    }
  }
}

}  // namespace trailbvh
