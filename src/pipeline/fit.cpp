#include "meshmosaic/pipeline/fit.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>
#include <vector>

#include "meshmosaic/eval/point_metrics.h"
#include "meshmosaic/mesh/preprocess.h"

namespace mm {

namespace {

using Edge = std::pair<int32_t, int32_t>;  // (min, max) vertex indices

// A border edge is cut into at most this many pieces, which bounds the border's points by the
// patch's size whatever the options (the search radius grows to keep the test exact).
constexpr size_t kMaxPieces = 1024;


double segment_distance_squared(const Vec3& p, const Vec3& a, const Vec3& b) {
  const Vec3 ab = b - a;
  const double length_squared = ab.squaredNorm();
  const double t = length_squared > 0 ? std::clamp((p - a).dot(ab) / length_squared, 0.0, 1.0) : 0.0;
  return (a + t * ab - p).squaredNorm();
}

// Open edges of the candidate (midpoints in `candidate`) with no border edge of the patch within
// `distance`. The border's points are the midpoints of equal pieces of each border edge, so every
// point of a border edge lies within spacing / 2 of one of its points: an edge within `distance`
// has a point within distance + spacing / 2, and the exact segment distance decides among those.
size_t count_inside(const Mesh& candidate, const std::vector<Edge>& open, const Mesh& patch, double distance) {
  const std::vector<Edge> border = open_edges(patch);
  if (border.empty() || !(distance >= 0)) return open.size();

  const double target_spacing = 0.5 * distance;
  std::vector<Vec3> points;     // (n_points, 3)
  std::vector<int32_t> owner;   // (n_points) index into border
  double spacing = 0;           // the longest piece
  for (size_t e = 0; e < border.size(); ++e) {
    const Vec3& a = patch.vertices[border[e].first];
    const Vec3 ab = patch.vertices[border[e].second] - a;
    const double length = ab.norm();
    const double wanted = length / target_spacing;  // NaN or infinite for odd inputs: the guards below
    const size_t pieces = wanted > 1 ? (wanted < double(kMaxPieces) ? size_t(std::ceil(wanted)) : kMaxPieces) : 1;
    spacing = std::max(spacing, length / double(pieces));
    for (size_t j = 0; j < pieces; ++j) {
      points.push_back(a + ((double(j) + 0.5) / double(pieces)) * ab);
      owner.push_back(static_cast<int32_t>(e));
    }
  }
  const PointTree tree(std::move(points));
  const double radius = (distance + 0.5 * spacing) * (1 + 1e-9);  // the slack only widens the search
  const double radius_squared = radius * radius, distance_squared = distance * distance;

  std::vector<uint8_t> inside(open.size(), 0);  // (n_open); one flag per edge, counted in order below
  const int64_t n = static_cast<int64_t>(open.size());
#pragma omp parallel for schedule(dynamic, 256)
  for (int64_t i = 0; i < n; ++i) {
    const Edge& edge = open[static_cast<size_t>(i)];
    const Vec3 mid = 0.5 * (candidate.vertices[edge.first] + candidate.vertices[edge.second]);
    const bool near = tree.any_within(mid, radius_squared, [&](int32_t k) {
      const Edge& b = border[static_cast<size_t>(owner[static_cast<size_t>(k)])];
      return segment_distance_squared(mid, patch.vertices[b.first], patch.vertices[b.second]) <= distance_squared;
    });
    inside[static_cast<size_t>(i)] = near ? 0 : 1;
  }
  size_t count = 0;
  for (uint8_t flag : inside) count += flag;
  return count;
}

double mean_of(const std::vector<double>& values) {
  double sum = 0;
  for (double v : values) sum += v;
  return sum / double(values.size());
}

// Sum of |n_q . n_nn(q)| over one direction, in query order.
double abs_dot_sum(const std::vector<Vec3>& query_normals, const std::vector<Vec3>& target_normals,
                   const std::vector<int32_t>& nearest) {
  double sum = 0;
  for (size_t i = 0; i < nearest.size(); ++i)
    sum += std::abs(query_normals[i].dot(target_normals[static_cast<size_t>(nearest[i])]));
  return sum;
}

// How many query samples have a target sample within match_distance whose normal agrees (up to
// sign) with theirs: near a crease the nearest sample may lie across it, another one not. The
// nearest (`pass`) answers most queries; the ball is searched only when it does not.
size_t count_matched(const SurfaceSamples& query, const PointTree& target, const std::vector<Vec3>& target_normals,
                     const NearestPass& pass, const FitOptions& options) {
  const double radius_squared = options.match_distance * options.match_distance;
  const auto agrees = [&](const Vec3& normal, int32_t k) {
    return std::abs(normal.dot(target_normals[static_cast<size_t>(k)])) >= options.match_min_dot;
  };
  std::vector<uint8_t> matched(query.points.size(), 0);  // (n_query)
  const int64_t n = static_cast<int64_t>(query.points.size());
#pragma omp parallel for schedule(dynamic, 256)
  for (int64_t i = 0; i < n; ++i) {
    const size_t q = static_cast<size_t>(i);
    const Vec3& normal = query.normals[q];
    matched[q] = (pass.distance[q] <= options.match_distance && agrees(normal, pass.index[q])) ||
                 target.any_within(query.points[q], radius_squared, [&](int32_t k) { return agrees(normal, k); });
  }
  size_t count = 0;
  for (uint8_t m : matched) count += m;
  return count;
}

}  // namespace

PatchFit score_patch_fit(const Mesh& candidate, const Mesh& patch, const FitOptions& options) {
  PatchFit fit;
  const std::vector<Edge> open = open_edges(candidate);
  fit.open_edges = open.size();
  fit.open_edges_inside = count_inside(candidate, open, patch, options.border_distance);

  const size_t n = std::max<size_t>(1, options.samples);
  Result<SurfaceSamples> from_candidate = sample_surface(candidate, n, options.seed);
  Result<SurfaceSamples> from_patch =
      from_candidate.ok() ? sample_surface(patch, n, options.seed) : Result<SurfaceSamples>(from_candidate.status());
  if (!from_patch.ok()) {
    const double infinity = std::numeric_limits<double>::infinity();
    fit.chamfer = fit.candidate_to_patch = fit.patch_to_candidate = fit.score = infinity;
    fit.normal_agreement = 0;
    return fit;
  }
  const SurfaceSamples& c = *from_candidate;
  const SurfaceSamples& p = *from_patch;
  const PointTree candidate_tree(c.points), patch_tree(p.points);
  const NearestPass candidate_to_patch = nearest_pass(patch_tree, c.points);  // threads: the OpenMP default
  const NearestPass patch_to_candidate = nearest_pass(candidate_tree, p.points);

  fit.candidate_to_patch = mean_of(candidate_to_patch.distance);
  fit.patch_to_candidate = mean_of(patch_to_candidate.distance);
  fit.chamfer = 0.5 * (fit.candidate_to_patch + fit.patch_to_candidate);
  // Unit normals' dot products can exceed 1 by a rounding.
  fit.normal_agreement = std::min(1.0, (abs_dot_sum(c.normals, p.normals, candidate_to_patch.index) +
                                        abs_dot_sum(p.normals, c.normals, patch_to_candidate.index)) /
                                           double(2 * n));
  // No inside edge adds nothing, whatever the penalty (0 x infinity would be NaN).
  fit.score = fit.chamfer + (fit.open_edges_inside ? options.open_edge_penalty * double(fit.open_edges_inside) : 0.0);
  fit.precision = double(count_matched(c, patch_tree, p.normals, candidate_to_patch, options)) / double(n);
  fit.recall = double(count_matched(p, candidate_tree, c.normals, patch_to_candidate, options)) / double(n);
  const double sum = fit.precision + fit.recall;
  fit.f1 = sum > 0 ? 2 * fit.precision * fit.recall / sum : 0.0;
  const double hole_share = std::min(1.0, double(fit.open_edges_inside) / double(3 * candidate.faces.size()));
  fit.fit = fit.f1 * (1 - hole_share);
  return fit;
}

bool better_fit(const PatchFit& a, const PatchFit& b) {
  if (a.fit != b.fit) return a.fit > b.fit;
  return a.score < b.score;
}

}  // namespace mm
