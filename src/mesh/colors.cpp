#include "meshmosaic/mesh/colors.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "meshmosaic/core/random.h"
#include "meshmosaic/mesh/kd_tree.h"

namespace mm {

namespace {

// The point of triangle (a, b, c) nearest to p, as barycentric weights of a, b, c (the regions
// of the triangle's vertices, edges and face in turn).
Vec3 nearest_on_triangle(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c) {
  const Vec3 ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) return {1, 0, 0};
  const Vec3 bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) return {0, 1, 0};
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) {
    const double t = d1 / (d1 - d3);
    return {1 - t, t, 0};
  }
  const Vec3 cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) return {0, 0, 1};
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) {
    const double t = d2 / (d2 - d6);
    return {1 - t, 0, t};
  }
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) {
    const double t = (d4 - d3) / ((d4 - d3) + (d5 - d6));
    return {0, 1 - t, t};
  }
  const double sum = va + vb + vc;
  if (!(sum > 0)) return {1, 0, 0};  // degenerate triangle
  return {va / sum, vb / sum, vc / sum};
}

}  // namespace

bool has_colors(const Mesh& mesh) {
  return (!mesh.vertex_colors.empty() && mesh.vertex_colors.size() == mesh.vertices.size()) ||
         (!mesh.face_colors.empty() && mesh.face_colors.size() == mesh.faces.size());
}

std::vector<Rgb> colors_at_nearest_points(const Mesh& surface, const std::vector<Vec3>& points) {
  if (!has_colors(surface) || surface.faces.empty()) return {};
  const bool per_vertex = surface.vertex_colors.size() == surface.vertices.size();
  // A face's centroid lies on it, so the face of the nearest centroid is at most that far; a face
  // can be nearer only if its centroid lies within that distance plus its reach (the farthest
  // corner from its centroid). The 1 % of faces that reach farthest are tried for every point,
  // the others through a tree of their centroids searched within the largest reach among them.
  const size_t n_faces = surface.faces.size();
  std::vector<Vec3> centroid(n_faces);
  std::vector<double> reach(n_faces, 0.0);
  for (size_t f = 0; f < n_faces; ++f) {
    const Face& t = surface.faces[f];
    centroid[f] = (surface.vertices[t[0]] + surface.vertices[t[1]] + surface.vertices[t[2]]) / 3.0;
    for (int32_t v : t) reach[f] = std::max(reach[f], (surface.vertices[v] - centroid[f]).norm());
  }
  std::vector<double> sorted_reach = reach;
  const size_t cut = n_faces - 1 - n_faces / 100;
  std::nth_element(sorted_reach.begin(), sorted_reach.begin() + cut, sorted_reach.end());
  const double small_reach = sorted_reach[cut];
  std::vector<Vec3> small_centroids;
  std::vector<uint32_t> small_face, large_face;
  for (size_t f = 0; f < n_faces; ++f) {
    if (reach[f] <= small_reach) {
      small_centroids.push_back(centroid[f]);
      small_face.push_back(static_cast<uint32_t>(f));
    } else {
      large_face.push_back(static_cast<uint32_t>(f));
    }
  }
  const PointList small{small_centroids};
  PointKdTree tree(3, small, nanoflann::KDTreeSingleIndexAdaptorParams(16));
  tree.buildIndex();

  std::vector<Rgb> out(points.size());
#pragma omp parallel for schedule(dynamic, 256)
  for (size_t i = 0; i < points.size(); ++i) {
    const Vec3& p = points[i];
    double best = std::numeric_limits<double>::infinity();
    uint32_t best_face = 0;
    Vec3 best_weights(1, 0, 0);
    const auto try_face = [&](uint32_t f) {
      const Face& t = surface.faces[f];
      const Vec3& a = surface.vertices[t[0]];
      const Vec3& b = surface.vertices[t[1]];
      const Vec3& c = surface.vertices[t[2]];
      const Vec3 w = nearest_on_triangle(p, a, b, c);
      const double d = (p - (w[0] * a + w[1] * b + w[2] * c)).squaredNorm();
      if (d < best || (d == best && f < best_face)) {  // ties to the lower face: the same at any thread count
        best = d;
        best_face = f;
        best_weights = w;
      }
    };
    for (uint32_t f : large_face) try_face(f);
    if (!small_face.empty()) {
      uint32_t nearest = 0;
      double nearest_d2 = 0;
      tree.knnSearch(p.data(), 1, &nearest, &nearest_d2);
      const double radius = std::min(std::sqrt(nearest_d2), std::sqrt(best)) + small_reach;
      std::vector<std::pair<uint32_t, double>> candidates;
      tree.radiusSearch(p.data(), radius * radius * (1 + 1e-9), candidates, nanoflann::SearchParams(32, 0, false));
      try_face(small_face[nearest]);
      for (const auto& candidate : candidates) try_face(small_face[candidate.first]);
    }
    if (!per_vertex) {
      out[i] = surface.face_colors[best_face];
      continue;
    }
    const Face& t = surface.faces[best_face];
    for (int c = 0; c < 3; ++c) {
      double value = 0;
      for (int k = 0; k < 3; ++k) value += best_weights[k] * surface.vertex_colors[t[k]][c];
      out[i][c] = static_cast<uint8_t>(std::lround(std::clamp(value, 0.0, 255.0)));
    }
  }
  return out;
}

Rgb patch_color(int32_t patch) {
  const uint64_t h = mix64(static_cast<uint64_t>(patch) + 17);
  // Bright, distinct colours: each channel in [64, 255].
  return {static_cast<uint8_t>(64 + (h & 0xff) % 192), static_cast<uint8_t>(64 + ((h >> 8) & 0xff) % 192),
          static_cast<uint8_t>(64 + ((h >> 16) & 0xff) % 192)};
}

std::vector<Rgb> patch_colors(const std::vector<int32_t>& labels) {
  std::vector<Rgb> colors(labels.size());
  for (size_t i = 0; i < labels.size(); ++i) colors[i] = patch_color(labels[i]);
  return colors;
}

}  // namespace mm
