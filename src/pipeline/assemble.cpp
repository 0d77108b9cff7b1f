#include "meshmosaic/pipeline/assemble.h"

// OpenMesh's VectorT leaves its coordinates uninitialised by design, and its property vectors
// copy such values when they grow; GCC 12 flags that (inside OpenMesh) in sanitizer builds.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif

#include <OpenMesh/Core/Mesh/TriMesh_ArrayKernelT.hh>
#include <OpenMesh/Core/System/omstream.hh>
#include <nanoflann.hpp>

#include <algorithm>
#include <cmath>
#include <map>
#include <unordered_map>
#include <unordered_set>

#include "meshmosaic/core/random.h"
#include "meshmosaic/pipeline/centroid_grid.h"

namespace mm {

namespace {

struct HalfEdgeTraits : public OpenMesh::DefaultTraitsDouble {};
using HalfEdgeMesh = OpenMesh::TriMesh_ArrayKernelT<HalfEdgeTraits>;

struct TripleHash {
  size_t operator()(const std::array<int32_t, 3>& t) const {
    return mix64((static_cast<uint64_t>(t[0]) << 42) ^ (static_cast<uint64_t>(t[1]) << 21) ^ static_cast<uint64_t>(t[2]));
  }
};

std::array<int32_t, 3> sorted_triple(int32_t a, int32_t b, int32_t c) {
  std::array<int32_t, 3> t = {a, b, c};
  std::sort(t.begin(), t.end());
  return t;
}

struct PointList {
  std::vector<Vec3> points;
  size_t kdtree_get_point_count() const { return points.size(); }
  double kdtree_get_pt(size_t i, size_t dim) const { return points[i][dim]; }
  template <class Box>
  bool kdtree_get_bbox(Box&) const { return false; }
};
using PointTree = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<double, PointList>, PointList, 3, uint32_t>;

// Vertices on an edge that only one face of `patch` uses.
std::vector<char> open_boundary_vertices(const Mesh& patch) {
  std::vector<std::pair<int32_t, int32_t>> edges;
  for (const Face& t : patch.faces)
    for (int k = 0; k < 3; ++k) {
      const int32_t a = t[k], b = t[(k + 1) % 3];
      if (a != b) edges.emplace_back(std::min(a, b), std::max(a, b));
    }
  std::sort(edges.begin(), edges.end());
  std::vector<char> on_rim(patch.vertices.size(), 0);
  for (size_t i = 0; i < edges.size();) {
    size_t j = i;
    while (j < edges.size() && edges[j] == edges[i]) ++j;
    if (j - i == 1) on_rim[edges[i].first] = on_rim[edges[i].second] = 1;
    i = j;
  }
  return on_rim;
}

}  // namespace

struct Assembler::Impl {
  explicit Impl(double cell_size) : centroids(cell_size) {}

  // Corners of face f in the order mesh() lists them.
  Face corners(int32_t f) const {
    Face c;
    int k = 0;
    for (const auto vh : mesh.fv_range(mesh.face_handle(f))) c[k++] = vh.idx();
    return c;
  }
  Vec3 point(int32_t v) const {
    const auto p = mesh.point(mesh.vertex_handle(v));
    return {p[0], p[1], p[2]};
  }

