// Generated test shapes shared by tests and benchmarks (no test framework needed).
#pragma once

#include <algorithm>
#include <array>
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

// An icosahedron subdivided `level` times, on the unit sphere.
inline Mesh icosphere(int level) {
  Mesh m;
  const double g = (1 + std::sqrt(5.0)) / 2;
  m.vertices = {{-1, g, 0}, {1, g, 0}, {-1, -g, 0}, {1, -g, 0}, {0, -1, g}, {0, 1, g},
                {0, -1, -g}, {0, 1, -g}, {g, 0, -1}, {g, 0, 1}, {-g, 0, -1}, {-g, 0, 1}};
  m.faces = {{0, 11, 5}, {0, 5, 1}, {0, 1, 7}, {0, 7, 10}, {0, 10, 11}, {1, 5, 9}, {5, 11, 4},
             {11, 10, 2}, {10, 7, 6}, {7, 1, 8}, {3, 9, 4}, {3, 4, 2}, {3, 2, 6}, {3, 6, 8},
             {3, 8, 9}, {4, 9, 5}, {2, 4, 11}, {6, 2, 10}, {8, 6, 7}, {9, 8, 1}};
  for (int l = 0; l < level; ++l) m = subdivide(m);
  for (Vec3& v : m.vertices) v.normalize();
  return m;
}

// The faces of an nu x nv torus grid whose vertex (i, j) is i·nv + j: each quad split along a
// random diagonal, consistently wound, then shuffled.
inline std::vector<Face> torus_grid_faces(int nu, int nv, Rng& rng) {
  std::vector<Face> faces;
  auto id = [&](int i, int j) { return static_cast<int32_t>((i % nu) * nv + (j % nv)); };
  for (int i = 0; i < nu; ++i) {
    for (int j = 0; j < nv; ++j) {
      const int32_t a = id(i, j), b = id(i + 1, j), c = id(i + 1, j + 1), d = id(i, j + 1);
      if (rng.below(2)) {
        faces.push_back({a, b, c});
        faces.push_back({a, c, d});
      } else {
        faces.push_back({a, b, d});
        faces.push_back({b, c, d});
      }
    }
  }
  for (size_t i = faces.size(); i > 1; --i) std::swap(faces[i - 1], faces[rng.below(i)]);
  return faces;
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
  m.faces = torus_grid_faces(nu, nv, rng);
  return m;
}

// A closed sphere of about `faces` faces (12 n^2: a cube's six sides as n x n grids, pushed out
// to the sphere, so triangles are alike everywhere as a scanner's are), radius 1 with low bumps
// and a jitter per vertex of about a third of an edge (0.2 % of the radius at 1.5M faces): noise in
// proportion to the triangles, so every size is the same kind of scan.
inline Mesh noisy_sphere(size_t faces) {
  const int n = std::max(2, static_cast<int>(std::lround(std::sqrt(double(faces) / 12.0))));
  Mesh m;
  std::map<std::array<int, 3>, int32_t> index;  // lattice point on the cube's surface -> vertex
  const auto vertex = [&](std::array<int, 3> p) {
    const auto [it, added] = index.try_emplace(p, static_cast<int32_t>(m.vertices.size()));
    if (added) {
      const Vec3 d = Vec3(2.0 * p[0] / n - 1, 2.0 * p[1] / n - 1, 2.0 * p[2] / n - 1).normalized();
      const double theta = std::acos(std::clamp(d.y(), -1.0, 1.0)), phi = std::atan2(d.z(), d.x());
      const double jitter = double(mix64(m.vertices.size()) >> 11) * 0x1.0p-53 * 2 - 1;
      m.vertices.push_back(d * (1.0 + 0.03 * std::sin(5 * theta) * std::cos(3 * phi) + 0.7 / n * jitter));
    }
    return it->second;
  };
  for (int axis = 0; axis < 3; ++axis)
    for (int side : {0, n}) {
      const int u = (axis + 1) % 3, v = (axis + 2) % 3;
      const auto at = [&](int i, int j) {
        std::array<int, 3> p{};
        p[axis] = side;
        p[u] = i;
        p[v] = j;
        return vertex(p);
      };
      for (int i = 0; i < n; ++i)
        for (int j = 0; j < n; ++j) {
          const int32_t a = at(i, j), b = at(i + 1, j), c = at(i + 1, j + 1), d = at(i, j + 1);
          if (side == n) {  // e_u x e_v = e_axis: counter-clockwise seen from outside
            m.faces.push_back({a, b, c});
            m.faces.push_back({a, c, d});
          } else {
            m.faces.push_back({a, c, b});
            m.faces.push_back({a, d, c});
          }
        }
    }
  return m;
}
}  // namespace mm::test_shapes
