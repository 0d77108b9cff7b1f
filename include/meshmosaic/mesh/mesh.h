// The triangle mesh every module shares: an indexed face set in double precision.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>  // cross products

namespace mm {

using Vec3 = Eigen::Vector3d;
using Face = std::array<int32_t, 3>;
using Rgb = std::array<uint8_t, 3>;

struct Mesh {
  std::vector<Vec3> vertices;     // (n_vertices, 3)
  std::vector<Face> faces;        // (n_faces, 3), indices into vertices, counter-clockwise = front
  std::vector<Rgb> face_colors;   // empty, or (n_faces, 3): read from PLY, written to PLY and glTF
  std::vector<Rgb> vertex_colors; // empty, or (n_vertices, 3): read from and written to PLY, OBJ, glTF

  size_t n_vertices() const { return vertices.size(); }
  size_t n_faces() const { return faces.size(); }
};

struct BoundingBox {
  Vec3 min = Vec3::Constant(0.0);
  Vec3 max = Vec3::Constant(0.0);
  Vec3 center() const { return 0.5 * (min + max); }
  Vec3 extent() const { return max - min; }
  double diagonal() const { return extent().norm(); }
};

// Bounding box of the vertices (all of them, referenced or not); zero box for an empty mesh.
BoundingBox bounding_box(const Mesh& mesh);
// Bounding box of the vertices the given faces reference.
BoundingBox bounding_box(const Mesh& mesh, const std::vector<int32_t>& face_ids);

// Twice the area vector of face f: (v1 - v0) x (v2 - v0).
Vec3 face_cross(const Mesh& mesh, size_t f);
double face_area(const Mesh& mesh, size_t f);

}  // namespace mm
