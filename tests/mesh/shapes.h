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

// A closed UV sphere of about `faces` faces (n_lon^2), radius 1 with low bumps and a jitter of
// 0.2 % per vertex, as a scan of a round object would give.
inline Mesh noisy_sphere(size_t faces) {
  const int n_lon = std::max(8, static_cast<int>(std::lround(std::sqrt(double(faces)))));
  const int n_lat = n_lon / 2 + 1;  // rings of vertices, poles included
  Mesh m;
  const auto radius = [](double theta, double phi, uint64_t id) {
    const double jitter = double(mix64(id) >> 11) * 0x1.0p-53 * 2 - 1;
    return 1.0 + 0.03 * std::sin(5 * theta) * std::cos(3 * phi) + 0.002 * jitter;
  };
  m.vertices.emplace_back(0, radius(0, 0, 0), 0);  // north pole
  for (int i = 1; i < n_lat - 1; ++i) {
    const double theta = M_PI * i / (n_lat - 1);
    for (int j = 0; j < n_lon; ++j) {
      const double phi = 2 * M_PI * j / n_lon;
      const double r = radius(theta, phi, m.vertices.size());
      m.vertices.emplace_back(r * std::sin(theta) * std::cos(phi), r * std::cos(theta), r * std::sin(theta) * std::sin(phi));
    }
  }
  m.vertices.emplace_back(0, -radius(M_PI, 0, m.vertices.size()), 0);  // south pole
  const int32_t south = static_cast<int32_t>(m.vertices.size() - 1);
  const auto ring = [n_lon](int i, int j) { return 1 + (i - 1) * n_lon + (j % n_lon); };
  for (int j = 0; j < n_lon; ++j) m.faces.push_back({0, ring(1, j + 1), ring(1, j)});
  for (int i = 1; i < n_lat - 2; ++i)
    for (int j = 0; j < n_lon; ++j) {
      m.faces.push_back({ring(i, j), ring(i, j + 1), ring(i + 1, j)});
      m.faces.push_back({ring(i, j + 1), ring(i + 1, j + 1), ring(i + 1, j)});
    }
  for (int j = 0; j < n_lon; ++j) m.faces.push_back({south, ring(n_lat - 2, j), ring(n_lat - 2, j + 1)});
  return m;
}

}  // namespace mm::test_shapes
