// Mesh input: every face of the file, in file order, for OBJ, PLY, OFF and STL; clear errors.
#include <gtest/gtest.h>

#include <algorithm>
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
  // A face repeating a vertex ("f 1 1 2") is kept, as a zero-area triangle, so later faces keep
  // their indices (OpenMesh's OBJ reader, used before, dropped it).
  const std::string obj = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 1 2\nf 1 2 3\nf -3 -2 -1\n";
  const TriangleMesh m = io::load_mesh(write_file("repeat.obj", obj));
  ASSERT_EQ(m.triangles.size(), 3u);
  EXPECT_EQ(m.triangles[0], (std::array<std::uint32_t, 3>{0, 0, 1}));
  EXPECT_EQ(m.triangles[1], (std::array<std::uint32_t, 3>{0, 1, 2}));
  EXPECT_EQ(m.triangles[2], (std::array<std::uint32_t, 3>{0, 1, 2}));  // relative indices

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

// ---- hostile and broken files: each fails with IoError naming the file, quickly and without
// allocating what a header claims (regression cases of the fuzzing, issue 14) ---------------------

namespace {

std::string le32(std::uint32_t v) {
  std::string s(4, '\0');
  for (int i = 0; i < 4; ++i) s[static_cast<std::size_t>(i)] = static_cast<char>((v >> (8 * i)) & 0xff);
  return s;
}

void expect_io_error(const std::string& name, const std::string& text, bool points) {
  const fs::path p = write_file(name, text);
  try {
    if (points) {
      (void)io::load_points(p);
    } else {
      (void)io::load_mesh(p);
    }
    FAIL() << name << " was accepted";
  } catch (const IoError& e) {
    EXPECT_NE(std::string(e.what()).find(p.string()), std::string::npos) << name << ": " << e.what();
  }
}

const char* kPlyHead =
    "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n";

}  // namespace

TEST(MeshIo, MalformedPlyHeadersFailCleanly) {
  const std::string body =
      "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n";
  const std::string good = std::string(kPlyHead) + body;
  ASSERT_EQ(io::load_mesh(write_file("good.ply", good)).triangles.size(), 1u);
  // What crashed OpenMesh's PLY reader: a corrupted or cut `element` keyword, a bad format line.
  expect_io_error("eleeent.ply", "ply\nformat ascii 1.0\neleeent vertex 3\nproperty float x\nend_header\n0\n", false);
  expect_io_error("elemen.ply", "ply\nformat ascii 1.0\nelemen", false);
  expect_io_error("format.ply", "ply\nformat ascii 1.-7\nelement vertex 0\nend_header\n", false);
  expect_io_error("no_end.ply", std::string(kPlyHead), false);
  expect_io_error("not_ply.ply", "plx\n", false);
  expect_io_error("no_xyz.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty float q\nend_header\n1\n", false);
  expect_io_error("bad_type.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty flot x\nend_header\n1\n", false);
  expect_io_error("bad_count.ply", "ply\nformat ascii 1.0\nelement vertex -3\nend_header\n", false);
  expect_io_error("float_index.ply",
                  std::string(kPlyHead) +
                      "element face 1\nproperty list uchar float vertex_indices\nend_header\n"
                      "0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n",
                  false);
  expect_io_error("index_range.ply",
                  std::string(kPlyHead) +
                      "element face 1\nproperty list uchar int vertex_indices\n"
                      "end_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n",
                  false);
  expect_io_error("two_corners.ply",
                  std::string(kPlyHead) +
                      "element face 1\nproperty list uchar int vertex_indices\n"
                      "end_header\n0 0 0\n1 0 0\n0 1 0\n2 0 1\n",
                  false);
  expect_io_error("truncated.ply", good.substr(0, good.size() - 4), false);
  expect_io_error("not_a_number.ply", std::string(kPlyHead) + "end_header\n0 0 0\n1 x 0\n0 1 0\n", true);
}

