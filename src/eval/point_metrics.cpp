#include "meshmosaic/eval/point_metrics.h"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <string>

namespace mm {

namespace {

int resolve_threads(int threads) { return threads > 0 ? threads : std::max(1, omp_get_max_threads()); }

// Sequential sums keep every figure independent of the thread count.
double sum_of(const std::vector<double>& values) {
  double sum = 0.0;
  for (double v : values) sum += v;
  return sum;
}

double max_of(const std::vector<double>& values) {
  double m = 0.0;
  for (double v : values) m = std::max(m, v);
  return m;
}

double fraction_below(const std::vector<double>& distance, double threshold) {
  size_t count = 0;
  for (double d : distance) count += d < threshold ? 1 : 0;
  return static_cast<double>(count) / static_cast<double>(distance.size());
}

double mean_squared(const std::vector<double>& distance) {
  double sum = 0.0;
  for (double d : distance) sum += d * d;
  return sum / static_cast<double>(distance.size());
}

// Mean |n_q . n_target[nn(q)]| over one direction.
double mean_abs_dot(const std::vector<Vec3>& query_normals, const std::vector<Vec3>& target_normals,
                    const std::vector<int32_t>& nearest) {
  double sum = 0.0;
  for (size_t i = 0; i < nearest.size(); ++i) {
    sum += std::abs(query_normals[i].dot(target_normals[static_cast<size_t>(nearest[i])]));
  }
  return sum / static_cast<double>(nearest.size());
}

double f1_of(double precision, double recall) {
  return precision + recall > 0.0 ? 2.0 * precision * recall / (precision + recall) : 0.0;
}

PointSetMetrics point_metrics_from_trees(const SurfaceSamples& ref, const SurfaceSamples& gen,
                                         const PointTree& ref_tree, const PointTree& gen_tree,
                                         const MetricOptions& options) {
  const NearestPass ref_to_gen = nearest_pass(gen_tree, ref.points, options.threads);
  const NearestPass gen_to_ref = nearest_pass(ref_tree, gen.points, options.threads);
  const double n_ref = static_cast<double>(ref.points.size());
  const double n_gen = static_cast<double>(gen.points.size());

  PointSetMetrics m;
  m.ref_to_gen_max = max_of(ref_to_gen.distance);
  m.gen_to_ref_max = max_of(gen_to_ref.distance);
  m.hd = std::max(m.ref_to_gen_max, m.gen_to_ref_max);
  m.ref_to_gen_mean = sum_of(ref_to_gen.distance) / n_ref;
  m.gen_to_ref_mean = sum_of(gen_to_ref.distance) / n_gen;
  m.cd_l1 = m.ref_to_gen_mean + m.gen_to_ref_mean;
  m.ref_to_gen_mean_sq = mean_squared(ref_to_gen.distance);
  m.gen_to_ref_mean_sq = mean_squared(gen_to_ref.distance);
  m.cd_l2 = m.ref_to_gen_mean_sq + m.gen_to_ref_mean_sq;
  m.ref_to_gen_nc = mean_abs_dot(ref.normals, gen.normals, ref_to_gen.index);
  m.gen_to_ref_nc = mean_abs_dot(gen.normals, ref.normals, gen_to_ref.index);
  m.nc = 0.5 * (m.ref_to_gen_nc + m.gen_to_ref_nc);
  m.recall = fraction_below(ref_to_gen.distance, options.f1_threshold);
  m.precision = fraction_below(gen_to_ref.distance, options.f1_threshold);
  m.f1 = f1_of(m.precision, m.recall);
  return m;
}

std::vector<Vec3> select(const std::vector<Vec3>& points, const std::vector<uint8_t>& mask) {
  std::vector<Vec3> out;
  for (size_t i = 0; i < points.size(); ++i) {
    if (mask[i]) out.push_back(points[i]);
  }
  return out;
}

std::vector<Vec3> edge_points_from_tree(const SurfaceSamples& samples, const PointTree& tree,
                                        const MetricOptions& options) {
  const std::vector<uint8_t> mask =
      edge_point_mask(tree, samples.normals, options.edge_radius, options.edge_dot_threshold, options.threads);
  return select(samples.points, mask);
}

}  // namespace

PointTree::PointTree(std::vector<Vec3> points) : points_(std::move(points)), adaptor_{&points_} {
  index_ = std::make_unique<Index>(3, adaptor_, nanoflann::KDTreeSingleIndexAdaptorParams(10));
}

PointTree::Neighbor PointTree::nearest(const Vec3& q) const {
  Neighbor best;
  if (points_.empty()) return best;
  uint32_t index = 0;
  double squared_distance = 0.0;
  nanoflann::KNNResultSet<double, uint32_t> set(1);
  set.init(&index, &squared_distance);
  const double query[3] = {q.x(), q.y(), q.z()};
  index_->findNeighbors(set, query, NanoflannSearchParams());
  best.index = static_cast<int32_t>(index);
  best.squared_distance = squared_distance;
  return best;
}

PointTree::Neighbor PointTree::nearest(const Vec3& q, int32_t hint) const {
  uint32_t index = static_cast<uint32_t>(hint);
  double squared_distance = (points_[static_cast<size_t>(hint)] - q).squaredNorm();
  nanoflann::KNNResultSet<double, uint32_t> set(1);
  set.init(&index, &squared_distance);
  set.addPoint(squared_distance, index);
  const double query[3] = {q.x(), q.y(), q.z()};
  index_->findNeighbors(set, query, NanoflannSearchParams());
  Neighbor best;
  best.index = static_cast<int32_t>(index);
  best.squared_distance = squared_distance;
  return best;
}

namespace {

// Spreads the low 21 bits of x to every third bit.
uint64_t spread_bits(uint64_t x) {
  x &= 0x1fffff;
  x = (x | x << 32) & 0x1f00000000ffffULL;
  x = (x | x << 16) & 0x1f0000ff0000ffULL;
  x = (x | x << 8) & 0x100f00f00f00f00fULL;
  x = (x | x << 4) & 0x10c30c30c30c30c3ULL;
  x = (x | x << 2) & 0x1249249249249249ULL;
  return x;
}

// Query indices sorted along a Morton curve over the queries' bounding box (ties by index).
std::vector<int32_t> morton_order(const std::vector<Vec3>& points) {
  Vec3 lo = Vec3::Constant(std::numeric_limits<double>::infinity()), hi = -lo;
  for (const Vec3& p : points) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  const Vec3 extent = (hi - lo).cwiseMax(Vec3::Constant(1e-300));
  std::vector<std::pair<uint64_t, int32_t>> keyed(points.size());  // (n) (code, index)
  for (size_t i = 0; i < points.size(); ++i) {
    uint64_t code = 0;
    for (int axis = 0; axis < 3; ++axis) {
      const double t = std::clamp((points[i][axis] - lo[axis]) / extent[axis], 0.0, 1.0);
      code |= spread_bits(static_cast<uint64_t>(t * 2097151.0)) << axis;
    }
    keyed[i] = {code, static_cast<int32_t>(i)};
  }
  std::sort(keyed.begin(), keyed.end());
  std::vector<int32_t> order(points.size());  // (n)
  for (size_t i = 0; i < keyed.size(); ++i) order[i] = keyed[i].second;
  return order;
}

constexpr int64_t kNearestBlock = 256;  // queries per block; fixed, so results ignore threads

}  // namespace

NearestPass nearest_pass(const PointTree& target, const std::vector<Vec3>& query, int threads) {
  NearestPass pass;
  pass.distance.assign(query.size(), std::numeric_limits<double>::infinity());
  pass.index.assign(query.size(), -1);
  if (target.size() == 0 || query.empty()) return pass;
  const std::vector<int32_t> order = morton_order(query);
  const int64_t n = static_cast<int64_t>(query.size());
  const int64_t n_blocks = (n + kNearestBlock - 1) / kNearestBlock;
#pragma omp parallel for num_threads(resolve_threads(threads)) schedule(dynamic, 4)
  for (int64_t b = 0; b < n_blocks; ++b) {
    int32_t hint = -1;
    for (int64_t k = b * kNearestBlock; k < std::min(n, (b + 1) * kNearestBlock); ++k) {
      const size_t i = static_cast<size_t>(order[static_cast<size_t>(k)]);
      const PointTree::Neighbor nb = hint < 0 ? target.nearest(query[i]) : target.nearest(query[i], hint);
      pass.distance[i] = std::sqrt(nb.squared_distance);
      pass.index[i] = nb.index;
      hint = nb.index;
    }
  }
  return pass;
}

Status check_samples(const SurfaceSamples& samples, const char* what) {
  const std::string name(what);
  if (samples.points.empty()) return input_error(name + ": no samples");
  if (samples.points.size() > static_cast<size_t>(INT32_MAX)) return input_error(name + ": too many samples");
  if (samples.normals.size() != samples.points.size()) {
    return input_error(name + ": " + std::to_string(samples.points.size()) + " points but " +
                       std::to_string(samples.normals.size()) + " normals");
  }
  for (size_t i = 0; i < samples.points.size(); ++i) {
    if (!samples.points[i].allFinite()) return input_error(name + ": point " + std::to_string(i) + " is not finite");
    const double length_sq = samples.normals[i].squaredNorm();
    // NaN fails this test too.
    if (!(std::abs(length_sq - 1.0) <= 1e-6)) {
      return input_error(name + ": normal " + std::to_string(i) + " is not unit length");
    }
  }
  return Status::ok_status();
}

Result<PointSetMetrics> point_set_metrics(const SurfaceSamples& ref, const SurfaceSamples& gen,
                                          const MetricOptions& options) {
  MM_RETURN_IF_ERROR(check_samples(ref, "reference samples"));
  MM_RETURN_IF_ERROR(check_samples(gen, "generated samples"));
  const PointTree ref_tree(ref.points);
  const PointTree gen_tree(gen.points);
  return point_metrics_from_trees(ref, gen, ref_tree, gen_tree, options);
}

std::vector<uint8_t> edge_point_mask(const PointTree& tree, const std::vector<Vec3>& normals, double radius,
                                     double dot_threshold, int threads) {
  const std::vector<Vec3>& points = tree.points();
  std::vector<uint8_t> mask(points.size(), 0);  // (n)
  const double radius_sq = radius * radius;
  const int64_t n = static_cast<int64_t>(points.size());
#pragma omp parallel for num_threads(resolve_threads(threads)) schedule(dynamic, 512)
  for (int64_t i = 0; i < n; ++i) {
    const Vec3& normal = normals[static_cast<size_t>(i)];
    const bool edge = tree.any_within(points[static_cast<size_t>(i)], radius_sq, [&](int32_t j) {
      return std::abs(normal.dot(normals[static_cast<size_t>(j)])) < dot_threshold;
    });
    mask[static_cast<size_t>(i)] = edge ? 1 : 0;
  }
  return mask;
}

std::vector<Vec3> edge_points(const SurfaceSamples& samples, const MetricOptions& options) {
  const PointTree tree(samples.points);
  return edge_points_from_tree(samples, tree, options);
}

EdgeSetMetrics edge_set_metrics(const std::vector<Vec3>& ref_edges, const std::vector<Vec3>& gen_edges,
                                const MetricOptions& options) {
  EdgeSetMetrics m;
  m.ref_edge_points = ref_edges.size();
  m.gen_edge_points = gen_edges.size();
  if (ref_edges.empty()) {
    // NMC: a reference without edges cannot be missed.
    m.ref_without_edges = true;
    m.ecd = 0.0;
    m.ef1 = 1.0;
    m.precision = 1.0;
    m.recall = 1.0;
    return m;
  }
  std::vector<Vec3> gen_set = gen_edges;
  if (gen_set.empty()) {
    m.gen_penalty = true;
    gen_set.assign(static_cast<size_t>(std::max(1, options.edge_penalty_points)), Vec3::Zero());
  }
  const PointTree ref_tree(ref_edges);
  const PointTree gen_tree(gen_set);
  const NearestPass ref_to_gen = nearest_pass(gen_tree, ref_edges, options.threads);
  const NearestPass gen_to_ref = nearest_pass(ref_tree, gen_set, options.threads);
  m.ecd = mean_squared(ref_to_gen.distance) + mean_squared(gen_to_ref.distance);
  m.recall = fraction_below(ref_to_gen.distance, options.ef1_threshold);
  m.precision = fraction_below(gen_to_ref.distance, options.ef1_threshold);
  m.ef1 = f1_of(m.precision, m.recall);
  return m;
}

Result<SampleMetrics> sample_metrics(const SurfaceSamples& ref, const SurfaceSamples& gen,
                                     const MetricOptions& options) {
  MM_RETURN_IF_ERROR(check_samples(ref, "reference samples"));
  MM_RETURN_IF_ERROR(check_samples(gen, "generated samples"));
  const PointTree ref_tree(ref.points);
  const PointTree gen_tree(gen.points);
  SampleMetrics m;
  m.points = point_metrics_from_trees(ref, gen, ref_tree, gen_tree, options);
  m.edges = edge_set_metrics(edge_points_from_tree(ref, ref_tree, options),
                             edge_points_from_tree(gen, gen_tree, options), options);
  return m;
}

}  // namespace mm
