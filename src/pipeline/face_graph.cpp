#include "meshmosaic/pipeline/face_graph.h"

#include <algorithm>

#include "meshmosaic/mesh/kd_tree.h"

namespace mm {

FaceGraph build_face_graph(const Mesh& mesh) {
  const size_t n = mesh.faces.size();
  FaceGraph g;
  g.centroids.resize(n);
  g.normals.resize(n);
  g.areas.resize(n);
  for (size_t f = 0; f < n; ++f) {
    const Face& t = mesh.faces[f];
    g.centroids[f] = (mesh.vertices[t[0]] + mesh.vertices[t[1]] + mesh.vertices[t[2]]) / 3.0;
    const Vec3 c = face_cross(mesh, f);
    const double len = c.norm();
    g.areas[f] = 0.5 * len;
    g.normals[f] = len > 0 ? Vec3(c / len) : Vec3(Vec3::Zero());
  }
  struct EdgeFace {
    int32_t a, b, face;
    bool operator<(const EdgeFace& o) const { return a != o.a ? a < o.a : (b != o.b ? b < o.b : face < o.face); }
  };
  std::vector<EdgeFace> records;
  records.reserve(3 * n);
  for (size_t f = 0; f < n; ++f)
    for (int k = 0; k < 3; ++k) {
      const int32_t a = mesh.faces[f][k], b = mesh.faces[f][(k + 1) % 3];
      if (a != b) records.push_back({std::min(a, b), std::max(a, b), static_cast<int32_t>(f)});
    }
  std::sort(records.begin(), records.end());
  struct Pair {
    int32_t f, g;
    float length;
  };
  std::vector<Pair> pairs;
  for (size_t i = 0; i < records.size();) {
    size_t j = i;
    while (j < records.size() && records[j].a == records[i].a && records[j].b == records[i].b) ++j;
    const float length = static_cast<float>((mesh.vertices[records[i].a] - mesh.vertices[records[i].b]).norm());
    for (size_t p = i; p < j; ++p)
      for (size_t q = p + 1; q < j; ++q)
        if (records[p].face != records[q].face) {
          pairs.push_back({records[p].face, records[q].face, length});
          pairs.push_back({records[q].face, records[p].face, length});
        }
    i = j;
  }
  std::sort(pairs.begin(), pairs.end(), [](const Pair& x, const Pair& y) { return x.f != y.f ? x.f < y.f : x.g < y.g; });
  g.offsets.assign(n + 1, 0);
  g.links.reserve(pairs.size());
  for (size_t i = 0; i < pairs.size(); ++i) {
    const Pair& p = pairs[i];
    // Two faces sharing two edges (a folded pair) are linked once, with the longer edge.
    if (!g.links.empty() && i > 0 && pairs[i - 1].f == p.f && pairs[i - 1].g == p.g) {
      g.links.back().edge_length = std::max(g.links.back().edge_length, p.length);
      continue;
    }
    FaceLink link;
    link.face = p.g;
    link.edge_length = p.length;
    link.cos_dihedral = static_cast<float>(g.normals[p.f].dot(g.normals[p.g]));
    // Concave when the neighbour's centroid lies on the front side of this face's plane.
    link.concave = g.normals[p.f].dot(g.centroids[p.g] - g.centroids[p.f]) > 1e-12 * (1.0 + p.length);
    g.links.push_back(link);
    ++g.offsets[p.f + 1];
  }
  for (size_t f = 0; f < n; ++f) g.offsets[f + 1] += g.offsets[f];
  return g;
}

FaceGraph build_point_graph(const Mesh& elements, const std::vector<Vec3>& normals, int k) {
  const size_t n = elements.faces.size();
  FaceGraph g;
  g.centroids.resize(n);
  g.areas.resize(n);
  g.normals = normals;
  for (size_t f = 0; f < n; ++f) {
    const Face& t = elements.faces[f];
    g.centroids[f] = (elements.vertices[t[0]] + elements.vertices[t[1]] + elements.vertices[t[2]]) / 3.0;
    g.areas[f] = face_area(elements, f);
  }
  g.offsets.assign(n + 1, 0);
  if (n < 2) return g;
  const size_t neighbours = std::min<size_t>(static_cast<size_t>(std::max(k, 1)) + 1, n);
  const PointList list{g.centroids};
  PointKdTree tree(3, list, nanoflann::KDTreeSingleIndexAdaptorParams(16));
  tree.buildIndex();
  std::vector<std::pair<int32_t, int32_t>> pairs;
  pairs.reserve(2 * n * neighbours);
  std::vector<uint32_t> ids(neighbours);
  std::vector<double> d2(neighbours);
  for (size_t f = 0; f < n; ++f) {
    const size_t found = tree.knnSearch(g.centroids[f].data(), neighbours, ids.data(), d2.data());
    for (size_t j = 0; j < found; ++j)
      if (ids[j] != f) {
        pairs.emplace_back(static_cast<int32_t>(f), static_cast<int32_t>(ids[j]));
        pairs.emplace_back(static_cast<int32_t>(ids[j]), static_cast<int32_t>(f));
      }
  }
  std::sort(pairs.begin(), pairs.end());
  pairs.erase(std::unique(pairs.begin(), pairs.end()), pairs.end());
  g.links.reserve(pairs.size());
  for (const auto& [a, b] : pairs) {
    FaceLink link;
    link.face = b;
    const double distance = (g.centroids[b] - g.centroids[a]).norm();
    link.edge_length = static_cast<float>(0.5 * distance);
    link.cos_dihedral = static_cast<float>(g.normals[a].dot(g.normals[b]));
    link.concave = g.normals[a].dot(g.centroids[b] - g.centroids[a]) > 1e-12 * (1.0 + distance);
    g.links.push_back(link);
    ++g.offsets[a + 1];
  }
  for (size_t f = 0; f < n; ++f) g.offsets[f + 1] += g.offsets[f];
  return g;
}

}  // namespace mm
