#include "meshmosaic/pipeline/boundary.h"

#include <nanoflann.hpp>

#include <algorithm>
#include <cmath>
#include <queue>
#include <unordered_map>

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

// The patch's triangles indexed by centroid. A triangle can be nearer than its centroid by at most
// `reach` (its largest centroid-to-corner distance), which bounds every search below.
struct PatchSurface {
  const Mesh& input;
  const std::vector<int32_t>& faces;
  CentroidCloud cloud;
  double reach = 0;
  BoundingBox box;
  double slack = 0;

  PatchSurface(const Mesh& mesh, const std::vector<int32_t>& patch_faces) : input(mesh), faces(patch_faces) {
    cloud.points.reserve(faces.size());
    for (int32_t f : faces) {
      const Face& t = input.faces[f];
      const Vec3 c = (input.vertices[t[0]] + input.vertices[t[1]] + input.vertices[t[2]]) / 3.0;
      cloud.points.push_back(c);
      for (int32_t v : t) reach = std::max(reach, (input.vertices[v] - c).norm());
    }
    box = bounding_box(input, faces);
    slack = 1e-12 * (1 + std::max(box.min.cwiseAbs().maxCoeff(), box.max.cwiseAbs().maxCoeff()));
  }

  double triangle_distance(const Vec3& q, uint32_t k) const {
    const Face& p = input.faces[faces[k]];
    return (closest_point_on_triangle(q, input.vertices[p[0]], input.vertices[p[1]], input.vertices[p[2]]) - q).norm();
  }

  // A lower bound of the distance from q to the patch surface: its distance to the patch's box,
  // less a little, so that the rounding of closest_point_on_triangle cannot undercut it.
  double lower_bound(const Vec3& q) const {
    const Vec3 outside = (box.min - q).cwiseMax(q - box.max).cwiseMax(0.0);
    return std::max(0.0, outside.norm() * (1 - 1e-9) - slack);
  }
};

// Distance from q to the nearest patch triangle whose centroid lies within `search` of q
// (infinity when none does). The 16 nearest centroids give a first answer b; only triangles
// whose centroid lies within b + reach can beat it, so the exact answer needs no search of the
// whole `search` ball (which holds most of the patch when the margin is large).
class PatchDistance {
 public:
  PatchDistance(const PatchSurface& surface, double search)
      : surface_(surface), tree_(3, surface.cloud, nanoflann::KDTreeSingleIndexAdaptorParams(16)),
        search_squared_(search * search) {
    tree_.buildIndex();
  }

  // Distance from q to the nearest patch triangle centroid.
  double nearest_centroid(const Vec3& q) {
    uint32_t index = 0;
    double squared = 0;
    tree_.knnSearch(q.data(), 1, &index, &squared);
    return std::sqrt(squared);
  }

  double operator()(const Vec3& q) {
    const size_t k = std::min<size_t>(16, surface_.cloud.points.size());
    nearest_index_.resize(k);
    nearest_squared_.resize(k);
    const size_t found = tree_.knnSearch(q.data(), k, nearest_index_.data(), nearest_squared_.data());
    double best = INFINITY;
    for (size_t i = 0; i < found; ++i)
      if (nearest_squared_[i] < search_squared_) best = std::min(best, surface_.triangle_distance(q, nearest_index_[i]));
    double radius_squared = search_squared_;
    if (std::isfinite(best)) {
      const double r = (best + surface_.reach) * (1 + 1e-9) + 1e-300;
      radius_squared = std::min(radius_squared, r * r);
    }
    matches_.clear();
    tree_.radiusSearch(q.data(), radius_squared, matches_, nanoflann::SearchParams(32, 0, false));
    for (const auto& [index, d2] : matches_)
      if (d2 < search_squared_) best = std::min(best, surface_.triangle_distance(q, index));
    return best;
  }

 private:
  const PatchSurface& surface_;
  CentroidTree tree_;
  double search_squared_;
  std::vector<uint32_t> nearest_index_;
  std::vector<double> nearest_squared_;
  std::vector<std::pair<uint32_t, double>> matches_;
};

// The selection for one patch. Distances are kept by the caller's face id, so a face measured
// for a smaller box is not measured again for a larger one.
class BoundarySelector {
 public:
  BoundarySelector(const Mesh& input, const std::vector<int32_t>& patch_faces, const BoundaryOptions& options)
      : surface_(input, patch_faces), options_(options), distance_to_patch_(surface_, options.margin + surface_.reach) {}