TEST(MeshIo, HeadersClaimingMoreThanTheFileHoldsFailBeforeAllocating) {
  // Binary PLY announcing 2^32 - 1 vertices in a few bytes (OpenMesh reserved 51 GB).
  expect_io_error("huge.ply",
                  "ply\nformat binary_little_endian 1.0\nelement vertex 4294967295\nproperty float x\n"
                  "property float y\nproperty float z\nend_header\n" +
                      std::string(24, '\0'),
                  false);
  expect_io_error("huge_points.ply",
                  "ply\nformat binary_big_endian 1.0\nelement vertex 1000000000\nproperty float x\n"
                  "property float y\nproperty float z\nend_header\n" +
                      std::string(12, '\0'),
                  true);
  // A binary face list claiming 2^31 entries.
  std::string list =
      "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
      "property float z\nelement face 1\nproperty list uint int vertex_indices\nend_header\n";
  list += std::string(36, '\0') + le32(0x80000000u) + std::string(12, '\0');
  expect_io_error("huge_list.ply", list, false);
  // OFF face lines claiming 2^31 corners, or 10^7 (which built 3 * 10^7 triangles from 90 bytes).
  expect_io_error("huge_face.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n2147483648 0 1 2\n", false);
  expect_io_error("many_corners.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n9999999 0 3 2\n", false);
  // Binary STL announcing 2^31 triangles in 100 bytes (read as success before).
  std::string stl(80, ' ');
  stl += le32(0x80000000u) + std::string(16, '\0');
  expect_io_error("huge.stl", stl, false);
  expect_io_error("short.stl", std::string(40, '\0'), false);
}

TEST(PointIo, PcdHeadersClaimingMoreThanTheFileHoldsFail) {
  const std::string head = "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\n";
  // COUNT 4294967295: PCL's ASCII reader allocated 64 GB.
  expect_io_error("huge_count.pcd", head + "COUNT 4294967295 1 1\nWIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA ascii\n0 0 0\n",
                  true);
  expect_io_error("huge_points.pcd",
                  head + "COUNT 1 1 1\nWIDTH 1000000000\nHEIGHT 1\nPOINTS 1000000000\nDATA ascii\n0 0 0\n", true);
  expect_io_error("bad_size.pcd",
                  "VERSION 0.7\nFIELDS x y z\nSIZE 3 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 1\nHEIGHT 1\n"
                  "POINTS 1\nDATA ascii\n0 0 0\n",
                  true);
  expect_io_error("wh_mismatch.pcd", head + "COUNT 1 1 1\nWIDTH 2\nHEIGHT 1\nPOINTS 1\nDATA ascii\n0 0 0\n", true);
  std::string comp = head + "COUNT 1 1 1\nWIDTH 1000\nHEIGHT 1\nPOINTS 1000\nDATA binary_compressed\n";
  comp += le32(4) + le32(12000) + std::string(4, '\0');  // 4 bytes claiming to expand to 12,000
  expect_io_error("lzf_bomb.pcd", comp, true);
}

TEST(MeshIo, BinaryPlyInBothByteOrdersEqualsAscii) {
  // Vertices as doubles with an extra colour byte, faces as a uchar-counted list of uints, and an
  // element we do not use: read in both byte orders, they equal the ASCII file.
  const std::string ascii =
      "ply\nformat ascii 1.0\ncomment made by hand\nelement vertex 4\nproperty double x\nproperty double y\n"
      "property double z\nproperty uchar red\nelement face 2\nproperty list uchar uint vertex_indices\n"
      "element edge 1\nproperty int a\nproperty int b\nend_header\n"
      "0 0 0 255\n1 0 0 0\n1 1 0 7\n0 1 0.5 9\n3 0 1 2\n4 0 2 3 1\n0 1\n";
  const TriangleMesh want = io::load_mesh(write_file("ref.ply", ascii));
  ASSERT_EQ(want.triangles.size(), 3u);
  ASSERT_EQ(want.vertices[3], Vec3(0, 1, 0.5f));
  for (bool big : {false, true}) {
    auto put = [&](std::string& s, const void* p, std::size_t n) {
      std::string b(static_cast<const char*>(p), n);
      if (big) std::reverse(b.begin(), b.end());
      s += b;
    };
    std::string bin = std::string("ply\nformat ") + (big ? "binary_big_endian" : "binary_little_endian") +
                      " 1.0\nelement vertex 4\nproperty double x\nproperty double y\nproperty double z\n"
                      "property uchar red\nelement face 2\nproperty list uchar uint vertex_indices\n"
                      "element edge 1\nproperty int a\nproperty int b\nend_header\n";
    const double xyz[4][3] = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0.5}};
    for (const auto& v : xyz) {
      for (double c : v) put(bin, &c, 8);
      bin += '\x07';
    }
    const std::vector<std::vector<std::uint32_t>> faces = {{0, 1, 2}, {0, 2, 3, 1}};
    for (const auto& f : faces) {
      bin += static_cast<char>(f.size());
      for (std::uint32_t i : f) put(bin, &i, 4);
    }
    const std::int32_t edge[2] = {0, 1};
    for (std::int32_t e : edge) put(bin, &e, 4);
    const TriangleMesh got = io::load_mesh(write_file(big ? "be.ply" : "le.ply", bin));
    EXPECT_EQ(got.vertices, want.vertices) << (big ? "big" : "little") << " endian";
    EXPECT_EQ(got.triangles, want.triangles) << (big ? "big" : "little") << " endian";
    EXPECT_EQ(io::load_points(write_file(big ? "bep.ply" : "lep.ply", bin)), want.vertices);
  }
}

