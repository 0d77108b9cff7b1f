// Mesh-level evaluation: analytic cases (identical, translated, cube vs rounded cube), the
// normalisation frames, degenerate inputs, determinism, thread invariance and the output formats.
#include "meshmosaic/eval/evaluate.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <sstream>

#include <nlohmann/json.hpp>

#include "meshmosaic/mesh/io.h"

namespace mm {
namespace {

using ::testing::HasSubstr;
using ::testing::StartsWith;

const std::string kData = MM_TEST_DATA_DIR;

// Welds vertices with bit-identical coordinates (the builders below produce them exactly).
class MeshBuilder {
 public:
  int32_t vertex(const Vec3& p) {
    const auto key = std::make_tuple(p.x(), p.y(), p.z());
    auto it = index_.find(key);
    if (it != index_.end()) return it->second;
    const int32_t id = static_cast<int32_t>(mesh_.vertices.size());
    mesh_.vertices.push_back(p);
    index_.emplace(key, id);
    return id;
  }
  void quad(const Vec3& a, const Vec3& b, const Vec3& c, const Vec3& d) {
    const int32_t ia = vertex(a), ib = vertex(b), ic = vertex(c), id = vertex(d);
    mesh_.faces.push_back({ia, ib, ic});
    mesh_.faces.push_back({ia, ic, id});
  }
  Mesh take() { return std::move(mesh_); }

