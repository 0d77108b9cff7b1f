// `--segment auto`: regions bounded by creases, then regions above the size bound split by
// crease-weighted growth from farthest-point seeds (docs/pipeline.md, section 2).
#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <queue>
#include <set>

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
// neighbours that stay within max_faces. Labels without neighbours stay as they are. In rounds:
// a label changed in a round is not touched again until the next. A round looks only at the
// small labels, and recomputes the shared edge lengths only of those next to a merge (summed in
// face order, as a full recount would), so the cost follows the slivers, not the mesh.
void merge_slivers(const FaceGraph& g, std::vector<int32_t>& labels, int min_faces, int max_faces) {
  if (labels.empty()) return;
  const size_t n_labels = static_cast<size_t>(*std::max_element(labels.begin(), labels.end())) + 1;
  std::vector<int64_t> size(n_labels, 0);
  std::vector<std::vector<int32_t>> members(n_labels);  // faces of each label
  for (size_t f = 0; f < labels.size(); ++f) {
    ++size[labels[f]];
    members[labels[f]].push_back(static_cast<int32_t>(f));
  }
  std::set<int32_t> small, dirty;
  for (size_t l = 0; l < n_labels; ++l)
    if (size[l] > 0 && size[l] < min_faces) small.insert(static_cast<int32_t>(l));
  dirty = small;
  std::map<int32_t, std::map<int32_t, double>> shared;  // small label -> neighbour label -> edge length
  for (;;) {
    for (int32_t l : dirty) {
      shared.erase(l);
      if (!small.count(l)) continue;
      std::vector<int32_t>& faces = members[l];
      std::sort(faces.begin(), faces.end());
      std::map<int32_t, double> lengths;
      for (int32_t f : faces)
        for (int32_t k = g.offsets[f]; k < g.offsets[f + 1]; ++k) {
          const int32_t other = labels[g.links[k].face];
          if (other != l) lengths[other] += g.links[k].edge_length;
        }
      if (!lengths.empty()) shared.emplace(l, std::move(lengths));
    }
    dirty.clear();
    // Smallest slivers first.
    std::vector<std::pair<int64_t, int32_t>> slivers;
    for (const auto& [l, neighbours] : shared) slivers.push_back({size[l], l});
    std::sort(slivers.begin(), slivers.end());
    std::vector<std::pair<int32_t, int32_t>> merges;  // (sliver, target)
    std::set<int32_t> touched;
    for (const auto& [sliver_size, sliver] : slivers) {
      if (touched.count(sliver)) continue;
      int32_t target = -1;
      bool target_fits = false;
      double target_shared = -1;
      for (const auto& [l, length] : shared[sliver]) {
        if (touched.count(l)) continue;
        const bool fits = size[l] + sliver_size <= max_faces;
        if ((fits && !target_fits) || (fits == target_fits && length > target_shared)) {
          target = l;
          target_fits = fits;
          target_shared = length;
        }
      }
      if (target < 0) continue;
      merges.push_back({sliver, target});
      touched.insert(sliver);
      touched.insert(target);
    }
    if (merges.empty()) return;
    for (const auto& [sliver, target] : merges) {
      for (const auto& [l, length] : shared[sliver]) dirty.insert(l);
      dirty.insert(target);
      for (int32_t f : members[sliver]) labels[f] = target;
      members[target].insert(members[target].end(), members[sliver].begin(), members[sliver].end());
      members[sliver].clear();
      size[target] += size[sliver];
      size[sliver] = 0;
      small.erase(sliver);
      shared.erase(sliver);
      if (size[target] >= min_faces) small.erase(target);
    }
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
