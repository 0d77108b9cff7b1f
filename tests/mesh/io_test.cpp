#include "meshmosaic/mesh/io.h"

#include <gtest/gtest.h>

#include <draco/compression/encode.h>
#include <draco/mesh/mesh.h>

#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <limits>

#include "test_util.h"

namespace mm {
namespace {

using testing_util::data_path;
using testing_util::TempDir;
using testing_util::write_bytes;
using namespace std::string_literals;

const char* kAllMeshes[] = {"spot.obj", "spot_quads.obj", "bunny.obj", "teapot.obj", "suzanne.obj", "boat.obj"};

TEST(MeshIo, ReadsEveryTestMesh) {
  const size_t expected_faces[] = {5856, 5856, 3674, 992, 3936, 156};  // quads become two triangles
  for (size_t i = 0; i < std::size(kAllMeshes); ++i) {
    auto mesh = read_mesh(data_path(kAllMeshes[i]));
    ASSERT_TRUE(mesh.ok()) << mesh.status().message();
    EXPECT_EQ(mesh->n_faces(), expected_faces[i]) << kAllMeshes[i];
    EXPECT_GT(mesh->n_vertices(), 3u);
  }
}

TEST(MeshIo, QuadsAreFannedFromTheFirstCorner) {
  TempDir dir;
  write_bytes(dir.file("quad.obj"), "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 2 0\nf 1 2 3 4\nf 4 3 5\n");
  auto mesh = read_mesh(dir.file("quad.obj"));
  ASSERT_TRUE(mesh.ok()) << mesh.status().message();
  ASSERT_EQ(mesh->n_faces(), 3u);
  EXPECT_EQ(mesh->faces[0], (Face{0, 1, 2}));
  EXPECT_EQ(mesh->faces[1], (Face{0, 2, 3}));
  EXPECT_EQ(mesh->faces[2], (Face{3, 2, 4}));
}

TEST(MeshIo, ObjSlashFormsNegativeIndicesAndGroupsFlatten) {
  TempDir dir;
  write_bytes(dir.file("g.obj"),
              "# comment\no first\ng a\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\nf 1/1/1 2/1/1 3/1/1\n"
              "o second\nv 0 0 1\nv 1 0 1\nv 0 1 1\nusemtl m\nf -3//1 -2//1 -1//1\n");
  auto mesh = read_mesh(dir.file("g.obj"));
  ASSERT_TRUE(mesh.ok()) << mesh.status().message();
  ASSERT_EQ(mesh->n_faces(), 2u);
  EXPECT_EQ(mesh->faces[1], (Face{3, 4, 5}));
}

TEST(MeshIo, ExactDuplicateVerticesAreWeldedInFirstOccurrenceOrder) {
  TempDir dir;
  write_bytes(dir.file("dup.obj"), "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 4 6 5\n");
  auto mesh = read_mesh(dir.file("dup.obj"));
  ASSERT_TRUE(mesh.ok());
  EXPECT_EQ(mesh->n_vertices(), 4u);
  EXPECT_EQ(mesh->faces[1], (Face{1, 3, 2}));
  ReadOptions keep;
  keep.weld_exact_duplicates = false;
  auto unwelded = read_mesh(dir.file("dup.obj"), keep);
  ASSERT_TRUE(unwelded.ok());
  EXPECT_EQ(unwelded->n_vertices(), 6u);
}

// read -> write -> read keeps counts and coordinates, in every format.
class RoundTrip : public ::testing::TestWithParam<std::string> {};

TEST_P(RoundTrip, KeepsCountsAndCoordinates) {
  TempDir dir;
  auto original = read_mesh(data_path("spot.obj"));
  ASSERT_TRUE(original.ok());
  // STL and Draco store float32: compare at float precision there.
  const std::string ext = GetParam().substr(GetParam().find('.'));
  const bool float32 = ext == ".stl" || ext == ".drc" || ext == ".glb" || ext == ".gltf";
  for (bool binary : {true, false}) {
    WriteOptions options;
    options.binary = binary;
    const std::string out = dir.file(GetParam());
    ASSERT_TRUE(write_mesh(out, *original, options).ok());
    auto back = read_mesh(out);
    ASSERT_TRUE(back.ok()) << back.status().message();
    ASSERT_EQ(back->n_faces(), original->n_faces());
    ASSERT_EQ(back->n_vertices(), original->n_vertices());
    double max_error = 0;
    for (size_t f = 0; f < original->n_faces(); ++f)
      for (int c = 0; c < 3; ++c)
        max_error = std::max(max_error, (back->vertices[back->faces[f][c]] - original->vertices[original->faces[f][c]])
                                            .cwiseAbs().maxCoeff());
    EXPECT_LE(max_error, float32 ? 1e-7 : 0.0) << GetParam() << (binary ? " binary" : " ascii");
  }
}

INSTANTIATE_TEST_SUITE_P(AllFormats, RoundTrip,
                         ::testing::Values("out.obj", "out.ply", "out.off", "out.stl", "out.drc", "out.glb",
                                           "out.gltf", "OUT.PLY"));

TEST(MeshIo, PlyDoubleCoordinatesSurviveExactly) {
  TempDir dir;
  Mesh mesh = testing_util::tetrahedron();
  mesh.vertices[1] = Vec3(0.1, 1.0 / 3.0, M_PI);  // not representable in float32
  ASSERT_TRUE(write_mesh(dir.file("t.ply"), mesh).ok());
  auto back = read_mesh(dir.file("t.ply"));
  ASSERT_TRUE(back.ok());
  EXPECT_EQ(back->vertices[1], mesh.vertices[1]);
}

TEST(MeshIo, PlyFaceColorsRoundTrip) {
  TempDir dir;
  Mesh mesh = testing_util::tetrahedron();
  mesh.face_colors = {{255, 0, 0}, {0, 255, 0}, {0, 0, 255}, {10, 20, 30}};
  for (bool binary : {true, false}) {
    WriteOptions options;
    options.binary = binary;
    ASSERT_TRUE(write_mesh(dir.file("c.ply"), mesh, options).ok());
    auto back = read_mesh(dir.file("c.ply"));
    ASSERT_TRUE(back.ok());
    EXPECT_EQ(back->face_colors, mesh.face_colors);
  }
}

TEST(MeshIo, PlyBigEndianAndOtherElementsAreRead) {
  TempDir dir;
  std::string ply =
      "ply\nformat binary_big_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
      "property uchar flags\nelement edge 1\nproperty int a\nproperty int b\n"
      "element face 1\nproperty list uchar uint vertex_indices\nend_header\n";
  const auto put_be = [&](const void* p, size_t n) {
    const char* c = static_cast<const char*>(p);
    for (size_t i = n; i-- > 0;) ply += c[i];
  };
  const float coords[9] = {0, 0, 0, 1, 0, 0, 0, 1, 0};
  for (int v = 0; v < 3; ++v) {
    for (int a = 0; a < 3; ++a) put_be(&coords[3 * v + a], 4);
    ply += '\x07';
  }
  const int32_t edge[2] = {0, 1};
  put_be(&edge[0], 4);
  put_be(&edge[1], 4);
  ply += '\x03';
  for (uint32_t idx : {0u, 1u, 2u}) put_be(&idx, 4);
  write_bytes(dir.file("be.ply"), ply);
  auto mesh = read_mesh(dir.file("be.ply"));
  ASSERT_TRUE(mesh.ok()) << mesh.status().message();
  ASSERT_EQ(mesh->n_faces(), 1u);
  EXPECT_EQ(mesh->vertices[1], Vec3(1, 0, 0));
}

TEST(MeshIo, AsciiStlAndOffAreRead) {
  TempDir dir;
  write_bytes(dir.file("a.stl"),
              "solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\n"
              "facet normal 0 0 1\nouter loop\nvertex 1 0 0\nvertex 1 1 0\nvertex 0 1 0\nendloop\nendfacet\nendsolid x\n");
  auto stl = read_mesh(dir.file("a.stl"));
  ASSERT_TRUE(stl.ok()) << stl.status().message();
  EXPECT_EQ(stl->n_faces(), 2u);
  EXPECT_EQ(stl->n_vertices(), 4u);  // welded
  write_bytes(dir.file("a.off"), "OFF\n# comment\n4 1 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3 255 0 0\n");
  auto off = read_mesh(dir.file("a.off"));
  ASSERT_TRUE(off.ok()) << off.status().message();
  EXPECT_EQ(off->n_faces(), 2u);
}

// ---- bad input: a one-line error naming the file, ErrorCode::bad_input, never a crash ----

struct BadCase {
  const char* name;
  const char* file;
  std::string bytes;
  const char* expected;  // a fragment of the message
};

std::string binary_stl(uint32_t claimed, uint32_t actual) {
  std::string s(80, ' ');
  s.append(reinterpret_cast<const char*>(&claimed), 4);
  s.append(50 * actual, '\0');
  return s;
}

std::vector<BadCase> bad_cases() {
  const std::string ply_header =
      "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
      "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n";
  std::string good_ply = ply_header;
  const float coords[9] = {0, 0, 0, 1, 0, 0, 0, 1, 0};
  good_ply.append(reinterpret_cast<const char*>(coords), sizeof(coords));
  good_ply += '\x03';
  const int32_t idx[3] = {0, 1, 2};
  good_ply.append(reinterpret_cast<const char*>(idx), sizeof(idx));
  std::vector<BadCase> cases = {
      {"empty", "e.obj", "", "empty file"},
      {"unknown_extension", "m.xyzw", "v 0 0 0\n", "unknown mesh extension"},
      {"point_cloud_as_mesh", "m.xyz", "0 0 0\n", "a point cloud format, with no faces"},
      {"garbage_obj", "g.obj", "v 0 zero 0\nf 1 2 3\n", "malformed vertex"},
      {"garbage_ply", "g.ply", std::string("\x89PNG\r\n\x1a\n garbage", 17), "not a PLY file"},
      {"garbage_off", "g.off", "hello world\n", "not an OFF file"},
      {"garbage_stl", "g.stl", std::string(200, '\x7f'), "binary STL claims"},
      {"garbage_drc", "g.drc", "DRACO not really a draco file at all", "Draco"},
      {"nan_coordinate", "n.obj", "v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n", "NaN or infinite"},
      {"inf_coordinate", "i.off", "OFF\n3 1 0\n0 0 0\ninf 0 0\n0 1 0\n3 0 1 2\n", "NaN or infinite"},
      {"index_out_of_range", "r.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n", "out of range"},
      {"negative_index_off", "n.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 -1 2\n", "bad face index"},
      {"negative_relative_obj", "nr.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 -9\n", "out of range"},
      {"zero_index_obj", "z.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n", "malformed face index"},
      {"no_faces", "nf.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\n", "no faces"},
      {"two_corner_face", "two.obj", "v 0 0 0\nv 1 0 0\nf 1 2\n", "fewer than 3"},
      {"truncated_ply", "t.ply", good_ply.substr(0, good_ply.size() - 5), "truncated PLY"},
      {"truncated_ply_header", "th.ply", ply_header.substr(0, 60), "truncated PLY header"},
      {"truncated_stl", "t.stl", binary_stl(10, 9), "binary STL claims"},
      {"short_stl", "s.stl", std::string(40, '\0'), "truncated binary STL"},
      {"billion_ply", "b.ply",
       "ply\nformat binary_little_endian 1.0\nelement vertex 4000000000\nproperty float x\nproperty float y\n"
       "property float z\nend_header\n",
       "more than the limit"},
      {"million_ply", "m.ply",
       "ply\nformat ascii 1.0\nelement vertex 100000000\nproperty float x\nproperty float y\nproperty float z\n"
       "end_header\n0 0 0\n",
       "truncated PLY"},
      {"billion_off", "b.off", "OFF\n2000000000 2000000000 0\n0 0 0\n", "more than the file holds"},
      {"billion_stl", "b.stl", binary_stl(0xFFFFFFFFu, 1), "binary STL claims"},
      {"huge_ply_list", "l.ply",
       ply_header.substr(0, ply_header.size() - 11) + "end_header\n" +
           std::string(reinterpret_cast<const char*>(coords), sizeof(coords)) + "\xff",
       "bad PLY list length"},
  };
  return cases;
}

TEST(MeshIoBadInput, EveryCaseFailsCleanly) {
  TempDir dir;
  for (const BadCase& c : bad_cases()) {
    const std::string path = dir.file(c.file);
    write_bytes(path, c.bytes);
    auto mesh = read_mesh(path);
    ASSERT_FALSE(mesh.ok()) << c.name;
    EXPECT_EQ(mesh.status().code(), ErrorCode::bad_input) << c.name;
    EXPECT_NE(mesh.status().message().find(path), std::string::npos) << c.name << ": " << mesh.status().message();
    EXPECT_NE(mesh.status().message().find(c.expected), std::string::npos) << c.name << ": " << mesh.status().message();
    EXPECT_EQ(mesh.status().message().find('\n'), std::string::npos) << c.name;
  }
}

TEST(MeshIoBadInput, MissingFileAndDirectory) {
  TempDir dir;
  auto missing = read_mesh(dir.file("nope.obj"));
  ASSERT_FALSE(missing.ok());
  EXPECT_NE(missing.status().message().find("no such file"), std::string::npos);
  std::filesystem::create_directories(dir.file("folder.obj"));
  auto folder = read_mesh(dir.file("folder.obj"));
  ASSERT_FALSE(folder.ok());
  EXPECT_NE(folder.status().message().find("is a directory"), std::string::npos);
}

// Every prefix of a valid binary PLY, STL, Draco and GLB file either reads or fails cleanly.
TEST(MeshIoBadInput, EveryTruncationOfBinaryFilesFailsCleanly) {
  TempDir dir;
  auto mesh = read_mesh(data_path("boat.obj"));
  ASSERT_TRUE(mesh.ok());
  for (const char* name : {"b.ply", "b.stl", "b.drc", "b.glb"}) {
    const std::string full_path = dir.file(std::string("full_") + name);
    ASSERT_TRUE(write_mesh(full_path, *mesh).ok());
    const std::string full = testing_util::read_bytes(full_path);
    for (size_t cut = 0; cut < full.size(); cut += std::max<size_t>(1, full.size() / 400)) {
      const std::string path = dir.file(name);
      write_bytes(path, full.substr(0, cut));
      auto back = read_mesh(path);
      if (back.ok()) continue;  // a prefix can be a valid smaller file (not for these formats, but allowed)
      EXPECT_EQ(back.status().code(), ErrorCode::bad_input) << name << " cut " << cut;
    }
  }
}

// Random byte flips in valid files never crash the readers.
TEST(MeshIoBadInput, FlippedBytesNeverCrash) {
  TempDir dir;
  auto mesh = read_mesh(data_path("boat.obj"));
  ASSERT_TRUE(mesh.ok());
  uint64_t state = 12345;
  for (const char* name : {"f.ply", "f.stl", "f.obj", "f.off", "f.drc", "f.glb", "f.gltf"}) {
    const std::string full_path = dir.file(std::string("full_") + name);
    ASSERT_TRUE(write_mesh(full_path, *mesh).ok());
    const std::string full = testing_util::read_bytes(full_path);
    for (int trial = 0; trial < 200; ++trial) {
      std::string bytes = full;
      for (int k = 0; k < 4; ++k) {
        state = state * 6364136223846793005ULL + 1442695040888963407ULL;
        bytes[(state >> 33) % bytes.size()] = static_cast<char>(state >> 11);
      }
      const std::string path = dir.file(name);
      write_bytes(path, bytes);
      auto back = read_mesh(path);
      if (!back.ok()) {
        EXPECT_NE(back.status().message().find(path), std::string::npos) << back.status().message();
        EXPECT_EQ(back.status().message().find('\n'), std::string::npos);
      }
    }
  }
}

// ---- findings of the first fuzz campaign (docs/fuzzing.md), one regression test each ----

std::string binary_triangle_ply(const std::string& extra_header) {
  std::string s = "ply\nformat binary_little_endian 1.0\n" + extra_header +
                  "element vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
                  "element face 1\nproperty list uchar int vertex_indices\nend_header\n";
  const float coords[9] = {0, 0, 0, 1, 0, 0, 0, 1, 0};
  s.append(reinterpret_cast<const char*>(coords), sizeof(coords));
  s += '\x03';
  const int32_t idx[3] = {0, 1, 2};
  s.append(reinterpret_cast<const char*>(idx), sizeof(idx));
  return s;
}

// Finding 1: an element with no properties takes no bytes, so the size check did not bound its
// count, and the reader looped 2^31 times per such element (8 s each).
TEST(MeshIoFuzzFindings, PlyElementsWithoutPropertiesAreSkippedAtOnce) {
  TempDir dir;
  std::string junk;
  for (int k = 0; k < 100; ++k) junk += "element junk" + std::to_string(k) + " 2147483647\n";
  write_bytes(dir.file("j.ply"), binary_triangle_ply(junk));
  const auto start = std::chrono::steady_clock::now();
  auto mesh = read_mesh(dir.file("j.ply"));
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  ASSERT_TRUE(mesh.ok()) << mesh.status().message();
  EXPECT_EQ(mesh->n_faces(), 1u);
  EXPECT_LT(seconds, 1.0);
}

// Finding 2: a NaN colour was clamped and cast to uint8_t (undefined), and accepted.
TEST(MeshIoFuzzFindings, PlyNanAndInfinityAreRefusedWhereRead) {
  TempDir dir;
  const std::string ascii_header =
      "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
      "element face 1\nproperty list uchar int vertex_indices\nproperty uchar red\nproperty uchar green\n"
      "property uchar blue\nend_header\n0 0 0\n1 0 0\n0 1 0\n";
  for (const char* bad : {"nan", "-nan", "inf", "-inf", "infinity"}) {
    write_bytes(dir.file("c.ply"), ascii_header + "3 0 1 2 " + bad + " 0 0\n");
    auto mesh = read_mesh(dir.file("c.ply"));
    ASSERT_FALSE(mesh.ok()) << bad;
    EXPECT_EQ(mesh.status().code(), ErrorCode::bad_input);
    EXPECT_NE(mesh.status().message().find("'face' 0 holds a NaN or infinite value"), std::string::npos)
        << mesh.status().message();
  }
  write_bytes(dir.file("c.ply"), ascii_header + "3 0 1 2 255 0 7\n");
  auto good = read_mesh(dir.file("c.ply"));
  ASSERT_TRUE(good.ok()) << good.status().message();
  EXPECT_EQ(good->face_colors.at(0), (Rgb{255, 0, 7}));

  // Binary: a float colour holding NaN, and a vertex coordinate holding infinity.
  std::string binary =
      "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
      "property float z\nelement face 1\nproperty list uchar int vertex_indices\nproperty float red\n"
      "property float green\nproperty float blue\nend_header\n";
  const float coords[9] = {0, 0, 0, 1, 0, 0, 0, 1, 0};
  binary.append(reinterpret_cast<const char*>(coords), sizeof(coords));
  binary += '\x03';
  const int32_t idx[3] = {0, 1, 2};
  binary.append(reinterpret_cast<const char*>(idx), sizeof(idx));
  const float rgb[3] = {std::numeric_limits<float>::quiet_NaN(), 0, 0};
  binary.append(reinterpret_cast<const char*>(rgb), sizeof(rgb));
  write_bytes(dir.file("b.ply"), binary);
  auto nan_colour = read_mesh(dir.file("b.ply"));
  ASSERT_FALSE(nan_colour.ok());
  EXPECT_NE(nan_colour.status().message().find("NaN or infinite"), std::string::npos);
  std::string inf_vertex = binary;
  const float inf = std::numeric_limits<float>::infinity();
  std::memcpy(inf_vertex.data() + inf_vertex.find("end_header\n") + 11 + 4, &inf, 4);
  write_bytes(dir.file("v.ply"), inf_vertex);
  auto inf_coord = read_mesh(dir.file("v.ply"));
  ASSERT_FALSE(inf_coord.ok());
  EXPECT_NE(inf_coord.status().message().find("'vertex' 0 holds a NaN or infinite value"), std::string::npos)
      << inf_coord.status().message();
}

// The text readers refuse them at the number, with the word quoted.
TEST(MeshIoFuzzFindings, TextReadersRefuseNanWhereRead) {
  TempDir dir;
  const std::pair<const char*, const char*> cases[] = {
      {"n.obj", "v 0 0 0\nv 1 nan 0\nv 0 1 0\nf 1 2 3\n"},
      {"n.off", "OFF\n3 1 0\n0 0 0\n1 -inf 0\n0 1 0\n3 0 1 2\n"},
      {"n.stl", "solid s\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 NaN 0\nvertex 0 1 0\nendloop\n"
                "endfacet\nendsolid s\n"},
  };
  for (const auto& [file, bytes] : cases) {
    write_bytes(dir.file(file), bytes);
    auto mesh = read_mesh(dir.file(file));
    ASSERT_FALSE(mesh.ok()) << file;
    EXPECT_NE(mesh.status().message().find("line "), std::string::npos) << mesh.status().message();
    EXPECT_NE(mesh.status().message().find("NaN or infinite value"), std::string::npos) << mesh.status().message();
  }
}

std::string varint(uint64_t v) {
  std::string out;
  do {
    const uint8_t byte = static_cast<uint8_t>(v & 0x7f);
    v >>= 7;
    out += static_cast<char>(v ? byte | 0x80 : byte);
  } while (v);
  return out;
}

// Finding 3: a few bytes of Draco header declaring 4e8 faces made the edgebreaker decoder
// allocate gigabytes before any of our limits were checked.
TEST(MeshIoFuzzFindings, DracoDeclaredCountsAreBoundedByTheFileSize) {
  TempDir dir;
  // Draco 2.2 mesh, edgebreaker, no flags; standard traversal; then vertices, faces, attribute
  // data, symbols and split symbols, consistent enough to pass Draco's own checks.
  std::string bomb = "DRACO\x02\x02\x01\x01\x00\x00"s + "\x00"s + varint(40000) +
                     varint(400000000) + "\x00"s + varint(400000000) + varint(0);
  bomb += std::string(8, '\0');
  write_bytes(dir.file("bomb.drc"), bomb);
  const auto start = std::chrono::steady_clock::now();
  auto mesh = read_mesh(dir.file("bomb.drc"));
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  ASSERT_FALSE(mesh.ok());
  EXPECT_EQ(mesh.status().code(), ErrorCode::bad_input);
  EXPECT_NE(mesh.status().message().find("declares 400000000 faces"), std::string::npos) << mesh.status().message();
  EXPECT_LT(seconds, 1.0);

  // Sequential encoding: one face but 2^31 points, whose positions would be allocated.
  std::string points = "DRACO\x02\x02\x01\x00\x00\x00"s + varint(1) + varint(1u << 31) +
                       "\x01"s + std::string(3, '\0');
  write_bytes(dir.file("points.drc"), points);
  auto many = read_mesh(dir.file("points.drc"));
  ASSERT_FALSE(many.ok());
  EXPECT_NE(many.status().message().find("more than its size allows"), std::string::npos) << many.status().message();
}

void draco_grid(int n, draco::Mesh& dm) {  // n x n quads on a plane, 2 triangles each
  const int side = n + 1;
  dm.set_num_points(static_cast<uint32_t>(side * side));
  draco::GeometryAttribute attribute;
  attribute.Init(draco::GeometryAttribute::POSITION, nullptr, 3, draco::DT_FLOAT32, false, sizeof(float) * 3, 0);
  const int id = dm.AddAttribute(attribute, true, static_cast<uint32_t>(side * side));
  for (int i = 0; i < side * side; ++i) {
    const float xyz[3] = {static_cast<float>(i % side), static_cast<float>(i / side), 0.0f};
    dm.attribute(id)->SetAttributeValue(draco::AttributeValueIndex(static_cast<uint32_t>(i)), xyz);
  }
  for (int y = 0; y < n; ++y)
    for (int x = 0; x < n; ++x) {
      const uint32_t a = static_cast<uint32_t>(y * side + x), b = a + 1, c = a + static_cast<uint32_t>(side), d = c + 1;
      dm.AddFace({draco::PointIndex(a), draco::PointIndex(b), draco::PointIndex(d)});
      dm.AddFace({draco::PointIndex(a), draco::PointIndex(d), draco::PointIndex(c)});
    }
}

// The budget leaves room for real files: a regular grid at Draco's strongest compression.
TEST(MeshIoFuzzFindings, DracoBudgetAcceptsHighlyCompressedMeshes) {
  TempDir dir;
  draco::Mesh dm;
  draco_grid(200, dm);
  draco::Encoder encoder;
  encoder.SetEncodingMethod(draco::MESH_EDGEBREAKER_ENCODING);
  encoder.SetSpeedOptions(0, 0);
  encoder.SetAttributeQuantization(draco::GeometryAttribute::POSITION, 8);
  draco::EncoderBuffer buffer;
  ASSERT_TRUE(encoder.EncodeMeshToBuffer(dm, &buffer).ok());
  write_bytes(dir.file("grid.drc"), std::string(buffer.data(), buffer.size()));
  auto mesh = read_mesh(dir.file("grid.drc"));
  ASSERT_TRUE(mesh.ok()) << mesh.status().message();
  EXPECT_EQ(mesh->n_faces(), 80000u);
  // Within the declared-bytes budget with a wide margin (faces per byte of file).
  EXPECT_LT(80000.0 / static_cast<double>(buffer.size()), kDracoDecodedBytesPerFileByte / 12.0 / 4);
}

// Finding 4: a position attribute stored as bool reached Draco's value conversion.
TEST(MeshIoFuzzFindings, DracoNonNumericPositionsAreRefused) {
  TempDir dir;
  ASSERT_TRUE(write_mesh(dir.file("t.drc"), testing_util::tetrahedron()).ok());
  std::string bytes = testing_util::read_bytes(dir.file("t.drc"));
  // The position descriptor: type POSITION (0), DT_FLOAT32 (9), 3 components, not normalised.
  const size_t at = bytes.find("\x00\x09\x03\x00"s);
  ASSERT_NE(at, std::string::npos);
  std::string as_bool = bytes;
  as_bool[at + 1] = '\x0b';  // DT_BOOL
  write_bytes(dir.file("b.drc"), as_bool);
  auto mesh = read_mesh(dir.file("b.drc"));
  ASSERT_FALSE(mesh.ok());
  EXPECT_EQ(mesh.status().code(), ErrorCode::bad_input);
  EXPECT_NE(mesh.status().message().find("position attribute is not numeric"), std::string::npos)
      << mesh.status().message();
  std::string invalid = bytes;
  invalid[at + 1] = '\x00';  // DT_INVALID: Draco refuses the descriptor itself
  write_bytes(dir.file("i.drc"), invalid);
  auto refused = read_mesh(dir.file("i.drc"));
  ASSERT_FALSE(refused.ok());
  EXPECT_EQ(refused.status().code(), ErrorCode::bad_input);
}

// Finding 5: bytes from the file were quoted raw: an ESC drove the terminal, a NUL cut the line.
TEST(MeshIoFuzzFindings, QuotedFileBytesAreEscaped) {
  TempDir dir;
  const std::pair<const char*, std::string> cases[] = {
      {"e.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 \x1b[2J\x00x\n"s},
      {"e.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 \x1b[2J\x00x\n"s},
      {"e.ply", "ply\nformat \x1b[2J\x00x 1.0\nend_header\n"s},
      {"h.ply", "ply\nformat ascii 1.0\n\x1b[2J\x00x\nend_header\n"s},
      {"v.obj", "v 0 \x1b[2J\x00x 0\n"s},
  };
  for (const auto& [file, bytes] : cases) {
    write_bytes(dir.file(file), bytes);
    auto mesh = read_mesh(dir.file(file));
    ASSERT_FALSE(mesh.ok()) << file;
    const std::string& message = mesh.status().message();
    EXPECT_NE(message.find("\\x1b[2J\\x00x"), std::string::npos) << file << ": " << message;
    for (const char c : message) EXPECT_GE(static_cast<unsigned char>(c), 0x20) << file << ": " << message;
  }
}

TEST(MeshIoFuzzFindings, ReadMeshDataReadsBuffersLikeFiles) {
  auto mesh = read_mesh_data("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", MeshFormat::obj, "buffer");
  ASSERT_TRUE(mesh.ok()) << mesh.status().message();
  EXPECT_EQ(mesh->n_faces(), 1u);
  auto empty = read_mesh_data("", MeshFormat::stl, "buffer");
  ASSERT_FALSE(empty.ok());
  EXPECT_EQ(empty.status().message(), "buffer: empty file");
}

TEST(MeshIoWrite, OutputInMissingDirectoryIsAnErrorAndNothingIsWritten) {
  TempDir dir;
  const Mesh mesh = testing_util::tetrahedron();
  const std::string path = dir.file("missing/out.obj");
  const Status status = write_mesh(path, mesh);
  ASSERT_FALSE(status.ok());
  EXPECT_NE(status.message().find("output directory does not exist"), std::string::npos);
  EXPECT_FALSE(std::filesystem::exists(path));
  EXPECT_FALSE(check_output_path(dir.file("out.unknown")).ok());
  EXPECT_TRUE(check_output_path(dir.file("out.obj")).ok());
}

}  // namespace
}  // namespace mm
