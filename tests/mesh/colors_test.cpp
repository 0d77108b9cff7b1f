#include "meshmosaic/mesh/colors.h"

#include <gtest/gtest.h>
#include <omp.h>

#include "meshmosaic/mesh/io.h"
#include "test_util.h"

namespace mm {
namespace {

using testing_util::TempDir;

// A unit square in z = 0 of two triangles, its corners red, green, blue and white.
Mesh colored_square() {
  Mesh m;
  m.vertices = {Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(1, 1, 0), Vec3(0, 1, 0)};
  m.faces = {{0, 1, 2}, {0, 2, 3}};
  m.vertex_colors = {{255, 0, 0}, {0, 255, 0}, {0, 0, 255}, {255, 255, 255}};
  return m;
}

TEST(Colors, NearestPointInterpolatesOverItsTriangle) {
  const Mesh square = colored_square();
  const std::vector<Vec3> points = {
      Vec3(0, 0, 0),      // a corner
      Vec3(0.5, 0, 2),    // above the middle of the red-green edge
      Vec3(2, 0.5, 0),    // beyond the green-blue edge: its middle
      Vec3(-5, -5, -5),   // nearest the red corner
  };
  const std::vector<Rgb> c = colors_at_nearest_points(square, points);
  ASSERT_EQ(c.size(), points.size());
  EXPECT_EQ(c[0], (Rgb{255, 0, 0}));
  EXPECT_EQ(c[1], (Rgb{128, 128, 0}));
  EXPECT_EQ(c[2], (Rgb{0, 128, 128}));
  EXPECT_EQ(c[3], (Rgb{255, 0, 0}));
}

TEST(Colors, FaceColoursWhenTheSurfaceHasOnlyThose) {
  Mesh square = colored_square();
  square.vertex_colors.clear();
  EXPECT_TRUE(colors_at_nearest_points(square, {Vec3(0.5, 0.5, 0)}).empty());
  square.face_colors = {{10, 20, 30}, {40, 50, 60}};
  const auto c = colors_at_nearest_points(square, {Vec3(0.9, 0.1, 1), Vec3(0.1, 0.9, -1)});
  EXPECT_EQ(c, (std::vector<Rgb>{{10, 20, 30}, {40, 50, 60}}));
}

// One face far larger than the others (it reaches farther than the tree search looks) is still
// found when it is the nearest, and the answer is the same at any thread count.
TEST(Colors, ALargeFaceAmongSmallOnesIsFound) {
  Mesh m;
  for (int i = 0; i < 300; ++i) {  // small black triangles in z = 1, along x at y = 10
    const int32_t v = static_cast<int32_t>(m.vertices.size());
    m.vertices.insert(m.vertices.end(), {Vec3(i * 0.1, 10, 1), Vec3(i * 0.1 + 0.05, 10, 1), Vec3(i * 0.1, 10.05, 1)});
    m.faces.push_back({v, v + 1, v + 2});
    m.vertex_colors.insert(m.vertex_colors.end(), 3, Rgb{0, 0, 0});
  }
  const int32_t v = static_cast<int32_t>(m.vertices.size());  // one grey triangle in z = 0 under all
  m.vertices.insert(m.vertices.end(), {Vec3(-100, -100, 0), Vec3(100, -100, 0), Vec3(0, 200, 0)});
  m.faces.push_back({v, v + 1, v + 2});
  m.vertex_colors.insert(m.vertex_colors.end(), 3, Rgb{200, 200, 200});
  std::vector<Vec3> points;
  std::vector<Rgb> expected;
  for (int i = 0; i < 300; ++i) {
    const double x = i * 0.1 + 0.01;
    points.insert(points.end(), {Vec3(x, 10.01, 0.9), Vec3(x, 10.01, 0.1), Vec3(x, 50, 0.5)});
    expected.insert(expected.end(), {Rgb{0, 0, 0}, Rgb{200, 200, 200}, Rgb{200, 200, 200}});
  }
  omp_set_num_threads(1);
  const auto one = colors_at_nearest_points(m, points);
  omp_set_num_threads(3);
  const auto three = colors_at_nearest_points(m, points);
  EXPECT_EQ(one, expected);
  EXPECT_EQ(three, expected);
}

// Vertex colours through every format that holds them, and through welding.
TEST(Colors, VertexColoursRoundTripThroughPlyObjAndGltf) {
  TempDir dir;
  Mesh m = colored_square();
  for (const char* name : {"c.ply", "c.obj", "c.glb", "c.gltf"}) {
    for (bool binary : {true, false}) {
      WriteOptions options;
      options.binary = binary;
      ASSERT_TRUE(write_mesh(dir.file(name), m, options).ok());
      auto back = read_mesh(dir.file(name));
      ASSERT_TRUE(back.ok()) << back.status().message();
      EXPECT_EQ(back->vertex_colors, m.vertex_colors) << name;
    }
  }
  // Duplicates welded keep the first one's colour; a PLY colour in [0, 1] floats is scaled.
  testing_util::write_bytes(dir.file("f.ply"),
                            "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
                            "property float z\nproperty float red\nproperty float green\nproperty float blue\n"
                            "element face 1\nproperty list uchar int vertex_indices\nend_header\n"
                            "0 0 0 1 0 0\n1 0 0 0 0.5 0\n0 1 0 0 0 1\n0 0 0 0 1 0\n3 3 1 2\n");
  auto welded = read_mesh(dir.file("f.ply"));
  ASSERT_TRUE(welded.ok()) << welded.status().message();
  EXPECT_EQ(welded->vertex_colors, (std::vector<Rgb>{{255, 0, 0}, {0, 128, 0}, {0, 0, 255}}));
  // An OBJ where not every vertex has a colour has none.
  testing_util::write_bytes(dir.file("mixed.obj"), "v 0 0 0 1 0 0\nv 1 0 0\nv 0 1 0 0 0 1\nf 1 2 3\n");
  auto mixed = read_mesh(dir.file("mixed.obj"));
  ASSERT_TRUE(mixed.ok());
  EXPECT_TRUE(mixed->vertex_colors.empty());
  testing_util::write_bytes(dir.file("nan.obj"), "v 0 0 0 1 nan 0\nv 1 0 0 1 0 0\nv 0 1 0 0 0 1\nf 1 2 3\n");
  auto nan = read_mesh(dir.file("nan.obj"));
  ASSERT_FALSE(nan.ok());
  EXPECT_NE(nan.status().message().find("NaN"), std::string::npos) << nan.status().message();
}

}  // namespace
}  // namespace mm