  // A box that holds the centroid of every face the selection can choose (a little larger, never
  // smaller): faces whose centroid lies outside it need not be looked at.
  BoundingBox search_box() const {
    const double pad = (options_.margin + surface_.reach) * (1 + 1e-6) + 1e-9;
    return {surface_.box.min.array() - pad, surface_.box.max.array() + pad};
  }
  const BoundingBox& patch_box() const { return surface_.box; }

  // Faces of `generated` (named ids[g], or g without ids), as select_boundary_faces.
  std::vector<int32_t> select(const Mesh& generated, const std::vector<int32_t>* ids, std::vector<double>* distances) {
    const double margin = options_.margin, reach = surface_.reach;
    const BoundingBox& box = surface_.box;

    // Faces that may lie within the margin, by a lower bound of their distance.
    struct Candidate {
      double lower_bound;
      int32_t face;
      bool operator<(const Candidate& o) const {
        return lower_bound != o.lower_bound ? lower_bound < o.lower_bound : face < o.face;
      }
    };
    std::vector<Candidate> candidates;
    for (size_t g = 0; g < generated.faces.size(); ++g) {
      const Face& t = generated.faces[g];
      const Vec3 c = (generated.vertices[t[0]] + generated.vertices[t[1]] + generated.vertices[t[2]]) / 3.0;
      if ((c - box.min).minCoeff() < -margin - reach || (box.max - c).minCoeff() < -margin - reach) continue;
      double bound = surface_.lower_bound(c), face_reach = 0;
      for (int32_t v : t) {
        bound = std::min(bound, surface_.lower_bound(generated.vertices[v]));
        face_reach = std::max(face_reach, (generated.vertices[v] - c).norm());
      }
      if (!(bound <= margin)) continue;
      // Every point of the face lies within face_reach of c, every patch triangle within reach of
      // its centroid: the nearest patch centroid bounds the face's distance from below too.
      const double centroid_bound = distance_to_patch_.nearest_centroid(c) - face_reach - reach;
      bound = std::max(bound, centroid_bound * (1 - 1e-9) - surface_.slack);
      if (bound <= margin) candidates.push_back({bound, static_cast<int32_t>(g)});
    }
    std::sort(candidates.begin(), candidates.end());

    // Exact distances in order of the bound; once max_faces are known and the next bound exceeds
    // the farthest of them, no later face can enter. Same result as measuring every face.
    using Chosen = std::pair<double, int32_t>;  // (distance, face); the farthest on top
    std::priority_queue<Chosen> chosen;
    const size_t cap = static_cast<size_t>(options_.max_faces);
    std::vector<double> vertex_distance(generated.vertices.size(), -1.0);  // corners shared by faces
    for (const Candidate& candidate : candidates) {
      if (chosen.size() == cap && chosen.top().first < candidate.lower_bound) break;
      const int32_t name = ids ? (*ids)[candidate.face] : candidate.face;
      auto [known, added] = face_distance_.try_emplace(name, 0.0);
      if (added) known->second = face_distance(generated, candidate.face, vertex_distance);
      const double best = known->second;
      if (!(best <= margin)) continue;
      const Chosen entry{best, candidate.face};
      if (chosen.size() < cap) {
        chosen.push(entry);
      } else if (entry < chosen.top()) {
        chosen.pop();
        chosen.push(entry);
      }
    }
    std::vector<int32_t> faces(chosen.size());
    if (distances) distances->resize(chosen.size());
    for (size_t i = faces.size(); i-- > 0; chosen.pop()) {
      faces[i] = chosen.top().second;
      if (distances) (*distances)[i] = chosen.top().first;
    }
    return faces;
  }

 private:
  // Nearest of the centroid and the corners: large faces touching the patch count as near. A
  // point whose bound exceeds the margin or the best so far cannot change the answer, so the
  // result is exact when it is within the margin (and above the margin otherwise).
  double face_distance(const Mesh& generated, int32_t g, std::vector<double>& vertex_distance) {
    const double margin = options_.margin;
    const Face& t = generated.faces[g];
    const Vec3 c = (generated.vertices[t[0]] + generated.vertices[t[1]] + generated.vertices[t[2]]) / 3.0;
    double best = surface_.lower_bound(c) <= margin ? distance_to_patch_(c) : INFINITY;
    for (int32_t v : t) {
      if (vertex_distance[v] >= 0) {
        best = std::min(best, vertex_distance[v]);
        continue;
      }
      const double bound = surface_.lower_bound(generated.vertices[v]);
      if (bound <= margin && bound < best) best = std::min(best, vertex_distance[v] = distance_to_patch_(generated.vertices[v]));
    }
    return best;
  }

