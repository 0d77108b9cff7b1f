// `--segment auto`: regions bounded by creases, then regions above the size bound split by
// crease-weighted growth from farthest-point seeds (docs/pipeline.md, section 2).
#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <queue>
#include <unordered_map>

#include "../up_axis.h"
#include "shared.h"

namespace mm::segment_modes {

namespace {

// Crossing a crease is made expensive, so grown regions meet along sharp and concave edges.
constexpr double kCreaseWeight = 20.0;
constexpr double kConcaveFactor = 2.0;
constexpr int kLloydIterations = 3;
// Edges bent by more than this (between face normals) bound the first-stage regions.
constexpr double kSharpAngleDegrees = 40.0;

double link_cost(const FaceGraph& g, int32_t f, const FaceLink& link) {
  const double distance = (g.centroids[f] - g.centroids[link.face]).norm();
  const double bend = std::max(0.0, 1.0 - static_cast<double>(link.cos_dihedral));
  return distance * (1.0 + kCreaseWeight * bend * (link.concave ? kConcaveFactor : 1.0));
}

// Regions that never cross a link sharper than the sharp angle.
std::vector<int32_t> crease_regions(const FaceGraph& g) {
  const double cos_sharp = std::cos(kSharpAngleDegrees * M_PI / 180.0);
  return flood_fill(g, [cos_sharp](int32_t, const FaceLink& link) { return link.cos_dihedral >= cos_sharp; });
}

// Multi-source Dijkstra on the faces whose `region` equals `region_id`, with crease-weighted
// costs. Writes labels first_label + seed index. Every face of the region is reached (regions
// are edge-connected), and each grown region is connected (its shortest-path tree).
void grow_regions(const FaceGraph& g, const std::vector<int32_t>& region, int32_t region_id,
                  const std::vector<int32_t>& faces, const std::vector<int32_t>& seeds, int32_t first_label,
                  std::vector<double>& distance, std::vector<int32_t>& labels) {
  using Item = std::pair<double, int32_t>;
  std::priority_queue<Item, std::vector<Item>, std::greater<Item>> queue;
  for (int32_t f : faces) distance[f] = std::numeric_limits<double>::infinity();
  for (size_t s = 0; s < seeds.size(); ++s) {
    distance[seeds[s]] = 0.0;
    labels[seeds[s]] = first_label + static_cast<int32_t>(s);
    queue.push({0.0, seeds[s]});
  }
  while (!queue.empty()) {
    const auto [d, f] = queue.top();
    queue.pop();
    if (d > distance[f]) continue;
    for (int32_t k = g.offsets[f]; k < g.offsets[f + 1]; ++k) {
      const FaceLink& link = g.links[k];
      if (region[link.face] != region_id) continue;
      const double nd = d + link_cost(g, f, link);
      if (nd < distance[link.face]) {
        distance[link.face] = nd;
        labels[link.face] = labels[f];
        queue.push({nd, link.face});
      }
    }
  }
}

// Splits the faces of `region_id` into k crease-aware regions (FPS seeds from the region's
// lowest face, Dijkstra growth, a few Lloyd steps); labels from next_label on.
void split_region(const FaceGraph& g, const std::vector<int32_t>& region, int32_t region_id,
                  const std::vector<int32_t>& faces, size_t k, int up_axis, int32_t& next_label,
                  std::vector<double>& distance, std::vector<int32_t>& labels) {
  int32_t lowest = faces[0];
  for (int32_t f : faces)
    if (lower_point(g.centroids[f], g.centroids[lowest], up_axis)) lowest = f;
  std::vector<int32_t> seeds = farthest_faces(g, faces, lowest, k);
  const int32_t first_label = next_label;
  for (int iteration = 0; iteration <= kLloydIterations; ++iteration) {
    grow_regions(g, region, region_id, faces, seeds, first_label, distance, labels);
    if (iteration == kLloydIterations) break;
    // Move each seed to the face nearest its region's area-weighted centroid.
    std::vector<Vec3> sum(seeds.size(), Vec3::Zero());
    std::vector<double> area(seeds.size(), 0.0);
    for (int32_t f : faces) {
      const int32_t s = labels[f] - first_label;
      sum[s] += g.areas[f] * g.centroids[f];
      area[s] += g.areas[f];
    }
    std::vector<double> best(seeds.size(), std::numeric_limits<double>::infinity());
    std::vector<int32_t> moved = seeds;
    for (int32_t f : faces) {
      const int32_t s = labels[f] - first_label;
      if (area[s] <= 0) continue;
      const double d = (g.centroids[f] - sum[s] / area[s]).squaredNorm();
      if (d < best[s]) {
        best[s] = d;
        moved[s] = f;
      }
    }
    if (moved == seeds) break;
    seeds = moved;
  }
  next_label += static_cast<int32_t>(seeds.size());
}

// Merges labels smaller than min_faces into the adjacent label sharing the longest edge, preferring
// neighbours that stay within max_faces (ties: the lower label). Smallest label first (ties: the
// lower label), one merge at a time, so a region may take in any number of slivers. Labels without
// neighbours stay as they are. Only small labels keep their faces and shared edge lengths, updated
// at each merge, so the cost follows the slivers, not the mesh.
void merge_slivers(const FaceGraph& g, std::vector<int32_t>& labels, int min_faces, int max_faces) {
  if (labels.empty()) return;
  const size_t n_labels = static_cast<size_t>(*std::max_element(labels.begin(), labels.end())) + 1;
  std::vector<int64_t> size(n_labels, 0);
  for (int32_t l : labels) ++size[l];
  struct Small {
    std::vector<int32_t> faces;
    std::map<int32_t, double> shared;  // neighbour label -> length of the edges between them
  };
  std::unordered_map<int32_t, Small> small;
  for (size_t f = 0; f < labels.size(); ++f) {
    const int32_t l = labels[f];
    if (size[l] >= min_faces) continue;
    Small& s = small[l];
    s.faces.push_back(static_cast<int32_t>(f));
    for (int32_t k = g.offsets[f]; k < g.offsets[f + 1]; ++k) {
      const int32_t other = labels[g.links[k].face];
      if (other != l) s.shared[other] += g.links[k].edge_length;
    }
  }
  using Item = std::pair<int64_t, int32_t>;  // (size, label)
  std::priority_queue<Item, std::vector<Item>, std::greater<Item>> queue;
  for (const auto& [l, s] : small) queue.push({size[l], l});
  while (!queue.empty()) {
    const auto [sliver_size, sliver] = queue.top();
    queue.pop();
    const auto it = small.find(sliver);
    if (it == small.end() || size[sliver] != sliver_size || it->second.shared.empty()) continue;
    Small sliver_state = std::move(it->second);
    small.erase(it);
    int32_t target = -1;
    bool target_fits = false;
    double target_shared = -1;
    for (const auto& [l, length] : sliver_state.shared) {
      const bool fits = size[l] + sliver_size <= max_faces;
      if ((fits && !target_fits) || (fits == target_fits && length > target_shared)) {
        target = l;
        target_fits = fits;
        target_shared = length;
      }
    }
    for (int32_t f : sliver_state.faces) labels[f] = target;
    size[target] += sliver_size;
    size[sliver] = 0;
    // Small neighbours now border the target where they bordered the sliver.
    for (const auto& [l, length] : sliver_state.shared) {
      if (l == target) continue;
      const auto neighbour = small.find(l);
      if (neighbour == small.end()) continue;
      auto& shared = neighbour->second.shared;
      const auto entry = shared.find(sliver);
      shared[target] += entry->second;
      shared.erase(entry);
    }
    const auto target_it = small.find(target);
    if (target_it == small.end()) continue;
    if (size[target] >= min_faces) {
      small.erase(target_it);
      continue;
    }
    Small& t = target_it->second;
    t.faces.insert(t.faces.end(), sliver_state.faces.begin(), sliver_state.faces.end());
    t.shared.erase(sliver);
    for (const auto& [l, length] : sliver_state.shared)
      if (l != target) t.shared[l] += length;
    queue.push({size[target], target});
  }
}

}  // namespace

std::vector<int32_t> automatic_labels(const FaceGraph& g, const SegmentOptions& options, int min_faces) {
  std::vector<int32_t> labels = crease_regions(g);
  merge_slivers(g, labels, min_faces, options.patch_faces);
  int32_t next_label = *std::max_element(labels.begin(), labels.end()) + 1;
  std::vector<double> distance(g.n_faces());
  // A split part may still be above the bound: split again until none is.
  for (bool split_any = true; split_any;) {
    split_any = false;
    std::map<int32_t, std::vector<int32_t>> members;
    for (size_t f = 0; f < labels.size(); ++f) members[labels[f]].push_back(static_cast<int32_t>(f));
    const std::vector<int32_t> region = labels;
    for (const auto& [l, faces] : members) {
      if (static_cast<int64_t>(faces.size()) <= options.patch_faces) continue;
      const size_t k = std::max<size_t>(2, static_cast<size_t>(std::ceil(faces.size() / (0.7 * options.patch_faces))));
      split_region(g, region, l, faces, k, options.up_axis, next_label, distance, labels);
      split_any = true;
    }
  }
  merge_slivers(g, labels, min_faces, options.patch_faces);
  merge_tiny_components(g, labels, min_faces);
  return labels;
}

}  // namespace mm::segment_modes
