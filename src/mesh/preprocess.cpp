#include "meshmosaic/mesh/preprocess.h"

#include <algorithm>
#include <numeric>

#include "meshmosaic/core/random.h"

namespace mm {

SimilarityTransform normalization_transform(const BoundingBox& box, double half_extent) {
  SimilarityTransform t;
  t.center = box.center();
  const double longest = box.extent().maxCoeff();
  t.scale = longest > 0 ? 2.0 * half_extent / longest : 1.0;
  return t;
}

void apply_transform(Mesh& mesh, const SimilarityTransform& transform) {
  for (Vec3& v : mesh.vertices) v = transform.apply(v);
}

void invert_transform(Mesh& mesh, const SimilarityTransform& transform) {
  for (Vec3& v : mesh.vertices) v = transform.invert(v);
}

namespace {

// Undirected edges (min, max) of every face, sorted, so equal edges are adjacent.
std::vector<std::pair<int32_t, int32_t>> sorted_edges(const Mesh& mesh) {
  std::vector<std::pair<int32_t, int32_t>> edges;
  edges.reserve(3 * mesh.faces.size());
  for (const Face& f : mesh.faces)
    for (int k = 0; k < 3; ++k) {
      const int32_t a = f[k], b = f[(k + 1) % 3];
      if (a != b) edges.emplace_back(std::min(a, b), std::max(a, b));
    }
  std::sort(edges.begin(), edges.end());
  return edges;
}

class UnionFind {
 public:
  explicit UnionFind(size_t n) : parent_(n) { std::iota(parent_.begin(), parent_.end(), 0); }
  int32_t find(int32_t x) {
    while (parent_[x] != x) x = parent_[x] = parent_[parent_[x]];
    return x;
  }
  void unite(int32_t a, int32_t b) {
    a = find(a);
    b = find(b);
    if (a != b) parent_[std::max(a, b)] = std::min(a, b);
  }

