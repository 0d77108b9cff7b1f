#include "meshmosaic/pipeline/boundary.h"

#include <nanoflann.hpp>

#include <algorithm>
#include <cmath>

#include "meshmosaic/mesh/geometry.h"

namespace mm {

namespace {

struct CentroidCloud {
  std::vector<Vec3> points;  // (n, 3)
  size_t kdtree_get_point_count() const { return points.size(); }
  double kdtree_get_pt(size_t i, size_t dim) const { return points[i][dim]; }
  template <class Box>
  bool kdtree_get_bbox(Box&) const { return false; }
};

using CentroidTree =
    nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<double, CentroidCloud>, CentroidCloud, 3, uint32_t>;

}  // namespace

std::vector<int32_t> select_boundary_faces(const Mesh& generated, const Mesh& input,
                                           const std::vector<int32_t>& patch_faces,
                                           const BoundaryOptions& options) {
  if (generated.faces.empty() || patch_faces.empty() || options.max_faces <= 0) return {};
  // Triangles of the patch, indexed by centroid; a triangle can be nearer than its centroid by at
  // most its largest centroid-to-corner distance, so searching margin + that radius is exact.
  CentroidCloud cloud;
  cloud.points.reserve(patch_faces.size());
  double reach = 0;
  for (int32_t f : patch_faces) {
    const Face& t = input.faces[f];
    const Vec3 c = (input.vertices[t[0]] + input.vertices[t[1]] + input.vertices[t[2]]) / 3.0;
    cloud.points.push_back(c);
    for (int32_t v : t) reach = std::max(reach, (input.vertices[v] - c).norm());
  }
  CentroidTree tree(3, cloud, nanoflann::KDTreeSingleIndexAdaptorParams(16));
  tree.buildIndex();
  const BoundingBox box = bounding_box(input, patch_faces);
  const double search = options.margin + reach;

  std::vector<std::pair<double, int32_t>> candidates;  // (distance, generated face)
  std::vector<std::pair<uint32_t, double>> matches;
  for (size_t g = 0; g < generated.faces.size(); ++g) {
    const Face& t = generated.faces[g];
    const Vec3 c = (generated.vertices[t[0]] + generated.vertices[t[1]] + generated.vertices[t[2]]) / 3.0;
    if ((c - box.min).minCoeff() < -options.margin || (box.max - c).minCoeff() < -options.margin) continue;
    matches.clear();
    tree.radiusSearch(c.data(), search * search, matches, nanoflann::SearchParams(32, 0, false));
    double best = INFINITY;
    for (const auto& [k, d2] : matches) {
      const Face& p = input.faces[patch_faces[k]];
      const Vec3 q = closest_point_on_triangle(c, input.vertices[p[0]], input.vertices[p[1]], input.vertices[p[2]]);
      best = std::min(best, (q - c).norm());
    }
    if (best <= options.margin) candidates.push_back({best, static_cast<int32_t>(g)});
  }
  std::sort(candidates.begin(), candidates.end());
  if (candidates.size() > static_cast<size_t>(options.max_faces)) candidates.resize(options.max_faces);
  std::vector<int32_t> faces(candidates.size());
  for (size_t i = 0; i < candidates.size(); ++i) faces[i] = candidates[i].second;
  return faces;
}

}  // namespace mm
