// Point-set metrics of the evaluation protocol (docs/evaluation.md): HD, CD-L1, CD-L2, NC, F1 on
// two sets of oriented samples, and ECD/EF1 on the edge points extracted from them, with the
// constants and degenerate-case rules of the NMC evaluation script.
//
// Every function here is deterministic and gives bit-identical results for any thread count:
// parallel loops write one result per query index and all sums run sequentially afterwards.
//
//   SurfaceSamples ref = ..., gen = ...;        // points + unit normals, same frame
//   MM_ASSIGN_OR_RETURN(SampleMetrics m, sample_metrics(ref, gen, MetricOptions{}));
//   double f1 = m.points.f1, ecd = m.edges.ecd;
#pragma once

#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <utility>
#include <vector>

#include <nanoflann.hpp>

#include "meshmosaic/core/status.h"
#include "meshmosaic/mesh/mesh.h"
#include "meshmosaic/mesh/preprocess.h"

namespace mm {

#if NANOFLANN_VERSION >= 0x150
using NanoflannSearchParams = nanoflann::SearchParameters;
#else
using NanoflannSearchParams = nanoflann::SearchParams;
#endif

// The protocol's constants, all absolute distances in the evaluation frame (the normalised
// unit cube by default). Changing them makes numbers incomparable with the paper's table.
struct MetricOptions {
  double f1_threshold = 0.003;       // F1: a sample counts when its NN distance is strictly below
  double edge_radius = 0.004;        // edge points: neighbourhood ball, boundary included
  double edge_dot_threshold = 0.2;   // edge point: some neighbour with |n_p . n_q| strictly below
  double ef1_threshold = 0.005;      // EF1: strictly below
  int32_t edge_penalty_points = 486; // GEN without edge points: this many points at the origin
  int threads = 0;                   // OpenMP threads; <= 0: the OpenMP default
};

// A k-d tree (nanoflann, exact search, Euclidean) over its own copy of a point set. Built once,
// then queried concurrently from any number of threads.
class PointTree {
 public:
  struct Neighbor {
    int32_t index = -1;                                         // -1 when the tree is empty
    double squared_distance = std::numeric_limits<double>::infinity();
  };

  explicit PointTree(std::vector<Vec3> points);  // points: (n, 3)
  PointTree(const PointTree&) = delete;
  PointTree& operator=(const PointTree&) = delete;

  size_t size() const { return points_.size(); }
  const std::vector<Vec3>& points() const { return points_; }

  // The nearest point to q. Among equidistant points the tree's visiting order decides, which is
  // fixed for a given point set (and hint).
  Neighbor nearest(const Vec3& q) const;
  // The same search started from a known point (an upper bound that prunes most of the tree when
  // it is close, e.g. the answer for a nearby query). hint must be a valid index.
  Neighbor nearest(const Vec3& q, int32_t hint) const;

  // Whether some point p with |p - q|^2 <= radius_squared satisfies pred(index). Stops at the first
  // one found. The boundary is included, as in a ball query (sklearn query_radius).
  template <class Pred>
  bool any_within(const Vec3& q, double radius_squared, Pred pred) const;

 private:
  struct Adaptor {
    const std::vector<Vec3>* points;
    size_t kdtree_get_point_count() const { return points->size(); }
    double kdtree_get_pt(size_t i, size_t dim) const { return (*points)[i][static_cast<Eigen::Index>(dim)]; }
    template <class Box>
    bool kdtree_get_bbox(Box&) const { return false; }
  };
  using Index = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<double, Adaptor, double>,
                                                    Adaptor, 3, uint32_t>;

  // Feeds points inside the closed ball to a predicate; nanoflann stops when addPoint says false.
  template <class Pred>
  struct BallPredicateSet {
    using DistanceType = double;
    using IndexType = uint32_t;
    double radius_squared;
    double bound;  // smallest double above radius_squared: nanoflann keeps points with dist < bound
    Pred* pred;
    bool found = false;
    bool full() const { return true; }
    double worstDist() const { return bound; }
    bool addPoint(double dist, uint32_t index) {
      if (dist <= radius_squared && (*pred)(static_cast<int32_t>(index))) {
        found = true;
        return false;
      }
      return true;
    }
  };

