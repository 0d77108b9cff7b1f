// Slow, literal transcriptions of the spec's procedures (A.5, A.6, A.7, A.9), written in the
// structure the spec describes (O(F^2) scans, a map-based orientation table, NumPy-style
// unique + lexsort), so that the fast library code can be compared against them on random input.
#pragma once

#include <algorithm>
#include <array>
#include <map>
#include <numeric>
#include <set>
#include <tuple>
#include <vector>

#include "meshmosaic/tokenizer/tokenizer.h"

namespace mm::reference {

// A.5 on a float mesh; `normalize` false skips steps 2-4.
inline GridMesh preprocess(const Mesh& mesh, bool normalize) {
  const size_t n = mesh.vertices.size();
  std::vector<std::array<double, 3>> v(n);
  for (size_t i = 0; i < n; ++i) v[i] = {mesh.vertices[i].z(), mesh.vertices[i].x(), mesh.vertices[i].y()};
  if (normalize) {
    for (int a = 0; a < 3; ++a) {
      double lo = v[0][a], hi = v[0][a];
      for (auto& p : v) lo = std::min(lo, p[a]), hi = std::max(hi, p[a]);
      const double c = 0.5 * (lo + hi);
      for (auto& p : v) p[a] = p[a] - c;
    }
    double extent = 0;
    for (int a = 0; a < 3; ++a) {
      double lo = v[0][a], hi = v[0][a];
      for (auto& p : v) lo = std::min(lo, p[a]), hi = std::max(hi, p[a]);
      extent = std::max(extent, hi - lo);
    }
    for (auto& p : v) {
      for (int a = 0; a < 3; ++a) p[a] = 2.0 * 0.95 * p[a] / (extent + 1e-6);
    }
  }
  std::vector<GridCoord> q(n);
  for (size_t i = 0; i < n; ++i) q[i] = {discretize(v[i][0]), discretize(v[i][1]), discretize(v[i][2])};
  // np.unique(axis=0, return_inverse=True): rows sorted lexicographically.
  std::vector<GridCoord> uniq = q;
  std::sort(uniq.begin(), uniq.end());
  uniq.erase(std::unique(uniq.begin(), uniq.end()), uniq.end());
  std::vector<int32_t> inv(n);
  for (size_t i = 0; i < n; ++i) {
    inv[i] = static_cast<int32_t>(std::lower_bound(uniq.begin(), uniq.end(), q[i]) - uniq.begin());
  }
  // lexsort((c0, c1, c2, bid)): last key primary.
  std::vector<int32_t> sort_inds(uniq.size());
  std::iota(sort_inds.begin(), sort_inds.end(), 0);
  auto bid = [&](const GridCoord& c) { return (c[2] / 32) * 16 + (c[1] / 32) * 4 + (c[0] / 32); };
  std::stable_sort(sort_inds.begin(), sort_inds.end(), [&](int32_t a, int32_t b) {
    const GridCoord& x = uniq[a];
    const GridCoord& y = uniq[b];
    return std::make_tuple(bid(x), x[2], x[1], x[0]) < std::make_tuple(bid(y), y[2], y[1], y[0]);
  });
  std::vector<GridCoord> sorted(uniq.size());
  std::vector<int32_t> argsort_inv(uniq.size());
  for (size_t j = 0; j < sort_inds.size(); ++j) {
    sorted[j] = uniq[sort_inds[j]];
    argsort_inv[sort_inds[j]] = static_cast<int32_t>(j);
  }
  std::vector<Face> faces;
  for (const Face& f : mesh.faces) {
    const Face r = {argsort_inv[inv[f[0]]], argsort_inv[inv[f[1]]], argsort_inv[inv[f[2]]]};
    std::set<int32_t> distinct(r.begin(), r.end());
    if (distinct.size() < 3) continue;  // only self-loop cycles
    const int d = static_cast<int>(std::min_element(r.begin(), r.end()) - r.begin());
    faces.push_back({r[d], r[(d + 1) % 3], r[(d + 2) % 3]});
  }
  std::stable_sort(faces.begin(), faces.end(), [](Face a, Face b) {
    std::sort(a.begin(), a.end());
    std::sort(b.begin(), b.end());
    return a < b;
  });
  std::vector<char> connected(sorted.size(), 0);
  for (const Face& f : faces) {
    for (int32_t c : f) connected[c] = 1;
  }
  std::vector<int32_t> index(sorted.size());
  int32_t removed = 0;
  for (size_t i = 0; i < sorted.size(); ++i) {
    removed += 1 - connected[i];
    index[i] = static_cast<int32_t>(i) - removed;
  }
  GridMesh out;
  for (size_t i = 0; i < sorted.size(); ++i) {
    if (connected[i]) out.vertices.push_back({sorted[i][1], sorted[i][2], sorted[i][0]});
  }
  for (const Face& f : faces) out.faces.push_back({index[f[0]], index[f[1]], index[f[2]]});
  return out;
}

// A.6 as written: O(F^2); faces with a repeated vertex are left out first.
inline std::vector<Fan> fans(const GridMesh& mesh) {
  std::vector<Face> faces;
  for (const Face& f : mesh.faces) {
    if (f[0] != f[1] && f[1] != f[2] && f[0] != f[2]) faces.push_back(f);
  }
  const size_t nf = faces.size();
  std::vector<char> unvisited(nf, 1);
  std::vector<int64_t> degrees(mesh.vertices.size(), 0);
  for (const Face& f : faces) {
    for (int32_t v : f) ++degrees[v];
  }
  std::map<std::array<int32_t, 3>, bool> orient;
  for (const Face& f : faces) {
    const int32_t a = f[0], b = f[1], c = f[2];
    orient[{a, b, c}] = orient[{b, c, a}] = orient[{c, a, b}] = true;
    orient[{c, b, a}] = orient[{b, a, c}] = orient[{a, c, b}] = false;
  }
  std::vector<Fan> out;
  while (std::count(unvisited.begin(), unvisited.end(), 1) > 0) {
    size_t first = 0;
    while (!unvisited[first]) ++first;
    const Face& cur = faces[first];
    int best = 0;
    for (int i = 1; i < 3; ++i) {
      if (degrees[cur[i]] > degrees[cur[best]]) best = i;
    }
    const int32_t c = cur[best];
    std::vector<std::array<int32_t, 3>> selected;
    for (size_t fi = 0; fi < nf; ++fi) {
      if (!unvisited[fi]) continue;
      const Face& f = faces[fi];
      if (f[0] != c && f[1] != c && f[2] != c) continue;
      std::vector<int32_t> other;
      for (int32_t x : f) {
        if (x != c) other.push_back(x);
      }
      std::sort(other.begin(), other.end());
      selected.push_back({other[0], other[1], static_cast<int32_t>(fi)});
    }
    std::sort(selected.begin(), selected.end());
    std::map<int32_t, int> cnt;
    for (const auto& r : selected) ++cnt[r[0]], ++cnt[r[1]];
    std::vector<int32_t> starts;
    for (const auto& [vertex, num] : cnt) {
      if (num == 1) starts.push_back(vertex);
    }
    const int32_t start = starts.empty() ? selected[0][0] : *std::min_element(starts.begin(), starts.end());
    std::vector<int32_t> res = {start};
    std::set<int32_t> face_patch;
    while (res.size() <= selected.size()) {
      const int32_t vertex = res.back();
      for (const auto& r : selected) {
        if (!face_patch.count(r[2]) && (vertex == r[0] || vertex == r[1])) {
          res.push_back(vertex == r[0] ? r[1] : r[0]);
          face_patch.insert(r[2]);
          break;
        }
      }
      if (res.back() == vertex) break;
    }
    if (res.size() >= 2 && !orient.at({c, res[0], res[1]})) std::reverse(res.begin(), res.end());
    degrees[c] = static_cast<int64_t>(selected.size()) - static_cast<int64_t>(res.size()) + 1;
    for (size_t i = 0; i < res.size(); ++i) degrees[res[i]] -= (i == 0 || i + 1 == res.size()) ? 1 : 2;
    for (int32_t fi : face_patch) unvisited[fi] = 0;
    out.push_back({c, res});
  }
  return out;
}

// A.7 from the row sequence (centre, path..., marker) as DeepMesh builds it.
inline std::vector<Token> emit(const GridMesh& mesh, const std::vector<Fan>& fans) {
  constexpr int32_t sp = -2;
  std::vector<std::array<int32_t, 3>> rows;
  for (const Fan& f : fans) {
    auto row = [&](int32_t v) {
      const vocab::VertexTokens t = vocab::vertex_tokens(mesh.vertices[v]);
      rows.push_back({t.patch, t.block, t.offset});
    };
    row(f.centre);
    for (int32_t v : f.path) row(v);
    rows.push_back({sp, sp, sp});
  }
  std::vector<Token> codes;
  if (rows.empty()) return codes;
  int32_t cp = rows[0][0], cb = rows[0][1];
  codes.push_back(cp);
  codes.push_back(cb);
  for (const auto& r : rows) {
    if (r[0] == sp) {
      cp = cb = sp;
    } else if (r[0] == cp && r[1] == cb) {
      codes.push_back(r[2]);
    } else if (r[0] == cp) {
      codes.push_back(r[1]);
      codes.push_back(r[2]);
      cb = r[1];
    } else {
      const int32_t p = cp == sp ? r[0] + 4672 : r[0];
      codes.insert(codes.end(), {p, r[1], r[2]});
      cp = p;
      cb = r[1];
    }
  }
  return codes;
}

// A.9 as written, on a copy (the in-place P* subtraction stays local). Returns corners.
inline std::vector<GridCoord> deserialize(std::vector<Token> seq) {
  std::vector<GridCoord> out;
  size_t start = 0;
  const size_t n = seq.size();
  for (size_t i = 0; i < n; ++i) {
    const bool star = seq[i] >= 4672 && seq[i] < 4736;
    if (!(star || i == n - 1) || i == 0) continue;
    std::vector<Token> sub(seq.begin() + start, seq.begin() + (i != n - 1 ? i : i + 1));
    if (sub[0] >= 4672 && sub[0] < 4736) {
      sub[0] -= 4672;
      seq[start] = sub[0];
    }
    std::vector<GridCoord> verts;
    int32_t patch = 0, block = 0;
    for (Token t : sub) {
      if (t >= 576 && t < 4672) {
        verts.push_back(vocab::grid_from_tokens(patch, block, t));
      } else if (t >= 64 && t < 576) {
        block = t;
      } else if (t >= 0 && t < 64) {
        patch = t;
      }
    }
    start = i;
    for (size_t j = 1; j + 1 < verts.size(); ++j) out.insert(out.end(), {verts[0], verts[j], verts[j + 1]});
  }
  return out;
}

}  // namespace mm::reference
