// Mesh input: every face of the file, in file order, for OBJ, PLY, OFF and STL; clear errors.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "trailbvh/error.hpp"
#include "trailbvh/io/mesh_io.hpp"
#include "trailbvh/io/point_io.hpp"

using namespace trailbvh;
namespace fs = std::filesystem;

namespace {

fs::path write_file(const std::string& name, const std::string& text) {
  const fs::path dir = fs::temp_directory_path() / "trailbvh_io_tests";
  fs::create_directories(dir);
  const fs::path p = dir / name;
  std::ofstream(p, std::ios::binary) << text;
  return p;
}

// Three triangles sharing the edge (0, 1) — a non-manifold "complex edge" that an OpenMesh
// half-edge mesh would drop — then a quad, and a zero-area triangle (collinear vertices).
const char* kObj =
    "# test\n"
    "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 -1 0\nv 0 0 1\nv 2 0 0\nv 3 0 0\nv 3 1 0\nv 2 1 0\n"
    "f 1 2 3\nf 1 2 4\nf 1 2 5\n"
    "f 6 7 8 9\n"
    "f 6 7 1\n";

void expect_obj_content(const TriangleMesh& m) {
  ASSERT_EQ(m.vertices.size(), 9u);
  ASSERT_EQ(m.triangles.size(), 6u);  // 3 + 2 (quad fan) + 1 of zero area
  EXPECT_EQ(m.triangles[0], (std::array<std::uint32_t, 3>{0, 1, 2}));
  EXPECT_EQ(m.triangles[1], (std::array<std::uint32_t, 3>{0, 1, 3}));
  EXPECT_EQ(m.triangles[2], (std::array<std::uint32_t, 3>{0, 1, 4}));
  EXPECT_EQ(m.triangles[3], (std::array<std::uint32_t, 3>{5, 6, 7}));
  EXPECT_EQ(m.triangles[4], (std::array<std::uint32_t, 3>{5, 7, 8}));
  EXPECT_EQ(m.triangles[5], (std::array<std::uint32_t, 3>{5, 6, 0}));
  EXPECT_EQ(m.vertices[7], Vec3(3, 1, 0));
}

}  // namespace

TEST(MeshIo, ObjKeepsEveryFaceInFileOrder) { expect_obj_content(io::load_mesh(write_file("soup.obj", kObj))); }

TEST(MeshIo, OffKeepsEveryFaceInFileOrder) {
  const std::string off =
      "OFF\n9 5 0\n0 0 0\n1 0 0\n0 1 0\n0 -1 0\n0 0 1\n2 0 0\n3 0 0\n3 1 0\n2 1 0\n"
      "3 0 1 2\n3 0 1 3\n3 0 1 4\n4 5 6 7 8\n3 5 6 0\n";
  expect_obj_content(io::load_mesh(write_file("soup.off", off)));
}

TEST(MeshIo, PlyKeepsEveryFaceInFileOrder) {
  const std::string ply =
      "ply\nformat ascii 1.0\nelement vertex 9\nproperty float x\nproperty float y\nproperty float z\n"
      "element face 5\nproperty list uchar int vertex_indices\nend_header\n"
      "0 0 0\n1 0 0\n0 1 0\n0 -1 0\n0 0 1\n2 0 0\n3 0 0\n3 1 0\n2 1 0\n"
      "3 0 1 2\n3 0 1 3\n3 0 1 4\n4 5 6 7 8\n3 5 6 0\n";
  expect_obj_content(io::load_mesh(write_file("soup.ply", ply)));
}

TEST(MeshIo, StlReadsTriangles) {
  const std::string stl =
      "solid t\n"
      "facet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\n"
      "facet normal 0 0 1\nouter loop\nvertex 1 0 0\nvertex 1 1 0\nvertex 0 1 0\nendloop\nendfacet\n"
      "facet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 0 1\nendloop\nendfacet\n"
      "endsolid t\n";
  const TriangleMesh m = io::load_mesh(write_file("two.stl", stl));
  ASSERT_EQ(m.triangles.size(), 3u);
  // Face order is the file's: the second facet's vertices, as read back.
  EXPECT_EQ(m.vertices[m.triangles[1][1]], Vec3(1, 1, 0));
  EXPECT_EQ(m.vertices[m.triangles[2][2]], Vec3(0, 0, 1));
}