 private:
  std::vector<int32_t> parent_;
};

}  // namespace

EdgeStats edge_stats(const Mesh& mesh) {
  EdgeStats stats;
  const auto edges = sorted_edges(mesh);
  for (size_t i = 0; i < edges.size();) {
    size_t j = i;
    while (j < edges.size() && edges[j] == edges[i]) ++j;
    const size_t n = j - i;
    if (n == 1) ++stats.boundary_edges;
    if (n > 2) ++stats.non_manifold_edges;
    i = j;
  }
  return stats;
}

std::vector<std::pair<int32_t, int32_t>> open_edges(const Mesh& mesh) {
  const auto edges = sorted_edges(mesh);
  std::vector<std::pair<int32_t, int32_t>> open;
  for (size_t i = 0; i < edges.size();) {
    size_t j = i + 1;
    while (j < edges.size() && edges[j] == edges[i]) ++j;
    if (j - i == 1) open.push_back(edges[i]);
    i = j;
  }
  return open;
}

CleanReport clean_mesh(Mesh& mesh) {
  CleanReport report;
  report.n_input_faces = mesh.faces.size();
  report.input_face.reserve(mesh.faces.size());
  const bool colors = mesh.face_colors.size() == mesh.faces.size();
  size_t kept = 0;
  for (size_t f = 0; f < mesh.faces.size(); ++f) {
    const Face& t = mesh.faces[f];
    if (t[0] == t[1] || t[1] == t[2] || t[0] == t[2]) {
      ++report.dropped_repeated_index;
      continue;
    }
    if (face_cross(mesh, f).squaredNorm() == 0.0) {
      ++report.dropped_zero_area;
      continue;
    }
    if (colors) mesh.face_colors[kept] = mesh.face_colors[f];
    report.input_face.push_back(static_cast<int32_t>(f));
    mesh.faces[kept++] = t;
  }
  mesh.faces.resize(kept);
  if (colors) mesh.face_colors.resize(kept);

  std::vector<int32_t> remap(mesh.vertices.size(), -1);
  for (const Face& t : mesh.faces)
    for (int32_t v : t) remap[v] = 0;
  int32_t next = 0;
  const bool vertex_colors = mesh.vertex_colors.size() == mesh.vertices.size();
  for (size_t v = 0; v < remap.size(); ++v) {
    if (remap[v] < 0) continue;
    mesh.vertices[next] = mesh.vertices[v];
    if (vertex_colors) mesh.vertex_colors[next] = mesh.vertex_colors[v];
    remap[v] = next++;
  }
  report.dropped_unreferenced = mesh.vertices.size() - static_cast<size_t>(next);
  mesh.vertices.resize(next);
  if (vertex_colors) mesh.vertex_colors.resize(next);
  else mesh.vertex_colors.clear();
  for (Face& t : mesh.faces)
    for (int32_t& v : t) v = remap[v];
  report.edges = edge_stats(mesh);
  return report;
}

std::vector<int32_t> connected_components(const Mesh& mesh, Connectivity connectivity, int32_t* n_components) {
  const size_t n_faces = mesh.faces.size();
  UnionFind sets(n_faces);
  if (connectivity == Connectivity::vertex) {
    std::vector<int32_t> first_face(mesh.vertices.size(), -1);
    for (size_t f = 0; f < n_faces; ++f)
      for (int32_t v : mesh.faces[f]) {
        if (first_face[v] < 0) first_face[v] = static_cast<int32_t>(f);
        else sets.unite(first_face[v], static_cast<int32_t>(f));
      }
  } else {
    // (edge, face) records sorted by edge: faces sharing an edge are adjacent in the list.
    struct EdgeFace {
      int32_t a, b, face;
      bool operator<(const EdgeFace& o) const { return a != o.a ? a < o.a : (b != o.b ? b < o.b : face < o.face); }
    };
    std::vector<EdgeFace> records;
    records.reserve(3 * n_faces);
    for (size_t f = 0; f < n_faces; ++f)
      for (int k = 0; k < 3; ++k) {
        const int32_t a = mesh.faces[f][k], b = mesh.faces[f][(k + 1) % 3];
        if (a != b) records.push_back({std::min(a, b), std::max(a, b), static_cast<int32_t>(f)});
      }
    std::sort(records.begin(), records.end());
    for (size_t i = 1; i < records.size(); ++i)
      if (records[i].a == records[i - 1].a && records[i].b == records[i - 1].b)
        sets.unite(records[i].face, records[i - 1].face);
  }
  std::vector<int32_t> labels(n_faces);
  std::vector<int32_t> label_of_root(n_faces, -1);
  int32_t count = 0;
  for (size_t f = 0; f < n_faces; ++f) {
    const int32_t root = sets.find(static_cast<int32_t>(f));
    if (label_of_root[root] < 0) label_of_root[root] = count++;
    labels[f] = label_of_root[root];
  }
  if (n_components) *n_components = count;
  return labels;
}

Result<SurfaceSamples> sample_surface(const Mesh& mesh, size_t n, uint64_t seed, const std::vector<int32_t>* face_ids) {
  std::vector<int32_t> all_faces;
  if (!face_ids) {
    all_faces.resize(mesh.faces.size());
    std::iota(all_faces.begin(), all_faces.end(), 0);
    face_ids = &all_faces;
  }
  // Cumulative areas in a fixed sequential order (the same at any thread count).
  std::vector<double> cumulative(face_ids->size());  // (n_candidate_faces)
  double total = 0.0;
  for (size_t k = 0; k < face_ids->size(); ++k) {
    total += face_area(mesh, (*face_ids)[k]);
    cumulative[k] = total;
  }
  if (!(total > 0.0)) return input_error("cannot sample a surface of zero area");

  SurfaceSamples samples;
  samples.points.resize(n);
  samples.normals.resize(n);
  samples.face_ids.resize(n);
#pragma omp parallel for schedule(static)
  for (int64_t i = 0; i < static_cast<int64_t>(n); ++i) {
    Rng rng(seed, static_cast<uint64_t>(i));
    const double pick = rng.uniform() * total;
    size_t k = static_cast<size_t>(std::upper_bound(cumulative.begin(), cumulative.end(), pick) - cumulative.begin());
    k = std::min(k, cumulative.size() - 1);
    // Never land on a zero-area face (upper_bound skips them unless pick hits the end).
    while (k > 0 && cumulative[k] == cumulative[k - 1]) --k;
    const int32_t f = (*face_ids)[k];
    double r1 = rng.uniform(), r2 = rng.uniform();
    if (r1 + r2 > 1.0) {
      r1 = 1.0 - r1;
      r2 = 1.0 - r2;
    }
    const Face& t = mesh.faces[f];
    const Vec3& a = mesh.vertices[t[0]];
    const Vec3 e1 = mesh.vertices[t[1]] - a, e2 = mesh.vertices[t[2]] - a;
    samples.points[i] = a + r1 * e1 + r2 * e2;
    samples.normals[i] = e1.cross(e2).normalized();
    samples.face_ids[i] = f;
  }
  return samples;
}

}  // namespace mm
