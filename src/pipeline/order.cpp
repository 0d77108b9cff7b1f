#include "meshmosaic/pipeline/order.h"

#include <algorithm>
#include <deque>
#include <set>
#include <utility>

#include "meshmosaic/pipeline/face_graph.h"
#include "up_axis.h"

namespace mm {

std::vector<PatchInfo> describe_patches(const Mesh& mesh, const std::vector<int32_t>& labels, int32_t n_patches,
                                        const FaceGraph* graph) {
  const FaceGraph own = graph ? FaceGraph{} : build_face_graph(mesh);
  const FaceGraph& g = graph ? *graph : own;
  std::vector<PatchInfo> patches(n_patches);
  std::vector<double> area(n_patches, 0.0);
  std::vector<std::set<int32_t>> neighbours(n_patches);
  for (size_t f = 0; f < labels.size(); ++f) {
    const int32_t p = labels[f];
    patches[p].faces.push_back(static_cast<int32_t>(f));
    // Degenerate faces still count, with a tiny weight, so a patch of only such faces has a centroid.
    const double w = g.areas[f] + 1e-300;
    patches[p].centroid += w * g.centroids[f];
    area[p] += w;
    for (int32_t k = g.offsets[f]; k < g.offsets[f + 1]; ++k) {
      const int32_t q = labels[g.links[k].face];
      if (q != p) neighbours[p].insert(q);
    }
  }
  // Patches meeting only at a corner share a seam vertex too: (vertex, patch) pairs grouped by vertex.
  std::vector<std::pair<int32_t, int32_t>> vertex_patch;
  vertex_patch.reserve(3 * labels.size());
  for (size_t f = 0; f < labels.size(); ++f)
    for (int32_t v : mesh.faces[f]) vertex_patch.emplace_back(v, labels[f]);
  std::sort(vertex_patch.begin(), vertex_patch.end());
  vertex_patch.erase(std::unique(vertex_patch.begin(), vertex_patch.end()), vertex_patch.end());
  std::vector<std::set<int32_t>> touching(n_patches);
  for (size_t i = 0; i < vertex_patch.size();) {
    size_t j = i;
    while (j < vertex_patch.size() && vertex_patch[j].first == vertex_patch[i].first) ++j;
    for (size_t a = i; a < j; ++a)
      for (size_t b = i; b < j; ++b)
        if (a != b) touching[vertex_patch[a].second].insert(vertex_patch[b].second);
    i = j;
  }
  for (int32_t p = 0; p < n_patches; ++p) {
    if (area[p] > 0) patches[p].centroid /= area[p];
    patches[p].neighbours.assign(neighbours[p].begin(), neighbours[p].end());
    patches[p].touching.assign(touching[p].begin(), touching[p].end());
  }
  return patches;
}

std::vector<int32_t> bfs_patch_order(const std::vector<PatchInfo>& patches, int up_axis) {
  // Equal heights fall back on the patch id, so the order is total.
  const auto lower = [&](int32_t p, int32_t q) {
    return std::pair(height_key(patches[p].centroid, up_axis), p) <
           std::pair(height_key(patches[q].centroid, up_axis), q);
  };
  const int32_t n = static_cast<int32_t>(patches.size());
  std::vector<int32_t> by_height(n);
  for (int32_t p = 0; p < n; ++p) by_height[p] = p;
  std::sort(by_height.begin(), by_height.end(), lower);

  std::vector<char> visited(n, 0);
  std::vector<int32_t> order;
  order.reserve(n);
  std::deque<int32_t> queue;
  std::vector<int32_t> next;
  for (int32_t start : by_height) {
    if (visited[start]) continue;
    visited[start] = 1;
    queue.push_back(start);
    while (!queue.empty()) {
      const int32_t p = queue.front();
      queue.pop_front();
      order.push_back(p);
      next.clear();
      for (int32_t q : patches[p].neighbours)
        if (!visited[q]) next.push_back(q);
      std::sort(next.begin(), next.end(), lower);
      for (int32_t q : next) {
        visited[q] = 1;
        queue.push_back(q);
      }
    }
  }
  return order;
}

}  // namespace mm