TEST(MeshIo, FacesRepeatingAVertexAreNotDroppedSilently) {
  // OpenMesh's OBJ reader drops "f 1 1 2"; the OFF and PLY readers pass it on, and it is kept.
  const std::string obj = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 1 2\nf 1 2 3\n";
  const fs::path p = write_file("repeat.obj", obj);
  try {
    io::load_mesh(p);
    FAIL() << "the dropped face went unnoticed";
  } catch (const IoError& e) {
    EXPECT_NE(std::string(e.what()).find("1 of 2 faces"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find(p.string()), std::string::npos) << e.what();
  }
  io::LoadOptions allow;
  allow.allow_dropped_faces = true;
  const TriangleMesh m = io::load_mesh(p, allow);
  ASSERT_EQ(m.triangles.size(), 1u);
  EXPECT_EQ(m.triangles[0], (std::array<std::uint32_t, 3>{0, 1, 2}));

  const std::string off = "OFF\n3 2 0\n0 0 0\n1 0 0\n0 1 0\n3 0 0 1\n3 0 1 2\n";
  const std::string ply =
      "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
      "element face 2\nproperty list uchar int vertex_indices\nend_header\n"
      "0 0 0\n1 0 0\n0 1 0\n3 0 0 1\n3 0 1 2\n";
  for (const auto& [name, text] : {std::pair{"repeat.off", off}, std::pair{"repeat.ply", ply}}) {
    const TriangleMesh k = io::load_mesh(write_file(name, text));
    ASSERT_EQ(k.triangles.size(), 2u) << name;
    EXPECT_EQ(k.triangles[0], (std::array<std::uint32_t, 3>{0, 0, 1})) << name;
    EXPECT_EQ(k.triangles[1], (std::array<std::uint32_t, 3>{0, 1, 2})) << name;
  }
}

TEST(MeshIo, MissingFileNamesTheFile) {
  try {
    io::load_mesh("/nonexistent/dir/mesh.obj");
    FAIL();
  } catch (const IoError& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/dir/mesh.obj"), std::string::npos) << e.what();
  }
}

TEST(MeshIo, MalformedFilesNameTheFile) {
  const std::vector<std::pair<std::string, std::string>> bad = {
      {"bad_index.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 7\n"},
      {"bad_header.ply", "ply\nformat nonsense 9\nend_header\n"},
      {"truncated.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n"},
      {"unknown.xyz3", "hello\n"},
  };
  for (const auto& [name, text] : bad) {
    const fs::path p = write_file(name, text);
    try {
      const TriangleMesh m = io::load_mesh(p);
      FAIL() << name << " was accepted with " << m.triangles.size() << " triangles";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(p.string()), std::string::npos) << e.what();
    }
  }
}

TEST(PointIo, XyzWithCommentsAndExtraColumns) {
  const fs::path p = write_file("pts.xyz", "# a comment\n1 2 3\n\n  4.5\t5 6 0.7 extra\n-1e3 0 1e-3\n");
  const auto pts = io::load_points(p);
  ASSERT_EQ(pts.size(), 3u);
  EXPECT_EQ(pts[1], Vec3(4.5f, 5, 6));
  EXPECT_EQ(pts[2], Vec3(-1e3f, 0, 1e-3f));
}

TEST(PointIo, XyzErrorsNameFileAndLine) {
  const fs::path two = write_file("two.xyz", "1 2 3\n1 2\n");
  try {
    io::load_points(two);
    FAIL();
  } catch (const IoError& e) {
    EXPECT_NE(std::string(e.what()).find(two.string() + "', line 2"), std::string::npos) << e.what();
  }
  EXPECT_THROW(io::load_points(write_file("word.xyz", "1 two 3\n")), IoError);
  EXPECT_THROW(io::load_points("/no/such/points.xyz"), IoError);
  EXPECT_THROW(io::load_points(write_file("pts.unknown", "1 2 3\n")), IoError);
  const fs::path nan = write_file("nan.xyz", "1 2 3\nnan 0 0\n");
  try {
    io::load_points(nan);
    FAIL();
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("point 1"), std::string::npos) << e.what();
  }
  io::PointLoadOptions drop;
  drop.drop_non_finite = true;
  EXPECT_EQ(io::load_points(nan, drop).size(), 1u);
}

TEST(PointIo, PlyVerticesOnly) {
  const std::string ply =
      "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
      "end_header\n0 0 0\n1 2 3\n-1 -2 -3\n";
  const auto pts = io::load_points(write_file("pts.ply", ply));
  ASSERT_EQ(pts.size(), 3u);
  EXPECT_EQ(pts[2], Vec3(-1, -2, -3));
}

TEST(PointIo, PcdAsciiAndBinary) {
  ASSERT_TRUE(io::has_pcd()) << "this build has no PCL; install libpcl-dev";
  const std::string header =
      "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 3\nHEIGHT 1\n"
      "VIEWPOINT 0 0 0 1 0 0 0\nPOINTS 3\n";
  const auto ascii = io::load_points(write_file("pts.pcd", header + "DATA ascii\n0 0 0\n1 2 3\n-1 -2 -3.5\n"));
  ASSERT_EQ(ascii.size(), 3u);
  EXPECT_EQ(ascii[2], Vec3(-1, -2, -3.5f));
  std::string bin = header + "DATA binary\n";
  const float raw[9] = {0, 0, 0, 1, 2, 3, -1, -2, -3.5f};
  bin.append(reinterpret_cast<const char*>(raw), sizeof(raw));
  EXPECT_EQ(io::load_points(write_file("bin.pcd", bin)), ascii);
  // Malformed files PCL itself would crash on or misread: clear errors naming the file.
  const std::vector<std::pair<std::string, std::string>> bad = {
      {"garbage.pcd", "not a pcd\n"},
      {"short_ascii.pcd", header + "DATA ascii\n0 0 0\n"},
      {"short_binary.pcd", header + "DATA binary\n" + std::string(20, '\0')},
      {"bad_compressed.pcd", header + "DATA binary_compressed\n" + std::string(6, '\0')},
      {"no_data.pcd", "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nPOINTS 3\n"},
  };
  for (const auto& [name, text] : bad) {
    const fs::path p = write_file(name, text);
    try {
      io::load_points(p);
      FAIL() << name;
    } catch (const IoError& e) {
      EXPECT_NE(std::string(e.what()).find(p.string()), std::string::npos) << e.what();
    }
  }
}