  std::vector<Vec3> points_;
  Adaptor adaptor_;
  std::unique_ptr<Index> index_;
};

// One direction of the nearest-neighbour pass: for each query point, its nearest target point.
// Queries run in Morton order in fixed blocks, each query hinted with its predecessor's answer;
// the block layout does not depend on the thread count, so neither does any result.
struct NearestPass {
  std::vector<double> distance;  // (n_query) Euclidean distance to the nearest target point
  std::vector<int32_t> index;    // (n_query) index of that target point
};
NearestPass nearest_pass(const PointTree& target, const std::vector<Vec3>& query, int threads = 0);

// The surface metrics. "ref -> gen" means: for every reference sample, the distance to the
// nearest generated sample (the recall side); "gen -> ref" is the precision side.
struct PointSetMetrics {
  double hd = 0.0;     // max(ref_to_gen_max, gen_to_ref_max)
  double cd_l1 = 0.0;  // ref_to_gen_mean + gen_to_ref_mean (Euclidean, not squared)
  double cd_l2 = 0.0;  // ref_to_gen_mean_sq + gen_to_ref_mean_sq (a sum, not 0.5 x sum)
  double nc = 0.0;     // 0.5 * (mean |n . n_nn| ref -> gen + mean gen -> ref)
  double f1 = 0.0;     // harmonic mean of precision and recall, 0 when both are 0
  double precision = 0.0;  // fraction of gen samples with NN distance < f1_threshold
  double recall = 0.0;     // fraction of ref samples with NN distance < f1_threshold
  double ref_to_gen_max = 0.0, gen_to_ref_max = 0.0;
  double ref_to_gen_mean = 0.0, gen_to_ref_mean = 0.0;
  double ref_to_gen_mean_sq = 0.0, gen_to_ref_mean_sq = 0.0;
  double ref_to_gen_nc = 0.0, gen_to_ref_nc = 0.0;
};

// The edge metrics on the two edge-point sets.
struct EdgeSetMetrics {
  double ecd = 0.0;        // CD-L2 formula on the edge points
  double ef1 = 1.0;        // F1 formula on the edge points, ef1_threshold
  double precision = 0.0;  // as F1, on the edge points
  double recall = 0.0;
  size_t ref_edge_points = 0;
  size_t gen_edge_points = 0;
  bool ref_without_edges = false;  // the reference has none: ECD = 0 and EF1 = 1 by rule
  bool gen_penalty = false;        // GEN has none: edge_penalty_points origin points stood in
};

struct SampleMetrics {
  PointSetMetrics points;
  EdgeSetMetrics edges;
};

// Checks a sample set: non-empty, normals (n, 3) alongside the points, all finite, unit normals.
// `what` names the set in the message ("reference samples: ...").
Status check_samples(const SurfaceSamples& samples, const char* what);

// HD, CD-L1, CD-L2, NC and F1. Errors (bad_input) when a set fails check_samples.
Result<PointSetMetrics> point_set_metrics(const SurfaceSamples& ref, const SurfaceSamples& gen,
                                          const MetricOptions& options = {});

// Edge-point flags for a cloud given its own tree: sample p is an edge point when some sample q of
// the same cloud with |p - q| <= radius has |n_p . n_q| < dot_threshold.
std::vector<uint8_t> edge_point_mask(const PointTree& tree, const std::vector<Vec3>& normals,
                                     double radius, double dot_threshold, int threads = 0);  // (n)
// The edge points of a sample set (in sample order).
std::vector<Vec3> edge_points(const SurfaceSamples& samples, const MetricOptions& options = {});

// ECD and EF1 from the two edge-point sets, with the NMC rules for empty sets.
EdgeSetMetrics edge_set_metrics(const std::vector<Vec3>& ref_edges, const std::vector<Vec3>& gen_edges,
                                const MetricOptions& options = {});

// Everything: point-set metrics plus edge extraction and edge metrics, reusing the k-d trees.
Result<SampleMetrics> sample_metrics(const SurfaceSamples& ref, const SurfaceSamples& gen,
                                     const MetricOptions& options = {});

// ---- template implementation ----------------------------------------------------------------------

template <class Pred>
bool PointTree::any_within(const Vec3& q, double radius_squared, Pred pred) const {
  if (points_.empty() || !(radius_squared >= 0.0)) return false;
  BallPredicateSet<Pred> set{radius_squared,
                             std::nextafter(radius_squared, std::numeric_limits<double>::infinity()), &pred};
  const double query[3] = {q.x(), q.y(), q.z()};
  index_->findNeighbors(set, query, NanoflannSearchParams());
  return set.found;
}

}  // namespace mm
