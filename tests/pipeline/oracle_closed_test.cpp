// Property of the oracle self-test: a closed, clean input whose vertices no patch grid can merge
// comes back closed (no boundary, no non-manifold edge) with every one of its faces. Inputs are
// generated: subdivided, noisy, with slivers and with near-duplicate vertices, at several patch
// sizes, segmentations and seeds.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "../mesh/shapes.h"
#include "../mesh/test_util.h"
#include "meshmosaic/core/random.h"
#include "meshmosaic/mesh/io.h"
#include "meshmosaic/mesh/preprocess.h"
#include "meshmosaic/pipeline/run.h"

namespace mm {
namespace {

using test_shapes::subdivide;

double shortest_edge(const Mesh& m) {
  double shortest = 1e300;
  for (const Face& f : m.faces)
    for (int k = 0; k < 3; ++k) shortest = std::min(shortest, (m.vertices[f[k]] - m.vertices[f[(k + 1) % 3]]).norm());
  return shortest;
}

// One cell of the whole shape's 512^3 grid; no patch's cell is larger.
double shape_cell(const Mesh& m) { return 2.0 / 512 * bounding_box(m).extent().maxCoeff() / 1.9; }

// Every coordinate moved by up to `fraction` of the shortest edge.
Mesh with_noise(Mesh m, double fraction, uint64_t seed) {
  Rng rng(seed);
  const double amount = fraction * shortest_edge(m);
  for (Vec3& v : m.vertices)
    for (int a = 0; a < 3; ++a) v[a] += amount * (2 * rng.uniform() - 1);
  return m;
}

// `count` faces (a, b, c) split at p, just off the middle of ab towards c, into the sliver
// (a, b, p), (b, c, p) and (c, a, p). The sliver is 1e-4 of the face high: on a patch's grid p
// often lands on the line through the cells of a and b, and the sliver's area is exactly zero.
Mesh with_slivers(Mesh m, int count, uint64_t seed) {
  Rng rng(seed);
  const size_t stride = m.faces.size() / count;
  for (int s = 0; s < count; ++s) {
    const Face t = m.faces[s * stride];
    const Vec3 q = m.vertices[t[0]] + (0.35 + 0.3 * rng.uniform()) * (m.vertices[t[1]] - m.vertices[t[0]]);
    const int32_t p = static_cast<int32_t>(m.vertices.size());
    m.vertices.push_back(q + 1e-4 * (m.vertices[t[2]] - q));
    m.faces[s * stride] = {t[0], t[1], p};
    m.faces.push_back({t[1], t[2], p});
    m.faces.push_back({t[2], t[0], p});
  }
  return m;
}

// `count` edges split `distance` away from one of their ends (the two faces on each into four): a
// vertex close to another.
Mesh with_near_duplicates(Mesh m, int count, double distance) {
  const size_t stride = m.faces.size() / count;
  for (int s = 0; s < count; ++s) {
    const size_t f = s * stride + stride / 2;
    const Face t = m.faces[f];
    const int32_t a = t[0], b = t[1], c = t[2];
    // The other face on the edge runs b -> a (the input is closed and consistently wound).
    const auto corner_of_ba = [&](size_t h) {
      for (int i = 0; i < 3; ++i)
        if (m.faces[h][i] == b && m.faces[h][(i + 1) % 3] == a) return i;
      return -1;
    };
    size_t g = 0;
    while (corner_of_ba(g) < 0) ++g;
    const int32_t e = m.faces[g][(corner_of_ba(g) + 2) % 3];
    const Vec3 ab = m.vertices[b] - m.vertices[a];
    const int32_t p = static_cast<int32_t>(m.vertices.size());
    m.vertices.push_back(m.vertices[a] + distance / ab.norm() * ab);
    m.faces[f] = {a, p, c};
    m.faces.push_back({p, b, c});
    m.faces[g] = {b, p, e};
    m.faces.push_back({p, a, e});
  }
  return m;
}

double closest_vertices(const Mesh& m) {
  std::vector<Vec3> v = m.vertices;
  std::sort(v.begin(), v.end(), [](const Vec3& p, const Vec3& q) { return p.x() < q.x(); });
  double best = 1e300;
  for (size_t i = 0; i < v.size(); ++i)
    for (size_t j = i + 1; j < v.size() && v[j].x() - v[i].x() < best; ++j) best = std::min(best, (v[j] - v[i]).norm());
  return best;
}

struct Shape {
  std::string name;
  Mesh mesh;
};

struct RunCase {
  const char* segment;
  int patch_faces;  // 0: the oracle's default (2000)
  uint64_t seed;
};

TEST(OracleClosed, ClosedInputsComeBackClosedWithEveryFace) {
  testing_util::TempDir dir;
  auto boat = read_mesh(testing_util::data_path("boat.obj"));
  auto bunny = read_mesh(testing_util::data_path("bunny.obj"));
  ASSERT_TRUE(boat.ok() && bunny.ok());
  const Mesh ball = test_shapes::icosphere(3);
  const Mesh ring = test_shapes::torus(40, 20, 3);
  // Axis-parallel edges (the boat's) give slivers that flatten exactly on the grid.
  const std::vector<Shape> shapes = {
      {"boat subdivided, slivers", with_slivers(subdivide(*boat), 24, 1)},
      {"torus noisy, near duplicates", with_near_duplicates(with_noise(ring, 0.15, 2), 12, 2.5 * shape_cell(ring))},
      {"sphere, slivers, near duplicates",
       with_near_duplicates(with_slivers(ball, 16, 3), 12, 2.5 * shape_cell(ball))},
      {"bunny noisy, slivers", with_slivers(with_noise(*bunny, 0.1, 4), 16, 5)},
  };
  const RunCase runs[] = {{"auto", 16, 0}, {"auto", 60, 0}, {"auto", 0, 0}, {"random", 40, 1}, {"random", 150, 2}};
  for (const Shape& shape : shapes) {
    // The property's premise: closed and clean, and no two vertices can share a cell of any grid.
    Mesh cleaned = shape.mesh;
    const CleanReport clean = clean_mesh(cleaned);
    ASSERT_EQ(cleaned.n_faces(), shape.mesh.n_faces()) << shape.name;
    ASSERT_EQ(clean.edges.boundary_edges, 0u) << shape.name;
    ASSERT_EQ(clean.edges.non_manifold_edges, 0u) << shape.name;
    ASSERT_GT(closest_vertices(shape.mesh), std::sqrt(3.0) * shape_cell(shape.mesh)) << shape.name;
    const std::string path = dir.file("in.ply");
    ASSERT_TRUE(write_mesh(path, shape.mesh).ok());
    for (const RunCase& run : runs) {
      RunOptions o;
      o.input_path = path;
      o.write_output = false;
      o.oracle = true;
      o.segment = run.segment;
      o.patch_faces = run.patch_faces;
      o.seed = run.seed;
      auto report = run_meshmosaic(o);
      const std::string what = shape.name + ", --segment " + run.segment + " --patch-faces " +
                               std::to_string(run.patch_faces) + " --seed " + std::to_string(run.seed);
      ASSERT_TRUE(report.ok()) << what << ": " << report.status().message();
      EXPECT_EQ(report->output_faces, shape.mesh.n_faces()) << what;
      EXPECT_EQ(report->boundary_edges, 0u) << what;
      EXPECT_EQ(report->non_manifold_edges, 0u) << what;
      EXPECT_EQ(report->output_vertices, shape.mesh.n_vertices()) << what;
    }
  }
}

// The smallest case of a face lost after assembly: a tetrahedron with a sliver on an
// axis-parallel edge. Quantized, the sliver's corners are collinear; it has no area but the
// three faces around it need it to stay closed.
TEST(OracleClosed, SliverFlattenedByQuantizationIsKept) {
  testing_util::TempDir dir;
  Mesh m;
  m.vertices = {Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(0, 1, 0), Vec3(0, 0, 1), Vec3(0.5, 0, 1e-6)};
  m.faces = {{0, 2, 1}, {0, 1, 4}, {1, 3, 4}, {3, 0, 4}, {0, 3, 2}, {1, 2, 3}};
  ASSERT_EQ(edge_stats(m).boundary_edges, 0u);
  RunOptions o;
  o.input_path = dir.file("in.ply");
  ASSERT_TRUE(write_mesh(o.input_path, m).ok());
  o.write_output = false;
  o.oracle = true;
  o.segment = "none";
  auto report = run_meshmosaic(o);
  ASSERT_TRUE(report.ok()) << report.status().message();
  ASSERT_EQ(report->patches.size(), 1u);
  EXPECT_EQ(report->patches[0].output_faces, 6u);
  EXPECT_EQ(report->output_faces, 6u);
  EXPECT_EQ(report->boundary_edges, 0u);
}

}  // namespace
}  // namespace mm
