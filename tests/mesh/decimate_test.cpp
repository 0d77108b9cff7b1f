// Decimation with the border locked, boundary loops, and the strip that zips two loops
// (mesh/decimate.h, mesh/seams.h).
#include <gtest/gtest.h>

#include <algorithm>
#include <set>

#include "meshmosaic/mesh/decimate.h"
#include "meshmosaic/mesh/preprocess.h"
#include "meshmosaic/mesh/seams.h"
#include "meshmosaic/tokenizer/detokenizer.h"
#include "shapes.h"

namespace mm {
namespace {

// The faces of `mesh` whose centroid has y above `y`, vertices compacted.
Mesh cap(const Mesh& mesh, double y, bool above = true) {
  Mesh out;
  std::vector<int32_t> remap(mesh.vertices.size(), -1);
  for (const Face& f : mesh.faces) {
    const double cy = (mesh.vertices[f[0]].y() + mesh.vertices[f[1]].y() + mesh.vertices[f[2]].y()) / 3;
    if ((cy > y) != above) continue;
    Face g;
    for (int c = 0; c < 3; ++c) {
      int32_t& r = remap[f[c]];
      if (r < 0) r = int32_t(out.vertices.size()), out.vertices.push_back(mesh.vertices[f[c]]);
      g[c] = r;
    }
    out.faces.push_back(g);
  }
  return out;
}

// Border edges as pairs of positions, each pair ordered.
std::set<std::pair<std::array<double, 3>, std::array<double, 3>>> border(const Mesh& m) {
  std::set<std::pair<std::array<double, 3>, std::array<double, 3>>> out;
  for (const auto& [a, b] : open_edges(m)) {
    std::array<double, 3> p{m.vertices[a].x(), m.vertices[a].y(), m.vertices[a].z()};
    std::array<double, 3> q{m.vertices[b].x(), m.vertices[b].y(), m.vertices[b].z()};
    out.insert({std::min(p, q), std::max(p, q)});
  }
  return out;
}

Vec3 area_normal(const Mesh& m) {
  Vec3 n = Vec3::Zero();
  for (size_t f = 0; f < m.faces.size(); ++f) n += face_cross(m, f);
  return n;
}

TEST(Decimate, KeepsTheBorderExactlyAndTheWinding) {
  const Mesh sphere = test_shapes::noisy_sphere(3000);
  const Mesh patch = cap(sphere, 0.3);
  ASSERT_GT(patch.faces.size(), 400u);
  const Decimated d = decimate_with_border_locked(patch, patch.faces.size() / 4);
  ASSERT_TRUE(d.decimated);
  EXPECT_LT(d.mesh.faces.size(), patch.faces.size() / 2);
  EXPECT_EQ(border(d.mesh), border(patch));  // the same border edges, at the same positions
  const EdgeStats edges = edge_stats(d.mesh);
  EXPECT_EQ(edges.non_manifold_edges, 0u);
  EXPECT_EQ(edges.boundary_edges, border(patch).size());
  EXPECT_GT(area_normal(d.mesh).dot(area_normal(patch)), 0.0);  // same side out (the cap faces +y)
  for (const Face& f : d.mesh.faces)
    for (int32_t v : f) ASSERT_LT(size_t(v), d.mesh.vertices.size());
}

TEST(Decimate, AClosedMeshStaysClosedAndASmallOneOrANonManifoldOneIsKept) {
  const Mesh sphere = test_shapes::noisy_sphere(3000);
  const Decimated closed = decimate_with_border_locked(sphere, 300);
  ASSERT_TRUE(closed.decimated);
  EXPECT_LE(closed.mesh.faces.size(), 300u);
  EXPECT_EQ(edge_stats(closed.mesh).boundary_edges, 0u);
  EXPECT_EQ(edge_stats(closed.mesh).non_manifold_edges, 0u);

  const Decimated small = decimate_with_border_locked(sphere, sphere.faces.size());
  EXPECT_FALSE(small.decimated);
  EXPECT_EQ(small.mesh.faces, sphere.faces);

  Mesh fin = sphere;  // a third face on one edge
  fin.vertices.push_back(Vec3(3, 3, 3));
  fin.faces.push_back({sphere.faces[0][0], sphere.faces[0][1], int32_t(fin.vertices.size() - 1)});
  const Decimated kept = decimate_with_border_locked(fin, 100);
  EXPECT_FALSE(kept.decimated);
  EXPECT_EQ(kept.mesh.faces, fin.faces);
}

TEST(Seams, BoundaryLoopsRunWithTheirFaces) {
  const Mesh sphere = test_shapes::noisy_sphere(3000);
  EXPECT_TRUE(boundary_loops(sphere).empty());
  const Mesh top = cap(sphere, 0.3);
  const auto loops = boundary_loops(top);
  ASSERT_EQ(loops.size(), 1u);
  EXPECT_EQ(loops[0].size(), open_edges(top).size());
  // Each loop edge is run in its face's direction.
  std::set<std::pair<int32_t, int32_t>> directed;
  for (const Face& f : top.faces)
    for (int c = 0; c < 3; ++c) directed.insert({f[c], f[(c + 1) % 3]});
  for (size_t i = 0; i < loops[0].size(); ++i)
    EXPECT_TRUE(directed.count({loops[0][i], loops[0][(i + 1) % loops[0].size()]}));
  // A band between two cuts has two loops.
  const Mesh band = cap(cap(sphere, -0.3), 0.3, false);
  EXPECT_EQ(boundary_loops(band).size(), 2u);
}

// Two halves of a sphere made apart (no shared vertex, and one half's border at twice the
// resolution), zipped: the whole is closed, 2-manifold and orientable outwards.
TEST(Seams, ZippingTwoLoopsClosesTheGap) {
  const Mesh sphere = test_shapes::noisy_sphere(3000);
  const Mesh top = cap(sphere, 0.0);
  const Mesh bottom = test_shapes::subdivide(cap(sphere, 0.0, false));
  Mesh both = top;
  const int32_t split = int32_t(both.vertices.size());
  for (const Vec3& v : bottom.vertices) both.vertices.push_back(v);
  for (const Face& f : bottom.faces) both.faces.push_back({f[0] + split, f[1] + split, f[2] + split});
  const auto loops = boundary_loops(both);
  ASSERT_EQ(loops.size(), 2u);
  const auto& a = loops[0][0] < split ? loops[0] : loops[1];
  const auto& b = loops[0][0] < split ? loops[1] : loops[0];
  ASSERT_GT(b.size(), a.size());  // the subdivided border has a vertex more per edge
  const size_t before = both.faces.size();
  zip_loops(both, a, b);
  EXPECT_EQ(both.faces.size(), before + a.size() + b.size());
  const EdgeStats edges = edge_stats(both);
  EXPECT_EQ(edges.boundary_edges, 0u);
  EXPECT_EQ(edges.non_manifold_edges, 0u);
  // The strip is wound like the faces along `a` (both halves face outwards): nothing to flip.
  size_t components = 0, closed = 0;
  EXPECT_EQ(fix_orientation(both, &components, &closed), 0u);
  EXPECT_EQ(components, 1u);
  EXPECT_EQ(closed, 1u);
}

}  // namespace
}  // namespace mm