  PatchSurface surface_;
  BoundaryOptions options_;
  PatchDistance distance_to_patch_;
  std::unordered_map<int32_t, double> face_distance_;
};

}  // namespace

std::vector<int32_t> select_boundary_faces(const Mesh& generated, const Mesh& input,
                                           const std::vector<int32_t>& patch_faces,
                                           const BoundaryOptions& options, std::vector<double>* distances) {
  if (distances) distances->clear();
  if (generated.faces.empty() || patch_faces.empty() || options.max_faces <= 0) return {};
  return BoundarySelector(input, patch_faces, options).select(generated, nullptr, distances);
}

BoundarySelection select_boundary_faces(const std::function<NearbyFaces(const BoundingBox&)>& nearby,
                                        double max_face_reach, const Mesh& input,
                                        const std::vector<int32_t>& patch_faces, const BoundaryOptions& options) {
  BoundarySelection selection;
  if (patch_faces.empty() || options.max_faces <= 0) return selection;
  BoundarySelector selector(input, patch_faces, options);
  const BoundingBox full = selector.search_box(), patch_box = selector.patch_box();
  std::vector<double> distances;
  const double full_grow = (full.max - patch_box.max).minCoeff();  // > 0
  for (double grow = full_grow / 16;; grow *= 4) {
    const bool last = !(grow < full_grow) || !std::isfinite(max_face_reach);
    const BoundingBox box = last ? full : BoundingBox{patch_box.min.array() - grow, patch_box.max.array() + grow};
    selection.nearby = nearby(box);
    selection.chosen = selector.select(selection.nearby.mesh, &selection.nearby.ids, &distances);
    // A face outside `box` has its centroid farther than `grow` from the patch's box, so each of
    // its points is farther than grow - max_face_reach from the patch.
    if (last || (selection.chosen.size() == static_cast<size_t>(options.max_faces) &&
                 distances.back() * (1 + 1e-9) < grow - max_face_reach))
      return selection;
  }
}

std::vector<size_t> groups_within_margin(const Mesh& input, const std::vector<int32_t>& patch_faces,
                                         const std::vector<FaceGroup>& groups, double margin) {
  std::vector<size_t> near;
  if (patch_faces.empty()) return near;
  BoundarySelector selector(input, patch_faces, BoundaryOptions{1, margin});
  const BoundingBox box = selector.search_box();
  const auto inside = [&box](const Vec3& c) { return (c - box.min).minCoeff() >= 0 && (box.max - c).minCoeff() >= 0; };
  Mesh part;
  std::vector<int32_t> ids, remap(input.vertices.size(), -1);
  for (size_t g = 0; g < groups.size(); ++g) {
    // No centroid of a group outside the search box can be chosen.
    const BoundingBox& group_box = groups[g].box;
    if ((group_box.min - box.max).maxCoeff() > 0 || (box.min - group_box.max).maxCoeff() > 0) continue;
    part.vertices.clear();
    part.faces.clear();
    ids.clear();
    for (int32_t f : *groups[g].faces) {
      const Face& t = input.faces[f];
      if (!inside((input.vertices[t[0]] + input.vertices[t[1]] + input.vertices[t[2]]) / 3.0)) continue;
      Face local;
      for (int c = 0; c < 3; ++c) {
        int32_t& r = remap[t[c]];
        if (r < 0) {
          r = static_cast<int32_t>(part.vertices.size());
          part.vertices.push_back(input.vertices[t[c]]);
        }
        local[c] = r;
      }
      part.faces.push_back(local);
      ids.push_back(f);
    }
    for (int32_t f : ids)
      for (int32_t v : input.faces[f]) remap[v] = -1;
    if (!part.faces.empty() && !selector.select(part, &ids, nullptr).empty()) near.push_back(g);
  }
  return near;
}

}  // namespace mm