 private:
  Mesh mesh_;
  std::map<std::tuple<double, double, double>, int32_t> index_;
};

// Grid coordinates on [-0.5, 0.5]: `band` steps inside each rounding band of width r, `flat` between.
std::vector<double> box_coordinates(double r, int band, int flat) {
  std::vector<double> t;
  if (band > 0 && r > 0) {
    for (int k = 0; k < band; ++k) t.push_back(-0.5 + r * k / band);
  }
  const double lo = band > 0 && r > 0 ? -0.5 + r : -0.5;
  for (int k = 0; k <= flat; ++k) t.push_back(lo + (-2 * lo) * k / flat);
  if (band > 0 && r > 0) {
    for (int k = band - 1; k >= 0; --k) t.push_back(0.5 - r * k / band);
  }
  return t;
}

// The unit cube [-0.5, 0.5]^3 with its edges rounded to radius r (r = 0: the sharp cube),
// closed and welded. Each face is a grid; a grid point p moves to q + r (p - q)/|p - q| where q is
// p clamped to the inner box, which maps each face's rounding band onto half of the quarter circle.
Mesh rounded_cube(double r, int band, int flat) {
  const std::vector<double> t = box_coordinates(r, band, flat);
  const double inner = 0.5 - r;
  auto round_point = [&](Vec3 p) {
    if (r <= 0) return p;
    const Vec3 q = p.cwiseMax(Vec3::Constant(-inner)).cwiseMin(Vec3::Constant(inner));
    const Vec3 d = p - q;
    return Vec3(q + r * d / d.norm());
  };
  MeshBuilder b;
  for (int axis = 0; axis < 3; ++axis) {
    for (int sign = -1; sign <= 1; sign += 2) {
      const int u = (axis + 1) % 3, v = (axis + 2) % 3;
      for (size_t i = 0; i + 1 < t.size(); ++i) {
        for (size_t j = 0; j + 1 < t.size(); ++j) {
          auto corner = [&](size_t a, size_t c) {
            Vec3 p;
            p[axis] = 0.5 * sign;
            p[u] = t[a];
            p[v] = t[c];
            return round_point(p);
          };
          // Outward winding on both sides.
          if (sign > 0) {
            b.quad(corner(i, j), corner(i + 1, j), corner(i + 1, j + 1), corner(i, j + 1));
          } else {
            b.quad(corner(i, j), corner(i, j + 1), corner(i + 1, j + 1), corner(i + 1, j));
          }
        }
      }
    }
  }
  return b.take();
}

Mesh square_plate(double side, const Vec3& origin) {
  MeshBuilder b;
  b.quad(origin, origin + Vec3(side, 0, 0), origin + Vec3(side, side, 0), origin + Vec3(0, side, 0));
  return b.take();
}

Mesh translated(Mesh mesh, const Vec3& d) {
  for (Vec3& v : mesh.vertices) v += d;
  return mesh;
}

Mesh read_or_die(const std::string& name) {
  Result<Mesh> m = read_mesh(kData + "/" + name);
  EXPECT_TRUE(m.ok()) << m.status().message();
  return m.ok() ? std::move(m).value() : Mesh{};
}

EvalOptions small_options(size_t samples = 20000) {
  EvalOptions o;
  o.samples = samples;
  return o;
}

TEST(Evaluate, IdenticalMeshesArePerfect) {
  const Mesh spot = read_or_die("spot.obj");
  Result<EvalReport> r = evaluate_meshes(spot, spot, small_options());
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_EQ(r->points.hd, 0.0);
  EXPECT_EQ(r->points.cd_l1, 0.0);
  EXPECT_EQ(r->points.cd_l2, 0.0);
  EXPECT_DOUBLE_EQ(r->points.nc, 1.0);
  EXPECT_EQ(r->points.f1, 1.0);
  EXPECT_EQ(r->edges.ecd, 0.0);
  EXPECT_EQ(r->edges.ef1, 1.0);
  EXPECT_EQ(r->ref.faces, 5856u);
  EXPECT_EQ(r->gen.vertices, spot.n_vertices());
  EXPECT_TRUE(r->gen.watertight);
}

TEST(Evaluate, IndependentStreamsShowTheSamplingNoiseFloor) {
  // The same mesh sampled twice independently: not zero, but small, and F1 well below 1 because the
  // sample spacing is comparable to the 0.003 threshold (see docs/evaluation.md).
  const Mesh spot = read_or_die("spot.obj");
  EvalOptions o = small_options();
  o.independent_samples = true;
  Result<EvalReport> r = evaluate_meshes(spot, spot, o);
  ASSERT_TRUE(r.ok());
  EXPECT_GT(r->points.cd_l1, 0.0);
  EXPECT_LT(r->points.cd_l1, 0.02);
  EXPECT_GT(r->points.nc, 0.98);
  EXPECT_LT(r->points.f1, 0.9);
  EXPECT_GT(r->points.f1, 0.1);
}

TEST(Evaluate, TranslatedPlateInReferenceFrame) {
  // A 2 x 2 plate and its copy moved by D = 0.02 along its normal. In the reference's frame (scale
  // 1/2) the move is d = 0.01: with shared streams every sample has its moved twin, so HD = d and
  // CD-L1 = 2 d exactly; CD-L2 = 2 d^2.
  const Mesh ref = square_plate(2.0, Vec3(3, -1, 5));
  const Mesh gen = translated(ref, Vec3(0, 0, 0.02));
  EvalOptions o = small_options();
  o.frame = NormalizationFrame::reference;
  Result<EvalReport> r = evaluate_meshes(ref, gen, o);
  ASSERT_TRUE(r.ok()) << r.status().message();
  const double d = 0.01;
  EXPECT_NEAR(r->points.hd, d, 1e-12);
  EXPECT_NEAR(r->points.cd_l1, 2 * d, 1e-12);
  EXPECT_NEAR(r->points.cd_l2, 2 * d * d, 1e-14);
  EXPECT_DOUBLE_EQ(r->points.nc, 1.0);
  EXPECT_EQ(r->points.f1, 0.0);
  EXPECT_EQ(r->gen_transform.scale, r->ref_transform.scale);

  // Without normalisation the distances are the raw 0.02.
  o.normalization = Normalization::none;
  Result<EvalReport> raw = evaluate_meshes(ref, gen, o);
  ASSERT_TRUE(raw.ok());
  EXPECT_NEAR(raw->points.hd, 0.02, 1e-12);
  EXPECT_NEAR(raw->points.cd_l1, 0.04, 1e-12);
}

TEST(Evaluate, TranslatedPlateWithIndependentSamples) {
  // Independent streams: every distance is at least d (parallel planes), and on average at most
  // sqrt(d^2 + E s^2) with s the in-plane gap to the nearest sample (E s^2 = A / (pi n) for uniform
  // samples; doubled for the boundary).
  const size_t n = 20000;
  const Mesh ref = square_plate(1.0, Vec3(-0.5, -0.5, 0));
  const Mesh gen = translated(ref, Vec3(0, 0, 0.01));
  EvalOptions o = small_options(n);
  o.normalization = Normalization::none;
  o.independent_samples = true;
  Result<EvalReport> r = evaluate_meshes(ref, gen, o);
  ASSERT_TRUE(r.ok());
  const double d = 0.01, bound = std::sqrt(d * d + 2.0 / (M_PI * static_cast<double>(n)));
  EXPECT_GE(r->points.ref_to_gen_mean, d);
  EXPECT_GE(r->points.gen_to_ref_mean, d);
  EXPECT_LE(r->points.cd_l1, 2 * bound);
  EXPECT_GE(r->points.hd, d);
  EXPECT_LT(r->points.hd, 2 * d);
}

TEST(Evaluate, TranslatedCubeHausdorffIsTheShift) {
  // Every sample has its moved twin at distance d, and the reference's -x face is at least d from
  // anything generated: HD = d. For CD-L1 the -x face (1/6 of the reference samples) and the
  // generated +x face (1/6 of those) contribute at least d each, the twins bound everything by d:
  // d/3 <= CD-L1 <= 2 d (sliding faces are closer than d only where samples are denser than d).
  const Mesh ref = rounded_cube(0.0, 0, 4);
  const double d = 0.01;
  const Mesh gen = translated(ref, Vec3(d, 0, 0));
  EvalOptions o = small_options();
  o.normalization = Normalization::none;
  Result<EvalReport> r = evaluate_meshes(ref, gen, o);
  ASSERT_TRUE(r.ok());
  EXPECT_NEAR(r->points.hd, d, 1e-12);
  EXPECT_GT(r->points.cd_l1, 0.3 * d);
  EXPECT_LE(r->points.cd_l1, 2 * d + 1e-12);
}

TEST(Evaluate, EachFrameRemovesATranslation) {
  // The default protocol normalises each mesh by its own box: a pure translation is invisible.
  const Mesh ref = rounded_cube(0.0, 0, 4);
  const Mesh gen = translated(ref, Vec3(0.3, -0.2, 0.1));
  Result<EvalReport> r = evaluate_meshes(ref, gen, small_options());
  ASSERT_TRUE(r.ok());
  EXPECT_LT(r->points.hd, 1e-12);
  EXPECT_EQ(r->points.f1, 1.0);
  // ... while the reference frame sees it.
  EvalOptions o = small_options();
  o.frame = NormalizationFrame::reference;
  Result<EvalReport> shared = evaluate_meshes(ref, gen, o);
  ASSERT_TRUE(shared.ok());
  // Each point's moved twin bounds HD by |t|; the corners come close to it.
  const double shift = Vec3(0.3, -0.2, 0.1).norm();
  EXPECT_LE(shared->points.hd, shift + 1e-12);
  EXPECT_GT(shared->points.hd, 0.9 * shift);
}

TEST(Evaluate, ScaleInvariantUnderBoxNormalisation) {
  const Mesh spot = read_or_die("spot.obj"), bunny = read_or_die("bunny.obj");
  Mesh spot_big = spot;
  for (Vec3& v : spot_big.vertices) v = 7.0 * v + Vec3(1, 2, 3);
  const EvalOptions o = small_options(10000);
  Result<EvalReport> a = evaluate_meshes(spot, bunny, o);
  Result<EvalReport> b = evaluate_meshes(spot_big, bunny, o);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_NEAR(a->points.cd_l1, b->points.cd_l1, 1e-9);
  EXPECT_NEAR(a->points.hd, b->points.hd, 1e-9);
  EXPECT_NEAR(a->points.nc, b->points.nc, 1e-9);
}

TEST(Evaluate, CubeAgainstSlightlyRoundedCube) {
  // At 100,000 samples on a unit cube (area 6) a ball of radius 0.004 holds under one sample of the
  // other face, so the NMC detector finds only a few hundred edge points and two samplings of the
  // same cube already differ (ECD ~ 0.005, EF1 ~ 0.15). That noise floor, measured here with a
  // retriangulated cube, is the yardstick for "small".
  const Mesh cube = rounded_cube(0.0, 0, 8);
  const EvalOptions o = small_options(100000);
  Result<EvalReport> floor = evaluate_meshes(cube, rounded_cube(0.0, 0, 9), o);
  ASSERT_TRUE(floor.ok()) << floor.status().message();
  EXPECT_GT(floor->edges.ref_edge_points, 200u);
  EXPECT_GT(floor->edges.gen_edge_points, 200u);

  // Rounding radius 0.0005, far below edge_radius / acos(0.2) ~ 0.0029: the crease is still caught.
  const Mesh rounded = rounded_cube(0.0005, 8, 20);
  Result<EvalReport> r = evaluate_meshes(cube, rounded, o);
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_TRUE(r->gen.watertight);
  EXPECT_TRUE(r->ref.watertight);
  EXPECT_GT(r->edges.ref_edge_points, 200u);
  EXPECT_GT(r->edges.gen_edge_points, 150u);
  EXPECT_FALSE(r->edges.gen_penalty);
  // Over seeds 0-5 this ratio ranged 0.97-2.05; losing the crease (below) costs 100x.
  EXPECT_LT(r->edges.ecd, 3.0 * floor->edges.ecd);
  EXPECT_LT(r->edges.ecd, 0.02);
  // The surfaces themselves are indistinguishable at this sampling.
  EXPECT_NEAR(r->points.cd_l1, floor->points.cd_l1, 0.05 * floor->points.cd_l1);
  EXPECT_GT(r->points.nc, 0.99);

  // Rounding radius 0.003 is above the detector's limit: almost no edge points survive.
  Result<EvalReport> round3 = evaluate_meshes(cube, rounded_cube(0.003, 8, 20), o);
  ASSERT_TRUE(round3.ok());
  EXPECT_LT(round3->edges.gen_edge_points, 30u);
  EXPECT_GT(round3->edges.ecd, 10.0 * floor->edges.ecd);

  // A strongly rounded cube (radius 0.1) has no crease left: the penalty applies and EF1 is 0.
  const Mesh smooth = rounded_cube(0.1, 16, 10);
  Result<EvalReport> s = evaluate_meshes(cube, smooth, small_options(30000));
  ASSERT_TRUE(s.ok());
  EXPECT_EQ(s->edges.gen_edge_points, 0u);
  EXPECT_TRUE(s->edges.gen_penalty);
  EXPECT_EQ(s->edges.ef1, 0.0);
  EXPECT_GT(s->edges.ecd, 0.1);  // the cube's edges are ~0.7 from the origin
}

TEST(Evaluate, SmoothReferenceHasNoEdges) {
  const Mesh smooth = rounded_cube(0.1, 16, 10);
  const Mesh cube = rounded_cube(0.0, 0, 8);
  Result<EvalReport> r = evaluate_meshes(smooth, cube, small_options(30000));
  ASSERT_TRUE(r.ok());
  EXPECT_TRUE(r->edges.ref_without_edges);
  EXPECT_EQ(r->edges.ecd, 0.0);
  EXPECT_EQ(r->edges.ef1, 1.0);
}

TEST(Evaluate, MeshStatistics) {
  const Mesh cube = rounded_cube(0.0, 0, 2);
  MeshStats s = mesh_stats(cube);
  EXPECT_TRUE(s.watertight);
  EXPECT_TRUE(s.edge_manifold);
  EXPECT_NEAR(s.area, 6.0, 1e-12);
  Mesh open = cube;
  open.faces.pop_back();
  s = mesh_stats(open);
  EXPECT_FALSE(s.watertight);
  EXPECT_TRUE(s.edge_manifold);
  EXPECT_EQ(s.boundary_edges, 3u);
  Mesh fin = cube;
  const Face f0 = cube.faces[0];
  fin.vertices.emplace_back(5, 5, 5);
  fin.faces.push_back({f0[0], f0[1], static_cast<int32_t>(fin.vertices.size() - 1)});
  s = mesh_stats(fin);
  EXPECT_FALSE(s.edge_manifold);
  EXPECT_FALSE(s.watertight);
}

TEST(Evaluate, NormalisationTransforms) {
  BoundingBox box;
  box.min = Vec3(1, 2, 3);
  box.max = Vec3(3, 6, 7);  // extent (2, 4, 4), diagonal 6
  const SimilarityTransform b = evaluation_transform(box, Normalization::box);
  EXPECT_EQ(b.center, Vec3(2, 4, 5));
  EXPECT_DOUBLE_EQ(b.scale, 0.25);
  EXPECT_DOUBLE_EQ(evaluation_transform(box, Normalization::diagonal).scale, 1.0 / 6.0);
  const SimilarityTransform n = evaluation_transform(box, Normalization::none);
  EXPECT_EQ(n.center, Vec3::Zero());
  EXPECT_EQ(n.scale, 1.0);
  EXPECT_EQ(*parse_normalization("diagonal"), Normalization::diagonal);
  EXPECT_EQ(parse_normalization("unit").status().code(), ErrorCode::usage);
  EXPECT_EQ(*parse_normalization_frame("reference"), NormalizationFrame::reference);
  EXPECT_FALSE(parse_normalization_frame("ref").ok());
}

TEST(Evaluate, UnreferencedVerticesDoNotMoveTheFrame) {
  const Mesh spot = read_or_die("spot.obj");
  Mesh with_stray = spot;
  with_stray.vertices.emplace_back(100, 100, 100);
  Result<EvalReport> r = evaluate_meshes(spot, with_stray, small_options(5000));
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->points.hd, 0.0);
}

TEST(Evaluate, DegenerateGeneratedMeshIsAnError) {
  const Mesh spot = read_or_die("spot.obj");
  Mesh no_faces;
  no_faces.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  Mesh flat;  // all faces collinear
  flat.vertices = {{0, 0, 0}, {1, 0, 0}, {2, 0, 0}, {3, 0, 0}};
  flat.faces = {{0, 1, 2}, {1, 2, 3}};
  Mesh bad_index = no_faces;
  bad_index.faces = {{0, 1, 7}};
  Mesh nan_vertex = no_faces;
  nan_vertex.faces = {{0, 1, 2}};
  nan_vertex.vertices[1].x() = std::nan("");

  Result<EvalReport> r = evaluate_meshes(spot, no_faces, small_options(1000));
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), ErrorCode::bad_input);
  EXPECT_EQ(r.status().message(), "generated mesh: mesh has no faces");

  r = evaluate_meshes(spot, flat, small_options(1000));
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().message(), "generated mesh: zero surface area (all 2 faces are degenerate)");

  r = evaluate_meshes(spot, bad_index, small_options(1000));
  ASSERT_FALSE(r.ok());
  EXPECT_THAT(r.status().message(), StartsWith("generated mesh: face 0 references vertex 7"));

  r = evaluate_meshes(spot, nan_vertex, small_options(1000));
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().message(), "generated mesh: vertex 1 is not finite");

  r = evaluate_meshes(flat, spot, small_options(1000));
  ASSERT_FALSE(r.ok());
  EXPECT_THAT(r.status().message(), StartsWith("reference mesh: zero surface area"));
}

