// Point-set metrics on sets built by hand: exact values, threshold semantics, the NMC rules for
// empty edge sets, k-d tree answers against brute force, and thread-count invariance.
#include "meshmosaic/eval/point_metrics.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "meshmosaic/core/random.h"

namespace mm {
namespace {

SurfaceSamples make_samples(std::vector<Vec3> points, std::vector<Vec3> normals) {
  SurfaceSamples s;
  s.points = std::move(points);
  s.normals = std::move(normals);
  return s;
}

// n points uniform in the unit cube with random unit normals.
SurfaceSamples random_samples(size_t n, uint64_t seed) {
  Rng rng(seed);
  SurfaceSamples s;
  for (size_t i = 0; i < n; ++i) {
    s.points.emplace_back(rng.uniform(), rng.uniform(), rng.uniform());
    Vec3 normal(rng.uniform() - 0.5, rng.uniform() - 0.5, rng.uniform() - 0.5);
    if (normal.norm() < 1e-3) normal = Vec3::UnitZ();
    s.normals.push_back(normal.normalized());
  }
  return s;
}

// A k x k grid with spacing h in the plane z = z0, normals +z.
SurfaceSamples grid_plane(int k, double h, double z0) {
  SurfaceSamples s;
  for (int i = 0; i < k; ++i) {
    for (int j = 0; j < k; ++j) {
      s.points.emplace_back(i * h, j * h, z0);
      s.normals.push_back(Vec3::UnitZ());
    }
  }
  return s;
}

TEST(PointMetrics, IdenticalSetsArePerfect) {
  const SurfaceSamples a = random_samples(3000, 1);
  Result<SampleMetrics> m = sample_metrics(a, a);
  ASSERT_TRUE(m.ok()) << m.status().message();
  EXPECT_EQ(m->points.hd, 0.0);
  EXPECT_EQ(m->points.cd_l1, 0.0);
  EXPECT_EQ(m->points.cd_l2, 0.0);
  EXPECT_DOUBLE_EQ(m->points.nc, 1.0);
  EXPECT_EQ(m->points.f1, 1.0);
  EXPECT_EQ(m->edges.ecd, 0.0);
  EXPECT_EQ(m->edges.ef1, 1.0);
}

TEST(PointMetrics, HandComputedValues) {
  // ref -> gen distances: 0.001, 0.002; gen -> ref: 0.001, 0.002, 4.
  const SurfaceSamples ref = make_samples({{0, 0, 0}, {1, 0, 0}}, {Vec3::UnitZ(), Vec3::UnitZ()});
  const Vec3 tilted = Vec3(0, 0.6, 0.8);
  const SurfaceSamples gen =
      make_samples({{0, 0, 0.001}, {1, 0, 0.002}, {5, 0, 0}}, {-Vec3::UnitZ(), tilted, Vec3::UnitX()});
  Result<PointSetMetrics> m = point_set_metrics(ref, gen);
  ASSERT_TRUE(m.ok()) << m.status().message();
  EXPECT_NEAR(m->ref_to_gen_max, 0.002, 1e-15);
  EXPECT_NEAR(m->gen_to_ref_max, 4.0, 1e-15);
  EXPECT_NEAR(m->hd, 4.0, 1e-15);
  EXPECT_NEAR(m->cd_l1, (0.001 + 0.002) / 2 + (0.001 + 0.002 + 4.0) / 3, 1e-15);
  EXPECT_NEAR(m->cd_l2, (1e-6 + 4e-6) / 2 + (1e-6 + 4e-6 + 16.0) / 3, 1e-14);
  // |dot|: ref->gen 1 (flipped normal counts fully) and 0.8; gen->ref 1, 0.8, 0 (x vs z).
  EXPECT_NEAR(m->ref_to_gen_nc, 0.9, 1e-15);
  EXPECT_NEAR(m->gen_to_ref_nc, 1.8 / 3, 1e-15);
  EXPECT_NEAR(m->nc, 0.5 * (0.9 + 0.6), 1e-15);
  EXPECT_DOUBLE_EQ(m->recall, 1.0);
  EXPECT_DOUBLE_EQ(m->precision, 2.0 / 3.0);
  EXPECT_NEAR(m->f1, 2 * (2.0 / 3.0) / (1.0 + 2.0 / 3.0), 1e-15);
}

TEST(PointMetrics, TranslatedGridGivesExactDistances) {
  // Spacing 0.01 > 2 d, so each point's nearest neighbour is its own shifted copy.
  const double d = 0.004;
  const SurfaceSamples ref = grid_plane(40, 0.01, 0.0);
  const SurfaceSamples gen = grid_plane(40, 0.01, d);
  Result<PointSetMetrics> m = point_set_metrics(ref, gen);
  ASSERT_TRUE(m.ok());
  EXPECT_NEAR(m->hd, d, 1e-15);
  EXPECT_NEAR(m->cd_l1, 2 * d, 1e-15);
  EXPECT_NEAR(m->cd_l2, 2 * d * d, 1e-17);
  EXPECT_DOUBLE_EQ(m->nc, 1.0);
  EXPECT_EQ(m->f1, 0.0);  // every distance 0.004 >= 0.003
}

TEST(PointMetrics, F1ThresholdIsStrict) {
  // Dyadic values, so the distances are exact.
  MetricOptions options;
  options.f1_threshold = 0.25;
  const SurfaceSamples ref = make_samples({{0, 0, 0}}, {Vec3::UnitZ()});
  const SurfaceSamples at = make_samples({{0.25, 0, 0}}, {Vec3::UnitZ()});
  const SurfaceSamples inside = make_samples({{0.25 - 1.0 / 1024, 0, 0}}, {Vec3::UnitZ()});
  Result<PointSetMetrics> m_at = point_set_metrics(ref, at, options);
  Result<PointSetMetrics> m_in = point_set_metrics(ref, inside, options);
  ASSERT_TRUE(m_at.ok() && m_in.ok());
  EXPECT_EQ(m_at->f1, 0.0);
  EXPECT_EQ(m_at->precision, 0.0);
  EXPECT_EQ(m_in->f1, 1.0);
}

TEST(PointMetrics, EdgeRadiusIncludesTheBoundaryAndDotIsStrict) {
  const std::vector<Vec3> normals = {Vec3::UnitZ(), Vec3::UnitX()};
  {
    const PointTree tree({{0, 0, 0}, {0.5, 0, 0}});
    EXPECT_EQ(edge_point_mask(tree, normals, 0.5, 0.2), (std::vector<uint8_t>{1, 1}));
  }
  {
    const PointTree tree({{0, 0, 0}, {0.5 + 1.0 / 1024, 0, 0}});
    EXPECT_EQ(edge_point_mask(tree, normals, 0.5, 0.2), (std::vector<uint8_t>{0, 0}));
  }
  {
    // |dot| = 0.25 exactly: flagged below 0.5, not below 0.25.
    const Vec3 n2 = Vec3(std::sqrt(1.0 - 0.0625), 0, 0.25);
    const PointTree tree({{0, 0, 0}, {0.25, 0, 0}});
    EXPECT_EQ(edge_point_mask(tree, {Vec3::UnitZ(), n2}, 0.5, 0.5), (std::vector<uint8_t>{1, 1}));
    EXPECT_EQ(edge_point_mask(tree, {Vec3::UnitZ(), n2}, 0.5, 0.25), (std::vector<uint8_t>{0, 0}));
  }
}

TEST(PointMetrics, EdgePointsLieAlongACrease) {
  // Two perpendicular half-planes meeting at the x axis: y = 0 (normal y) for z >= 0 and
  // z = 0 (normal z) for y >= 0. Only points within the radius of the other plane are edge points.
  SurfaceSamples s;
  const double h = 0.002;
  for (int i = 0; i < 50; ++i) {
    for (int j = 0; j < 50; ++j) {
      s.points.emplace_back(i * h, 0.0, (j + 0.5) * h);
      s.normals.push_back(Vec3::UnitY());
      s.points.emplace_back(i * h, (j + 0.5) * h, 0.0);
      s.normals.push_back(Vec3::UnitZ());
    }
  }
  MetricOptions options;
  const std::vector<Vec3> edges = edge_points(s, options);
  ASSERT_FALSE(edges.empty());
  size_t expected = 0;
  for (const Vec3& p : s.points) {
    // Distance to the nearest sample of the other plane: that plane's first row sits at 0.5 h.
    const double off = std::max(p.y(), p.z());
    expected += std::hypot(off, 0.5 * h) <= options.edge_radius ? 1 : 0;
  }
  EXPECT_EQ(edges.size(), expected);
  for (const Vec3& p : edges) EXPECT_LE(std::max(p.y(), p.z()), options.edge_radius);
}

TEST(PointMetrics, EmptyReferenceEdgesScorePerfectly) {
  const EdgeSetMetrics m = edge_set_metrics({}, {{1, 2, 3}});
  EXPECT_TRUE(m.ref_without_edges);
  EXPECT_EQ(m.ecd, 0.0);
  EXPECT_EQ(m.ef1, 1.0);
}

TEST(PointMetrics, EmptyGeneratedEdgesGetOriginPenalty) {
  const EdgeSetMetrics m = edge_set_metrics({{1, 0, 0}, {0, 2, 0}}, {});
  EXPECT_TRUE(m.gen_penalty);
  // ref -> origin: 1 and 4, mean 2.5; each of the 486 origin points -> (1,0,0): 1.
  EXPECT_DOUBLE_EQ(m.ecd, 3.5);
  EXPECT_EQ(m.ef1, 0.0);
  MetricOptions near_origin;
  near_origin.ef1_threshold = 1.5;  // (1,0,0) and all penalty points now match
  const EdgeSetMetrics m2 = edge_set_metrics({{1, 0, 0}, {0, 2, 0}}, {}, near_origin);
  EXPECT_DOUBLE_EQ(m2.recall, 0.5);
  EXPECT_DOUBLE_EQ(m2.precision, 1.0);
}

TEST(PointMetrics, NearestPassMatchesBruteForce) {
  const SurfaceSamples target = random_samples(2000, 7);
  const SurfaceSamples query = random_samples(500, 8);
  const PointTree tree(target.points);
  const NearestPass pass = nearest_pass(tree, query.points, 2);
  for (size_t i = 0; i < query.points.size(); ++i) {
    double best = std::numeric_limits<double>::infinity();
    for (const Vec3& p : target.points) best = std::min(best, (p - query.points[i]).squaredNorm());
    EXPECT_NEAR(pass.distance[i], std::sqrt(best), 1e-15) << i;
    EXPECT_NEAR((target.points[static_cast<size_t>(pass.index[i])] - query.points[i]).squaredNorm(), best, 1e-15);
  }
}

TEST(PointMetrics, EdgeMaskMatchesBruteForce) {
  // Dense enough that each ball holds a few points.
  const SurfaceSamples s = random_samples(4000, 9);
  const double radius = 0.05, dot = 0.2;
  const PointTree tree(s.points);
  const std::vector<uint8_t> mask = edge_point_mask(tree, s.normals, radius, dot, 2);
  size_t flagged = 0;
  for (size_t i = 0; i < s.points.size(); ++i) {
    bool edge = false;
    for (size_t j = 0; j < s.points.size() && !edge; ++j) {
      edge = (s.points[j] - s.points[i]).squaredNorm() <= radius * radius &&
             std::abs(s.normals[i].dot(s.normals[j])) < dot;
    }
    EXPECT_EQ(mask[i] != 0, edge) << i;
    flagged += edge ? 1 : 0;
  }
  // The test means something only if both answers occur.
  EXPECT_GT(flagged, 0u);
  EXPECT_LT(flagged, s.points.size());
}

TEST(PointMetrics, SameResultAtAnyThreadCount) {
  const SurfaceSamples a = random_samples(20000, 3), b = random_samples(15000, 4);
  MetricOptions one, two;
  one.threads = 1;
  two.threads = 2;
  one.edge_radius = two.edge_radius = 0.02;  // random normals: plenty of edge points
  Result<SampleMetrics> m1 = sample_metrics(a, b, one);
  Result<SampleMetrics> m2 = sample_metrics(a, b, two);
  ASSERT_TRUE(m1.ok() && m2.ok());
  // Bit-identical, not just close.
  EXPECT_EQ(m1->points.hd, m2->points.hd);
  EXPECT_EQ(m1->points.cd_l1, m2->points.cd_l1);
  EXPECT_EQ(m1->points.cd_l2, m2->points.cd_l2);
  EXPECT_EQ(m1->points.nc, m2->points.nc);
  EXPECT_EQ(m1->points.f1, m2->points.f1);
  EXPECT_EQ(m1->edges.ref_edge_points, m2->edges.ref_edge_points);
  EXPECT_EQ(m1->edges.gen_edge_points, m2->edges.gen_edge_points);
  EXPECT_EQ(m1->edges.ecd, m2->edges.ecd);
  EXPECT_EQ(m1->edges.ef1, m2->edges.ef1);
  EXPECT_GT(m1->edges.ref_edge_points, 0u);
}

TEST(PointMetrics, RejectsBadSamples) {
  const SurfaceSamples good = make_samples({{0, 0, 0}}, {Vec3::UnitZ()});
  const SurfaceSamples empty;
  const SurfaceSamples mismatch = make_samples({{0, 0, 0}, {1, 0, 0}}, {Vec3::UnitZ()});
  const SurfaceSamples nan_point = make_samples({{std::nan(""), 0, 0}}, {Vec3::UnitZ()});
  const SurfaceSamples long_normal = make_samples({{0, 0, 0}}, {Vec3(0, 0, 2)});
  const SurfaceSamples nan_normal = make_samples({{0, 0, 0}}, {Vec3(std::nan(""), 0, 0)});
  for (const SurfaceSamples* bad : {&empty, &mismatch, &nan_point, &long_normal, &nan_normal}) {
    Result<PointSetMetrics> m = point_set_metrics(good, *bad);
    ASSERT_FALSE(m.ok());
    EXPECT_EQ(m.status().code(), ErrorCode::bad_input);
    EXPECT_EQ(m.status().message().rfind("generated samples: ", 0), 0u) << m.status().message();
    Result<SampleMetrics> m2 = sample_metrics(*bad, good);
    ASSERT_FALSE(m2.ok());
    EXPECT_EQ(m2.status().message().rfind("reference samples: ", 0), 0u) << m2.status().message();
  }
}

}  // namespace
}  // namespace mm
