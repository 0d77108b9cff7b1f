#include "meshmosaic/mesh/mesh.h"

namespace mm {

BoundingBox bounding_box(const Mesh& mesh) {
  BoundingBox box;
  if (mesh.vertices.empty()) return box;
  box.min = box.max = mesh.vertices[0];
  for (const Vec3& v : mesh.vertices) {
    box.min = box.min.cwiseMin(v);
    box.max = box.max.cwiseMax(v);
  }
  return box;
}

BoundingBox bounding_box(const Mesh& mesh, const std::vector<int32_t>& face_ids) {
  BoundingBox box;
  bool first = true;
  for (int32_t f : face_ids) {
    for (int32_t vi : mesh.faces[f]) {
      const Vec3& v = mesh.vertices[vi];
      if (first) {
        box.min = box.max = v;
        first = false;
      } else {
        box.min = box.min.cwiseMin(v);
        box.max = box.max.cwiseMax(v);
      }
    }
  }
  return box;
}

Vec3 face_cross(const Mesh& mesh, size_t f) {
  const Face& t = mesh.faces[f];
  const Vec3& a = mesh.vertices[t[0]];
  return (mesh.vertices[t[1]] - a).cross(mesh.vertices[t[2]] - a);
}

double face_area(const Mesh& mesh, size_t f) { return 0.5 * face_cross(mesh, f).norm(); }

}  // namespace mm
