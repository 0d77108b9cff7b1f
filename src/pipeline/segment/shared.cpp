#include "shared.h"

#include <algorithm>
#include <limits>

namespace mm::segment_modes {

std::vector<int32_t> farthest_faces(const FaceGraph& g, const std::vector<int32_t>& faces, int32_t first, size_t k) {
  std::vector<int32_t> seeds = {first};
  std::vector<double> nearest(faces.size(), std::numeric_limits<double>::infinity());
  while (seeds.size() < std::min(k, faces.size())) {
    const Vec3& last = g.centroids[seeds.back()];
    size_t best = 0;
    double best_distance = -1;
    for (size_t i = 0; i < faces.size(); ++i) {
      nearest[i] = std::min(nearest[i], (g.centroids[faces[i]] - last).squaredNorm());
      if (nearest[i] > best_distance) {
        best_distance = nearest[i];
        best = i;
      }
    }
    if (best_distance <= 0) break;  // all remaining faces coincide with a seed
    seeds.push_back(faces[best]);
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