TEST(Evaluate, BadOptionsAreUsageErrors) {
  const Mesh spot = read_or_die("spot.obj");
  EvalOptions o;
  o.samples = 0;
  EXPECT_EQ(evaluate_meshes(spot, spot, o).status().code(), ErrorCode::usage);
  o.samples = kMaxEvalSamples + 1;
  EXPECT_EQ(evaluate_meshes(spot, spot, o).status().code(), ErrorCode::usage);
  o = small_options(100);
  o.metrics.f1_threshold = -1;
  EXPECT_EQ(evaluate_meshes(spot, spot, o).status().code(), ErrorCode::usage);
}

TEST(Evaluate, FileErrorsNameThePath) {
  const std::string missing = kData + "/no_such_mesh.obj";
  Result<EvalReport> r = evaluate_files(kData + "/spot.obj", missing, small_options(100));
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), ErrorCode::bad_input);
  EXPECT_THAT(r.status().message(), StartsWith(missing + ": "));
  r = evaluate_files(kData + "/boat.obj", kData + "/spot.obj", small_options(2000));
  EXPECT_TRUE(r.ok()) << r.status().message();
}

TEST(Evaluate, SameSeedSameNumbers) {
  const Mesh spot = read_or_die("spot.obj"), bunny = read_or_die("bunny.obj");
  EvalOptions o = small_options();
  o.seed = 42;
  Result<EvalReport> a = evaluate_meshes(spot, bunny, o);
  Result<EvalReport> b = evaluate_meshes(spot, bunny, o);
  o.seed = 43;
  Result<EvalReport> c = evaluate_meshes(spot, bunny, o);
  ASSERT_TRUE(a.ok() && b.ok() && c.ok());
  EXPECT_EQ(format_report_csv(*a), format_report_csv(*b));
  EXPECT_EQ(a->points.cd_l2, b->points.cd_l2);
  EXPECT_NE(a->points.cd_l2, c->points.cd_l2);
  // A different seed moves the numbers by sampling noise only.
  EXPECT_NEAR(a->points.cd_l1, c->points.cd_l1, 0.05 * a->points.cd_l1);
}