  HalfEdgeMesh mesh;
  std::vector<double> error_bound;  // (n_vertices): e(u) of the merge rule
  std::unordered_set<std::array<int32_t, 3>, TripleHash> face_keys;  // sorted vertex triples
  CentroidGrid centroids;                                           // of every face
  double max_face_reach = 0;
  std::vector<std::vector<int32_t>> faces_of_patch;                  // patch id -> faces
};

Assembler::Assembler(double index_cell_size) : impl_(std::make_unique<Impl>(index_cell_size)) {
  // OpenMesh reports every refused face on its error stream; refusals are expected and counted.
  omerr().disable();
}

Assembler::~Assembler() = default;

size_t Assembler::n_faces() const { return impl_->mesh.n_faces(); }

AssembleReport Assembler::add_patch(const Mesh& patch, int32_t patch_id, const std::vector<int32_t>& seam_faces,
                                    double cell_size, const Vec3& translation) {
  AssembleReport report;
  HalfEdgeMesh& m = impl_->mesh;
  std::vector<double>& error_bound = impl_->error_bound;
  const double half_diagonal = 0.5 * std::sqrt(3.0) * cell_size;

  // Candidate vertices to merge into: the corners of the seam faces.
  PointList targets;
  std::vector<int32_t> target_vertex;
  double max_bound = 0;
  {
    std::vector<int32_t> seen;
    for (int32_t f : seam_faces)
      for (const auto vh : m.fv_range(m.face_handle(f))) seen.push_back(vh.idx());
    std::sort(seen.begin(), seen.end());
    seen.erase(std::unique(seen.begin(), seen.end()), seen.end());
    for (int32_t v : seen) {
      if (!m.is_boundary(m.vertex_handle(v))) continue;  // only open seams can be glued
      const auto p = m.point(m.vertex_handle(v));
      targets.points.emplace_back(p[0], p[1], p[2]);
      target_vertex.push_back(v);
      max_bound = std::max(max_bound, error_bound[v]);
    }
  }

  // All admissible (generated, assembled) pairs, then a one-to-one matching, nearest first.
  std::vector<int32_t> vertex_of(patch.vertices.size(), -1);
  if (!targets.points.empty()) {
    PointTree tree(3, targets, nanoflann::KDTreeSingleIndexAdaptorParams(16));
    tree.buildIndex();
    struct Pair {
      double distance;
      int32_t generated, target;
      bool operator<(const Pair& o) const {
        return distance != o.distance ? distance < o.distance
                                      : (generated != o.generated ? generated < o.generated : target < o.target);
      }
    };
    std::vector<Pair> pairs;
    std::vector<std::pair<uint32_t, double>> matches;
    const double radius = half_diagonal + max_bound;
    const std::vector<char> on_rim = open_boundary_vertices(patch);
    for (size_t i = 0; i < patch.vertices.size(); ++i) {
      if (!on_rim[i]) continue;
      matches.clear();
      tree.radiusSearch(patch.vertices[i].data(), radius * radius, matches, nanoflann::SearchParams(32, 0, false));
      for (const auto& [k, d2] : matches) {
        const double d = std::sqrt(d2);
        if (d <= half_diagonal + error_bound[target_vertex[k]])
          pairs.push_back({d, static_cast<int32_t>(i), static_cast<int32_t>(k)});
      }
    }
    std::sort(pairs.begin(), pairs.end());
    std::vector<char> target_used(targets.points.size(), 0);
    for (const Pair& p : pairs) {
      if (vertex_of[p.generated] >= 0 || target_used[p.target]) continue;
      vertex_of[p.generated] = target_vertex[p.target];
      target_used[p.target] = 1;
      ++report.merged_vertices;
    }
  }
  const double new_bound = half_diagonal + translation.norm();
  for (size_t i = 0; i < patch.vertices.size(); ++i) {
    if (vertex_of[i] >= 0) continue;
    const Vec3 p = patch.vertices[i] + translation;
    vertex_of[i] = m.add_vertex(HalfEdgeMesh::Point(p[0], p[1], p[2])).idx();
    error_bound.push_back(new_bound);
  }

  // Orientation vote: an edge shared with the assembled mesh agrees when it runs opposite to the
  // existing half-edge. Most disagreeing means the patch was generated with the other winding.
  // A repeat of an assembled face does not vote (it is dropped below): its edges lie on that
  // face's own half-edges, whichever way this patch is wound.
  int64_t agree = 0, disagree = 0;
  for (const Face& t : patch.faces) {
    if (impl_->face_keys.count(sorted_triple(vertex_of[t[0]], vertex_of[t[1]], vertex_of[t[2]]))) continue;
    for (int k = 0; k < 3; ++k) {
      const int32_t a = vertex_of[t[k]], b = vertex_of[t[(k + 1) % 3]];
      if (a == b) continue;
      const auto heh = m.find_halfedge(m.vertex_handle(a), m.vertex_handle(b));
      if (heh.is_valid() && !m.is_boundary(heh)) ++disagree;  // same direction already used
      const auto opposite = m.find_halfedge(m.vertex_handle(b), m.vertex_handle(a));
      if (opposite.is_valid() && !m.is_boundary(opposite)) ++agree;
    }
  }
  report.flipped = disagree > agree;

  for (const Face& t : patch.faces) {
    int32_t c[3] = {vertex_of[t[0]], vertex_of[t[1]], vertex_of[t[2]]};
    if (report.flipped) std::swap(c[1], c[2]);
    if (c[0] == c[1] || c[1] == c[2] || c[0] == c[2]) {
      ++report.degenerate_faces;
      continue;
    }
    const auto key = sorted_triple(c[0], c[1], c[2]);
    if (impl_->face_keys.count(key)) {
      ++report.duplicate_faces;
      continue;
    }
    auto fh = m.add_face(m.vertex_handle(c[0]), m.vertex_handle(c[1]), m.vertex_handle(c[2]));
    if (!fh.is_valid()) {
      // Non-manifold here: keep the face on its own copies of the corners.
      HalfEdgeMesh::VertexHandle copies[3];
      for (int k = 0; k < 3; ++k) {
        const HalfEdgeMesh::Point p = m.point(m.vertex_handle(c[k]));  // a copy: add_vertex may reallocate
        copies[k] = m.add_vertex(p);
        error_bound.push_back(error_bound[c[k]]);
      }
      fh = m.add_face(copies[0], copies[1], copies[2]);  // fresh corners: always accepted
      // Later patches may merge into the copies: a face on them again is a duplicate too.
      impl_->face_keys.insert(sorted_triple(copies[0].idx(), copies[1].idx(), copies[2].idx()));
      ++report.split_faces;
    }
    impl_->face_keys.insert(key);
    const Face corners = impl_->corners(fh.idx());
    const Vec3 centroid = (impl_->point(corners[0]) + impl_->point(corners[1]) + impl_->point(corners[2])) / 3.0;
    impl_->centroids.add(fh.idx(), centroid);
    for (int32_t v : corners) impl_->max_face_reach = std::max(impl_->max_face_reach, (impl_->point(v) - centroid).norm());
    if (impl_->faces_of_patch.size() <= static_cast<size_t>(patch_id)) impl_->faces_of_patch.resize(patch_id + 1);
    impl_->faces_of_patch[patch_id].push_back(fh.idx());
    face_patch_.push_back(patch_id);
    ++report.added_faces;
  }
  return report;
}

Mesh Assembler::mesh() const {
  const HalfEdgeMesh& m = impl_->mesh;
  Mesh out;
  out.faces.reserve(m.n_faces());
  for (const auto fh : m.faces()) out.faces.push_back(impl_->corners(fh.idx()));
  // Vertices of dropped faces, and corners a split face replaced by copies, may be used by no
  // face: left out, the others keep their order.
  std::vector<int32_t> index(m.n_vertices(), -1);
  for (const Face& f : out.faces)
    for (int32_t v : f) index[v] = 0;
  for (const auto vh : m.vertices()) {
    if (index[vh.idx()] < 0) continue;
    index[vh.idx()] = static_cast<int32_t>(out.vertices.size());
    out.vertices.push_back(impl_->point(vh.idx()));
  }
  for (Face& f : out.faces)
    for (int32_t& v : f) v = index[v];
  return out;
}

const std::vector<int32_t>& Assembler::faces_of_patch(int32_t patch_id) const {
  static const std::vector<int32_t> none;
  if (patch_id < 0 || static_cast<size_t>(patch_id) >= impl_->faces_of_patch.size()) return none;
  return impl_->faces_of_patch[patch_id];
}

double Assembler::max_face_reach() const { return impl_->max_face_reach; }

std::vector<int32_t> Assembler::faces_with_centroid_in(const BoundingBox& box) const {
  return impl_->centroids.faces_in(box);
}

Mesh Assembler::extract_faces(const std::vector<int32_t>& face_ids, const SimilarityTransform* t) const {
  Mesh out;
  std::unordered_map<int32_t, int32_t> remap;
  out.faces.reserve(face_ids.size());
  for (int32_t f : face_ids) {
    Face face = impl_->corners(f);
    for (int32_t& v : face) {
      const auto [it, added] = remap.try_emplace(v, static_cast<int32_t>(out.vertices.size()));
      if (added) out.vertices.push_back(t ? t->apply(impl_->point(v)) : impl_->point(v));
      v = it->second;
    }
    out.faces.push_back(face);
  }
  return out;
}

}  // namespace mm
