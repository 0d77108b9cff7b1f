// score_patch_fit: a mesh against itself, against its quantized, shifted, holed and halved copies,
// the fit figure, the border rule on a hand-made square, the infinite cases and thread-count independence.
#include "meshmosaic/pipeline/fit.h"

#include <gtest/gtest.h>
#include <omp.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <limits>
#include <vector>

#include "../mesh/shapes.h"
#include "meshmosaic/mesh/preprocess.h"

namespace mm {
namespace {

Vec3 centroid(const Mesh& m, size_t f) {
  const Face& t = m.faces[f];
  return (m.vertices[t[0]] + m.vertices[t[1]] + m.vertices[t[2]]) / 3.0;
}

// The faces of `mesh` that keep(face index) accepts, with only the vertices they use.
template <class Keep>
Mesh keep_faces(const Mesh& mesh, Keep keep) {
  Mesh out;
  std::vector<int32_t> remap(mesh.vertices.size(), -1);
  for (size_t f = 0; f < mesh.faces.size(); ++f) {
    if (!keep(f)) continue;
    Face g{};
    for (int k = 0; k < 3; ++k) {
      const int32_t v = mesh.faces[f][k];
      if (remap[v] < 0) {
        remap[v] = static_cast<int32_t>(out.vertices.size());
        out.vertices.push_back(mesh.vertices[v]);
      }
      g[k] = remap[v];
    }
    out.faces.push_back(g);
  }
  return out;
}

// The scan-like sphere (about 3900 faces) and its upper half (about 1950), both in the half's
// local frame: the half is open along its equator, which is its whole border.
struct Sphere {
  Mesh closed, half;
};
Sphere sphere_in_frame() {
  Sphere s;
  s.closed = test_shapes::noisy_sphere(3900);
  s.half = keep_faces(s.closed, [&](size_t f) { return centroid(s.closed, f).z() > 0; });
  const SimilarityTransform frame = normalization_transform(bounding_box(s.half));
  apply_transform(s.closed, frame);
  apply_transform(s.half, frame);
  return s;
}

// Every vertex moved to the nearest cell centre of the model's grid (512 levels over [-1, 1]).
Mesh quantized(Mesh m) {
  const double cell = 2.0 / 512;
  for (Vec3& v : m.vertices)
    for (int axis = 0; axis < 3; ++axis) {
      const double i = std::clamp(std::floor((v[axis] + 1) / cell), 0.0, 511.0);
      v[axis] = -1 + (i + 0.5) * cell;
    }
  return m;
}

// The patch as the model could give it back: on the grid, and its faces in another order, so that
// its samples are not the patch's own (the same seed would otherwise pick the same barycentric
// points on nearly the same faces, which a generated mesh never does).
Mesh regenerated(const Mesh& patch) {
  Mesh m = quantized(patch);
  std::reverse(m.faces.begin(), m.faces.end());
  return m;
}

Mesh translated(Mesh m, const Vec3& by) {
  for (Vec3& v : m.vertices) v += by;
  return m;
}

// The half sphere without the faces whose centroid lies within 0.3 of its pole: a hole far
// from its equator.
Mesh holed(const Mesh& half) {
  double top = -INFINITY;
  for (const Vec3& v : half.vertices) top = std::max(top, v.z());
  const Vec3 pole(0, 0, top);
  return keep_faces(half, [&](size_t f) { return (centroid(half, f) - pole).norm() > 0.3; });
}

TEST(Fit, MeshAgainstItselfScoresZero) {
  // Closed: no open edge at all.
  const Mesh torus = test_shapes::torus(32, 16, 7);
  const PatchFit closed = score_patch_fit(torus, torus);
  EXPECT_EQ(closed.chamfer, 0.0);  // same seed, same mesh: the very same samples
  EXPECT_EQ(closed.score, 0.0);
  EXPECT_NEAR(closed.normal_agreement, 1.0, 1e-12);
  EXPECT_EQ(closed.open_edges, 0u);
  EXPECT_EQ(closed.open_edges_inside, 0u);

  // Open: every open edge is a border edge of the patch, so none is inside.
  const Mesh half = sphere_in_frame().half;
  const PatchFit open = score_patch_fit(half, half);
  EXPECT_EQ(open.chamfer, 0.0);
  EXPECT_EQ(open.candidate_to_patch, 0.0);
  EXPECT_EQ(open.patch_to_candidate, 0.0);
  EXPECT_EQ(open.score, 0.0);
  EXPECT_NEAR(open.normal_agreement, 1.0, 1e-12);
  EXPECT_EQ(open.open_edges, edge_stats(half).boundary_edges);
  EXPECT_GT(open.open_edges, 50u);
  EXPECT_EQ(open.open_edges_inside, 0u);
}

TEST(Fit, QuantizedBeatsShiftedAndHoled) {
  const Mesh patch = sphere_in_frame().half;
  const size_t border = edge_stats(patch).boundary_edges;
  const PatchFit grid = score_patch_fit(regenerated(patch), patch);
  const PatchFit shifted = score_patch_fit(translated(patch, Vec3(0.1, 0, 0)), patch);
  const Mesh hole_mesh = holed(patch);
  const PatchFit hole = score_patch_fit(hole_mesh, patch);

  // Quantization moves the border by under a cell: nothing is inside.
  EXPECT_EQ(grid.open_edges, border);
  EXPECT_EQ(grid.open_edges_inside, 0u);
  // Not 1: the sphere's jitter tilts neighbouring faces, and a sample's NN is often on another.
  EXPECT_GT(grid.normal_agreement, 0.9);

  EXPECT_LT(4 * grid.score, shifted.score);
  EXPECT_LT(2 * grid.chamfer, shifted.chamfer);
  EXPECT_LT(grid.score, hole.score);
  EXPECT_GT(hole.patch_to_candidate, grid.patch_to_candidate);  // the hole's area is missing

  // The hole's rim is inside, the equator is not.
  const size_t rim = edge_stats(hole_mesh).boundary_edges - border;
  EXPECT_GT(rim, 10u);
  EXPECT_EQ(hole.open_edges, border + rim);
  EXPECT_EQ(hole.open_edges_inside, rim);
  EXPECT_DOUBLE_EQ(hole.score, hole.chamfer + 0.002 * double(rim));
}

// The fit figure: 1 for the mesh itself, near 1 on the grid (its faces tilt from the jittered
// sphere's, and their samples are others), F1 times the share of face sides that are not holes,
// and far down for a shift of 4 match distances.
TEST(Fit, FitIsTheF1LessTheHoles) {
  const Mesh patch = sphere_in_frame().half;
  const PatchFit self = score_patch_fit(patch, patch);
  EXPECT_EQ(self.fit, 1.0);
  EXPECT_EQ(self.f1, 1.0);
  const PatchFit grid = score_patch_fit(regenerated(patch), patch);
  EXPECT_GT(grid.fit, 0.9);
  EXPECT_EQ(grid.fit, grid.f1);  // no hole
  const PatchFit shifted = score_patch_fit(translated(patch, Vec3(0.2, 0, 0)), patch);
  EXPECT_LT(shifted.fit, 0.5);
  EXPECT_LT(shifted.precision, 0.5);
  EXPECT_LT(shifted.recall, 0.5);
  const Mesh hole_mesh = holed(patch);
  const PatchFit hole = score_patch_fit(hole_mesh, patch);
  EXPECT_LT(hole.recall, grid.recall);  // the hole's area is missing
  EXPECT_DOUBLE_EQ(hole.fit, hole.f1 * (1 - double(hole.open_edges_inside) / double(3 * hole_mesh.faces.size())));
  EXPECT_LT(hole.fit, grid.fit);
  // A soup (every face on its own) is nearly all holes, wherever its faces lie.
  Mesh soup;
  for (const Face& f : patch.faces) {
    const int32_t base = int32_t(soup.vertices.size());
    for (int c = 0; c < 3; ++c) soup.vertices.push_back(patch.vertices[f[c]]);
    soup.faces.push_back({base, base + 1, base + 2});
  }
  EXPECT_LT(score_patch_fit(soup, patch).fit, 0.1);
  EXPECT_TRUE(better_fit(grid, hole));
  EXPECT_FALSE(better_fit(hole, grid));
}

// Matching asks for an agreeing normal: flipped ones agree (orientation is not judged; the flipped
// square's samples are others, and a few near the corners miss), normals across do not.
TEST(Fit, MatchingNeedsTheNormalsToAgreeUpToSign) {
  Mesh square;
  square.vertices = {Vec3(-0.9, -0.9, 0), Vec3(0.9, -0.9, 0), Vec3(0.9, 0.9, 0), Vec3(-0.9, 0.9, 0)};
  square.faces = {{0, 1, 2}, {0, 2, 3}};
  Mesh flipped = square;
  for (Face& f : flipped.faces) std::swap(f[1], f[2]);
  EXPECT_GT(score_patch_fit(flipped, square).fit, 0.99);
  // A thin upright strip on the square's diagonal: within the distance, its normal across.
  Mesh wall;
  wall.vertices = {Vec3(-0.9, -0.9, 0), Vec3(0.9, 0.9, 0), Vec3(0.9, 0.9, 0.01), Vec3(-0.9, -0.9, 0.01)};
  wall.faces = {{0, 1, 2}, {0, 2, 3}};
  const PatchFit across = score_patch_fit(wall, square);
  EXPECT_EQ(across.precision, 0.0);
}

TEST(Fit, MissingHalfScoresWorse) {
  const Mesh patch = sphere_in_frame().half;
  const PatchFit full = score_patch_fit(regenerated(patch), patch);
  const Mesh half_mesh = keep_faces(patch, [&](size_t f) { return centroid(patch, f).x() < 0; });
  const PatchFit half = score_patch_fit(half_mesh, patch);
  EXPECT_GT(half.score, full.score);
  // What is there lies on the patch; what is missing shows on the patch's side.
  EXPECT_GT(half.patch_to_candidate, 5 * half.candidate_to_patch);
  EXPECT_GT(half.patch_to_candidate, 5 * full.patch_to_candidate);
  EXPECT_GT(half.open_edges_inside, 0u);  // the cut across the middle
}

// One triangle: its edge (m - t, m + t) has midpoint m on the square's plane, its apex is high
// above the square, so its two other edges are always inside.
Mesh triangle_with_edge_at(const Vec3& m, const Vec3& t) {
  Mesh tri;
  tri.vertices = {m - t, m + t, Vec3(0, 0, 0.5)};
  tri.faces = {{0, 1, 2}};
  return tri;
}

TEST(Fit, BorderDistanceIsToTheBorderSegments) {
  // Two triangles over [-0.95, 0.95]^2: four border sides, and the diagonal from corner 0 to corner 2 that is
  // not border.
  Mesh square;
  square.vertices = {Vec3(-0.95, -0.95, 0), Vec3(0.95, -0.95, 0), Vec3(0.95, 0.95, 0), Vec3(-0.95, 0.95, 0)};
  square.faces = {{0, 1, 2}, {0, 2, 3}};
  const Vec3 along_y(0, 0.1, 0), along_corner(0.05, -0.05, 0);
  struct Case {
    Vec3 midpoint, tangent;
    size_t inside;
  };
  const Case cases[] = {
      {Vec3(-0.95 + 0.029, 0.2, 0), along_y, 2},         // 0.029 from the left side
      {Vec3(-0.95 + 0.031, 0.2, 0), along_y, 3},         // 0.031
      {Vec3(-0.95 - 0.02, -0.95 - 0.02, 0), along_corner, 2},  // outside the corner, 0.0283 from it
      {Vec3(-0.95 - 0.022, -0.95 - 0.022, 0), along_corner, 3},  // 0.0311
      {Vec3(0.3, 0.31, 0), along_corner, 3},                // 0.007 from the diagonal, which is no border
  };
  for (const Case& c : cases) {
    const PatchFit fit = score_patch_fit(triangle_with_edge_at(c.midpoint, c.tangent), square);
    EXPECT_EQ(fit.open_edges, 3u);
    EXPECT_EQ(fit.open_edges_inside, c.inside) << c.midpoint.transpose();
    EXPECT_TRUE(std::isfinite(fit.score));
  }

  // A closed patch has no border: every open edge is inside.
  const Sphere s = sphere_in_frame();
  const PatchFit half_of_closed = score_patch_fit(s.half, s.closed);
  EXPECT_GT(half_of_closed.open_edges, 50u);
  EXPECT_EQ(half_of_closed.open_edges_inside, half_of_closed.open_edges);
}

TEST(Fit, NothingToSampleIsInfinite) {
  const double infinity = std::numeric_limits<double>::infinity();
  const Mesh patch = sphere_in_frame().half;

  const PatchFit empty = score_patch_fit(Mesh{}, patch);
  EXPECT_EQ(empty.score, infinity);
  EXPECT_EQ(empty.chamfer, infinity);
  EXPECT_EQ(empty.normal_agreement, 0.0);
  EXPECT_EQ(empty.fit, 0.0);
  EXPECT_EQ(empty.open_edges, 0u);

  // Collinear corners: a face, no area; its edges still count.
  Mesh flat;
  flat.vertices = {Vec3(0, 0, 0), Vec3(0.1, 0, 0), Vec3(0.2, 0, 0)};
  flat.faces = {{0, 1, 2}};
  const PatchFit zero_area = score_patch_fit(flat, patch);
  EXPECT_EQ(zero_area.score, infinity);
  EXPECT_EQ(zero_area.chamfer, infinity);
  EXPECT_EQ(zero_area.normal_agreement, 0.0);
  EXPECT_EQ(zero_area.open_edges, 3u);
  EXPECT_EQ(zero_area.open_edges_inside, 3u);

  const PatchFit no_patch = score_patch_fit(patch, Mesh{});
  EXPECT_EQ(no_patch.score, infinity);
  EXPECT_EQ(no_patch.chamfer, infinity);
}

uint64_t bits(double x) { return std::bit_cast<uint64_t>(x); }

TEST(Fit, SameAtOneAndTwoThreads) {
  const Mesh patch = sphere_in_frame().half;
  const Mesh candidate = holed(regenerated(patch));
  const int saved = omp_get_max_threads();
  omp_set_num_threads(1);
  const PatchFit one = score_patch_fit(candidate, patch);
  omp_set_num_threads(2);
  const PatchFit two = score_patch_fit(candidate, patch);
  omp_set_num_threads(saved);
  EXPECT_EQ(bits(one.chamfer), bits(two.chamfer));
  EXPECT_EQ(bits(one.candidate_to_patch), bits(two.candidate_to_patch));
  EXPECT_EQ(bits(one.patch_to_candidate), bits(two.patch_to_candidate));
  EXPECT_EQ(bits(one.normal_agreement), bits(two.normal_agreement));
  EXPECT_EQ(bits(one.score), bits(two.score));
  EXPECT_EQ(bits(one.fit), bits(two.fit));
  EXPECT_EQ(one.open_edges, two.open_edges);
  EXPECT_EQ(one.open_edges_inside, two.open_edges_inside);
  EXPECT_GT(one.open_edges_inside, 0u);
  EXPECT_GT(one.chamfer, 0.0);
}

}  // namespace
}  // namespace mm