TEST(Evaluate, MultiThreadedEqualsSingleThreaded) {
  const Mesh spot = read_or_die("spot.obj"), suzanne = read_or_die("suzanne.obj");
  EvalOptions o = small_options(30000);
  const int saved = omp_get_max_threads();
  omp_set_num_threads(1);  // sampling follows the OpenMP default
  o.metrics.threads = 1;
  Result<EvalReport> one = evaluate_meshes(spot, suzanne, o);
  omp_set_num_threads(2);
  o.metrics.threads = 2;
  Result<EvalReport> two = evaluate_meshes(spot, suzanne, o);
  omp_set_num_threads(saved);
  ASSERT_TRUE(one.ok() && two.ok());
  EXPECT_EQ(one->points.hd, two->points.hd);
  EXPECT_EQ(one->points.cd_l1, two->points.cd_l1);
  EXPECT_EQ(one->points.cd_l2, two->points.cd_l2);
  EXPECT_EQ(one->points.nc, two->points.nc);
  EXPECT_EQ(one->points.f1, two->points.f1);
  EXPECT_EQ(one->edges.ecd, two->edges.ecd);
  EXPECT_EQ(one->edges.ef1, two->edges.ef1);
  EXPECT_EQ(one->edges.gen_edge_points, two->edges.gen_edge_points);
  EXPECT_GT(one->edges.gen_edge_points, 0u);
}

