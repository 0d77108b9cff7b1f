// A.10 post-processing: x/z swap, merge, unique faces, orientation fix.
#include <gtest/gtest.h>

#include <map>
#include <utility>

#include "meshmosaic/tokenizer/tokenizer.h"

namespace mm {
namespace {

double signed_volume(const Mesh& m) {
  double v = 0;
  for (const Face& f : m.faces) v += m.vertices[f[0]].dot(m.vertices[f[1]].cross(m.vertices[f[2]]));
  return v / 6.0;
}

// Every undirected edge used once in each direction.
bool consistently_wound(const Mesh& m) {
  std::map<std::pair<int32_t, int32_t>, int> directed;
  for (const Face& f : m.faces) {
    for (int i = 0; i < 3; ++i) ++directed[{f[i], f[(i + 1) % 3]}];
  }
  for (const auto& [e, n] : directed) {
    if (n != 1) return false;
  }
  return true;
}

Mesh tetrahedron() {
  Mesh m;
  m.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  m.faces = {{0, 2, 1}, {0, 1, 3}, {0, 3, 2}, {1, 2, 3}};
  return m;
}

TEST(Orientation, FlippedFaceOfAClosedMeshIsRepaired) {
  Mesh m = tetrahedron();
  std::swap(m.faces[2][1], m.faces[2][2]);
  ASSERT_FALSE(consistently_wound(m));
  size_t components = 0, closed = 0;
  EXPECT_EQ(fix_orientation(m, &components, &closed), 1u);
  EXPECT_TRUE(consistently_wound(m));
  EXPECT_GT(signed_volume(m), 0.0);
  EXPECT_EQ(components, 1u);
  EXPECT_EQ(closed, 1u);
}

TEST(Orientation, InsideOutClosedMeshIsTurnedOutward) {
  Mesh m = tetrahedron();
  for (Face& f : m.faces) std::swap(f[1], f[2]);
  ASSERT_LT(signed_volume(m), 0.0);
  EXPECT_EQ(fix_orientation(m), 4u);
  EXPECT_TRUE(consistently_wound(m));
  EXPECT_GT(signed_volume(m), 0.0);
}

TEST(Orientation, OpenSurfaceKeepsTheMajorityWinding) {
  // A strip of four triangles, the third one flipped.
  Mesh m;
  m.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {1, 1, 0}, {0, 2, 0}, {1, 2, 0}};
  m.faces = {{0, 1, 2}, {1, 3, 2}, {2, 4, 3}, {3, 5, 4}};
  const std::vector<Face> original = m.faces;
  EXPECT_EQ(fix_orientation(m), 1u);
  EXPECT_EQ(m.faces[0], original[0]);
  EXPECT_EQ(m.faces[1], original[1]);
  EXPECT_EQ(m.faces[2], (Face{2, 3, 4}));
  EXPECT_EQ(m.faces[3], original[3]);
}

TEST(Orientation, NonManifoldAndDegenerateFacesDoNotBreakIt) {
  Mesh m;
  m.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}};
  m.faces = {{0, 1, 2}, {0, 1, 3}, {1, 0, 4}, {2, 2, 3}};  // edge 0-1 has three faces
  size_t components = 0, closed = 0;
  fix_orientation(m, &components, &closed);
  EXPECT_EQ(components, 3u);  // no 2-face edge joins them; the degenerate face is no component
  EXPECT_EQ(closed, 0u);
  EXPECT_EQ(m.faces[3], (Face{2, 2, 3}));
}

TEST(Postprocess, MergesInFirstOccurrenceOrderAndDropsRepeatedFaces) {
  Mesh soup;
  const Vec3 a(0.5, 0, 0), b(0, 0.5, 0), c(0, 0, 0.5), d(0.5, 0.5, 0.5);
  soup.vertices = {b, a, c, a, b, d, c, a, b};
  soup.faces = {{0, 1, 2}, {3, 4, 5}, {6, 7, 8}};  // third = first with the other winding
  PostprocessOptions no_fix;
  no_fix.fix_orientation = false;
  const PostprocessedMesh p = postprocess_decoded(soup, no_fix);
  EXPECT_EQ(p.mesh.vertices, (std::vector<Vec3>{b, a, c, d}));
  EXPECT_EQ(p.mesh.faces, (std::vector<Face>{{0, 1, 2}, {1, 0, 3}}));
  EXPECT_EQ(p.face_source, (std::vector<int32_t>{0, 1}));
  EXPECT_EQ(p.report.merged_vertices, 5u);
  EXPECT_EQ(p.report.duplicate_faces, 1u);
}

TEST(Postprocess, SwapXzIsExplicit) {
  Mesh soup;
  soup.vertices = {{1, 2, 3}, {4, 5, 6}, {7, 8, 9}};
  soup.faces = {{0, 1, 2}};
  EXPECT_EQ(postprocess_decoded(soup).mesh.vertices[0], Vec3(1, 2, 3));
  PostprocessOptions swap;
  swap.swap_xz = true;
  const PostprocessedMesh p = postprocess_decoded(soup, swap);
  EXPECT_EQ(p.mesh.vertices, (std::vector<Vec3>{{3, 2, 1}, {6, 5, 4}, {9, 8, 7}}));
}

TEST(Postprocess, DecodedTetrahedronComesBackClosedAndOutward) {
  auto tok = tokenize(tetrahedron());
  ASSERT_TRUE(tok.ok());
  const PostprocessedMesh p = postprocess_decoded(detokenize(tok->serialization.tokens).soup());
  EXPECT_EQ(p.mesh.vertices.size(), 4u);
  EXPECT_EQ(p.mesh.faces.size(), 4u);
  EXPECT_TRUE(consistently_wound(p.mesh));
  EXPECT_GT(signed_volume(p.mesh), 0.0);
  EXPECT_EQ(p.report.closed_components, 1u);
}

}  // namespace
}  // namespace mm
