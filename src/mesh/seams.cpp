#include "meshmosaic/mesh/seams.h"

#include <algorithm>
#include <utility>

#include "meshmosaic/mesh/preprocess.h"

namespace mm {

std::vector<std::vector<int32_t>> boundary_loops(const Mesh& mesh) {
  // The border edges (open_edges: ascending), each with the direction its one face runs it.
  const std::vector<std::pair<int32_t, int32_t>> open = open_edges(mesh);
  std::vector<std::pair<int32_t, int32_t>> border(open.size());  // (n_open) directed
  for (const Face& f : mesh.faces)
    for (int c = 0; c < 3; ++c) {
      const int32_t from = f[c], to = f[(c + 1) % 3];
      const auto key = std::make_pair(std::min(from, to), std::max(from, to));
      const auto it = std::lower_bound(open.begin(), open.end(), key);
      if (it != open.end() && *it == key) border[size_t(it - open.begin())] = {from, to};
    }
  // Border edges by their first vertex, each used once.
  std::vector<std::pair<int32_t, int32_t>> outgoing = border;
  std::sort(outgoing.begin(), outgoing.end());
  std::vector<uint8_t> used(outgoing.size(), 0);
  const auto take = [&](int32_t from, int32_t to) {
    for (auto it = std::lower_bound(outgoing.begin(), outgoing.end(), std::make_pair(from, int32_t(-1)));
         it != outgoing.end() && it->first == from; ++it) {
      const size_t k = size_t(it - outgoing.begin());
      if (!used[k] && (to < 0 || it->second == to)) {
        used[k] = 1;
        return it->second;
      }
    }
    return int32_t(-1);
  };
  std::vector<std::vector<int32_t>> loops;
  for (const auto& [start, first] : border) {
    if (take(start, first) < 0) continue;  // already in a loop
    std::vector<int32_t> loop = {start};
    int32_t at = first;
    while (at != start && at >= 0) {
      loop.push_back(at);
      at = take(at, -1);
    }
    if (at == start) loops.push_back(std::move(loop));  // an open chain (non-manifold border) is dropped
  }
  return loops;
}

namespace {

// Index into `loop` of its vertex nearest to `p`.
size_t nearest_on(const Mesh& mesh, const std::vector<int32_t>& loop, const Vec3& p) {
  size_t best = 0;
  double best_distance = (mesh.vertices[loop[0]] - p).squaredNorm();
  for (size_t i = 1; i < loop.size(); ++i) {
    const double d = (mesh.vertices[loop[i]] - p).squaredNorm();
    if (d < best_distance) best_distance = d, best = i;
  }
  return best;
}

Vec3 tangent(const Mesh& mesh, const std::vector<int32_t>& loop, size_t i) {
  const size_t n = loop.size();
  return mesh.vertices[loop[(i + 1) % n]] - mesh.vertices[loop[(i + n - 1) % n]];
}

}  // namespace

void zip_loops(Mesh& mesh, const std::vector<int32_t>& a, const std::vector<int32_t>& b_in) {
  if (a.empty() || b_in.empty()) return;
  std::vector<int32_t> b = b_in;
  // Direction: the sign of the loops' tangents summed over b's vertices against a's nearest.
  double along = 0;
  for (size_t j = 0; j < b.size(); ++j)
    along += tangent(mesh, b, j).dot(tangent(mesh, a, nearest_on(mesh, a, mesh.vertices[b[j]])));
  if (along < 0) std::reverse(b.begin(), b.end());
  // Start: the pair of b's vertex nearest to a and its nearest on a.
  size_t start_b = 0, start_a = 0;
  double start_distance = -1;
  for (size_t j = 0; j < b.size(); ++j) {
    const size_t i = nearest_on(mesh, a, mesh.vertices[b[j]]);
    const double d = (mesh.vertices[a[i]] - mesh.vertices[b[j]]).squaredNorm();
    if (start_distance < 0 || d < start_distance) start_distance = d, start_a = i, start_b = j;
  }
  const size_t m = a.size(), n = b.size();
  const auto at_a = [&](size_t i) { return a[(start_a + i) % m]; };
  const auto at_b = [&](size_t j) { return b[(start_b + j) % n]; };
  const auto distance = [&](int32_t u, int32_t v) { return (mesh.vertices[u] - mesh.vertices[v]).squaredNorm(); };
  // Each face runs a's edge against a's own face, so the strip is wound like a's side.
  size_t i = 0, j = 0;
  while (i < m || j < n) {
    const bool advance_a = j == n || (i < m && distance(at_a(i + 1), at_b(j)) <= distance(at_a(i), at_b(j + 1)));
    if (advance_a) {
      mesh.faces.push_back({at_a(i + 1), at_a(i), at_b(j)});
      ++i;
    } else {
      mesh.faces.push_back({at_a(i), at_b(j), at_b(j + 1)});
      ++j;
    }
  }
}

}  // namespace mm
