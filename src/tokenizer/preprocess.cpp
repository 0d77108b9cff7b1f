#include "meshmosaic/tokenizer/preprocess.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <numeric>
#include <string>

#include "meshmosaic/tokenizer/quantize.h"

namespace mm {
namespace {

Status check_mesh(const Mesh& mesh) {
  const auto n = static_cast<int64_t>(mesh.vertices.size());
  for (size_t f = 0; f < mesh.faces.size(); ++f) {
    for (int32_t v : mesh.faces[f]) {
      if (v < 0 || v >= n) {
        return input_error("face " + std::to_string(f) + " references vertex " + std::to_string(v) +
                           " of " + std::to_string(n));
      }
    }
  }
  for (size_t i = 0; i < mesh.vertices.size(); ++i) {
    if (!mesh.vertices[i].allFinite()) {
      return input_error("vertex " + std::to_string(i) + " has a non-finite coordinate");
    }
  }
  return Status::ok_status();
}

// A.5 step 7: the "block id" of a quantized vertex in the permuted frame, with DeepMesh's
// multipliers (16, 4, 1) although each `div 32` runs to 15. Not a cell index; kept literally.
int32_t literal_block_id(const GridCoord& c) { return (c[2] / 32) * 16 + (c[1] / 32) * 4 + (c[0] / 32); }

}  // namespace

Mesh to_float_mesh(const GridMesh& grid) {
  Mesh mesh;
  mesh.vertices.reserve(grid.vertices.size());
  for (const GridCoord& k : grid.vertices) mesh.vertices.push_back(undiscretize(k));
  mesh.faces = grid.faces;
  return mesh;
}

Result<GridMesh> quantize_mesh(const Mesh& mesh) {
  MM_RETURN_IF_ERROR(check_mesh(mesh));
  GridMesh grid;
  grid.vertices.reserve(mesh.vertices.size());
  for (const Vec3& p : mesh.vertices) grid.vertices.push_back(discretize(p));
  grid.faces = mesh.faces;
  return grid;
}

Result<PreprocessedMesh> deepmesh_preprocess(const Mesh& mesh, PreprocessFrame frame) {
  MM_RETURN_IF_ERROR(check_mesh(mesh));
  const size_t n_in = mesh.vertices.size();
  PreprocessedMesh out;
  out.report.input_vertices = n_in;
  out.report.input_faces = mesh.faces.size();
  out.vertex_map.assign(n_in, -1);
  if (n_in == 0) {
    out.report.dropped_faces = mesh.faces.size();
    return out;
  }

  // Step 1: (x, y, z) -> (z, x, y).
  std::vector<Vec3> v(n_in);  // (n_in, 3), permuted frame
  for (size_t i = 0; i < n_in; ++i) {
    const Vec3& p = mesh.vertices[i];
    v[i] = Vec3(p.z(), p.x(), p.y());
  }

  if (frame == PreprocessFrame::normalize) {
    // Step 2: subtract the bounding-box centre 0.5 * (min + max), per axis.
    Vec3 lo = v[0], hi = v[0];
    for (const Vec3& p : v) {
      lo = lo.cwiseMin(p);
      hi = hi.cwiseMax(p);
    }
    const Vec3 centre = 0.5 * (lo + hi);
    for (Vec3& p : v) p = p - centre;
    // Step 4: 2 * 0.95 * v / (E + 1e-6), E the largest extent of the centred box; NumPy
    // evaluates (1.9 * v) first, then the division.
    lo = v[0];
    hi = v[0];
    for (const Vec3& p : v) {
      lo = lo.cwiseMin(p);
      hi = hi.cwiseMax(p);
    }
    const Vec3 ext = hi - lo;
    const double extent = std::max({ext.x(), ext.y(), ext.z()});
    const double denom = extent + 1e-6;
    const double factor = 2.0 * 0.95;
    for (Vec3& p : v) {
      for (int a = 0; a < 3; ++a) p[a] = (factor * p[a]) / denom;
    }
  }

  // Step 5: quantize at 2^9.
  std::vector<GridCoord> q(n_in);  // (n_in, 3), permuted frame
  for (size_t i = 0; i < n_in; ++i) q[i] = discretize(v[i]);

  // Steps 6-7: merging identical cells and sorting by (bid, c2, c1, c0) is one sort of the input
  // vertices by that key (the key is a total order on distinct cells, equal cells are adjacent).
  std::vector<int32_t> order(n_in);  // (n_in)
  std::iota(order.begin(), order.end(), 0);
  std::vector<int32_t> bid(n_in);  // (n_in)
  for (size_t i = 0; i < n_in; ++i) bid[i] = literal_block_id(q[i]);
  std::sort(order.begin(), order.end(), [&](int32_t a, int32_t b) {
    if (bid[a] != bid[b]) return bid[a] < bid[b];
    if (q[a][2] != q[b][2]) return q[a][2] < q[b][2];
    if (q[a][1] != q[b][1]) return q[a][1] < q[b][1];
    if (q[a][0] != q[b][0]) return q[a][0] < q[b][0];
    return a < b;
  });
  std::vector<int32_t> rank(n_in);     // (n_in): sorted unique cell of each input vertex
  std::vector<GridCoord> cells;        // (n_unique, 3), permuted frame, sorted
  cells.reserve(n_in);
  for (size_t j = 0; j < n_in; ++j) {
    const int32_t i = order[j];
    if (cells.empty() || cells.back() != q[i]) cells.push_back(q[i]);
    rank[i] = static_cast<int32_t>(cells.size()) - 1;
  }
  out.report.merged_vertices = n_in - cells.size();

  // Steps 8-9: re-index, drop faces with a repeated vertex, rotate the smallest index first.
  struct Entry {
    Face face;
    std::array<int32_t, 3> key;  // sorted corners
    int32_t source;
  };
  std::vector<Entry> entries;  // (n_kept_faces)
  entries.reserve(mesh.faces.size());
  for (size_t f = 0; f < mesh.faces.size(); ++f) {
    const Face& in = mesh.faces[f];
    const Face r = {rank[in[0]], rank[in[1]], rank[in[2]]};
    if (r[0] == r[1] || r[1] == r[2] || r[0] == r[2]) {
      ++out.report.dropped_faces;
      continue;
    }
    const int d = static_cast<int>(std::min_element(r.begin(), r.end()) - r.begin());
    Entry e;
    e.face = {r[d], r[(d + 1) % 3], r[(d + 2) % 3]};
    e.key = e.face;
    std::sort(e.key.begin(), e.key.end());
    e.source = static_cast<int32_t>(f);
    entries.push_back(e);
  }
  // Step 10: stable sort by the sorted corner triple; duplicates keep their order.
  std::stable_sort(entries.begin(), entries.end(),
                   [](const Entry& a, const Entry& b) { return a.key < b.key; });

  // Step 11: drop unreferenced cells, re-index in order.
  std::vector<int32_t> new_index(cells.size(), -1);  // (n_unique)
  for (const Entry& e : entries) {
    for (int32_t c : e.face) new_index[c] = 0;
  }
  int32_t next = 0;
  for (int32_t& ni : new_index) {
    if (ni == 0) ni = next++;
  }
  out.report.unreferenced_vertices = cells.size() - static_cast<size_t>(next);

  // Step 12 and to_mesh(transpose=True): back to the file frame, (c1, c2, c0).
  out.mesh.vertices.resize(static_cast<size_t>(next));
  for (size_t c = 0; c < cells.size(); ++c) {
    if (new_index[c] >= 0) {
      const GridCoord& k = cells[c];
      out.mesh.vertices[new_index[c]] = {k[1], k[2], k[0]};
    }
  }
  out.mesh.faces.reserve(entries.size());
  out.face_source.reserve(entries.size());
  for (const Entry& e : entries) {
    out.mesh.faces.push_back({new_index[e.face[0]], new_index[e.face[1]], new_index[e.face[2]]});
    out.face_source.push_back(e.source);
  }
  for (size_t i = 0; i < n_in; ++i) out.vertex_map[i] = new_index[rank[i]];
  return out;
}

}  // namespace mm
