// Assembler::add_patch on small hand-made patches: the merge rule, the orientation vote, dropped
// faces and the non-manifold split (docs/pipeline.md, step 4.8).
#include "meshmosaic/pipeline/assemble.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "../mesh/test_util.h"
#include "meshmosaic/mesh/preprocess.h"

namespace mm {
namespace {

const double kRoot3Half = 0.5 * std::sqrt(3.0);

// A unit square in the z = 0 plane from (x0, 0) to (x0 + 1, 1), counter-clockwise seen from +z
// (or clockwise when `reversed`); its four corners are all on its rim.
Mesh unit_square(double x0, bool reversed = false) {
  Mesh m;
  m.vertices = {Vec3(x0, 0, 0), Vec3(x0 + 1, 0, 0), Vec3(x0 + 1, 1, 0), Vec3(x0, 1, 0)};
  m.faces = {{0, 1, 2}, {0, 2, 3}};
  if (reversed)
    for (Face& f : m.faces) std::swap(f[1], f[2]);
  return m;
}

// Faces of `assembler` made by the patch with this id, as corner positions.
std::vector<std::array<Vec3, 3>> faces_of_patch(const Assembler& assembler, int32_t id) {
  const Mesh m = assembler.mesh();
  std::vector<std::array<Vec3, 3>> out;
  for (size_t f = 0; f < m.faces.size(); ++f)
    if (assembler.face_patch()[f] == id)
      out.push_back({m.vertices[m.faces[f][0]], m.vertices[m.faces[f][1]], m.vertices[m.faces[f][2]]});
  return out;
}

bool has_vertex_at(const Mesh& m, const Vec3& p) {
  return std::any_of(m.vertices.begin(), m.vertices.end(), [&](const Vec3& v) { return (v - p).norm() < 1e-12; });
}

// The second square is lifted off the plane by `lift` (its left corners are its seam with the
// first): they merge exactly when lift <= c_b * sqrt(3)/2 + e(u), e(u) = c_a * sqrt(3)/2 + |t_a|.
struct SeamCase {
  double lift;
  bool merges;
};

TEST(Assembler, MergeRadiusIsHalfCellDiagonalPlusTheTargetsBound) {
  const double cell_a = 0.01, cell_b = 0.02;
  const Vec3 translation_a(0, 0, 0.004);
  const double bound = kRoot3Half * cell_b + kRoot3Half * cell_a + translation_a.norm();
  for (const SeamCase& sc : {SeamCase{0.999 * bound, true}, SeamCase{1.001 * bound, false}}) {
    Assembler assembler;
    const AssembleReport a = assembler.add_patch(unit_square(0), 0, {}, cell_a, translation_a);
    EXPECT_EQ(a.added_faces, 2u);
    EXPECT_EQ(a.merged_vertices, 0u);
    Mesh b = unit_square(1);
    // Measured from where the first square's corners were placed (moved by its translation).
    for (Vec3& v : b.vertices) v.z() = translation_a.z() + sc.lift;
    b.vertices[1].x() = b.vertices[2].x() = 5;  // right corners far from everything
    const AssembleReport r = assembler.add_patch(b, 1, {0, 1}, cell_b, Vec3(0, 0, 0.5 * cell_b));
    const Mesh m = assembler.mesh();
    const EdgeStats edges = edge_stats(m);
    if (sc.merges) {
      EXPECT_EQ(r.merged_vertices, 2u);
      EXPECT_EQ(m.n_vertices(), 6u);
      EXPECT_EQ(edges.boundary_edges, 6u);  // the seam edge is shared
    } else {
      EXPECT_EQ(r.merged_vertices, 0u);
      EXPECT_EQ(m.n_vertices(), 8u);
      EXPECT_EQ(edges.boundary_edges, 8u);
    }
    EXPECT_EQ(r.added_faces, 2u);
    EXPECT_EQ(r.split_faces, 0u);
  }
}

TEST(Assembler, UnmatchedVerticesMoveByTheTranslation) {
  Assembler assembler;
  assembler.add_patch(unit_square(0), 0, {}, 0.01, Vec3::Zero());
  const Vec3 translation(0.001, -0.002, 0.003);
  assembler.add_patch(unit_square(1), 1, {0, 1}, 0.01, translation);
  const Mesh m = assembler.mesh();
  ASSERT_EQ(m.n_vertices(), 6u);
  EXPECT_TRUE(has_vertex_at(m, Vec3(1, 0, 0)));  // merged corners stay where they were
  EXPECT_TRUE(has_vertex_at(m, Vec3(1, 1, 0)));
  EXPECT_TRUE(has_vertex_at(m, Vec3(2, 0, 0) + translation));
  EXPECT_TRUE(has_vertex_at(m, Vec3(2, 1, 0) + translation));
}

TEST(Assembler, OnlySeamFacesCornersAreCandidates) {
  Assembler assembler;
  assembler.add_patch(unit_square(0), 0, {}, 0.01, Vec3::Zero());
  // Face 1 of the first square does not touch (1, 0, 0): only (1, 1, 0) can be merged into.
  const AssembleReport r = assembler.add_patch(unit_square(1), 1, {1}, 0.01, Vec3::Zero());
  EXPECT_EQ(r.merged_vertices, 1u);
  EXPECT_EQ(assembler.mesh().n_vertices(), 7u);
}

// A fan of six triangles around a centre: the centre is interior, the six others on the rim.
Mesh hexagon_fan(const Vec3& centre, double radius) {
  Mesh m;
  m.vertices.push_back(centre);
  for (int k = 0; k < 6; ++k)
    m.vertices.push_back(centre + radius * Vec3(std::cos(k * M_PI / 3), std::sin(k * M_PI / 3), 0));
  for (int k = 0; k < 6; ++k) m.faces.push_back({0, 1 + k, 1 + (k + 1) % 6});
  return m;
}

TEST(Assembler, InteriorVerticesNeverMerge) {
  const double cell = 0.01;
  {
    // A generated vertex inside its patch, on top of an assembled rim vertex.
    Assembler assembler;
    assembler.add_patch(unit_square(0), 0, {}, cell, Vec3::Zero());
    const AssembleReport r =
        assembler.add_patch(hexagon_fan(Vec3(1, 0, 0.1 * cell), 0.5), 1, {0, 1}, cell, Vec3::Zero());
    EXPECT_EQ(r.merged_vertices, 0u);
    EXPECT_EQ(assembler.mesh().n_vertices(), 4u + 7u);
  }
  {
    // A generated rim vertex on top of an assembled vertex that faces surround.
    Assembler assembler;
    assembler.add_patch(hexagon_fan(Vec3(0, 0, 0), 0.5), 0, {}, cell, Vec3::Zero());
    Mesh b;
    b.vertices = {Vec3(0, 0, 0.1 * cell), Vec3(0, 0, 3), Vec3(0, 1, 3)};
    b.faces = {{0, 1, 2}};
    std::vector<int32_t> all(6);
    for (int f = 0; f < 6; ++f) all[f] = f;
    const AssembleReport r = assembler.add_patch(b, 1, all, cell, Vec3::Zero());
    EXPECT_EQ(r.merged_vertices, 0u);
    EXPECT_EQ(assembler.mesh().n_vertices(), 7u + 3u);
  }
}

TEST(Assembler, MatchingIsOneToOneNearestFirst) {
  const double cell = 0.01;
  const double bound = 2 * kRoot3Half * cell;
  {
    // Two generated rim vertices near one assembled vertex: only the nearer merges, although the
    // farther comes first in the patch.
    Assembler assembler;
    assembler.add_patch(unit_square(0), 0, {}, cell, Vec3::Zero());
    const Vec3 far(1, 0, 0.6 * bound), near(1, 0, -0.2 * bound);
    Mesh b;
    b.vertices = {far, Vec3(3, -2, 0), near};
    b.faces = {{0, 1, 2}};
    const AssembleReport r = assembler.add_patch(b, 1, {0, 1}, cell, Vec3::Zero());
    EXPECT_EQ(r.merged_vertices, 1u);
    const Mesh m = assembler.mesh();
    EXPECT_TRUE(has_vertex_at(m, far));
    EXPECT_FALSE(has_vertex_at(m, near));
    EXPECT_EQ(r.degenerate_faces, 0u);  // one merge per assembled vertex: the face keeps 3 corners
  }
  {
    // One generated rim vertex near two assembled ones: it merges into the nearer, although the
    // farther has the lower index.
    Assembler assembler;
    Mesh a;
    a.vertices = {Vec3(0, 0, 0), Vec3(0, 0.5 * bound, 0), Vec3(-1, 0, 0)};
    a.faces = {{0, 1, 2}};
    assembler.add_patch(a, 0, {}, cell, Vec3::Zero());
    Mesh b;
    b.vertices = {Vec3(0, 0.4 * bound, 0.1 * bound), Vec3(1, 0, 0), Vec3(1, 1, 0)};
    b.faces = {{0, 1, 2}};
    const AssembleReport r = assembler.add_patch(b, 1, {0}, cell, Vec3::Zero());
    EXPECT_EQ(r.merged_vertices, 1u);
    const auto faces = faces_of_patch(assembler, 1);
    ASSERT_EQ(faces.size(), 1u);
    EXPECT_TRUE(std::any_of(faces[0].begin(), faces[0].end(), [&](const Vec3& v) { return v == a.vertices[1]; }));
  }
}

TEST(Assembler, PatchWithTheOtherWindingIsFlipped) {
  for (const bool reversed : {false, true}) {
    Assembler assembler;
    EXPECT_FALSE(assembler.add_patch(unit_square(0), 0, {}, 0.01, Vec3::Zero()).flipped);
    const AssembleReport r = assembler.add_patch(unit_square(1, reversed), 1, {0, 1}, 0.01, Vec3::Zero());
    EXPECT_EQ(r.flipped, reversed);
    EXPECT_EQ(r.merged_vertices, 2u);
    EXPECT_EQ(r.split_faces, 0u);
    // Either way the result is wound as the first patch: front side up.
    for (const auto& t : faces_of_patch(assembler, 1)) EXPECT_GT((t[1] - t[0]).cross(t[2] - t[0]).z(), 0);
    EXPECT_EQ(edge_stats(assembler.mesh()).boundary_edges, 6u);
  }
}

TEST(Assembler, RepeatedFacesAreDropped) {
  for (const bool reversed : {false, true}) {
    // The second patch re-emits the first square's faces (either winding) and adds one beside.
    Assembler assembler;
    assembler.add_patch(unit_square(0), 0, {}, 0.01, Vec3::Zero());
    Mesh b = unit_square(0, reversed);
    b.vertices.push_back(Vec3(2, 0.5, 0));
    b.faces.push_back(reversed ? Face{1, 2, 4} : Face{1, 4, 2});
    const AssembleReport r = assembler.add_patch(b, 1, {0, 1}, 0.01, Vec3::Zero());
    EXPECT_EQ(r.merged_vertices, 4u);
    EXPECT_EQ(r.duplicate_faces, 2u);
    EXPECT_EQ(r.added_faces, 1u);
    EXPECT_EQ(r.split_faces, 0u);
    const Mesh m = assembler.mesh();
    EXPECT_EQ(m.n_faces(), 3u);
    EXPECT_EQ(testing_util::count_duplicate_faces(m), 0u);
    EXPECT_EQ(edge_stats(m).boundary_edges, 5u);
  }
}

TEST(Assembler, FaceWithTwoMergedCornersIsDropped) {
  // The decoder merges corners that fall in one cell: the face keeps a repeated index.
  Assembler assembler;
  Mesh p = unit_square(0);
  p.faces.push_back({1, 1, 2});
  const AssembleReport r = assembler.add_patch(p, 0, {}, 0.01, Vec3::Zero());
  EXPECT_EQ(r.degenerate_faces, 1u);
  EXPECT_EQ(r.added_faces, 2u);
  EXPECT_EQ(r.split_faces, 0u);
  EXPECT_EQ(assembler.n_faces(), 2u);
  EXPECT_EQ(assembler.face_patch().size(), 2u);
}

TEST(Assembler, ZeroAreaFaceWithDistinctCornersIsKept) {
  // A sliver whose corners fell on one grid line: flat, but it closes the surface around it.
  Assembler assembler;
  Mesh p;
  p.vertices = {Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(2, 0, 0), Vec3(1, 1, 0)};
  p.faces = {{0, 1, 3}, {1, 2, 3}, {0, 2, 1}};
  const AssembleReport r = assembler.add_patch(p, 0, {}, 0.01, Vec3::Zero());
  EXPECT_EQ(r.added_faces, 3u);
  EXPECT_EQ(assembler.mesh().n_faces(), 3u);
}

// Two squares on the edge (0,0,0)-(1,0,0), one above the plane y = 0 and one below.
Mesh two_squares_on_an_edge() {
  Mesh m;
  m.vertices = {Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(1, 1, 0), Vec3(0, 1, 0), Vec3(1, -1, 0), Vec3(0, -1, 0)};
  m.faces = {{0, 1, 2}, {0, 2, 3}, {1, 0, 5}, {1, 5, 4}};
  return m;
}

TEST(Assembler, NonManifoldEdgeFaceGoesOnItsOwnCorners) {
  Assembler assembler;
  assembler.add_patch(two_squares_on_an_edge(), 0, {}, 0.01, Vec3::Zero());
  // A fin: a third face on the edge both squares already use.
  Mesh fin;
  fin.vertices = {Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(0.5, 0, 1)};
  fin.faces = {{0, 1, 2}};
  const AssembleReport r = assembler.add_patch(fin, 1, {0, 1, 2, 3}, 0.01, Vec3::Zero());
  EXPECT_EQ(r.merged_vertices, 2u);
  EXPECT_EQ(r.split_faces, 1u);
  EXPECT_EQ(r.added_faces, 1u);
  const Mesh m = assembler.mesh();
  EXPECT_EQ(m.n_faces(), 5u);
  // 6 + three copies; the fin's own top vertex is used by no face and left out.
  EXPECT_EQ(m.n_vertices(), 9u);
  const EdgeStats edges = edge_stats(m);
  EXPECT_EQ(edges.non_manifold_edges, 0u);
  EXPECT_EQ(edges.boundary_edges, 6u + 3u);
  const auto faces = faces_of_patch(assembler, 1);
  ASSERT_EQ(faces.size(), 1u);
  EXPECT_TRUE(std::any_of(faces[0].begin(), faces[0].end(), [](const Vec3& v) { return v == Vec3(0.5, 0, 1); }));
}

TEST(Assembler, NonManifoldVertexFaceGoesOnItsOwnCorners) {
  // A face at the centre of a closed fan, as a patch with two fans at one vertex gives.
  Assembler assembler;
  Mesh p = hexagon_fan(Vec3::Zero(), 1);
  p.vertices.push_back(Vec3(0, 0, 1));
  p.vertices.push_back(Vec3(0, 1, 1));
  p.faces.push_back({0, 7, 8});
  const AssembleReport r = assembler.add_patch(p, 0, {}, 0.01, Vec3::Zero());
  EXPECT_EQ(r.added_faces, 7u);
  EXPECT_EQ(r.split_faces, 1u);
  const Mesh m = assembler.mesh();
  EXPECT_EQ(m.n_vertices(), 7u + 3u);  // the fan and the three copies (the far corners are left out)
  EXPECT_EQ(edge_stats(m).boundary_edges, 6u + 3u);
}

TEST(Assembler, FaceOnSplitCopiesIsAFaceToo) {
  // A later patch merging into the copies of a split face and emitting it again (the other way
  // round, which the half-edge mesh would accept) repeats it.
  Assembler assembler;
  assembler.add_patch(two_squares_on_an_edge(), 0, {}, 0.01, Vec3::Zero());
  Mesh fin;
  fin.vertices = {Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(0.5, 0, 1)};
  fin.faces = {{0, 1, 2}};
  ASSERT_EQ(assembler.add_patch(fin, 1, {0, 1, 2, 3}, 0.01, Vec3::Zero()).split_faces, 1u);
  Mesh again = fin;
  again.faces = {{0, 2, 1}};
  const AssembleReport r = assembler.add_patch(again, 2, {4}, 0.01, Vec3::Zero());  // face 4: the fin
  EXPECT_EQ(r.merged_vertices, 3u);
  EXPECT_EQ(r.duplicate_faces, 1u);
  EXPECT_EQ(r.added_faces, 0u);
  EXPECT_EQ(testing_util::count_duplicate_faces(assembler.mesh()), 0u);
}

}  // namespace
}  // namespace mm
