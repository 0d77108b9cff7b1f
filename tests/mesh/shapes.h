// Generated test shapes shared by tests and benchmarks (no test framework needed).
#pragma once

#include <algorithm>
#include <cmath>
#include <map>

#include "meshmosaic/core/random.h"
#include "meshmosaic/mesh/mesh.h"

namespace mm::test_shapes {

// Midpoint subdivision: every triangle into four.
inline Mesh subdivide(const Mesh& in) {
  Mesh out;
  out.vertices = in.vertices;
  std::map<std::pair<int32_t, int32_t>, int32_t> midpoint;
  const auto mid = [&](int32_t a, int32_t b) {
    const auto key = std::make_pair(std::min(a, b), std::max(a, b));
    auto it = midpoint.find(key);
    if (it != midpoint.end()) return it->second;
    out.vertices.push_back(0.5 * (in.vertices[a] + in.vertices[b]));
    return midpoint[key] = static_cast<int32_t>(out.vertices.size() - 1);
  };
  for (const Face& f : in.faces) {
    const int32_t ab = mid(f[0], f[1]), bc = mid(f[1], f[2]), ca = mid(f[2], f[0]);
    out.faces.push_back({f[0], ab, ca});
    out.faces.push_back({ab, f[1], bc});
    out.faces.push_back({ca, bc, f[2]});
    out.faces.push_back({ab, bc, ca});
  }
  return out;
}

// A jittered torus, nu x nv quads split along random diagonals, faces shuffled.
inline Mesh torus(int nu, int nv, uint64_t seed) {
  Rng rng(seed);
  Mesh m;
  const double pi = 3.14159265358979323846;
  for (int i = 0; i < nu; ++i) {
    for (int j = 0; j < nv; ++j) {
      const double a = 2 * pi * i / nu, b = 2 * pi * j / nv;
      const double r = 0.3 * (1.0 + 0.02 * (rng.uniform() - 0.5));
      m.vertices.emplace_back((0.6 + r * std::cos(b)) * std::cos(a), (0.6 + r * std::cos(b)) * std::sin(a),
                              r * std::sin(b));
    }
  }
  auto id = [&](int i, int j) { return static_cast<int32_t>((i % nu) * nv + (j % nv)); };
  for (int i = 0; i < nu; ++i) {
    for (int j = 0; j < nv; ++j) {
      const int32_t a = id(i, j), b = id(i + 1, j), c = id(i + 1, j + 1), d = id(i, j + 1);
      if (rng.below(2)) {
        m.faces.push_back({a, b, c});
        m.faces.push_back({a, c, d});
      } else {
        m.faces.push_back({a, b, d});
        m.faces.push_back({b, c, d});
      }
    }
  }
  for (size_t i = m.faces.size(); i > 1; --i) std::swap(m.faces[i - 1], m.faces[rng.below(i)]);
  return m;
}

}  // namespace mm::test_shapes