TEST(Evaluate, OutputFormats) {
  const Mesh spot = read_or_die("spot.obj"), teapot = read_or_die("teapot.obj");
  Result<EvalReport> r = evaluate_meshes(spot, teapot, small_options(5000));
  ASSERT_TRUE(r.ok());
  const nlohmann::json j = nlohmann::json::parse(format_report_json(*r, "a.obj", "b, c.obj"));
  EXPECT_EQ(j["generated"]["path"], "b, c.obj");
  EXPECT_EQ(j["generated"]["faces"], teapot.n_faces());
  EXPECT_EQ(j["generated"]["watertight"], false);
  EXPECT_EQ(j["metrics"]["hd"].get<double>(), r->points.hd);
  EXPECT_EQ(j["metrics"]["cd_l2_x1e3"].get<double>(), r->points.cd_l2 * 1e3);
  EXPECT_EQ(j["metrics"]["ef1"].get<double>(), r->edges.ef1);
  EXPECT_EQ(j["protocol"]["samples"], 5000);
  EXPECT_EQ(j["protocol"]["normalize"], "box");

  std::vector<std::string> header, row;
  std::string cell;
  std::istringstream hs(report_csv_header()), rs(format_report_csv(*r));
  while (std::getline(hs, cell, ',')) header.push_back(cell);
  while (std::getline(rs, cell, ',')) row.push_back(cell);
  ASSERT_EQ(header.size(), 10u);
  ASSERT_EQ(row.size(), header.size());
  EXPECT_EQ(header[4], "cd_l2_x1e3");
  EXPECT_EQ(row[1], std::to_string(teapot.n_faces()));
  EXPECT_NEAR(std::stod(row[4]), r->points.cd_l2 * 1e3, 1e-8 * r->points.cd_l2 * 1e3);
  EXPECT_EQ(row[9], "0");

  const std::string table = format_report_table(*r, "a.obj", "b.obj");
  EXPECT_THAT(table, HasSubstr("CD-L2 (x1e3)"));
  EXPECT_THAT(table, HasSubstr("normalisation box (each frame)"));
}

}  // namespace
}  // namespace mm
