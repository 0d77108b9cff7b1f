// A spatial index of face centroids that grows as faces are added: the faces whose centroid lies
// in a box, at a cost that follows the faces near the box, not all faces. The assembler keeps one
// over its faces, so a patch's boundary query touches only the generated faces near it.
#pragma once

#include <cstdint>
#include <unordered_map>
#include <vector>

#include "meshmosaic/mesh/mesh.h"

namespace mm {

class CentroidGrid {
 public:
  // `cell_size`: edge of a grid cell, in the frame of the centroids (> 0).
  explicit CentroidGrid(double cell_size);

  void add(int32_t face, const Vec3& centroid);
  // Faces added with a centroid inside `box` (bounds included), ascending.
  std::vector<int32_t> faces_in(const BoundingBox& box) const;
  size_t size() const { return centroids_.size(); }

 private:
  int64_t cell_coordinate(double x) const;
  static uint64_t cell_key(int64_t x, int64_t y, int64_t z);

  double cell_size_;
  std::vector<std::pair<int32_t, Vec3>> centroids_;               // (n_faces): face, centroid
  std::unordered_map<uint64_t, std::vector<uint32_t>> cells_;     // key -> entries of centroids_
};

}  // namespace mm