TEST(MeshIo, FuzzRegressionsFailCleanly) {
  // Every input the fuzzers found (tests/data/fuzz_regressions): a result or a trailbvh::Error.
  std::size_t files = 0;
  for (const auto& entry : fs::directory_iterator(TRAILBVH_FUZZ_REGRESSIONS)) {
    const fs::path p = entry.path();
    const std::string ext = p.extension().string();
    if (ext == ".md") continue;
    ++files;
    try {
      if (ext == ".xyz" || ext == ".pcd") {
        (void)io::load_points(p);
      } else {
        (void)io::load_mesh(p);
      }
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(p.string()), std::string::npos) << e.what();
    }
  }
  EXPECT_GE(files, 2u);
}

TEST(PointIo, PcdCompressedAndOtherFieldTypesEqualAscii) {
  // binary_compressed (LZF, field by field), written with literal runs and a back reference, and
  // x, y, z among other fields of other types and counts.
  const std::string head =
      "VERSION 0.7\nFIELDS intensity x y z\nSIZE 2 4 4 8\nTYPE U F F F\nCOUNT 1 1 1 1\nWIDTH 2\nHEIGHT 1\nPOINTS 2\n";
  const auto ascii = io::load_points(write_file("mixed.pcd", head + "DATA ascii\n7 1 2 3\n9 -1 -2 -3.5\n"));
  ASSERT_EQ(ascii.size(), 2u);
  EXPECT_EQ(ascii[1], Vec3(-1, -2, -3.5f));
  std::string raw;  // field by field: intensity x 2, x x 2, y x 2, z x 2
  auto add = [&](const void* p, std::size_t n) { raw.append(static_cast<const char*>(p), n); };
  const std::uint16_t in[2] = {7, 9};
  const float x[2] = {1, -1}, y[2] = {2, -2};
  const double z[2] = {3, -3.5};
  add(in, 4);
  add(x, 8);
  add(y, 8);
  add(z, 16);
  ASSERT_EQ(raw.size(), 36u);
  // LZF: a literal run of all 36 bytes is ctrl 35 > 31, so two runs: 32 bytes, then 4.
  std::string lzf;
  lzf += static_cast<char>(31);
  lzf += raw.substr(0, 32);
  lzf += static_cast<char>(3);
  lzf += raw.substr(32);
  std::string comp = head + "DATA binary_compressed\n" + le32(static_cast<std::uint32_t>(lzf.size())) + le32(36) + lzf;
  EXPECT_EQ(io::load_points(write_file("mixed_comp.pcd", comp)), ascii);
  // A back reference: 8 zero bytes as 1 literal and a copy of 7 from one back.
  const std::string zhead =
      "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 1\nHEIGHT 1\nPOINTS 1\n";
  std::string z12;
  z12 += static_cast<char>(0);
  z12 += '\0';
  z12 += static_cast<char>((7 - 2) << 5);  // length 7 (ctrl >> 5 = len - 2), offset high bits 0
  z12 += static_cast<char>(0);             // back 1
  z12 += static_cast<char>(3);             // then a literal of the last 4 zero bytes
  z12 += std::string(4, '\0');
  EXPECT_EQ(io::load_points(write_file("zeros.pcd", zhead + "DATA binary_compressed\n" +
                                                        le32(static_cast<std::uint32_t>(z12.size())) + le32(12) + z12)),
            std::vector<Vec3>{Vec3::Zero()});
  // Corrupt LZF (a back reference before the start) fails cleanly.
  std::string bad;
  bad += static_cast<char>((7 - 2) << 5);
  bad += static_cast<char>(5);
  expect_io_error("bad_lzf.pcd", zhead + "DATA binary_compressed\n" + le32(2) + le32(12) + bad, true);
}
