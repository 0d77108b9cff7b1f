#include "shared.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <queue>

#include <nanoflann.hpp>

namespace mm::segment_modes {

namespace {

struct CentroidsOf {
  const FaceGraph& g;
  const std::vector<int32_t>& faces;
  size_t kdtree_get_point_count() const { return faces.size(); }
  double kdtree_get_pt(size_t i, size_t dim) const { return g.centroids[faces[i]][dim]; }
  template <class Box>
  bool kdtree_get_bbox(Box&) const { return false; }
};
using CentroidTree =
    nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<double, CentroidsOf>, CentroidsOf, 3, uint32_t>;

}  // namespace

// The brute-force rule (each round: every face's squared distance to its nearest seed, the next
// seed the first face farthest from all), computed exactly with less work: a new seed can only
// lower the distance of faces nearer to it than the last farthest distance, found by a radius
// search; the farthest face comes off a heap ordered by (distance, -position).
std::vector<int32_t> farthest_faces(const FaceGraph& g, const std::vector<int32_t>& faces, int32_t first, size_t k) {
  std::vector<int32_t> seeds = {first};
  if (faces.empty()) return seeds;
  const CentroidsOf cloud{g, faces};
  CentroidTree tree(3, cloud, nanoflann::KDTreeSingleIndexAdaptorParams(16));
  tree.buildIndex();
  std::vector<double> nearest(faces.size(), std::numeric_limits<double>::infinity());
  std::priority_queue<std::pair<double, int64_t>> farthest;  // (nearest, -position), stale entries skipped
  std::vector<std::pair<uint32_t, double>> matches;
  double radius_squared = std::numeric_limits<double>::infinity();
  while (seeds.size() < std::min(k, faces.size())) {
    const Vec3& last = g.centroids[seeds.back()];
    const auto lower = [&](size_t i) {
      const double d = (g.centroids[faces[i]] - last).squaredNorm();
      if (d < nearest[i]) {
        nearest[i] = d;
        farthest.push({d, -static_cast<int64_t>(i)});
      }
    };
    if (std::isinf(radius_squared)) {
      for (size_t i = 0; i < faces.size(); ++i) lower(i);
    } else {
      // The search's rounding may differ from squaredNorm's: a little slack, then the exact test.
      matches.clear();
      tree.radiusSearch(last.data(), radius_squared * (1 + 1e-9) + 1e-300, matches, nanoflann::SearchParams(32, 0, false));
      for (const auto& [i, d2] : matches) lower(i);
    }
    while (nearest[static_cast<size_t>(-farthest.top().second)] != farthest.top().first) farthest.pop();
    const auto [best_distance, position] = farthest.top();
    if (best_distance <= 0) break;  // all remaining faces coincide with a seed
    seeds.push_back(faces[static_cast<size_t>(-position)]);
    radius_squared = best_distance;
  }
  return seeds;
}

void merge_tiny_components(const FaceGraph& g, std::vector<int32_t>& labels, int min_faces) {
  int32_t n_components = 0;
  const std::vector<int32_t> component = edge_components(g, &n_components);
  std::vector<int64_t> size(n_components, 0);
  for (int32_t c : component) ++size[c];
  std::vector<char> tiny(n_components, 0);
  bool any_big = false;
  for (int32_t c = 0; c < n_components; ++c) {
    tiny[c] = size[c] < min_faces;
    any_big |= !tiny[c];
  }
  if (!any_big) return;  // nothing to join: every component stays as it is
  for (int32_t c = 0; c < n_components; ++c) {
    if (!tiny[c]) continue;
    // The component's lowest face stands for it.
    const int32_t anchor = static_cast<int32_t>(std::find(component.begin(), component.end(), c) - component.begin());
    double best = std::numeric_limits<double>::infinity();
    int32_t best_label = labels[anchor];
    for (size_t f = 0; f < labels.size(); ++f) {
      if (tiny[component[f]]) continue;
      const double d = (g.centroids[f] - g.centroids[anchor]).squaredNorm();
      if (d < best) {
        best = d;
        best_label = labels[f];
      }
    }
    for (size_t f = 0; f < labels.size(); ++f)
      if (component[f] == c) labels[f] = best_label;
  }
}

}  // namespace mm::segment_modes
