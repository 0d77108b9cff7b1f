#include "meshmosaic/mesh/preprocess.h"

#include <gtest/gtest.h>
#include <omp.h>

#include "meshmosaic/mesh/io.h"
#include "test_util.h"

namespace mm {
namespace {

TEST(Normalize, CentresAndScalesLongestSideAndInverts) {
  auto mesh = read_mesh(testing_util::data_path("bunny.obj"));
  ASSERT_TRUE(mesh.ok());
  const Mesh original = *mesh;
  const SimilarityTransform t = normalization_transform(bounding_box(*mesh), 0.95);
  apply_transform(*mesh, t);
  const BoundingBox box = bounding_box(*mesh);
  EXPECT_NEAR(box.center().norm(), 0.0, 1e-12);
  EXPECT_NEAR(box.extent().maxCoeff(), 1.9, 1e-12);
  invert_transform(*mesh, t);
  for (size_t i = 0; i < original.n_vertices(); ++i)
    EXPECT_NEAR((mesh->vertices[i] - original.vertices[i]).norm(), 0.0, 1e-12);
}

TEST(Normalize, ZeroExtentKeepsScaleOne) {
  BoundingBox box;
  box.min = box.max = Vec3(1, 2, 3);
  const SimilarityTransform t = normalization_transform(box);
  EXPECT_EQ(t.scale, 1.0);
  EXPECT_EQ(t.apply(Vec3(1, 2, 3)), Vec3::Zero());
}

TEST(Clean, DropsRepeatedIndexZeroAreaAndUnreferenced) {
  Mesh m = testing_util::tetrahedron();
  m.vertices.push_back(Vec3(5, 5, 5));     // 4: unreferenced
  m.vertices.push_back(Vec3(0.5, 0, 0));   // 5: on edge 0-1, so (0, 5, 1) has zero area
  m.faces.push_back({0, 0, 1});
  m.faces.push_back({0, 5, 1});
  m.face_colors.assign(m.faces.size(), Rgb{1, 2, 3});
  m.face_colors[3] = {9, 9, 9};
  const CleanReport r = clean_mesh(m);
  EXPECT_EQ(r.dropped_repeated_index, 1u);
  EXPECT_EQ(r.dropped_zero_area, 1u);
  EXPECT_EQ(r.dropped_unreferenced, 2u);
  EXPECT_EQ(m.n_faces(), 4u);
  EXPECT_EQ(m.n_vertices(), 4u);
  EXPECT_EQ(m.face_colors.size(), 4u);
  EXPECT_EQ(m.face_colors[3], (Rgb{9, 9, 9}));
  EXPECT_EQ(r.edges.boundary_edges, 0u);
  EXPECT_EQ(r.edges.non_manifold_edges, 0u);
}

TEST(Clean, MapsEveryKeptFaceToItsInputFace) {
  Mesh m = testing_util::tetrahedron();
  m.vertices.push_back(Vec3(0.5, 0, 0));  // 4: on edge 0-1
  const std::vector<Face> good = m.faces;
  m.faces = {{0, 0, 1}, good[0], good[1], {0, 4, 1}, {2, 3, 2}, good[2], {1, 1, 1}, good[3], {4, 1, 0}};
  const CleanReport r = clean_mesh(m);
  EXPECT_EQ(r.n_input_faces, 9u);
  EXPECT_EQ(r.input_face, (std::vector<int32_t>{1, 2, 5, 7}));
  EXPECT_EQ(m.faces, good);
  const CleanReport again = clean_mesh(m);  // nothing left to drop: the identity
  EXPECT_EQ(again.n_input_faces, 4u);
  EXPECT_EQ(again.input_face, (std::vector<int32_t>{0, 1, 2, 3}));
}

TEST(EdgeStats, OpenAndNonManifold) {
  Mesh m;
  m.vertices = {Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(0, 1, 0), Vec3(0, -1, 0), Vec3(0, 0, 1)};
  m.faces = {{0, 1, 2}};
  EXPECT_EQ(edge_stats(m).boundary_edges, 3u);
  m.faces = {{0, 1, 2}, {1, 0, 3}, {0, 1, 4}};  // edge 0-1 shared by three faces
  const EdgeStats s = edge_stats(m);
  EXPECT_EQ(s.non_manifold_edges, 1u);
  EXPECT_EQ(s.boundary_edges, 6u);
}

TEST(Components, EdgeVersusVertexConnectivity) {
  Mesh m;
  m.vertices = {Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(0, 1, 0), Vec3(-1, 0, 0), Vec3(0, -1, 0),
                Vec3(5, 5, 5), Vec3(6, 5, 5), Vec3(5, 6, 5)};
  m.faces = {{0, 1, 2}, {0, 3, 4}, {5, 6, 7}};  // a bow-tie at vertex 0, plus a separate triangle
  int32_t n = 0;
  auto by_vertex = connected_components(m, Connectivity::vertex, &n);
  EXPECT_EQ(n, 2);
  EXPECT_EQ(by_vertex, (std::vector<int32_t>{0, 0, 1}));
  auto by_edge = connected_components(m, Connectivity::edge, &n);
  EXPECT_EQ(n, 3);
  EXPECT_EQ(by_edge, (std::vector<int32_t>{0, 1, 2}));
}

TEST(Components, SuzanneHasThreeParts) {
  auto mesh = read_mesh(testing_util::data_path("suzanne.obj"));
  ASSERT_TRUE(mesh.ok());
  int32_t n = 0;
  connected_components(*mesh, Connectivity::vertex, &n);
  EXPECT_EQ(n, 3);
}

Mesh two_triangles_area_ratio_one_to_three() {
  Mesh m;
  m.vertices = {Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(0, 1, 0), Vec3(10, 0, 0), Vec3(13, 0, 0), Vec3(10, 1, 0)};
  m.faces = {{0, 1, 2}, {3, 4, 5}};  // areas 0.5 and 1.5
  return m;
}

TEST(Sampling, IsAreaProportional) {
  const Mesh m = two_triangles_area_ratio_one_to_three();
  const size_t n = 100000;
  auto s = sample_surface(m, n, 7);
  ASSERT_TRUE(s.ok());
  size_t on_first = 0;
  for (int32_t f : s->face_ids) on_first += f == 0;
  // Binomial(n, 0.25): sigma = sqrt(n p (1-p)) ~ 137; allow 5 sigma.
  EXPECT_NEAR(static_cast<double>(on_first), 0.25 * n, 5 * 137.0);
}

TEST(Sampling, PointsLieOnTheirFacesWithUnitNormals) {
  auto mesh = read_mesh(testing_util::data_path("teapot.obj"));
  ASSERT_TRUE(mesh.ok());
  auto s = sample_surface(*mesh, 5000, 1);
  ASSERT_TRUE(s.ok());
  for (size_t i = 0; i < s->points.size(); ++i) {
    const Face& t = mesh->faces[s->face_ids[i]];
    const Vec3 a = mesh->vertices[t[0]], b = mesh->vertices[t[1]], c = mesh->vertices[t[2]];
    const Vec3 n = (b - a).cross(c - a);
    EXPECT_NEAR((s->points[i] - a).dot(n.normalized()), 0.0, 1e-9);
    EXPECT_NEAR(s->normals[i].norm(), 1.0, 1e-12);
    // Barycentric coordinates inside [0, 1].
    const double total = n.norm();
    const double wa = (b - s->points[i]).cross(c - s->points[i]).norm() / total;
    const double wb = (c - s->points[i]).cross(a - s->points[i]).norm() / total;
    EXPECT_NEAR(wa + wb + (a - s->points[i]).cross(b - s->points[i]).norm() / total, 1.0, 1e-9);
  }
}

TEST(Sampling, SeededAndThreadCountIndependent) {
  auto mesh = read_mesh(testing_util::data_path("spot.obj"));
  ASSERT_TRUE(mesh.ok());
  omp_set_num_threads(1);
  auto one = sample_surface(*mesh, 20000, 42);
  omp_set_num_threads(2);
  auto two = sample_surface(*mesh, 20000, 42);
  auto other_seed = sample_surface(*mesh, 20000, 43);
  ASSERT_TRUE(one.ok() && two.ok() && other_seed.ok());
  EXPECT_EQ(one->points, two->points);
  EXPECT_EQ(one->face_ids, two->face_ids);
  EXPECT_NE(one->points, other_seed->points);
}

TEST(Sampling, SubsetOfFacesAndZeroAreaError) {
  const Mesh m = two_triangles_area_ratio_one_to_three();
  const std::vector<int32_t> only_second = {1};
  auto s = sample_surface(m, 1000, 3, &only_second);
  ASSERT_TRUE(s.ok());
  for (int32_t f : s->face_ids) EXPECT_EQ(f, 1);
  Mesh flat = m;
  flat.vertices[2] = Vec3(2, 0, 0);
  flat.vertices[5] = Vec3(11, 0, 0);
  auto none = sample_surface(flat, 10, 3);
  EXPECT_FALSE(none.ok());
}

}  // namespace
}  // namespace mm
